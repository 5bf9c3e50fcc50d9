"""Split arithmetic (thesis 2.2.1, CGA): section lengths of a split and chunk counts of a repeat.

Everything is vectorized over scopes: one call resolves the same sections on S scopes of different
lengths. Sizes are :class:`core.schema.Size` values: absolute metres ``x``, fractions of the scope ``'x`` and
floating weights ``~x`` (the thesis' ``xr``), as in CityEngine's CGA; a split may hold one repeat group ``{…}*``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import GeometryError
from ..geom.csr import local_index, offsets_of, owners
from ..schema import Section, Size

REL_TOL = 1e-9
"""Relative tolerance of the arithmetic: lengths within ``REL_TOL × scope`` of each other are equal."""

MAX_CHUNKS = 2_000_000
"""Upper bound on the pieces one repeat may create (a guard against a size typed in mm instead of m)."""


def _fixed_and_weights(sizes: Sequence[Size], extent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(fixed (S, K) float64, weight (K,) float64)``: the metres of the absolute (``x``) and fraction (``'x``)
    sizes on each scope (0 for floating ones), and the weights of the floating (``~x``) ones (0 for the others).
    Sizes of zero or less get neither: CGA does not generate them."""
    values = np.array([s.value for s in sizes], dtype=np.float64)
    rel = np.array([s.relative for s in sizes], dtype=bool)
    frac = np.array([s.fraction for s in sizes], dtype=bool)
    live = values > 0.0
    fixed = np.where(frac[None, :], values[None, :] * extent[:, None], values[None, :])
    fixed = np.where((live & ~rel)[None, :], fixed, 0.0)
    weight = np.where(live & rel, values, 0.0)
    return fixed, weight


def section_lengths(sizes: Sequence[Size], extent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lengths of the sections of a split on each scope, with CityEngine's CGA semantics.

    Parameters
    ----------
    sizes : K section sizes. Absolute ``x`` are exact metres, fractions ``'x`` are ``x × scope``, floating
        ``~x`` (the thesis' ``xr``) share what the others leave in proportion to their weights (on 10 m
        ``{2 | ~1 | 2}`` gives 2, 6, 2; ``{~0.5 | ~0.1 | ~0.2}`` gives 6.25, 1.25, 2.5). Sizes of zero or less
        are not generated (length 0)
    extent : (S,) float64 scope lengths (metres, ≥ 0)

    Returns
    -------
    lengths : (S, K) float64 section lengths. The section crossing the scope's end is cut there and later
        ones get 0 (not created); a floating section gets 0 when the others leave no room
    remainder : (S,) float64 length no section covers (the sizes fall short of the scope and no floating
        section took the room: ``{'0.5 | '0.1 | '0.2}`` on 10 m leaves 2 m)
    """
    extent = np.asarray(extent, dtype=np.float64).reshape(-1)
    s = len(extent)
    if len(sizes) == 0:
        return np.zeros((s, 0)), extent.copy()
    fixed, weight = _fixed_and_weights(sizes, extent)
    tol = REL_TOL * np.maximum(extent, 1e-300)
    wsum = float(weight.sum())
    room = extent - fixed.sum(axis=1)
    if wsum > 0:
        share = np.where(room > tol, room, 0.0)[:, None] * (weight / wsum)[None, :]
        lengths = np.where((weight > 0)[None, :], share, fixed)
    else:
        lengths = fixed
    ends = np.minimum(np.cumsum(lengths, axis=1), extent[:, None])
    ends = np.where(np.abs(ends - extent[:, None]) <= tol[:, None], extent[:, None], ends)
    starts = np.concatenate([np.zeros((s, 1)), ends[:, :-1]], axis=1)
    lengths = ends - starts
    remainder = extent - ends[:, -1]
    remainder[remainder <= tol] = 0.0
    return lengths, remainder


def flat_sections(sections: Sequence[Section]) -> list[Section]:
    """The sections of a split with its repeat group (if any) expanded in place: the successors a piece's
    label (:func:`layout`) indexes."""
    out: list[Section] = []
    for sec in sections:
        out.extend(sec.repeat if sec.repeat else (sec,))
    return out


def pattern_counts(pattern: Sequence[Size], region: np.ndarray, extent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Repetitions of a repeat pattern ``{…}*`` on each region and the element lengths of one repetition.

    pattern : P sizes; region : (S,) float64 the length the pattern repeats along; extent : (S,) float64 the
    scope's length (fractions ``'x`` are of it). Without floating elements the pattern repeats as often as it
    fully fits and the repetition crossing the end is cut there (``{3}*`` on 10 m: 3, 3, 3, 1); with floating
    elements the count is the one whose floating room per repetition stretches their weights least, the
    floating elements sharing it in proportion (``{~2}*`` on 9 m: 5 × 1.8; ``{~2 | ~1}*`` on 10 m: 3 × (2.222,
    1.111)). Returns ``(n (S,) int64, lengths (S, P) float64)``.
    """
    region = np.asarray(region, np.float64).reshape(-1)
    fixed, weight = _fixed_and_weights(pattern, np.asarray(extent, np.float64).reshape(-1))
    a = fixed.sum(axis=1)
    w = float(weight.sum())
    tol = REL_TOL * np.maximum(region, 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        whole = np.where(a > 0, np.ceil(region / a - REL_TOL * np.maximum(region / a, 1.0)), 0.0)
    n = np.where(region > tol, np.maximum(whole, 0.0), 0.0)
    lengths = fixed.copy()
    if w > 0:
        n0 = np.maximum(np.floor(region / (a + w)), 1.0)
        best = np.zeros(len(region))
        err = np.full(len(region), np.inf)
        for cand in (n0, n0 + 1.0):  # two candidate counts
            f = (region - cand * a) / cand
            e = np.where(f > tol, np.abs(f - w), np.inf)
            take = e < err
            best = np.where(take, cand, best)
            err = np.where(take, e, err)
        ok = np.isfinite(err)
        n = np.where(ok, best, n)
        f = np.where(ok, (region - n * a) / np.maximum(n, 1.0), 0.0)
        lengths = np.where((weight > 0)[None, :], f[:, None] * (weight / w)[None, :], fixed)
    n = n.astype(np.int64)
    if int(n.sum()) * max(len(pattern), 1) > MAX_CHUNKS:
        raise GeometryError(f"a repeat group would cut {int(n.sum()) * len(pattern)} pieces (more than {MAX_CHUNKS});"
                            " is the size in metres?")
    return n, lengths


def layout(sections: Sequence[Section], extent: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cuts of a split on each scope and the label of every slab between them (CGA split semantics).

    sections : the split's successors, at most one of them a repeat group (``Section.repeat``), which takes the
        room the others leave like a floating section whose weight is its pattern's nominal length;
    extent : (S,) float64 scope lengths.

    Returns ``(offsets (S + 1,) int64, cuts (Q,) float64, labels (Q + S,) int64)``: the cut positions of scope
    s (measured from its start) are ``cuts[offsets[s]:offsets[s + 1]]``, and slab j of scope s (between cut
    j − 1 and cut j) has the label ``labels[offsets[s] + s + j]``: an index into :func:`flat_sections`, or
    ``len(flat_sections)`` for the uncovered remainder after the last cut. Slabs of length 0 make no piece.
    """
    extent = np.asarray(extent, dtype=np.float64).reshape(-1)
    s = len(extent)
    flat = flat_sections(sections)
    gi = next((i for i, sec in enumerate(sections) if sec.repeat), None)
    if gi is None:
        lengths, _ = section_lengths([sec.size for sec in sections], extent)
        k = lengths.shape[1]
        cuts = np.cumsum(lengths, axis=1).reshape(-1)
        offsets = np.arange(s + 1, dtype=np.int64) * k
        labels = np.tile(np.arange(k + 1, dtype=np.int64), s)
        return offsets, cuts, labels
    group = sections[gi].repeat
    pattern = [sec.size for sec in group]
    outer = [sec.size for i, sec in enumerate(sections) if i != gi]
    fixed_g, weight_g = _fixed_and_weights(pattern, extent)
    nominal = fixed_g.sum(axis=1) + weight_g.sum()
    # the group as a floating section of its nominal length among the others
    ofixed, oweight = _fixed_and_weights(outer, extent)
    tol = REL_TOL * np.maximum(extent, 1e-300)
    room = np.maximum(extent - ofixed.sum(axis=1), 0.0)
    wsum = oweight.sum() + nominal
    with np.errstate(divide="ignore", invalid="ignore"):
        unit = np.where((room > tol) & (wsum > 0), room / wsum, 0.0)
    region = unit * nominal
    olen = np.where((oweight > 0)[None, :], unit[:, None] * oweight[None, :], ofixed)
    n, elen = pattern_counts(pattern, region, extent)
    p = len(group)
    # the pieces of the group: n repetitions of the pattern, cut at the region's end
    m = n * p
    owner = owners(m)
    j = local_index(m)
    rep, el = j // p, j % p
    per = elen.sum(axis=1)
    cum = np.cumsum(elen, axis=1)
    gend = np.minimum(rep * per[owner] + cum[owner, el], region[owner])
    gstart = np.minimum(rep * per[owner] + cum[owner, el] - elen[owner, el], region[owner])
    glen = gend - gstart
    k1 = gi
    k2 = len(outer) - gi
    counts = k1 + m + k2
    offsets = offsets_of(counts)
    q = int(offsets[-1])
    length = np.zeros(q)
    label = np.zeros(q, np.int64)
    pos = local_index(counts)
    own = owners(counts)
    # before the group, the group, after it
    before = pos < k1
    after = pos >= (k1 + m)[own]
    inside = ~before & ~after
    length[before] = olen[own[before], pos[before]]
    label[before] = pos[before]
    length[inside] = glen
    label[inside] = k1 + el
    ai = pos[after] - m[own[after]]
    length[after] = olen[own[after], ai]
    label[after] = ai + p
    total = np.cumsum(length)
    base = np.concatenate([[0.0], total])[offsets[:-1]]
    ends = np.minimum(total - base[own], extent[own])
    snap = np.abs(ends - extent[own]) <= tol[own]
    ends[snap] = extent[own][snap]
    labels = np.insert(label, offsets[1:], len(flat))
    return offsets, ends, labels


def layout_pieces(sections: Sequence[Section], extent: np.ndarray) -> int:
    """The pieces :func:`layout` lists for ``sections`` on the scopes ``extent`` (S,) float64, counted before they are
    made (for the memory budget): the sections times the scopes, plus the repeat group's pieces."""
    extent = np.asarray(extent, dtype=np.float64).reshape(-1)
    gi = next((i for i, sec in enumerate(sections) if sec.repeat), None)
    base = len(extent) * (len(sections) + 1)
    if gi is None:
        return base
    pattern = [sec.size for sec in sections[gi].repeat]
    fixed, weight = _fixed_and_weights(pattern, extent)
    per = fixed.sum(axis=1) + weight.sum()  # the count of least stretching is about the region / the nominal
    with np.errstate(divide="ignore", invalid="ignore"):
        reps = np.where(per > 0, np.ceil(extent / per) + 1, 0)
    return base + int(min(reps.sum(), 1e18)) * len(pattern)


def repeat_counts(extent: np.ndarray, size: Size | None = None, count: int = 0,
                  max_pieces: int | None = MAX_CHUNKS) -> tuple[np.ndarray, np.ndarray]:
    """Chunks of a repeat on each scope.

    Parameters
    ----------
    extent : (S,) float64 scope lengths
    size : chunk size; absolute → chunks of exactly that size, the last one takes the remainder
        (thesis figure 2.5: 10 m by 3 m gives 3, 3, 3, 1); relative (``"~3"``/``"3r"``, floating) →
        the count whose equal chunks come closest to the size, stretched to fill the scope; a fraction
        (``"'0.3"``) → chunks of that share of each scope, the last one cut at the scope's end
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
    elif size.fraction:
        full = np.floor(1.0 / size.value + REL_TOL)
        n = np.full(len(extent), int(full) + (1.0 / size.value - full > REL_TOL), np.int64)
        step = extent * size.value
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
