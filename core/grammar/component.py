"""Component split (thesis 2.2.2, 5.2.5): name faces by orientation and give each one a facade id.

``component_split`` is CGA's ``comp(f)``. Every selected face is labelled in its shape's own scope frame
(the per-face ``heading`` attribute: a box has the world frame, an extruded lot x along its first edge, a
rotated solid its turned frame; the node's ``heading`` turns it further): top, bottom, front, back, left or
right by the largest component of its normal in that frame (front faces −y, right faces +x), and by slope:
``horizontal`` within 11.25° of up or down, ``vertical`` within 11.25° of the horizontal plane, ``aslant``
(sloped up) and ``nutant`` (sloped down) between; ``side`` is every face that is not horizontal (sloped
roof planes included), ``all`` every face, and ``indexed`` names the i-th selected face of each shape. A face
takes the first non-empty symbol of: its index, its direction label, its slope class, side, all. In the
world frame the vertical labels are also the compass walls: back = north (+Y), right = east (+X), front =
south (−Y), left = west (−X).

``group_normal`` is Houdini's Group node by normal (the thesis' tool): faces whose normal is within
``angle`` of ``direction`` get a symbol.

Both give every face they touch that has no facade id yet a unique one. ``scope = "edge"`` gives each selected
face CGA's component frame (x along its first edge, z its normal; the ``spin`` attribute), which later facade
splits, inserts and size conditions use; the default keeps the facade frame (x horizontal, y up the slope).
"""

from __future__ import annotations

import numpy as np

from ..geom.csr import local_index
from ..mesh import Mesh
from ..schema import NodeSchema, Param, register
from .common import NodeInputError, input_param, next_facade, select, with_mesh

LABELS = ("top", "bottom", "front", "back", "left", "right")
SLOPES = ("horizontal", "vertical", "aslant", "nutant")
CGA_SLOPE_DEG = 11.25
"""CGA's tolerance of the horizontal and vertical classes (degrees)."""


def orientation_labels(normals: np.ndarray, heading_deg: float | np.ndarray = 0.0) -> np.ndarray:
    """(S,) int64 index into ``LABELS`` of each normal (S, 3): the largest component of the normal in the frame
    turned by ``heading_deg`` (a number or (S,) degrees) about Z (CGA's rule: a 50° roof plane is a side)."""
    h = np.radians(np.broadcast_to(np.asarray(heading_deg, np.float64), (len(normals),)))
    a = normals[:, 0] * np.cos(h) + normals[:, 1] * np.sin(h)  # along the frame's x (right)
    b = -normals[:, 0] * np.sin(h) + normals[:, 1] * np.cos(h)  # along its y (back)
    c = normals[:, 2]
    horiz = np.where(np.abs(a) >= np.abs(b), np.where(a > 0, 5, 4), np.where(b > 0, 3, 2))
    up = np.abs(c) >= np.maximum(np.abs(a), np.abs(b))
    return np.where(up, np.where(c > 0, 0, 1), horiz).astype(np.int64)


def slope_classes(normals: np.ndarray) -> np.ndarray:
    """(S,) int64 index into ``SLOPES`` of each normal (S, 3) by its angle to up (CGA's 11.25° classes)."""
    ang = np.degrees(np.arccos(np.clip(normals[:, 2], -1.0, 1.0)))
    t = CGA_SLOPE_DEG
    return np.select([(ang < t) | (ang > 180 - t), np.abs(ang - 90) <= t, ang < 90], [0, 1, 2], 3).astype(np.int64)


def first_edge_spin(mesh: Mesh, faces: np.ndarray) -> np.ndarray:
    """(S,) float64 degrees that turn each face's facade frame about its normal so that x runs along its first
    edge (first corner → second; CGA's component scope)."""
    x, y, _ = mesh.frames()
    start = mesh.face_offsets[faces]
    e = mesh.points[mesh.face_points[start + 1]] - mesh.points[mesh.face_points[start]]
    return np.degrees(np.arctan2(np.einsum("ij,ij->i", e, y[faces]), np.einsum("ij,ij->i", e, x[faces])))


def _new_facades(mesh: Mesh, mask: np.ndarray) -> None:
    """Give the faces in ``mask`` without a facade id (−1) unique new ids, in place."""
    need = mask & (mesh.facade < 0)
    mesh.facade[need] = next_facade(mesh) + np.arange(int(need.sum()), dtype=np.int64)


COMPONENT_SPLIT = NodeSchema(
    "component_split", "component", "Component Split",
    "Name the faces of the input symbols by orientation in their shape's scope frame (CGA comp(f)): "
    "front/back/left/right/top/bottom by the largest normal component, horizontal/vertical/aslant/nutant by "
    "slope (11.25°), 'side' for every face that is not horizontal, 'all', or by index; every face gets a "
    "unique facade id.",
    (
        input_param("building", "solids"),
        Param("scope", "enum", "facade", "Frame of each component: the facade frame (x horizontal along the face, "
              "y up its slope, as the facade splits expect) or CGA's (x along the face's first edge)",
              choices=("facade", "edge")),
        Param("heading", "float", 0.0, "Extra turn of each shape's scope frame about Z (0: the shape's own frame; "
              "in the world frame front faces −Y, right faces +X)", min=-360.0, max=360.0, unit="deg"),
        Param("top", "str", "", "Symbol of top faces (normal mostly up; '' keeps the symbol)"),
        Param("bottom", "str", "", "Symbol of bottom faces"),
        Param("front", "str", "", "Symbol of front faces (−y of the scope; −Y, south, in the world frame)"),
        Param("back", "str", "", "Symbol of back faces (+y of the scope; +Y, north)"),
        Param("left", "str", "", "Symbol of left faces (−x of the scope; −X, west)"),
        Param("right", "str", "", "Symbol of right faces (+x of the scope; +X, east)"),
        Param("horizontal", "str", "", "Symbol of faces within 11.25° of up or down"),
        Param("vertical", "str", "", "Symbol of faces within 11.25° of vertical (walls, gable ends)"),
        Param("aslant", "str", "", "Symbol of faces sloped upward between those (roof planes)"),
        Param("nutant", "str", "", "Symbol of faces sloped downward between those"),
        Param("side", "str", "", "Symbol of every face that is not horizontal and has no symbol above"),
        Param("all", "str", "", "Symbol of every face with no symbol above"),
        Param("indexed", "strs", (), "Symbols of the 1st, 2nd … selected face of each shape (CGA's index "
              "selector; first in precedence; '' skips)"),
    ),
)


def _pick(*columns: np.ndarray) -> np.ndarray:
    """(S,) int64: per face the first of the (S,) symbol-id columns that is ≥ 0 (−1 when none is)."""
    out = np.full(len(columns[0]), -1, np.int64)
    for col in columns:  # a handful of selector columns
        out = np.where(out >= 0, out, col)
    return out


@register(COMPONENT_SPLIT)
def component_split(model, params, ctx):
    """Relabel the selected faces by orientation (vectorized) and assign facade ids."""
    mesh = model.mesh.copy()
    mask = select(mesh, params.input)
    faces = np.flatnonzero(mask)
    normals = mesh.normals()[faces]

    def ids(names) -> np.ndarray:
        return np.array([mesh.symbol_id(n) if n else -1 for n in names] + [-1], np.int64)

    labels = orientation_labels(normals, mesh.attrs["heading"][faces] + params.heading)
    slopes = slope_classes(normals)
    by_label = ids([getattr(params, n) for n in LABELS])[labels]
    by_slope = ids([getattr(params, n) for n in SLOPES])[slopes]
    side = np.where(slopes != 0, ids([params.side])[0], -1)
    every = np.full(len(faces), ids([params.all])[0])
    by_index = np.full(len(faces), -1, np.int64)
    if params.indexed:
        part = mesh.attrs["part"][faces]
        order = np.argsort(part, kind="stable")
        _, counts = np.unique(part[order], return_counts=True)
        index = np.empty(len(faces), np.int64)
        index[order] = local_index(counts)
        table = ids(list(params.indexed))
        by_index = table[np.minimum(index, len(params.indexed))]
    new = _pick(by_index, by_label, by_slope, side, every)
    mesh.symbol[faces] = np.where(new >= 0, new, mesh.symbol[faces]).astype(np.int32)
    if params.scope == "edge":  # the components (faces a selector named) get their own frame
        named = faces[new >= 0]
        mesh.attrs["spin"][named] = first_edge_spin(mesh, named)
    _new_facades(mesh, mask)
    return with_mesh(model, mesh)


GROUP_NORMAL = NodeSchema(
    "group_normal", "component", "Group by Normal",
    "Give the faces whose normal is within an angle of a direction a symbol (Houdini's Group node by "
    "normal, as in thesis 5.2.5: north wall +Y, east wall +X, roof up +Z).",
    (
        input_param("building", "faces"),
        Param("direction", "vec3", (0.0, 0.0, 1.0), "Direction the normals are compared with (north = +Y, "
              "east = +X, up = +Z)", min=-1e6, max=1e6),
        Param("angle", "float", 10.0, "Largest angle between a normal and the direction", min=0.0, max=180.0,
              unit="deg"),
        Param("symbol", "str", "group", "Symbol of the matching faces"),
    ),
)


@register(GROUP_NORMAL)
def group_normal(model, params, ctx):
    """Rename the selected faces whose normal lies in the cone (vectorized); assign facade ids."""
    d = np.array(params.direction, np.float64)
    ln = float(np.linalg.norm(d))
    if ln < 1e-12:
        raise NodeInputError("direction", list(params.direction), "a non-zero direction")
    if not params.symbol:
        raise NodeInputError("symbol", params.symbol, "a symbol name for the group")
    mesh = model.mesh.copy()
    mask = select(mesh, params.input)
    cosang = mesh.normals() @ (d / ln)
    hit = mask & (cosang >= np.cos(np.radians(params.angle)) - 1e-12)
    mesh.symbol[hit] = mesh.symbol_id(params.symbol)
    mesh.symbol_id(params.symbol)
    _new_facades(mesh, hit)
    return with_mesh(model, mesh)
