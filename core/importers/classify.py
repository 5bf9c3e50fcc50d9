"""Symbols for imported surfaces: a CityJSON semantic table, and walls / roofs / ground by normal."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

# CityJSON semantic surface type → ProcAge symbol; None drops the surface (it closes a volume, it is
# not a real surface that weathers)
DEFAULT_SEMANTICS: dict[str, str | None] = {
    "WallSurface": "wall",
    "RoofSurface": "roof",
    "GroundSurface": "ground",
    "Window": "window",
    "Door": "door",
    "OuterFloorSurface": "floor",
    "OuterCeilingSurface": "ceiling",
    "FloorSurface": "floor",
    "CeilingSurface": "ceiling",
    "InteriorWallSurface": "wall",
    "ClosureSurface": None,
}
ROOF, FLAT_ROOF, WALL, GROUND = "roof", "flat_roof", "wall", "ground"


def classify_by_normal(normals: np.ndarray, flat_slope: float = 10.0, wall_tilt: float = 80.0) -> np.ndarray:
    """(F,) object array of ``wall``, ``roof``, ``flat_roof`` or ``ground`` from (F, 3) float64 unit normals.

    A face whose normal is more than ``wall_tilt`` degrees from straight up and from straight down is a
    wall; a face turned up is a roof, ``flat_roof`` when it slopes less than ``flat_slope`` degrees; a
    face turned down is ground. Degenerate faces (zero normal) are walls.
    """
    nz = np.asarray(normals, np.float64).reshape(-1, 3)[:, 2]
    limit = np.cos(np.radians(wall_tilt))
    out = np.full(len(nz), WALL, dtype=object)
    out[nz > limit] = ROOF
    out[nz < -limit] = GROUND
    out[nz >= np.cos(np.radians(flat_slope))] = FLAT_ROOF
    return out


def symbols_of(normals: np.ndarray, semantic: Sequence[str], table: Mapping[str, str | None],
               flat_slope: float = 10.0, wall_tilt: float = 80.0) -> tuple[list[str], np.ndarray]:
    """Per-face symbol names and a (F,) bool keep mask.

    ``semantic`` holds each face's CityJSON surface type ("" without semantics). A type in ``table``
    maps to its symbol (None: the face is dropped); an unknown type becomes its lower-cased name without
    ``Surface``; a face without a type is classified by its normal. Roofs (from semantics or normals)
    sloping less than ``flat_slope`` degrees become ``flat_roof``.
    """
    normals = np.asarray(normals, np.float64).reshape(-1, 3)
    names = classify_by_normal(normals, flat_slope, wall_tilt)
    keep = np.ones(len(names), bool)
    flat = normals[:, 2] >= np.cos(np.radians(flat_slope))
    for i, s in enumerate(semantic):  # one entry per surface of the file: import time, not a hot path
        if not s:
            continue
        target = table.get(s, s.removesuffix("Surface").lower() or WALL)
        if target is None:
            keep[i] = False
        else:
            names[i] = FLAT_ROOF if target == ROOF and flat[i] else target
    return [str(n) for n in names], keep
