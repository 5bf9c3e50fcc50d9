"""Streaks and stains (after Dorsey, Pedersen and Hanrahan 1996, "Flow and Changes in Appearance"): water
running down the surface picks up dirt, carries it along and drops it where the flow slows down or stops; a
fast flow washes its path.

Per point and frame (vectorized over the grid; the state stays float32), from the water that ran over the point
(``runoff``, written by the cascade)::

    q     = runoff · REFERENCE_CELL / cell_size                flux per width (water per frame per 0.1 m)
    φ     = max(0, q − q[below]) / q                           fraction of its water the flow loses at the point
                                                               (φ = 1 at a bottom and above a hole)
    c     = 1 − ((1 − φ) · shield^(dist / REFERENCE_CELL))^filter    fraction of the carried dirt the point
                                                               catches: where the flow slows, and in the pores
    src   = dirt · (1 + shed · [symbol in shed_input]) · dist / REFERENCE_CELL · [q > 0]
    D     = src + Σ_{k: below[k] = i} D[k] · (1 − c[k])        dirt carried per 0.1 m of width (down the flow)
    a     = D · c · REFERENCE_CELL / dist                      dirt dropped per 0.1 m × 0.1 m of surface
    stain = clip(stain + deposition · a / (a + half_dirt) · (1 − stain) − washing · q² / (q² + wash_flux²) · stain)

``below`` is the point's steepest-descent neighbour, ``dist`` the distance to it (:mod:`.flow`); an unshielded
surface is porous (``shield`` 1 = sealed: glass, a fresh coat). Every figure is per width or per area and every
fraction per metre of path (the cascade's absorption per metre makes ``1 − φ`` a power of the cell size, as is
the porous part of ``1 − c``), so the same weather leaves the same marks at any cell size.

Smooth surfaces (``shed_input``: glass) hold no dirt: what settles on them joins the water, which runs off
without soaking in and drops it on the first porous rows below. At the glass's bottom row (a sill,
:mod:`.sill`) ``sill_run`` of the dirt it passes on runs along the sill to its nearer end instead and comes
down in a streak ``streak_width`` wide inward from each corner (``D`` is carried again with those sources
and the sill rows passing on ``1 − sill_run``): the streaks under the window corners. The water of a
roof arrives on the wall top (stains under the roof edge), the flow stops and drops its dirt at the wall feet and
on the rims above holes, and a strong flow washes its path. Destroyed points and points of other symbols than
``input`` keep their value.
"""

from __future__ import annotations

import numpy as np

from ..grid import GridModel
from ..schema import NodeSchema, Param
from .flow import carry, downhill, flux
from .sill import find_sills, pour, smooth_region
from .state import State
from .step import REFERENCE_CELL, StepContext, step

SCHEMA = NodeSchema(
    "stain", "simulation", "Streaks and Stains",
    "Running water carries dirt and drops it where the flow slows or stops (under windows, roof edges, at "
    "wall feet); a fast flow washes its path (Dorsey et al. 1996).",
    (
        Param("input", "strs", ("*",), "Symbols of the points that get stained ('*' = all)"),
        Param("dirt", "float", 0.002, "Dirt the water picks up per 0.1 m × 0.1 m of wetted surface and frame",
              min=0.0, max=1000.0),
        Param("shed_input", "strs", ("window",), "Symbols of smooth surfaces that hold no dirt: what settles on "
              "them runs off with the water"),
        Param("shed", "float", 20.0, "How much more dirt a smooth surface releases into the flow", min=0.0,
              max=1e6),
        Param("filter", "float", 0.3, "How fast the dirt is caught where the flow slows down and in the pores "
              "of the surface (1 = in proportion to the water lost)", min=0.0, max=1000.0),
        Param("deposition", "float", 0.1, "Stain gained per frame where much dirt is dropped", min=0.0, max=1.0,
              unit="1/frame"),
        Param("half_dirt", "float", 0.05, "Dirt dropped per 0.1 m × 0.1 m at which the stain grows at half the "
              "deposition rate", min=1e-9, max=1000.0),
        Param("washing", "float", 0.03, "Stain washed off per frame by a fast flow", min=0.0, max=1.0,
              unit="1/frame"),
        Param("wash_flux", "float", 3.0, "Flux per 0.1 m of width at which washing is half its rate",
              min=1e-9, max=1000.0),
        Param("sill_run", "float", 0.5, "Share of the dirty water leaving a smooth surface at its bottom (a sill) "
              "that runs along the sill to its ends and comes down in streaks below its corners", min=0.0,
              max=1.0),
        Param("streak_width", "float", 0.2, "Width of the streak below each end of a sill", min=0.01, max=10.0,
              unit="m"),
    ),
    reads=("runoff", "shield", "composite", "stain"),
    writes=("stain",),
)


def dirt_dropped(grid: GridModel, runoff: np.ndarray, shield: np.ndarray, destroyed: np.ndarray, params,
                 cache: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(a, q)``: (N,) float64 dirt dropped per 0.1 m × 0.1 m and (N,) float32 flux per width this frame, for
    (N,) float32 ``runoff`` and ``shield`` and (N,) bool ``destroyed`` (module docstring)."""
    d = downhill(grid, cache)
    q = flux(grid, runoff)
    q[destroyed] = 0.0
    below = d.below
    onward = np.zeros(grid.n, np.float64)
    flows = below >= 0
    onward[flows] = q[below[flows]]
    q64 = q.astype(np.float64)
    wet = q64 > 0
    phi = np.divide(np.maximum(q64 - onward, 0.0), q64, out=np.zeros(grid.n), where=wet)
    sealed = np.clip(shield.astype(np.float64), 0.0, 1.0) ** (d.dist / REFERENCE_CELL)
    catch = 1.0 - ((1.0 - phi) * sealed) ** params.filter
    shed = grid.select(params.shed_input) if params.shed_input else np.zeros(grid.n, bool)
    src = params.dirt * (1.0 + params.shed * shed) * (d.dist / REFERENCE_CELL) * wet
    keep = np.where(destroyed, 0.0, 1.0 - catch)
    load = carry(d, src, keep)
    if params.sill_run > 0 and shed.any():
        key = ("sills", float(params.streak_width), tuple(params.shed_input))
        if cache.get("sills_key") != key:
            region = smooth_region(grid, params.shed_input)
            cache["sills"], cache["sills_key"] = find_sills(grid, region, d, params.streak_width), key
        extra, keep = pour(cache["sills"], load, keep, params.sill_run)
        load = carry(d, src + extra, keep)
    return load * catch * (REFERENCE_CELL / d.dist), q


@step(SCHEMA)
def stain(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """stain (N,) float32 ← clip(stain + dep · (1 − stain) − wash · stain, 0, 1) (in place)."""
    destroyed = state.composite >= 1.0
    a, q = dirt_dropped(grid, state.runoff, state.shield, destroyed, params, ctx.cache)
    dep = (params.deposition * a / (a + params.half_dirt)).astype(np.float32)
    q *= q
    wash = q / (q + np.float32(params.wash_flux) ** 2)
    wash *= np.float32(params.washing)
    s = state.stain
    change = dep * (np.float32(1) - s)
    change -= wash * s
    skip = destroyed
    if tuple(params.input) != ("*",):
        skip = skip | ~grid.select(params.input)
    change[skip] = 0.0
    s += change
    np.clip(s, np.float32(0), np.float32(1), out=s)
