"""Make Ageable: a mesh that never went through the grammar gets symbols from its materials or a face
attribute, keeps its geometry, and gets an aging pipeline that grid and simulation can run on."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


def _cube_with_materials(names, face_material):
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.active_object
    for n in names:
        obj.data.materials.append((bpy.data.materials.get(n) or bpy.data.materials.new(n)) if n else None)
    obj.data.polygons.foreach_set("material_index", np.asarray(face_material, np.int32))
    return obj


def test_materials_map_to_symbols_through_the_editable_table(m):
    obj = _cube_with_materials(["Brick Wall", "Roof", "Brick Wall"], [0, 0, 2, 0, 1, 1])
    before = m.bridge.read_mesh(obj.data)
    bpy.ops.procage.symbol_map_refresh()
    rows = {r.name: (r.symbol, r.faces) for r in obj.procage.symbol_map}
    # slots sharing a material share a row; the proposal is the material name in lower case
    assert rows == {"Brick Wall": ("brick wall", 4), "Roof": ("roof", 2)}
    for r in obj.procage.symbol_map:
        if r.name == "Roof":
            r.symbol = "roof_tile"
    assert bpy.ops.procage.make_ageable() == {"FINISHED"}
    st = obj.procage
    assert (st.role, st.source) == ("BUILDING", "MESH")
    mesh = m.bridge.read_mesh(obj.data)
    assert list(mesh.face_symbols()) == ["brick wall"] * 4 + ["roof_tile"] * 2
    np.testing.assert_array_equal(mesh.points, before.points)  # geometry untouched
    np.testing.assert_array_equal(mesh.face_points, before.face_points)
    src = bpy.data.meshes[st.source_mesh]
    assert src is not obj.data and src.use_fake_user
    model = m.models.model_of(obj)
    assert list(model.mesh.face_symbols()) == list(mesh.face_symbols())
    assert model.mesh.attrs["material_index"].tolist() == [0, 0, 2, 0, 1, 1]


def test_the_object_gets_the_default_aging_pipeline(m):
    obj = _cube_with_materials(["Plaster"], [0] * 6)
    m.ageable.make_ageable(obj)
    # the default pipeline, its grid cut down to the symbols this mesh has (its one material: "plaster")
    expect = m.stacks.fit_grid_input(m.stacks.aging_pipeline(), ["plaster"])
    assert expect.stage("grid")[0].params.input == ("*",)
    got = m.props.pipeline_from_object(obj)
    assert [n.type for n in got.nodes] == [n.type for n in expect.nodes]
    assert all(n.params == e.params for n, e in zip(got.nodes, expect.nodes))
    stages = {m.props.stage_of(n.type) for n in obj.procage.nodes}
    assert stages and stages <= set(m.stacks.AGING_STAGES)
    assert not m.props.has_grammar(obj)  # parameter changes never regenerate (and destroy) the user's mesh
    faces = len(obj.data.polygons)
    obj.procage.seed = 5
    assert len(obj.data.polygons) == faces


def test_symbol_edit_after_make_ageable_rewrites_the_attribute(m):
    obj = _cube_with_materials(["Stone", "Timber"], [0, 1, 0, 1, 0, 1])
    m.ageable.make_ageable(obj)
    for r in obj.procage.symbol_map:
        if r.name == "Timber":
            r.symbol = "beam"
    names = m.bridge.read_mesh(obj.data).face_symbols()
    assert list(names) == ["stone", "beam"] * 3
    assert list(m.models.model_of(obj).mesh.face_symbols()) == list(names)


def test_int_and_string_face_attributes_map_too(m):
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.active_object
    m.bridge.write_attribute(obj.data, "zone", np.array([3, 3, 7, 7, 7, 9]), "INT", "FACE")
    obj.procage.map_source = "ATTRIBUTE"
    obj.procage.map_attribute = "zone"
    m.ageable.make_ageable(obj)
    assert [(r.name, r.faces) for r in obj.procage.symbol_map] == [("3", 2), ("7", 3), ("9", 1)]
    assert list(m.bridge.read_mesh(obj.data).face_symbols()) == ["3", "3", "7", "7", "7", "9"]

    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(5, 0, 0))
    obj2 = bpy.context.active_object
    attr = obj2.data.attributes.new("kind", "STRING", "FACE")
    for i, v in enumerate([b"wall", b"roof", b"wall", b"wall", b"roof", b"door"]):
        attr.data[i].value = v
    obj2.procage.map_source = "ATTRIBUTE"
    obj2.procage.map_attribute = "kind"
    assert bpy.ops.procage.make_ageable() == {"FINISHED"}
    assert list(m.bridge.read_mesh(obj2.data).face_symbols()) == ["wall", "roof", "wall", "wall", "roof", "door"]


def test_refusals_leave_the_mesh_alone(m):
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.active_object
    obj.procage.map_source = "ATTRIBUTE"
    obj.procage.map_attribute = "missing"
    with pytest.raises(RuntimeError, match="missing"):
        bpy.ops.procage.make_ageable()
    assert obj.procage.role == "NONE" and len(obj.data.polygons) == 6
    bpy.ops.procage.add_building(preset="mudbrick_house")
    with pytest.raises(RuntimeError, match="already generated"):
        bpy.ops.procage.make_ageable()
    empty = bpy.data.objects.new("empty_mesh", bpy.data.meshes.new("empty_mesh"))
    bpy.context.scene.collection.objects.link(empty)
    bpy.context.view_layer.objects.active = empty
    with pytest.raises(RuntimeError, match="no faces"):
        bpy.ops.procage.make_ageable()


def test_an_ageable_mesh_grids_like_a_generated_one(m):
    obj = _cube_with_materials(["Brick", "Roof"], [0, 0, 0, 0, 1, 1])
    m.ageable.make_ageable(obj)
    model = m.models.model_of(obj)
    params = m.schema.get_node_type("subdivide_grid").schema.make(cell_size=0.5)
    grid = m.grid.subdivide_grid(model.mesh, params)
    # a 2 m cube at 0.5 m: 5 x 5 lattice points per face, shared along edges and corners
    assert grid.n == 6 * 25 - 12 * 5 + 8
    assert set(np.array(grid.symbols, dtype=object)[grid.symbol]) == {"brick", "roof"}


def test_empty_material_slots_and_no_materials_map_to_surface(m):
    obj = _cube_with_materials(["Brick", None], [0, 1, 1, 0, 0, 0])
    m.ageable.make_ageable(obj)
    assert list(m.bridge.read_mesh(obj.data).face_symbols()) == ["brick", "surface", "surface", "brick", "brick",
                                                                 "brick"]
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(4, 0, 0))
    bare = bpy.context.active_object
    m.ageable.make_ageable(bare)
    assert set(m.bridge.read_mesh(bare.data).face_symbols()) == {"surface"}
