"""A district on Dask: every building of the shared delft.json (160 LoD1 buildings) aged at 0.2 m with the general
scenario for 30 frames (``python -m core district``), each building with its neighbours within 50 m.

Figures (``"district"`` in ``out/bench.json``), every run from empty output folders:

- ``loop_s``: the reference, the same jobs one after the other in this process (``--workers 0``: no Dask);
- ``w1_s`` / ``w2_s``: the district on a LocalCluster of one / two worker processes, wall time from the call to
  the report (the cluster's start included; ``start_s`` is its share, measured alone), ``speedup_2w`` =
  ``w1_s / w2_s`` (target ≥ 1.7 on 2 cores) and ``overhead_1w`` = ``w1_s / loop_s - 1`` (target ≤ 10 %);
- ``peak_rss_worker_mb``: the largest peak resident memory of a worker process (two workers);
- ``*_cpu_s``: the jobs' own CPU time summed (each job's thread), ``cpu_overhead_1w`` / ``cpu_overhead_2w`` against
  the loop's: what a job costs more in a worker whatever else the shared machine runs (``*_load``: the load
  average after each run);
- ``building_frame_ms``: the loop's time per building-frame; ``projected_10k_buildings_h_2w``: 10,000 buildings
  of delft's mix on two workers at the two-worker rate, in hours (``…_cpu``: from the jobs' CPU time on two free
  cores), and ``cache_gb_per_10k``: their frame caches.

``PROCAGE_DISTRICT_BUILDINGS`` / ``PROCAGE_DISTRICT_FRAMES`` shrink the run (the figures say what was run).
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
CITY = os.path.join(os.environ.get("PROCAGE_CITYJSON", "/work/shared/data/cityjson"), "delft.json")
SCENARIO = os.path.join(ROOT, "presets", "scenarios", "general_degradation.toml")
CELL = 0.2
FRAMES = int(os.environ.get("PROCAGE_DISTRICT_FRAMES", "30"))
BUILDINGS = int(os.environ.get("PROCAGE_DISTRICT_BUILDINGS", "0"))  # 0: all


def _cache_bytes(out: str) -> int:
    total = 0
    for folder, _, files in os.walk(out):
        total += sum(os.path.getsize(os.path.join(folder, f)) for f in files if f.endswith(".state"))
    return total


def _start_s() -> float:
    """Seconds to start and stop a LocalCluster of two workers with nothing to do."""
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster, Client(cluster) as c:
        c.submit(sum, [1, 2]).result()
    return time.perf_counter() - t0


def run() -> dict:
    """The ``"district"`` figures (module docstring)."""
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    from core.district.runner import run_district
    from core.importers.cityjson import building_ids, load_document

    if not os.path.isfile(CITY):
        print(f"   skipped: {CITY} is missing")
        return {}
    ids = building_ids(load_document(CITY))
    only = ids[:BUILDINGS] if BUILDINGS else None
    n = len(only or ids)
    tmp = tempfile.mkdtemp(prefix="procage-district-bench-")
    fig: dict = {"buildings": n, "frames": FRAMES, "cell_size": CELL}
    try:
        times, docs = {}, {}
        for name, workers in (("loop", 0), ("w1", 1), ("w2", 2)):
            out = os.path.join(tmp, name)
            t0 = time.perf_counter()
            docs[name] = run_district(CITY, SCENARIO, FRAMES, out, workers=workers, cell_size=CELL, only=only,
                                      dashboard=None)
            times[name] = time.perf_counter() - t0
            fig[f"{name}_cpu_s"] = sum(e.get("cpu_seconds") or 0.0 for e in docs[name]["buildings"].values())
            fig[f"{name}_load"] = os.getloadavg()[0]
            print(f"   {name}: {times[name]:.1f} s, jobs' CPU {fig[name + '_cpu_s']:.1f} s, load "
                  f"{fig[name + '_load']:.1f}, {len(docs[name]['failed'])} failed", flush=True)
            if name == "w2":
                fig["cache_bytes"] = _cache_bytes(out)
            shutil.rmtree(out, ignore_errors=True) if name != "w2" else None
        fig["start_s"] = _start_s()
        doc = docs["w2"]
        rss: dict = {}
        for e in doc["buildings"].values():
            if e.get("pid") is not None and e.get("peak_rss"):
                rss[e["pid"]] = max(rss.get(e["pid"], 0), e["peak_rss"])
        fig.update({"points": doc["points"], "failed": len(doc["failed"]), "loop_s": times["loop"],
                    "w1_s": times["w1"], "w2_s": times["w2"], "speedup_2w": times["w1"] / times["w2"],
                    "speedup_2w_vs_loop": times["loop"] / times["w2"], "overhead_1w": times["w1"] / times["loop"] - 1,
                    "peak_rss_worker_mb": max(rss.values(), default=0) / 2**20,
                    "building_frame_ms": 1000 * times["loop"] / (n * FRAMES),
                    "cpu_overhead_1w": fig["w1_cpu_s"] / fig["loop_cpu_s"] - 1,
                    "cpu_overhead_2w": fig["w2_cpu_s"] / fig["loop_cpu_s"] - 1,
                    "projected_10k_buildings_h_2w_cpu": fig["w2_cpu_s"] / 2 * 10_000 / n / 3600,
                    "projected_10k_buildings_h_2w": times["w2"] * 10_000 / n / 3600,
                    "cache_gb_per_10k": fig["cache_bytes"] * 10_000 / n / 1e9})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"district": fig}
