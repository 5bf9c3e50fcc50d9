"""Collapse (thesis 4.2, 5.3.1): destroyed points pull their surroundings down with them, under gravity.

Per frame, for every live point ``i`` (composite < 1) of the ``input`` symbols::

    pull_i  = strength · (1 − e_i / radius) · (1 − support_resistance · S_i)     a hole within ``radius``
    slide_i = min(1, slope_pull · REFERENCE_CELL / cell_size) · (gone upslope neighbours / upslope neighbours)
              · (1 − support_resistance · support_i)                               on slopes only
    composite_i = min(1, composite_i + pull_i + slide_i)

Gravity decides who can be pulled: pieces fall, they do not climb. On steep surfaces (walls: ``n_z <=
slope_min_nz``, with ``n_z`` the normal z of the point's largest face) a point is pulled only by a hole at or
above it (its BFS source lies no lower than half a cell below it): a wall loses material beside and below its
holes and from its top down, and a soaked wall foot does not eat its way up the wall; a wall point feels
``wall_factor`` of the pull (masonry stands better than a span). Roofs and other spans (``n_z >
slope_min_nz``) are pulled from every side, and lower tiles slide when the upper ones go. What rests on the
ground (points of :mod:`.surface`'s ground band facing up) is held by it and never pulled.

``e_i = max(0, r_i − h_s)`` is the distance to the hole's edge, which lies half a point spacing beyond its
last destroyed point ``s`` (the BFS source): ``h_s = min(√a_s, cell_size) / 2`` with ``a_s`` the surface the
point stands for (:mod:`.surface`). Measured so, a hole's rim moves at ``strength · radius / 2`` metres per frame
at any cell size (measured from the points, it would move at ``strength · (radius − cell_size) / 2``), also
where a model's faces are cut finer than the lattice (0.1 m tile strips on 0.2 m cells: there points lie closer
than the cell, and an edge half a cell out grew the holes a fifth faster).
``r_i`` comes from a *circular* BFS over the CSR graph, from all hole borders at once (numpy frontier
expansion, one pass per hop, at most about ``1.5 · radius / cell_size`` hops): each reached point
inherits the hole point that reached it and ``r_i`` is the straight distance to that point; points
farther than ``radius`` are not expanded. ``S_i`` is the largest support met on the way from the hole
to ``i`` (``i`` included): a beam holds the tiles behind it, not only its own. ``radius`` is in metres,
so the pulled area, and the speed of a hole's rim (about ``strength · radius / 2`` metres per frame),
do not depend on the cell size.

The slope term is the thesis' "lower tiles fall when the upper ones go": on a slope (``slope_min_nz <
n_z < slope_max_nz``, ``n_z`` of the point's largest face), a point whose upslope neighbours are gone hangs on
nothing. It acts row by row, so it is scaled by ``REFERENCE_CELL / cell_size``: the slide then runs
down a slope at the same speed in metres per frame at any resolution.
"""

from __future__ import annotations

import math

import numpy as np

from ..geom.csr import owners, row_entries
from ..grid import GridModel
from ..schema import NodeSchema, Param
from .state import State
from .step import REFERENCE_CELL, StepContext, bad_param, on_check, step
from .surface import surface_of

SCHEMA = NodeSchema(
    "collapse", "simulation", "Collapse",
    "Destroyed points pull their neighbours within a radius; lower roof tiles fall when the upper ones go.",
    (
        Param("input", "strs", ("*",), "Symbols of the points that can be pulled ('*' = all)"),
        Param("radius", "float", 0.5, "Reach of a hole (m)", min=0.0, unit="m"),
        Param("strength", "float", 0.25, "Composite added per frame right next to a hole", min=0.0, max=1.0),
        Param("slope_pull", "float", 0.5,
              "Extra pull per frame on a slope point whose upslope neighbours are all gone (0.1 m cells)",
              min=0.0, max=1.0),
        Param("wall_factor", "float", 0.5,
              "Share of the pull a wall point feels (masonry stands better than a span)", min=0.0, max=1.0),
        Param("support_resistance", "float", 0.9, "How much full support resists the pull (0..1)",
              min=0.0, max=1.0),
        Param("slope_min_nz", "float", 0.2, "Slopes: normal z above this …", min=-1.0, max=1.0),
        Param("slope_max_nz", "float", 0.97, "… and below this (flat tops and walls are not slopes)",
              min=-1.0, max=1.0),
    ),
    reads=("support", "composite"),
    writes=("composite",),
)


@on_check(SCHEMA)
def check(grid: GridModel, params) -> None:
    """The slope range must not be empty."""
    if params.slope_min_nz >= params.slope_max_nz:
        raise bad_param("collapse", "slope_min_nz", params.slope_min_nz,
                        f"a number below slope_max_nz = {params.slope_max_nz!r}")


def circular_bfs(points: np.ndarray, indptr: np.ndarray, indices: np.ndarray, seeds: np.ndarray,
                 passable: np.ndarray, radius: float, max_hops: int,
                 carry: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Multi-source circular BFS over a CSR graph.

    From all ``seeds`` (S,) int64 at once, expand one hop per pass through ``passable`` (N,) bool points.
    A point reached in a pass takes the seed of the nearest of the frontier points that reached it (ties:
    the highest seed index) and is kept only when within ``radius`` (straight distance) of that seed.
    ``carry`` (N,) float64, optional: the smallest, over the frontier points that reached a point, of the
    running maximum of ``carry`` along their paths (the point's own value included) is returned.

    Returns ``(dist (N,) float64, inf where unreached; source (N,) int64 seed point, -1 where unreached;
    path_max (N,) float64, -inf where unreached)``.
    """
    n = len(points)
    dist = np.full(n, np.inf)
    source = np.full(n, -1, np.int64)
    path = np.full(n, -np.inf)
    cv = np.zeros(n) if carry is None else np.asarray(carry, np.float64)
    seeds = np.asarray(seeds, np.int64)
    dist[seeds] = 0.0
    source[seeds] = seeds
    path[seeds] = cv[seeds]
    frontier = seeds
    best = np.full(n, np.inf)  # scratch, reset after each pass
    r2 = radius * radius
    for _ in range(max_hops):  # one pass per hop
        if len(frontier) == 0:
            break
        offs, counts = row_entries(indptr, frontier)
        if len(offs) == 0:
            break
        cand = indices[offs].astype(np.int64)
        src = np.repeat(source[frontier], counts)
        via = np.repeat(path[frontier], counts)
        ok = passable[cand] & (source[cand] < 0)
        cand, src, via = cand[ok], src[ok], via[ok]
        diff = points[cand] - points[src]
        d2 = np.einsum("ij,ij->i", diff, diff)
        ok = d2 <= r2
        cand, src, via, d2 = cand[ok], src[ok], via[ok], d2[ok]
        if len(cand) == 0:
            break
        np.minimum.at(best, cand, d2)
        win = d2 == best[cand]
        cand, src, via, d2 = cand[win], src[win], via[win], d2[win]
        best[cand] = np.inf
        np.maximum.at(source, cand, src)  # source[cand] was -1
        np.minimum.at(best, cand, via)
        path[cand] = np.maximum(best[cand], cv[cand])
        best[cand] = np.inf
        dist[cand] = np.sqrt(d2)
        new = np.zeros(n, bool) if len(cand) > n // 64 else None
        if new is not None:
            new[cand] = True
            frontier = np.flatnonzero(new)
        else:
            frontier = np.unique(cand)
    return dist, source, path


def _static(cache: dict, grid: GridModel, params) -> dict:
    st = cache.get("static")
    if st is None:
        surf = surface_of(grid)
        nz = surf.nz  # of each point's largest face: a wall top under the eaves is wall, at any cell size
        slope = (nz > params.slope_min_nz) & (nz < params.slope_max_nz)
        src = owners(grid.degree())
        dst = grid.indices.astype(np.int64)
        eps = 1e-6 * grid.cell_size
        up = slope[src] & (grid.points[dst, 2] > grid.points[src, 2] + eps)
        up_count = np.bincount(src[up], minlength=grid.n).astype(np.float64)
        st = {"slope": slope, "up_count": up_count, "eps": eps, "steep": nz <= params.slope_min_nz,
              "grounded": surf.ground & (nz > 0.5),
              # half a point spacing: where a hole's edge lies beyond its last destroyed point
              "half": 0.5 * np.minimum(np.sqrt(np.maximum(surf.area, 0.0)), grid.cell_size),
              "hops": max(1, math.ceil(1.5 * params.radius / grid.cell_size) + 1) if params.radius > 0 else 0}
        cache["static"] = st
    return st


def _around(grid: GridModel, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(owner, neighbour)`` int64 for every edge leaving the points ``pts`` (owner indexes ``pts``)."""
    offs, counts = row_entries(grid.indptr, pts)
    return owners(counts), grid.indices[offs].astype(np.int64)


def collapse_pull(grid: GridModel, destroyed: np.ndarray, support: np.ndarray, params,
                  static: dict | None = None) -> np.ndarray:
    """(N,) float64 composite added to every live point by the holes (0 on destroyed points).

    ``destroyed`` (N,) bool, ``support`` (N,) float32/float64 in [0, 1]. Work is proportional to the
    holes' edges and the points within reach, not to the grid.
    """
    st = _static({} if static is None else static, grid, params)
    n = grid.n
    pull = np.zeros(n)
    dead = np.flatnonzero(destroyed)
    if len(dead) == 0:
        return pull
    alive = ~destroyed
    owner, nb = _around(grid, dead)
    sup = np.clip(np.asarray(support, np.float64), 0.0, 1.0)
    rb = params.support_resistance
    if st["hops"] > 0 and params.strength > 0:
        border = np.bincount(owner, weights=alive[nb], minlength=len(dead)) > 0
        dist, source, held = circular_bfs(grid.points, grid.indptr, grid.indices, dead[border], alive,
                                          params.radius + 0.5 * grid.cell_size, st["hops"],
                                          carry=np.where(alive, sup, 0.0))
        reached = np.flatnonzero(alive & np.isfinite(dist) & ~st["grounded"])
        z = grid.points[:, 2]
        climbs = st["steep"][reached] & (z[source[reached]] < z[reached] - 0.5 * grid.cell_size)
        reached = reached[~climbs]
        edge = np.maximum(dist[reached] - st["half"][source[reached]], 0.0)  # from the hole's edge
        pull[reached] = params.strength * (1.0 - edge / params.radius) * (1.0 - rb * held[reached])
        pull[reached[st["steep"][reached]]] *= params.wall_factor
    if params.slope_pull > 0:
        # a live slope point below a destroyed neighbour: one of its upslope neighbours is gone
        below = alive[nb] & st["slope"][nb] & (grid.points[dead[owner], 2] > grid.points[nb, 2] + st["eps"])
        hung = nb[below & ~st["grounded"][nb]]
        if len(hung):
            gone = np.bincount(hung, minlength=n)
            pts = np.unique(hung)
            slide = min(1.0, params.slope_pull * REFERENCE_CELL / grid.cell_size)
            pull[pts] += slide * gone[pts] / st["up_count"][pts] * (1.0 - rb * sup[pts])
    return pull


@step(SCHEMA)
def collapse(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """composite (N,) float32 += pull + slide (see the module docstring), clipped at 1."""
    comp = state.composite
    destroyed = comp >= 1.0
    if not destroyed.any():
        return
    pull = collapse_pull(grid, destroyed, state.support, params, ctx.cache)
    if tuple(params.input) != ("*",):
        pull[~grid.select(params.input)] = 0.0
    np.add(comp, pull.astype(np.float32), out=comp)
    np.minimum(comp, np.float32(1.0), out=comp)
