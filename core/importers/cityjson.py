"""CityJSON 1.1 / 2.0 buildings as a :class:`~core.mesh.Mesh` with one symbol per face.

A CityJSON file keeps integer vertices with a ``transform`` (scale, translate), CityObjects of many
types and, per object, geometries of several levels of detail. Only ``Building`` objects and their
``BuildingPart`` children are read; MultiSurface, CompositeSurface, Solid, MultiSolid and
CompositeSolid boundaries are flattened to surfaces (outer ring plus holes, holes bridged into the
outer ring so every surface is one polygon). Semantic surfaces map to symbols through a table the
caller may override; surfaces without semantics (LoD1) are told apart by their normals. The result is
recentred: x and y about the centre of the aged buildings' bounds, z from their lowest point.

Parsing walks the JSON lists in Python (file I/O, once per import); the geometry after it is numpy.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import Problem, ProblemList
from ..geom.select import encode_names
from ..mesh import Mesh
from .classify import DEFAULT_SEMANTICS, symbols_of

BUILDING_TYPES = ("Building", "BuildingPart")


@dataclass
class CityBuildings:
    """Buildings read from a CityJSON file.

    Attributes
    ----------
    mesh : the aged buildings; one face per surface, ``attrs["object"]`` (F,) int32 index into ``ids``
    occluders : the file's other buildings (same shift), symbol ``occluder``; empty when none
    ids : list[str], the Building ids in ``mesh`` (parts are merged into their building)
    shift : (3,) float64, subtracted from the file's metric coordinates
    lod : str, the level of detail read
    dropped : surfaces left out (semantic types mapped to None, e.g. ClosureSurface)
    """

    mesh: Mesh
    occluders: Mesh
    ids: list[str]
    shift: np.ndarray
    lod: str
    dropped: int = 0


def _bad(path: str, key: str, value: object, expected: str) -> ProblemList:
    return ProblemList([Problem(str(path), key, value, expected)])


def load_document(path: str) -> dict:
    """The parsed CityJSON document of ``path``; a ProblemList names the file when it is not CityJSON."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except OSError as exc:
        raise _bad(path, "", str(path), f"a readable file ({exc.strerror})") from None
    except (ValueError, RecursionError) as exc:
        raise _bad(path, "", type(exc).__name__, f"a JSON document ({exc})") from None
    if not isinstance(doc, dict) or doc.get("type") != "CityJSON":
        raise _bad(path, "type", doc.get("type") if isinstance(doc, dict) else type(doc).__name__, '"CityJSON"')
    version = str(doc.get("version", ""))
    if not (version.startswith("1.1") or version.startswith("2.")):
        raise _bad(path, "version", version, "CityJSON 1.1 or 2.0")
    if not isinstance(doc.get("CityObjects"), dict) or not isinstance(doc.get("vertices"), list):
        raise _bad(path, "CityObjects", type(doc.get("CityObjects")).__name__, "an object of CityObjects and a "
                   "vertices list")
    return doc


def vertices(doc: Mapping, path: str) -> np.ndarray:
    """(V, 3) float64 metric vertices of ``doc``: the integer list times ``transform.scale`` plus
    ``transform.translate`` (as given when there is no transform)."""
    try:
        v = np.asarray(doc["vertices"], dtype=np.float64).reshape(-1, 3)
    except (ValueError, TypeError):
        raise _bad(path, "vertices", "…", "a list of [x, y, z] numbers") from None
    tr = doc.get("transform")
    if tr:
        try:
            scale = np.asarray(tr.get("scale", (1, 1, 1)), np.float64).reshape(3)
            move = np.asarray(tr.get("translate", (0, 0, 0)), np.float64).reshape(3)
        except (ValueError, TypeError, AttributeError):
            raise _bad(path, "transform", tr, "scale and translate of three numbers each") from None
        v = v * scale + move
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _bad(path, f"vertices[{i}]", doc["vertices"][i], "finite coordinates")
    return v


def _lod_key(lod) -> float:
    try:
        return float(lod)
    except (TypeError, ValueError):
        return -1.0


def _surfaces(geom: Mapping):
    """Yield (rings, semantic surface index or None) for each surface of one geometry object."""
    kind = geom.get("type")
    bounds = geom.get("boundaries") or []
    values = (geom.get("semantics") or {}).get("values")
    if kind in ("MultiSurface", "CompositeSurface"):
        shells, vals = [bounds], [values]
    elif kind == "Solid":
        shells, vals = bounds, values or [None] * len(bounds)
    elif kind in ("MultiSolid", "CompositeSolid"):
        shells = [shell for solid in bounds for shell in solid]
        vals = [v for k, solid in enumerate(bounds)
                for v in ((values[k] if values and k < len(values) else None) or [None] * len(solid))]
    else:
        return
    for shell, sv in zip(shells, vals, strict=False):
        for k, rings in enumerate(shell):
            yield rings, sv[k] if isinstance(sv, list) and k < len(sv) else None


def _newell(p: np.ndarray) -> np.ndarray:
    """(3,) Newell vector (twice the vector area) of one ring's (n, 3) corners."""
    return np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)


def _bridge(rings: list, pts: np.ndarray) -> list[int]:
    """One polygon's point indices from an outer ring and its holes: each hole (wound against the outer
    ring) is joined to the outer loop at the closest pair of corners by a zero-width slit, the holes
    farthest along x first."""
    outer = list(rings[0])
    normal = _newell(pts[outer])
    holes = []
    for h in rings[1:]:
        if len(h) >= 3:  # a hole winds against its outer ring (reversed here when a file has it the same way)
            holes.append(list(h)[::-1] if float(_newell(pts[list(h)]) @ normal) > 0 else list(h))
    holes.sort(key=lambda h: -pts[h, 0].max())
    for hole in holes:
        hp, op = pts[hole], pts[outer]
        d = ((hp[:, None, :] - op[None, :, :]) ** 2).sum(axis=2)
        hi, oi = np.unravel_index(int(np.argmin(d)), d.shape)
        loop = hole[hi:] + hole[:hi] + [hole[hi]]
        outer = outer[:oi + 1] + loop + outer[oi:]
    return outer


@dataclass
class _Faces:
    rings: list = field(default_factory=list)
    sem: list = field(default_factory=list)  # semantic type name or "" per face
    obj: list = field(default_factory=list)


def _collect(doc: Mapping, ids: list[str], lod: str | None, pts: np.ndarray, out: _Faces, obj_of: dict,
             path: str) -> str:
    """Append every surface of the buildings ``ids`` (their parts included) at one LoD; return the LoD."""
    objects = doc["CityObjects"]
    chosen = ""
    for bid in ids:
        members = [bid] + [c for c in objects[bid].get("children", []) or []
                           if objects.get(c, {}).get("type") in BUILDING_TYPES]
        geoms = [(m, g) for m in members for g in objects[m].get("geometry", []) or []
                 if isinstance(g, Mapping) and "boundaries" in g]
        if not geoms:
            continue
        lods = sorted({str(g.get("lod", "")) for _, g in geoms}, key=_lod_key)
        pick = lod if lod is not None else lods[-1]
        if lod is not None and pick not in lods:
            raise _bad(path, f"CityObjects.{bid}.geometry.lod", lod, f"one of the LoDs present: {', '.join(lods)}")
        chosen = max(chosen, pick, key=_lod_key) if chosen else pick
        for _, g in geoms:
            if str(g.get("lod", "")) != pick:
                continue
            sems = (g.get("semantics") or {}).get("surfaces") or []
            for rings, si in _surfaces(g):
                if not rings or len(rings[0]) < 3:
                    continue
                name = ""
                if isinstance(si, int) and 0 <= si < len(sems) and isinstance(sems[si], Mapping):
                    name = str(sems[si].get("type", ""))
                out.rings.append(_bridge(rings, pts) if len(rings) > 1 else list(rings[0]))
                out.sem.append(name)
                out.obj.append(obj_of[bid])
    return chosen


def _mesh(pts: np.ndarray, faces: _Faces, names: list[str]) -> Mesh:
    """A mesh of the collected faces over the file's shared vertex list (unused points dropped), with
    the per-face symbol ``names``, one facade id per surface and ``attrs["object"]``."""
    mesh = Mesh.from_faces(pts, faces.rings)
    mesh.symbol, mesh.symbols = encode_names(names)
    mesh.facade = np.arange(mesh.n_faces, dtype=np.int64)
    mesh.attrs["object"] = np.array(faces.obj, np.int32)
    return mesh.compact()


def building_ids(doc: Mapping) -> list[str]:
    """Ids of the top-level buildings of ``doc`` (Buildings, and BuildingParts without a parent building)."""
    objects = doc["CityObjects"]
    out = []
    for k, o in objects.items():
        if not isinstance(o, Mapping) or o.get("type") not in BUILDING_TYPES:
            continue
        parents = [p for p in o.get("parents", []) or [] if objects.get(p, {}).get("type") in BUILDING_TYPES]
        if not parents:
            out.append(k)
    return out


def read_cityjson(path: str, object_id: str | None = None, lod: str | None = None,
                  semantics: Mapping[str, str | None] | None = None, flat_slope: float = 10.0,
                  wall_tilt: float = 80.0, shift: np.ndarray | None = None, others: Sequence[str] | None = None,
                  doc: Mapping | None = None) -> CityBuildings:
    """Read the buildings of a CityJSON file.

    Parameters
    ----------
    object_id : one Building to age (the others become occluders); all buildings when None
    lod : the level of detail to read (e.g. ``"2"``, ``"1.2"``); the highest present when None
    semantics : CityJSON surface type → symbol (None drops the surface), over :data:`DEFAULT_SEMANTICS`
    flat_slope : roofs sloping less than this many degrees are ``flat_roof``, steeper ones ``roof``
    wall_tilt : without semantics, faces whose normal is within ``90 - wall_tilt`` degrees of horizontal
        are ``wall``; the others ``roof``/``flat_roof`` (facing up) or ``ground`` (facing down)
    shift : (3,) metres subtracted from the file's coordinates; by default the one that recentres the
        aged buildings (pass another file's shift to place this one beside it)
    others : the ids of the other buildings that become occluders (in file order); all of them when None
    doc : the file's parsed document when the caller has it already (:func:`load_document`)
    """
    if not (0.0 <= flat_slope < 90.0) or not math.isfinite(flat_slope):
        raise _bad(path, "flat_slope", flat_slope, "an angle in degrees in [0, 90)")
    doc = load_document(path) if doc is None else doc
    pts = vertices(doc, path)
    ids = building_ids(doc)
    if not ids:
        raise _bad(path, "CityObjects", len(doc["CityObjects"]), "at least one Building")
    if object_id is not None and object_id not in ids:
        near = [i for i in ids if object_id.lower() in i.lower()][:5] or ids[:5]
        raise _bad(path, "CityObjects", object_id, f"the id of a Building, e.g. {', '.join(near)}")
    aged = [object_id] if object_id is not None else ids
    table = {**DEFAULT_SEMANTICS, **(semantics or {})}
    faces = _Faces()
    used_lod = _collect(doc, aged, lod, pts, faces, {b: i for i, b in enumerate(aged)}, path)
    if not faces.rings:
        raise _bad(path, "CityObjects", ", ".join(aged[:3]), "buildings with surface geometry")
    mesh = _mesh(pts, faces, [""] * len(faces.rings))
    names, keep = symbols_of(mesh.normals(), faces.sem, table, flat_slope, wall_tilt)
    kept = _Faces(*([v for v, k in zip(col, keep, strict=True) if k] for col in (faces.rings, faces.sem, faces.obj)))
    mesh = _mesh(pts, kept, [n for n, k in zip(names, keep, strict=True) if k])
    lo = mesh.points.min(axis=0)
    hi = mesh.points.max(axis=0)
    if shift is None:
        shift = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    shift = np.asarray(shift, np.float64).reshape(3)
    mesh.points = mesh.points - shift
    rest = [i for i in ids if i not in set(aged)]
    if others is not None:
        wanted = set(others)
        rest = [i for i in rest if i in wanted]
    occluders = _occluders(doc, pts, rest, shift, path)
    return CityBuildings(mesh, occluders, aged, shift, used_lod, int((~keep).sum()))


def _occluders(doc: Mapping, pts: np.ndarray, ids: list[str], shift: np.ndarray, path: str) -> Mesh:
    """Every surface of the buildings ``ids`` (highest LoD) as one mesh of symbol ``occluder``, moved by
    ``shift``."""
    occ = _Faces()
    if ids:
        _collect(doc, ids, None, pts, occ, {b: i for i, b in enumerate(ids)}, path)
    if not occ.rings:
        return Mesh.empty()
    out = _mesh(pts, occ, ["occluder"] * len(occ.rings))
    out.points = out.points - np.asarray(shift, np.float64).reshape(3)
    return out


def neighbours(path: str, exclude: list[str], shift) -> Mesh:
    """The buildings of the CityJSON file ``path`` other than ``exclude`` (ids), moved by ``shift`` (3,) as the
    aged ones were: the rain occluders of buildings imported from that file."""
    doc = load_document(path)
    pts = vertices(doc, path)
    skip = set(exclude)
    return _occluders(doc, pts, [i for i in building_ids(doc) if i not in skip], shift, path)
