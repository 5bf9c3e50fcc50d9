"""The plan of a district: every top-level Building of a CityJSON file (its BuildingParts included) with its
footprint, its surface area (the weight of its job) and the neighbours within a radius that block its rain.

The file is read once, in the process that submits the jobs. A building whose geometry cannot be read (no
surface, a vertex index out of range) is planned with its error: it is reported by id, never aged, and is
nobody's occluder; the others are planned as usual.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import chain

import numpy as np

from ..cache import file_digest
from ..errors import Problem, ProblemList
from ..importers.cityjson import _collect, _Faces, building_ids, load_document, vertices

DEFAULT_RADIUS = 50.0
"""Metres between footprints (bounding boxes in x and y) within which a neighbour blocks a building's rain."""
_CHUNK = 4096  # buildings whose candidate neighbours are expanded at once


@dataclass
class PlannedBuilding:
    """One building of the district: ``id`` (the CityJSON id), ``folder`` (its folder name under DIR), its
    bounds ``lo``/``hi`` (3,) in the file's metres, ``area`` (m² of surface), ``neighbours`` (ids, file order)
    and ``error`` (why it cannot be aged, or None)."""

    id: str
    folder: str
    lo: np.ndarray
    hi: np.ndarray
    area: float = 0.0
    neighbours: list[str] = field(default_factory=list)
    error: str | None = None


@dataclass
class DistrictPlan:
    """The buildings of ``path`` (sha256 ``digest``) in file order, ``radius`` of the neighbour search and
    ``shift`` (3,): the metres subtracted from the file's coordinates in the district's aged output."""

    path: str
    digest: str
    buildings: list[PlannedBuilding]
    radius: float
    shift: np.ndarray

    def ok(self) -> list[PlannedBuilding]:
        """The buildings that can be aged."""
        return [b for b in self.buildings if b.error is None]


def folder_name(building_id: str) -> str:
    """A file-system-safe folder name for ``building_id``: the id itself when it is made of letters, digits,
    ``.``, ``_`` and ``-`` only (and is not a dot name), otherwise its safe characters and a short hash."""
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", building_id)[:80].lstrip(".")
    if safe == building_id and safe:
        return safe
    return f"{safe or 'building'}-{hashlib.sha1(building_id.encode('utf-8')).hexdigest()[:10]}"


def _rings_of(doc, bid: str, pts: np.ndarray, path: str) -> tuple[list, str | None]:
    """The surface rings (point indices) of one building and its parts, or ``([], error)``."""
    faces = _Faces()
    try:
        _collect(doc, [bid], None, pts, faces, {bid: 0}, path)
    except ProblemList as exc:
        return [], str(exc)
    except (IndexError, TypeError, ValueError, KeyError, AttributeError) as exc:
        return [], f"unreadable geometry ({type(exc).__name__}: {exc})"
    if not faces.rings:
        return [], "no surface geometry"
    return faces.rings, None


def _ring_figures(pts: np.ndarray, rings: list, owner: np.ndarray, n: int):
    """Per owner (n buildings): area (n,), bounds lo/hi (n, 3) and a bad flag (n,) for vertex indices out of
    range, from the rings (lists of point indices) and each ring's owner."""
    lens = np.fromiter((len(r) for r in rings), np.int64, len(rings))
    flat = np.fromiter(chain.from_iterable(rings), np.int64, int(lens.sum()))
    ring_of = np.repeat(np.arange(len(rings)), lens)
    bad_pt = (flat < 0) | (flat >= len(pts))
    bad = np.zeros(n, bool)
    bad[owner[ring_of[bad_pt]]] = True
    flat = np.where(bad_pt, 0, flat)
    start = np.repeat(np.cumsum(lens) - lens, lens)
    pos = np.arange(len(flat)) - start
    nxt = flat[start + (pos + 1) % np.repeat(lens, lens)]
    cross = np.cross(pts[flat], pts[nxt])
    newell = np.add.reduceat(cross, np.cumsum(lens) - lens, axis=0)
    area = np.bincount(owner, weights=0.5 * np.linalg.norm(newell, axis=1), minlength=n)
    lo = np.full((n, 3), np.inf)
    hi = np.full((n, 3), -np.inf)
    pt_owner = owner[ring_of]
    np.minimum.at(lo, pt_owner, pts[flat])
    np.maximum.at(hi, pt_owner, pts[flat])
    return area, lo, hi, bad


def box_neighbours(lo: np.ndarray, hi: np.ndarray, radius: float) -> list[np.ndarray]:
    """For each of the B boxes (``lo``/``hi`` (B, 2)), the indices (ascending) of the other boxes at most
    ``radius`` away (the gap between the boxes in x and y; overlapping boxes are 0 apart).

    A sweep along x: the boxes sorted by ``lo[:, 0]``, each box's candidates are the sorted run whose lower x
    edge lies within ``radius`` (and the widest box's width) of its own x range, then the exact gap decides;
    candidate pairs are expanded for :data:`_CHUNK` boxes at a time."""
    b = len(lo)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    order = np.argsort(lo[:, 0], kind="stable")
    lx = lo[order, 0]
    widest = float((hi[:, 0] - lo[:, 0]).max(initial=0.0))
    first = np.searchsorted(lx, lo[:, 0] - radius - widest, side="left")
    last = np.searchsorted(lx, hi[:, 0] + radius, side="right")
    found_i, found_j = [], []
    for s in range(0, b, _CHUNK):
        rows = np.arange(s, min(s + _CHUNK, b))
        n = last[rows] - first[rows]
        i = np.repeat(rows, n)
        offs = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        j = order[np.repeat(first[rows], n) + offs]
        gap = np.maximum(0.0, np.maximum(lo[j] - hi[i], lo[i] - hi[j]))
        keep = (np.hypot(gap[:, 0], gap[:, 1]) <= radius) & (i != j)
        found_i.append(i[keep])
        found_j.append(j[keep])
    i = np.concatenate(found_i) if found_i else np.zeros(0, np.int64)
    j = np.concatenate(found_j) if found_j else np.zeros(0, np.int64)
    o = np.lexsort((j, i))
    i, j = i[o], j[o]
    cuts = np.searchsorted(i, np.arange(b + 1))
    return [j[cuts[k]:cuts[k + 1]] for k in range(b)]


def plan_district(path: str, radius: float = DEFAULT_RADIUS, only: Sequence[str] | None = None) -> DistrictPlan:
    """Read the CityJSON file ``path`` and plan its buildings (all of them, or the ids ``only``; neighbours
    always come from the whole file). A ProblemList names the file, key and value of a bad input."""
    if not (radius >= 0.0) or math.isnan(radius):
        raise ProblemList([Problem("--radius", "", radius, "metres >= 0 (inf: every other building)")])
    doc = load_document(path)
    pts = vertices(doc, path)
    ids = building_ids(doc)
    if not ids:
        raise ProblemList([Problem(path, "CityObjects", len(doc["CityObjects"]), "at least one Building")])
    if only is not None:
        known = set(ids)
        missing = [i for i in only if i not in known]
        if missing:
            raise ProblemList([Problem("--only", "", i, f"the id of a Building of {path}") for i in missing])
    rings, owner, errors = [], [], {}
    for k, bid in enumerate(ids):
        got, err = _rings_of(doc, bid, pts, path)
        if err is not None:
            errors[k] = err
        rings.extend(got)
        owner.extend([k] * len(got))
    n = len(ids)
    if rings:
        area, lo, hi, bad = _ring_figures(pts, rings, np.asarray(owner, np.int64), n)
    else:
        area, lo, hi, bad = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n, bool)
    for k in np.flatnonzero(bad):
        errors[int(k)] = "a surface refers to a vertex index out of range"
    valid = np.array([k not in errors for k in range(n)], bool)
    idx = np.flatnonzero(valid)
    near = box_neighbours(lo[idx, :2], hi[idx, :2], float(radius)) if len(idx) else []
    buildings = []
    for k, bid in enumerate(ids):
        lo_k = lo[k] if valid[k] else np.zeros(3)
        hi_k = hi[k] if valid[k] else np.zeros(3)
        buildings.append(PlannedBuilding(bid, folder_name(bid), lo_k, hi_k, float(area[k]) if valid[k] else 0.0,
                                         error=errors.get(k)))
    for j, k in enumerate(idx):
        buildings[k].neighbours = [ids[idx[m]] for m in near[j]]
    if len(idx):
        a, b = lo[idx].min(axis=0), hi[idx].max(axis=0)
        shift = np.array([(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, a[2]])
    else:
        shift = np.zeros(3)
    if only is not None:
        wanted = set(only)
        buildings = [b for b in buildings if b.id in wanted]
    return DistrictPlan(path, file_digest(path), buildings, float(radius), shift)
