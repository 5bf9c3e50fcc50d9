"""Bake to native: after the bake the file plays the aged frames back with Blender's own data — in a Blender without
the extension (a fresh profile, nothing installed), frame N shows the building's frame N: the same points, the same
positions and the same layers."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

PLAYBACK = r"""
import json, sys
import bpy
import numpy as np

path, name, frames, out = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), sys.argv[4]
bpy.ops.wm.open_mainfile(filepath=path)
assert not [m for m in sys.modules if "procage" in m], "ProcAge is loaded"
assert not hasattr(bpy.types.Object, "procage"), "ProcAge is registered"
scene = bpy.context.scene
got = {}
for f in frames:
    scene.frame_set(f)
    ev = bpy.data.objects[name].evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.data
    pts = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", pts)
    layers = {}
    for k in ("composite", "rain", "shield", "support"):
        a = me.attributes.get(k)
        if a is not None and a.domain == "POINT":
            v = np.empty(len(me.vertices), np.float32)
            a.data.foreach_get("value", v)
            layers[k] = v.tolist()
    got[str(f)] = {"points": pts.tolist(), "faces": len(me.polygons), "layers": layers,
                   "materials": [m.name for m in me.materials if m is not None]}
json.dump(got, open(out, "w"))
"""


def _shown(obj) -> dict:
    """The evaluated mesh of ``obj`` now: points (P, 3) float32, face count, the POINT float layers."""
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.data
    pts = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", pts)
    layers = {}
    for k in ("composite", "rain"):
        v = np.empty(len(me.vertices), np.float32)
        me.attributes[k].data.foreach_get("value", v)
        layers[k] = v
    return {"points": pts.reshape(-1, 3), "faces": len(me.polygons), "layers": layers}


def test_the_native_bake_plays_back_without_the_extension(blender, building_with_grid, tmp_path):
    nb = blender.mod("procage_addon.ops.native_bake")
    runtime = blender.mod("procage_addon.timeline.runtime")
    obj = building_with_grid(4, cell_size=0.25)
    name, grid_name = obj.name, obj.procage.grid
    scene = bpy.context.scene
    expected = {}
    for f in (1, 2, 4):
        scene.frame_set(f)
        expected[f] = _shown(bpy.data.objects[name])
    assert expected[1]["faces"] != expected[4]["faces"] or not np.array_equal(expected[1]["points"],
                                                                              expected[4]["points"])
    grid_layers = {}
    scene.frame_set(2)
    grid = bpy.data.objects[grid_name]
    for k in ("shield", "support"):
        grid_layers[k] = np.empty(len(grid.data.vertices), np.float32)
        grid.data.attributes[k].data.foreach_get("value", grid_layers[k])
    bpy.context.view_layer.objects.active = bpy.data.objects[name]
    scene.frame_set(3)
    assert bpy.ops.procage.bake_native(frame_start=1, frame_end=4) == {"FINISHED"}
    assert scene.frame_current == 3  # the current frame is left as it was
    out = nb.output_of(bpy.data.objects[name])
    assert out is not None and out.get("procage_native_frames") is not None
    assert tuple(out["procage_native_frames"]) == (1, 4)
    assert out.procage.role == "NONE" and out.name not in runtime.source_names(scene)
    b = bpy.data.objects[name]
    assert b.hide_render and b.hide_viewport and bpy.data.objects[grid_name].hide_render
    coll = out.modifiers[nb.MODIFIER].node_group.interface.items_tree["Frames"].identifier
    frames = out.modifiers[nb.MODIFIER][coll]
    assert sorted(o.name for o in frames.objects) == [f"{f:06d} {name}" for f in (1, 2, 3, 4)]
    assert not any(frames.name in c.children for c in [scene.collection, *bpy.data.collections])
    # with the extension still on, the handler leaves the output alone: frame 2 is the building's frame 2
    scene.frame_set(2)
    now = _shown(out)
    np.testing.assert_array_equal(now["points"], expected[2]["points"])
    path = str(tmp_path / "native.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)

    res = tmp_path / "played.json"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "no-extension-profile"))
    proc = subprocess.run([sys.executable, "-c", PLAYBACK, path, out.name, json.dumps([2, 4, 1, 0, 9]), str(res)],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    played = json.loads(res.read_text())
    for f, want in ((2, expected[2]), (4, expected[4]), (1, expected[1]), (0, expected[1]), (9, expected[4])):
        got = played[str(f)]
        pts = np.asarray(got["points"], np.float32).reshape(-1, 3)
        assert pts.shape == want["points"].shape, f"frame {f}"
        np.testing.assert_array_equal(pts, want["points"], err_msg=f"frame {f}")
        assert got["faces"] == want["faces"]
        for k in ("composite", "rain"):
            np.testing.assert_array_equal(np.asarray(got["layers"][k], np.float32), want["layers"][k])
        assert got["materials"], "the frame's materials"
    # shield and support come from the grid: every value a grid point of that frame holds
    for k in ("shield", "support"):
        vals = np.asarray(played["2"]["layers"][k], np.float32)
        assert vals.size == expected[2]["points"].shape[0]
        assert np.isin(vals, grid_layers[k]).all(), k


def test_a_second_bake_replaces_the_frames(blender, building_with_grid):
    nb = blender.mod("procage_addon.ops.native_bake")
    obj = building_with_grid(3, cell_size=0.3)
    out = nb.bake_native(bpy.context, obj, 1, 3)
    name, out_name = obj.name, out.name
    n_meshes = len(bpy.data.meshes)
    first = bpy.data.meshes[f"{3:06d} {name}"]
    before = (len(first.vertices), len(first.polygons), [tuple(v.co) for v in first.vertices[:50]])
    bpy.data.objects[name].hide_set(True)  # hidden by hand as well (H)
    again = nb.bake_native(bpy.context, bpy.data.objects[name], 2, 3)  # the building is hidden now
    second = bpy.data.meshes[f"{3:06d} {name}"]
    assert (len(second.vertices), len(second.polygons), [tuple(v.co) for v in second.vertices[:50]]) == before
    assert again.name == out_name and len([o for o in bpy.data.objects if o.get(nb.OWNER_PROP) == name]) == 1
    ident = again.modifiers[nb.MODIFIER].node_group.interface.items_tree["Frames"].identifier
    frames = again.modifiers[nb.MODIFIER][ident]
    assert sorted(o.name for o in frames.objects) == [f"{f:06d} {name}" for f in (2, 3)]
    assert len(bpy.data.meshes) == n_meshes - 1  # frame 1's mesh is gone, nothing else is left behind
    assert tuple(again["procage_native_frames"]) == (2, 3)
    with pytest.raises(blender.mod("core.errors").ProcAgeError, match="empty frame range"):
        nb.bake_native(bpy.context, bpy.data.objects[name], 3, 2)


def test_bake_to_native_is_refused_without_a_building(blender):
    bpy.ops.mesh.primitive_cube_add()
    assert not bpy.ops.procage.bake_native.poll()


def test_batch_bakes_to_native_and_saves(tmp_path):
    blend = tmp_path / "native.blend"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    batch = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                         "procage_addon", "batch.py")
    r = subprocess.run([sys.executable, batch, "--frames", "1-2", "--cell-size", "0.3", "--bake-native",
                        "--save", str(blend)], capture_output=True, text=True, timeout=600, cwd=str(tmp_path),
                       env=env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "native bake" in r.stdout and "frames 1–2 in" in r.stdout
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    outs = [o for o in bpy.data.objects if o.get("procage_native_frames") is not None]
    assert len(outs) == 1 and tuple(outs[0]["procage_native_frames"]) == (1, 2)
    bpy.ops.wm.read_homefile(use_empty=True)


def test_after_the_bake_the_native_object_stands_for_its_building(blender, building_with_grid):
    nb = blender.mod("procage_addon.ops.native_bake")
    panels = blender.mod("procage_addon.ui.panels")
    obj = building_with_grid(2, cell_size=0.3)
    name = obj.name
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.procage.bake_native(frame_start=1, frame_end=2) == {"FINISHED"}
    out = bpy.context.view_layer.objects.active
    assert out is nb.output_of(bpy.data.objects[name]) and out.select_get()
    assert panels.building_of(out) == bpy.data.objects[name]  # the panels show the building's stack
    assert bpy.ops.procage.bake_native.poll()  # baked again from the native object
    assert bpy.ops.procage.bake_native(frame_start=1, frame_end=1) == {"FINISHED"}
    assert tuple(nb.output_of(bpy.data.objects[name])["procage_native_frames"]) == (1, 1)


def test_a_building_drawn_nowhere_is_not_aged_and_show_building_draws_the_current_frame(blender, building_with_grid):
    nb = blender.mod("procage_addon.ops.native_bake")
    handlers = blender.mod("procage_addon.timeline.handlers")
    aged = blender.mod("procage_addon.timeline.aged")
    obj = building_with_grid(3, cell_size=0.3)
    name = obj.name
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.procage.bake_native(frame_start=1, frame_end=3) == {"FINISHED"}
    calls = []
    real = aged.aged_frame
    aged.aged_frame = lambda orun, state, frame: calls.append(frame) or real(orun, state, frame)
    try:
        bpy.context.scene.frame_set(2)  # the native object plays it; the hidden building ages nothing
        bpy.context.scene.frame_set(3)
        assert calls == [] and bpy.data.objects[name].hide_viewport
        assert bpy.ops.procage.show_building() == {"FINISHED"}  # from the native object, active after the bake
        assert not bpy.data.objects[name].hide_viewport
        assert calls == [3] and handlers.runtime.peek(name).shown["frame"] == 3
        bpy.context.scene.frame_set(2)
        assert calls == [3, 2]
    finally:
        aged.aged_frame = real
    assert bpy.ops.procage.show_building() == {"FINISHED"}
    assert bpy.data.objects[name].hide_viewport and nb.output_of(bpy.data.objects[name]) is not None
