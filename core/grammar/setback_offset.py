"""Setback of a concave face: the polygon offset of the chosen edges (their lines moved inward, the others kept).

Each chosen edge's line moves inward by the distance; every corner moves to where its two edges' lines (moved
or kept) meet, as the corners of a straight skeleton's wavefront do. The moved corners make the remainder; each
chosen edge's band is the quadrilateral between the edge and its moved copy, so the bands and the remainder tile
the face, and two chosen edges meeting at a corner share it along the corner's bisector. A distance past an
event of the face's straight skeleton (a moved edge shrinking to nothing, two moved edges crossing, or a moved
edge leaving the face across a narrow part) is refused.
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
