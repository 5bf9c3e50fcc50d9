"""Corrode (thesis 4.2, 5.3.1): the composite layer degrades with humidity, less under shield and support.

Per point and frame (float32, in place with preallocated ``out=`` buffers)::

    h    = rain · G,            G = REFERENCE_AREA / a                   (the grid-size factor)
    wet  = h / (h + saturation)
    dc   = rate · wet · (1 − shield_resistance · shield) · (1 − support_resistance · support)
    composite = min(1, composite + dc)

``rain`` is the moisture a point holds, a water volume (:mod:`.cascade`; the point stands for the surface
``a`` of :mod:`.surface`); ``G`` turns it back into water per area, so the same weather corrodes the same
surface at the same rate whatever the cell size (at the reference cell of 0.1 m, ``G`` is about 1). This is
the one place where the shield protects. ``wet`` saturates: the
foot of a wall that collects a whole roof's water is soaked, not infinitely wet. Points of other symbols
than ``input`` and destroyed points are left alone.
"""

from __future__ import annotations

import numpy as np

from ..grid import GridModel
from ..schema import NodeSchema, Param
from .state import State
from .step import StepContext, step
from .surface import REFERENCE_AREA, surface_of

SCHEMA = NodeSchema(
    "corrode", "simulation", "Corrode",
    "Humidity damages the composite layer; shield and support slow it down.",
    (
        Param("input", "strs", ("*",), "Symbols of the points that corrode ('*' = all)"),
        Param("rate", "float", 0.15, "Composite lost per frame by a soaked, unprotected point", min=0.0, max=1.0),
        Param("saturation", "float", 2.0, "Humidity (water per 0.1 m cell) at which damage is half the rate",
              min=1e-9),
        Param("shield_resistance", "float", 0.95, "How much a full shield slows corrosion (0..1)",
              min=0.0, max=1.0),
        Param("support_resistance", "float", 0.8, "How much full support slows corrosion (0..1)",
              min=0.0, max=1.0),
    ),
    reads=("rain", "shield", "support", "composite"),
    writes=("composite",),
)


def grid_factor(grid: GridModel) -> np.ndarray:
    """(N,) float32 ``G = REFERENCE_AREA / a``: water volume per point → water per 0.1 m cell of surface
    (computed once, kept on the grid object; do not modify)."""
    got = grid.__dict__.get("_procage_grid_factor")
    if got is None:
        got = (REFERENCE_AREA / surface_of(grid).area).astype(np.float32)
        grid.__dict__["_procage_grid_factor"] = got
    return got


def _buffers(cache: dict, grid: GridModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    bufs = cache.get("buffers")
    if bufs is None or len(bufs[0]) != grid.n:
        bufs = (np.empty(grid.n, np.float32), np.empty(grid.n, np.float32), grid_factor(grid))
        cache["buffers"] = bufs
    return bufs


@step(SCHEMA)
def corrode(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """composite (N,) float32 += rate · wet(rain) · (1 − rs · shield) · (1 − rb · support), clipped at 1."""
    a, b, g = _buffers(ctx.cache, grid)
    f32 = np.float32
    np.multiply(state.rain, g, out=a)  # h
    np.add(a, f32(params.saturation), out=b)
    np.divide(a, b, out=a)  # wet
    np.multiply(state.shield, f32(-params.shield_resistance), out=b)
    np.add(b, f32(1.0), out=b)
    np.maximum(b, f32(0.0), out=b)
    np.multiply(a, b, out=a)
    np.multiply(state.support, f32(-params.support_resistance), out=b)
    np.add(b, f32(1.0), out=b)
    np.maximum(b, f32(0.0), out=b)
    np.multiply(a, b, out=a)
    np.multiply(a, f32(params.rate), out=a)
    if tuple(params.input) != ("*",):
        a[~grid.select(params.input)] = 0.0
    comp = state.composite
    np.add(comp, a, out=comp)
    np.minimum(comp, f32(1.0), out=comp)
