"""Lots from outside a rule file: a GeoJSON polygon or a CityJSON building's footprint, recentred.

``read_lot("lots.geojson#2")`` takes the third feature's polygon (the first without ``#index``; of a
MultiPolygon its largest polygon, of any polygon its outer ring: holes are left out); ``read_lot("city.json#ID")``
the footprint of one CityJSON Building: the outline of its ground surfaces (their union's boundary), or without
ground surfaces the loop of its walls' lowest edges, or else the convex hull of its lowest corners. Coordinates
are taken as metres (a projected CRS) and moved as the CityJSON importer moves a building: x and y about the
centre of the footprint's bounds (CityJSON: of the building's), z from the building's lowest point, so the
file's other buildings (CityJSON), moved the same way, stand where they stood as occluders.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from ..errors import Problem, ProblemList
from ..mesh import Mesh

LOW = 0.05
"""Corners this close (m) above a building's lowest point are its lowest corners (the outline fallbacks)."""


@dataclass
class Lot:
    """A footprint read from a file.

    footprint : (N, 2) float64 corners in metres, recentred (either winding)
    shift : (3,) float64 subtracted from the file's coordinates
    occluders : the CityJSON file's other buildings moved by ``shift`` (symbol ``occluder``), or None
    source : the reference read
    """

    footprint: np.ndarray
    shift: np.ndarray
    occluders: Mesh | None
    source: str

    def flat(self) -> list[float]:
        """The footprint as the ``extrude`` node's flat list x0, y0, x1, y1, …"""
        return [float(v) for v in self.footprint.reshape(-1)]


def _bad(where: str, key: str, value: object, expected: str) -> ProblemList:
    return ProblemList([Problem(where, key, value, expected)])


def read_lot(ref: str) -> Lot:
    """The lot ``ref``: ``FILE.geojson[#index]``, a GeoJSON ``.json`` file, or ``FILE.json#ID`` (CityJSON).

    A ProblemList names the file and what was expected for an unreadable file, a missing feature or building,
    or a footprint with fewer than three corners."""
    path, sep, frag = str(ref).partition("#")
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except OSError as exc:
        raise _bad(path, "", path, f"a readable GeoJSON or CityJSON file ({exc.strerror})") from None
    except ValueError as exc:
        raise _bad(path, "", path, f"a JSON file ({exc})") from None
    if isinstance(doc, dict) and doc.get("type") == "CityJSON":
        if not frag:
            raise _bad(path, "#id", "", "FILE.json#ID naming the Building whose footprint is the lot")
        return _city_lot(path, frag, ref)
    ring = _geojson_ring(doc, path, frag if sep else "")
    lo, hi = ring.min(axis=0), ring.max(axis=0)
    shift = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])
    return Lot(ring - shift[:2], shift, None, ref)


def _geojson_ring(doc, path: str, frag: str) -> np.ndarray:
    """(N, 2) float64 outer ring of the chosen feature's polygon (closing corner dropped)."""
    if not isinstance(doc, dict):
        raise _bad(path, "type", type(doc).__name__, "a GeoJSON object (FeatureCollection, Feature or Polygon)")
    geom, key = doc, "geometry"
    if doc.get("type") == "FeatureCollection":
        feats = doc.get("features") or []
        try:
            index = int(frag or 0)
        except ValueError:
            raise _bad(path, "#index", frag, "a feature index: a whole number") from None
        if not 0 <= index < len(feats):
            raise _bad(path, "features", frag or 0, f"a feature index in 0..{len(feats) - 1}" if feats
                       else "a FeatureCollection with at least one feature")
        geom, key = feats[index], f"features[{index}].geometry"
    elif frag not in ("", "0"):
        raise _bad(path, "#index", frag, "an index of a FeatureCollection (this file holds one polygon)")
    if isinstance(geom, dict) and geom.get("type") == "Feature":
        geom = geom.get("geometry")
    kind = geom.get("type") if isinstance(geom, dict) else None
    try:
        if kind == "Polygon":
            rings = [np.asarray(geom["coordinates"][0], np.float64)[:, :2]]
        elif kind == "MultiPolygon":
            rings = [np.asarray(p[0], np.float64)[:, :2] for p in geom["coordinates"]]
        else:
            raise _bad(path, key, kind, "a Polygon or MultiPolygon geometry")
    except (KeyError, IndexError, TypeError, ValueError):
        raise _bad(path, f"{key}.coordinates", "…", "[[[x, y], …]] rings of numbers") from None
    rings = [r[:-1] if len(r) > 1 and np.array_equal(r[0], r[-1]) else r for r in rings]
    rings = [r for r in rings if len(r) >= 3]
    if not rings:
        raise _bad(path, f"{key}.coordinates", 0, "a ring with at least three corners")
    return max(rings, key=lambda r: abs(_area(r)))


def _area(ring: np.ndarray) -> float:
    """Signed area (m²) of an (N, 2) ring (positive counter-clockwise)."""
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _city_lot(path: str, oid: str, ref: str) -> Lot:
    from ..importers.cityjson import read_cityjson

    city = read_cityjson(path, object_id=oid)
    mesh = city.mesh.weld(1e-6)
    ground = mesh.select("ground")
    ring = None
    if ground.any():  # the boundary of the ground surfaces' union
        ring = _outline(mesh, _edges(mesh, np.flatnonzero(ground)))
    if ring is None:  # the walls' lowest edges
        e = _edges(mesh, np.arange(mesh.n_faces))
        z = mesh.points[:, 2]
        low = z <= z.min() + LOW
        ring = _outline(mesh, e[low[e].all(axis=1)])
    if ring is None:  # the convex hull of the lowest corners
        used = np.unique(mesh.face_points)
        pts = mesh.points[used]
        ring = _hull(pts[pts[:, 2] <= pts[:, 2].min() + LOW][:, :2])
    if len(ring) < 3:
        raise _bad(path, "CityObjects", oid, "a Building with a footprint of at least three corners")
    occ = city.occluders if city.occluders.n_faces else None
    return Lot(ring, city.shift, occ, ref)


def _edges(mesh: Mesh, faces: np.ndarray) -> np.ndarray:
    """(E, 2) int64 point pairs of the edges of ``faces`` (an edge of two of them appears twice)."""
    from .common import corner_offsets

    corners, offs = corner_offsets(mesh, faces)
    a = mesh.face_points[corners]
    nxt = mesh.face_points[mesh.next_corner()[corners]]
    return np.stack([a, nxt], axis=1).astype(np.int64)


def _outline(mesh: Mesh, edges: np.ndarray) -> np.ndarray | None:
    """(N, 2) corners of the largest loop made of the edges used once (an edge shared by two faces is inside),
    or None when they do not form loops (a corner on other than two such edges)."""
    if len(edges) == 0:
        return None
    key = np.sort(edges, axis=1)
    uniq, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    once = uniq[count.reshape(-1) == 1]
    if len(once) < 3:
        return None
    deg = np.bincount(once.reshape(-1), minlength=mesh.n_points)
    if (deg[once.reshape(-1)] != 2).any():
        return None
    nbr: dict[int, list[int]] = {}
    for a, b in once.tolist():  # a lot's corners: read once per build
        nbr.setdefault(a, []).append(b)
        nbr.setdefault(b, []).append(a)
    loops, seen = [], set()
    for start in nbr:
        if start in seen:
            continue
        loop, prev, cur = [start], -1, start
        seen.add(start)
        while True:
            a, b = nbr[cur]
            nxt = b if a == prev else a
            if nxt == start:
                break
            loop.append(nxt)
            seen.add(nxt)
            prev, cur = cur, nxt
        loops.append(mesh.points[loop][:, :2])
    ring = max(loops, key=lambda r: abs(_area(r)))
    return _drop_collinear(ring)


def _drop_collinear(ring: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """``ring`` without corners on the straight line of their neighbours (or repeated)."""
    a, b = np.roll(ring, 1, axis=0) - ring, np.roll(ring, -1, axis=0) - ring
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    scale = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    keep = np.abs(cross) > tol * np.maximum(scale, 1e-300)
    return ring[keep]


def _hull(pts: np.ndarray) -> np.ndarray:
    """(H, 2) convex hull of (P, 2) points, counter-clockwise (Andrew's monotone chain)."""
    pts = np.unique(pts, axis=0)
    if len(pts) < 3:
        return pts

    def turn(o, a, b) -> float:  # z of (a − o) × (b − o)
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    def half(seq):
        out: list = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(pts[::-1]))
