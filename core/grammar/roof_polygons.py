"""Roof footprints of any corner count: the top faces' corners without redundant (collinear) corners, the
eaves ring of an overhang measured in the roof planes, and pyramid roofs on any convex polygon.

Vectorized over the faces of one corner count (a loop over the few distinct counts only).
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import offsets_of, owners
from ..mesh import Mesh

COLLINEAR_TOL = 1e-9
"""A corner whose two edges turn by less than this (sine of the angle) is redundant."""


def clean_corners(mesh: Mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The corners of the faces ``faces`` (S,) int64 without collinear corners (a 10 × 6 rectangle with an extra
    corner on one side is a rectangle) and without repeated ones.

    Returns ``(points (C, 3) float64, offsets (S + 1,) int64, dropped)``: the kept corners, CSR in each face's
    order, and ``dropped = (offsets (C + 1,) int64, points (D, 3) float64)``, the collinear corners that follow
    each kept corner on its edge (for :func:`insert_corners`, which puts them back into the roof's faces so the
    roof meets the walls without T-junctions).
    """
    faces = np.asarray(faces, np.int64)
    start = mesh.face_offsets[faces]
    size = mesh.face_sizes()[faces]
    own = owners(size)
    corner = np.repeat(start, size) + (np.arange(int(size.sum())) - np.repeat(offsets_of(size)[:-1], size))
    p = mesh.points[mesh.face_points[corner]]
    local = corner - np.repeat(start, size)
    prev = np.repeat(start, size) + (local - 1) % np.repeat(size, size)
    nxt = np.repeat(start, size) + (local + 1) % np.repeat(size, size)
    ein = p - mesh.points[mesh.face_points[prev]]
    eout = mesh.points[mesh.face_points[nxt]] - p
    lin, lout = np.linalg.norm(ein, axis=1), np.linalg.norm(eout, axis=1)
    scale = max(1.0, float(np.abs(p).max())) if len(p) else 1.0
    sine = np.linalg.norm(np.cross(ein, eout), axis=1) / np.maximum(lin * lout, 1e-300)
    straight = (sine <= COLLINEAR_TOL) & (np.einsum("ij,ij->i", ein, eout) > 0)
    keep = ~straight & (lin > 1e-12 * scale)
    counts = np.bincount(own[keep], minlength=len(faces))
    offs = offsets_of(counts)
    # the kept corner each dropped one follows (cyclically: corners before a face's first kept one follow its last)
    rank = np.cumsum(keep) - 1 - np.repeat(offs[:-1], size)  # kept corners at or before, minus one
    target = np.where(rank >= 0, rank, np.repeat(counts, size) - 1) + np.repeat(offs[:-1], size)
    cyclic = np.where(rank >= 0, local, local + np.repeat(size, size))
    drop = np.flatnonzero(~keep & (counts[own] > 0))
    order = drop[np.lexsort((cyclic[drop], target[drop]))]
    extra_counts = np.bincount(target[order], minlength=int(offs[-1]))
    return p[keep], offs, (offsets_of(extra_counts), p[order])


def concave_polygon(c: np.ndarray) -> bool:
    """True when the counter-clockwise polygon ``c`` (n, 3), seen from above, turns right at some corner."""
    e = np.roll(c[:, :2], -1, axis=0) - c[:, :2]
    f = np.roll(e, -1, axis=0)
    turn = e[:, 0] * f[:, 1] - e[:, 1] * f[:, 0]
    return bool((turn < -1e-12 * max(1.0, float(np.abs(c).max())) ** 2).any())


def eaves_ring(c: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The corners (S, n, 3) of convex counter-clockwise polygons ``c`` (S, n, 3) whose edges are moved outward
    (horizontally) by ``dist`` (S, n) float64 each (edge i runs from corner i to corner i + 1)."""
    e = np.roll(c, -1, axis=1) - c
    e[..., 2] = 0.0
    e /= np.linalg.norm(e, axis=2, keepdims=True)
    nrm = np.stack([e[..., 1], -e[..., 0]], axis=-1)  # outward (right of a counter-clockwise edge), (S, n, 2)
    n_in = np.roll(nrm, 1, axis=1)  # the edge arriving at each corner
    d_in = np.roll(dist, 1, axis=1)
    # corner + x with x·n_in = d_in and x·n_out = d_out
    m = np.stack([n_in, nrm], axis=-2)  # (S, n, 2, 2)
    rhs = np.stack([d_in, dist], axis=-1)[..., None]
    x = np.linalg.solve(m, rhs)[..., 0]
    out = c.copy()
    out[..., :2] += x
    return out


def pyramid_roofs(c: np.ndarray, pitch_deg: float, height: float, overhang: float) -> tuple[np.ndarray, list]:
    """Pyramid roofs on convex counter-clockwise polygons ``c`` (S, n, 3): the apex above the corners' mean at
    ``height`` (0: the pitch over the nearest edge), a plane per edge; an overhang in the planes (the nearest
    plane's eaves ``overhang`` out along its slope, every eave at the same height) adds the eaves' underside.

    Returns ``(points (S, k, 3), layout)``: the faces as local point indices, one layout for all S roofs.
    """
    s, n, _ = c.shape
    ctr = c.mean(axis=1)
    e = np.roll(c, -1, axis=1) - c
    w = ctr[:, None, :] - c
    dist = np.linalg.norm(np.cross(e, w)[..., 2:], axis=2) / np.linalg.norm(e[..., :2], axis=2)
    tan = np.tan(np.radians(pitch_deg))
    h = np.full(s, height) if height > 0 else dist.min(axis=1) * tan
    apex = ctr + h[:, None] * np.array([0.0, 0.0, 1.0])
    layout = [[i, (i + 1) % n, n] for i in range(n)]
    if overhang <= 0:
        return np.concatenate([c, apex[:, None, :]], axis=1), layout
    theta = np.arctan2(h, dist.min(axis=1))
    drop = overhang * np.sin(theta)  # (S,)
    ring = eaves_ring(c, drop[:, None] * dist / h[:, None])
    ring[..., 2] -= drop[:, None]
    pts = np.concatenate([ring, apex[:, None, :], c], axis=1)
    k = n + 1
    layout = layout + [[k + i, k + (i + 1) % n, (i + 1) % n, i] for i in range(n)]
    return pts, layout


def _row_keys(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(E,) void keys of the point pairs ``a``, ``b`` (E, 3) float64 compared exactly (−0.0 folded into 0.0)."""
    rows = np.ascontiguousarray(np.concatenate([a, b], axis=1) + 0.0)
    return rows.view(np.dtype((np.void, 48))).reshape(-1)


def insert_corners(roof: Mesh, start: np.ndarray, end: np.ndarray, extra_offsets: np.ndarray,
                   extra: np.ndarray) -> Mesh:
    """``roof`` with the points ``extra[extra_offsets[e]:extra_offsets[e + 1]]`` inserted into every face edge
    running exactly from ``start[e]`` to ``end[e]`` (E, 3), in order. Returns a new Mesh (or ``roof``)."""
    n_extra = np.diff(extra_offsets)
    has = n_extra > 0
    if not has.any() or roof.n_faces == 0:
        return roof
    keys = _row_keys(start[has], end[has])
    which = np.flatnonzero(has)
    order = np.argsort(keys)
    keys, which = keys[order], which[order]
    a = roof.face_points
    b = a[roof.next_corner()]
    ck = _row_keys(roof.points[a], roof.points[b])
    pos = np.minimum(np.searchsorted(keys, ck), len(keys) - 1)
    hit = keys[pos] == ck
    edge = np.where(hit, which[pos], -1)
    add = np.where(hit, n_extra[np.maximum(edge, 0)], 0)
    # the new corners: each corner followed by its edge's inserted points (new points appended)
    first_new = roof.n_points
    cnt = 1 + add
    own = owners(cnt)
    k = np.arange(int(cnt.sum())) - np.repeat(offsets_of(cnt)[:-1], cnt)
    src = np.where(k == 0, -1, extra_offsets[np.maximum(edge, 0)][own] + k - 1)
    new_pts = np.flatnonzero(src >= 0)
    fp = np.where(src >= 0, 0, a[own])
    fp[new_pts] = first_new + np.arange(len(new_pts))
    points = np.concatenate([roof.points, extra[src[new_pts]]])
    sizes = np.bincount(roof.corner_face()[own], minlength=roof.n_faces)
    return Mesh(points, offsets_of(sizes), fp, roof.symbol, list(roof.symbols), roof.facade, dict(roof.attrs))


def clip_halfplane(poly: np.ndarray, a: np.ndarray, b: float) -> np.ndarray:
    """The convex polygon ``poly`` (m, 2) cut to the half-plane ``a·x <= b`` (Sutherland–Hodgman, one plane)."""
    if len(poly) == 0:
        return poly
    s = poly @ a - b
    tol = 1e-12 * max(1.0, float(np.abs(poly).max()))
    inside = s <= tol
    if inside.all():
        return poly
    nxt = np.roll(poly, -1, axis=0)
    sn = np.roll(s, -1)
    cross = (s > tol) != (sn > tol)
    t = np.where(cross, s / np.where(cross, s - sn, 1.0), 0.0)
    hit = poly + t[:, None] * (nxt - poly)
    out = np.empty((2 * len(poly), 2))
    keep = np.zeros(2 * len(poly), bool)
    out[0::2], keep[0::2] = poly, inside
    out[1::2], keep[1::2] = hit, cross & ~((np.abs(s) <= tol) | (np.abs(sn) <= tol))
    return out[keep]


def hip_roof_convex(c: np.ndarray, pitch_deg: float, height: float, overhang: float) -> tuple[np.ndarray, list]:
    """A hip roof on the convex counter-clockwise polygon ``c`` (n, 3) (its corners at one height): every edge
    carries a plane at the pitch, and the roof is their lower envelope, which on a convex polygon is the roof
    of its straight skeleton. Each edge's face is the polygon cut by the half-planes where its plane is lowest
    (n − 1 cuts). ``height`` > 0 scales the planes so the highest point stands that far above the eaves; an
    overhang extends every plane ``overhang`` down its slope and adds the eaves' underside.

    Returns ``(points (k, 3), faces)`` with the faces as lists of point indices (counter-clockwise from outside).
    """
    n = len(c)
    z0 = float(c[0, 2])
    p2 = c[:, :2]
    e = np.roll(p2, -1, axis=0) - p2
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    inward = np.stack([-e[:, 1], e[:, 0]], axis=1)  # left of a counter-clockwise edge
    off = np.einsum("ij,ij->i", inward, p2)  # d_i(x) = inward_i · x − off_i
    # the deepest point: the largest inscribed distance (at a skeleton node), for a given height
    tan = np.tan(np.radians(pitch_deg))
    faces2d = []
    for i in range(n):  # n faces, each cut by n − 1 half-planes (a handful of edges per roof)
        poly = p2.copy()
        for j in range(n):
            if j != i:  # d_i(x) <= d_j(x)
                poly = clip_halfplane(poly, inward[i] - inward[j], off[i] - off[j])
        faces2d.append(poly)
    dmax = max(float((f @ inward[i] - off[i]).max(initial=0.0)) for i, f in enumerate(faces2d))
    if height > 0 and dmax > 0:
        tan = height / dmax
    theta = np.arctan(tan)
    oc, drop = overhang * np.cos(theta), overhang * np.sin(theta)
    ring = eaves_ring(c[None], np.full((1, n), oc))[0] if overhang > 0 else c
    pts, faces = [], []
    for i, f in enumerate(faces2d):
        d = f @ inward[i] - off[i]
        zf = z0 + d * tan
        poly = np.c_[f, zf]
        if overhang > 0:  # the wall-top corners of the edge move out to the eaves
            at_i = np.linalg.norm(f - p2[i], axis=1) <= 1e-9 * max(1.0, float(np.abs(p2).max()))
            at_j = np.linalg.norm(f - p2[(i + 1) % n], axis=1) <= 1e-9 * max(1.0, float(np.abs(p2).max()))
            poly[at_i] = ring[i] - [0.0, 0.0, drop]
            poly[at_j] = ring[(i + 1) % n] - [0.0, 0.0, drop]
        faces.append(list(range(sum(len(q) for q in pts), sum(len(q) for q in pts) + len(poly))))
        pts.append(poly)
    if overhang > 0:
        base = sum(len(q) for q in pts)
        low = ring - [0.0, 0.0, drop]
        pts += [low, c]
        faces += [[base + n + i, base + n + (i + 1) % n, base + (i + 1) % n, base + i] for i in range(n)]
    return np.concatenate(pts), faces


def hip_roof_skeleton(c: np.ndarray, pitch_deg: float, height: float, overhang: float) -> tuple[np.ndarray, list]:
    """A hip roof on any simple counter-clockwise polygon ``c`` (n, 3) (corners at one height; concave lots: L, T,
    U …) from its straight skeleton (:func:`core.grammar.skeleton.straight_skeleton`): every edge's face rises at
    the pitch. ``height`` > 0 sets the highest point above the eaves instead; an overhang moves the eaves
    ``overhang`` down the planes and adds their underside. Returns ``(points (k, 3), faces)`` like
    :func:`hip_roof_convex`. Raises ValueError for a polygon whose skeleton does not resolve."""
    from .skeleton import straight_skeleton

    n = len(c)
    z0 = float(c[0, 2])
    tan = np.tan(np.radians(pitch_deg))
    base = c
    if overhang > 0:
        nodes0, _ = straight_skeleton(c[:, :2])
        if height > 0 and nodes0[:, 2].max() > 0:
            tan = height / float(nodes0[:, 2].max())
        theta = np.arctan(tan)
        oc, drop = overhang * np.cos(theta), overhang * np.sin(theta)
        base = eaves_ring(c[None], np.full((1, n), oc))[0]
        base[:, 2] = z0 - drop
    nodes, faces = straight_skeleton(base[:, :2])
    if height > 0 and overhang <= 0 and nodes[:, 2].max() > 0:
        tan = height / float(nodes[:, 2].max())
    pts = np.c_[nodes[:, :2], float(base[0, 2]) + nodes[:, 2] * tan]
    if overhang > 0:
        k = len(pts)
        pts = np.concatenate([pts, c])
        faces = faces + [[k + i, k + (i + 1) % n, (i + 1) % n, i] for i in range(n)]
    return pts, faces


def shed_roof(c: np.ndarray, edge: int, pitch_deg: float, height: float, overhang: float) -> tuple[np.ndarray, list]:
    """A shed roof on any simple counter-clockwise polygon ``c`` (n, 3) (CGA ``roofShed(angle, index)``): one plane
    rising at the pitch from the edge ``edge`` (corner ``edge`` → ``edge + 1``), vertical walls on the other edges
    up to it. ``height`` > 0 sets the highest point above the eaves instead; an overhang moves the low eave
    ``overhang`` down the plane and the other edges out by ``overhang``, with the eaves' underside.

    Returns ``(points (k, 3), faces)``. Raises ValueError when a corner lies outside the low edge's line (the plane
    would run below the wall tops)."""
    n = len(c)
    z0 = float(c[0, 2])
    p2 = c[:, :2]
    e = p2[(edge + 1) % n] - p2[edge]
    e = e / np.linalg.norm(e)
    inward = np.array([-e[1], e[0]])
    dist = (p2 - p2[edge]) @ inward
    scale = max(1.0, float(np.abs(p2).max()))
    if dist.min() < -1e-9 * scale:
        raise ValueError(f"corner {int(np.argmin(dist))} lies outside the line of edge {edge}")
    dist = np.maximum(dist, 0.0)
    tan = np.tan(np.radians(pitch_deg))
    if height > 0 and dist.max() > 0:
        tan = height / float(dist.max())
    top = np.c_[p2, z0 + dist * tan]  # the wall tops on the plane
    walls = [[i, (i + 1) % n, n + (i + 1) % n, n + i] for i in range(n) if i != edge]
    if overhang <= 0:
        return np.concatenate([c, top]), walls + [list(range(n, 2 * n))]
    theta = np.arctan(tan)
    off = np.full(n, float(overhang))
    off[edge] = overhang * np.cos(theta)
    ring = eaves_ring(c[None], off[None])[0]
    ring[:, 2] = z0 + ((ring[:, :2] - p2[edge]) @ inward) * tan
    k = 2 * n
    under = [[n + i, n + (i + 1) % n, k + (i + 1) % n, k + i] for i in range(n)]  # wall top → eave, facing down
    return np.concatenate([c, top, ring]), walls + under + [list(range(k, k + n))]


def _gable_ends(pts: np.ndarray, faces: list, n: int) -> list[tuple[int, int]]:
    """``[(edge, apex)]``: the edges of a straight-skeleton roof whose face is a triangle ending a ridge — its apex a
    node of three faces, its two neighbours (the faces of the edges before and after) not triangles; those are the
    short edges of each wing that get a gable end."""
    count = np.bincount(np.concatenate([np.asarray(f, np.int64) for f in faces]), minlength=len(pts))
    out = []
    for i in range(n):  # the polygon's edges (a few dozen)
        f, left, right = faces[i], faces[(i - 1) % n], faces[(i + 1) % n]
        apex = [v for v in f if v not in (i, (i + 1) % n)]
        if len(f) == 3 and len(apex) == 1 and count[apex[0]] == 3 and len(left) > 3 and len(right) > 3 \
                and apex[0] in left and apex[0] in right:
            out.append((i, apex[0]))
    return out


def _plane(p: np.ndarray) -> tuple[np.ndarray, float]:
    """``(unit normal (3,), offset)`` of the planar polygon ``p`` (k, 3) (Newell's normal)."""
    q = np.roll(p, -1, axis=0)
    nrm = np.array([((p[:, i] - q[:, i]) * (p[:, j] + q[:, j])).sum() for i, j in ((1, 2), (2, 0), (0, 1))])
    nrm /= np.linalg.norm(nrm)
    return nrm, float(nrm @ p.mean(axis=0))


def gable_roof_polygon(c: np.ndarray, pitch_deg: float, height: float, overhang: float) -> tuple[np.ndarray, list]:
    """A gable roof on any simple counter-clockwise polygon ``c`` (n, 3) (L, T, U, trapezoids …): the hip roof of
    its straight skeleton (:func:`hip_roof_skeleton`) with a vertical gable on each short edge (see
    :func:`_gable_ends`): the ridge between the two neighbouring planes runs on to the edge's vertical plane, so
    every other plane keeps the pitch. An overhang reaches out ``overhang`` horizontally at the gable ends and down
    the planes elsewhere (as on rectangles). Returns ``(points (k, 3), faces)`` like :func:`hip_roof_skeleton`.
    Raises ValueError when no edge can take a gable (a triangle, a regular polygon: every face meets at one apex)."""
    from .skeleton import straight_skeleton

    n = len(c)
    z0 = float(c[0, 2])
    nodes0, faces0 = straight_skeleton(c[:, :2])
    ends = {e for e, _ in _gable_ends(nodes0, faces0, n)}
    if not ends:
        raise ValueError("no edge ends a ridge (every plane meets at one apex): a hip or pyramid roof fits it")
    tan = np.tan(np.radians(pitch_deg))
    if height > 0 and nodes0[:, 2].max() > 0:
        tan = height / float(nodes0[:, 2].max())
    base = c
    if overhang > 0:
        theta = np.arctan(tan)
        dist = np.where(np.isin(np.arange(n), list(ends)), overhang, overhang * np.cos(theta))
        base = eaves_ring(c[None], dist[None])[0]
        base[:, 2] = z0 - overhang * np.sin(theta)
    nodes, faces = straight_skeleton(base[:, :2])
    faces = [list(f) for f in faces]
    pts = [np.c_[nodes[:, :2], float(base[0, 2]) + nodes[:, 2] * tan]]
    k = len(nodes)
    for e, apex in _gable_ends(nodes, faces, n):
        if e not in ends:
            continue
        a, b = pts[0][e], pts[0][(e + 1) % n]
        left, right = faces[(e - 1) % n], faces[(e + 1) % n]
        nl, dl = _plane(np.concatenate(pts)[left])
        nr, dr = _plane(np.concatenate(pts)[right])
        out = np.array([b[1] - a[1], a[0] - b[0], 0.0])
        m = np.stack([nl, nr, out])
        if abs(np.linalg.det(m)) < 1e-12:
            continue
        x = np.linalg.solve(m, [dl, dr, float(out @ a)])
        t = float((x - a)[:2] @ (b - a)[:2] / ((b - a)[:2] @ (b - a)[:2]))
        if not 1e-9 < t < 1 - 1e-9:
            continue  # the ridge would leave the edge: keep the hip there
        pts.append(x[None])
        for f in (left, right):
            f[f.index(apex)] = k
        faces[e] = [e, (e + 1) % n, k]
        k += 1
    pts = np.concatenate(pts)
    if overhang > 0:
        pts = np.concatenate([pts, c])
        faces = faces + [[k + i, k + (i + 1) % n, (i + 1) % n, i] for i in range(n)]
    return pts, faces
