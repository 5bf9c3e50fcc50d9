"""bridge.py: core Mesh ↔ Blender mesh round trips, attribute types and domains, in-place replacement."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


def _sample(core_mesh):
    """Three faces of sizes 3, 4 and 5 over float32-representable points, with every kind of face attr."""
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0.5], [2, 1, 0.25], [3, 0.5, 0.75],
                    [-1.5, 2.25, 3.125]], dtype=np.float64)
    m = core_mesh.Mesh.from_faces(pts, [[0, 1, 2], [0, 1, 2, 3][::-1], [1, 4, 6, 5, 2]])
    m.symbols = ["", "wall", "door wall"]
    m.symbol = np.array([2, 0, 1], np.int32)
    m.facade = np.array([7, -1, 123456], np.int64)
    m.attrs = {"part": np.array([0, 1, 1], np.int64), "floor": np.array([-1, 0, 2], np.int64),
               "slot": np.array([1, 0, 0], np.int8), "weight": np.array([0.5, 0.25, -2.0], np.float64),
               "flag": np.array([True, False, True])}
    return m


@pytest.fixture
def mods(blender):
    return blender.mod("procage_addon.bridge"), blender.mod("core.mesh"), blender.mod("core.errors")


def test_mesh_round_trip_is_exact(mods):
    bridge, core_mesh, _ = mods
    src = _sample(core_mesh)
    me = bpy.data.meshes.new("rt")
    bridge.write_mesh(me, src)
    assert (len(me.vertices), len(me.polygons), len(me.loops)) == (8, 3, 12)
    assert len(me.edges) == len(src.edges()) == 9  # 3 + 4 + 5 edges; the triangle shares two, the pentagon one
    back = bridge.read_mesh(me)
    np.testing.assert_array_equal(back.points, src.points)
    assert back.points.dtype == np.float64
    np.testing.assert_array_equal(back.face_offsets, src.face_offsets)
    np.testing.assert_array_equal(back.face_points, src.face_points)
    assert back.face_offsets.dtype == np.int64 and back.face_points.dtype == np.int64
    np.testing.assert_array_equal(back.symbol, src.symbol)
    assert back.symbol.dtype == np.int32
    assert back.symbols == src.symbols
    np.testing.assert_array_equal(back.facade, src.facade)
    assert back.facade.dtype == np.int64
    assert set(back.attrs) == set(src.attrs)
    for k, v in src.attrs.items():
        np.testing.assert_array_equal(back.attrs[k], v)
        assert back.attrs[k].dtype == v.dtype, k


def test_attributes_have_blender_types_and_domains(mods):
    bridge, core_mesh, _ = mods
    me = bpy.data.meshes.new("types")
    bridge.write_mesh(me, _sample(core_mesh))
    got = {a.name: (a.data_type, a.domain) for a in me.attributes}
    assert got["symbol"] == ("INT", "FACE")
    assert got["facade"] == ("INT", "FACE")
    assert got["part"] == ("INT", "FACE")
    assert got["slot"] == ("INT8", "FACE")
    assert got["weight"] == ("FLOAT", "FACE")
    assert got["flag"] == ("BOOLEAN", "FACE")
    assert list(me["procage_symbols"]) == ["", "wall", "door wall"]


def test_points_pass_through_float32(mods):
    bridge, core_mesh, _ = mods
    pts = np.array([[0.1, 0.2, 0.3], [1 / 3, 0, 0], [0, 1e-7, 7.123456789]])
    me = bpy.data.meshes.new("f32")
    bridge.write_mesh(me, core_mesh.Mesh.from_faces(pts, [[0, 1, 2]]))
    back = bridge.read_mesh(me)
    np.testing.assert_array_equal(back.points, pts.astype(np.float32).astype(np.float64))


def test_replace_in_place_keeps_object_datablock_and_materials(mods):
    bridge, core_mesh, _ = mods
    me = bpy.data.meshes.new("keep")
    obj = bpy.data.objects.new("keep", me)
    bpy.context.scene.collection.objects.link(obj)
    mat = bpy.data.materials.new("brick")
    me.materials.append(mat)
    bridge.write_mesh(me, _sample(core_mesh))
    small = core_mesh.Mesh.from_faces(np.eye(3), [[0, 1, 2]], symbol="roof")
    bridge.write_mesh(me, small)
    assert obj.data is me and me.name == "keep" and bpy.data.objects["keep"] is obj
    assert [m.name for m in me.materials] == ["brick"]
    assert (len(me.vertices), len(me.polygons)) == (3, 1)
    assert me.attributes.get("part") is None  # attributes of the old geometry are gone
    back = bridge.read_mesh(me)
    assert back.symbols == ["roof"] and back.attrs == {}


def test_malformed_mesh_raises_before_touching_the_mesh(mods):
    bridge, core_mesh, errors = mods
    me = bpy.data.meshes.new("safe")
    bridge.write_mesh(me, _sample(core_mesh))
    bad = core_mesh.Mesh.from_faces(np.zeros((3, 3)), [[0, 1, 5]])
    with pytest.raises(errors.GeometryError):
        bridge.write_mesh(me, bad)
    two = core_mesh.Mesh.from_faces(np.zeros((3, 3)), [[0, 1]])
    with pytest.raises(errors.GeometryError, match="2 corners"):
        bridge.write_mesh(me, two)
    short = _sample(core_mesh)
    short.attrs["part"] = short.attrs["part"][:2]
    with pytest.raises(errors.GeometryError, match="part"):
        bridge.write_mesh(me, short)
    assert (len(me.vertices), len(me.polygons)) == (8, 3)


def test_point_float_attribute_is_reused_not_duplicated(mods):
    bridge, core_mesh, errors = mods
    me = bpy.data.meshes.new("rain")
    bridge.write_mesh(me, _sample(core_mesh))
    me.attributes.new("shield", "INT", "FACE")  # same name, wrong type and domain: replaced
    for k in range(3):
        values = np.linspace(0, 1, 8, dtype=np.float32) * (k + 1)
        bridge.write_point_layers(me, {"rain": values, "shield": values[::-1]})
        np.testing.assert_array_equal(bridge.read_point_float(me, "rain"), values)
    names = [a.name for a in me.attributes]
    assert names.count("rain") == 1 and not any(n.startswith("rain.") or n.startswith("shield.") for n in names)
    assert (me.attributes["rain"].data_type, me.attributes["rain"].domain) == ("FLOAT", "POINT")
    assert (me.attributes["shield"].data_type, me.attributes["shield"].domain) == ("FLOAT", "POINT")
    got = bridge.read_point_float(me, "rain")
    assert got.dtype == np.float32 and got.shape == (8,)
    assert bridge.read_point_float(me, "missing") is None
    with pytest.raises(errors.GeometryError, match="rain"):
        bridge.write_point_float(me, "rain", np.zeros(5, np.float32))


def test_layer_colour_attribute(mods):
    bridge, core_mesh, _ = mods
    me = bpy.data.meshes.new("colour")
    bridge.write_mesh(me, _sample(core_mesh))
    values = np.array([0, 0.5, 1, 2, -1, 0.25, 0.75, 1], np.float32)
    for _ in range(2):
        bridge.write_layer_color(me, values, 0.0, 1.0)
    attr = me.attributes["procage_color"]
    assert (attr.data_type, attr.domain) == ("FLOAT_COLOR", "POINT")
    assert me.color_attributes.active_color_name == "procage_color"
    assert sum(a.name.startswith("procage_color") for a in me.attributes) == 1
    rgba = bridge.read_attribute(me, "procage_color")
    ramp = bridge.DEFAULT_RAMP
    np.testing.assert_allclose(rgba[[0, 4]], ramp[[0, 0]], atol=1e-7)  # below lo clamps to the first stop
    np.testing.assert_allclose(rgba[[2, 3]], ramp[[-1, -1]], atol=1e-7)  # above hi clamps to the last
    np.testing.assert_allclose(rgba[1], ramp[1], atol=1e-7)
    np.testing.assert_allclose(rgba[5], 0.5 * (ramp[0] + ramp[1]), atol=1e-6)


def test_selection_round_trip_and_plain_mesh(mods):
    bridge, _, _ = mods
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.active_object
    m = bridge.read_mesh(obj.data)
    assert (m.n_points, m.n_faces) == (8, 6)
    assert m.symbols == [""] and (m.symbol == 0).all() and (m.facade == -1).all()
    np.testing.assert_allclose(np.abs(m.points), 1.0)
    np.testing.assert_allclose(m.areas(), 4.0)
    mask = np.array([True, False, False, True, False, True])
    bridge.set_face_selection(obj.data, mask)
    np.testing.assert_array_equal(bridge.face_selection(obj.data), mask)
    one = np.arange(6) == 2
    bridge.set_face_selection(obj.data, one)
    esel = np.zeros(len(obj.data.edges), bool)
    obj.data.edges.foreach_get("select", esel)
    vsel = np.zeros(8, bool)
    obj.data.vertices.foreach_get("select", vsel)
    assert (esel.sum(), vsel.sum()) == (4, 4)  # the face's own edges and corners only
    bridge.set_face_selection(obj.data, mask)
    np.testing.assert_array_equal(bridge.face_selection(obj.data), mask)
    assert "material_index" not in bridge.read_mesh(obj.data, ("material_index",)).attrs  # all zero: absent
    obj.data.polygons.foreach_set("material_index", np.array([0, 1, 0, 1, 2, 1], np.int32))
    extra = bridge.read_mesh(obj.data, ("material_index",))
    assert extra.attrs["material_index"].tolist() == [0, 1, 0, 1, 2, 1]


def _row_gather(bridge, values, lo, hi, ramp):
    """The colours as rows of the 2-D lookup table (what layer_colors returned before it gathered items)."""
    ramp = bridge.DEFAULT_RAMP if ramp is None else np.asarray(ramp, np.float32).reshape(-1, 4)
    table = bridge.ramp_table(ramp)
    span = hi - lo if hi > lo else 1.0
    t = (np.asarray(values, np.float32) - np.float32(lo)) * np.float32((len(table) - 1) / span)
    np.clip(t, 0.0, len(table) - 1, out=t)
    np.rint(t, out=t)
    return table[t.astype(np.intp)]


@pytest.mark.parametrize("lo, hi, ramp", [
    (0.0, 1.0, None), (0.0, 3.7, None), (0.0, 0.0, None), (-0.5, 2.0, None),
    (0.0, 1.0, [[0.0, 0.0, 0.0, 1.0], [1.0, 0.5, 0.25, 0.5]]), (0.0, 1.0, [[0.2, 0.4, 0.6, 0.8]]),
    (0.25, 0.75, np.linspace(0.0, 1.0, 20, dtype=np.float32).reshape(5, 4)),
])
def test_layer_colours_equal_the_row_gather_of_the_table(mods, lo, hi, ramp):
    bridge, _, _ = mods
    rng = np.random.default_rng(7)
    values = np.r_[rng.uniform(-0.5, 4.5, 5000), 0.0, -0.0, lo, hi, 1.0, 1e30, -1e30].astype(np.float32)
    for _ in range(2):  # the second call reads the kept table
        got = bridge.layer_colors(values, lo, hi, ramp)
        assert got.dtype == np.float32 and got.shape == (len(values), 4) and got.flags.c_contiguous
        np.testing.assert_array_equal(got, _row_gather(bridge, values, lo, hi, ramp))
    assert bridge.layer_colors(np.zeros(0, np.float32), lo, hi, ramp).shape == (0, 4)


def test_ramp_table_lands_on_every_stop(mods):
    bridge, _, _ = mods
    ramp = bridge.DEFAULT_RAMP
    table = bridge.ramp_table(ramp)
    assert table.dtype == np.float32 and table.shape == (2 * 512 + 1, 4)
    np.testing.assert_array_equal(table[[0, 512, 1024]], ramp)
    assert bridge.blender_type(np.dtype(np.int64)) == "INT" and bridge.blender_type(np.dtype(bool)) == "BOOLEAN"


def test_aged_material_slots_and_indices(blender):
    bridge = blender.mod("procage_addon.bridge")
    shading = blender.mod("procage_addon.shading")
    core_mesh = blender.mod("core.mesh")
    src = _sample(core_mesh)
    me = bpy.data.meshes.new("aged")
    bridge.write_mesh(me, src)
    obj = bpy.data.objects.new("aged", me)
    bpy.context.scene.collection.objects.link(obj)
    shading.assign_aged_materials(obj, ["", "wall", "door wall"], np.array([2, 0, 1]), np.array([-1, 1, 0]),
                                  ["plaster", "brick"])
    assert [m.name for m in me.materials] == ["ProcAge surface", "ProcAge wall", "ProcAge door wall",
                                              "ProcAge layer plaster", "ProcAge layer brick"]
    got = np.empty(3, np.int32)
    me.polygons.foreach_get("material_index", got)
    assert got.tolist() == [2, 4, 3]
    assert (me.attributes["material_index"].data_type, me.attributes["material_index"].domain) == ("INT", "FACE")
