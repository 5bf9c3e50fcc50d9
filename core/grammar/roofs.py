"""Roofs (thesis 2.2.2, 5.2.5): gable, hip and shed roofs on any simple top face (rectangles directly, other
polygons from their straight skeleton; collinear corners dropped), pyramids on any convex top face, overhangs
measured in the roof planes (CGA), and the thesis' roof made by extruding the top face with
an inset and collapsing edges (the "pointy roof").

A roof replaces the top face it stands on, so box and roof together stay one closed solid (same
``part``); an overhang adds the eaves' underside (facing down) so the surface stays closed.
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import owners
from ..mesh import Mesh, merge
from ..schema import NodeSchema, Param, register
from .common import (
    NodeInputError,
    corner_offsets,
    ensure_attrs,
    face_arrays,
    input_param,
    replace,
    select,
    with_mesh,
)
from .roof_polygons import (
    clean_corners,
    concave_polygon,
    gable_roof_polygon,
    hip_roof_convex,
    hip_roof_skeleton,
    insert_corners,
    pyramid_roofs,
    shed_roof,
)

TOP_COS = np.cos(np.radians(0.5))
"""A face is a top face when its normal is within 0.5° of +Z."""


def top_faces(mesh: Mesh, names, key: str = "input") -> np.ndarray:
    """(S,) int64 indices of the selected faces that face straight up."""
    mask = select(mesh, names, key)
    return np.flatnonzero(mask & (mesh.normals()[:, 2] >= TOP_COS))


def _corners(mesh: Mesh, faces: np.ndarray, n: int) -> np.ndarray:
    """(S, n, 3) float64 corner positions of faces that all have n corners."""
    corner, _ = corner_offsets(mesh, faces)
    return mesh.points[mesh.face_points[corner]].reshape(len(faces), n, 3)


def _build(points: np.ndarray, faces_per_roof: list[list[int]], nper: int, parts: np.ndarray,
           symbol: str, heading: np.ndarray | None = None) -> Mesh:
    """A Mesh of S roofs sharing one face layout: points (S, nper, 3), faces as local point indices; parts and
    heading (S,) the part id and scope heading (degrees) of each roof's base face."""
    s = len(points)
    sizes = np.array([len(f) for f in faces_per_roof], np.int64)
    local = np.array([i for f in faces_per_roof for i in f], np.int64)
    corners = (local[None, :] + (np.arange(s) * nper)[:, None]).reshape(-1)
    m = face_arrays(points.reshape(-1, 3), np.tile(sizes, s), corners, symbol,
                    np.repeat(parts, len(faces_per_roof)))
    m.attrs["heading"] = np.repeat(np.zeros(s) if heading is None else heading, len(faces_per_roof)).astype(np.float64)
    # coinciding points of one roof (collapsed edges, a hip ridge of length 0) become one point, so
    # repeated corners and collapsed faces disappear; points of different roofs are never merged
    owner = owners(np.full(s, nper))
    key = np.c_[owner, (points.reshape(-1, 3) + 0.0).view(np.int64)]  # exact coincidence (+0.0 folds -0.0)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    m.points = m.points[first]
    m.face_points = inverse.reshape(-1)[m.face_points]
    return m.drop_repeated_corners()


# ---------------------------------------------------------------------------------------------- roof
ROOF = NodeSchema(
    "roof", "mass", "Roof",
    "Put a gable, hip, shed or pyramid roof on the top faces of the input symbols (CGA's Roof "
    "operation). The pitch sets the slope unless a height is given; an overhang widens the eaves.",
    (
        input_param("building", "solids (their top faces)"),
        Param("kind", "enum", "gable", "Roof type", choices=("gable", "hip", "shed", "pyramid")),
        Param("pitch", "float", 30.0, "Slope angle of the roof planes", min=0.1, max=89.0, unit="deg"),
        Param("height", "float", 0.0, "Ridge height above the eaves (0: from the pitch)", min=0.0, max=1000.0,
              unit="m"),
        Param("overhang", "float", 0.0, "Horizontal overhang of the eaves beyond the walls", min=0.0, max=100.0,
              unit="m"),
        Param("ridge", "enum", "long", "Ridge (gable, hip) or high edge (shed) along the long or the short side",
              choices=("long", "short")),
        Param("flip", "bool", False, "Shed roof: the slope descends toward +X or +Y (the main axis across the "
              "high edge); flip makes it descend toward −X or −Y"),
        Param("edge", "int", -1, "Shed roof: the index of the top face's edge the plane rises from (CGA's "
              "roofShed index; collinear corners not counted); -1: by ridge and flip on rectangles, edge 0 otherwise",
              min=-1, max=100000),
        Param("symbol", "str", "roof", "Symbol of the roof's faces"),
        Param("keep_base", "bool", False, "Keep the top face under the roof (a ceiling) instead of removing it"),
    ),
)


def _require_quads(faces: np.ndarray, sizes: np.ndarray, key: str, value, expected: str) -> None:
    """Raise NodeInputError(``key``, ``value``, ``expected``) naming the first of ``faces`` (S,) int64 whose
    corner count in ``sizes`` (S,) int64 is not 4."""
    bad = np.flatnonzero(sizes != 4)
    if len(bad):
        raise NodeInputError(key, value, f"{expected} (face {int(faces[bad[0]])} has {int(sizes[bad[0]])} corners)")


@register(ROOF)
def roof(model, params, ctx):
    """Build one roof per top face, vectorized over faces (of one corner count for pyramids). Collinear corners
    are dropped first, so a rectangle with a redundant corner is a rectangle."""
    mesh = model.mesh
    faces = top_faces(mesh, params.input)
    if len(faces) == 0:
        return _noop(model, params)
    pts, offs, (extra_offs, extra) = clean_corners(mesh, faces)
    if params.kind == "hip":
        new = _hips(mesh, faces, pts, offs, params)
    elif params.kind == "shed":
        new = _sheds(mesh, faces, pts, offs, params)
    elif params.kind == "gable":
        new = _gables(mesh, faces, pts, offs, params)
    else:
        new = _pyramids(mesh, faces, pts, offs, params)
    # the dropped corners go back into the roof edges on the wall tops (no T-junction with the walls)
    nxt = np.arange(len(pts)) + 1
    nxt[offs[1:] - 1] = offs[:-1]
    new = insert_corners(new, pts, pts[nxt], extra_offs, extra)
    new.attrs["floor"][:] = -1
    remove = np.zeros(mesh.n_faces, bool)
    if not params.keep_base:
        remove[faces] = True
    return replace(model, remove, new)


def _noop(model, params):
    """The model unchanged, with the roof symbol registered (later nodes may name it)."""
    out = model.mesh.copy()
    out.symbol_id(params.symbol)
    return with_mesh(model, out)


def _rect_roofs(mesh: Mesh, faces: np.ndarray, c: np.ndarray, params) -> Mesh:
    """Gable, hip or shed roofs on the rectangles ``c`` (S, 4, 3) (counter-clockwise from above) of ``faces``."""
    e0 = c[:, 1] - c[:, 0]
    e1 = c[:, 2] - c[:, 1]
    l0 = np.linalg.norm(e0, axis=1)
    l1 = np.linalg.norm(e1, axis=1)
    ortho = np.abs(np.einsum("ij,ij->i", e0, e1)) <= 1e-6 * l0 * l1
    para = np.linalg.norm(c[:, 2] - c[:, 3] - e0, axis=1) <= 1e-6 * l0
    if not (ortho & para).all():
        f = int(faces[np.flatnonzero(~(ortho & para))[0]])
        raise NodeInputError("input", list(params.input), f"rectangular top faces (face {f} is not a rectangle)")
    # roll so that edge a→b runs along the ridge
    want_long = params.ridge == "long"
    roll = (l1 > l0) if want_long else (l1 < l0)
    idx = np.where(roll[:, None], [1, 2, 3, 0], [0, 1, 2, 3])
    if params.kind == "shed":
        # the high edge (a→b) goes on the low-coordinate side of the slope's main axis, so the roof
        # descends toward +X or +Y; flip turns it around
        c1 = np.take_along_axis(c, idx[:, :, None], axis=1)
        slope = c1[:, 2] - c1[:, 1]
        main = np.take_along_axis(slope, np.argmax(np.abs(slope), axis=1)[:, None], axis=1)[:, 0]
        turn = (main < 0) != bool(params.flip)
        idx = np.where(turn[:, None], (idx + 2) % 4, idx)
    c = np.take_along_axis(c, idx[:, :, None], axis=1)
    a, b, cc, d = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
    lu = np.linalg.norm(b - a, axis=1)
    lv = np.linalg.norm(cc - b, axis=1)
    u = (b - a) / lu[:, None]
    v = (cc - b) / lv[:, None]
    tan = np.tan(np.radians(params.pitch))
    up = np.array([0.0, 0.0, 1.0])
    kind = params.kind
    half = lv if kind == "shed" else 0.5 * lv  # the run of a plane from its eave to the ridge (or high edge)
    h = np.full(len(faces), params.height) if params.height > 0 else half * tan
    # the overhang runs in the roof plane (CGA): o·cos out from the wall, o·sin down; along the ridge
    # (gable ends, shed sides) it is horizontal
    theta = np.arctan2(h, half)
    o = params.overhang
    oc, os_ = (o * np.cos(theta))[:, None], (o * np.sin(theta))[:, None]
    hz = h[:, None] * up
    dz = os_ * up
    if kind == "hip":
        a2, b2 = a - oc * u - oc * v - dz, b + oc * u - oc * v - dz
        c2, d2 = cc + oc * u + oc * v - dz, d - oc * u + oc * v - dz
    elif kind == "gable":
        a2, b2 = a - o * u - oc * v - dz, b + o * u - oc * v - dz
        c2, d2 = cc + o * u + oc * v - dz, d - o * u + oc * v - dz
    else:  # shed: the high edge (a b) runs up the plane, the low one (c d) down it
        a2, b2 = a - o * u - oc * v, b + o * u - oc * v
        c2, d2 = cc + o * u + oc * v - dz, d - o * u + oc * v - dz
    base = [a2, b2, c2, d2]
    if kind == "gable":
        r0 = 0.5 * (a + d) - o * u + hz
        r1 = 0.5 * (b + cc) + o * u + hz
        pts = np.stack(base + [r0, r1], axis=1)
        layout = [[0, 1, 5, 4], [2, 3, 4, 5], [1, 2, 5], [3, 0, 4]]
    elif kind == "hip":
        inset = np.minimum(0.5 * lv, 0.5 * lu)[:, None] * u
        r0 = 0.5 * (a + d) + inset + hz
        r1 = 0.5 * (b + cc) - inset + hz
        point_ridge = (lu - lv) <= 1e-9 * lu  # square: the ridge is a point
        r1 = np.where(point_ridge[:, None], r0, r1)
        pts = np.stack(base + [r0, r1], axis=1)
        layout = [[0, 1, 5, 4], [2, 3, 4, 5], [1, 2, 5], [3, 0, 4]]
    else:
        pts = np.stack(base + [a2 + hz + dz, b2 + hz + dz], axis=1)
        layout = [[4, 5, 2, 3], [0, 1, 5, 4], [3, 0, 4], [1, 2, 5]]
    if o > 0:
        # eaves underside between the wall top (a b c d) and the eaves (a2 b2 c2 d2), facing down; on a shed
        # the sides are not planar quads (the eave drops along them): two triangles each
        k = pts.shape[1]
        pts = np.concatenate([pts, np.stack([a, b, cc, d], axis=1)], axis=1)
        if kind == "shed":
            layout = layout + [[k + 0, k + 1, 1, 0], [k + 1, k + 2, 2], [k + 1, 2, 1], [k + 2, k + 3, 3, 2],
                               [k + 3, k + 0, 0], [k + 3, 0, 3]]
        else:
            layout = layout + [[k + 0, k + 1, 1, 0], [k + 1, k + 2, 2, 1], [k + 2, k + 3, 3, 2],
                               [k + 3, k + 0, 0, 3]]
    return ensure_attrs(_build(pts, layout, pts.shape[1], mesh.attrs["part"][faces], params.symbol,
                               mesh.attrs["heading"][faces]))


def _rectangle_roofs(mesh: Mesh, faces: np.ndarray, pts: np.ndarray, offs: np.ndarray, params,
                     allowed: bool = True) -> tuple[np.ndarray, list[Mesh]]:
    """``(rect (F,) bool, [roof])``: which top faces are rectangles (none unless ``allowed``), and their roofs
    made at once (:func:`_rect_roofs`; an empty list when there are none)."""
    rect = np.zeros(len(faces), bool)
    quad = np.flatnonzero(np.diff(offs) == 4)

    def corners(f: np.ndarray) -> np.ndarray:  # (len(f), 4, 3) corners of four-cornered faces f
        return pts[(offs[f][:, None] + np.arange(4)[None, :]).reshape(-1)].reshape(-1, 4, 3)

    if len(quad) and allowed:
        rect[quad] = _rectangles(corners(quad))
    r = np.flatnonzero(rect)
    return rect, ([_rect_roofs(mesh, faces[r], corners(r), params)] if len(r) else [])


def _rectangles(c: np.ndarray) -> np.ndarray:
    """(S,) bool: which quadrilaterals ``c`` (S, 4, 3) are rectangles."""
    e0 = c[:, 1] - c[:, 0]
    e1 = c[:, 2] - c[:, 1]
    l0 = np.linalg.norm(e0, axis=1)
    l1 = np.linalg.norm(e1, axis=1)
    ortho = np.abs(np.einsum("ij,ij->i", e0, e1)) <= 1e-6 * l0 * l1
    return ortho & (np.linalg.norm(c[:, 2] - c[:, 3] - e0, axis=1) <= 1e-6 * l0)


def _sheds(mesh: Mesh, faces: np.ndarray, pts: np.ndarray, offs: np.ndarray, params) -> Mesh:
    """Shed roofs: rectangles by ridge and flip (vectorized, :func:`_rect_roofs`) unless an ``edge`` is given, other
    top faces from their edge ``edge`` (0 by default; :func:`core.grammar.roof_polygons.shed_roof`, a loop over
    those faces)."""
    rect, out = _rectangle_roofs(mesh, faces, pts, offs, params, params.edge < 0)
    part, heading = mesh.attrs["part"][faces], mesh.attrs["heading"][faces]
    for k in np.flatnonzero(~rect):  # the top faces that are not rectangles (a few lots)
        c = pts[offs[k]:offs[k + 1]]
        edge = max(params.edge, 0)
        if edge >= len(c):
            raise NodeInputError("edge", params.edge, f"an edge index below {len(c)} (face {int(faces[k])} has "
                                 f"{len(c)} edges)")
        try:
            p, layout = shed_roof(c, edge, params.pitch, params.height, params.overhang)
        except ValueError as exc:
            raise NodeInputError("edge", params.edge, f"an edge whose line has the whole top face on its inner "
                                 f"side (face {int(faces[k])}: {exc})") from None
        m = face_arrays(p, [len(f) for f in layout], np.concatenate(layout), params.symbol, int(part[k]))
        m.attrs["heading"][:] = heading[k]
        out.append(m.weld(1e-9 * max(1.0, float(np.abs(p).max()))))
    return ensure_attrs(merge(out) if len(out) > 1 else out[0])


def _hips(mesh: Mesh, faces: np.ndarray, pts: np.ndarray, offs: np.ndarray, params) -> Mesh:
    """Hip roofs: rectangles vectorized (:func:`_rect_roofs`), other convex top faces by the lower envelope of
    their edge planes (:func:`core.grammar.roof_polygons.hip_roof_convex`, a loop over those faces)."""
    rect, out = _rectangle_roofs(mesh, faces, pts, offs, params)
    part, heading = mesh.attrs["part"][faces], mesh.attrs["heading"][faces]
    for k in np.flatnonzero(~rect):  # the top faces that are not rectangles (a few lots)
        c = pts[offs[k]:offs[k + 1]]
        if concave_polygon(c):
            try:
                p, layout = hip_roof_skeleton(c, params.pitch, params.height, params.overhang)
            except ValueError as exc:
                raise NodeInputError("input", list(params.input), f"top faces whose straight skeleton resolves "
                                     f"for a hip roof (face {int(faces[k])}: {exc})") from None
        else:
            p, layout = hip_roof_convex(c, params.pitch, params.height, params.overhang)
        m = face_arrays(p, [len(f) for f in layout], np.concatenate(layout), params.symbol, int(part[k]))
        m.attrs["heading"][:] = heading[k]
        out.append(m.weld(1e-9 * max(1.0, float(np.abs(p).max()))))
    return ensure_attrs(merge(out) if len(out) > 1 else out[0])


def _gables(mesh: Mesh, faces: np.ndarray, pts: np.ndarray, offs: np.ndarray, params) -> Mesh:
    """Gable roofs: rectangles vectorized (:func:`_rect_roofs`), other top faces from their straight skeleton with
    gable ends on the short edges (:func:`core.grammar.roof_polygons.gable_roof_polygon`, a loop over those faces)."""
    rect, out = _rectangle_roofs(mesh, faces, pts, offs, params)
    part, heading = mesh.attrs["part"][faces], mesh.attrs["heading"][faces]
    for k in np.flatnonzero(~rect):  # the top faces that are not rectangles (a few lots)
        c = pts[offs[k]:offs[k + 1]]
        try:
            p, layout = gable_roof_polygon(c, params.pitch, params.height, params.overhang)
        except ValueError as exc:
            raise NodeInputError("input", list(params.input), f"top faces with a ridge for a gable roof (face "
                                 f"{int(faces[k])}: {exc})") from None
        m = face_arrays(p, [len(f) for f in layout], np.concatenate(layout), params.symbol, int(part[k]))
        m.attrs["heading"][:] = heading[k]
        out.append(m.weld(1e-9 * max(1.0, float(np.abs(p).max()))).compact())
    return ensure_attrs(merge(out) if len(out) > 1 else out[0])


def _pyramids(mesh: Mesh, faces: np.ndarray, pts: np.ndarray, offs: np.ndarray, params) -> Mesh:
    """Pyramid roofs on convex top faces of any corner count (corners ``pts`` (C, 3), CSR ``offs`` (S + 1,)),
    apex above the corners' mean (:func:`core.grammar.roof_polygons.pyramid_roofs`)."""
    out = []
    sizes = np.diff(offs)
    for n in np.unique(sizes):  # loop over distinct corner counts
        sel = np.flatnonzero(sizes == n)
        c = pts[(offs[sel][:, None] + np.arange(int(n))[None, :]).reshape(-1)].reshape(len(sel), int(n), 3)
        # every plane rises from its edge to the apex: the corners' mean must lie inside, left of every edge
        e = np.roll(c, -1, axis=1) - c
        w = c.mean(axis=1)[:, None, :] - c
        side = e[..., 0] * w[..., 1] - e[..., 1] * w[..., 0]
        bad = np.flatnonzero((side <= 1e-12 * np.maximum(1.0, (e[..., :2] ** 2).sum(axis=2))).any(axis=1))
        if len(bad):
            raise NodeInputError("input", list(params.input), f"top faces that see the corners' mean from every edge "
                                 f"for a pyramid roof (face {int(faces[sel[bad[0]]])} does not: it is concave; a hip "
                                 "roof fits any simple polygon)")
        p, layout = pyramid_roofs(c, params.pitch, params.height, params.overhang)
        out.append(_build(p, layout, p.shape[1], mesh.attrs["part"][faces[sel]], params.symbol,
                          mesh.attrs["heading"][faces[sel]]))
    return ensure_attrs(merge(out) if len(out) > 1 else out[0])


# ---------------------------------------------------------------------------------------------- extrude + collapse
ROOF_EXTRUDE = NodeSchema(
    "roof_extrude", "mass", "Roof by Extrude and Collapse",
    "The thesis' roof (5.2.5): extrude each top face upward with an inset (Houdini's Poly Extrude), then "
    "collapse edges of the new top into points (Edge Collapse): the two short edges give the 'pointy roof', "
    "all of them a pyramid, none a truncated roof.",
    (
        input_param("building", "solids (their top faces)"),
        Param("height", "float", 1.2, "Extrusion height", min=0.001, max=1000.0, unit="m"),
        Param("inset", "float", 0.3, "Inset of the extruded top face", min=0.0, max=1000.0, unit="m"),
        Param("collapse", "enum", "short", "Edges of the extruded top collapsed into their midpoints "
              "(short/long: the two short or long edges of a four-sided top; all: to the centre; none)",
              choices=("short", "long", "all", "none")),
        Param("symbol", "str", "roof", "Symbol of the roof's faces"),
    ),
)


@register(ROOF_EXTRUDE)
def roof_extrude(model, params, ctx):
    """Extrude with inset and collapse edges, vectorized over the top faces of each corner count."""
    mesh = model.mesh
    faces = top_faces(mesh, params.input)
    if len(faces) == 0:
        return _noop(model, params)
    sizes = mesh.face_sizes()[faces]
    if params.collapse in ("short", "long"):
        _require_quads(faces, sizes, "collapse", params.collapse, "'all' or 'none' for top faces that are not "
                       "four-sided")
    normals = mesh.normals()[faces]
    out = []
    for n in np.unique(sizes):  # loop over distinct corner counts
        sel = faces[sizes == n]
        out.append(_extrude_collapse(mesh, sel, int(n), normals[sizes == n], params))
    new = merge(out) if len(out) > 1 else out[0]
    new.attrs["floor"][:] = -1
    remove = np.zeros(mesh.n_faces, bool)
    remove[faces] = True
    return replace(model, remove, new)


def _extrude_collapse(mesh: Mesh, faces: np.ndarray, n: int, normals: np.ndarray, params) -> Mesh:
    p = _corners(mesh, faces, n)  # (S, n, 3)
    prev = np.roll(p, 1, axis=1)
    nxt = np.roll(p, -1, axis=1)
    d_in = p - prev
    d_out = nxt - p
    d_in /= np.linalg.norm(d_in, axis=2, keepdims=True)
    d_out /= np.linalg.norm(d_out, axis=2, keepdims=True)
    nrm = normals[:, None, :]
    n_in = np.cross(nrm, d_in)  # inward normals of the incoming and outgoing edges
    n_out = np.cross(nrm, d_out)
    miter = (n_in + n_out) / (1.0 + np.einsum("sij,sij->si", n_in, n_out))[..., None]
    q = p + params.inset * miter
    # the inset must keep every edge pointing the same way
    q_edge = np.roll(q, -1, axis=1) - q
    p_edge = nxt - p
    if (np.einsum("sij,sij->si", q_edge, p_edge) <= 1e-12).any():
        raise NodeInputError("inset", params.inset, "an inset smaller than half the top face's width")
    q = q + params.height * np.array([0.0, 0.0, 1.0])
    top = np.arange(n, 2 * n)
    if params.collapse in ("short", "long"):
        l02 = np.linalg.norm(q[:, 1] - q[:, 0], axis=1) + np.linalg.norm(q[:, 3] - q[:, 2], axis=1)
        l13 = np.linalg.norm(q[:, 2] - q[:, 1], axis=1) + np.linalg.norm(q[:, 0] - q[:, 3], axis=1)
        pair02 = (l02 <= l13) if params.collapse == "short" else (l02 > l13)
        m01, m23 = 0.5 * (q[:, 0] + q[:, 1]), 0.5 * (q[:, 2] + q[:, 3])
        m12, m30 = 0.5 * (q[:, 1] + q[:, 2]), 0.5 * (q[:, 3] + q[:, 0])
        sel = pair02[:, None]
        q = np.stack([np.where(sel, m01, m30), np.where(sel, m01, m12), np.where(sel, m23, m12),
                      np.where(sel, m23, m30)], axis=1)
    elif params.collapse == "all":
        q = np.repeat(q.mean(axis=1, keepdims=True), n, axis=1)
    pts = np.concatenate([p, q], axis=1)
    layout = [[i, (i + 1) % n, n + (i + 1) % n, n + i] for i in range(n)]
    if params.collapse == "none":
        layout.append(list(top))
    return ensure_attrs(_build(pts, layout, 2 * n, mesh.attrs["part"][faces], params.symbol,
                                   mesh.attrs["heading"][faces]))
