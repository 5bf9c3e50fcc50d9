"""Scope rules (thesis 2.2.1): translate, rotate and scale the solids of a symbol, part by part.

Each part of the selection is transformed about its own scope (bounding box of its selected faces):
its minimum corner (``origin``, the CGA scope origin) or its centre. With ``copy`` the original stays
and the transformed copy becomes a new part, so a helper shape can be reused (thesis 2.2.3).
"""

from __future__ import annotations

import numpy as np

from ..schema import NodeSchema, Param, register
from .common import NodeInputError, ensure_attrs, input_param, next_part, part_groups, replace, select

_COPY = Param("copy", "bool", False, "Keep the original and add the transformed copy as a new part")
_SYMBOL = Param("symbol", "str", "", "Symbol of the transformed faces ('' keeps the predecessor's symbol)")
_PIVOT = Param("pivot", "enum", "origin", "Pivot of each part: its scope origin (minimum corner) or centre",
               choices=("origin", "center"))


def _transform(model, params, matrix: np.ndarray, offset: np.ndarray, pivot: str, sizes: np.ndarray | None = None):
    """Apply ``p' = pivot + matrix · (p − pivot) + offset`` to every selected part (vectorized); with ``sizes``
    (3,) the matrix is each part's own diagonal scaling to those scope sizes (CGA's absolute s())."""
    mesh = model.mesh
    mask = select(mesh, params.input)
    sub = ensure_attrs(mesh.subset(mask))
    if sub.n_faces == 0:
        return model
    group, uniq = part_groups(sub.attrs["part"])
    # part group of each point (points of a solid are not shared across parts)
    pgroup = np.zeros(sub.n_points, np.int64)
    pgroup[sub.face_points] = np.repeat(group, sub.face_sizes())
    lo = np.full((len(uniq), 3), np.inf)
    hi = np.full((len(uniq), 3), -np.inf)
    np.minimum.at(lo, pgroup, sub.points)
    np.maximum.at(hi, pgroup, sub.points)
    piv = lo if pivot == "origin" else 0.5 * (lo + hi)
    rel = sub.points - piv[pgroup]
    if sizes is not None:
        extent = hi - lo
        if (extent < 1e-9).any():
            raise NodeInputError("factors", [float(v) for v in sizes], "absolute sizes of solids with a 3D scope "
                                 "(a flat part cannot be scaled to a size)")
        sub.points = piv[pgroup] + rel * (sizes[None, :] / extent)[pgroup]
    else:
        sub.points = piv[pgroup] + rel @ matrix.T + offset
    # the scope frame turns with the solid: its x axis goes where the matrix takes it (seen from above)
    h = np.radians(sub.attrs["heading"])
    x = np.stack([np.cos(h), np.sin(h), np.zeros_like(h)], axis=1) @ matrix.T
    turned = np.hypot(x[:, 0], x[:, 1]) > 1e-9
    sub.attrs["heading"] = np.where(turned, np.degrees(np.arctan2(x[:, 1], x[:, 0])), sub.attrs["heading"])
    if np.linalg.det(matrix) < 0:
        sub = sub.flipped()
    if params.symbol:
        sub.symbol[:] = sub.symbol_id(params.symbol)
    if params.copy:
        base = next_part(mesh)
        sub.attrs["part"] = (base + group).astype(np.int64)
        sub.facade[:] = -1
        return replace(model, None, sub)
    return replace(model, mask, sub)


TRANSLATE = NodeSchema(
    "translate", "mass", "Translate",
    "Move the solids of the input symbols (CGA t()).",
    (input_param("building", "solids"),
     Param("offset", "vec3", (0.0, 0.0, 0.0), "Offset along X, Y, Z", min=-1e6, max=1e6, unit="m"),
     _COPY, _SYMBOL),
)


@register(TRANSLATE)
def translate(model, params, ctx):
    """Move every selected part by ``offset``."""
    return _transform(model, params, np.eye(3), np.array(params.offset), "origin")


ROTATE = NodeSchema(
    "rotate", "mass", "Rotate",
    "Rotate the solids of the input symbols about X, then Y, then Z by the given angles (CGA r()).",
    (input_param("building", "solids"),
     Param("angles", "vec3", (0.0, 0.0, 0.0), "Rotation angles about X, Y, Z", min=-3600.0, max=3600.0,
           unit="deg"),
     _PIVOT, _COPY, _SYMBOL),
)


def rotation_matrix(angles_deg: tuple[float, float, float]) -> np.ndarray:
    """(3, 3) float64 rotation about X, then Y, then Z (extrinsic), angles in degrees."""
    ax, ay, az = np.radians(angles_deg)
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


@register(ROTATE)
def rotate(model, params, ctx):
    """Rotate every selected part about its pivot."""
    return _transform(model, params, rotation_matrix(params.angles), np.zeros(3), params.pivot)


SCALE = NodeSchema(
    "scale", "mass", "Scale",
    "Scale the solids of the input symbols by factors along X, Y, Z about their scope origin or centre "
    "(CGA s() relative to the current size); negative factors mirror.",
    (input_param("building", "solids"),
     Param("factors", "vec3", (1.0, 1.0, 1.0), "Scale factors along X, Y, Z (with mode 'size': the sizes in "
           "metres)", min=-1e6, max=1e6),
     Param("mode", "enum", "factors", "'factors' multiply each part's size; 'size' sets each part's scope to the "
           "given sizes (CGA's absolute s(x, y, z))", choices=("factors", "size")),
     _PIVOT, _COPY, _SYMBOL),
)


@register(SCALE)
def scale(model, params, ctx):
    """Scale every selected part about its pivot (mirroring keeps normals outward)."""
    f = np.array(params.factors)
    if (np.abs(f) < 1e-9).any() or (params.mode == "size" and (f < 0).any()):
        raise NodeInputError("factors", list(params.factors), "non-zero scale factors (zero flattens the solid)"
                             if params.mode == "factors" else "positive sizes")
    return _transform(model, params, np.diag(f), np.zeros(3), params.pivot, f if params.mode == "size" else None)
