"""Any building file as a procedural model: a TOML preset (built by the grammar), CityJSON, OBJ or PLY.

``FILE#ID`` names one CityObject of a CityJSON file: it is aged and the file's other buildings are
returned as occluders. Meshes without symbols (an OBJ without ``usemtl``, a PLY without a ``symbol``
property) get walls, roofs, flat roofs and ground from their face normals, as LoD1 city models do.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import Problem, ProblemList
from ..geom.select import encode_names
from ..grammar.model import ProceduralModel
from ..mesh import Mesh
from ..meshio import read_obj, read_ply
from .cityjson import read_cityjson
from .classify import classify_by_normal
from .refs import split_reference


@dataclass
class ImportedBuilding:
    """A building read from a mesh file: its model (no inserts) and the meshes that only block rain."""

    model: ProceduralModel
    occluders: Mesh | None
    source: str
    shift: np.ndarray | None = None  # what was subtracted from the file's coordinates (CityJSON)


def name_by_normals(mesh: Mesh) -> Mesh:
    """``mesh`` with walls / roofs / flat roofs / ground from its normals when it has no symbols of its own
    (every face on the empty symbol); otherwise ``mesh`` unchanged."""
    if mesh.n_faces == 0 or any(mesh.symbols[i] for i in np.unique(mesh.symbol)):
        return mesh
    out = mesh.copy()
    out.symbol, out.symbols = encode_names(classify_by_normal(mesh.normals()).tolist())
    return out


def load_mesh_building(ref: str, lod: str | None = None, shift: np.ndarray | None = None) -> ImportedBuilding:
    """Read ``ref`` (``FILE`` or ``FILE#ID``, a CityJSON, OBJ or PLY file) as an ageable building.

    CityJSON buildings are recentred (see :func:`core.importers.cityjson.read_cityjson`), or moved by
    ``shift`` when given; OBJ and PLY keep their coordinates. A ProblemList names the file for an
    unknown suffix, an ``#ID`` on a file that has no objects, or a file with no faces.
    """
    path, oid = split_reference(ref)
    low = path.lower()
    if low.endswith(".json"):
        city = read_cityjson(path, object_id=oid, lod=lod, shift=shift)
        occ = city.occluders if city.occluders.n_faces else None
        return ImportedBuilding(ProceduralModel(city.mesh), occ, path, city.shift)
    if oid is not None:
        raise ProblemList([Problem(path, "#id", oid, "no object id: only CityJSON files hold several objects")])
    if low.endswith(".obj"):
        mesh = read_obj(path)
    elif low.endswith(".ply"):
        mesh = read_ply(path)
    else:
        raise ProblemList([Problem(path, "", os.path.splitext(path)[1] or path,
                                   "a TOML preset or a .json (CityJSON), .obj or .ply file")])
    if mesh.n_faces == 0:
        raise ProblemList([Problem(path, "faces", 0, "a mesh with at least one face")])
    mesh = name_by_normals(mesh)
    if (mesh.facade < 0).all():
        mesh.facade = np.arange(mesh.n_faces, dtype=np.int64)
    return ImportedBuilding(ProceduralModel(mesh), None, path)
