"""Rain Casting (thesis 4.2, 5.3.1): rain reaches the points that see the sky against the rain direction.

Each frame the moisture the material holds evaporates, and new rain lands::

    rain   = rain · (1 − evaporation)                         (moisture held: what corrode reads)
    runoff = amount · (a / REFERENCE_AREA) · max(0, −n·d) · lit   (the water landing this frame)

where ``d`` is the unit rain direction (pointing down), ``n`` the point normal, ``a`` the surface the point
stands for (:mod:`.surface`: the faces' areas shared by their corners, so a slope collects by its projected
area whatever the grid's point density there), ``lit`` whether the ray from the point toward the sky
(``−d``) hits nothing: not the building itself — its *destroyed* faces (all points composite >= 1) let
rain through — and not the occluders (static extra meshes: a protective wall, neighbouring buildings).
Faces turned away from the rain get none. Both layers are water volumes per point, in units of water per
0.1 m cell (at the reference cell a point's ``a / REFERENCE_AREA`` is about 1), so totals do not depend on
the resolution. The landed water is running water: :mod:`.cascade` runs it down the surface, lets the
material soak up its share and lets the rest leave the building (the water budget).

Occlusion comes from the rain shadow map of :mod:`.shadow` (pixel ``pixel_size``, default half the
cell size), which decides only the points facing the rain (the others get none whatever the occlusion).
The occluder part is rasterized once per simulator. When points become destroyed (or not), the faces
around them are checked again, and the shadow map is updated around the triangles of the faces that
changed; nothing is recomputed while the destroyed points stay the same. Every update gives exactly
what a fresh computation gives, so a run resumed from the cache reproduces the frames bit for bit.

The step keeps the frame's figures in its cache as ``ledger``: ``landed`` and ``evaporated`` (float64
sums), for water-budget checks.
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError
from ..geom.csr import owners
from ..geom.triangulate import triangulate
from ..grid import GridModel
from ..mesh import Mesh
from ..schema import NodeSchema, Param
from .shadow import ShadowMap
from .state import State
from .step import StepContext, on_check, step, unit_direction
from .surface import REFERENCE_AREA, surface_of

SCHEMA = NodeSchema(
    "rain_cast", "simulation", "Rain Cast",
    "Rain falls along a direction; points whose way to the sky is blocked stay dry.",
    (
        Param("direction", "vec3", (0.3, 0.0, -1.0), "Direction the rain falls in (normalized; z < 0)"),
        Param("amount", "float", 0.2, "Water per frame on a surface facing the rain", min=0.0, max=1000.0),
        Param("evaporation", "float", 0.3, "Fraction of the humidity lost each frame", min=0.0, max=1.0),
        Param("pixel_size", "float", 0.0, "Shadow map pixel (m); 0 = half the cell size", min=0.0, unit="m"),
    ),
    reads=("rain", "composite"),
    writes=("rain", "runoff"),
)


def rain_direction(params) -> np.ndarray:
    """The unit rain direction (3,) float64 of ``params``; raises ParameterError unless it points down."""
    return unit_direction("rain_cast", "direction", params.direction, up=False)


@on_check(SCHEMA)
def check(grid: GridModel, params) -> None:
    """Validate the direction (pointing down)."""
    rain_direction(params)


def triangle_corners(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """``(corners (T, 3, 3) float64, tri_face (T,) int32)``: the triangles of ``mesh`` (see
    :func:`mesh_triangles`)."""
    tris, tri_face = mesh_triangles(mesh)
    return mesh.points[tris], tri_face


def mesh_triangles(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """``(tris (T, 3) int32 point indices, tri_face (T,) int32)``: the triangles of ``mesh``, face by face
    (``tri_face`` is sorted), ``n - 2`` per face of ``n`` corners.

    :func:`core.geom.triangulate.triangulate` in chunks of faces (for memory): faces whose fan from the
    first corner is right (grid cells) are fanned, the others ear-clipped.
    """
    if mesh.n_points >= 1 << 31 or mesh.n_faces >= 1 << 31:  # so that point × face keys fit 62 bits
        raise GeometryError(f"rain_cast: a mesh of {mesh.n_points} points and {mesh.n_faces} faces is more than "
                            f"the shadow map indexes (2^31 each)")
    offsets = mesh.face_offsets
    ntri = np.maximum(mesh.face_sizes() - 2, 0)
    first = np.cumsum(ntri) - ntri
    n_t = int(ntri.sum())
    tris = np.empty((n_t, 3), np.int32)
    tri_face = np.empty(n_t, np.int32)
    step = 1 << 16
    for f0 in range(0, mesh.n_faces, step):  # chunks of faces
        f1 = min(mesh.n_faces, f0 + step)
        rows = offsets[f0:f1 + 1]
        t, tf = triangulate(mesh.points, rows - rows[0], mesh.face_points[rows[0]:rows[-1]])
        t0 = int(first[f0])
        tris[t0:t0 + len(t)] = t
        tri_face[t0:t0 + len(t)] = tf + f0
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
    del tris
    cache["facing"] = wet
    cache["tri_face"] = tri_face
    area = surface_of(grid).area / REFERENCE_AREA
    cache["gain"] = (params.amount * area * facing).astype(np.float32)


def _faces_of_points(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Point → face CSR of ``mesh``: ``(ptr (P+1,) int64, faces (C,) int32)`` (faces of a point ascending).

    The corners are grouped by point with one sort of an int64 key (point, face)."""
    fp = mesh.face_points
    n_f = max(mesh.n_faces, 1)
    ptr = np.zeros(mesh.n_points + 1, np.int64)
    np.cumsum(np.bincount(fp, minlength=mesh.n_points), out=ptr[1:])
    face = owners(mesh.face_sizes()).astype(np.int32)
    key = fp * np.int64(n_f)
    key += face
    del face
    key.sort()
    out = np.empty(len(key), np.int32)
    for s in range(0, len(key), 1 << 20):  # small temporaries
        np.remainder(key[s:s + (1 << 20)], n_f, out=out[s:s + (1 << 20)], casting="unsafe")
    return ptr, out


def _changed_faces(cache: dict, mesh: Mesh, points: np.ndarray, destroyed: np.ndarray) -> tuple:
    """``(faces (K,) int64, dead (K,) bool)``: the faces around the points ``points`` (int64) whose state
    changed, and whether each is destroyed now (all its points destroyed)."""
    if "faces_of_points" not in cache:  # built when the first point changes
        cache["faces_of_points"] = _faces_of_points(mesh)
    ptr, pf = cache["faces_of_points"]
    start = ptr[points]
    counts = ptr[points + 1] - start
    faces = np.unique(pf[np.repeat(start - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))])
    fo = mesh.face_offsets
    sizes = fo[faces + 1] - fo[faces]
    faces, sizes = faces[sizes > 0], sizes[sizes > 0]
    corner = np.repeat(fo[faces] - np.cumsum(sizes) + sizes, sizes) + np.arange(int(sizes.sum()))
    return faces, np.logical_and.reduceat(destroyed[mesh.face_points[corner]], np.cumsum(sizes) - sizes)


def lit_points(cache: dict, grid: GridModel, destroyed: np.ndarray) -> np.ndarray:
    """(N,) bool: points facing the rain whose way to the sky is free, for the destroyed points ``destroyed``
    (N,) bool, using and updating ``cache``; points turned away from the rain (they get none) are False.

    The first call decides every point; later ones update the faces around the points whose state changed
    and the shadow map around the faces that changed (``cache["lit"]`` is updated in place and returned;
    ``cache["lit_changed"]`` lists the points whose answer may have changed, None for all). Both give
    exactly what a fresh computation gives."""
    smap: ShadowMap = cache["map"]
    wet = cache["facing"]
    prev = cache.get("dead_points")
    cache["dead_points"] = destroyed.copy()
    if prev is None or "lit" not in cache:
        if destroyed.any():
            alive = ~destroyed_faces(grid.mesh, destroyed)[cache["tri_face"]]
        else:
            alive = np.ones(len(cache["tri_face"]), bool)
        lit = np.zeros(grid.n, bool)
        lit[wet] = smap.lit(alive)
        cache["lit"] = lit
        cache["lit_changed"] = None
        return lit
    lit = cache["lit"]
    cache["lit_changed"] = np.zeros(0, np.int64)
    points = np.flatnonzero(destroyed != prev)
    if len(points) == 0:
        return lit
    faces, dead = _changed_faces(cache, grid.mesh, points, destroyed)
    tri_face = cache["tri_face"]
    faces = faces.astype(tri_face.dtype)  # same dtype: searchsorted would convert the whole tri_face
    lo = np.searchsorted(tri_face, faces, side="left")
    hi = np.searchsorted(tri_face, faces, side="right")
    counts = hi - lo
    tri = np.repeat(lo - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))
    redo = smap.change(tri, ~np.repeat(dead, counts))
    if redo is None:
        lit[wet] = smap.state["lit"]
    elif len(redo):
        lit[wet[redo]] = smap.state["lit"][redo]
        redo = wet[redo]
    cache["lit_changed"] = redo
    return lit


@step(SCHEMA)
def rain_cast(ctx: StepContext, grid: GridModel, state: State, params) -> None:
    """rain (N,) float32 ← rain · (1 − evaporation); runoff (N,) float32 ← amount · a · max(0, −n·d) · lit, the
    water landing this frame (in place; module docstring)."""
    cache = ctx.cache
    if "map" not in cache:
        _setup(cache, grid, ctx.occluders, params)
    destroyed = state.composite >= 1.0
    lit = lit_points(cache, grid, destroyed)
    changed = cache["lit_changed"]
    if changed is None:
        cache["new"] = np.where(lit, cache["gain"], np.float32(0))
    elif len(changed):
        cache["new"][changed] = np.where(lit[changed], cache["gain"][changed], np.float32(0))
    rain = state.rain
    before = float(rain.sum(dtype=np.float64))
    np.multiply(rain, np.float32(1.0 - params.evaporation), out=rain)
    state.runoff[...] = cache["new"]
    cache["ledger"] = {"evaporated": before - float(rain.sum(dtype=np.float64)),
                       "landed": float(cache["new"].sum(dtype=np.float64))}
