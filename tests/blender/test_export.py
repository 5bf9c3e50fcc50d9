"""Animated export: the baked frames as USD time samples (points and layer primvars read back per frame), a folder of
PLY files per frame, a clear error where the exporter is missing, and Apply Aging at Frame."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BATCH = os.path.join(ROOT, "procage_addon", "batch.py")


def _samples(text: str, prop: str) -> dict[float, str]:
    """``{time: value text}`` of the first ``prop.timeSamples`` block of a usda text."""
    m = re.search(re.escape(prop) + r"\.timeSamples = \{(.*?)\n\s*\}", text, re.S)
    assert m, f"{prop} has no time samples"
    return {float(t): v for t, v in re.findall(r"\n\s*([0-9.]+): (.*)", m.group(1))}


def test_the_baked_frames_export_as_usd_time_samples(m, blender, building_with_grid, tmp_path):
    export = blender.mod("procage_addon.headless.export")
    if not export.has_exporter("usd"):
        pytest.skip("this bpy has no USD exporter")
    obj = building_with_grid(4, cell_size=0.25)
    scene = bpy.context.scene
    scene.frame_set(2)
    before = (scene.frame_start, scene.frame_end, scene.frame_current)
    path = export.export_animation(bpy.context, [obj], (1, 4), str(tmp_path / "aged.usda"))
    text = open(path, encoding="utf-8").read()
    assert (scene.frame_start, scene.frame_end, scene.frame_current) == before  # the scene is left as it was
    assert not bpy.data.objects[obj.procage.grid].modifiers
    grid_text = text[text.index(f"def Mesh \"{obj.procage.grid.replace(' ', '_')}\""):]
    comp = _samples(grid_text, "primvars:composite")
    assert sorted(comp) == [1.0, 2.0, 3.0, 4.0]
    assert len(set(comp.values())) > 1  # the layers change over the frames
    pts = _samples(text, "point3f[] points")
    assert len(pts) == 4 and len(set(pts.values())) > 1  # the aged building moves
    first = np.array([float(x) for x in re.findall(r"[-0-9.e]+", comp[1.0])], np.float32)
    grid = bpy.data.objects[obj.procage.grid]
    scene.frame_set(1)
    np.testing.assert_allclose(np.sort(first), np.sort(m.bridge.read_point_float(grid.data, "composite")),
                               rtol=1e-5, atol=1e-6)


def test_a_folder_export_writes_a_ply_per_frame(m, blender, building_with_grid, tmp_path):
    export = blender.mod("procage_addon.headless.export")
    meshio = blender.mod("core.meshio")
    obj = building_with_grid(3, cell_size=0.25)
    assert export.is_sequence(str(tmp_path / "seq") + "/") and not export.is_sequence("x/aged.usdc")
    outs = export.export_sequence([obj], (1, 3), str(tmp_path / "seq"))
    assert [os.path.basename(p) for p in outs] == [f"{obj.name}_{f:04d}.ply" for f in (1, 2, 3)]
    meshes = [meshio.read_ply(p) for p in outs]
    assert all(mm.n_faces > 0 and "wall" in mm.symbols for mm in meshes)
    assert meshes[0].n_faces != meshes[2].n_faces or not np.array_equal(meshes[0].points, meshes[2].points)


def test_a_missing_exporter_is_a_clear_error(m, blender, building_with_grid, tmp_path, monkeypatch):
    export = blender.mod("procage_addon.headless.export")
    obj = building_with_grid(1, cell_size=0.25)
    monkeypatch.setattr(export, "has_exporter", lambda kind: False)
    with pytest.raises(m.errors.ProcAgeError, match=r"no USD exporter .*--export DIR/"):
        export.export_animation(bpy.context, [obj], (1, 1), str(tmp_path / "a.usdc"))
    with pytest.raises(m.errors.ProcAgeError, match="no glTF exporter"):
        export.export_frame(bpy.context, [obj], str(tmp_path / "a.glb"))
    with pytest.raises(m.errors.ProcAgeError, match="no USD exporter"):  # the batch asks before it ages
        export.check_target(str(tmp_path / "a.usdc"))
    export.check_target(str(tmp_path / "seq") + "/")  # a folder needs no exporter
    with pytest.raises(m.errors.ProcAgeError, match="expected a .glb"):
        export.check_target(str(tmp_path / "a.abc"))


def test_batch_exports_an_animation_and_a_sequence(tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    r = subprocess.run([sys.executable, BATCH, "--frames", "1-3", "--cell-size", "0.25", "--export",
                        str(tmp_path / "out" / "aged.usdc")], capture_output=True, text=True, timeout=600,
                       cwd=str(tmp_path), env=env)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "as USD time samples" in r.stdout and (tmp_path / "out" / "aged.usdc").stat().st_size > 0
    r = subprocess.run([sys.executable, BATCH, "--frames", "1-2", "--cell-size", "0.25", "--export",
                        str(tmp_path / "seq") + "/"], capture_output=True, text=True, timeout=600,
                       cwd=str(tmp_path), env=env)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert sorted(os.listdir(tmp_path / "seq")) == ["general_degradation_0001.ply", "general_degradation_0002.ply"]


def test_apply_aging_at_frame_makes_a_plain_mesh(m, blender, building_with_grid):
    obj = building_with_grid(3, cell_size=0.25)
    scene = bpy.context.scene
    scene.frame_set(3)
    bpy.context.view_layer.objects.active = obj
    shown = len(obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.polygons)
    assert bpy.ops.procage.apply_aging() == {"FINISHED"}
    new = bpy.context.active_object
    assert new is not obj and new.name.endswith("Aged 3") and new.procage.role == "NONE"
    assert not new.modifiers and len(new.data.polygons) == shown and len(new.data.materials) == len(obj.data.materials)
    assert new.data.attributes.get("composite") is not None
    assert obj.hide_get() and not new.hide_get()
    scene.frame_set(1)  # the copy does not follow the timeline
    assert len(new.data.polygons) == shown
    # the Display panel offers both
    hooks = blender.mod("procage_addon.ui.hooks")
    assert hooks.hook("display").__name__ == "draw_display"
