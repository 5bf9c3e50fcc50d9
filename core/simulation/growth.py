"""Moss and lichen: growth where the surface stays wet and the sun does not reach, spreading to its neighbours,
slowed on clean surfaces the water drains off fast.

Per point and frame (float32, vectorized over the grid)::

    wet   = max(m / (m + saturation), ground · exp(−(z − z0) / ground_height)),   m = rain · (0.1 / cell_size)²
            (the damp averaged over the point's cell height)
    sun   = max(0, n·s) · lit                     (s the unit direction toward the sun; lit: no shadow)
    drain = q² / (q² + drain_flux²),              q = runoff · 0.1 / cell_size  (flux per 0.1 m of width)
    f     = wet · (1 − sun_block · sun) · (1 − drain)                              favourable conditions in [0, 1]
    g    += f · (colonize · (1 − g) + rate · g · (1 − g))                          spores settle, colonies grow
    g    += f · max(0, mean_nb(g) − g) · spread / cell_size²                       spread over the CSR graph

``m`` is the moisture per 0.1 m cell of surface (as in corrode), ``z0`` the grid's lowest point (the ground:
its damp rises into the wall feet), ``lit`` whether the ray toward the sun leaves the building and the
occluders (the rain shadow map of :mod:`.shadow` built once along −s; ``shadow = false`` skips it). The
spread is a diffusion with coefficient ``spread`` (m² per frame) in sub-steps of at most 0.25 on the grid (so
it is the same at any cell size). So moss settles on the north side, under eaves and at the wall feet, and
creeps out from there; a sunny or fast-draining surface stays clean. Destroyed points and points of other
symbols than ``input`` keep their value.
"""

from __future__ import annotations

import math

import numpy as np

from ..grid import GridModel
from ..schema import NodeSchema, Param
from .flow import flux, per_area
from .rain_cast import mesh_triangles
from .shadow import ShadowMap
from .state import State
from .step import StepContext, on_check, step, unit_direction

SCHEMA = NodeSchema(
    "growth", "simulation", "Moss and Lichen",
    "Moss grows where the surface stays wet and gets no sun (north faces, under eaves, near the ground), "
    "spreads to its neighbours and stays off fast-draining surfaces.",
    (
        Param("input", "strs", ("*",), "Symbols of the points moss grows on ('*' = all)"),
        Param("sun_direction", "vec3", (0.0, -0.6, 0.8), "Direction toward the sun (normalized; z > 0). "
              "North = +Y: the default sun stands in the south"),
        Param("sun_block", "float", 0.9, "How much full sun stops growth (0..1)", min=0.0, max=1.0),
        Param("shadow", "bool", True, "Points shaded by the building or the occluders get no sun"),
        Param("saturation", "float", 0.5, "Moisture (water per 0.1 m cell) at which the surface counts as "
              "half wet", min=1e-9, max=1000.0),
        Param("ground", "float", 0.6, "Wetness of the ground damp at the lowest point (0 = none)",
              min=0.0, max=1.0),
        Param("ground_height", "float", 0.4, "Height over which the ground damp fades (1/e)", min=1e-3,
              max=100.0, unit="m"),
        Param("drain_flux", "float", 8.0, "Flux per 0.1 m of width at which the draining water halves growth",
              min=1e-9, max=1000.0),
        Param("colonize", "float", 0.02, "Cover gained per frame by spores on a bare, favourable surface",
              min=0.0, max=1.0, unit="1/frame"),
        Param("rate", "float", 0.15, "Growth rate of the cover per frame (logistic)", min=0.0, max=1.0,
              unit="1/frame"),
        Param("spread", "float", 0.0005, "Diffusion of the cover onto its neighbours", min=0.0, max=1.0,
              unit="m²/frame"),
    ),
    reads=("rain", "runoff", "composite", "growth"),
    writes=("growth",),
)


def sun_vector(params) -> np.ndarray:
    """The unit direction toward the sun (3,) float64; raises ParameterError unless it points up."""
    return unit_direction("growth", "sun_direction", params.sun_direction, up=True)


@on_check(SCHEMA)
def check(grid: GridModel, params) -> None:
    """Validate the sun direction (above the horizon)."""
    sun_vector(params)


def sun_exposure(ctx: StepContext, grid: GridModel, params) -> np.ndarray:
    """(N,) float32 ``max(0, n·s) · lit`` (static: the intact building's shadow, kept in the step's cache)."""
    cache = ctx.cache
    if "sun" in cache and len(cache["sun"]) == grid.n:
        return cache["sun"]
    s = sun_vector(params)
    facing = np.maximum(grid.normals.astype(np.float64) @ s, 0.0)
    if params.shadow and grid.mesh is not None and grid.mesh.n_points == grid.n:
        lit = np.zeros(grid.n, bool)
        idx = np.flatnonzero(facing > 0)
        if len(idx):
            tris = mesh_triangles(grid.mesh)[0]
            occ = ctx.occluders
            occ = None if occ is None or occ.n_faces == 0 else (occ.points, mesh_triangles(occ)[0])
            smap = ShadowMap.build(-s, grid.points[idx], (grid.mesh.points, tris), occ, grid.cell_size / 2.0)
            lit[idx] = smap.lit(np.ones(len(tris), bool))
        facing = facing * lit
    out = facing.astype(np.float32)
    cache["sun"] = out
    return out


def ground_damp(grid: GridModel, params) -> np.ndarray:
    """(N,) float32 ``ground · exp(−(z − z0) / ground_height)`` averaged over each point's cell height
    ``[z − c/2, z + c/2]`` (clipped at the ground ``z0``), so that a coarse grid's bottom row does not count
    the wettest line for its whole cell."""
    h = float(params.ground_height)
    z = grid.points[:, 2] - grid.points[:, 2].min()
    a = np.maximum(z - grid.cell_size / 2.0, 0.0)
    b = z + grid.cell_size / 2.0
    return (params.ground * h * (np.exp(-a / h) - np.exp(-b / h)) / (b - a)).astype(np.float32)


def favourable(ctx: StepContext, grid: GridModel, rain: np.ndarray, runoff: np.ndarray, params) -> np.ndarray:
    """(N,) float32 ``f = wet · (1 − sun_block · sun) · (1 − drain)`` of the module docstring."""
    m = rain * np.float32(per_area(grid))
    np.maximum(m, np.float32(0), out=m)
    wet = m / (m + np.float32(params.saturation))
    if params.ground > 0 and grid.n:
        np.maximum(wet, ground_damp(grid, params), out=wet)
    wet *= np.float32(1) - np.float32(params.sun_block) * sun_exposure(ctx, grid, params)
    q = flux(grid, runoff)
    q *= q
    wet *= np.float32(1) - q / (q + np.float32(params.drain_flux) ** 2)
    return wet


def neighbour_mean(grid: GridModel, g: np.ndarray) -> np.ndarray:
    """(N,) float32 mean of ``g`` (N,) over each point's neighbours (the point's own value when it has none)."""
    deg = np.diff(grid.indptr)
    out = g.copy()
    has = deg > 0
    if len(grid.indices):
        sums = np.add.reduceat(g[grid.indices], grid.indptr[:-1][has].astype(np.int64))
        out[has] = sums / deg[has]
    return out


@step(SCHEMA)
def growth(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """growth (N,) float32 ← logistic growth and diffusion under the favourable conditions (in place)."""
    f = favourable(ctx, grid, state.rain, state.runoff, params)
    skip = state.composite >= 1.0
    if tuple(params.input) != ("*",):
        skip = skip | ~grid.select(params.input)
    f[skip] = 0.0
    g = state.growth
    one = np.float32(1)
    g += f * (np.float32(params.colonize) * (one - g) + np.float32(params.rate) * g * (one - g))
    np.clip(g, np.float32(0), one, out=g)
    alpha = params.spread / grid.cell_size ** 2
    if alpha > 0:
        n_sub = max(1, math.ceil(alpha / 0.25))
        a = np.float32(alpha / n_sub)
        for _ in range(n_sub):  # a few diffusion sub-steps (stable below 0.25 per sub-step)
            g += f * a * np.maximum(neighbour_mean(grid, g) - g, np.float32(0))
        np.clip(g, np.float32(0), one, out=g)
