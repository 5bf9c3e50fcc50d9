"""Rough Edges (beyond the thesis): holes and peeled patches get natural, irregular outlines instead of the
grid's cell lattice.

The nodes after this one (deepening, peeling) read the composite at the points of the aged surface they build
— cut finer than the grid by their ``resolution`` — through ``AgingContext.composite_of(grid, points)``; this
node perturbs that composite by a seeded 3-D value noise in world metres (:func:`core.geom.noise.value_noise`)::

    c' = clip(c + amplitude · noise(p / scale) · min(1, c / ramp), 0, 1)

``p`` the point's position (m), ``noise`` in [-1, 1] with ``octaves`` octaves. Intact surface (``c = 0``)
stays intact; every damaged point moves by up to ``amplitude``, so the threshold where a layer gives way or a
hole opens follows the noise at the world scale ``scale`` (holes eat in and stop short in patches of that
size), not the lattice. The noise depends only on the position and the seed (scene seed + ``seed_offset``),
so a point keeps its roughness from frame to frame and the result reproduces exactly. Instances (no_insert)
and the state itself are not changed.
"""

from __future__ import annotations

import numpy as np

from ..geom.noise import value_noise
from ..schema import NodeSchema, Param, register

SCHEMA = NodeSchema(
    "rough_edges", "aging", "Rough Edges",
    "Give holes and peeled patches natural, irregular outlines: a seeded world-space noise perturbs the "
    "composite where the following nodes build the aged surface.",
    (
        Param("scale", "float", 0.35, "Size of the outline's bumps and bays (noise lattice spacing)",
              min=0.01, max=100.0, unit="m"),
        Param("amplitude", "float", 0.3, "Largest change of the composite by the noise", min=0.0, max=1.0),
        Param("ramp", "float", 0.15, "Composite over which the perturbation fades in from intact surface",
              min=1e-6, max=1.0),
        Param("octaves", "int", 2, "Noise octaves (each half the size and half the strength)", min=1, max=6),
        Param("seed_offset", "int", 0, "Added to the scene seed for another outline", min=0, max=2**31 - 1),
    ),
)


def outline_noise(points: np.ndarray, params, seed: int) -> np.ndarray:
    """(M,) float64 noise in [-1, 1] at ``points`` (M, 3) for scene ``seed``."""
    return value_noise(points, params.scale, int(seed) * 1_000_003 + int(params.seed_offset), params.octaves)


def rough_composite(comp: np.ndarray, noise: np.ndarray, params) -> np.ndarray:
    """(M,) float64 composite ``comp`` (M,) in [0, 1] perturbed by ``noise`` (M,) (module docstring)."""
    out = comp + params.amplitude * noise * np.minimum(1.0, comp / params.ramp)
    return np.clip(out, 0.0, 1.0)


@register(SCHEMA)
def rough_edges(ctx, params) -> None:
    """Make the following nodes read a rough composite at their surface points (``ctx.rough``)."""
    plan = ctx.plan
    seed = ctx.seed

    def rough(comp: np.ndarray, points: np.ndarray, key: tuple) -> np.ndarray:
        inputs = (np.asarray(points), float(params.scale), int(params.octaves), int(params.seed_offset), int(seed))
        noise = plan.memo(("rough_edges",) + tuple(key), inputs, lambda: outline_noise(points, params, seed))
        return rough_composite(comp, noise, params)

    ctx.rough = rough
    ctx.stats.setdefault("nodes", []).append({"type": "rough_edges", "scale": params.scale})
