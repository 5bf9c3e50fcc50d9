"""Core benchmark: a city block of 50 houses at 0.1 m (over 10^6 grid points).

Every figure is paired with a reference measured on the same scene in the same run:
- ``rain_cast``: ProcAge's rain shadow map vs Embree (``embreex``) occlusion rays, and their agreement;
- ``cascade``: the level-by-level numpy cascade vs the thesis' highest-first Python loop;
- ``frame``: a full frame of the five steps vs a plain copy of the four state arrays;
- ``cache``: FrameCache write + read vs ``np.save`` + ``np.load`` of the same (4, N) float32 array;
- ``grid``: building the grid model.

:func:`cache_benchmark` times the cache alone on random layers of any size (not part of ``run()``).
"""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from core.cache import FrameCache
from core.errors import CacheError
from core.grammar import build
from core.grid import subdivide_grid
from core.mesh import merge
from core.presets import parse_nodes
from core.schema import Pipeline, get_node_type
from core.simulation import Simulator
from core.simulation.cascade import absorbed_fraction, build_levels, height_eps
from core.simulation.rain_cast import rain_direction
from core.simulation.simulator import default_nodes
from core.simulation.surface import REFERENCE_AREA, surface_of
from core.state import LAYERS, State
from tests.oracles import cascade_reference

HOUSES = 50
CELL = 0.1


def house_pipeline(size, position, pitch) -> Pipeline:
    """A tiled gable-roofed house of ``size`` (x, y, z) metres at ``position``."""
    nodes, problems = parse_nodes([
        {"type": "box", "size": list(size), "position": list(position), "symbol": "house"},
        {"type": "roof", "input": "house", "kind": "gable", "pitch": pitch},
        {"type": "component_split", "input": "house", "side": "wall", "bottom": "ground"},
        {"type": "component_split", "input": "roof", "vertical": "wall"},
        {"type": "repeat", "input": "roof", "axis": "X", "size": 0.25},
        {"type": "repeat", "input": "roof", "axis": "Y", "size": 0.3, "symbol": "tile"},
    ], "bench")
    assert not problems, problems
    return Pipeline(tuple(nodes), "bench_house", 0)


def city_block(seed: int = 7):
    """(mesh, houses): 50 houses of 8–12 m on a 10 × 5 block with 4 m streets."""
    rng = np.random.default_rng(seed)
    meshes = []
    for k in range(HOUSES):
        i, j = divmod(k, 10)
        size = (rng.uniform(8, 12), rng.uniform(7, 10), rng.uniform(5, 8))
        pos = (i * 16.0, j * 14.0, 0.0)
        meshes.append(build(house_pipeline(size, pos, rng.uniform(25, 40)), 0).mesh)
    return merge(meshes)


def timed(fn, repeat=1):
    """(best seconds, last result) of ``repeat`` calls of ``fn``."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def embree_lit(grid, direction, facing):
    """(seconds, lit (N,) bool) with Embree any-hit rays from every facing point toward the sky."""
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    tris, _ = grid.mesh.triangulate()
    corners = grid.mesh.points[tris].astype(np.float32)
    up = (-direction).astype(np.float32)
    origins = (grid.points + grid.normals * (1e-3 * CELL) + up * (1e-3 * CELL)).astype(np.float32)
    dirs = np.broadcast_to(up, origins.shape).copy()

    def run():
        scene = rtcs.EmbreeScene()
        TriangleMesh(scene, corners)
        hit = scene.run(origins[facing], dirs[facing], query="OCCLUDED")
        lit = np.zeros(grid.n, bool)
        lit[np.flatnonzero(facing)] = hit < 0
        return lit

    return timed(run)


def run() -> dict:
    """Measure every figure on one city block; returns the bench.json sections."""
    out: dict = {}
    mesh = city_block()
    gschema = get_node_type("subdivide_grid").schema
    gparams = gschema.make(input=["wall", "tile"], cell_size=CELL, max_points=20_000_000)
    build_s, grid = timed(lambda: subdivide_grid(mesh, gparams))
    n = grid.n
    out["grid"] = {"points": int(n), "build_s": build_s, "houses": HOUSES, "cell_size": CELL}
    print(f"   grid: {n} points in {build_s:.2f} s", flush=True)

    # ---------------------------------------------------------------- rain occlusion
    rain_node = default_nodes()[1]
    assert rain_node.type == "rain_cast"
    direction = rain_direction(rain_node.params)
    facing = (grid.normals.astype(np.float64) @ direction) < 0

    def procage_rain():
        sim = Simulator(grid, [rain_node], seed=0, check=False)  # a cold shadow map every call
        s = sim.step(State.initial(n), 1)
        return s.runoff > 0  # the rain that landed

    procage_s, lit_p = timed(procage_rain)
    try:
        embree_s, lit_e = embree_lit(grid, direction, facing)
        agreement = float(np.mean(lit_p == lit_e))
    except ImportError:
        embree_s, agreement = float("nan"), float("nan")
    out["rain_cast"] = {"points": int(n), "procage_s": procage_s, "embree_s": embree_s, "agreement": agreement,
                        "lit_fraction": float(lit_p.mean())}
    print(f"   rain: procage {procage_s:.3f} s, embree {embree_s:.3f} s, agreement {agreement:.6f}", flush=True)

    # ---------------------------------------------------------------- cascade
    rng = np.random.default_rng(1)
    water = (rng.random(n) * facing).astype(np.float32)
    shield = np.where(rng.random(n) < 0.2, 0.0, 1.0).astype(np.float32)
    alive = rng.random(n) > 0.01
    z = grid.points[:, 2].astype(np.float64)
    eps = height_eps(grid)
    casc_node = default_nodes()[2]
    assert casc_node.type == "cascade"
    cp = casc_node.params
    absorb = absorbed_fraction(grid, cp.absorption)
    room = cp.capacity * surface_of(grid).area / REFERENCE_AREA  # a dry surface: the step's room

    st = State(np.zeros(n, np.float32), shield.copy(), np.zeros(n, np.float32),
               np.where(alive, 0.0, 1.0).astype(np.float32), water.copy())  # landed water in runoff
    sim = Simulator(grid, [casc_node], seed=0, check=False)
    cold_s, _ = timed(lambda: sim.step(st, 1))  # builds the height levels (once per topology)
    cascade_s, _ = timed(lambda: sim.step(st, 2), repeat=3)  # a frame's cost: levels cached
    loop_s, _ = timed(lambda: cascade_reference(z, grid.indptr, grid.indices, alive, water, absorb, eps, room,
                                                cp.absorption))
    levels = build_levels(z, grid.indptr, grid.indices, eps)
    out["cascade"] = {"points": int(n), "procage_s": cascade_s, "python_loop_s": loop_s,
                      "procage_cold_s": cold_s, "levels": int(levels.n_levels)}
    print(f"   cascade: procage {cascade_s:.3f} s per frame ({cold_s:.3f} s with the levels), "
          f"python loop {loop_s:.2f} s", flush=True)

    # ---------------------------------------------------------------- a full frame
    sim = Simulator(grid, default_nodes(), seed=1)
    state = sim.initialize(State.initial(n))
    state = sim.step(state, 1)  # warm the caches that only change with geometry
    frame_s, state2 = timed(lambda: sim.step(state, 2), repeat=3)
    copy_s, _ = timed(lambda: state.copy(), repeat=5)
    out["frame"] = {"points": int(n), "frame_s": frame_s, "copy_s": copy_s, "steps": sim.order}
    print(f"   frame: {frame_s * 1000:.1f} ms, copy {copy_s * 1000:.2f} ms", flush=True)

    # ---------------------------------------------------------------- cache
    with tempfile.TemporaryDirectory() as tmp:
        # a bake writes each frame once to a new file, a scrub reads it: time exactly that, against
        # np.save to new files and np.load of them
        cache = FrameCache(os.path.join(tmp, "cache"), "bench", n)
        arr = state2.stack()
        frames = iter(range(2, 100))
        write_s, _ = timed(lambda: cache.write(next(frames), state2), repeat=3)
        reads = iter(range(2, 5))
        read_s, got = timed(lambda: cache.read(next(reads)), repeat=3)
        assert got is not None and np.array_equal(got.stack(), arr)
        paths = iter(os.path.join(tmp, f"frame{i}.npy") for i in range(100))
        saved: list[str] = []

        def npsave():
            saved.append(next(paths))
            np.save(saved[-1], arr)

        npsave_s, _ = timed(npsave, repeat=3)
        loads = iter(saved)
        npload_s, _ = timed(lambda: np.load(next(loads)), repeat=3)
    out["cache"] = {"points": int(n), "write_s": write_s, "read_s": read_s, "npsave_s": npsave_s,
                    "npload_s": npload_s}
    print(f"   cache: write {write_s * 1000:.1f} ms read {read_s * 1000:.1f} ms, "
          f"np.save {npsave_s * 1000:.1f} ms np.load {npload_s * 1000:.1f} ms", flush=True)
    return out


def cache_benchmark(folder: str | os.PathLike, n_points: int = 1_000_000, repeat: int = 5) -> dict:
    """Time one frame's write and read against ``np.save``/``np.load`` of the same (4, N) float32 array in
    ``folder`` (best of ``repeat``): ``{"points", "write_s", "read_s", "npsave_s", "npload_s"}``."""
    rng = np.random.default_rng(0)
    state = State(*(rng.random(n_points, dtype=np.float32) for _ in range(len(LAYERS))))
    cache = FrameCache(os.path.join(os.fspath(folder), "bench_cache"), "benchmark", n_points)
    cache.reset()
    npy = os.path.join(os.fspath(folder), "bench_frame.npy")
    stacked = state.stack()
    best = {"write_s": np.inf, "read_s": np.inf, "npsave_s": np.inf, "npload_s": np.inf}
    for i in range(repeat + 1):  # the first round warms the page cache and the allocator
        t0 = time.perf_counter()
        cache.write(i, state)
        t1 = time.perf_counter()
        got = cache.read(i)
        t2 = time.perf_counter()
        np.save(npy, stacked)
        t3 = time.perf_counter()
        arr = np.load(npy)
        t4 = time.perf_counter()
        if got is None or arr.shape != (len(LAYERS), n_points):
            raise CacheError(f"benchmark frame {i} did not read back from {cache.folder}")
        if i:
            for k, v in zip(best, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                best[k] = min(best[k], v)
    cache.free()
    os.unlink(npy)
    return {"points": n_points, **{k: float(v) for k, v in best.items()}}


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=1))
