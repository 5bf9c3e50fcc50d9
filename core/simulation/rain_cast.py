"""Rain Casting (thesis 4.2, 5.3.1): rain reaches the points that see the sky against the rain direction.

Each frame ``rain = rain · (1 − evaporation) + new`` with, per point,

    new = amount · A · max(0, −n·d) · lit,      A = (cell_size / REFERENCE_CELL)²

where ``d`` is the unit rain direction (pointing down), ``n`` the point normal, ``lit`` whether the ray
from the point toward the sky (``−d``) hits nothing: not the building itself — its *destroyed* faces
(all points composite >= 1) let rain through — and not the occluders (static extra meshes: a protective
wall, neighbouring buildings). Faces turned away from the rain get none. ``rain`` is a water volume per
point: ``A`` makes one point's share proportional to the surface it stands for, so totals do not depend
on the resolution (at the reference cell of 0.1 m, ``A = 1``).

Occlusion comes from the rain shadow map of :mod:`.shadow` (pixel ``pixel_size``, default half the
cell size). The occluder part is rasterized once per simulator; the building part is reduced again only
when the set of destroyed faces changes, and nothing is recomputed while the destroyed points stay the
same.
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError
from ..grid import GridModel
from ..mesh import Mesh
from ..schema import NodeSchema, Param
from .shadow import ShadowMap
from .state import State
from .step import REFERENCE_CELL, StepContext, bad_param, on_check, step

SCHEMA = NodeSchema(
    "rain_cast", "simulation", "Rain Cast",
    "Rain falls along a direction; points whose way to the sky is blocked stay dry.",
    (
        Param("direction", "vec3", (0.3, 0.0, -1.0), "Direction the rain falls in (normalized; z < 0)"),
        Param("amount", "float", 0.2, "Water per frame on a surface facing the rain", min=0.0),
        Param("evaporation", "float", 0.3, "Fraction of the humidity lost each frame", min=0.0, max=1.0),
        Param("pixel_size", "float", 0.0, "Shadow map pixel (m); 0 = half the cell size", min=0.0, unit="m"),
    ),
    reads=("rain", "composite"),
    writes=("rain",),
)


def rain_direction(params) -> np.ndarray:
    """The unit rain direction (3,) float64 of ``params``; raises ParameterError unless it points down."""
    d = np.asarray(params.direction, dtype=np.float64)
    norm = float(np.linalg.norm(d))
    if not norm > 0 or d[2] >= -1e-9 * norm:
        raise bad_param("rain_cast", "direction", tuple(params.direction),
                        "a direction pointing down (a vector with z < 0)")
    return d / norm


@on_check(SCHEMA)
def check(grid: GridModel, params) -> None:
    """Validate the direction (pointing down)."""
    rain_direction(params)


def triangle_corners(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """``(corners (T, 3, 3) float64, tri_face (T,) int64)``: the triangles of ``mesh`` (see
    :func:`mesh_triangles`)."""
    tris, tri_face = mesh_triangles(mesh)
    return mesh.points[tris], tri_face


def mesh_triangles(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """``(tris (T, 3) int64 point indices, tri_face (T,) int64)``: the triangles of ``mesh``.

    Triangles and quads (grid cells) are fanned from their first corner; larger faces, the only ones
    a lattice cut can leave concave, go through :meth:`Mesh.triangulate` (which ear-clips concave ones).
    """
    sizes = mesh.face_sizes()
    small = (sizes >= 3) & (sizes <= 4)
    ntri = np.where(small, sizes - 2, 0)
    tri_face = np.repeat(np.arange(mesh.n_faces, dtype=np.int64), ntri)
    first = mesh.face_offsets[:-1][tri_face]
    k = np.arange(len(tri_face), dtype=np.int64) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    fp = mesh.face_points
    tris = np.stack([fp[first], fp[first + k + 1], fp[first + k + 2]], axis=1)
    big = np.flatnonzero(sizes >= 5)
    if len(big):
        keep = np.repeat(np.isin(np.arange(mesh.n_faces), big), sizes)
        offs = np.zeros(len(big) + 1, np.int64)
        np.cumsum(sizes[big], out=offs[1:])
        sub = Mesh(mesh.points, offs, fp[keep], mesh.symbol[big], list(mesh.symbols), mesh.facade[big], {})
        t2, f2 = sub.triangulate()
        tris = np.concatenate([tris, t2])
        tri_face = np.concatenate([tri_face, big[f2]])
    return tris, tri_face


def destroyed_faces(mesh: Mesh, destroyed: np.ndarray) -> np.ndarray:
    """(F,) bool faces of ``mesh`` whose points are all destroyed (``destroyed`` (P,) bool)."""
    sizes = mesh.face_sizes()
    out = np.zeros(mesh.n_faces, bool)
    nz = sizes > 0
    if len(mesh.face_points):
        red = np.logical_and.reduceat(destroyed[mesh.face_points], mesh.face_offsets[:-1][nz])
        out[nz] = red
    return out


def _setup(cache: dict, grid: GridModel, occluders: Mesh | None, params) -> None:
    if grid.mesh is None or grid.mesh.n_points != grid.n:
        raise GeometryError(f"rain_cast: the grid's surface mesh has {getattr(grid.mesh, 'n_points', 0)} points, "
                            f"expected the grid's {grid.n} (faces over the grid points)")
    d = rain_direction(params)
    pixel = params.pixel_size if params.pixel_size > 0 else grid.cell_size / 2.0
    tris, tri_face = mesh_triangles(grid.mesh)
    occ = None if occluders is None or occluders.n_faces == 0 else (occluders.points, mesh_triangles(occluders)[0])
    facing = np.maximum(-(grid.normals.astype(np.float64) @ d), 0.0)
    wet = np.flatnonzero(facing > 0)  # only points facing the rain can get any: the map decides those
    cache["map"] = ShadowMap.build(d, grid.points[wet], (grid.mesh.points, tris), occ, pixel)
    cache["facing"] = wet
    cache["tri_face"] = tri_face
    cache["faces_of_points"] = _faces_of_points(grid.mesh)
    area = (grid.cell_size / REFERENCE_CELL) ** 2
    cache["gain"] = (params.amount * area * facing).astype(np.float32)


def _faces_of_points(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Point → face CSR of ``mesh``: ``(ptr (P+1,) int64, faces (C,) int64)``."""
    order = np.argsort(mesh.face_points, kind="stable")
    ptr = np.zeros(mesh.n_points + 1, np.int64)
    np.cumsum(np.bincount(mesh.face_points, minlength=mesh.n_points), out=ptr[1:])
    return ptr, mesh.corner_face()[order]


def _update_dead_faces(cache: dict, mesh: Mesh, destroyed: np.ndarray) -> np.ndarray:
    """(F,) bool destroyed faces, recomputed only around the points whose state changed."""
    prev = cache.get("dead_points")
    if prev is None:
        dead = destroyed_faces(mesh, destroyed)
    else:
        changed = np.flatnonzero(destroyed != prev)
        dead = cache["dead_faces"]
        if len(changed):
            ptr, pf = cache["faces_of_points"]
            start = ptr[changed]
            counts = ptr[changed + 1] - start
            idx = np.repeat(start - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))
            faces = np.unique(pf[idx])
            fo = mesh.face_offsets
            sizes = fo[faces + 1] - fo[faces]
            corner = np.repeat(fo[faces] - np.cumsum(sizes) + sizes, sizes) + np.arange(int(sizes.sum()))
            now = np.logical_and.reduceat(destroyed[mesh.face_points[corner]], np.cumsum(sizes) - sizes)
            if not np.array_equal(now, dead[faces]):
                dead = dead.copy()
                dead[faces] = now
    cache["dead_points"] = destroyed.copy()
    return dead


def lit_points(cache: dict, grid: GridModel, destroyed: np.ndarray) -> np.ndarray:
    """(N,) bool: points facing the rain whose way to the sky is free, for the destroyed points ``destroyed``
    (N,) bool, using and updating ``cache``; points turned away from the rain (they get none) are False.

    Destroyed faces are updated around the points that changed; the shadow map updates itself from its
    previous answer when few faces changed. Both give exactly what a fresh computation gives."""
    dead_faces = _update_dead_faces(cache, grid.mesh, destroyed)
    if "lit" in cache and dead_faces is cache["dead_faces"]:
        return cache["lit"]
    smap: ShadowMap = cache["map"]
    lit = np.zeros(grid.n, bool)
    lit[cache["facing"]] = smap.lit(~dead_faces[cache["tri_face"]])
    cache["dead_faces"] = dead_faces
    cache["lit"] = lit
    return lit


@step(SCHEMA)
def rain_cast(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """rain (N,) float32 ← rain · (1 − evaporation) + amount · A · max(0, −n·d) · lit (in place)."""
    cache = ctx.cache
    if "map" not in cache:
        _setup(cache, grid, ctx.occluders, params)
    destroyed = state.composite >= 1.0
    if "destroyed" not in cache or not np.array_equal(destroyed, cache["destroyed"]):
        lit = lit_points(cache, grid, destroyed)
        cache["destroyed"] = destroyed
        cache["new"] = np.where(lit, cache["gain"], np.float32(0))
    rain = state.rain
    np.multiply(rain, np.float32(1.0 - params.evaporation), out=rain)
    np.add(rain, cache["new"], out=rain)
