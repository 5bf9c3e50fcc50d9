"""The damage mask painted on a building, as the simulation reads it: the grid object's :data:`DAMAGE_ATTR` point
attribute (stored from the Weight Paint group :data:`DAMAGE_GROUP` by ``ops/weak_points.py``) turned into
``ruin_shield`` weak point tables. ``ui.props.pipeline_from_object`` adds them to the Ruin Shield node on every
call, so this is cheap: one attribute read, the tables kept per mask."""

from __future__ import annotations

import zlib

import bpy
import numpy as np

from .. import bridge

DAMAGE_GROUP = "procage_damage"
"""Vertex group of a grid object painted in Weight Paint: the damage its points start with."""
DAMAGE_ATTR = "procage_damage_mask"
"""FLOAT point attribute of a grid object: the painted damage the simulation reads (0: none)."""
DAMAGE_STEP = 0.05
"""Painted damage is read in steps of this size (a weight under half a step is no damage)."""
_PAINTED: dict = {}  # (mesh pointer, points, crc of the mask) → the tables made of it (one entry per grid)


def grid_of(building):
    """The grid object of ``building`` (by name), or None."""
    name = building.procage.grid if building is not None else ""
    ob = bpy.data.objects.get(name) if name else None
    return ob if ob is not None and ob.type == "MESH" else None


def painted_weak_points(building) -> list[dict]:
    """The damage mask painted on ``building``'s grid object (:data:`DAMAGE_ATTR`) as ``ruin_shield`` weak point
    tables ``{positions: [[x, y, z], …], radius, damage}``: the points whose damage rounds to the same step of
    :data:`DAMAGE_STEP` share a table; the radius takes in the point itself only (a few float32 steps of its
    coordinates). Empty without a mask. Cheap on every call: one attribute read, the tables kept per mask."""
    grid = grid_of(building)
    if grid is None or grid.data.attributes.get(DAMAGE_ATTR) is None:
        return []
    me = grid.data
    mask = bridge.read_point_float(me, DAMAGE_ATTR)
    if mask is None or not len(mask):
        return []
    key = (me.as_pointer(), len(mask), zlib.crc32(np.ascontiguousarray(mask).view(np.uint8)))
    hit = _PAINTED.get(me.as_pointer())
    if hit is not None and hit[0] == key:
        return hit[1]
    steps = np.rint(np.clip(np.nan_to_num(mask), 0.0, 1.0) / DAMAGE_STEP).astype(np.int64)
    tables: list[dict] = []
    if steps.any():
        pts = bridge.read_points(me).astype(np.float64)
        radius = float(max(1e-5, 8.0 * np.spacing(np.float32(np.abs(pts).max(initial=1.0)))))
        for step in np.unique(steps[steps > 0]):
            chosen = pts[steps == step]
            tables.append({"positions": chosen.tolist(), "radius": radius,
                           "damage": round(float(step) * DAMAGE_STEP, 6)})
    _PAINTED[me.as_pointer()] = (key, tables)
    return tables


def forget_painted() -> None:
    """Drop the tables kept for the masks read so far."""
    _PAINTED.clear()
