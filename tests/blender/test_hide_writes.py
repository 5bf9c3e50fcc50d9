"""The hide modifier shows the shell's faces that are not hidden and nothing else (no loose edge, nothing at all when
every face is hidden, older node groups still work), and the display skips the layers a frame left as they were
without ever leaving other values than a fresh write in Blender."""

from __future__ import annotations

import numpy as np
import pytest

from tests.blender.attributes import mesh_attributes

bpy = pytest.importorskip("bpy")


def _evaluated(obj):
    return obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data


def _face_keys(me, faces=None) -> np.ndarray:
    """(F, k) sorted rows of each face's corner positions (rounded): a face told apart by where its corners are."""
    pts = np.empty(len(me.vertices) * 3, np.float32)
    me.attributes["position"].data.foreach_get("vector", pts)
    corners = np.empty(len(me.loops), np.int32)
    me.attributes[".corner_vert"].data.foreach_get("value", corners)
    starts = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_start", starts)
    sizes = np.diff(np.append(starts, len(corners)))
    keep = np.ones(len(starts), bool) if faces is None else faces
    out = []
    for n in np.unique(sizes[keep]):  # one block per corner count
        sel = np.flatnonzero(keep & (sizes == n))
        idx = corners[starts[sel][:, None] + np.arange(n)]
        p = np.round(pts.reshape(-1, 3)[idx].astype(np.float64), 5)  # (k, n, 3)
        order = np.lexsort(p.transpose(2, 0, 1)[::-1])  # each face's corners in a fixed order
        p = np.take_along_axis(p, order[..., None], axis=1).reshape(len(sel), -1)
        out.append(np.c_[np.full(len(sel), n), p])
    width = max((a.shape[1] for a in out), default=1)
    rows = np.concatenate([np.pad(a, ((0, 0), (0, width - a.shape[1])), constant_values=np.nan) for a in out])
    return rows[np.lexsort(np.nan_to_num(rows, nan=-1e9).T[::-1])]


def test_the_hide_modifier_shows_exactly_the_faces_not_hidden_without_loose_edges(blender, building_with_grid):
    obj = building_with_grid(frames=6)
    runtime = blender.mod("procage_addon.timeline.runtime")
    scene = bpy.context.scene
    for f in (6, 2, 5):
        scene.frame_set(f)
        me = obj.data
        hidden = np.zeros(len(me.polygons), bool)
        me.attributes[runtime.HIDDEN_ATTR].data.foreach_get("value", hidden)
        assert hidden.any() and not hidden.all(), f
        shown = _evaluated(obj)
        assert len(shown.polygons) == int((~hidden).sum()), f
        np.testing.assert_array_equal(_face_keys(shown), _face_keys(me, ~hidden), err_msg=f"frame {f}")
        # every edge drawn belongs to a face shown: no loose edge is left to be drawn as a wire
        ev = np.empty(len(shown.edges) * 2, np.int32)
        shown.attributes[".edge_verts"].data.foreach_get("value", ev)
        ce = np.empty(len(shown.loops), np.int32)
        shown.attributes[".corner_edge"].data.foreach_get("value", ce)
        assert np.array_equal(np.unique(ce), np.arange(len(shown.edges))), f
    # every face hidden (a failed or pending frame): nothing at all, no point either
    handlers = blender.mod("procage_addon.timeline.handlers")
    handlers.show_failure(scene, obj, RuntimeError("test"))
    shown = _evaluated(obj)
    assert len(shown.polygons) == len(shown.edges) == len(shown.vertices) == 0


def test_a_hide_group_of_the_first_version_still_hides_and_is_brought_up_to_date(blender, building_with_grid):
    obj = building_with_grid(frames=3)
    runtime = blender.mod("procage_addon.timeline.runtime")
    ng = bpy.data.node_groups[runtime.HIDE_GROUP]
    assert ng["procage_hide"] == runtime.HIDE_VERSION
    delete = next(n for n in ng.nodes if n.bl_idname == "GeometryNodeDeleteGeometry")
    delete.mode = "ALL"  # as version 1 made it
    ng["procage_hide"] = 1
    assert runtime.hide_ready(obj)
    scene = bpy.context.scene
    scene.frame_set(3)
    me = obj.data
    hidden = np.zeros(len(me.polygons), bool)
    me.attributes[runtime.HIDDEN_ATTR].data.foreach_get("value", hidden)
    old = _face_keys(_evaluated(obj))
    runtime.ensure_hide_modifier(obj)
    assert bpy.data.node_groups[runtime.HIDE_GROUP]["procage_hide"] == runtime.HIDE_VERSION
    assert obj.modifiers[runtime.HIDE_MODIFIER].node_group == bpy.data.node_groups[runtime.HIDE_GROUP]
    np.testing.assert_array_equal(_face_keys(_evaluated(obj)), old)
    np.testing.assert_array_equal(old, _face_keys(me, ~hidden))


def test_write_changed_skips_only_what_blender_holds_already(blender):
    bridge = blender.mod("procage_addon.bridge")
    me = bpy.data.meshes.new("writes")
    me.vertices.add(5)
    writes = []
    real = bridge._write
    bridge._write = lambda m, name, *a: writes.append(name) or real(m, name, *a)
    try:
        a = np.arange(5, dtype=np.float32)
        a.flags.writeable = False
        assert bridge.write_changed(me, "x", a, "FLOAT", "POINT")
        assert not bridge.write_changed(me, "x", a, "FLOAT", "POINT")  # the same read-only array: not written
        assert bridge.write_changed(me, "x", a.copy(), "FLOAT", "POINT")  # equal values, another array: written
        b = np.arange(5, dtype=np.float32)  # an array that may change in place: always written
        assert bridge.write_changed(me, "x", b, "FLOAT", "POINT")
        b[0] = 7.0
        assert bridge.write_changed(me, "x", b, "FLOAT", "POINT")
        assert bridge.read_point_float(me, "x")[0] == 7.0
        assert bridge.write_changed(me, "x", a, "FLOAT", "POINT")
        bridge.write_attribute(me, "x", a + 1, "FLOAT", "POINT")  # another write of the name
        assert bridge.write_changed(me, "x", a, "FLOAT", "POINT")
        np.testing.assert_array_equal(bridge.read_point_float(me, "x"), a)
        me.attributes.remove(me.attributes["x"])  # gone: written again
        assert bridge.write_changed(me, "x", a, "FLOAT", "POINT")
        assert bridge.read_point_float(me, "x") is not None
        bridge.forget_kept(me)
        assert bridge.write_changed(me, "x", a, "FLOAT", "POINT")
        assert writes == ["x"] * 9  # every write but the one skipped (write_attribute writes once too)
    finally:
        bridge._write = real
        bpy.data.meshes.remove(me)


def test_layers_a_frame_leaves_as_they_were_are_not_written_and_blender_holds_a_fresh_write(blender,
                                                                                            building_with_grid):
    """Scrubbing skips the grid and shell layers a frame did not change (support; runoff, stain and growth here), and
    every attribute then equals what a fresh write of the frame gives, also after a hand-made state, undo and
    a frame that failed."""
    obj = building_with_grid(frames=6)
    name = obj.name
    bridge = blender.mod("procage_addon.bridge")
    handlers = blender.mod("procage_addon.timeline.handlers")
    runtime = blender.mod("procage_addon.timeline.runtime")
    display = blender.mod("procage_addon.timeline.display")
    scene = bpy.context.scene
    scene.frame_set(1)
    writes = []
    real = bridge._write
    bridge._write = lambda m, attr, *a: writes.append((m.name, attr)) or real(m, attr, *a)
    skipped = 0
    try:
        for i, f in enumerate((2, 3, 4, 5, 2, 3)):
            if i == 3:  # a hand-made value on the grid (as the grid tools write it) before the frame change
                assert bpy.ops.procage.transfer_support(input="*", layer="support", value=0.75, mode="set") \
                    == {"FINISHED"}
            if i == 4:  # undo may leave any values: everything is written again
                handlers.procage_undo_post()
            writes.clear()
            last_map = runtime.peek(name).aged_map
            scene.frame_set(f)
            obj = bpy.data.objects[name]
            grid = runtime.grid_object(obj)
            orun = runtime.peek(name)
            if i in (1, 2):  # read from the cache after a frame read from it: the unchanged layers are shared
                assert (grid.data.name, "support") not in writes and (grid.data.name, "stain") not in writes, i
                assert (grid.data.name, "composite") in writes and (obj.data.name, "composite") in writes
                if orun.aged_map is last_map:  # the shell shows the same grid points array: nothing gathered again
                    assert (obj.data.name, "growth") not in writes
                    skipped += 1
            if i in (3, 4):
                assert (grid.data.name, "support") in writes
            if i == 4:
                assert (obj.data.name, "growth") in writes
            if i == 5:
                handlers.show_failure(scene, obj, RuntimeError("test"))
                assert handlers.show_frame(scene, obj, force=True)
            got = (mesh_attributes(obj.data), mesh_attributes(grid.data))
            orun = runtime.peek(name)
            bridge.forget_kept()
            display.forget_written(None)
            display._CARRIED.clear()
            orun.aged_cache.clear()
            orun.aged_cache_bytes = 0
            assert handlers.show_frame(scene, obj, force=True)
            fresh = (mesh_attributes(obj.data), mesh_attributes(grid.data))
            for g, h in zip(got, fresh):
                assert sorted(g) == sorted(h), f
                for k in h:
                    assert np.array_equal(g[k].view(np.uint8), h[k].view(np.uint8)), f"frame {f}: {k}"
    finally:
        bridge._write = real
    assert skipped >= 1  # the shell's unchanged growth was seen not written
