"""Hand-made CityJSON files for tests (plain JSON: no project import, usable from both tiers)."""

from __future__ import annotations

import json
import os


def cube_pair(folder) -> str:
    """Write ``pair.city.json`` into ``folder``: two 4 m cubes 1 m apart along x, Buildings "west" (x 0..4) and
    "east" (x 5..9), LoD1 solids without semantics; returns its path."""
    verts, objects = [], {}
    for name, x0 in (("west", 0), ("east", 5)):
        base = len(verts)
        verts += [[x0 + x, y, z] for z in (0, 4) for (x, y) in ((0, 0), (4, 0), (4, 4), (0, 4))]
        faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
        objects[name] = {"type": "Building", "geometry": [
            {"type": "Solid", "lod": "1", "boundaries": [[[[base + i for i in f]] for f in faces]]}]}
    path = os.path.join(os.fspath(folder), "pair.city.json")
    with open(path, "w", encoding="utf-8") as fh:
        json.dump({"type": "CityJSON", "version": "2.0", "CityObjects": objects, "vertices": verts}, fh)
    return path
