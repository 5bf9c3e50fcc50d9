"""Ruin Shield (thesis 4.2 "Stochastic Destruction Seed", 5.3.1): random loss of the protective layer.

Every frame each selected point loses ``damage`` of its shield with probability ``p`` (shield stays in
[0, 1]). Without it a shielded surface would never change.

Weak points (thesis 6.2) start damaged: at frame 0 the init hook sets shield 0 and composite to at least
the given damage on every point within ``radius`` of a ``weak_points`` position, and on every point whose
symbol is in ``weak_symbols`` (with ``weak_damage``).
"""

from __future__ import annotations

import math

import numpy as np

from ..grid import GridModel
from ..schema import NodeSchema, Param
from .state import State
from .step import StepContext, bad_param, on_check, on_init, step

SCHEMA = NodeSchema(
    "ruin_shield", "simulation", "Ruin Shield",
    "Each frame, each point loses some shield at random; weak points start damaged.",
    (
        Param("input", "strs", ("*",), "Symbols of the points affected ('*' = all)"),
        Param("p", "float", 0.01, "Probability that a point is struck in one frame", min=0.0, max=1.0),
        Param("damage", "float", 0.2, "Shield lost by a struck point", min=0.0, max=1.0),
        Param("weak_points", "tables", (),
              "Weak spots: tables {position = [x, y, z], radius = metres, damage = 0..1} damaged at frame 0"),
        Param("weak_symbols", "strs", (), "Symbols whose points all start damaged (weak points by mask)"),
        Param("weak_damage", "float", 1.0, "Initial composite of the points of weak_symbols", min=0.0, max=1.0),
    ),
    reads=("shield", "composite"),
    writes=("shield", "composite"),
)


def _weak_table(i: int, table) -> tuple[np.ndarray, float, float]:
    """(position (3,), radius, damage) of weak point ``i``; raises ParameterError naming the bad key."""
    where = f"weak_points[{i}]"
    known = {"position", "radius", "damage"}
    extra = set(table) - known
    if extra:
        raise bad_param("ruin_shield", f"{where}.{sorted(extra)[0]}", table[sorted(extra)[0]],
                        "only keys position, radius, damage")
    pos = table.get("position")
    if (not isinstance(pos, list | tuple) or len(pos) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in pos)):
        raise bad_param("ruin_shield", f"{where}.position", pos, "a list of three numbers [x, y, z]")
    r = table.get("radius")
    if isinstance(r, bool) or not isinstance(r, int | float) or not math.isfinite(r) or r <= 0:
        raise bad_param("ruin_shield", f"{where}.radius", r, "a positive number of metres")
    d = table.get("damage", 1.0)
    if isinstance(d, bool) or not isinstance(d, int | float) or not (0.0 <= d <= 1.0):
        raise bad_param("ruin_shield", f"{where}.damage", d, "a number in [0, 1]")
    return np.asarray(pos, dtype=np.float64), float(r), float(d)


@on_check(SCHEMA)
def check(grid: GridModel, params) -> None:
    """Validate the weak point tables (position, radius > 0, damage in [0, 1])."""
    for i, t in enumerate(params.weak_points):
        _weak_table(i, t)


@step(SCHEMA)
def ruin_shield(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """Strike each selected point with probability ``p``: shield (N,) float32 -= damage, clipped at 0."""
    draw = ctx.rng.random(grid.n, dtype=np.float32)
    hit = draw < np.float32(params.p)
    if tuple(params.input) != ("*",):
        hit &= grid.select(params.input)
    shield = state.shield
    shield[hit] -= np.float32(params.damage)
    np.maximum(shield, 0.0, out=shield)


def weak_mask(grid: GridModel, params) -> tuple[np.ndarray, np.ndarray]:
    """``(mask (N,) bool, damage (N,) float32)``: the weak points of ``params`` and their initial composite."""
    damage = np.zeros(grid.n, np.float32)
    mask = np.zeros(grid.n, bool)
    for i, t in enumerate(params.weak_points):  # a handful of user-placed spots
        pos, r, d = _weak_table(i, t)
        diff = grid.points - pos
        near = np.einsum("ij,ij->i", diff, diff) <= r * r
        mask |= near
        damage[near] = np.maximum(damage[near], np.float32(d))
    if params.weak_symbols:
        sel = grid.select(params.weak_symbols)
        mask |= sel
        damage[sel] = np.maximum(damage[sel], np.float32(params.weak_damage))
    return mask, damage


@on_init(SCHEMA)
def init_weak_points(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """Frame 0: weak points get shield 0 and composite = max(composite, their damage)."""
    mask, damage = weak_mask(grid, params)
    if not mask.any():
        return
    state.shield[mask] = 0.0
    np.maximum(state.composite, damage, out=state.composite)
