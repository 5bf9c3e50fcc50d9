"""CGA's ``comp(e)`` on roofs: the edges of the selected faces as eaves, ridges, hips, valleys and rakes.

Each classified edge becomes a strip face (a placement scope for gutters, ridge tiles, flashing: ``insert``
fills it) of the given width, centred on the edge, lying across the mean of its faces' normals and facing that
way. Strips belong to no solid (part −1) and get a facade id each. An edge between two selected faces is a ridge
(horizontal, convex), a hip (sloped, convex) or a valley (concave); an edge of one selected face is an eave
(horizontal, the face above it), a ridge (horizontal, the face below it: a shed's high edge) or a rake (sloped:
a gable's or shed's side). Only faces that face upward are planes: a gable end (vertical) or the eaves' underside
(facing down) among the selected faces is left out, so its edge with a plane is that plane's rake or eave. Edges
between faces of one plane (split pieces) are no component.
"""

from __future__ import annotations

import numpy as np

from ..schema import NodeSchema, Param, register
from .common import face_arrays, input_param, next_facade, replace, select, with_mesh

CLASSES = ("eave", "ridge", "hip", "valley", "rake")

COMPONENT_EDGES = NodeSchema(
    "component_edges", "component", "Component Split of Edges",
    "Make a strip face on each edge of the selected faces by its kind (CGA comp(e)): eaves, ridges, hips, valleys "
    "and rakes, e.g. for gutters and ridge tiles. The faces themselves stay.",
    (
        input_param("roof", "faces (roof planes)"),
        Param("eave", "str", "", "Symbol of the eave strips (horizontal lower edges; '' makes none)"),
        Param("ridge", "str", "", "Symbol of the ridge strips (horizontal convex or upper edges)"),
        Param("hip", "str", "", "Symbol of the hip strips (sloped convex edges between two faces)"),
        Param("valley", "str", "", "Symbol of the valley strips (concave edges between two faces)"),
        Param("rake", "str", "", "Symbol of the rake strips (sloped edges of one face: gable and shed sides)"),
        Param("width", "float", 0.2, "Width of the strips across the edge", min=0.001, max=100.0, unit="m"),
    ),
)

_FLAT = 1e-6  # normals closer than this (1 - cos) are one plane
_LEVEL = 1e-6  # an edge whose direction rises less than this (sine) is horizontal


def edge_classes(mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The component edges of the faces ``faces`` (S,) int64 of ``mesh``.

    Returns ``(start (E, 3), end (E, 3), normal (E, 3), kind (E,) int64)`` float64 but ``kind``: an index into
    :data:`CLASSES`; ``normal`` the unit mean of the edge's face normals."""
    sub = mesh.subset(np.isin(np.arange(mesh.n_faces), faces)).weld(1e-9 * max(1.0, float(np.abs(mesh.points).max())))
    a = sub.face_points
    b = sub.face_points[sub.next_corner()]
    face = sub.corner_face()
    nrm = sub.normals()
    key = np.sort(np.stack([a, b], axis=1), axis=1)
    uniq, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    order = np.argsort(inv, kind="stable")
    first = order[np.searchsorted(inv[order], np.arange(len(uniq)))]  # one corner of each undirected edge
    second = np.full(len(uniq), -1, np.int64)
    two = count[inv[order]] == 2
    second_corner = order[two][1::2]
    second[inv[second_corner]] = second_corner
    keep = count <= 2
    c1, c2 = first[keep], second[keep]
    p, q = sub.points[a[c1]], sub.points[b[c1]]
    n1 = nrm[face[c1]]
    pair = c2 >= 0
    n2 = np.where(pair[:, None], nrm[face[np.maximum(c2, 0)]], n1)
    mean = n1 + n2
    mean /= np.linalg.norm(mean, axis=1, keepdims=True)
    d = q - p
    length = np.linalg.norm(d, axis=1)
    level = np.abs(d[:, 2]) <= _LEVEL * length
    flat = pair & (np.einsum("ij,ij->i", n1, n2) >= 1 - _FLAT)
    convex = np.einsum("ij,ij->i", np.cross(n1, n2), d) > 0
    centre = sub.centroids()[face[c1]]
    below = centre[:, 2] < 0.5 * (p[:, 2] + q[:, 2])  # the (first) face lies below the edge
    kind = np.where(pair, np.where(convex, np.where(level, 1, 2), 3), np.where(level, np.where(below, 1, 0), 4))
    live = ~flat & (length > 0)
    return p[live], q[live], mean[live], kind[live].astype(np.int64)


@register(COMPONENT_EDGES)
def component_edges(model, params, ctx):
    """Append one strip face per classified edge of the selected faces (vectorized over the edges)."""
    mesh = model.mesh
    faces = np.flatnonzero(select(mesh, params.input) & (mesh.normals()[:, 2] > _LEVEL))  # the roof planes
    names = [getattr(params, c) for c in CLASSES]
    out = mesh.copy()
    for n in names:
        if n:
            out.symbol_id(n)
    if len(faces) == 0 or not any(names):
        return with_mesh(model, out)
    p, q, nrm, kind = edge_classes(mesh, faces)
    wanted = np.array([bool(n) for n in names])[kind]
    p, q, nrm, kind = p[wanted], q[wanted], nrm[wanted], kind[wanted]
    e = len(p)
    across = np.cross(nrm, q - p)
    across *= (0.5 * params.width / np.linalg.norm(across, axis=1))[:, None]
    # corners p − w, q − w, q + w, p + w: counter-clockwise seen along the normal (across = normal × edge)
    pts = np.stack([p - across, q - across, q + across, p + across], axis=1).reshape(-1, 3)
    strips = face_arrays(pts, np.full(e, 4, np.int64), np.arange(4 * e, dtype=np.int64), "", -1,
                         next_facade(mesh) + np.arange(e, dtype=np.int64))
    ids = np.array([strips.symbol_id(n) if n else 0 for n in names], np.int32)
    strips.symbol = ids[kind]
    return replace(with_mesh(model, out), None, strips)
