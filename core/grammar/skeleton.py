"""The straight skeleton of a simple polygon (convex or concave, no holes), for hip roofs on any lot.

The polygon's edges move inward at unit speed; its corners slide along the bisectors. An edge event removes a
wavefront edge that shrank to nothing, a split event cuts a loop where a reflex corner runs into an edge. The
face of each edge is the area its front swept; a roof puts every point of it at ``t · tan(pitch)``, ``t`` the
time the front passed. The simulation is a loop over events (about two per corner), each a few numpy passes
over the current corners: meant for lots of tens or hundreds of corners, one roof at a time.
"""

from __future__ import annotations

import numpy as np

EPS = 1e-9


class _Vertex:
    __slots__ = ("q", "w", "left", "right", "start", "needle")

    def __init__(self, pos: np.ndarray, t: float, left: int, right: int, start: int, d: np.ndarray, m: np.ndarray):
        self.left, self.right, self.start = left, right, start
        a, b = m[left], m[right]
        det = a[0] * b[1] - a[1] * b[0]
        self.needle = False
        if abs(det) < 1e-12:
            if float(d[left] @ d[right]) < 0:  # antiparallel fronts: the vertex slides to a neighbour at once
                self.needle = True
            w = a.copy()
        else:
            w = np.array([(b[1] - a[1]) / det, (a[0] - b[0]) / det])  # m_L·w = m_R·w = 1
        self.w = w
        self.q = pos - t * w  # position at time t: q + t·w

    def at(self, t: float) -> np.ndarray:
        return self.q + t * self.w


def straight_skeleton(poly: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
    """The straight skeleton of the counter-clockwise simple polygon ``poly`` (n, 2) float64.

    Returns ``(nodes (k, 3) float64, faces)``: nodes as (x, y, t) — the first n the polygon's corners at t = 0 —
    and for each edge i (corner i → i + 1) its face as a counter-clockwise list of node indices.
    Raises ValueError when the events do not resolve (a degenerate polygon).
    """
    p = np.asarray(poly, np.float64)
    n = len(p)
    scale = max(1.0, float(np.abs(p).max()))
    d = np.roll(p, -1, axis=0) - p
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    m = np.stack([-d[:, 1], d[:, 0]], axis=1)  # inward normals
    c = np.einsum("ij,ij->i", m, p)  # the front of edge e at time t: m_e·x = c_e + t
    nodes: list[tuple[float, float, float]] = [(float(x), float(y), 0.0) for x, y in p]
    seg: dict[int, list[tuple[int, int]]] = {e: [(e, (e + 1) % n)] for e in range(n)}
    loops = [[_Vertex(p[i], 0.0, (i - 1) % n, i, i, d, m) for i in range(n)]]
    now = 0.0

    def node(x: np.ndarray, t: float) -> int:
        arr = np.array(nodes)
        near = np.flatnonzero(np.abs(arr - [x[0], x[1], t]).max(axis=1) <= 1e-7 * scale)
        if len(near):  # events at one point (a corner where several fronts meet) share one node
            return int(near[0])
        nodes.append((float(x[0]), float(x[1]), float(t)))
        return len(nodes) - 1

    def end(v: _Vertex, k: int) -> None:
        if k != v.start:
            seg[v.right].append((k, v.start))
            seg[v.left].append((v.start, k))

    for _ in range(20 * n + 20):  # about two events per corner
        loops = [lp for lp in loops if len(lp) >= 3 or _close(lp, now, node, end, seg)]
        if not loops:
            break
        best = None  # (time, kind, loop, i, j)
        needle = None  # (distance, loop, i): a needle slides at once to its nearer neighbour, a null front goes
        for li, lp in enumerate(loops):
            k = len(lp)
            for i in range(k):
                a, b = lp[i], lp[(i + 1) % k]
                if a.needle or b.needle:
                    dist = float(np.linalg.norm(a.at(now) - b.at(now)))
                    if needle is None or dist < needle[0]:
                        needle = (dist, li, i)
                    continue
                e = a.right
                rate = -float(d[e] @ (b.w - a.w))
                gap = float(d[e] @ (b.at(now) - a.at(now)))
                if abs(rate) <= 1e-12 and abs(gap) <= EPS * scale:  # a front of no length that stays so: gone
                    if needle is None or gap < needle[0]:
                        needle = (abs(gap), li, i)
                    continue
                if rate <= 1e-12:
                    continue
                cand = (now + max(gap, 0.0) / rate, 0, li, i, -1)
                if best is None or cand[0] < best[0] - EPS * scale:
                    best = cand
            for i, v in enumerate(lp):  # split events: reflex corners against the loop's other edges
                if v.needle or (d[v.left][0] * d[v.right][1] - d[v.left][1] * d[v.right][0]) >= -1e-12:
                    continue
                for j in range(k):
                    a, b = lp[j], lp[(j + 1) % k]
                    e = a.right
                    if a is v or b is v:
                        continue
                    den = float(m[e] @ v.w) - 1.0
                    if abs(den) < 1e-12:
                        continue
                    t = (c[e] - float(m[e] @ v.q)) / den
                    if t < now - EPS * scale:
                        continue
                    x = v.at(t)
                    if float(d[e] @ (x - a.at(t))) < -EPS * scale or float(d[e] @ (b.at(t) - x)) < -EPS * scale:
                        continue
                    if best is None or t < best[0] - EPS * scale:
                        best = (t, 1, li, i, j)
        if needle is not None:  # where two antiparallel fronts overlap, the shorter one is gone first
            best = (now, 0, needle[1], needle[2], -1)
        if best is None:
            raise ValueError("straight skeleton: no event resolves the polygon")
        t, kind, li, i, j = best
        now = max(now, t)
        lp = loops[li]
        k = len(lp)
        if kind == 0:
            a, b = lp[i], lp[(i + 1) % k]
            if a.needle and not b.needle:
                x = b.at(now)
            elif b.needle and not a.needle:
                x = a.at(now)
            else:
                x = 0.5 * (a.at(now) + b.at(now))
            nk = node(x, now)
            end(a, nk)
            end(b, nk)
            v = _Vertex(x, now, a.left, b.right, nk, d, m)
            rest = [lp[(i + 2 + r) % k] for r in range(k - 2)]
            loops[li] = [v] + rest
        else:
            v = lp[i]
            a, b = lp[j], lp[(j + 1) % k]
            x = v.at(now)
            nk = node(x, now)
            end(v, nk)
            e = a.right
            v1 = _Vertex(x, now, v.left, e, nk, d, m)  # the part before v, continuing into the hit edge's end
            v2 = _Vertex(x, now, e, v.right, nk, d, m)
            # loop 1: v1, b … (up to the vertex before v); loop 2: v2, (after v) … a
            seq = lp[i + 1:] + lp[:i]  # from after v around to before v
            jj = seq.index(a)
            loop2 = [v2] + seq[:jj + 1]
            loop1 = [v1] + seq[jj + 1:]
            loops[li] = loop1
            loops.append(loop2)
    else:
        raise ValueError("straight skeleton: too many events")
    faces = [_chain(seg[e], e) for e in range(n)]
    return np.array(nodes), faces


def _close(lp: list, now: float, node, end, seg) -> bool:
    """End a loop of fewer than three corners (a collapsed needle or point): False, the loop is gone."""
    if len(lp) == 2:
        a, b = lp
        ka, kb = node(a.at(now), now), node(b.at(now), now)
        end(a, ka)
        end(b, kb)
        if ka != kb:
            seg[a.right].append((kb, ka))
            seg[b.right].append((ka, kb))
    elif len(lp) == 1:
        end(lp[0], node(lp[0].at(now), now))
    return False


def _chain(segments: list[tuple[int, int]], e: int) -> list[int]:
    """The node loop of a face from its directed segments (starting at the edge's own segment)."""
    nxt: dict[int, int] = {}
    for a, b in segments:
        if a != b:
            nxt[a] = b
    out = [segments[0][0]]
    cur = nxt.get(out[0])
    while cur is not None and cur != out[0] and len(out) <= len(segments) + 1:
        out.append(cur)
        cur = nxt.get(cur)
    if cur != out[0]:
        raise ValueError(f"straight skeleton: the face of edge {e} does not close")
    return out
