"""Insert (thesis 5.2.4): fit a detail model into each selected face's scope, kept as an instance.

The scope of a slot face is its bounding rectangle in its own frame (x along the facade, y up its
slope) extruded ``depth`` along the outward normal; ``offset`` moves the instance in that frame (a
negative z sets a window into the wall). The slot face is marked ``attrs["slot"] = 1`` and left out
of :meth:`ProceduralModel.realize`. Before placing, slots covered by another solid are skipped
(CGA's occlusion query, which the thesis left out).
"""

from __future__ import annotations

import numpy as np

from ..budget import max_memory_param
from ..errors import ProcAgeError
from ..node_files import reads_file
from ..schema import NodeSchema, Param, register
from .assets import PROCEDURAL, asset_name, native_size, resolve_path
from .budget import check_insert
from .common import NodeInputError, add_inserts, input_param, select
from .model import Inserts
from .occlusion import LABEL_PARAM, MODES, TARGET_PARAM, occluded
from .scope import extent_along, facade_frames, facade_size
from .trim import slot_trim_planes

INSERT = NodeSchema(
    "insert", "insert", "Insert",
    "Place a detail model (window, door, tile, beam, or an .obj/.ply file) into every selected face, fitted to "
    "the face's size with a depth and offsets; slots covered by another solid are skipped.",
    (
        input_param("window", "slot faces"),
        Param("asset", "str", "window", "Detail model: window, door, tile, beam, or the path of an .obj/.ply file"),
        Param("depth", "float", 0.2, "Size of the model along the face normal (0: the asset's own proportions, "
              "its depth scaled like its width and height, as CGA's i() with a zero scope depth)", min=0.0,
              max=1000.0, unit="m"),
        Param("offset", "vec3", (0.0, 0.0, 0.0), "Offset in the slot's frame: along the facade, up it, along "
              "the normal (negative: into the wall)", min=-1000.0, max=1000.0, unit="m"),
        Param("symbol", "str", "", "Symbol of the instance's faces ('' keeps the slot's symbol)"),
        Param("occlusion", "enum", "any", "Skip slots occluded by another solid: any sample point in front of the "
              "slot covered, all covered (inside), the insert's box overlapping a solid's interior, touching one "
              "(overlap or planar contact on either side), or never check", choices=MODES),
        TARGET_PARAM,
        LABEL_PARAM,
        Param("occluded_symbol", "str", "", "Symbol given to skipped slots ('' keeps theirs)"),
        Param("trim", "bool", False, "Cut the instances where the slot's roof plane meets a neighbouring plane "
              "(hips, valleys, ridges: CGA's trim planes), so tiles end there"),
        max_memory_param("inserts whose realized model is"),
    ),
)


@reads_file(INSERT, "asset")
def asset_file(value: str) -> str | None:
    """The detail model file an insert reads, None for a procedural asset (window, door, tile, beam)."""
    return None if value in PROCEDURAL else resolve_path(value)


def slot_transforms(mesh, faces: np.ndarray, depth: float | np.ndarray, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(S, 4, 4) float64 transforms from the asset unit box into each face's scope (vectorized); ``depth`` a
    number or (S,) float64 metres."""
    x, y, n = facade_frames(mesh, faces)
    xl, xh = extent_along(mesh, faces, x)
    yl, yh = extent_along(mesh, faces, y)
    d = np.einsum("ij,ij->i", mesh.centroids()[faces], n)
    ox, oy, oz = offset
    origin = (xl + ox)[:, None] * x + (yl + oy)[:, None] * y + (d + oz)[:, None] * n
    t = np.zeros((len(faces), 4, 4))
    t[:, :3, 0] = x * (xh - xl)[:, None]
    t[:, :3, 1] = y * (yh - yl)[:, None]
    t[:, :3, 2] = n * np.broadcast_to(np.asarray(depth, np.float64), (len(faces),))[:, None]
    t[:, :3, 3] = origin
    t[:, 3, 3] = 1.0
    return t


@register(INSERT)
def insert(model, params, ctx):
    """Insert the asset into every selected, unoccluded face; occluded slots keep (or change) their symbol."""
    name = asset_name(params.asset)
    try:
        asset = ctx.asset(params.asset)
    except ProcAgeError as exc:
        raise NodeInputError("asset", params.asset, str(exc)) from None
    mesh = model.mesh.copy()
    faces = np.flatnonzero(select(mesh, params.input))
    if params.symbol:
        mesh.symbol_id(params.symbol)
    if params.occluded_symbol:
        mesh.symbol_id(params.occluded_symbol)
    depth = params.depth
    if depth <= 0:
        # the asset's proportions: its depth scaled by the mean of the slot's width and height scales
        try:
            size = native_size(params.asset)
        except ProcAgeError as exc:
            raise NodeInputError("asset", params.asset, str(exc)) from None
        w, h = facade_size(mesh, faces)
        scale = 0.5 * (w / max(size[0], 1e-12) + h / max(size[1], 1e-12))
        depth = scale * size[2]
    reach = params.offset[2] + float(np.max(depth, initial=0.0))
    covered = occluded(ctx.volume(model), mesh, faces, params.occlusion, reach, ctx.occluders,
                       params.occlusion_target, params.occlusion_label)
    depth = depth[~covered] if np.ndim(depth) else depth
    if covered.any() and params.occluded_symbol:
        mesh.symbol[faces[covered]] = mesh.symbol_id(params.occluded_symbol)
    faces = faces[~covered]
    check_insert(model, len(faces), asset, params)
    mesh.attrs["slot"][faces] = 1
    sym = np.full(len(faces), mesh.symbol_id(params.symbol), np.int32) if params.symbol else mesh.symbol[faces]
    trim = slot_trim_planes(ctx.solids, mesh, faces) if params.trim else None
    new = Inserts(np.zeros(len(faces), np.int32), [name], slot_transforms(mesh, faces, depth, params.offset),
                  faces.astype(np.int64), sym.astype(np.int32), trim)
    out = add_inserts(model, mesh, new)
    out.assets[name] = asset
    return out
