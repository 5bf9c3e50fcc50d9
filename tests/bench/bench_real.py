"""Real buildings: every shared CityJSON file aged at 0.1 m with the general scenario (``--building``).

Per file (the whole file: delft.json's 160 buildings fit in memory and take a few minutes):

- the core, as ``python -m core simulate --building FILE --cell-size 0.1`` runs it: grid points, the grid build
  (``subdivide_grid`` on the imported model, timed on its own), the first simulated frame (rain shadow map cold)
  and the mean of the next frames, each also as a ratio to a plain copy of the four layers of the frame measured
  in the same run (as ``bench_core`` does: ``*_vs_copy``);
- Blender, through the add-on as ``batch.py --building`` makes the object: BAKED frames baked, then scrubbed
  back and forth — the mean first-visit and revisit frame times (and frames/s; also their medians: on a shared
  machine a first visit sometimes stalls on fresh memory) of the frame handler, against
  loading one frame from the cache alone (same run); the median CPU time of the process per first visit and per
  revisit (``*_cpu_median_s``: what the frame costs, whatever else the shared machine runs); the aged shell's faces
  per grid point (and per face of the imported model).

``run()`` returns ``{"real": {"<file stem>_<figure>": value, ...}}`` for ``out/bench.json``.
"""

from __future__ import annotations

import glob
import importlib
import importlib.util
import os
import statistics
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
CITY = os.environ.get("PROCAGE_CITYJSON", "/work/shared/data/cityjson")
SCENARIO = os.path.join(ROOT, "presets", "scenarios", "general_degradation.toml")
CELL = 0.1
SIM_FRAMES = 6  # frame 1 (cold) and 5 more
BAKED = 20  # frames baked before scrubbing
PASSES = 2
TARGET_FIRST_FPS = 30.0  # at 2.5e5 grid points
TARGET_REVISIT_FPS = 60.0
TARGET_POINTS = 250_000
TARGET_FILE = "delft_1b"
"""The file scrubbed again at the cell size that gives it :data:`TARGET_POINTS` grid points (the targets' size)."""


def _copy_s(state, repeat: int = 5) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        _ = [getattr(state, k).copy() for k in ("rain", "shield", "support", "composite")]
        best = min(best, time.perf_counter() - t0)
    return best


def core_figures(path: str) -> dict:
    """Grid and simulation figures of ``path`` in the core (no Blender)."""
    from core.grid import subdivide_grid
    from core.scenario import open_scenario

    t0 = time.perf_counter()
    run = open_scenario(SCENARIO, building=path, cell_size=CELL)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    grid = subdivide_grid(run.model.mesh, run.pipeline.stage("grid")[-1].params)
    grid_s = time.perf_counter() - t0
    assert grid.n == run.grid.n
    del grid
    state = run.state(0)
    t0 = time.perf_counter()
    state = run.state(1)
    first_s = time.perf_counter() - t0
    steps = []
    for f in range(2, SIM_FRAMES + 1):
        t0 = time.perf_counter()
        state = run.state(f)
        steps.append(time.perf_counter() - t0)
    frame_s = statistics.fmean(steps)
    copy_s = _copy_s(state)
    return {"points": int(run.grid.n), "model_faces": int(run.model.mesh.n_faces), "setup_s": setup_s,
            "grid_build_s": grid_s, "grid_build_per_point_us": grid_s / max(run.grid.n, 1) * 1e6,
            "grid_build_vs_copy": grid_s / copy_s,
            "first_frame_s": first_s, "frame_s": frame_s, "copy_s": copy_s, "frame_vs_copy": frame_s / copy_s,
            "first_frame_vs_copy": first_s / copy_s}


def _package():
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="procage-bench-user-"))
    spec = importlib.util.spec_from_file_location("procage_bench_batch_real",
                                                  os.path.join(ROOT, "procage_addon", "batch.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    root = mod.find_package()
    mod._ensure_registered(root)
    return root.__name__


def scrub_figures(pkg: str, path: str, workdir: str, baked: int = BAKED, passes: int = PASSES,
                  profile: str | None = None, cell: float = CELL) -> dict:
    """Blender figures of ``path``: the building made as ``batch.py --building`` makes it, ``baked`` frames baked,
    then scrubbed back and forth ``passes`` times. ``profile`` (a .prof path): cProfile of the first visits."""
    import bpy

    batch = importlib.import_module(f"{pkg}.procage_addon.headless.batch")
    bake = importlib.import_module(f"{pkg}.procage_addon.timeline.bake")
    handlers = importlib.import_module(f"{pkg}.procage_addon.timeline.handlers")
    runtime = importlib.import_module(f"{pkg}.procage_addon.timeline.runtime")
    bpy.ops.wm.read_homefile(use_empty=True)
    stem = os.path.splitext(os.path.basename(path))[0].replace(".", "_")
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(workdir, f"real_{stem}.blend"))
    ctx = bpy.context
    obj = batch.make_file_building(ctx, path, "general_degradation", cell_size=cell)
    name = obj.name
    batch.ensure_grid(ctx, obj)
    orun = runtime.get(bpy.data.objects[name])
    bake.bake_frames(bpy.data.objects[name], 1, baked, say=None)
    scene = ctx.scene
    t0 = time.perf_counter()
    scene.frame_set(1)
    first_frame_s = time.perf_counter() - t0
    frames = list(range(1, baked + 1))
    order: list[int] = []
    for _ in range(passes):
        order += frames[1:] + frames[::-1][1:]
    cold: list[float] = []
    again: list[float] = []
    cpu: dict[str, list[float]] = {"first": [], "again": []}
    parts: dict[str, dict[str, list[float]]] = {"first": {}, "again": {}}
    seen = {1}
    prof = None
    if profile:
        import cProfile

        prof = cProfile.Profile()
    for f in order:
        kind = "again" if f in seen else "first"
        if prof is not None and kind == "first":
            prof.enable()
        t, c = time.perf_counter(), time.process_time()
        scene.frame_set(f)
        dt = time.perf_counter() - t
        cpu[kind].append(time.process_time() - c)
        if prof is not None and kind == "first":
            prof.disable()
        (again if kind == "again" else cold).append(dt)
        seen.add(f)
        for k, v in handlers.TIMINGS.get(name, {}).items():
            parts[kind].setdefault(k, []).append(v)
    if prof is not None:
        prof.dump_stats(profile)
    loads = []
    for f in frames:
        t = time.perf_counter()
        orun.run.cache.read(f)
        loads.append(time.perf_counter() - t)
    load_s = statistics.median(loads)
    shell = bpy.data.objects[name].data
    first_s, revisit_s = statistics.fmean(cold), statistics.fmean(again)
    n = int(orun.run.grid.n)
    out = {"blender_points": n, "first_visit_s": first_s, "revisit_s": revisit_s,
           "first_visit_median_s": statistics.median(cold), "revisit_median_s": statistics.median(again),
           "first_visit_fps": 1.0 / first_s, "revisit_fps": 1.0 / revisit_s, "first_frame_shown_s": first_frame_s,
           "first_visit_cpu_median_s": statistics.median(cpu["first"]),
           "revisit_cpu_median_s": statistics.median(cpu["again"]),
           "load_s": load_s, "first_visit_vs_load": first_s / load_s, "revisit_vs_load": revisit_s / load_s,
           "shell_faces": len(shell.polygons), "shell_faces_per_point": len(shell.polygons) / max(n, 1),
           "shell_faces_per_model_face": len(shell.polygons) / max(orun.run.model.mesh.n_faces, 1)}
    for kind, tag in (("first", "first_"), ("again", "revisit_")):
        for k, v in parts[kind].items():
            out[tag + k] = statistics.fmean(v)
    runtime.forget()
    return out


def files() -> list[str]:
    """The shared CityJSON files, smallest first."""
    return sorted(glob.glob(os.path.join(CITY, "*.json")), key=os.path.getsize)


def run(only: list[str] | None = None) -> dict:
    """Every shared CityJSON file (or those whose name contains one of ``only``): ``{"real": {...}}``."""
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    doc: dict = {"cell_size": CELL, "scenario": "general_degradation", "baked": BAKED,
                 "target_first_visit_fps_250k": TARGET_FIRST_FPS, "target_revisit_fps": TARGET_REVISIT_FPS}
    paths = [p for p in files() if not only or any(o in os.path.basename(p) for o in only)]
    if not paths:
        print(f"   real: no CityJSON files in {CITY}", flush=True)
        return {"real": doc}
    pkg = _package()
    with tempfile.TemporaryDirectory(prefix="procage-real-") as work:
        for path in paths:
            stem = os.path.basename(path).split(".")[0]
            res = core_figures(path)
            res.update(scrub_figures(pkg, path, work))
            for k, v in res.items():
                doc[f"{stem}_{k}"] = v
            print(f"   real {stem}: {res['points']:,} points, grid {res['grid_build_s']:.2f} s, frame "
                  f"{res['frame_s'] * 1e3:.1f} ms ({res['frame_vs_copy']:.0f}x the copy, first "
                  f"{res['first_frame_s']:.2f} s); scrub first visit {res['first_visit_fps']:.1f} frames/s "
                  f"({res['first_visit_vs_load']:.1f}x the cache load), revisit {res['revisit_fps']:.1f} "
                  f"({res['revisit_vs_load']:.1f}x); CPU per frame {res['first_visit_cpu_median_s'] * 1e3:.1f} / "
                  f"{res['revisit_cpu_median_s'] * 1e3:.1f} ms; shell {res['shell_faces_per_point']:.2f} faces/point",
                  flush=True)
            ms = {k: v * 1e3 for k, v in res.items() if isinstance(v, float) and k.endswith("_s")}
            for kind in ("first", "revisit"):
                print(f"     {kind:7s}: state {ms.get(kind + '_state_s', 0):.1f} + aging "
                      f"{ms.get(kind + '_age_s', 0):.1f} + grid {ms.get(kind + '_grid_write_s', 0):.1f} + aged write "
                      f"{ms.get(kind + '_aged_write_s', 0):.1f} ms (handler {ms.get(kind + '_total_s', 0):.1f})",
                      flush=True)
        target = next((p for p in paths if os.path.basename(p).startswith(TARGET_FILE)), None)
        if target is not None:
            doc.update(_target_figures(pkg, target, work, doc.get(f"{TARGET_FILE}_points")))
    return {"real": doc}


def _target_figures(pkg: str, path: str, work: str, points: int | None) -> dict:
    """The scrub of ``path`` at the cell size that gives it about :data:`TARGET_POINTS` grid points (grid points go
    as 1 / cell²), against the targets: ``target_*`` figures."""
    if not points:
        points = core_figures(path)["points"]
    cell = round(CELL * (points / TARGET_POINTS) ** 0.5, 4)
    res = scrub_figures(pkg, path, work, cell=cell)
    first_cpu, again_cpu = res["first_visit_cpu_median_s"], res["revisit_cpu_median_s"]
    out = {"target_cell_size": cell, "target_points": res["blender_points"],
           "target_first_visit_fps": res["first_visit_fps"], "target_revisit_fps": res["revisit_fps"],
           "target_first_visit_cpu_fps": 1.0 / first_cpu, "target_revisit_cpu_fps": 1.0 / again_cpu,
           "target_first_visit_met": bool(res["first_visit_fps"] >= TARGET_FIRST_FPS),
           "target_revisit_met": bool(res["revisit_fps"] >= TARGET_REVISIT_FPS)}
    print(f"   real targets ({TARGET_FILE} at {cell} m, {res['blender_points']:,} points): first visit "
          f"{res['first_visit_fps']:.1f} frames/s ({1.0 / first_cpu:.1f} in CPU time; target {TARGET_FIRST_FPS:g}), "
          f"revisit {res['revisit_fps']:.1f} ({1.0 / again_cpu:.1f}; target {TARGET_REVISIT_FPS:g})", flush=True)
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(sys.argv[1:] or None), indent=1))
    os._exit(0)
