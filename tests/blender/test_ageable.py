"""Make Ageable: a mesh that never went through the grammar gets symbols from its materials or a face
attribute (a known symbol when the name stands for one, else walls / roofs / flat roofs / ground by normal),
keeps its geometry, and gets the default scenario fitted to its symbols, which grid and simulation run on."""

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
    # slots sharing a material share a row; a name that is a known symbol proposes it, another one the normals
    assert rows == {"Brick Wall": ("by_normal", 4), "Roof": ("roof", 2)}
    for r in obj.procage.symbol_map:
        if r.name == "Roof":
            r.symbol = "roof_tile"
    assert bpy.ops.procage.make_ageable() == {"FINISHED"}
    st = obj.procage
    assert (st.role, st.source) == ("BUILDING", "MESH")
    mesh = m.bridge.read_mesh(obj.data)
    assert list(mesh.face_symbols()) == ["wall"] * 4 + ["roof_tile"] * 2  # the cube's four sides are walls
    np.testing.assert_array_equal(mesh.points, before.points)  # geometry untouched
    np.testing.assert_array_equal(mesh.face_points, before.face_points)
    src = bpy.data.meshes[st.source_mesh]
    assert src is not obj.data and src.use_fake_user
    model = m.models.model_of(obj)
    assert list(model.mesh.face_symbols()) == list(mesh.face_symbols())
    assert model.mesh.attrs["material_index"].tolist() == [0, 0, 2, 0, 1, 1]


def test_the_object_gets_the_default_aging_pipeline_fitted(m):
    obj = _cube_with_materials(["Plaster"], [0] * 6)
    m.ageable.make_ageable(obj)
    # the default scenario fitted to the symbols this mesh has (its one material, a known preset: "plaster")
    expect, _ = m.fit.fit_to_symbols(m.stacks.aging_pipeline(), ["plaster"])
    assert expect.stage("grid")[0].params.input == ("plaster",)
    got = m.props.pipeline_from_object(obj)
    assert [n.type for n in got.nodes] == [n.type for n in expect.nodes]
    assert all(n.params == e.params for n, e in zip(got.nodes, expect.nodes))
    assert m.stacks.symbol_presets(got.stage("semantics"), ["plaster"]) == {"plaster": "plaster"}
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
    # numbers name no known symbol: the faces are named by their normals (the cube: four sides, bottom, top)
    assert list(m.bridge.read_mesh(obj.data).face_symbols()) == ["wall"] * 4 + ["ground", "flat_roof"]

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


def test_empty_material_slots_and_no_materials_are_named_by_normal(m):
    obj = _cube_with_materials(["Brick", None], [0, 1, 1, 0, 0, 0])
    m.ageable.make_ageable(obj)
    assert list(m.bridge.read_mesh(obj.data).face_symbols()) == ["brick", "wall", "wall", "brick", "brick",
                                                                 "brick"]
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(4, 0, 0))
    bare = bpy.context.active_object
    m.ageable.make_ageable(bare)
    assert m.bridge.read_mesh(bare.data).symbol_counts() == {"wall": 4, "ground": 1, "flat_roof": 1}


def _l_shaped_box():
    """A box on an L-shaped footprint (6 x 4 m minus a 3 x 2 m corner), 3 m high, flat top, no materials."""
    foot = [(0, 0), (6, 0), (6, 2), (3, 2), (3, 4), (0, 4)]
    verts = [(x, y, 0.0) for x, y in foot] + [(x, y, 3.0) for x, y in foot]
    n = len(foot)
    faces = [tuple(range(n - 1, -1, -1)), tuple(range(n, 2 * n))]
    faces += [(i, (i + 1) % n, n + (i + 1) % n, n + i) for i in range(n)]
    me = bpy.data.meshes.new("l_box")
    me.from_pydata(verts, [], faces)
    me.update()
    obj = bpy.data.objects.new("l_box", me)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    return obj


def test_a_box_with_an_l_shaped_flat_top_gets_walls_flat_roof_and_ground_fitted(m):
    obj = _l_shaped_box()
    assert bpy.ops.procage.make_ageable() == {"FINISHED"}
    assert [(r.name, r.symbol) for r in obj.procage.symbol_map] == [("surface", "by_normal")]
    mesh = m.bridge.read_mesh(obj.data)
    assert list(mesh.face_symbols()) == ["ground", "flat_roof"] + ["wall"] * 6
    got = m.props.pipeline_from_object(obj)
    presets = m.stacks.symbol_presets(got.stage("semantics"), ["wall", "flat_roof", "ground"])
    assert presets == {"wall": "plaster", "flat_roof": "flat_roof"}  # the scenario's walls; flat roofs never tiles
    grid = got.stage("grid")[0].params.input
    assert set(grid) == {"wall", "flat_roof"}  # the ground blocks rain, it is not aged
    flat = m.semantics.load_material("flat_roof")
    assert m.stacks.acts_on(got.stage("aging"), flat.technique, "flat_roof")
    assert not any(n.params.preset == "roof_tile" for n in got.stage("semantics"))
    assert obj[m.ageable.FIT_NOTES_PROP]  # how the scenario was fitted is kept on the object
    model = m.models.model_of(obj)
    g = m.grid.subdivide_grid(model.mesh, m.schema.get_node_type("subdivide_grid").schema.make(
        input=list(grid), cell_size=0.5))
    assert set(np.array(g.symbols, dtype=object)[g.symbol]) == {"wall", "flat_roof"}


def test_material_names_that_are_known_symbols_propose_them(m):
    obj = _cube_with_materials(["WallSurface", "RoofSurface", "GroundSurface", "ProcAge flat_roof"],
                               [0, 0, 0, 0, 2, 3])
    m.ageable.refresh_map(obj)
    assert {r.name: r.symbol for r in obj.procage.symbol_map} == {
        "WallSurface": "wall", "RoofSurface": "roof", "GroundSurface": "ground", "ProcAge flat_roof": "flat_roof"}
    m.ageable.make_ageable(obj)
    got = m.props.pipeline_from_object(obj)
    presets = m.stacks.symbol_presets(got.stage("semantics"), ["wall", "flat_roof"])
    assert presets == {"wall": "plaster", "flat_roof": "flat_roof"}


def test_rows_choose_from_the_known_symbols_and_warn_without_a_preset(m):
    obj = _cube_with_materials(["Stone", "Gargoyle"], [0, 0, 0, 0, 1, 1])
    m.ageable.refresh_map(obj)
    assert [k.name for k in obj.procage.known_symbols] == ["by_normal", *m.fit.known_symbols()]
    assert m.ageable.missing_presets(obj) == []  # stone is a preset, the gargoyle rows go by normal
    for r in obj.procage.symbol_map:
        if r.name == "Gargoyle":
            r.symbol = "gargoyle"
    assert m.ageable.missing_presets(obj) == ["gargoyle"]
    from test_panels import _Layout

    log = []
    m.ageable.draw_map(_Layout(log), obj)
    assert ("label", "gargoyle: unknown, no preset") in log
    # made ageable, the stack is what counts: the fitted one gives stone its preset, the gargoyle none
    m.ageable.make_ageable(obj)
    assert m.ageable.missing_presets(obj) == ["gargoyle"]
    for r in obj.procage.symbol_map:
        if r.name == "Gargoyle":
            r.symbol = "brick"
    assert m.ageable.missing_presets(obj) == ["brick"]  # the stack has no material for it yet
    log = []
    m.ageable.draw_map(_Layout(log), obj)
    assert ("label", "brick: no material preset") in log
    assert bpy.ops.procage.make_ageable() == {"FINISHED"}  # Update Symbols refits the object's own stack
    assert m.ageable.missing_presets(obj) == []
    got = m.props.pipeline_from_object(obj)
    assert m.stacks.symbol_presets(got.stage("semantics"), ["stone", "brick"]) == {"stone": "stone",
                                                                                   "brick": "brick"}


def test_a_misspelt_scenario_is_an_error_listing_the_shipped_ones(m):
    obj = _cube_with_materials(["Brick"], [0] * 6)
    shipped = m.presets.list_presets("scenarios")
    with pytest.raises(m.errors.ParameterError) as err:
        m.ageable.make_ageable(obj, "general_degradaton")
    assert all(name in str(err.value) for name in shipped)
    with pytest.raises(TypeError) as err:
        bpy.ops.procage.make_ageable(scenario="general_degradaton")
    assert all(name in str(err.value) for name in shipped)
    assert obj.procage.role == "NONE" and not obj.procage.nodes
    assert bpy.ops.procage.make_ageable(scenario="humidity_wall") == {"FINISHED"}
    assert obj.procage.preset == "humidity_wall"


def test_a_misspelt_technique_or_symbol_is_an_error_listing_the_names(m):
    obj = _l_shaped_box()
    m.ageable.make_ageable(obj)
    techniques = m.semantics.TECHNIQUES
    with pytest.raises(RuntimeError) as err:
        bpy.ops.procage.technique_add(symbol="wall", technique="peelling")
    assert "peelling" in str(err.value) and all(t in str(err.value) for t in techniques)
    with pytest.raises(RuntimeError) as err:
        bpy.ops.procage.technique_add(symbol="wal")
    assert "'wal'" in str(err.value) and all(s in str(err.value) for s in ("wall", "flat_roof", "ground"))
    with pytest.raises(RuntimeError, match="no material node covers symbol 'ground'.*deepening"):
        bpy.ops.procage.technique_add(symbol="ground")
    before = len(obj.procage.nodes)
    # a technique named explicitly needs no material: deepening on the ground (with its defaults)
    assert bpy.ops.procage.technique_add(symbol="ground", technique="deepening") == {"FINISHED"}
    aging = m.props.pipeline_from_object(obj).stage("aging")
    assert len(obj.procage.nodes) == before + 1 and m.stacks.acts_on(aging, "deepening", "ground")
    with pytest.raises(TypeError) as err:
        bpy.ops.procage.add_building(preset="mudbrick_house", scenario="general_degradaton")
    assert all(name in str(err.value) for name in m.presets.list_presets("scenarios"))


def test_a_vertex_that_is_not_finite_is_named_and_the_mesh_kept(m):
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.active_object
    obj.data.vertices[5].co = (float("nan"), 0.0, 1.0)
    with pytest.raises(RuntimeError, match=r"vertex 6 = \[nan, 0.0, 1.0\]"):
        bpy.ops.procage.make_ageable()
    assert obj.procage.role == "NONE" and len(obj.data.polygons) == 6
