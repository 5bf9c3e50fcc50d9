"""Integer hashing: the splitmix64 mixer, one-int64 hashes of (P, 3) integer rows, and grouping of equal rows.

Rows are hashed to one int64 and sorted once; equal hashes of different rows (a collision, about P² / 2**64
likely) are checked and fall back to an exact row sort, so every result here is exact.
"""

from __future__ import annotations

import numpy as np

from .csr import run_starts

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
"""The splitmix64 increment (2**64 / golden ratio)."""

_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def mix64(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finalizer on a uint64 array (wrapping arithmetic), in place; returns ``x``."""
    with np.errstate(over="ignore"):
        x ^= x >> np.uint64(30)
        x *= _M1
        x ^= x >> np.uint64(27)
        x *= _M2
        x ^= x >> np.uint64(31)
    return x


def splitmix64(x: np.ndarray) -> np.ndarray:
    """One splitmix64 step of each element of a uint64 array: the finalizer of ``x + GOLDEN`` (a new array)."""
    with np.errstate(over="ignore"):
        return mix64(np.asarray(x, np.uint64) + GOLDEN)


def hash_rows(keys: np.ndarray) -> np.ndarray:
    """(P,) int64 hash of (P, 3) int64 rows: equal rows give equal hashes; distinct rows, structured or
    not (lattice indices, float bit patterns), collide only by chance (about P² / 2**64)."""
    k = np.ascontiguousarray(keys, dtype=np.int64).view(np.uint64)
    h = splitmix64(k[:, 0])
    h = mix64(h ^ k[:, 1])
    h = mix64(h ^ k[:, 2])
    return h.view(np.int64)


def _group(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Group equal rows of (P, 3) int64 ``keys``: ``(inverse (P,), first (G,), order (P,), run (P,) bool)``
    where ``keys[order]`` has equal rows contiguous and ``run`` marks where each group starts in it."""
    h = hash_rows(keys)
    order = np.argsort(h)
    hs = h[order]
    run = run_starts(hs)
    inverse = np.empty(len(keys), dtype=np.int64)
    inverse[order] = np.cumsum(run) - 1
    first = order[run]
    ks = keys[order]
    if not (ks[1:] == ks[:-1]).all(axis=1)[~run[1:]].all():  # a hash collision: sort the rows exactly
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1).astype(np.int64)
        order = np.argsort(inverse, kind="stable")
        run = run_starts(inverse[order])
    return inverse, first.astype(np.int64), order, run


def group_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows of a (P, 3) int64 array.

    Returns ``(inverse (P,) int64 group of each row, first (G,) int64 index of a row of each group)``.
    """
    keys = np.ascontiguousarray(keys, dtype=np.int64)
    if len(keys) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    inverse, first, _, _ = _group(keys)
    return inverse, first


def member(values: np.ndarray, sorted_set: np.ndarray) -> np.ndarray:
    """(K,) bool: which of the (K,) int64 ``values`` are in the sorted (S,) int64 ``sorted_set``.

    Only the values sharing their 20 lowest bits with a member are looked up (few, when the set is small)."""
    out = np.zeros(len(values), dtype=bool)
    if len(sorted_set) == 0:
        return out
    bucket = np.zeros(1 << 20, dtype=bool)
    bucket[sorted_set & 0xFFFFF] = True
    maybe = np.flatnonzero(bucket[values & 0xFFFFF])
    pos = np.minimum(np.searchsorted(sorted_set, values[maybe]), len(sorted_set) - 1)
    out[maybe] = sorted_set[pos] == values[maybe]
    return out


def repeated_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The groups of equal rows of (P, 3) int64 ``keys`` that have two rows or more.

    Returns ``(idx (M,) int64, starts (G,) int64)``: the rows of each group contiguous in ``idx``, groups
    starting at ``starts``. The hashes are sorted once (``np.sort``, no argsort); only the rows whose hash
    occurs twice or more are then grouped exactly (collisions checked).
    """
    h = hash_rows(keys)
    s = np.sort(h)
    rep = s[1:][s[1:] == s[:-1]]
    del s
    if len(rep) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cand = np.flatnonzero(member(h, np.unique(rep)))
    _, _, order, run = _group(keys[cand])
    starts = np.flatnonzero(run)
    size = np.diff(np.append(starts, len(run)))
    many = size >= 2
    idx = cand[order[np.repeat(many, size)]]
    new_starts = np.zeros(int(many.sum()), dtype=np.int64)
    np.cumsum(size[many][:-1], out=new_starts[1:])
    return idx, new_starts
