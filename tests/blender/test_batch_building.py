"""The headless batch on a real building (``--building``) and its exit codes when a frame fails, in subprocesses
through the bpy module: 0 success, 2 a user error, 1 an internal error; a failed frame is never rendered."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BATCH = os.path.join(ROOT, "procage_addon", "batch.py")
CITY = "/work/shared/data/cityjson"
ROTTERDAM = os.path.join(CITY, "rotterdam_one.json")

# runs batch.py as its __main__ after patching the aging of the package it loads (the injected internal error)
FAILING = """
import importlib.util, os, runpy, sys
spec = importlib.util.spec_from_file_location("procage_batch_entry", {batch!r})
entry = importlib.util.module_from_spec(spec)
spec.loader.exec_module(entry)
root = entry.find_package()
aging = importlib.import_module(root.__name__ + ".core.aging")
real = aging.age_model
def age_model(*args, frame=0, **kwargs):
    if frame >= 2:
        raise ZeroDivisionError("injected aging failure")
    return real(*args, frame=frame, **kwargs)
aging.age_model = age_model
sys.argv = [{batch!r}, *sys.argv[1:]]
runpy.run_path({batch!r}, run_name="__main__")
"""


def _run(args, tmp_path, script=None, timeout=600):
    env = dict(os.environ)
    env["BLENDER_USER_RESOURCES"] = str(tmp_path / "user")
    cmd = [sys.executable, BATCH] if script is None else [sys.executable, str(script)]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=timeout, cwd=str(tmp_path),
                          env=env)


needs_city = pytest.mark.skipif(not os.path.isfile(ROTTERDAM), reason="shared CityJSON files not present")


@needs_city
def test_batch_ages_a_cityjson_building_in_an_empty_scene_and_renders_it(tmp_path):
    frames = tmp_path / "frames"
    blend = tmp_path / "city.blend"
    r = _run(["--building", ROTTERDAM, "--frames", "1-2", "--cell-size", "0.25", "--render", str(frames),
              "--resolution", "32x24", "--samples", "1", "--save", str(blend)], tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "frame 2/2" in r.stdout and "adding the default building" not in r.stdout
    assert sorted(os.listdir(frames)) == ["frame_0001.png", "frame_0002.png"]
    # the saved scene: the building made ageable (no startup cube), a camera and a light, the fitted stack
    probe = tmp_path / "probe.py"
    probe.write_text(
        "import bpy, importlib.util\n"
        f"spec = importlib.util.spec_from_file_location('entry', {BATCH!r})\n"
        "entry = importlib.util.module_from_spec(spec)\nspec.loader.exec_module(entry)\n"
        "entry._ensure_registered(entry.find_package())\n"
        f"bpy.ops.wm.open_mainfile(filepath={str(blend)!r})\n"
        "obs = {o.name: o for o in bpy.data.objects}\n"
        "b = obs['rotterdam_one']\n"
        "print('OBJECTS', sorted(o.type for o in obs.values()))\n"
        "print('CUBE', 'Cube' in obs)\n"
        "print('SOURCE', b.procage.source, b.procage.role, bool(b.procage.source_mesh))\n"
        "print('NODES', [n.type for n in b.procage.nodes])\n"
        "print('CAMERA', bpy.context.scene.camera is not None)\n"
        "import os\nos._exit(0)\n")
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    p = subprocess.run([sys.executable, str(probe)], capture_output=True, text=True, timeout=300, env=env,
                       cwd=str(tmp_path))
    out = p.stdout
    assert "CUBE False" in out and "CAMERA True" in out, out + p.stderr[-2000:]
    assert "SOURCE MESH BUILDING True" in out
    assert "'LIGHT'" in out and "'CAMERA'" in out
    nodes = next(line for line in out.splitlines() if line.startswith("NODES"))
    assert "subdivide_grid" in nodes and "material" in nodes and "deepening" in nodes


def test_batch_bad_building_file_exits_2_naming_it(tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text('{"type": "CityJSON", ')
    r = _run(["--building", str(bad), "--frames", "1-2"], tmp_path)
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr[-2000:]
    assert "broken.json" in r.stderr and "Traceback" not in r.stderr
    r = _run(["--building", str(tmp_path / "missing.obj"), "--frames", "1-2"], tmp_path)
    assert r.returncode == 2 and "missing.obj" in r.stderr


def test_batch_frame_failing_inside_exits_1_naming_the_frame_and_renders_nothing_for_it(tmp_path):
    script = tmp_path / "failing_batch.py"
    script.write_text(FAILING.format(batch=BATCH))
    frames = tmp_path / "frames"
    r = _run(["--frames", "1-3", "--cell-size", "0.3", "--render", str(frames), "--resolution", "16x12",
              "--samples", "1"], tmp_path, script=script)
    assert r.returncode == 1, r.stdout[-3000:] + r.stderr[-3000:]
    assert "frame 2 failed: ZeroDivisionError: injected aging failure" in r.stderr
    assert sorted(os.listdir(frames)) == ["frame_0001.png"]  # frame 2 is not rendered as "frame 2"
    assert "rendered frame 2" not in r.stdout


def test_batch_ages_a_toml_preset_and_an_obj_building(tmp_path):
    preset = os.path.join(ROOT, "presets", "buildings", "shed_house.toml")
    r = _run(["--building", preset, "--frames", "1-2", "--cell-size", "0.3"], tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "frame 2/2" in r.stdout and "aged shed_house" in r.stdout
    obj = tmp_path / "block.obj"  # a 4 x 3 x 3 m box without materials: walls, roof and ground by normals
    corners = [(x, y, z) for z in (0, 3) for y in (0, 3) for x in (0, 4)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in corners) +
                   "".join("f " + " ".join(map(str, f)) + "\n" for f in faces))
    r = _run(["--building", str(obj), "--frames", "1-2", "--cell-size", "0.25"], tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "frame 2/2" in r.stdout and "aged block" in r.stdout
