"""Split arithmetic (thesis 2.2.1, CGA): section lengths of a split and chunk counts of a repeat.

Everything is vectorized over scopes: one call resolves the same sections on S scopes of different
lengths. Sizes are :class:`core.schema.Size` values (absolute metres or relative weights).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import GeometryError
from ..geom.csr import local_index, offsets_of, owners
from ..schema import Size

REL_TOL = 1e-9
"""Relative tolerance of the arithmetic: lengths within ``REL_TOL × scope`` of each other are equal."""

MAX_CHUNKS = 2_000_000
"""Upper bound on the pieces one repeat may create (a guard against a size typed in mm instead of m)."""


class NoRoomError(GeometryError):
    """Relative sections got no room: the absolute sizes take the whole scope (or more).

    ``scopes`` (N,) int64 are the offending scope indices, ``lengths`` their lengths (metres) and
    ``absolute`` the metres the absolute sections take.
    """

    def __init__(self, scopes: np.ndarray, lengths: np.ndarray, absolute: float) -> None:
        self.scopes = scopes
        self.lengths = lengths
        self.absolute = absolute
        super().__init__(f"absolute sizes take {absolute:g} m of a scope {float(lengths[0]):g} m long, "
                         "leaving no room for the relative sizes")


def section_lengths(sizes: Sequence[Size], extent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lengths of the sections of a split on each scope.

    Parameters
    ----------
    sizes : K section sizes; relative ones share what the absolute ones leave, in proportion to
        their weights (``[2, 1r, 1r, 2]`` on 10 m gives 2, 3, 3, 2)
    extent : (S,) float64 scope lengths (metres, ≥ 0)

    Returns
    -------
    lengths : (S, K) float64 section lengths. Without relative sections, absolute sizes that overflow
        are clipped at the scope end (sections past it get length 0)
    remainder : (S,) float64 length no section covers (only without relative sections; else 0)

    Raises :class:`NoRoomError` when relative sections exist and the absolute ones leave no room.
    """
    extent = np.asarray(extent, dtype=np.float64).reshape(-1)
    k = len(sizes)
    values = np.array([s.value for s in sizes], dtype=np.float64)
    rel = np.array([s.relative for s in sizes], dtype=bool)
    s = len(extent)
    if k == 0:
        return np.zeros((s, 0)), extent.copy()
    absolute = float(values[~rel].sum())
    if rel.any():
        room = extent - absolute
        bad = room <= REL_TOL * np.maximum(extent, 1e-300)
        if bad.any():
            idx = np.flatnonzero(bad)
            raise NoRoomError(idx, extent[idx], absolute)
        weights = np.where(rel, values, 0.0)
        share = weights / weights.sum()
        lengths = np.where(rel[None, :], room[:, None] * share[None, :], values[None, :])
        return lengths, np.zeros(s)
    ends = np.minimum(np.cumsum(values)[None, :], extent[:, None])
    starts = np.concatenate([np.zeros((s, 1)), ends[:, :-1]], axis=1)
    lengths = ends - starts
    remainder = extent - ends[:, -1]
    remainder[remainder <= REL_TOL * extent] = 0.0
    return lengths, remainder


def repeat_counts(extent: np.ndarray, size: Size | None = None, count: int = 0,
                  max_pieces: int | None = MAX_CHUNKS) -> tuple[np.ndarray, np.ndarray]:
    """Chunks of a repeat on each scope.

    Parameters
    ----------
    extent : (S,) float64 scope lengths
    size : chunk size; absolute → chunks of exactly that size, the last one takes the remainder
        (thesis figure 2.5: 10 m by 3 m gives 3, 3, 3, 1); relative (``"~3"``/``"3r"``, floating) →
        the count whose equal chunks come closest to the size, stretched to fill the scope
    count : > 0 → that many equal chunks (``size`` ignored)
    max_pieces : the most pieces allowed (None: no limit; the repeat node checks its memory budget instead,
        :func:`core.grammar.budget.check_repeat`)

    Returns
    -------
    n : (S,) int64 number of chunks (≥ 1)
    step : (S,) float64 chunk length; chunk j spans ``[j·step, min((j+1)·step, extent)]``

    Raises GeometryError when the repeat would create more than ``max_pieces`` pieces.
    """
    extent = np.asarray(extent, dtype=np.float64).reshape(-1)
    if count > 0:
        n = np.full(len(extent), int(count), np.int64)
        step = extent / count
    elif size is None:
        raise GeometryError("a repeat needs a size or a count")
    elif size.relative:
        ratio = extent / size.value
        lo = np.maximum(np.floor(ratio), 1.0)
        hi = np.maximum(np.ceil(ratio), 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            err_lo = np.abs(extent / lo - size.value)
            err_hi = np.abs(extent / hi - size.value)
        n = np.where(err_hi < err_lo, hi, lo).astype(np.int64)
        step = extent / n
    else:
        ratio = extent / size.value
        full = np.floor(ratio + REL_TOL * np.maximum(ratio, 1.0))
        rest = extent - full * size.value
        n = (full + (rest > REL_TOL * np.maximum(extent, 1e-300))).astype(np.int64)
        n = np.maximum(n, 1)
        step = np.full(len(extent), size.value)
    total = int(n.sum()) if len(n) else 0
    if max_pieces is not None and total > max_pieces:
        raise GeometryError(f"a repeat would cut {total} pieces (more than {max_pieces}); is the size in metres?")
    return n, step


def repeat_cuts(extent: np.ndarray, n: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interior cut positions of repeats, CSR over scopes.

    extent, step : (S,) float64; n : (S,) int64 chunk counts. Returns ``(offsets (S + 1,) int64,
    cuts (K,) float64)``: cuts ``j·step`` for j = 1 … n − 1, measured from each scope's start.
    """
    ncut = np.maximum(np.asarray(n, np.int64) - 1, 0)
    offsets = offsets_of(ncut)
    owner = owners(ncut)
    j = local_index(ncut) + 1
    cuts = np.minimum(j * step[owner], extent[owner])
    return offsets, cuts
