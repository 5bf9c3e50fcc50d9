"""Scrubbing cached frames in Blender: frame-change time including the cache load, the grid attribute
writes and the aged-mesh update, at about 10^5 and 10^6 grid points (issue 4: >= 60 and >= 10 frames/s).

Frames 1..BAKED are baked, frame 1 is shown (that first frame also builds the aging plan), then the
timeline is scrubbed back and forth: the first visit of each frame ages it (a freshly baked cache),
later visits show the frame kept in memory. Measured in the same run, as references: loading one frame
from the cache alone, and a plain copy of its four layers. Then the baked frames are baked to native data
(``ops/native_bake.py``) and the same scrub is timed on the native playback with ProcAge's frame handler removed
(as in a Blender without the extension): ``native_*`` keys, and ``native_ratio_*`` (native / ProcAge).

Runs in this process through the ``bpy`` module with the repository loaded as the package ``procage``
(as ``procage_addon/batch.py`` does). ``run()`` returns ``{"scrub": {...}}`` for ``out/bench.json``.
"""

from __future__ import annotations

import importlib.util
import math
import os
import statistics
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
TARGETS = (100_000, 1_000_000)
BAKED = 8  # frames baked, then scrubbed back and forth
PASSES = 3
SCENARIO = "general_degradation"


def _package():
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="procage-bench-user-"))
    spec = importlib.util.spec_from_file_location("procage_bench_batch", os.path.join(ROOT, "procage_addon",
                                                                                      "batch.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    root = mod.find_package()
    mod._ensure_registered(root)
    return root


def _cell_for(pkg, target: int) -> float:
    """The cell size giving about ``target`` grid points on the scenario's building (area / cell²)."""
    presets = importlib.import_module(f"{pkg}.core.presets")
    grammar = importlib.import_module(f"{pkg}.core.grammar")
    grid = importlib.import_module(f"{pkg}.core.grid")
    pipeline = presets.load_scenario(presets.preset_path("scenarios", SCENARIO))
    mesh = grammar.build(pipeline, pipeline.seed).mesh
    node = pipeline.stage("grid")[-1]
    probe = 0.1
    est = grid.estimate_points(mesh.subset(mesh.select(node.params.input)), probe)
    cell = probe * math.sqrt(est / target)
    # one correction from a real grid at a 4x coarser cell (points ~ 1 / cell^2 on the walls)
    schema = importlib.import_module(f"{pkg}.core.schema").get_node_type("subdivide_grid").schema
    coarse = 2.0 * cell
    table = {k: v for k, v in schema.to_table(node.params).items() if k != "type"}
    params = schema.make(**{**table, "cell_size": coarse, "max_points": 10 * target})
    got = grid.subdivide_grid(mesh, params).n
    return coarse * math.sqrt(got / target)


def _one(pkg, target: int, workdir: str) -> dict:
    import bpy

    batch = importlib.import_module(f"{pkg}.procage_addon.headless.batch")
    handlers = importlib.import_module(f"{pkg}.procage_addon.timeline.handlers")
    runtime = importlib.import_module(f"{pkg}.procage_addon.timeline.runtime")
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(workdir, f"scrub_{target}.blend"))
    cell = _cell_for(pkg, target)
    ctx = bpy.context
    t0 = time.perf_counter()
    obj = batch.make_default_building(ctx, SCENARIO, cell_size=cell)
    props = importlib.import_module(f"{pkg}.procage_addon.ui.props")
    item = next(i for i in obj.procage.nodes if i.type == "subdivide_grid")
    props.node_params(item).max_points = max(int(props.node_params(item).max_points), target * 4)
    batch.ensure_grid(ctx, obj)
    name = obj.name
    build_s = time.perf_counter() - t0
    orun = runtime.get(bpy.data.objects[name])
    t0 = time.perf_counter()
    bake = importlib.import_module(f"{pkg}.procage_addon.timeline.bake")
    bake.bake_frames(bpy.data.objects[name], 1, BAKED, say=None)
    bake_s = time.perf_counter() - t0
    scene = ctx.scene
    t0 = time.perf_counter()
    scene.frame_set(1)
    first_s = time.perf_counter() - t0
    frames = list(range(1, BAKED + 1))
    order = []
    for _ in range(PASSES):
        order += frames[1:] + frames[::-1][1:]
    per: list[float] = []
    cold: list[float] = []
    parts: dict[str, dict[str, list[float]]] = {"first": {}, "again": {}}
    seen = {1}
    for f in order:
        t = time.perf_counter()
        scene.frame_set(f)
        dt = time.perf_counter() - t
        kind = "again" if f in seen else "first"
        (per if f in seen else cold).append(dt)
        seen.add(f)
        for k, v in handlers.TIMINGS.get(name, {}).items():
            parts[kind].setdefault(k, []).append(v)
    # references in the same run: one frame's cache load alone, and a plain copy of its four layers
    cache = orun.run.cache
    loads, copies = [], []
    for f in frames * 2:
        t = time.perf_counter()
        st = cache.read(f)
        loads.append(time.perf_counter() - t)
        t = time.perf_counter()
        _ = [getattr(st, k).copy() for k in ("rain", "shield", "support", "composite")]
        copies.append(time.perf_counter() - t)
    mean = statistics.fmean(per + cold)
    aged = bpy.data.objects[name].data
    shown = bpy.data.objects[name].evaluated_get(ctx.evaluated_depsgraph_get()).data
    out = {"points": int(orun.run.grid.n), "cell_size": round(cell, 5), "frame_s": mean,
           "fps": 1.0 / mean if mean > 0 else float("inf"),
           "first_visit_fps": 1.0 / statistics.fmean(cold), "revisit_fps": 1.0 / statistics.fmean(per),
           "first_visit_s": statistics.fmean(cold), "revisit_s": statistics.fmean(per),
           "first_frame_s": first_s, "load_s": statistics.median(loads), "copy_s": statistics.median(copies),
           "aged_faces": len(shown.polygons), "shell_faces": len(aged.polygons),
           "build_s": build_s, "bake_s_per_frame": bake_s / BAKED}
    for kind, tag in (("first", "first_"), ("again", "revisit_")):
        for k, v in parts[kind].items():
            out[tag + k] = statistics.fmean(v)
    out.update(_native(pkg, name, order))
    out["native_ratio_first_visit"] = out["native_first_visit_s"] / out["first_visit_s"]
    out["native_ratio_revisit"] = out["native_revisit_s"] / out["revisit_s"]
    return out


def _native(pkg, name: str, order: list[int]) -> dict:
    """Bake frames 1..BAKED of building ``name`` to native data and time the same scrub ``order`` on the native
    playback, ProcAge's frame handler removed meanwhile (put back afterwards)."""
    import bpy

    nb = importlib.import_module(f"{pkg}.procage_addon.ops.native_bake")
    ctx = bpy.context
    scene = ctx.scene
    t0 = time.perf_counter()
    out = nb.bake_native(ctx, bpy.data.objects[name], 1, BAKED)
    bake_s = time.perf_counter() - t0
    post = bpy.app.handlers.frame_change_post
    ours = [h for h in post if getattr(h, "__name__", "") == "procage_frame_change"]
    for h in ours:
        post.remove(h)
    try:
        out_name = out.name
        scene.frame_set(1)
        seen, cold, again = {1}, [], []
        for f in order:
            t = time.perf_counter()
            scene.frame_set(f)
            bpy.data.objects[out_name].evaluated_get(ctx.evaluated_depsgraph_get())
            dt = time.perf_counter() - t
            (again if f in seen else cold).append(dt)
            seen.add(f)
        points = len(bpy.data.objects[out_name].evaluated_get(ctx.evaluated_depsgraph_get()).data.vertices)
    finally:
        for h in ours:
            post.append(h)
    return {"native_first_visit_s": statistics.fmean(cold), "native_revisit_s": statistics.fmean(again),
            "native_bake_s_per_frame": bake_s / BAKED, "native_points": points}


def run() -> dict:
    """Measure scrubbing at each target size; returns ``{"scrub": {...}}`` (flat keys per size).

    ``first_visit_fps`` counts frames shown for the first time (cache load + aging + writes);
    ``revisit_fps`` frames shown again (the aged frame is then kept in memory); ``fps`` all of them.
    ``first_*`` / ``revisit_*`` are the handler's parts (seconds); ``load_s`` and ``copy_s`` the references."""
    root = _package()
    pkg = root.__name__
    doc: dict = {}
    with tempfile.TemporaryDirectory(prefix="procage-scrub-") as work:
        for target in TARGETS:
            tag = f"{target // 1000}k" if target < 1_000_000 else f"{target // 1_000_000}m"
            res = _one(pkg, target, work)
            for k, v in res.items():
                doc[f"{tag}_{k}"] = v
            ms = {k: v * 1000 for k, v in res.items() if isinstance(v, float)}
            print(f"   scrub {tag}: {res['points']:,} points, {res['fps']:.1f} frames/s (first visit "
                  f"{res['first_visit_fps']:.1f}, revisit {res['revisit_fps']:.1f}); first frame shown "
                  f"{ms['first_frame_s']:.0f} ms; reference: cache load {ms['load_s']:.2f} ms, copy "
                  f"{ms['copy_s']:.2f} ms", flush=True)
            for kind in ("first", "revisit"):
                print(f"     {kind:7s}: frame {ms[kind + '_visit_s' if kind == 'first' else 'revisit_s']:.1f} ms = "
                      f"state {ms.get(kind + '_state_s', 0):.1f} + grid {ms.get(kind + '_grid_write_s', 0):.1f} + "
                      f"aging {ms.get(kind + '_age_s', 0):.1f} + aged write {ms.get(kind + '_aged_write_s', 0):.1f} "
                      f"(handler {ms.get(kind + '_total_s', 0):.1f}, rest is Blender's update)", flush=True)
            print(f"     native : {res['native_points']:,} points, first visit {ms['native_first_visit_s']:.1f} ms "
                  f"({res['native_ratio_first_visit']:.2f}× ProcAge's), revisit {ms['native_revisit_s']:.1f} ms "
                  f"({res['native_ratio_revisit']:.2f}×); bake {ms['native_bake_s_per_frame']:.0f} ms a frame",
                  flush=True)
    doc["target_fps_100k"] = 60.0
    doc["target_fps_1m"] = 10.0
    return {"scrub": doc}


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1))
    sys.exit(0)
