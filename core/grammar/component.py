"""Component split (thesis 2.2.2, 5.2.5): name faces by orientation and give each one a facade id.

``component_split`` is CGA's ``comp(f)``: every selected face is labelled top, bottom, front, back,
left or right in a frame turned by ``heading`` about Z (heading 0: front faces −Y as in Blender's
front view, right faces +X), and renamed by the label's symbol (``side`` stands for the four vertical
labels when their own symbol is empty). With heading 0 the vertical labels are also the compass
walls: back = north (+Y), right = east (+X), front = south (−Y), left = west (−X).

``group_normal`` is Houdini's Group node by normal (the thesis' tool): faces whose normal is within
``angle`` of ``direction`` get a symbol.

Both give every face they touch that has no facade id yet a unique one.
"""

from __future__ import annotations

import numpy as np

from ..mesh import Mesh
from ..schema import NodeSchema, Param, register
from .common import NodeInputError, input_param, next_facade, select, with_mesh

LABELS = ("top", "bottom", "front", "back", "left", "right")


def orientation_labels(normals: np.ndarray, heading_deg: float = 0.0, roof_angle_deg: float = 60.0) -> np.ndarray:
    """(S,) int64 index into ``LABELS`` of each normal (S, 3).

    Top: within ``roof_angle`` of +Z (sloped roofs included); bottom: within it of −Z; the others by
    the largest horizontal component in the frame turned by ``heading`` about Z.
    """
    c = np.cos(np.radians(roof_angle_deg))
    h = np.radians(heading_deg)
    right = np.array([np.cos(h), np.sin(h), 0.0])
    back = np.array([-np.sin(h), np.cos(h), 0.0])
    a = normals @ right
    b = normals @ back
    vertical = np.where(np.abs(a) >= np.abs(b), np.where(a > 0, 5, 4), np.where(b > 0, 3, 2))
    return np.where(normals[:, 2] >= c, 0, np.where(normals[:, 2] <= -c, 1, vertical)).astype(np.int64)


def _new_facades(mesh: Mesh, mask: np.ndarray) -> None:
    """Give the faces in ``mask`` without a facade id (−1) unique new ids, in place."""
    need = mask & (mesh.facade < 0)
    mesh.facade[need] = next_facade(mesh) + np.arange(int(need.sum()), dtype=np.int64)


COMPONENT_SPLIT = NodeSchema(
    "component_split", "component", "Component Split",
    "Name the faces of the input symbols by orientation (CGA comp(f)): front/back/left/right/top/bottom, "
    "'side' for vertical faces without a symbol of their own; every face gets a unique facade id.",
    (
        input_param("building", "solids"),
        Param("heading", "float", 0.0, "Turn of the frame about Z (0: front faces −Y, right faces +X)",
              min=-360.0, max=360.0, unit="deg"),
        Param("roof_angle", "float", 60.0, "Faces within this angle of up are 'top' (roof planes), of down "
              "'bottom'", min=0.0, max=89.9, unit="deg"),
        Param("top", "str", "", "Symbol of top faces ('' keeps the symbol)"),
        Param("bottom", "str", "", "Symbol of bottom faces"),
        Param("front", "str", "", "Symbol of front faces (−Y at heading 0: south)"),
        Param("back", "str", "", "Symbol of back faces (+Y at heading 0: north)"),
        Param("left", "str", "", "Symbol of left faces (−X at heading 0: west)"),
        Param("right", "str", "", "Symbol of right faces (+X at heading 0: east)"),
        Param("side", "str", "", "Symbol of vertical faces whose own label has no symbol"),
    ),
)


@register(COMPONENT_SPLIT)
def component_split(model, params, ctx):
    """Relabel the selected faces by orientation (vectorized) and assign facade ids."""
    mesh = model.mesh.copy()
    mask = select(mesh, params.input)
    faces = np.flatnonzero(mask)
    labels = orientation_labels(mesh.normals()[faces], params.heading, params.roof_angle)
    names = [getattr(params, name) for name in LABELS]
    names = [n if n or i < 2 else params.side for i, n in enumerate(names)]
    ids = np.array([mesh.symbol_id(n) if n else -1 for n in names], np.int64)
    if params.side:
        mesh.symbol_id(params.side)
    new = ids[labels]
    mesh.symbol[faces] = np.where(new >= 0, new, mesh.symbol[faces]).astype(np.int32)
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
