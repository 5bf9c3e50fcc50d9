"""Debris (thesis 7.2 "Debris", beyond the thesis): rubble under the surfaces that collapsed.

Every piece of surface that fell this frame (faces removed by deepening or peeling, tiles and other
instances no longer placed) drops chunks: their number is proportional to the piece's area
(``density`` per m², stochastic rounding), their start points are spread uniformly over the piece and
set just behind it (inside the building for roofs, on either side for walls), and each falls straight
down onto the aged mesh or the ground plane (the model's lowest point), where a small random box is put.

Rubble takes the material of the part it fell from: each chunk carries the symbol of its piece (so the aged
mesh gives it that symbol's material: roof tile, plaster, timber …) and its peeling ``layer`` (-1 for none).

Randomness is counter-based: every number is a hash of (seed, seed_offset, piece id, chunk, channel),
so a piece that fell at frame 10 drops the very same chunks at frame 11 — debris does not flicker
between frames — and the result depends on nothing but the inputs.
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import local_index, owners
from ..geom.hashing import splitmix64
from ..mesh import Mesh
from ..schema import NodeSchema, Param, register
from .context import AgingContext
from .raycast import drop_heights

SCHEMA = NodeSchema(
    "debris", "aging", "Debris",
    "Drop rubble chunks under collapsed surfaces onto the surface below (or the ground); the count "
    "follows the collapsed area.",
    (
        Param("density", "float", 25.0, "Chunks per square metre of collapsed surface", min=0.0, max=10000.0),
        Param("chunk_size", "float", 0.1, "Mean edge length of a chunk", min=0.001, max=10.0, unit="m"),
        Param("seed_offset", "int", 0, "Added to the scene seed to get another pile from the same collapse",
              min=0, max=2**31 - 1),
    ),
)

MAX_CHUNKS = 500_000
"""Upper bound of chunks per node and frame (a density typo must not exhaust memory)."""

def hash_uniform(seed: int, *keys: np.ndarray) -> np.ndarray:
    """Uniform float64 numbers in [0, 1), one per element of the broadcast ``keys`` (int arrays), a pure
    function of ``seed`` and the keys."""
    shape = np.broadcast_shapes(*(np.shape(k) for k in keys))
    h = splitmix64(np.full(shape, np.uint64(seed & 0xFFFFFFFFFFFFFFFF), dtype=np.uint64))
    for k in keys:
        h = splitmix64(h ^ np.broadcast_to(np.asarray(k, np.int64), shape).astype(np.uint64))
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / 2**53)


@register(SCHEMA)
def debris(ctx: AgingContext, params) -> None:
    """Request debris for the pieces collapsed by the nodes before this one; the chunks are made once the
    aged mesh is complete (they land on it)."""
    ctx.debris_requests.append((params, len(ctx.collapsed)))


_BOX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
_BOX_CORNERS = np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0],
                         [-0.5, -0.5, 1], [0.5, -0.5, 1], [0.5, 0.5, 1], [-0.5, 0.5, 1]], dtype=np.float64)


def make_debris(collapsed: Mesh, surface: Mesh | None, ground_z: float, params, seed: int,
                drop=None) -> Mesh:
    """Chunks for the collapsed pieces.

    collapsed : Mesh of the fallen pieces with ``attrs["record"]`` (F_c,) int64 stable ids
    surface : the aged mesh the chunks land on
    ground_z : float, the ground plane height
    params : debris parameters (density, chunk_size, seed_offset); seed : the scene seed
    drop : optional ``drop(starts (T, 3), ground_z) -> (T,) heights`` used instead of
        ``raycast.drop_heights(surface, ...)`` (the same answer from a prepared part of the surface)

    Returns a Mesh of boxes (6 quads each) with the symbol of the piece each came from (``collapsed``'s symbol
    table), ``attrs["record"]`` that piece, ``attrs["layer"]`` its layer (-1 when it has none) and
    ``attrs["instance"]`` -1.
    """
    return debris_chunks(collapsed, surface, ground_z, params, seed, drop)[0]


def debris_chunks(collapsed: Mesh, surface: Mesh | None, ground_z: float, params, seed: int,
                  drop=None, area: np.ndarray | None = None) -> tuple[Mesh, np.ndarray]:
    """:func:`make_debris` and, per chunk, the collapsed face it fell from: ``(Mesh, (T,) int64)``.
    ``area``: the (F_c,) areas of the collapsed faces when known."""
    if collapsed.n_faces == 0 or params.density <= 0:
        return empty_debris(), np.zeros(0, np.int64)
    seed = int(seed) * 1_000_003 + int(params.seed_offset)
    rec = collapsed.attrs["record"].astype(np.int64)
    area = collapsed.areas() if area is None else area
    count = np.floor(area * params.density + hash_uniform(seed, rec, 0)).astype(np.int64)
    total = int(count.sum())
    if total == 0:
        return empty_debris(), np.zeros(0, np.int64)
    if total > MAX_CHUNKS:
        count = np.floor(count * (MAX_CHUNKS / total)).astype(np.int64)
        total = int(count.sum())
    face = owners(count)
    k = local_index(count)
    rid = rec[face]

    table = hash_uniform(seed, rid[:, None], k[:, None], np.arange(1, 10)[None, :])  # (T, 9) channels 1..9

    def u(channel: int) -> np.ndarray:
        return table[:, channel - 1]

    # a uniform point on the piece: triangle by area, then barycentric
    tris, tri_face = collapsed.triangulate()
    p = collapsed.points
    ta, tb, tc = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
    tarea = 0.5 * np.linalg.norm(np.cross(tb - ta, tc - ta), axis=1)
    cum = np.cumsum(tarea)
    first_tri = np.searchsorted(tri_face, np.arange(collapsed.n_faces), side="left")
    last_tri = np.searchsorted(tri_face, np.arange(collapsed.n_faces), side="right") - 1
    before = np.where(first_tri > 0, cum[np.maximum(first_tri - 1, 0)], 0.0)
    face_area = np.where(last_tri >= first_tri, cum[np.maximum(last_tri, 0)] - before, 0.0)
    target = before[face] + u(1) * face_area[face]
    t = np.clip(np.searchsorted(cum, target, side="right"), first_tri[face], np.maximum(last_tri[face], 0))
    s, r2 = np.sqrt(u(2)), u(3)
    pos = ((1 - s)[:, None] * ta[t] + (s * (1 - r2))[:, None] * tb[t] + (s * r2)[:, None] * tc[t])
    # start just behind the piece: inward under a roof, either side of a wall
    n = collapsed.normals()[face]
    side = np.where(np.abs(n[:, 2]) >= 0.5, 1.0, np.where(u(4) < 0.5, 1.0, -1.0))
    start = pos - n * (side * params.chunk_size * (0.5 + u(5)))[:, None]
    land = drop(start, ground_z) if drop is not None else drop_heights(surface, start, ground_z)
    size = params.chunk_size * np.stack([0.5 + u(6), 0.5 + u(7), 0.3 + 0.7 * u(8)], axis=1)
    yaw = 2.0 * np.pi * u(9)
    local = _BOX_CORNERS[None, :, :] * size[:, None, :]  # (T, 8, 3)
    cy, sy = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = local[..., 0] * cy - local[..., 1] * sy
    y = local[..., 0] * sy + local[..., 1] * cy
    world = np.stack([x + start[:, None, 0], y + start[:, None, 1], local[..., 2] + land[:, None]], axis=2)
    fp = (_BOX_FACES.reshape(1, -1) + 8 * np.arange(total)[:, None]).reshape(-1)
    offsets = np.arange(6 * total + 1, dtype=np.int64) * 4
    nf = 6 * total
    symbol, symbols, layer = source_material(collapsed, face)
    mesh = Mesh(world.reshape(-1, 3), offsets, fp.astype(np.int64), np.repeat(symbol, 6), symbols,
                np.full(nf, -1, np.int64), {"record": np.repeat(rid, 6), "instance": np.full(nf, -1, np.int64),
                                            "layer": np.repeat(layer, 6)})
    return mesh, face


def source_material(collapsed: Mesh, face: np.ndarray) -> tuple[np.ndarray, list[str], np.ndarray]:
    """``(symbol (T,) int32, symbols, layer (T,) int64)`` of the collapsed faces ``face`` (T,) the chunks fell
    from: their symbol ("debris" where a piece has none) and peeling layer (-1 where none is recorded)."""
    symbols = list(collapsed.symbols) if collapsed.symbols else []
    if len(collapsed.symbol) == collapsed.n_faces and symbols:
        symbol = collapsed.symbol[face].astype(np.int32)
        unnamed = np.array([not s for s in symbols])[symbol]
    else:
        symbol = np.zeros(len(face), np.int32)
        unnamed = np.ones(len(face), bool)
    if unnamed.any():
        if "debris" not in symbols:
            symbols.append("debris")
        symbol[unnamed] = symbols.index("debris")
    lay = collapsed.attrs.get("layer")
    layer = lay[face].astype(np.int64) if lay is not None and len(lay) == collapsed.n_faces else \
        np.full(len(face), -1, np.int64)
    return symbol, symbols, layer


def empty_debris() -> Mesh:
    """A debris mesh with no chunks (the attrs of :func:`make_debris` present, empty)."""
    m = Mesh.empty()
    m.symbols = ["debris"]
    m.attrs = {"record": np.zeros(0, np.int64), "instance": np.zeros(0, np.int64), "layer": np.zeros(0, np.int64)}
    return m
