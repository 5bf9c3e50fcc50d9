"""Setback of a concave face: the polygon offset of the chosen edges (their lines moved inward, the others kept).

Each chosen edge's line moves inward by the distance; every corner moves to where its two edges' lines (moved
or kept) meet, as the corners of a straight skeleton's wavefront do. The moved corners make the remainder; each
chosen edge's band is the quadrilateral between the edge and its moved copy, so the bands and the remainder tile
the face, and two chosen edges meeting at a corner share it along the corner's bisector. A distance past an
event of the offset (a moved edge shrinking to nothing, two moved edges crossing, or a moved edge leaving the face
across a narrow part) is refused; with every edge chosen :func:`skeleton_setback` takes the face's straight
skeleton instead, at any depth.
"""

from __future__ import annotations

import numpy as np

from .mass import _self_intersects

_EPS = 1e-9


def _area(poly: np.ndarray) -> float:
    q = np.roll(poly, -1, axis=0)
    return 0.5 * float(np.sum(poly[:, 0] * q[:, 1] - q[:, 0] * poly[:, 1]))


def offset_setback(ring: np.ndarray, chosen: np.ndarray, distance: float) -> tuple[list[np.ndarray], list[int]]:
    """Bands and remainder of the counter-clockwise polygon ``ring`` (n, 2) float64 when its edges ``chosen`` (n,)
    bool (edge i runs from corner i to i + 1) are set back by ``distance``.

    Returns ``(polygons [(m, 2) float64], kinds [0 band, 1 remainder])``, bands in edge order then the remainder.
    Raises ValueError naming the problem when the distance passes an event of the offset.
    """
    p = np.asarray(ring, np.float64)
    n = len(p)
    e = np.roll(p, -1, axis=0) - p
    length = np.linalg.norm(e, axis=1)
    d = e / length[:, None]
    m = np.stack([-d[:, 1], d[:, 0]], axis=1)  # inward normals
    c = np.einsum("ij,ij->i", m, p) + np.where(chosen, distance, 0.0)  # edge i's line after the move: m·x = c
    prev = np.roll(np.arange(n), 1)
    # the moved corner i where the lines of edges i − 1 and i meet (a 2 × 2 solve per corner, vectorized)
    a1, a2 = m[prev], m
    det = a1[:, 0] * a2[:, 1] - a1[:, 1] * a2[:, 0]
    par = np.abs(det) < 1e-12
    safe = np.where(par, 1.0, det)
    meet = np.stack([(c[prev] * a2[:, 1] - c * a1[:, 1]) / safe, (a1[:, 0] * c - a2[:, 0] * c[prev]) / safe], axis=1)
    # at a straight corner the two edges move on their own: the end of edge i − 1 and the start of edge i
    end = np.where(par[:, None], p + (c[prev] - np.einsum("ij,ij->i", m[prev], p))[:, None] * m[prev], meet)
    start = np.where(par[:, None], p + (c - np.einsum("ij,ij->i", m, p))[:, None] * m, meet)
    nxt = np.roll(np.arange(n), -1)
    a_new, b_new = start, end[nxt]  # edge i after the move: start[i] → end[i + 1]
    along = np.einsum("ij,ij->i", b_new - a_new, d)
    scale = max(1.0, float(length.max()))
    if (along <= _EPS * scale).any():
        i = int(np.flatnonzero(along <= _EPS * scale)[0])
        raise ValueError(f"edge {i} shrinks to nothing before the setback distance")
    rest = []
    for i in range(n):  # the remainder's corners: a face's tens of corners
        rest.append(end[i])
        if par[i] and np.abs(start[i] - end[i]).max() > _EPS * scale:
            rest.append(start[i])
    rest = np.array(rest)
    if _self_intersects(rest):
        raise ValueError("the moved edges cross (the face is narrower than twice the distance somewhere)")
    polys = [np.array([p[i], p[nxt[i]], b_new[i], a_new[i]]) for i in np.flatnonzero(chosen)]
    total = _area(p)
    parts = [_area(q) for q in polys] + [_area(rest)]
    if min(parts) <= 0 or abs(sum(parts) - total) > 1e-9 * max(1.0, abs(total)):
        raise ValueError("a moved edge leaves the face (the face is narrower than the distance somewhere)")
    return polys + [rest], [0] * len(polys) + [1]


def skeleton_setback(ring: np.ndarray, distance: float) -> tuple[list[np.ndarray], list[int]]:
    """Bands and remainder of the counter-clockwise polygon ``ring`` (n, 2) float64 with every edge set back by
    ``distance``, at any depth: from its straight skeleton (:func:`core.grammar.skeleton.straight_skeleton`).

    Each edge's band is its skeleton face below the distance (where the face's time, the distance to the edge's
    line, is at most ``distance``); the remainder is the region above it, bounded by the level line of the
    distance across the faces — one polygon per piece the lot falls into (none when the distance passes the
    skeleton's highest node). A distance at an event's time (where the level line runs through the skeleton's
    nodes) is taken 1e-7 of it nearer or farther. Returns ``(polygons, kinds)`` like :func:`offset_setback`;
    ValueError when the skeleton or the level line does not resolve."""
    err = None
    for nudge in (0.0, -1e-7, 1e-7):
        try:
            return _skeleton_setback(ring, distance * (1.0 + nudge))
        except ValueError as exc:
            err = exc
    raise err


def _skeleton_setback(ring: np.ndarray, distance: float) -> tuple[list[np.ndarray], list[int]]:
    from .skeleton import straight_skeleton

    p = np.asarray(ring, np.float64)
    a, b = np.roll(p, 1, axis=0) - p, np.roll(p, -1, axis=0) - p
    keep = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) > 1e-12 * np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    p = p[keep]
    nodes, faces = straight_skeleton(p)
    xy, t = nodes[:, :2], nodes[:, 2]
    n = len(p)
    d = np.roll(p, -1, axis=0) - p
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    bands, segs = [], []
    for i, face in enumerate(faces):  # one skeleton face per edge (a lot's tens of edges)
        band = _below(xy[face], t[face], distance)
        if len(band) >= 3 and _area(band) > 1e-12:
            bands.append(band)
        hits = []
        for u, v in zip(face, face[1:] + face[:1]):
            if (t[u] < distance) != (t[v] < distance):
                lo, hi = min(u, v), max(u, v)  # the same point from either face of the skeleton edge
                x = xy[lo] + (distance - t[lo]) / (t[hi] - t[lo]) * (xy[hi] - xy[lo])
                hits.append(x)
        if len(hits) % 2:
            raise ValueError(f"the level line of the distance does not close on the skeleton face of edge {i % n}")
        hits.sort(key=lambda x: float(x @ d[i]))
        segs += [(hits[k], hits[k + 1]) for k in range(0, len(hits), 2)]  # the region above on the left
    rest = _loops(segs, max(1.0, float(np.abs(p).max())))
    total = _area(p)
    got = sum(_area(q) for q in bands) + sum(_area(q) for q in rest)
    if abs(got - total) > 1e-7 * max(1.0, abs(total)) or any(_area(q) <= 0 for q in rest):
        raise ValueError("the skeleton's bands and remainder do not tile the face")
    return bands + rest, [0] * len(bands) + [1] * len(rest)


def _below(poly: np.ndarray, val: np.ndarray, level: float) -> np.ndarray:
    """The part of the polygon ``poly`` (m, 2) where the linear function with corner values ``val`` (m,) is at
    most ``level`` (Sutherland–Hodgman on the values)."""
    s = val - level
    inside = s <= 0
    if inside.all():
        return poly
    nxt, sn = np.roll(poly, -1, axis=0), np.roll(s, -1)
    cross = (s <= 0) != (sn <= 0)
    w = np.where(cross, s / np.where(cross, s - sn, 1.0), 0.0)
    hit = poly + w[:, None] * (nxt - poly)
    out = np.empty((2 * len(poly), 2))
    keep = np.zeros(2 * len(poly), bool)
    out[0::2], keep[0::2] = poly, inside
    out[1::2], keep[1::2] = hit, cross & (s != 0) & (sn != 0)
    return out[keep]


def _loops(segs: list, scale: float) -> list[np.ndarray]:
    """Closed loops (m, 2) chained from directed segments [(start (2,), end (2,))] meeting end to start."""
    def key(x):
        return tuple(np.round(np.asarray(x) / (1e-9 * scale)).astype(np.int64))

    start = {}
    for k, (a, _) in enumerate(segs):
        start[key(a)] = k
    used = np.zeros(len(segs), bool)
    out = []
    for k0 in range(len(segs)):  # the level line's pieces: a few per loop
        if used[k0]:
            continue
        loop, k = [], k0
        while not used[k]:
            used[k] = True
            loop.append(segs[k][0])
            k = start.get(key(segs[k][1]), -1)
            if k < 0:
                raise ValueError("the level line of the distance does not close")
        out.append(np.array(loop))
    return out
