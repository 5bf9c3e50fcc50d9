"""The aging plan: what aging a frame computes that does not depend on the frame's state, kept between frames.

Most of the work of :func:`age_model` depends on the model, the grid and the node parameters only: the
welded surface a node ages with its point normals and edges, the grid point each surface point takes
its state from, the pieces ``resolution`` cuts a face into, every instance placed and its deformation
weights. An :class:`AgingPlan` keeps those results so that a frame costs gathers and masks over its
state (scrubbing a baked cache ages each frame once, in a few milliseconds).

A result kept by :meth:`AgingPlan.memo` is stored with the inputs it was computed from and reused only
when the inputs are equal (same shapes, dtypes and values), so a plan never changes a result:
``age_model(..., plan=p)`` equals ``age_model(...)`` for any state, in any order of frames. A node
whose inputs depend on the state (faces an earlier node moved or removed) computes afresh instead.
Kept arrays are read-only.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..geom.csr import local_index, owners, ranges
from ..geom.spatial import NearestHash
from ..grammar.model import ProceduralModel
from ..grid import GridModel
from .transfer import grid_hash

_SERIAL = itertools.count(1)


def _frozen(x) -> bool:
    """True for an array that is read-only and owns its data (a result kept by a memo): its values cannot change."""
    return isinstance(x, np.ndarray) and not x.flags.writeable and x.base is None


def _same(a, b) -> bool:
    if a is b and _frozen(a):  # a kept result passed on by the next node: the same values without comparing them
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape
                and a.dtype == b.dtype and np.array_equal(a, b))
    return type(a) is type(b) and a == b


def _keep(x):
    """A frozen copy of a memo input or result (arrays copied and made read-only, tuples recursed; an array that is
    frozen already is kept as it is)."""
    if _frozen(x):
        return x
    if isinstance(x, np.ndarray):
        y = x.copy()
        y.flags.writeable = False
        return y
    if isinstance(x, tuple) and not hasattr(x, "_fields"):
        return tuple(_keep(v) for v in x)
    return x


def _freeze(x):
    """Make the arrays of a memo result read-only in place (results are shared between frames)."""
    if isinstance(x, np.ndarray):
        x.flags.writeable = False
    elif isinstance(x, tuple | list):
        for v in x:
            _freeze(v)
    elif isinstance(x, dict):
        for v in x.values():
            _freeze(v)
    elif hasattr(x, "__dataclass_fields__"):
        for k in x.__dataclass_fields__:
            _freeze(getattr(x, k))
    return x


@dataclass
class AssetBlock:
    """Every instance of one asset, placed (the undeformed geometry :meth:`ProceduralModel.realize` gives).

    asset : int index into ``Inserts.names``; name : the asset name; mesh : the asset Mesh
    inst : (n,) int64 instance indices of this asset, increasing
    world : (n, p, 3) float64 the asset's points placed by each instance's transform
    weights : (n, p, 4) float64 bilinear weights of each point over its slot's unit corners
        (UNIT_CORNERS order), the deformation of a slot's corners is spread over the instance with them
    grid : (n, p) int64 nearest grid point of each placed point
    lo, hi : (n, 3) float64 bounds of each placed instance
    """

    asset: int
    name: str
    mesh: object
    inst: np.ndarray
    world: np.ndarray
    weights: np.ndarray
    grid: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


@dataclass
class InstanceBins:
    """A uniform XY grid over the instances' undeformed bounds, for "which instances may lie under these
    points" (debris landing).

    origin : (2,) float64; cell : float; dims : (2,) int64
    keys : (K,) int64 sorted cell keys of (cell, instance) pairs; inst : (K,) int64 their instances
    lo, hi : (I, 3) float64 bounds per instance (inf / -inf for instances with no placed points)
    """

    origin: np.ndarray
    cell: float
    dims: np.ndarray
    keys: np.ndarray
    inst: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def below(self, starts: np.ndarray, pad: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Instances that may hold a point straight below one of ``starts`` (R, 3): their bounds grown by
        their ``pad`` (m; (I,) per instance or one float) hold the start in XY and reach below it.

        Returns ``(start (K,) int64, instance (K,) int64)`` pairs."""
        starts = np.asarray(starts, np.float64).reshape(-1, 3)
        xy = starts[:, :2]
        none = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        if len(xy) == 0 or len(self.keys) == 0:
            return none
        pads = np.broadcast_to(np.asarray(pad, np.float64), (len(self.lo),))
        top = float(pads.max(initial=0.0))
        c0 = np.floor((xy - top - self.origin) / self.cell).astype(np.int64)
        c1 = np.floor((xy + top - self.origin) / self.cell).astype(np.int64)
        np.clip(c0, 0, self.dims - 1, out=c0)
        np.clip(c1, 0, self.dims - 1, out=c1)
        span = np.maximum(c1 - c0 + 1, 0)
        n = span[:, 0] * span[:, 1]
        ray = owners(n)
        local = local_index(n)
        cx = c0[ray, 0] + local % span[ray, 0]
        cy = c0[ray, 1] + local // span[ray, 0]
        key = cx + self.dims[0] * cy
        first = np.searchsorted(self.keys, key, side="left")
        count = np.searchsorted(self.keys, key, side="right") - first
        m = int(count.sum())
        if m == 0:
            return none
        pair_ray = np.repeat(ray, count)
        at = ranges(first, count)
        inst = self.inst[at]
        p = starts[pair_ray]
        grow = pads[inst][:, None]
        lo, hi = self.lo[inst] - grow, self.hi[inst] + grow
        ok = np.all((p[:, :2] >= lo[:, :2]) & (p[:, :2] <= hi[:, :2]), axis=1) & (lo[:, 2] < p[:, 2])
        return pair_ray[ok], inst[ok]


class AgingPlan:
    """State-independent aging work for one (model, grid), reused from frame to frame.

    Parameters
    ----------
    model : the procedural model to age; grid : its grid (both must be the ones passed to age_model)
    lookup : optional prebuilt NearestHash of the grid points

    ``hits`` / ``misses`` count the memo lookups that reused / computed a result.
    """

    def __init__(self, model: ProceduralModel, grid: GridModel, lookup: NearestHash | None = None) -> None:
        self.model = model
        self.grid = grid
        self._lookup = lookup
        self._memo: dict[tuple, tuple] = {}
        self._model_grid: np.ndarray | None = None
        self._blocks: list[AssetBlock] | None = None
        self._bins: InstanceBins | None = None
        self._rows: tuple | None = None
        self.hits = 0
        self.misses = 0
        self.rooms: dict[str, int] = {}  # rows of the largest working arrays aged so far (AgingContext.extend)

    # ------------------------------------------------------------------ lookups
    @property
    def lookup(self) -> NearestHash:
        """The grid's point hash (built on first use)."""
        if self._lookup is None:
            self._lookup = grid_hash(self.grid)
        return self._lookup

    def nearest(self, points: np.ndarray) -> np.ndarray:
        """(M,) int64 nearest grid point of each of ``points`` (M, 3) (not kept)."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros(0, np.int64)
        return self.lookup.nearest(points)[0]

    def memo(self, key: tuple, inputs: tuple, compute):
        """``compute()``, or the result kept under ``key`` when it was computed from equal ``inputs``.

        inputs : tuple of arrays and plain values the result is a function of (compared by value)
        compute : () -> result (arrays, tuples, dicts or dataclasses of them; made read-only when kept)
        """
        hit = self._memo.get(key)
        if hit is not None and len(hit[0]) == len(inputs) and all(_same(a, b) for a, b in zip(hit[0], inputs)):
            self.hits += 1
            return hit[1]
        self.misses += 1
        out = _freeze(compute())
        self._memo[key] = (tuple(_keep(x) for x in inputs), out)
        return out

    @staticmethod
    def next_serial() -> int:
        """A number no other call returns (in this process): identifies a kept topology."""
        return next(_SERIAL)

    def model_point_grid(self) -> np.ndarray:
        """(P,) int64 nearest grid point of every point of the model mesh."""
        if self._model_grid is None:
            self._model_grid = _freeze(self.nearest(self.model.mesh.points))
        return self._model_grid

    # ------------------------------------------------------------------ instances
    def asset_blocks(self) -> list[AssetBlock]:
        """Every instance placed, one block per asset with a mesh, in ``Inserts.names`` order."""
        if self._blocks is None:
            blocks = _asset_blocks(self)
            for b in blocks:  # the plan's own arrays only: the asset meshes belong to the model
                _freeze((b.inst, b.world, b.weights, b.grid, b.lo, b.hi))
            self._blocks = blocks
        return self._blocks

    def instance_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """``(block (I,) int64, row (I,) int64)``: where each instance is in :meth:`asset_blocks` (-1 when its
        asset has no mesh)."""
        if self._rows is None:
            n = self.model.inserts.n
            block, row = np.full(n, -1, np.int64), np.full(n, -1, np.int64)
            for i, b in enumerate(self.asset_blocks()):
                block[b.inst], row[b.inst] = i, np.arange(len(b.inst))
            self._rows = _freeze((block, row))
        return self._rows

    def instance_bins(self) -> InstanceBins:
        """XY bins over the undeformed instances (built on first use)."""
        if self._bins is None:
            self._bins = _freeze(_instance_bins(self.model.inserts.n, self.asset_blocks()))
        return self._bins


def _asset_blocks(plan: AgingPlan) -> list[AssetBlock]:
    model = plan.model
    ins = model.inserts
    out = []
    for a, name in enumerate(ins.names):
        idx = np.flatnonzero(ins.asset == a).astype(np.int64)
        if len(idx) == 0 or name not in model.assets:
            continue
        asset = model.assets[name]
        hom = np.c_[asset.points, np.ones(asset.n_points)]  # (p, 4)
        tr = ins.transform[idx]
        world = np.einsum("ikl,pl->ipk", tr, hom)[..., :3]  # (n, p, 3), as ProceduralModel.realize
        p = asset.n_points
        o, ex, ey = tr[:, None, :3, 3], tr[:, None, :3, 0], tr[:, None, :3, 1]
        r = world - o
        g11, g12, g22 = (ex * ex).sum(-1), (ex * ey).sum(-1), (ey * ey).sum(-1)
        b1, b2 = (ex * r).sum(-1), (ey * r).sum(-1)
        det = g11 * g22 - g12 * g12
        ok = np.abs(det) > 1e-18
        safe = np.where(ok, det, 1.0)
        uu = np.where(ok, (g22 * b1 - g12 * b2) / safe, 0.5).clip(0.0, 1.0)
        vv = np.where(ok, (g11 * b2 - g12 * b1) / safe, 0.5).clip(0.0, 1.0)
        # bilinear weights of the unit corners in UNIT_CORNERS order: (0,0), (1,0), (1,1), (0,1)
        w = np.stack([(1 - uu) * (1 - vv), uu * (1 - vv), uu * vv, (1 - uu) * vv], axis=-1)
        grid = plan.nearest(world.reshape(-1, 3)).reshape(len(idx), p)
        if p:
            lo, hi = world.min(axis=1), world.max(axis=1)
        else:
            lo, hi = np.full((len(idx), 3), np.inf), np.full((len(idx), 3), -np.inf)
        out.append(AssetBlock(a, name, asset, idx, np.ascontiguousarray(world), w, grid, lo, hi))
    return out


def _instance_bins(n_inst: int, blocks: list[AssetBlock]) -> InstanceBins:
    lo = np.full((n_inst, 3), np.inf)
    hi = np.full((n_inst, 3), -np.inf)
    for b in blocks:
        lo[b.inst], hi[b.inst] = b.lo, b.hi
    has = np.flatnonzero(np.all(lo <= hi, axis=1))
    if len(has) == 0:
        return InstanceBins(np.zeros(2), 1.0, np.ones(2, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64),
                            lo, hi)
    origin = lo[has, :2].min(axis=0)
    ext = (hi[has, :2] - lo[has, :2]).max(axis=1)
    cell = float(max(np.median(ext), 1e-6))
    c0 = np.floor((lo[has, :2] - origin) / cell).astype(np.int64)
    c1 = np.floor((hi[has, :2] - origin) / cell).astype(np.int64)
    dims = c1.max(axis=0) + 1
    span = c1 - c0 + 1
    n = span[:, 0] * span[:, 1]
    owner = owners(n)
    local = local_index(n)
    cx = c0[owner, 0] + local % span[owner, 0]
    cy = c0[owner, 1] + local // span[owner, 0]
    key = cx + dims[0] * cy
    order = np.argsort(key, kind="stable")
    return InstanceBins(origin, cell, dims, key[order], has[owner[order]], lo, hi)
