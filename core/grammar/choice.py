"""Stochastic choice between successors under a condition (thesis 2.2.1: ``id: pred : cond → succ : prob``).

``choose`` renames each selected facade (or face) that meets the condition to one of several symbols,
drawn with the given weights from the node's seeded generator; later nodes expand each symbol (e.g.
a facade pattern). Conditions: face width/height (in the facade frame), area, floor index, and an
occlusion query (CGA's ``case touches(): … else: …``).
"""

from __future__ import annotations

import numpy as np

from ..schema import NodeSchema, Param, register
from .common import NodeInputError, input_param, select, with_mesh
from .occlusion import LABEL_PARAM, MODES, TARGET_PARAM, occluded
from .scope import facade_size

CHOOSE = NodeSchema(
    "choose", "facade", "Choose",
    "Rename each selected facade (or face) meeting the condition to one of the symbols, chosen at random with "
    "the given weights (seeded). Bounds of 0 (max) or -1 (floor) mean no limit.",
    (
        input_param("wall", "facades"),
        Param("symbols", "strs", ("a", "b"), "Successor symbols ('' keeps the predecessor's symbol)"),
        Param("weights", "floats", (), "Weight of each successor (empty: equal)", min=0.0, max=1e9),
        Param("per", "enum", "facade", "Draw once per facade id (all pieces of a facade alike) or per face",
              choices=("facade", "face")),
        Param("min_width", "float", 0.0, "Smallest face width (along the facade)", min=0.0, max=1e6, unit="m"),
        Param("max_width", "float", 0.0, "Largest face width (0: no limit)", min=0.0, max=1e6, unit="m"),
        Param("min_height", "float", 0.0, "Smallest face height (up the facade)", min=0.0, max=1e6, unit="m"),
        Param("max_height", "float", 0.0, "Largest face height (0: no limit)", min=0.0, max=1e6, unit="m"),
        Param("min_area", "float", 0.0, "Smallest face area", min=0.0, max=1e12, unit="m²"),
        Param("max_area", "float", 0.0, "Largest face area (0: no limit)", min=0.0, max=1e12, unit="m²"),
        Param("min_floor", "int", -1, "Lowest floor index (-1: no limit)", min=-1, max=100000),
        Param("max_floor", "int", -1, "Highest floor index (-1: no limit)", min=-1, max=100000),
        Param("occlusion", "enum", "off", "Only faces occluded by another solid: any point in front covered, all "
              "(CGA inside: in a solid or on its surface), overlapping a solid's interior, touching one (overlap "
              "or planar contact), or no test", choices=MODES),
        Param("occlusion_depth", "float", 0.0, "Depth of the tested box in front of the face (0: the face itself)",
              min=0.0, max=1000.0, unit="m"),
        TARGET_PARAM,
        LABEL_PARAM,
    ),
)


def condition_mask(mesh, faces: np.ndarray, params, volume=None, occluders=()) -> np.ndarray:
    """(S,) bool: which of the selected faces meet the size, area and floor bounds and the occlusion query of
    ``params`` (against the solids ``volume`` Mesh and the other buildings ``occluders``)."""
    w, h = facade_size(mesh, faces)
    area = mesh.areas()[faces]
    floor = mesh.attrs["floor"][faces]
    ok = (w >= params.min_width) & (h >= params.min_height) & (area >= params.min_area)
    if params.max_width > 0:
        ok &= w <= params.max_width
    if params.max_height > 0:
        ok &= h <= params.max_height
    if params.max_area > 0:
        ok &= area <= params.max_area
    if params.min_floor >= 0:
        ok &= floor >= params.min_floor
    if params.max_floor >= 0:
        ok &= floor <= params.max_floor
    if params.occlusion != "off" and volume is not None and ok.any():
        sub = np.flatnonzero(ok)
        ok[sub] = occluded(volume, mesh, faces[sub], params.occlusion, params.occlusion_depth, occluders,
                           params.occlusion_target, params.occlusion_label)
    return ok


@register(CHOOSE)
def choose(model, params, ctx):
    """Draw one successor per facade (or face) from ``ctx.rng`` and rename (vectorized)."""
    symbols = list(params.symbols)
    if not symbols:
        raise NodeInputError("symbols", [], "at least one successor symbol")
    weights = np.array(params.weights if params.weights else [1.0] * len(symbols), np.float64)
    if len(weights) != len(symbols):
        raise NodeInputError("weights", list(params.weights), f"{len(symbols)} weights, one per symbol")
    if weights.sum() <= 0:
        raise NodeInputError("weights", list(params.weights), "weights with a positive sum")
    mesh = model.mesh.copy()
    ids = np.array([mesh.symbol_id(s) if s else -1 for s in symbols], np.int64)
    faces = np.flatnonzero(select(mesh, params.input))
    volume = ctx.volume(model) if params.occlusion != "off" else None
    faces = faces[condition_mask(mesh, faces, params, volume, ctx.occluders)]
    if len(faces):
        if params.per == "facade":
            fac = mesh.facade[faces]
            key = np.where(fac >= 0, fac, -2 - faces)  # faces without a facade id draw alone
        else:
            key = faces
        uniq, group = np.unique(key, return_inverse=True)
        pick = ctx.rng.choice(len(symbols), size=len(uniq), p=weights / weights.sum())
        new = ids[pick[group.reshape(-1)]]
        mesh.symbol[faces] = np.where(new >= 0, new, mesh.symbol[faces]).astype(np.int32)
    return with_mesh(model, mesh)
