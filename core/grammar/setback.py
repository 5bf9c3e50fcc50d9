"""Setback (CGA ``setback(d){ front: A | remainder: B }``): the band of a face within a distance of some of its
edges, and the rest.

An edge is labelled like a component (:func:`core.grammar.component.orientation_labels`) by its outward normal in
the face's plane, in the shape's scope frame: a lot's edges are front, back, left or right, a wall's top, bottom,
left or right. Each selected edge's line moved inward by the distance cuts the face; the parts outside the moved
lines are the setback, the part inside all of them the remainder, so both tile the face (a corner between two
chosen edges goes to the earlier one). A concave face is set back by the polygon offset of its chosen edges
(:mod:`core.grammar.setback_offset`: bands between each edge and its moved copy, corners shared along their
bisectors). A loop over the selected faces and edges: setbacks work on a few lots.
"""

from __future__ import annotations

import numpy as np

from ..mesh import Mesh
from ..schema import NodeSchema, Param, register
from .common import NodeInputError, corner_offsets, face_arrays, input_param, replace, select, with_mesh
from .component import LABELS, orientation_labels
from .roof_polygons import clip_halfplane
from .setback_offset import offset_setback, skeleton_setback
from .split import convex_pieces

SETBACK = NodeSchema(
    "setback", "facade", "Setback",
    "Cut the band within a distance of the selected edges off each face (CGA setback): edges named like "
    "components (front/back/left/right of a lot, top/bottom of a wall, or all) in the shape's scope frame.",
    (
        input_param("lot", "faces"),
        Param("distance", "float", 3.0, "Depth of the band along the selected edges", min=0.0, max=1e6, unit="m"),
        Param("edges", "strs", ("front",), "Edges to set back: front, back, left, right, top, bottom or all"),
        Param("symbol", "str", "setback", "Symbol of the band ('NIL' leaves it out)"),
        Param("remainder", "str", "", "Symbol of the rest ('' keeps the predecessor's symbol)"),
    ),
)


@register(SETBACK)
def setback(model, params, ctx):
    """Replace each selected face by its setback band and its remainder."""
    bad = [e for e in params.edges if e not in LABELS + ("all",)]
    if bad:
        raise NodeInputError("edges", list(params.edges), f"edge labels among {', '.join(LABELS + ('all',))}")
    mesh = model.mesh
    faces = np.flatnonzero(select(mesh, params.input))
    if len(faces) == 0 or params.distance <= 0:
        out = mesh.copy()
        for n in (params.symbol, params.remainder):
            if n and n != "NIL":
                out.symbol_id(n)
        return with_mesh(model, out)
    x, y, nrm = mesh.frames()
    corner, offs = corner_offsets(mesh, faces)
    pts = mesh.points[mesh.face_points[corner]]
    # the edges of each face, labelled by their outward in-plane normal in the shape's frame
    face_of = np.repeat(np.arange(len(faces)), np.diff(offs))
    nxt = np.arange(len(pts)) + 1
    nxt[offs[1:] - 1] = offs[:-1]
    e = pts[nxt] - pts
    out_n = np.cross(e, nrm[faces][face_of])
    out_n /= np.maximum(np.linalg.norm(out_n, axis=1, keepdims=True), 1e-300)
    label = orientation_labels(out_n, mesh.attrs["heading"][faces][face_of])
    chosen = np.isin(np.array(LABELS)[label], list(params.edges)) | ("all" in params.edges)
    work, origin = convex_pieces(mesh, faces)
    bent = np.bincount(origin, minlength=len(faces)) > 1  # concave faces: cut into several convex pieces
    polys, kinds, src = [], [], []
    for k in np.flatnonzero(bent):  # concave faces: the polygon offset of their chosen edges
        f = int(faces[k])
        fx, fy = x[f], y[f]
        ring = pts[offs[k]:offs[k + 1]]
        flat, pick = np.c_[ring @ fx, ring @ fy], chosen[offs[k]:offs[k + 1]]
        try:
            got, kind = offset_setback(flat, pick, params.distance)
        except ValueError as exc:
            try:  # every edge chosen: past the offset's events, the face's straight skeleton
                if not pick.all():
                    raise
                got, kind = skeleton_setback(flat, params.distance)
            except ValueError:
                raise NodeInputError("distance", params.distance, f"a setback the concave face {f} allows ({exc}"
                                     f"{'' if pick.all() else '; with every edge chosen its straight skeleton would'}"
                                     ")") from None
        depth = float(ring[0] @ nrm[f])
        polys += [q[:, 0:1] * fx + q[:, 1:2] * fy + depth * nrm[f] for q in got]
        kinds += kind
        src += [f] * len(got)
    for w in np.flatnonzero(~bent[origin]):  # the convex selected faces (a few lots)
        k = int(origin[w])
        f = int(faces[k])
        fx, fy = x[f], y[f]
        ring = work.points[work.face_points[work.face_offsets[w]:work.face_offsets[w + 1]]]
        cur = np.c_[ring @ fx, ring @ fy]
        depth = float(ring[0] @ nrm[f])
        for i in np.flatnonzero(chosen[offs[k]:offs[k + 1]]):  # the face's selected edges
            a = pts[offs[k] + i]
            m2 = -np.array([out_n[offs[k] + i] @ fx, out_n[offs[k] + i] @ fy])  # inward, in the face's frame
            c = float(m2 @ [a @ fx, a @ fy]) + params.distance
            band = clip_halfplane(cur, m2, c)  # m·p <= c: within the distance of the edge
            cur = clip_halfplane(cur, -m2, -c)
            if len(band) >= 3 and _area(band) > 1e-12:
                polys.append(band)
                kinds.append(0)
                src.append(f)
            if len(cur) < 3:
                break
        if len(cur) >= 3 and _area(cur) > 1e-12:
            polys.append(cur)
            kinds.append(1)
            src.append(f)
        for j in range(len(polys)):
            if polys[j].shape[1] == 2:
                polys[j] = polys[j][:, 0:1] * fx + polys[j][:, 1:2] * fy + depth * nrm[f]
    sizes = np.array([len(p) for p in polys], np.int64)
    src = np.array(src, np.int64)
    kinds = np.array(kinds, np.int64)
    new = face_arrays(np.concatenate(polys) if polys else np.zeros((0, 3)), sizes, np.arange(int(sizes.sum())),
                      "", mesh.attrs["part"][src] if len(src) else -1)
    new = _with_sources(new, mesh, src)
    for which, name in ((0, params.symbol), (1, params.remainder)):
        if name and name != "NIL":
            new.symbol[kinds == which] = new.symbol_id(name)
    if params.symbol == "NIL":
        new = new.subset(kinds != 0)
    remove = np.zeros(mesh.n_faces, bool)
    remove[faces] = True
    return replace(model, remove, new)


def _area(poly: np.ndarray) -> float:
    """Signed area of a 2-D polygon (m, 2)."""
    q = np.roll(poly, -1, axis=0)
    return 0.5 * float(np.sum(poly[:, 0] * q[:, 1] - q[:, 0] * poly[:, 1]))


def _with_sources(new: Mesh, mesh: Mesh, src: np.ndarray) -> Mesh:
    """``new`` with the symbol table, symbols, facade ids and attributes of its source faces ``src`` (Q,) int64."""
    return Mesh(new.points, new.face_offsets, new.face_points, mesh.symbol[src].copy(), list(mesh.symbols),
                mesh.facade[src].copy(), {k: v[src].copy() for k, v in mesh.attrs.items()})
