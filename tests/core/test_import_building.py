"""Building files that the grammar did not make: OBJ, PLY and CityJSON references as procedural models."""

import json

import numpy as np
import pytest

from core.errors import ProblemList
from core.importers.building import load_mesh_building
from core.importers.refs import is_mesh_file, split_reference
from core.mesh import Mesh
from core.meshio import write_ply

# a 4 × 4 × 3 box with a gable-like sloped top face pair, as plain OBJ (outward faces)
BOX_OBJ = """v 0 0 0\nv 4 0 0\nv 4 4 0\nv 0 4 0\nv 0 0 3\nv 4 0 3\nv 4 4 3\nv 0 4 3\nv 2 0 5\nv 2 4 5
f 1 4 3 2\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8
f 5 6 9\nf 7 8 10\nf 6 7 10 9\nf 8 5 9 10
"""


def test_references():
    assert split_reference("city.json#b1") == ("city.json", "b1")
    assert split_reference("city.json") == ("city.json", None)
    assert is_mesh_file("a/b.city.json#x") and is_mesh_file("h.OBJ") and is_mesh_file("h.ply")
    assert not is_mesh_file("presets/buildings/mudbrick_house.toml")


def test_obj_without_materials_gets_symbols_from_normals(tmp_path):
    path = tmp_path / "box.obj"
    path.write_text(BOX_OBJ)
    b = load_mesh_building(str(path))
    assert b.model.mesh.symbol_counts() == {"ground": 1, "roof": 2, "wall": 6}
    assert b.occluders is None and b.model.inserts.n == 0
    np.testing.assert_array_equal(b.model.mesh.facade, np.arange(9))


def test_obj_materials_are_symbols(tmp_path):
    path = tmp_path / "box.obj"
    lines = BOX_OBJ.splitlines()
    path.write_text("\n".join(lines[:10] + ["usemtl plaster"] + lines[10:15] + ["usemtl tiles"] + lines[15:]) + "\n")
    counts = load_mesh_building(str(path)).model.mesh.symbol_counts()
    assert counts == {"plaster": 5, "tiles": 4}


def test_ply_symbols_round_trip(tmp_path):
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    mesh = Mesh.from_faces(pts, [[0, 1, 2, 3]], symbol="flat_roof")
    path = str(tmp_path / "m.ply")
    write_ply(path, mesh)
    assert load_mesh_building(path).model.mesh.symbol_counts() == {"flat_roof": 1}


def test_cityjson_reference_with_id(tmp_path):
    verts = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 0, 0], [6, 0, 0], [6, 1, 0], [5, 1, 0]]
    doc = {"type": "CityJSON", "version": "1.1", "vertices": verts, "CityObjects": {
        "a": {"type": "Building", "geometry": [{"type": "MultiSurface", "lod": "1", "boundaries": [[[0, 1, 2, 3]]]}]},
        "b": {"type": "Building", "geometry": [{"type": "MultiSurface", "lod": "1", "boundaries": [[[4, 5, 6, 7]]]}]},
    }}
    path = tmp_path / "c.json"
    path.write_text(json.dumps(doc))
    b = load_mesh_building(f"{path}#b")
    assert b.model.mesh.n_faces == 1 and b.occluders is not None and b.occluders.n_faces == 1


@pytest.mark.parametrize("name, text, match", [
    ("h.stl", "solid", "'.stl': expected a TOML preset or a .json"),
    ("h.obj", "v 0 0 0\n", "faces = 0"),
    ("h.obj#x", "v 0 0 0\n", "no object id"),
])
def test_bad_files(tmp_path, name, text, match):
    path = tmp_path / name.split("#")[0]
    path.write_text(text)
    with pytest.raises(ProblemList, match=match):
        load_mesh_building(str(tmp_path / name))
