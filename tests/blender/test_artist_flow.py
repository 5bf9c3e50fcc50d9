"""The artist's flow, through the operators only: Add › Mesh › ProcAge Building (mudbrick house) →
Subdivide Grid → Bake frames 1–20 → scrub. The layers follow the frame, they change over time, and they
are what the headless ``python -m core simulate`` gives for the same scenario and seed."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCENARIO = "general_degradation"
MEANS = ("composite", "rain", "shield", "support")


def _cli_stats(tmp_path, frames: int, seed: int) -> dict:
    stats = tmp_path / "stats.json"
    proc = subprocess.run(
        [sys.executable, "-m", "core", "simulate", os.path.join("presets", "scenarios", f"{SCENARIO}.toml"),
         "--frames", str(frames), "--seed", str(seed), "--stats", str(stats)],
        cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with open(stats, encoding="utf-8") as fh:
        return json.load(fh)


def _group_means(grid, values: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Per grid symbol: points and the float64 means of the layers (as core.run.frame_stats takes them)."""
    out = {}
    for i, name in enumerate(grid.symbols):
        mask = grid.symbol == i
        if mask.any():
            out[name] = {"points": int(mask.sum()),
                         **{k: float(values[k][mask].astype(np.float64).mean()) for k in MEANS}}
    return out


def test_add_grid_bake_scrub_equals_the_headless_run(blender, tmp_path, building_with_grid, grid_layers):
    obj = building_with_grid(save="artist.blend", preset="mudbrick_house")
    name = obj.name
    runtime = blender.mod("procage_addon.timeline.runtime")
    grid_obj = runtime.grid_object(obj)
    assert grid_obj is not None and grid_obj.procage.role == "GRID"
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 20
    assert bpy.ops.procage.bake("INVOKE_DEFAULT") == {"FINISHED"}  # background mode: synchronous
    obj = bpy.data.objects[name]
    assert runtime.cache_status(obj)["text"] == "frames 1–20 cached"

    first, _five = grid_layers.revisit(obj, 10, 5)

    # the headless run of the same scenario and seed: per-symbol means of frame 10 agree
    seed = obj.procage.seed
    stats = _cli_stats(tmp_path, 20, seed)
    assert stats["seed"] == seed and stats["points"] == len(grid_obj.data.vertices)
    grid = runtime.get(obj).run.grid
    assert grid.n == len(grid_obj.data.vertices)
    ref = next(f for f in stats["frames"] if f["frame"] == 10)
    got = _group_means(grid, first)
    assert set(got) == set(ref["groups"])
    for sym, g in got.items():
        assert g["points"] == ref["groups"][sym]["points"], sym
        for k in MEANS:
            assert g[k] == pytest.approx(ref["groups"][sym][k], rel=1e-6, abs=1e-7), (sym, k)
    destroyed = float(np.mean(first["composite"] >= 1.0))
    assert destroyed == pytest.approx(ref["all"]["destroyed"], abs=1e-12)

    # the layers change over time: frame 20 is more corroded than frame 1
    one = grid_layers(obj, 1)
    twenty = grid_layers(obj, 20)
    assert float(twenty["composite"].mean()) > float(one["composite"].mean())
    assert float(twenty["composite"].mean()) == pytest.approx(stats["frames"][19]["all"]["composite"], rel=1e-6)
    assert float(one["composite"].mean()) == pytest.approx(stats["frames"][0]["all"]["composite"], rel=1e-6)


def test_bake_warns_when_no_step_would_change_anything(blender, building_with_grid, capfd):
    obj = building_with_grid(save="static.blend", preset="mudbrick_house", scenario="none", cell_size=0.25)
    capfd.readouterr()
    assert bpy.ops.procage.bake(frame_start=1, frame_end=3) == {"FINISHED"}
    out = capfd.readouterr()
    bake = blender.mod("procage_addon.timeline.bake")
    assert bake.NO_SIMULATION == "no simulation step in the pipeline: nothing will change"
    assert f"{obj.name}: {bake.NO_SIMULATION}" in out.out + out.err
    # the Cache panel says so too
    log: list = []

    class Layout:
        def __getattr__(self, attr):
            def call(*args, **kwargs):
                log.append((attr, kwargs.get("text", args[0] if args else "")))
                return Layout()

            return call

        def __setattr__(self, attr, value):
            pass

    bake.draw_cache(Layout(), bpy.context, obj)
    assert ("label", bake.NO_SIMULATION) in log
    # with the scenario's steps the same bake does not warn
    bpy.ops.wm.read_homefile(use_empty=True)
    obj = building_with_grid(save="aging.blend", preset="mudbrick_house", cell_size=0.25)
    capfd.readouterr()
    assert bpy.ops.procage.bake(frame_start=1, frame_end=2) == {"FINISHED"}
    out = capfd.readouterr()
    assert bake.NO_SIMULATION not in out.out + out.err
    assert bake.simulation_warning(obj) == ""
