"""The headless batch script end to end, in a subprocess through the bpy module (kept small)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BATCH = os.path.join(ROOT, "procage_addon", "batch.py")


def _run(args, tmp_path, timeout=600):
    env = dict(os.environ)
    env["BLENDER_USER_RESOURCES"] = str(tmp_path / "user")
    return subprocess.run([sys.executable, BATCH, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=str(tmp_path), env=env)


def test_batch_default_building_render_export_save_then_reopen(tmp_path):
    blend = tmp_path / "aged.blend"
    usd = tmp_path / "aged.usda"
    frames = tmp_path / "frames"
    r = _run(["--frames", "1-3", "--cell-size", "0.25", "--render", str(frames), "--resolution", "32x24",
              "--samples", "2", "--export", str(usd), "--save", str(blend)], tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "frame 3/3" in r.stdout
    assert sorted(os.listdir(frames)) == ["frame_0001.png", "frame_0002.png", "frame_0003.png"]
    text = usd.read_text()
    for layer in ("rain", "shield", "support", "composite"):
        assert f"primvars:{layer}" in text, layer
    assert blend.is_file()
    # the unsaved default scene caches in a temporary folder and says so; saving takes the frames along
    assert "not saved" in r.stdout
    manifests = list((tmp_path / "procage_cache").glob("*/manifest.json"))
    assert len(manifests) == 1 and json.loads(manifests[0].read_text())["frames"].keys() >= {"1", "2", "3"}

    # reopen the saved file: the building is found, aged further, exported as glTF with the attributes
    glb = tmp_path / "aged.glb"
    r2 = _run(["--blend", str(blend), "--frames", "1-4", "--export", str(glb)], tmp_path)
    assert r2.returncode == 0, r2.stdout[-3000:] + r2.stderr[-3000:]
    assert "frame 4/4" in r2.stdout and "adding the default building" not in r2.stdout
    data = glb.read_bytes()
    assert data[:4] == b"glTF"
    n = int.from_bytes(data[12:16], "little")
    doc = json.loads(data[20:20 + n])
    names = {k for m in doc["meshes"] for p in m["primitives"] for k in p["attributes"]}
    assert {"_RAIN", "_COMPOSITE"} <= names
    assert json.loads(manifests[0].read_text())["frames"].keys() >= {"1", "2", "3", "4"}


def test_batch_reports_bad_frames_without_a_traceback(tmp_path):
    r = _run(["--frames", "9-3"], tmp_path, timeout=300)
    assert r.returncode != 0
    assert "--frames" in r.stderr and "Traceback" not in r.stderr


def test_render_never_replaces_earlier_frames_by_surprise(tmp_path):
    out = tmp_path / "frames"
    out.mkdir()
    (out / "frame_0001.png").write_bytes(b"an earlier render")
    args = ["--frames", "1-1", "--render", str(out), "--resolution", "32x24", "--samples", "1", "--cell-size", "0.3"]
    r = _run(args, tmp_path, timeout=300)
    assert r.returncode == 2 and "--overwrite" in r.stderr and "frame_0001.png" in r.stderr
    assert (out / "frame_0001.png").read_bytes() == b"an earlier render"
    r = _run(args + ["--overwrite"], tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (out / "frame_0001.png").read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "a_file").write_text("x")
    r = _run(["--frames", "1-1", "--render", str(tmp_path / "a_file")], tmp_path, timeout=300)
    assert r.returncode == 2 and "a file, not a folder" in r.stderr and "Traceback" not in r.stderr


def test_batch_frames_are_bounded(tmp_path):
    r = _run(["--frames", "1-99999999999999999999"], tmp_path, timeout=300)
    assert r.returncode == 2 and "--frames" in r.stderr and "Traceback" not in r.stderr
