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


def _box(base: int, x0: float, y0: float, w: float, d: float, h: float) -> tuple[list, list]:
    """The 8 corners and 6 outward faces (indices from ``base``) of a box."""
    verts = [[x0 + x, y0 + y, z] for z in (0, h) for (x, y) in ((0, 0), (w, 0), (w, d), (0, d))]
    faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    return verts, [[base + i for i in f] for f in faces]


def small_district(folder, broken: bool = False) -> str:
    """Write ``district.city.json`` into ``folder`` and return its path: LoD1 boxes without semantics —
    "low" (4 × 4 × 3 m at x 0..4), "tall" (4 × 4 × 12 m, 1 m west of it, upwind of rain falling towards +x),
    "mid" (a 3 m box 2 m south of "low") and "far" (200 m away). With ``broken``: also "flat", a single
    downward face (ground only: nothing to age), and "torn", a surface with a vertex index out of range."""
    verts, objects = [], {}
    for name, x0, y0, h in (("low", 0, 0, 3), ("tall", -5, 0, 12), ("mid", 0, -6, 3), ("far", 200, 0, 3)):
        v, faces = _box(len(verts), x0, y0, 4, 4, h)
        verts += v
        objects[name] = {"type": "Building", "geometry": [
            {"type": "Solid", "lod": "1", "boundaries": [[[f] for f in faces]]}]}
    if broken:
        base = len(verts)
        verts += [[20, 20, 0], [20, 24, 0], [24, 24, 0], [24, 20, 0]]
        objects["flat"] = {"type": "Building", "geometry": [
            {"type": "MultiSurface", "lod": "1", "boundaries": [[[base, base + 1, base + 2, base + 3]]]}]}
        objects["torn"] = {"type": "Building", "geometry": [
            {"type": "MultiSurface", "lod": "1", "boundaries": [[[0, 1, 99999]]]}]}
    path = os.path.join(os.fspath(folder), "district.city.json")
    with open(path, "w", encoding="utf-8") as fh:
        json.dump({"type": "CityJSON", "version": "2.0", "CityObjects": objects, "vertices": verts}, fh)
    return path
