"""What Add Building takes from the scene besides a preset: a lot drawn as a face of a mesh, and a rule file's attrs.

A rule set applies to any footprint (CGA's lot): the face selected on the active mesh, horizontal, gives the lot in
the new building's own coordinates (its corners about their centre) and the place the building goes (the centre);
a TOML preset's ``extrude`` footprint is replaced the same way. Attrs are typed as ``name=value`` items, as
``python -m core build --attr`` takes them.
"""

from __future__ import annotations

import math

import numpy as np

from ...core.errors import Problem, ProblemList
from .. import bridge

FLAT_DEGREES = 10.0
"""The most a lot face may slope (degrees)."""


def parse_attrs(text: str) -> dict[str, float]:
    """``"height=9, storey=3.2"`` as ``{name: value}`` (items separated by commas or spaces), read as
    ``python -m core build --attr`` reads them; every malformed item is a Problem naming it (``attrs``)."""
    from ...core.grammar.cga_file import attr_items

    return attr_items(text.replace(",", " ").split(), "attrs")


def selected_lot(obj) -> tuple[list[float], tuple[float, float, float]]:
    """``(footprint, centre)`` of the one face selected on mesh object ``obj``: its corners in world space about
    their centre as a flat x0, y0, x1, y1, … list, and the centre (x, y, z). Raises ProblemList naming the object
    when it is no mesh, when not exactly one face is selected, or when the face slopes more than
    :data:`FLAT_DEGREES`."""
    name = getattr(obj, "name", "")
    if obj is None or obj.type != "MESH":
        raise ProblemList([Problem("lot", "object", name or None, "an active mesh whose selected face is the lot")])
    me = obj.data
    faces = np.flatnonzero(bridge.face_selection(me))
    if len(faces) != 1:
        raise ProblemList([Problem(name, "selected faces", len(faces), "one selected face: the lot")])
    mesh = bridge.read_mesh(me)
    f = int(faces[0])
    idx = mesh.face_points[mesh.face_offsets[f]:mesh.face_offsets[f + 1]]
    world = np.asarray(obj.matrix_world, np.float64)
    pts = mesh.points[idx] @ world[:3, :3].T + world[:3, 3]
    normal = np.cross(pts - pts.mean(axis=0), np.roll(pts, -1, axis=0) - pts.mean(axis=0)).sum(axis=0)
    length = float(np.linalg.norm(normal))
    slope = math.degrees(math.acos(min(abs(normal[2]) / length, 1.0))) if length > 0 else 90.0
    if slope > FLAT_DEGREES:
        raise ProblemList([Problem(name, f"face {f}", f"slopes {slope:.1f}°",
                                   f"a lot face within {FLAT_DEGREES:g}° of horizontal")])
    centre = pts.mean(axis=0)
    return [float(v) for v in (pts[:, :2] - centre[:2]).reshape(-1)], (float(centre[0]), float(centre[1]),
                                                                        float(centre[2]))
