"""Seeded 3-D value noise in world coordinates (stage-neutral: numpy only).

Lattice values are splitmix64 hashes of (seed, i, j, k), so the noise is a pure function of the seed and the
position — no generator state, the same at every frame and in every run.
"""

from __future__ import annotations

import numpy as np

from .hashing import splitmix64


def _lattice(seed: int, i: np.ndarray, j: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(M,) float64 in [0, 1): the hash of lattice corner (i, j, k) (int64 arrays) under ``seed``."""
    h = splitmix64(np.full(i.shape, np.uint64(seed & 0xFFFFFFFFFFFFFFFF), np.uint64))
    for c in (i, j, k):
        h = splitmix64(h ^ c.astype(np.int64).view(np.uint64))
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / 2**53)


def value_noise(points: np.ndarray, scale: float, seed: int, octaves: int = 1) -> np.ndarray:
    """(M,) float64 noise in [-1, 1] at ``points`` (M, 3) float (metres): trilinear interpolation (smoothstep
    weights) of hashed lattice values with spacing ``scale`` (m), ``octaves`` octaves of halving amplitude
    and halving spacing, normalized by the sum of the amplitudes."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    total = np.zeros(len(p))
    norm = 0.0
    amp, cell = 1.0, float(scale)
    for o in range(max(int(octaves), 1)):
        x = p / cell
        base = np.floor(x)
        t = x - base
        w = t * t * (3.0 - 2.0 * t)
        b = base.astype(np.int64)
        acc = np.zeros(len(p))
        for dx in (0, 1):
            wx = w[:, 0] if dx else 1.0 - w[:, 0]
            for dy in (0, 1):
                wy = w[:, 1] if dy else 1.0 - w[:, 1]
                for dz in (0, 1):
                    wz = w[:, 2] if dz else 1.0 - w[:, 2]
                    acc += wx * wy * wz * _lattice(seed + 7919 * o, b[:, 0] + dx, b[:, 1] + dy, b[:, 2] + dz)
        total += amp * (2.0 * acc - 1.0)
        norm += amp
        amp *= 0.5
        cell *= 0.5
    return total / norm
