"""Mass modeling (thesis 2.2.2): primitive solids, footprint extrusion, primitives fitted into scopes, delete.

Every solid is closed, its faces wound counter-clockwise seen from outside (outward normals), and
all its faces share one ``part`` id. Z is up; a box's position is its minimum corner (the CGA scope
origin).
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import local_index, owners, ranges
from ..mesh import Mesh, merge
from ..schema import NodeSchema, Param, register
from .common import NodeInputError, input_param, next_part, replace, select, solid

BOX_FACES = ((0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5))
"""Corner indices (i + 2j + 4k for x_i, y_j, z_k) of the box faces: bottom, top, −Y, +Y, −X, +X."""


def box_solid(lo: np.ndarray, hi: np.ndarray, symbol: str, part: int) -> Mesh:
    """A closed axis-aligned box between corners ``lo`` and ``hi`` (3,) float64."""
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    i = np.arange(8)
    pts = np.stack([np.where(i & 1, hi[0], lo[0]), np.where(i & 2, hi[1], lo[1]), np.where(i & 4, hi[2], lo[2])], 1)
    return solid(pts, BOX_FACES, symbol, part)


def cylinder_solid(center: np.ndarray, radius: tuple[float, float], height: float, segments: int, symbol: str,
                   part: int) -> Mesh:
    """A closed prism approximating a cylinder (elliptic when the two radii differ) on base ``center``.

    The first side faces −Y when ``segments`` is a multiple of 4, so boxes and cylinders line up.
    """
    n = int(segments)
    theta = -0.5 * np.pi - np.pi / n + 2.0 * np.pi * np.arange(n) / n
    ring = np.stack([center[0] + radius[0] * np.cos(theta), center[1] + radius[1] * np.sin(theta),
                     np.full(n, center[2])], axis=1)
    top = ring + [0.0, 0.0, height]
    i = np.arange(n)
    sides = np.stack([i, (i + 1) % n, n + (i + 1) % n, n + i], axis=1).tolist()
    faces = sides + [list(range(n, 2 * n)), list(range(n - 1, -1, -1))]
    return solid(np.concatenate([ring, top]), faces, symbol, part)


def _append(model, new: Mesh):
    return replace(model, None, new)


# ---------------------------------------------------------------------------------------------- box
BOX = NodeSchema(
    "box", "mass", "Box",
    "Add a box solid (CGA: a primitive inserted into a scope). Position is the minimum corner.",
    (
        Param("size", "vec3", (5.0, 4.0, 2.6), "Size along X, Y, Z", min=0.001, max=10000.0, unit="m"),
        Param("position", "vec3", (0.0, 0.0, 0.0), "Minimum corner", min=-1e6, max=1e6, unit="m"),
        Param("symbol", "str", "building", "Symbol of the box's faces"),
    ),
)


@register(BOX)
def box(model, params, ctx):
    """Append a closed box with a new part id."""
    lo = np.array(params.position)
    return _append(model, box_solid(lo, lo + np.array(params.size), params.symbol, next_part(model.mesh)))


# ---------------------------------------------------------------------------------------------- cylinder
CYLINDER = NodeSchema(
    "cylinder", "mass", "Cylinder",
    "Add a cylinder solid (a prism with the given number of sides) standing on its base centre.",
    (
        Param("radius", "float", 1.0, "Radius", min=0.001, max=10000.0, unit="m"),
        Param("height", "float", 3.0, "Height", min=0.001, max=10000.0, unit="m"),
        Param("segments", "int", 16, "Number of side faces", min=3, max=512),
        Param("position", "vec3", (0.0, 0.0, 0.0), "Centre of the base", min=-1e6, max=1e6, unit="m"),
        Param("symbol", "str", "building", "Symbol of the cylinder's faces"),
    ),
)


@register(CYLINDER)
def cylinder(model, params, ctx):
    """Append a closed cylinder (prism) with a new part id."""
    c = np.array(params.position)
    m = cylinder_solid(c, (params.radius, params.radius), params.height, params.segments, params.symbol,
                       next_part(model.mesh))
    return _append(model, m)


# ---------------------------------------------------------------------------------------------- extrusion
EXTRUDE = NodeSchema(
    "extrude", "mass", "Footprint Extrusion",
    "Extrude a footprint polygon (any simple polygon, concave ones included) into a prism (CityEngine's "
    "lot extrusion). The footprint is a flat list x0, y0, x1, y1, … in either winding.",
    (
        Param("footprint", "floats", (0.0, 0.0, 10.0, 0.0, 10.0, 6.0, 0.0, 6.0),
              "Footprint corners as x0, y0, x1, y1, … (metres)", min=-1e6, max=1e6, unit="m"),
        Param("height", "float", 3.0, "Extrusion height", min=0.001, max=10000.0, unit="m"),
        Param("elevation", "float", 0.0, "Z of the footprint", min=-1e6, max=1e6, unit="m"),
        Param("symbol", "str", "building", "Symbol of the prism's faces"),
    ),
)


def footprint_polygon(values: tuple[float, ...], key: str = "footprint") -> np.ndarray:
    """(n, 2) float64 counter-clockwise polygon from a flat x, y list; NodeInputError when not simple."""
    v = np.asarray(values, np.float64)
    if len(v) % 2 or len(v) < 6:
        raise NodeInputError(key, list(values), "an even number of values x0, y0, x1, y1, … (three corners or more)")
    p = v.reshape(-1, 2)
    q = np.roll(p, -1, axis=0)
    edge = np.linalg.norm(q - p, axis=1)
    scale = max(1.0, float(np.abs(p).max()))
    if (edge <= 1e-9 * scale).any():
        raise NodeInputError(key, list(values), "distinct consecutive corners (a zero-length edge was found)")
    if _self_intersects(p):
        raise NodeInputError(key, list(values), "a simple polygon (its edges cross or touch)")
    area = 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))
    if abs(area) <= 1e-12 * scale * scale:
        raise NodeInputError(key, list(values), "a polygon with a non-zero area")
    # clockwise input is reversed, starting at its second corner so the first edge stays the same edge
    return p if area > 0 else np.roll(p[::-1], -(len(p) - 2), axis=0)


PAIR_BLOCK = 1 << 20
"""Candidate edge pairs made and tested at a time by the footprint check (its memory stays bounded)."""


def _candidate_pairs(a: np.ndarray, b: np.ndarray, pad: float = 1e-12):
    """Blocks ``(i, j)`` (K,) int64 of pairs of non-adjacent edges ``a[k] → b[k]`` (each (n, 2)) whose bounding
    boxes, grown by ``pad``, overlap: every pair of edges that may cross or touch is among them, once.

    The boxes are put on a uniform grid (cells about an edge long); a pair is listed by the one cell both boxes
    cover that holds the low corner of their overlap (clamped to the boxes), so no pair is listed twice, and
    the pairs are made cell group by cell group in blocks of about :data:`PAIR_BLOCK`, so a footprint whose
    boxes overlap a lot (a dense zigzag) takes time, never memory, in proportion to them."""
    n = len(a)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    span = float(np.max(hi.max(axis=0) - lo.min(axis=0))) or 1.0
    cell = max(float(np.mean(np.linalg.norm(b - a, axis=1))), span / max(np.sqrt(n), 1.0), 1e-12)
    origin = lo.min(axis=0)
    c0 = np.floor((lo - origin) / cell).astype(np.int64)
    c1 = np.floor((hi - origin) / cell).astype(np.int64)
    rows = int(c1[:, 1].max()) + 2
    nx = (c1[:, 0] - c0[:, 0] + 1)
    ny = (c1[:, 1] - c0[:, 1] + 1)
    count = nx * ny
    edge = owners(count)
    k = local_index(count)
    key = (c0[edge, 0] + k % nx[edge]) * rows + c0[edge, 1] + k // nx[edge]
    order = np.argsort(key, kind="stable")
    key, edge = key[order], edge[order]
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    end = np.r_[start[1:], len(key)]
    partners = np.repeat(end, end - start) - np.arange(len(key)) - 1  # later entries of the same cell
    done = np.r_[0, np.cumsum(partners)]
    t0 = 0
    while t0 < len(key):
        t1 = max(int(np.searchsorted(done, done[t0] + PAIR_BLOCK, side="right")) - 1, t0 + 1)
        m = partners[t0:t1]
        i = np.repeat(edge[t0:t1], m)
        j = edge[ranges(np.arange(t0, t1) + 1, m)]
        here = np.repeat(key[t0:t1], m)
        t0 = t1
        i, j = np.minimum(i, j), np.maximum(i, j)
        keep = (j - i >= 2) & ~((i == 0) & (j == n - 1))
        keep &= np.all((lo[i] <= hi[j] + pad) & (lo[j] <= hi[i] + pad), axis=1)
        i, j, here = i[keep], j[keep], here[keep]
        ref = np.minimum(np.maximum(lo[i], lo[j]), np.minimum(hi[i], hi[j]))
        rc = np.floor((ref - origin) / cell).astype(np.int64)
        first = rc[:, 0] * rows + rc[:, 1] == here
        if first.any():
            yield i[first], j[first]


def _self_intersects(p: np.ndarray) -> bool:
    """True when two non-adjacent edges of the closed polygon (n, 2) intersect or touch. Only the pairs of
    :func:`_candidate_pairs` are tested, block by block, so 10⁵ corners take well under a second."""
    a, b = p, np.roll(p, -1, axis=0)
    eps = 1e-12 * max(1.0, float(np.abs(p).max())) ** 2

    def orient(o, u, w):
        return (u[:, 0] - o[:, 0]) * (w[:, 1] - o[:, 1]) - (u[:, 1] - o[:, 1]) * (w[:, 0] - o[:, 0])

    def on_seg(o, u, w, d):
        return (np.abs(d) <= eps) & (np.minimum(o[:, 0], u[:, 0]) - 1e-12 <= w[:, 0]) & (
            w[:, 0] <= np.maximum(o[:, 0], u[:, 0]) + 1e-12) & (np.minimum(o[:, 1], u[:, 1]) - 1e-12 <= w[:, 1]) & (
            w[:, 1] <= np.maximum(o[:, 1], u[:, 1]) + 1e-12)

    for i, j in _candidate_pairs(a, b):
        d1 = orient(a[i], b[i], a[j])
        d2 = orient(a[i], b[i], b[j])
        d3 = orient(a[j], b[j], a[i])
        d4 = orient(a[j], b[j], b[i])
        proper = (d1 * d2 < 0) & (d3 * d4 < 0)
        # touching (a corner on a non-adjacent edge) also breaks simplicity
        touch = on_seg(a[i], b[i], a[j], d1) | on_seg(a[i], b[i], b[j], d2) | on_seg(a[j], b[j], a[i], d3) | \
            on_seg(a[j], b[j], b[i], d4)
        if (proper | touch).any():
            return True
    return False


def prism_solid(poly: np.ndarray, z0: float, height: float, symbol: str, part: int) -> Mesh:
    """A closed prism over the counter-clockwise polygon (n, 2) from z0 to z0 + height (caps may be concave)."""
    n = len(poly)
    bottom = np.c_[poly, np.full(n, z0)]
    top = np.c_[poly, np.full(n, z0 + height)]
    i = np.arange(n)
    sides = np.stack([i, (i + 1) % n, n + (i + 1) % n, n + i], axis=1).tolist()
    faces = sides + [list(range(n, 2 * n)), list(range(n - 1, -1, -1))]
    return solid(np.concatenate([bottom, top]), faces, symbol, part)


@register(EXTRUDE)
def extrude(model, params, ctx):
    """Append the extruded footprint as a closed prism with a new part id."""
    poly = footprint_polygon(params.footprint)
    prism = prism_solid(poly, params.elevation, params.height, params.symbol, next_part(model.mesh))
    e = poly[1] - poly[0]  # CGA: the scope's x axis runs along the lot's first edge
    prism.attrs["heading"][:] = np.degrees(np.arctan2(e[1], e[0]))
    return _append(model, prism)


# ---------------------------------------------------------------------------------------------- primitive in scope
PRIMITIVE = NodeSchema(
    "primitive", "mass", "Insert Primitive",
    "Replace the solid of each selected part by a primitive fitted into its scope (bounding box): CGA's "
    "insert of a built-in box or cylinder.",
    (
        input_param("building", "solids"),
        Param("shape", "enum", "cylinder", "Primitive to insert", choices=("box", "cylinder")),
        Param("segments", "int", 16, "Side faces of a cylinder", min=3, max=512),
        Param("symbol", "str", "", "Symbol of the primitive ('' keeps the predecessor's symbol)"),
    ),
)


@register(PRIMITIVE)
def primitive(model, params, ctx):
    """Replace each selected part's faces by a box or cylinder filling the part's bounding box."""
    mesh = model.mesh
    mask = select(mesh, params.input)
    part = mesh.attrs["part"]
    new = []
    for p in np.unique(part[mask]):  # loop over parts (a handful)
        faces = mask & (part == p)
        lo, hi = mesh.subset(faces).bounds()
        sym = params.symbol or mesh.symbols[int(mesh.symbol[np.flatnonzero(faces)[0]])]
        if params.shape == "box":
            new.append(box_solid(lo, hi, sym, int(p)))
        else:
            c = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
            # circumscribed so that the sides facing ±X and ±Y touch the scope (segments a multiple of 4)
            grow = 1.0 / np.cos(np.pi / params.segments) if params.segments % 4 == 0 else 1.0
            r = (float(hi[0] - lo[0]) / 2 * grow, float(hi[1] - lo[1]) / 2 * grow)
            if min(r) <= 0 or hi[2] <= lo[2]:
                raise NodeInputError("input", list(params.input), f"solids with a 3D scope (part {p} is flat)")
            new.append(cylinder_solid(c, r, float(hi[2] - lo[2]), params.segments, sym, int(p)))
    return replace(model, mask, merge(new) if new else None)


# ---------------------------------------------------------------------------------------------- delete
DELETE = NodeSchema(
    "delete", "mass", "Delete",
    "Remove the faces of the given symbols (Houdini's Delete SOP; e.g. the helper scope 'footprint').",
    (input_param("footprint", "faces"),),
)


@register(DELETE)
def delete(model, params, ctx):
    """Remove the selected faces (instances on removed slots go with them)."""
    return replace(model, select(model.mesh, params.input), None)
