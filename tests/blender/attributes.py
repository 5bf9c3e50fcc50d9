"""Reading a Blender mesh's attributes back, for the tests that compare them exactly."""

from __future__ import annotations

import numpy as np

READABLE = ("FLOAT", "INT", "INT8", "BOOLEAN", "FLOAT_VECTOR", "FLOAT_COLOR")


def mesh_attributes(me) -> dict:
    """Every attribute of a Blender mesh Blender lets us read but the selection (name → values in Blender's
    dtype: float32, int32, int8 or bool; vectors and colours flattened)."""
    out = {}
    for attr in me.attributes:
        if attr.data_type not in READABLE or attr.name.startswith(".select"):
            continue
        width = {"FLOAT_VECTOR": 3, "FLOAT_COLOR": 4}.get(attr.data_type, 1)
        key = {"FLOAT_VECTOR": "vector", "FLOAT_COLOR": "color"}.get(attr.data_type, "value")
        dtype = {"INT": np.int32, "INT8": np.int8, "BOOLEAN": bool}.get(attr.data_type, np.float32)
        n = {"POINT": len(me.vertices), "FACE": len(me.polygons), "CORNER": len(me.loops),
             "EDGE": len(me.edges)}[attr.domain]
        vals = np.empty(n * width, dtype)
        attr.data.foreach_get(key, vals)
        out[attr.name] = vals
    return out
