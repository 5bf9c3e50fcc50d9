"""Ruin Shield (thesis 4.2 "Stochastic Destruction Seed", 5.3.1): random loss of the protective layer.

Every frame each patch of the surface loses ``damage`` of its shield with probability ``p`` (shield stays in
[0, 1]). Without it a shielded surface would never change. A patch is a 0.1 m cell of surface on grids finer
than that: the points of one 0.1 m lattice box are struck together. On a grid of 0.1 m cells or coarser each
point is a patch of its own: struck with probability ``p``, it loses ``damage``. So the shield lost per square
metre does not depend on the cell size, and neither does its spread from point to point, which is what opens
the holes: a coarse point struck whenever any 0.1 m of its surface is, losing only the struck share, keeps the
mean loss but narrows the spread, so fewer points corrode through (``general_degradation``'s roof then stood
longer on 0.2 m cells while its holes, measured half a cell out, grew too fast, and the two errors cancelled).

Weak points (thesis 6.2) start damaged: at frame 0 the init hook sets shield 0 and composite to at least
the given damage on every point within ``radius`` of a ``weak_points`` spot, on every point whose symbol
is in ``weak_symbols`` (with ``weak_damage``), and around ``weak_density`` random spots per m² of the
``weak_input`` surfaces. A spot is an absolute ``position`` or a ``relative`` one (fractions of the grid's
bounding box, so one scenario fits any building), or ``positions``, a list of spots sharing one radius and damage
(a damage mask painted on the building: the painted grid points, found through a box hash).
"""

from __future__ import annotations

import math

import numpy as np

from ..geom.spatial import BoxHash, hash_cell
from ..grid import GridModel
from ..schema import NodeSchema, Param
from ..semantics.cover import disc_share
from .state import State
from .step import REFERENCE_CELL, StepContext, bad_param, on_check, on_init, step

SCHEMA = NodeSchema(
    "ruin_shield", "simulation", "Ruin Shield",
    "Each frame, each point loses some shield at random; weak points start damaged.",
    (
        Param("input", "strs", ("*",), "Symbols of the points affected ('*' = all)"),
        Param("p", "float", 0.01, "Probability that a 0.1 m patch of surface is struck in one frame",
              min=0.0, max=1.0),
        Param("damage", "float", 0.2, "Shield lost by a struck point", min=0.0, max=1.0),
        Param("weak_points", "tables", (),
              "Weak spots damaged at frame 0: tables {position = [x, y, z] or relative = [u, v, w] (fractions "
              "of the bounding box) or positions = [[x, y, z], …] (a painted mask), radius = metres, "
              "damage = 0..1}"),
        Param("weak_symbols", "strs", (), "Symbols whose points all start damaged (weak points by mask)"),
        Param("weak_damage", "float", 1.0, "Initial composite of the points of weak_symbols", min=0.0, max=1.0),
        Param("weak_density", "float", 0.0, "Random weak spots per square metre of the weak_input surfaces",
              min=0.0, max=10.0),
        Param("weak_input", "strs", ("*",), "Symbols whose surfaces get the random weak spots ('*' = all)"),
        Param("weak_radius", "float", 0.3, "Radius of each random weak spot in metres", min=0.01, max=10.0),
    ),
    reads=("shield", "composite"),
    writes=("shield", "composite"),
)


def _finite_vec3(v) -> bool:
    return (isinstance(v, list | tuple) and len(v) == 3
            and all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v))


def _weak_table(i: int, table) -> tuple[np.ndarray, bool, float, float]:
    """(spot (3,) — or spots (K, 3) for ``positions`` —, relative?, radius, damage) of weak point ``i``; raises
    ParameterError naming the bad key."""
    where = f"weak_points[{i}]"
    known = {"position", "relative", "positions", "radius", "damage"}
    extra = set(table) - known
    if extra:
        raise bad_param("ruin_shield", f"{where}.{sorted(extra)[0]}", table[sorted(extra)[0]],
                        "only keys position, relative or positions, radius, damage")
    if sum(k in table for k in ("position", "relative", "positions")) != 1:
        raise bad_param("ruin_shield", where, dict(table), "exactly one of position = [x, y, z], relative = "
                        "[u, v, w] or positions = [[x, y, z], …]")
    key = next(k for k in ("position", "relative", "positions") if k in table)
    pos = table[key]
    if key == "positions":
        if not isinstance(pos, list | tuple) or not pos or not all(_finite_vec3(v) for v in pos):
            raise bad_param("ruin_shield", f"{where}.positions", pos if not isinstance(pos, list | tuple) else
                            f"[{len(pos)} items]", "a non-empty list of [x, y, z] lists of three numbers")
    elif not _finite_vec3(pos):
        raise bad_param("ruin_shield", f"{where}.{key}", pos, "a list of three numbers " +
                        ("[x, y, z]" if key == "position" else "[u, v, w]"))
    if key == "relative" and not all(0.0 <= v <= 1.0 for v in pos):
        raise bad_param("ruin_shield", f"{where}.relative", pos, "fractions of the bounding box in [0, 1]")
    r = table.get("radius")
    if isinstance(r, bool) or not isinstance(r, int | float) or not math.isfinite(r) or r <= 0:
        raise bad_param("ruin_shield", f"{where}.radius", r, "a positive number of metres")
    d = table.get("damage", 1.0)
    if isinstance(d, bool) or not isinstance(d, int | float) or not (0.0 <= d <= 1.0):
        raise bad_param("ruin_shield", f"{where}.damage", d, "a number in [0, 1]")
    return np.asarray(pos, dtype=np.float64), key == "relative", float(r), float(d)


def random_spots(grid: GridModel, params, rng: np.random.Generator) -> np.ndarray:
    """(K,) int64 grid points at the centres of the random weak spots: ``weak_density`` per m² of the grid
    surface whose symbols are in ``weak_input`` (the count rounded), drawn without repeats by ``rng``."""
    if params.weak_density <= 0 or grid.n == 0:
        return np.zeros(0, np.int64)
    surface = grid.mesh
    faces = surface.select(params.weak_input)
    count = int(round(params.weak_density * float(surface.areas()[faces].sum())))
    pool = np.flatnonzero(grid.select(params.weak_input))
    if count == 0 or len(pool) == 0:
        return np.zeros(0, np.int64)
    return np.sort(rng.choice(pool, size=min(count, len(pool)), replace=False))


@on_check(SCHEMA)
def check(grid: GridModel, params) -> None:
    """Validate the weak point tables (position, radius > 0, damage in [0, 1]); an absolute spot farther than
    its radius outside the grid's bounds (a typo, another building's coordinates) is an error."""
    lo, hi = (grid.points.min(axis=0), grid.points.max(axis=0)) if grid is not None and grid.n else (None, None)
    for i, t in enumerate(params.weak_points):
        pos, relative, r, _ = _weak_table(i, t)
        if relative or lo is None or pos.ndim > 1:
            continue
        gap = float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - pos, pos - hi))))
        if gap > r:
            raise bad_param("ruin_shield", f"weak_points[{i}].position", list(t["position"]),
                            f"a spot on the building: it lies {gap:.3g} m outside its bounds "
                            f"{np.round(lo, 3).tolist()}–{np.round(hi, 3).tolist()} (use relative = [u, v, w] "
                            "for spots that fit any building)")


def strike_patches(grid: GridModel) -> tuple[np.ndarray, int] | None:
    """``(patch (N,) int64, count)``: the 0.1 m lattice box of each point, numbered 0..count-1 in the order of
    the boxes' keys — or None when the cells are at least as big as a patch (each point is its own)."""
    if grid.cell_size >= REFERENCE_CELL * (1.0 - 1e-9) or grid.n == 0:
        return None
    ijk = np.floor(grid.points / REFERENCE_CELL).astype(np.int64)
    ijk -= ijk.min(axis=0)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    _, patch = np.unique(key, return_inverse=True)
    patch = patch.reshape(-1)
    return patch, int(patch.max()) + 1


@step(SCHEMA)
def ruin_shield(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """Strike each selected patch with probability ``p``: shield (N,) float32 -= damage, clipped at 0."""
    if "patches" not in ctx.cache:
        ctx.cache["patches"] = strike_patches(grid)
    patches = ctx.cache["patches"]
    if patches is None:  # each point a patch of its own
        hit = ctx.rng.random(grid.n, dtype=np.float32) < np.float32(params.p)
    else:
        patch, count = patches
        hit = (ctx.rng.random(count, dtype=np.float32) < np.float32(params.p))[patch]
    if tuple(params.input) != ("*",):
        hit &= grid.select(params.input)
    shield = state.shield
    shield[hit] -= np.float32(params.damage)
    np.maximum(shield, 0.0, out=shield)


def near_any(points: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """(N,) bool: points (N, 3) within ``radius`` of any of ``centres`` (K, 3): the box around each centre is
    queried in the grid's box hash (:class:`core.geom.spatial.BoxHash`), then the distance is checked."""
    out = np.zeros(len(points), bool)
    if len(centres) == 0 or len(points) == 0:
        return out
    lo, hi = centres - radius, centres + radius
    boxes = BoxHash(points, hash_cell(lo, hi, len(points), radius))
    for box, point in boxes.pairs(lo, hi):
        d = points[point] - centres[box]
        out[point[np.einsum("ij,ij->i", d, d) <= radius * radius]] = True
    return out


def weak_mask(grid: GridModel, params, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(share (N,) float32, damage (N,) float32)``: the share of each point's cell that is weak, and the
    point's initial composite (``share`` times the spot's damage).

    A spot weakens the share of each point's cell its disc covers (:func:`core.semantics.cover.disc_share`),
    so a spot of a cell or two weakens its own area at any cell size. Relative spots are placed in the
    bounding box of the grid points; the random spots of ``weak_density`` are drawn by ``rng`` (none without
    one); the points of ``weak_symbols``, and the points within the radius of a painted table's ``positions``
    (a mask painted on the grid's own points), are weak whole."""
    damage = np.zeros(grid.n, np.float32)
    share = np.zeros(grid.n, np.float32)
    lo, hi = (grid.points.min(axis=0), grid.points.max(axis=0)) if grid.n else (np.zeros(3), np.zeros(3))
    centres, radii, damages = [], [], []
    if rng is not None:
        spots = grid.points[random_spots(grid, params, rng)]
        centres.append(spots)
        radii.append(np.full(len(spots), params.weak_radius))
        damages.append(np.ones(len(spots)))
    for i, t in enumerate(params.weak_points):  # a handful of user-placed spots
        pos, relative, r, d = _weak_table(i, t)
        if pos.ndim > 1:  # painted: the points within the radius of one of its spots are weak whole
            near = near_any(grid.points, pos, r)
            share[near] = 1.0
            damage[near] = np.maximum(damage[near], np.float32(d))
            continue
        centres.append((lo + pos * (hi - lo) if relative else pos)[None])
        radii.append(np.array([r]))
        damages.append(np.array([d]))
    if centres and sum(len(c) for c in centres):
        cs, rs, ds = np.concatenate(centres), np.concatenate(radii), np.concatenate(damages)
        for d in np.unique(ds):  # spots of one damage together (overlapping discs take the larger share)
            pts, sh = disc_share(grid, cs[ds == d], rs[ds == d])
            share[pts] = np.maximum(share[pts], sh.astype(np.float32))
            damage[pts] = np.maximum(damage[pts], (sh * d).astype(np.float32))
    if params.weak_symbols:
        sel = grid.select(params.weak_symbols)
        share[sel] = 1.0
        damage[sel] = np.maximum(damage[sel], np.float32(params.weak_damage))
    return share, damage


@on_init(SCHEMA)
def init_weak_points(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """Frame 0: weak points lose the weak share of their shield and get composite = max(composite, damage)."""
    share, damage = weak_mask(grid, params, ctx.rng)
    if not share.any():
        return
    state.shield *= np.float32(1) - share
    np.maximum(state.composite, damage, out=state.composite)
