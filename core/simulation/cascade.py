"""Rain Cascade (thesis 4.2, 5.3.1): the water that landed runs down the surface, highest points first,
the material soaks up its share, and the rest leaves the building.

Each frame the running water ``W`` of every live point (what landed on it, :mod:`.rain_cast`'s ``runoff``,
plus what flowed into it) is handled in height order, highest first:

- the material soaks up ``min(absorption · own + f · inflow, room)`` into its moisture (the ``rain``
  layer): of the rain that landed on it the fraction ``absorption``, of the water running in from above
  ``f = 1 − (1 − absorption)^(cell_size / 0.1 m)`` — what a 0.1 m cell of path soaks up, the exponent keeps
  it per metre of path at any resolution — and at most ``room = capacity · a − rain`` (``a`` the point's
  surface per 0.1 m cell, :mod:`.surface`): a soaked material takes no more, the water runs on;
- the rest flows to its strictly lower live neighbours, split in proportion to the height drop;
- at a point with no lower live neighbour (a bottom) the rest leaves the building when the point is a
  drip edge (an open edge of the surface: eaves, sills), on the ground, or on the rim of a hole; elsewhere
  (a pit, a flat roof) it ponds up to ``pond · a`` more moisture and the overflow spills off the building.

Destroyed points (holes, composite >= 1) interrupt the flow: water that lands on them falls through (it
leaves the building). Shield does not act here — it slows corrosion (:mod:`.corrode`), once. The budget
holds exactly, per frame: ``landed = soaked + ponded + left`` (the step keeps the three sums, float64, in
its cache as ``ledger``), so with :mod:`.rain_cast`'s evaporation, ``rain in = Δ held + evaporated + left``.
``runoff`` becomes the water that ran over each point (``W``; on destroyed points what landed there).

The flow is computed by *levels*: level 0 holds the points with no higher neighbour sending to them,
level k+1 the points whose senders are all in levels <= k (Kahn's order of the downhill graph). All
points of a level are final when it is reached and send only to later levels, so each level is a few
numpy gathers and one ``bincount``. The levels are built once, on the whole surface: removing points
(holes) keeps every remaining edge going from an earlier to a later level, so only the split of each
point's outflow among its *live* lower neighbours depends on the holes — it is recomputed around the
points that changed when the set of destroyed points changes. The plain highest-first Python loop of
the thesis is ``cascade_reference`` in tests/oracles.py, the reference of the tests and the benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geom.csr import offsets_of, owners, ranges, row_entries
from ..grid import GridModel
from ..schema import NodeSchema, Param
from .state import State
from .step import REFERENCE_CELL, StepContext, step
from .surface import REFERENCE_AREA, neighbour_any, surface_of

SCHEMA = NodeSchema(
    "cascade", "simulation", "Cascade",
    "Rain runs down to lower points; the material soaks up its share; the rest drips off edges and holes.",
    (
        Param("absorption", "float", 0.3,
              "Fraction of the rain landing on it, and of the water passing over 0.1 m of it, that the "
              "material soaks up", min=0.0, max=1.0),
        Param("capacity", "float", 4.0, "Moisture a soaked material holds (water per 0.1 m cell)",
              min=0.0, max=1000.0),
        Param("pond", "float", 1.0, "Water a pit or flat roof holds on top of that before it spills "
              "(water per 0.1 m cell)", min=0.0, max=1000.0),
    ),
    reads=("rain", "runoff", "composite"),
    writes=("rain", "runoff"),
)


@dataclass
class Levels:
    """The downhill graph of the surface, ordered by levels (static: built once per grid).

    Attributes
    ----------
    src, dst : (E,) int64 edges (strictly downhill), grouped by the level of ``src``
    drop : (E,) float64 height drop of each edge (> 0)
    edge_ptr : (L + 1,) int64 edge slice of each level
    targets : list of (L,) arrays: the distinct ``dst`` of each level, int64
    inverse : list of (L,) arrays: per edge of the level, its index into ``targets``, int64
    n : number of points N
    out_start, out_count : (N,) int64 the (contiguous) edge range of each point's downhill edges
    in_edges, in_ptr : the edges into each point, CSR by ``dst``
    """

    src: np.ndarray
    dst: np.ndarray
    drop: np.ndarray
    edge_ptr: np.ndarray
    targets: list[np.ndarray]
    inverse: list[np.ndarray]
    n: int
    out_start: np.ndarray
    out_count: np.ndarray
    in_edges: np.ndarray
    in_ptr: np.ndarray

    @property
    def n_levels(self) -> int:
        """Number of levels L."""
        return len(self.edge_ptr) - 1


@dataclass
class Live:
    """What depends on the holes: ``alive`` (N,) bool, ``frac`` (E,) float64 share of ``src``'s outflow
    going to ``dst`` (0 when either is destroyed), ``has_out`` (N,) bool live points with a live lower
    neighbour."""

    alive: np.ndarray
    frac: np.ndarray
    has_out: np.ndarray

    @property
    def dead(self) -> np.ndarray:
        """(D,) int64 destroyed points."""
        d = self.__dict__.get("_dead")
        if d is None:
            d = np.flatnonzero(~self.alive)
            self.__dict__["_dead"] = d
        return d


def build_levels(z: np.ndarray, indptr: np.ndarray, indices: np.ndarray, eps: float) -> Levels:
    """The level structure of the downhill graph (Kahn's algorithm, one numpy pass per level).

    ``z`` (N,) float64 heights, CSR ``indptr`` (N+1,) / ``indices`` (E2,); an edge goes from a point to a
    neighbour lower by more than ``eps``.
    """
    n = len(z)
    src = owners(np.diff(indptr))
    dst = indices.astype(np.int64)
    drop = z[src] - z[dst]
    keep = drop > eps
    src, dst, drop = src[keep], dst[keep], drop[keep]
    out_ptr = offsets_of(np.bincount(src, minlength=n))
    indeg = np.bincount(dst, minlength=n)
    frontier = np.flatnonzero(indeg == 0)
    edge_order, edge_ptr, targets, inverse = [], [0], [], []
    while len(frontier):  # one iteration per level (the longest downhill path)
        e, counts = row_entries(out_ptr, frontier)
        total = len(e)
        if total == 0:
            break
        edge_order.append(e)
        edge_ptr.append(edge_ptr[-1] + total)
        u, inv = np.unique(dst[e], return_inverse=True)
        targets.append(u)
        inverse.append(inv.reshape(-1))
        indeg[u] -= np.bincount(inv, minlength=len(u))
        frontier = u[indeg[u] == 0]
    order = np.concatenate(edge_order) if edge_order else np.zeros(0, np.int64)
    src, dst, drop = src[order], dst[order], drop[order]
    out_count = np.bincount(src, minlength=n)
    out_start = np.full(n, len(src), np.int64)
    np.minimum.at(out_start, src, np.arange(len(src), dtype=np.int64))
    in_edges = np.argsort(dst, kind="stable")
    in_ptr = offsets_of(np.bincount(dst, minlength=n))
    return Levels(src, dst, drop, np.asarray(edge_ptr, np.int64), targets, inverse, n, out_start, out_count,
                  in_edges, in_ptr)


def live_weights(levels: Levels, alive: np.ndarray, previous: Live | None = None) -> Live:
    """Split of each live point's outflow among its live lower neighbours, by height drop.

    With ``previous`` (the weights for another set of holes) only the points whose own state or whose
    lower neighbours' state changed are recomputed — with the same arithmetic, so the result is exactly
    the full computation's.
    """
    alive = np.asarray(alive, bool)
    if previous is None:
        pts = np.flatnonzero(levels.out_count > 0)
        frac = np.zeros(len(levels.src))
        has_out = np.zeros(levels.n, bool)
    else:
        changed = np.flatnonzero(alive != previous.alive)
        upstream = levels.src[levels.in_edges[row_entries(levels.in_ptr, changed)[0]]]
        pts = np.unique(np.concatenate([changed, upstream]))
        pts = pts[levels.out_count[pts] > 0]
        frac = previous.frac.copy()
        has_out = previous.has_out.copy()
        has_out[changed] = False
    if len(pts):
        counts = levels.out_count[pts]
        e = ranges(levels.out_start[pts], counts)
        w = np.where(alive[levels.src[e]] & alive[levels.dst[e]], levels.drop[e], 0.0)
        total = np.add.reduceat(w, np.cumsum(counts) - counts)
        tot_e = np.repeat(total, counts)
        frac[e] = np.divide(w, tot_e, out=np.zeros_like(w), where=w > 0)
        has_out[pts] = total > 0
    return Live(alive.copy(), frac, has_out)


@dataclass
class Flow:
    """Result of one cascade. ``through`` (N,) float64: own water + inflow (0 at destroyed points); the
    other per-point figures, each (N,) float64, follow from it: ``absorbed`` (what the material soaked up:
    ``through · absorb``, or with a ``room`` ``min(own · absorb_own + inflow · absorb, room)``), ``kept`` (the
    rest at bottoms, points with no live lower neighbour; destroyed points keep their own water),
    ``outflow`` (what left toward the lower neighbours) and ``held`` = absorbed + kept."""

    through: np.ndarray
    water: np.ndarray
    absorb: np.ndarray
    live: Live
    room: np.ndarray | None = None
    absorb_own: float = 0.0

    @property
    def absorbed(self) -> np.ndarray:
        """(N,) float64 (computed once; do not modify)."""
        got = self.__dict__.get("_absorbed")
        if got is not None:
            return got
        if self.room is None:
            a = self.through * self.absorb
        else:  # min(own · absorb_own + inflow · absorb, room), with few temporaries
            a = self.through - self.water
            a *= self.absorb
            a += self.water * self.absorb_own
            np.minimum(a, self.room, out=a)
        a[self.live.dead] = 0.0
        self.__dict__["_absorbed"] = a
        return a

    @property
    def outflow(self) -> np.ndarray:
        """(N,) float64."""
        return np.where(self.live.has_out, self.through - self.absorbed, 0.0)

    @property
    def kept(self) -> np.ndarray:
        """(N,) float64."""
        rest = np.where(self.live.has_out, 0.0, self.through - self.absorbed)
        return np.where(self.live.alive, rest, self.water)

    @property
    def held(self) -> np.ndarray:
        """(N,) float64 water each point holds after the cascade: absorbed + kept."""
        return self.absorbed + self.kept


def cascade_flow(levels: Levels, live: Live, water: np.ndarray, absorb: np.ndarray,
                 room: np.ndarray | None = None, absorb_own: float = 0.0) -> Flow:
    """Propagate ``water`` (N,) down ``levels`` (holes in ``live``); each live point soaks up the fraction
    ``absorb`` (N,) in [0, 1] (or one number for all) of the water passing it. With ``room`` (N,) >= 0, at
    most that, and of its own ``water`` the fraction ``absorb_own`` instead."""
    w = np.asarray(water, np.float64).copy()
    w[live.dead] = 0.0
    f = np.asarray(absorb, np.float64)
    ptr = levels.edge_ptr
    if room is None:
        coef = (1.0 - f[levels.src]) * live.frac
        for k in range(levels.n_levels):  # one pass per level, vectorized inside
            a, b = ptr[k], ptr[k + 1]
            flow = w[levels.src[a:b]] * coef[a:b]
            w[levels.targets[k]] += np.bincount(levels.inverse[k], weights=flow, minlength=len(levels.targets[k]))
        return Flow(w, np.asarray(water, np.float64), f, live)
    own = w.copy()
    fs = f[levels.src] if f.ndim else f
    rs = np.asarray(room, np.float64)[levels.src]
    os_ = own[levels.src]
    for k in range(levels.n_levels):
        a, b = ptr[k], ptr[k + 1]
        ws = w[levels.src[a:b]]
        o = os_[a:b]
        soak = np.minimum(o * absorb_own + (ws - o) * (fs[a:b] if f.ndim else fs), rs[a:b])
        flow = (ws - soak) * live.frac[a:b]
        w[levels.targets[k]] += np.bincount(levels.inverse[k], weights=flow, minlength=len(levels.targets[k]))
    return Flow(w, np.asarray(water, np.float64), f, live, np.asarray(room, np.float64), float(absorb_own))


def absorbed_fraction(grid: GridModel, absorption: float) -> np.ndarray:
    """(N,) float64 ``f = 1 − (1 − absorption)^(cell_size / REFERENCE_CELL)`` on every point."""
    return np.full(grid.n, path_fraction(grid, absorption))


def path_fraction(grid: GridModel, absorption: float) -> float:
    """``1 − (1 − absorption)^(cell_size / REFERENCE_CELL)``: what a cell of path soaks up of the water passing."""
    return 1.0 - (1.0 - absorption) ** (grid.cell_size / REFERENCE_CELL)


def height_eps(grid: GridModel) -> float:
    """Height differences at or below this (m) count as level (no flow between such neighbours)."""
    return 1e-6 * grid.cell_size


def levels_for(cache: dict, grid: GridModel, destroyed: np.ndarray) -> tuple[Levels, Live]:
    """The grid's :class:`Levels` (built once) and the :class:`Live` weights for ``destroyed`` (N,) bool
    (recomputed when the destroyed set changed), from and into ``cache``."""
    lv = cache.get("levels")
    if lv is None:
        lv = build_levels(grid.points[:, 2].astype(np.float64), grid.indptr, grid.indices, height_eps(grid))
        cache["levels"] = lv
    live = cache.get("live")
    if live is None or not np.array_equal(~destroyed, live.alive):
        live = live_weights(lv, ~destroyed, live)
        cache["live"] = live
    return lv, live


def bottoms_leaving(cache: dict, grid: GridModel, live: Live) -> tuple[np.ndarray, np.ndarray]:
    """``(bottoms (B,) int64, leaves (B,) bool)``: the live points with no live lower neighbour, and whether
    water left there drips off the building (an open edge, the ground, a hole's rim) rather than ponds.
    Kept in ``cache`` for the current holes."""
    got = cache.get("bottoms")
    if got is not None and got[0] is live:
        return got[1], got[2]
    surf = surface_of(grid)
    bottoms = np.flatnonzero(live.alive & ~live.has_out)
    leaves = surf.edge[bottoms] | surf.ground[bottoms]
    if len(live.dead):
        leaves |= neighbour_any(grid, ~live.alive, bottoms)
    cache["bottoms"] = (live, bottoms, leaves)
    return bottoms, leaves


@step(SCHEMA)
def cascade(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """rain (N,) float32 += what the material soaked up and what ponded; runoff (N,) float32 ← the water that
    ran over each point (what landed on destroyed points); in place (module docstring)."""
    destroyed = state.composite >= 1.0
    lv, live = levels_for(ctx.cache, grid, destroyed)
    area = ctx.cache.get("share")
    if area is None:
        area = ctx.cache["share"] = surface_of(grid).area / REFERENCE_AREA
    held = state.rain.astype(np.float64)
    room = params.capacity * area
    room -= held
    np.maximum(room, 0.0, out=room)
    landed = state.runoff.astype(np.float64)
    flow = cascade_flow(lv, live, landed, np.float64(path_fraction(grid, params.absorption)), room,
                        params.absorption)
    soaked = flow.absorbed
    bottoms, leaves = bottoms_leaving(ctx.cache, grid, live)
    rest = flow.through[bottoms] - soaked[bottoms]
    ponds = bottoms[~leaves]
    pond_room = np.maximum((params.capacity + params.pond) * area[ponds] - held[ponds] - soaked[ponds], 0.0)
    ponded = np.minimum(rest[~leaves], pond_room)
    gain = soaked.copy()
    gain[ponds] += ponded
    # what leaves: the rest at drip edges, ground and hole rims, the overflow of pits, the rain on holes
    left = float(rest[leaves].sum()) + float((rest[~leaves] - ponded).sum()) + float(landed[live.dead].sum())
    ctx.cache["ledger"] = {"landed": float(landed.sum()), "soaked": float(soaked.sum()),
                           "ponded": float(ponded.sum()), "left": left}
    state.rain[...] = (held + gain).astype(np.float32)
    through = flow.through
    through[live.dead] = landed[live.dead]
    state.runoff[...] = through
