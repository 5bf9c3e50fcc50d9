"""Offset (CGA ``offset(d)``): each selected face shrunk (or grown) in its own plane, with the border between.

A face of n corners moved by ``distance`` (negative: inward) gives its inside (the moved polygon) and a border
of n quads between the two outlines, so inside and border tile the face exactly (a positive distance grows the
face, which is then all inside). Every edge line moves by the
distance, so an inset deeper than a face's narrowest part (an edge would turn around) is refused with the face.
Vectorized over the faces of one corner count (a loop over the few distinct counts).
"""

from __future__ import annotations

import numpy as np

from ..mesh import Mesh, merge
from ..schema import NodeSchema, Param, register
from .common import NodeInputError, corner_offsets, ensure_attrs, input_param, replace, select, with_mesh

OFFSET = NodeSchema(
    "offset", "facade", "Offset",
    "Move the outline of each selected face in its plane (CGA offset): a negative distance insets it. The "
    "inside and the border between the outlines get symbols of their own (CGA's inside and border selectors).",
    (
        input_param("wall", "faces"),
        Param("distance", "float", -0.2, "How far the edges move in the face's plane (negative: inward)",
              min=-1000.0, max=1000.0, unit="m"),
        Param("inside", "str", "", "Symbol of the moved face ('' keeps the predecessor's symbol)"),
        Param("border", "str", "", "Symbol of the border quads ('' keeps the predecessor's; 'NIL' leaves them "
              "out, as CGA's offset(d, inside))"),
    ),
)


def offset_polygons(c: np.ndarray, normal: np.ndarray, distance: float) -> np.ndarray:
    """The corners (S, n, 3) of the polygons ``c`` (S, n, 3) (counter-clockwise around ``normal`` (S, 3)) with every
    edge moved ``distance`` outward in the face's plane (negative: inward)."""
    e = np.roll(c, -1, axis=1) - c
    e /= np.linalg.norm(e, axis=2, keepdims=True)
    out = np.cross(e, normal[:, None, :])  # outward in the plane
    o_in = np.roll(out, 1, axis=1)
    # the corner moves along the miter so both its edges move by the distance
    miter = (o_in + out) / (1.0 + np.einsum("sij,sij->si", o_in, out))[..., None]
    return c + distance * miter


@register(OFFSET)
def offset(model, params, ctx):
    """Offset every selected face; the face is replaced by its inside and its border."""
    mesh = model.mesh
    faces = np.flatnonzero(select(mesh, params.input))
    names = [params.inside, params.border]
    if len(faces) == 0 or params.distance == 0:
        out = mesh.copy()
        for n in names:
            if n and n != "NIL":
                out.symbol_id(n)
        return with_mesh(model, out)
    sizes = mesh.face_sizes()[faces]
    normals = mesh.normals()[faces]
    pieces = []
    for n in np.unique(sizes):  # loop over distinct corner counts
        sel = faces[sizes == n]
        k = int(n)
        corner, _ = corner_offsets(mesh, sel)
        c = mesh.points[mesh.face_points[corner]].reshape(len(sel), k, 3)
        q = offset_polygons(c, normals[sizes == n], params.distance)
        flipped = np.einsum("sij,sij->si", np.roll(q, -1, axis=1) - q, np.roll(c, -1, axis=1) - c) <= 1e-12
        if flipped.any():
            f = int(sel[np.flatnonzero(flipped.any(axis=1))[0]])
            raise NodeInputError("distance", params.distance, f"an offset smaller than half the face's narrowest part "
                                 f"(face {f} would turn inside out)")
        outer, inner = (c, q) if params.distance < 0 else (q, c)
        pts = np.concatenate([outer, inner], axis=1).reshape(-1, 3)
        base = (np.arange(len(sel)) * 2 * k)[:, None]
        i = np.arange(k)
        inside = (base + k + i[None, :]) if params.distance < 0 else (base + i[None, :])
        ring = np.stack([i, (i + 1) % k, k + (i + 1) % k, k + i], axis=1)  # outer edge, then the inner one back
        border = (base[:, :, None] + ring[None]).reshape(-1, 4)
        keep_border = params.border != "NIL" and params.distance < 0  # a grown face covers its border
        fsizes = [np.full(len(sel), k)] + ([np.full(len(border), 4)] if keep_border else [])
        fpts = [inside.reshape(-1)] + ([border.reshape(-1)] if keep_border else [])
        src = np.concatenate([np.arange(len(sel))] + ([np.repeat(np.arange(len(sel)), k)] if keep_border else []))
        kind = np.concatenate([np.zeros(len(sel), np.int64)] + ([np.ones(len(border), np.int64)] if keep_border
                                                                  else []))
        offs = np.zeros(len(src) + 1, np.int64)
        np.cumsum(np.concatenate(fsizes), out=offs[1:])
        m = Mesh(pts, offs, np.concatenate(fpts), mesh.symbol[sel][src].copy(), list(mesh.symbols),
                 mesh.facade[sel][src].copy(), {key: v[sel][src].copy() for key, v in mesh.attrs.items()})
        ensure_attrs(m)
        for which, name in enumerate(names):
            if name and name != "NIL":
                m.symbol[kind == which] = m.symbol_id(name)
        pieces.append(m)
    new = merge(pieces) if len(pieces) > 1 else pieces[0]
    remove = np.zeros(mesh.n_faces, bool)
    remove[faces] = True
    return replace(model, remove, new)
