"""The weathering marks in Blender: the stain and growth layers reach the aged mesh as point attributes, the
shipped material reads them and the new steps have their operators."""

from __future__ import annotations

import numpy as np


def test_stain_and_growth_reach_the_aged_mesh_and_the_material(blender, building_with_grid):
    import bpy

    obj = building_with_grid(frames=12, scenario="weathering_marks", cell_size=0.2)
    runtime = blender.mod("procage_addon.timeline.runtime")
    bridge = blender.mod("procage_addon.bridge")
    bpy.context.scene.frame_set(12)
    orun = runtime.get(obj)
    state = orun.run.state(12)
    assert state.stain.max() > 0 and state.growth.max() > 0
    me = obj.data
    shown = {}
    for name in ("stain", "growth"):
        attr = me.attributes.get(name)
        assert attr is not None and attr.domain == "POINT" and attr.data_type == "FLOAT", name
        got = shown[name] = bridge.read_point_float(me, name)
        np.testing.assert_array_equal(got, getattr(state, name)[np.asarray(orun.aged_map, np.int64)], err_msg=name)
    wall = next(m for m in me.materials if m is not None and m.name.startswith("ProcAge layer"))
    read = {n.attribute_name for n in wall.node_tree.nodes if n.type == "ATTRIBUTE"}
    assert {"stain", "growth", "composite", "wetness"} <= read
    # another frame writes its own marks
    bpy.context.scene.frame_set(4)
    assert not np.array_equal(bridge.read_point_float(obj.data, "growth"), shown["growth"])


def test_the_marks_have_operators_and_nodes(blender):
    import bpy

    assert hasattr(bpy.ops.procage, "stain") and hasattr(bpy.ops.procage, "growth")
    core_schema = blender.mod("core.schema")
    for t in ("stain", "growth", "rough_edges"):
        assert core_schema.get_node_type(t).schema.type == t
