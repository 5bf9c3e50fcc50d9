"""Test oracles: plain, slow reference implementations the fast code is checked against (tests and
benchmarks only; nothing here ships in the extension).

- :func:`cascade_reference`: the thesis' highest-first cascade loop, one point at a time (the reference
  of core.simulation.cascade's level propagation);
- :func:`brute_force_shadowed`: rain occlusion by Möller–Trumbore against every triangle (the reference
  of core.simulation.shadow's rain shadow map).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.simulation.raster import BARY_TOL


@dataclass
class ReferenceFlow:
    """The per-point figures of :func:`cascade_reference`, each (N,) float64 (same meaning as in Flow)."""

    through: np.ndarray
    absorbed: np.ndarray
    kept: np.ndarray
    outflow: np.ndarray

    @property
    def held(self) -> np.ndarray:
        """(N,) float64 absorbed + kept."""
        return self.absorbed + self.kept


def cascade_reference(z: np.ndarray, indptr: np.ndarray, indices: np.ndarray, alive: np.ndarray,
                      water: np.ndarray, absorb: np.ndarray, eps: float, room: np.ndarray | None = None,
                      absorb_own: float = 0.0) -> ReferenceFlow:
    """The thesis' highest-first loop in plain Python (one point at a time): same result as
    :func:`cascade_flow` on :func:`build_levels`, up to float rounding. With ``room`` a point soaks up
    ``min(absorb_own · own + absorb · inflow, room)``. For tests and benchmarks only."""
    n = len(z)
    w = [float(x) if a else 0.0 for x, a in zip(water.tolist(), alive.tolist())]
    zl = z.tolist()
    al = alive.tolist()
    fl = np.asarray(absorb, np.float64).tolist()
    rl = None if room is None else np.asarray(room, np.float64).tolist()
    own = list(w)
    ip = indptr.tolist()
    nb = indices.tolist()
    absorbed = [0.0] * n
    kept = [0.0] * n
    out = [0.0] * n
    order = sorted(range(n), key=lambda i: -zl[i])
    for i in order:
        if not al[i]:
            kept[i] = float(water[i])
            continue
        zi = zl[i]
        lower = [(j, zi - zl[j]) for j in nb[ip[i]:ip[i + 1]] if al[j] and zi - zl[j] > eps]
        a = w[i] * fl[i] if rl is None else min(own[i] * absorb_own + (w[i] - own[i]) * fl[i], rl[i])
        absorbed[i] = a
        r = w[i] - a
        if not lower:
            kept[i] = r
            continue
        out[i] = r
        total = sum(d for _, d in lower)
        for j, d in lower:
            w[j] += r * (d / total)
    return ReferenceFlow(np.array(w), np.array(absorbed), np.array(kept), np.array(out))


def brute_force_shadowed(points: np.ndarray, corners: np.ndarray, direction, tol: float = 1e-6) -> np.ndarray:
    """(N,) bool reference by Möller–Trumbore: the ray ``p + s·(-d)``, ``s > tol``, hits a triangle (border
    included: barycentrics >= -BARY_TOL). ``corners`` (T, 3, 3) float64. O(N·T): for small scenes and tests."""
    d = np.asarray(direction, np.float64)
    rx, ry, rz = -d / np.linalg.norm(d)
    out = np.zeros(len(points), bool)
    v0 = corners[:, 0]
    e1 = corners[:, 1] - v0
    e2 = corners[:, 2] - v0
    pv = np.cross(-d / np.linalg.norm(d), e2)
    det = np.einsum("ij,ij->i", e1, pv)
    good = np.abs(det) > 1e-14
    inv = np.where(good, 1.0 / np.where(good, det, 1.0), 0.0)
    step = max(1, (1 << 21) // max(1, len(corners)))
    for s in range(0, len(points), step):  # chunks of points, all triangles at once
        p = points[s:s + step]
        tx = p[:, 0:1] - v0[:, 0]
        ty = p[:, 1:2] - v0[:, 1]
        tz = p[:, 2:3] - v0[:, 2]
        uu = (tx * pv[:, 0] + ty * pv[:, 1] + tz * pv[:, 2]) * inv
        qx = ty * e1[:, 2] - tz * e1[:, 1]
        qy = tz * e1[:, 0] - tx * e1[:, 2]
        qz = tx * e1[:, 1] - ty * e1[:, 0]
        vv = (rx * qx + ry * qy + rz * qz) * inv
        tt = (e2[:, 0] * qx + e2[:, 1] * qy + e2[:, 2] * qz) * inv
        hit = good & (uu >= -BARY_TOL) & (vv >= -BARY_TOL) & (1.0 - uu - vv >= -BARY_TOL) & (tt > tol)
        out[s:s + step] = hit.any(axis=1)
    return out
