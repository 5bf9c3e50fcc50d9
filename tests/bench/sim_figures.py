"""Simulation benchmark figures on a synthetic block of boxes (about 10⁶ grid points at 0.1 m).

``measure(grid)`` returns the figures of the ``frame``, ``rain_cast`` and ``cascade`` entries of
``out/bench.json`` (issue 3) that need no other package: a full frame of the five steps against a copy
of the four layers, rain occlusion from scratch and after a hole opens (with agreement against
brute-force Möller–Trumbore on a sample of points), and the level cascade against the plain Python loop
(run on a part of the grid and scaled by the point count). Timings are medians over a few repeats.
"""

from __future__ import annotations

import time

import numpy as np

from core.grid import GridModel
from core.simulation.cascade import absorbed_fraction, build_levels, cascade_flow, height_eps, live_weights
from core.simulation.rain_cast import _setup, destroyed_faces, lit_points, triangle_corners
from core.simulation.simulator import Simulator, default_nodes, make_node
from core.state import LAYERS, State
from tests.oracles import brute_force_shadowed, cascade_reference
from tests.scenes import block_of_boxes


def bench_grid(nx: int = 8, ny: int = 7, cell: float = 0.1, seed: int = 0) -> GridModel:
    """The benchmark scene: ``nx`` × ``ny`` closed boxes of 6 × 5 × 5–9 m (8 × 7 at 0.1 m ≈ 1.04 M points)."""
    return GridModel.from_mesh(block_of_boxes(nx, ny, cell=cell, seed=seed), cell)


def _median(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def _holes(grid: GridModel, rng: np.random.Generator, count: int, radius: float) -> np.ndarray:
    dead = np.zeros(grid.n, bool)
    for c in grid.points[rng.integers(grid.n, size=count)]:  # a handful of hole centres
        dead |= np.einsum("ij,ij->i", grid.points - c, grid.points - c) < radius * radius
    return dead


def measure(grid: GridModel, frames: int = 6, seed: int = 0, sample: int = 200, loop_points: int = 60_000,
            direction=(0.3, 0.1, -1.0)) -> dict:
    """Figures for ``grid`` (see the module docstring); keys ``frame``, ``rain_cast``, ``cascade``."""
    rng = np.random.default_rng(seed)
    n = grid.n
    out: dict = {}

    # ---------------------------------------------------------------- rain occlusion
    params = make_node("rain_cast", direction=direction).params
    cache: dict = {}
    t = time.perf_counter()
    _setup(cache, grid, None, params)
    lit = lit_points(cache, grid, np.zeros(n, bool))
    cold = time.perf_counter() - t
    dead = _holes(grid, rng, 20, 0.4)
    t = time.perf_counter()
    lit_points(cache, grid, dead)
    update = time.perf_counter() - t
    dead |= _holes(grid, rng, 20, 0.4)
    t = time.perf_counter()
    lit_points(cache, grid, dead)
    update = min(update, time.perf_counter() - t)
    corners, tri_face = triangle_corners(grid.mesh)
    pick = rng.choice(n, size=min(sample, n), replace=False)
    alive = ~destroyed_faces(grid.mesh, dead)[tri_face]
    ref = ~brute_force_shadowed(grid.points[pick], corners[alive], direction)
    agreement = float((cache["lit"][pick] == ref).mean())
    t = time.perf_counter()
    lit_points(cache, grid, dead)
    unchanged = time.perf_counter() - t
    out["rain_cast"] = {"points": n, "procage_s": cold, "update_s": update, "unchanged_s": unchanged,
                        "agreement": agreement,
                        "lit_fraction": float(lit.mean())}

    # ---------------------------------------------------------------- cascade
    z = grid.points[:, 2].astype(np.float64)
    t = time.perf_counter()
    lv = build_levels(z, grid.indptr, grid.indices, height_eps(grid))
    levels_s = time.perf_counter() - t
    live = live_weights(lv, ~dead)
    water = rng.random(n)
    absorb = absorbed_fraction(grid, 0.3)
    room = rng.random(n) * 0.5  # moisture the material can still take
    flow_s = _median(lambda: cascade_flow(lv, live, water, absorb, room, 0.3))
    weights_s = _median(lambda: live_weights(lv, ~dead))
    m = min(loop_points, n)
    sub = np.arange(m)
    src = np.repeat(sub, grid.degree()[:m])
    dst = grid.indices[:grid.indptr[m]]
    keep = dst < m
    sub_ptr = np.zeros(m + 1, np.int64)
    np.cumsum(np.bincount(src[keep], minlength=m), out=sub_ptr[1:])
    sub_idx = dst[keep]
    t = time.perf_counter()
    cascade_reference(z[sub], sub_ptr, sub_idx, ~dead[sub], water[sub], absorb[sub], height_eps(grid), room[sub], 0.3)
    loop_s = (time.perf_counter() - t) * n / m
    out["cascade"] = {"points": n, "procage_s": flow_s, "levels_s": levels_s, "weights_s": weights_s,
                      "python_loop_s": loop_s, "python_loop_measured_points": m}

    # ---------------------------------------------------------------- a full frame
    sim = Simulator(grid, default_nodes(rain_cast={"direction": direction}), seed)
    st = State.initial(n)
    st.shield[rng.random(n) < 0.3] = 0.0
    st.composite[_holes(grid, rng, 30, 0.3)] = 1.0
    st = sim.initialize(st)
    st = sim.step(st, 1)  # cold caches
    times = []
    for f in range(2, 2 + frames):
        t = time.perf_counter()
        st = sim.step(st, f)
        times.append(time.perf_counter() - t)
    layers = [getattr(st, k) for k in LAYERS]
    copy_s = _median(lambda: [a.copy() for a in layers], repeat=7)
    out["frame"] = {"points": n, "frame_s": float(np.median(times)), "copy_s": copy_s,
                    "destroyed": float((st.composite >= 1).mean()),
                    "frame_s_each": [round(x, 4) for x in times]}
    return out
