"""CGA's ``extrude(h)`` of selected faces along their normals and ``taper(h)`` (a face drawn up to an apex).

Each selected face is extruded on its own (CGA works shape by shape). With ``mode = "grow"`` the face's solid
grows: the face is replaced by the prism's side quads and moved copy (or the taper's triangles), so the solid
stays closed and gains ``area × distance`` (``area × height / 3`` for a taper); a negative value carves a
pocket instead. With ``mode = "solid"`` (and always for faces that belong to no solid) every face becomes a
closed solid of its own: its base (the face reversed), the sides and the top; a face of a solid then stays
where it is, so that solid stays closed too (the new one stands on it), a face of no solid is replaced.
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import local_index, owners
from ..schema import NodeSchema, Param, register
from .common import NodeInputError, corner_offsets, face_arrays, input_param, next_part, replace, select

_MODE = Param("mode", "enum", "grow", "'grow': the face's solid grows (the face is replaced, the solid stays closed); "
              "'solid': every face becomes a closed solid of its own (faces of no solid always do)",
              choices=("grow", "solid"))
_SYMBOL = Param("symbol", "str", "", "Symbol of the new faces ('' keeps the face's symbol)")

EXTRUDE_FACES = NodeSchema(
    "extrude_faces", "mass", "Extrude Faces",
    "Extrude each selected face along its normal (CGA extrude(h) of a face): side quads on its edges and the "
    "face moved by the distance; negative distances go inward.",
    (input_param("top", "faces"),
     Param("distance", "float", 1.0, "Distance along the face normal (negative: inward)", min=-1e4, max=1e4,
           unit="m"),
     _MODE, _SYMBOL),
)

TAPER = NodeSchema(
    "taper", "mass", "Taper",
    "Draw each selected face up to an apex at the given height above its area centroid, along its normal (CGA "
    "taper(h)): one triangle per edge. Faces must be star-shaped about their centroid.",
    (input_param("top", "faces"),
     Param("height", "float", 1.0, "Height of the apex along the face normal (negative: inward)", min=-1e4,
           max=1e4, unit="m"),
     _MODE, _SYMBOL),
)


def _rings(mesh, faces: np.ndarray):
    """Corners of the selected faces: ``(points (C, 3), offsets (S + 1,), owner (C,), next (C,))`` with ``next``
    the index (into the C corners) of the following corner of the same face."""
    corner, offs = corner_offsets(mesh, faces)
    pts = mesh.points[mesh.face_points[corner]]
    sizes = np.diff(offs)
    owner = owners(sizes)
    k = local_index(sizes)
    idx = np.arange(len(corner), dtype=np.int64)
    nxt = np.where(k == sizes[owner] - 1, offs[:-1][owner], idx + 1)
    return pts, offs, owner, nxt


def _result(model, faces: np.ndarray, points, sizes, corners, face_owner, mode: str, symbol: str, flip_solids):
    """Replace ``faces`` by the new faces (CSR ``sizes``/``corners`` over ``points``; ``face_owner`` the selected
    face each new face comes from). Faces of solid mode (or of no solid) get a part of their own and are flipped
    where ``flip_solids`` (S,) bool says so."""
    mesh = model.mesh
    part = mesh.attrs["part"][faces]
    own = (part < 0) | (mode == "solid")
    new_part = np.where(own, next_part(mesh) + np.cumsum(own) - 1, part)
    sym = symbol or None
    out = face_arrays(points, sizes, corners, "", new_part[face_owner])
    names = [mesh.symbols[int(s)] for s in mesh.symbol[faces]]
    ids = np.array([out.symbol_id(sym or n) for n in names], np.int32)
    out.symbol = ids[face_owner]
    out.attrs["heading"] = mesh.attrs["heading"][faces][face_owner].astype(np.float64)
    flip = (own & flip_solids)[face_owner]
    if flip.any():
        out = out.flipped(flip)
    gone = faces[(part < 0) | (mode == "grow")]  # a solid the new one stands on keeps its face (stays closed)
    return replace(model, np.isin(np.arange(mesh.n_faces), gone), out)


def _base(own: np.ndarray, offs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reversed base rings (indices into the corners of ``offs``) of the faces where ``own`` (S,) is true:
    ``(sizes, corners, face owner)``."""
    sel = np.flatnonzero(own)
    sizes = np.diff(offs)[sel]
    o = owners(sizes)
    rev = offs[sel][o] + (sizes[o] - 1 - local_index(sizes))
    return sizes, rev.astype(np.int64), sel


def _own(model, faces: np.ndarray, mode: str) -> np.ndarray:
    return (model.mesh.attrs["part"][faces] < 0) | (mode == "solid")


@register(EXTRUDE_FACES)
def extrude_faces(model, params, ctx):
    """Prism of every selected face (vectorized over the faces' corners as CSR arrays)."""
    mesh = model.mesh
    faces = np.flatnonzero(select(mesh, params.input))
    if len(faces) == 0:
        return model
    if params.distance == 0:
        raise NodeInputError("distance", params.distance, "a distance other than 0")
    pts, offs, owner, nxt = _rings(mesh, faces)
    c = len(pts)
    top = pts + params.distance * mesh.normals()[faces][owner]
    points = np.concatenate([pts, top])
    idx = np.arange(c, dtype=np.int64)
    side = np.stack([idx, nxt, c + nxt, c + idx], axis=1).reshape(-1)
    own = _own(model, faces, params.mode)
    bsizes, bcorners, bowner = _base(own, offs)
    s = len(faces)
    sizes = np.concatenate([np.diff(offs), np.full(c, 4, np.int64), bsizes])
    corners = np.concatenate([c + idx, side, bcorners])
    face_owner = np.concatenate([np.arange(s), owner, bowner])
    return _result(model, faces, points, sizes, corners, face_owner, params.mode, params.symbol,
                   np.full(s, params.distance < 0))


@register(TAPER)
def taper(model, params, ctx):
    """Pyramid of every selected face up to its apex (vectorized); refuses faces not star-shaped about their
    centroid (a triangle would cross another)."""
    mesh = model.mesh
    faces = np.flatnonzero(select(mesh, params.input))
    if len(faces) == 0:
        return model
    if params.height == 0:
        raise NodeInputError("height", params.height, "a height other than 0")
    pts, offs, owner, nxt = _rings(mesh, faces)
    c = len(pts)
    normal = mesh.normals()[faces]
    centre = mesh.centroids()[faces]
    turn = np.einsum("ij,ij->i", np.cross(pts[nxt] - pts, centre[owner] - pts), normal[owner])
    edge = np.linalg.norm(pts[nxt] - pts, axis=1)
    bad = turn <= 1e-9 * np.maximum(edge, 1e-300) ** 2
    if bad.any():
        f = int(faces[owner[np.flatnonzero(bad)[0]]])
        raise NodeInputError("input", list(params.input), f"faces star-shaped about their centroid (face {f} is "
                             "not: its taper would cross itself)")
    apex = centre + params.height * normal
    s = len(faces)
    points = np.concatenate([pts, apex])
    idx = np.arange(c, dtype=np.int64)
    tri = np.stack([idx, nxt, c + owner], axis=1).reshape(-1)
    own = _own(model, faces, params.mode)
    bsizes, bcorners, bowner = _base(own, offs)
    sizes = np.concatenate([np.full(c, 3, np.int64), bsizes])
    corners = np.concatenate([tri, bcorners])
    face_owner = np.concatenate([owner, bowner])
    return _result(model, faces, points, sizes, corners, face_owner, params.mode, params.symbol,
                   np.full(s, params.height < 0))
