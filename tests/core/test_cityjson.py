"""CityJSON import: transform, object types, LoD choice, holes, semantics, normals, recentring, errors."""

import json
import os

import numpy as np
import pytest

from core.errors import ProblemList
from core.importers.cityjson import building_ids, read_cityjson
from core.importers.classify import classify_by_normal, symbols_of

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "cityjson")
SHARED = sorted(f for f in os.listdir(DATA) if f.endswith(".json")) if os.path.isdir(DATA) else []


def _cube(v0: int, size: int) -> tuple[list, list]:
    """Vertices and the six outward faces (as CityJSON rings) of an axis-aligned cube."""
    s = size
    verts = [[0, 0, 0], [s, 0, 0], [s, s, 0], [0, s, 0], [0, 0, s], [s, 0, s], [s, s, s], [0, s, s]]
    faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    return verts, [[[v0 + i for i in f]] for f in faces]


def _write(tmp_path, objects, vertices, version="2.0", transform=None):
    doc = {"type": "CityJSON", "version": version, "CityObjects": objects, "vertices": vertices}
    if transform:
        doc["transform"] = transform
    path = tmp_path / "city.json"
    path.write_text(json.dumps(doc))
    return str(path)


SEM = {"surfaces": [{"type": "GroundSurface"}, {"type": "RoofSurface"}, {"type": "WallSurface"}],
       "values": [[0, 1, 2, 2, 2, 2]]}


def test_solid_with_transform_semantics_and_recentring(tmp_path):
    verts, faces = _cube(0, 4000)
    path = _write(tmp_path, {"b": {"type": "Building", "geometry": [
        {"type": "Solid", "lod": "2", "boundaries": [faces], "semantics": SEM}]}}, verts,
        transform={"scale": [0.001, 0.001, 0.001], "translate": [1000.0, 2000.0, 5.0]})
    city = read_cityjson(path)
    m = city.mesh
    assert m.n_faces == 6 and m.n_points == 8
    assert m.symbol_counts() == {"ground": 1, "flat_roof": 1, "wall": 4}  # a level roof is a flat roof
    np.testing.assert_allclose(m.points.min(axis=0), [-2, -2, 0])
    np.testing.assert_allclose(m.points.max(axis=0), [2, 2, 4])
    np.testing.assert_allclose(city.shift, [1002, 2002, 5])
    assert city.ids == ["b"] and city.lod == "2" and city.occluders.n_faces == 0
    np.testing.assert_array_equal(m.facade, np.arange(6))  # one facade per surface


def test_highest_lod_by_default_and_lod_choice(tmp_path):
    verts, faces = _cube(0, 2)
    lod1 = {"type": "MultiSurface", "lod": "1", "boundaries": [f for f in faces[:2]]}
    lod2 = {"type": "Solid", "lod": "2.2", "boundaries": [faces]}
    path = _write(tmp_path, {"b": {"type": "Building", "geometry": [lod1, lod2]}}, verts)
    assert read_cityjson(path).mesh.n_faces == 6
    city = read_cityjson(path, lod="1")
    assert city.mesh.n_faces == 2 and city.lod == "1"
    with pytest.raises(ProblemList, match="one of the LoDs present: 1, 2.2"):
        read_cityjson(path, lod="3")


def test_building_parts_merge_and_other_buildings_occlude(tmp_path):
    va, fa = _cube(0, 2)
    vb, fb = _cube(8, 2)
    vb = [[x + 10, y, z] for x, y, z in vb]
    objects = {
        "house": {"type": "Building", "children": ["house-1"]},
        "house-1": {"type": "BuildingPart", "parents": ["house"],
                    "geometry": [{"type": "CompositeSolid", "lod": "2", "boundaries": [[fa]]}]},
        "shed": {"type": "Building", "geometry": [{"type": "Solid", "lod": "2", "boundaries": [fb]}]},
        "road": {"type": "Road", "geometry": [{"type": "MultiSurface", "lod": "1", "boundaries": [fa[0]]}]},
    }
    path = _write(tmp_path, objects, va + vb)
    doc = json.loads(open(path).read())
    assert building_ids(doc) == ["house", "shed"]
    both = read_cityjson(path)
    assert both.mesh.n_faces == 12 and both.occluders.n_faces == 0
    np.testing.assert_array_equal(np.bincount(both.mesh.attrs["object"]), [6, 6])
    one = read_cityjson(path, object_id="house")
    assert one.mesh.n_faces == 6 and one.occluders.n_faces == 6
    assert set(one.occluders.symbols) == {"occluder"}
    # the occluder keeps its place beside the aged building (same shift)
    np.testing.assert_allclose(one.occluders.points.min(axis=0), [9, -1, 0])
    with pytest.raises(ProblemList, match="'hose'.*the id of a Building"):
        read_cityjson(path, object_id="hose")


def test_surface_with_a_hole_keeps_its_area(tmp_path):
    outer = [[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]]
    hole = [[3, 3, 0], [3, 6, 0], [6, 6, 0], [6, 3, 0]]
    ring = [3, 2, 1, 0]  # facing down
    for inner in ([4, 7, 6, 5], [4, 5, 6, 7]):  # against the outer ring, as the standard says, and not
        path = _write(tmp_path, {"p": {"type": "Building", "geometry": [
            {"type": "MultiSurface", "lod": "2", "boundaries": [[ring, inner]]}]}}, outer + hole)
        _check_holed(read_cityjson(path).mesh)


def _check_holed(m):
    assert m.n_faces == 1 and m.face_sizes()[0] == 10  # 4 + 4 + the two slit corners
    tris, _ = m.triangulate()
    p = m.points
    area = 0.5 * np.linalg.norm(np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]]), axis=1)
    assert area.sum() == pytest.approx(100 - 9)
    assert m.symbols == ["ground"]  # no semantics, facing down


def test_semantic_table_override_and_closure_dropped(tmp_path):
    verts, faces = _cube(0, 2)
    sem = {"surfaces": [{"type": "ClosureSurface"}, {"type": "RoofSurface"}, {"type": "WallSurface"},
                        {"type": "InstallationSurface"}], "values": [[0, 1, 2, 2, 3, None]]}
    path = _write(tmp_path, {"b": {"type": "Building", "geometry": [
        {"type": "Solid", "lod": "2", "boundaries": [faces], "semantics": sem}]}}, verts)
    city = read_cityjson(path)
    assert city.dropped == 1
    # unknown types keep their own name; a face without a value is classified by its normal
    assert city.mesh.symbol_counts() == {"flat_roof": 1, "wall": 3, "installation": 1}
    custom = read_cityjson(path, semantics={"WallSurface": "plaster", "ClosureSurface": "closure"})
    assert custom.mesh.symbol_counts() == {"closure": 1, "flat_roof": 1, "plaster": 2, "installation": 1,
                                           "wall": 1}


def test_classify_by_normal_angles():
    deg = np.radians([0.0, 5.0, 30.0, 85.0, 90.0, 120.0, 180.0])
    normals = np.stack([np.sin(deg), np.zeros_like(deg), np.cos(deg)], axis=1)
    assert list(classify_by_normal(normals)) == ["flat_roof", "flat_roof", "roof", "wall", "wall", "ground",
                                                 "ground"]
    names, keep = symbols_of(normals[:3], ["RoofSurface", "RoofSurface", "RoofSurface"], {"RoofSurface": "roof"})
    assert names == ["flat_roof", "flat_roof", "roof"] and keep.all()


@pytest.mark.parametrize("doc, match", [
    ({"type": "Feature"}, "'Feature': expected \"CityJSON\""),
    ({"type": "CityJSON", "version": "1.0", "CityObjects": {}, "vertices": []}, "CityJSON 1.1 or 2.0"),
    ({"type": "CityJSON", "version": "2.0", "CityObjects": {}, "vertices": []}, "at least one Building"),
    ({"type": "CityJSON", "version": "2.0", "CityObjects": {"b": {"type": "Building", "geometry": []}},
      "vertices": [[0, 0, "x"]]}, "vertices"),
])
def test_bad_documents_name_file_key_and_value(tmp_path, doc, match):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ProblemList, match=match) as err:
        read_cityjson(str(path))
    assert "bad.json" in str(err.value)


def test_not_json_and_missing_file(tmp_path):
    path = tmp_path / "x.json"
    path.write_text("{nope")
    with pytest.raises(ProblemList, match="a JSON document"):
        read_cityjson(str(path))
    with pytest.raises(ProblemList, match="a readable file"):
        read_cityjson(str(tmp_path / "missing.json"))


@pytest.fixture(params=SHARED or [None])
def shared_file(request):
    if request.param is None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"the shared CityJSON buildings are missing at {DATA}")
        pytest.skip("shared CityJSON data not present")
    return os.path.join(DATA, request.param)


def test_every_shared_building_imports_closed_and_recentred(shared_file):
    city = read_cityjson(shared_file)
    m = city.mesh
    assert m.n_faces > 0 and np.isfinite(m.points).all()
    lo, hi = m.bounds()
    assert lo[2] == pytest.approx(0.0) and abs(lo[0] + hi[0]) < 1e-6 and abs(lo[1] + hi[1]) < 1e-6
    assert hi[2] < 100  # metres, not millimetres
    assert {"wall"} <= set(m.symbol_counts()) <= {"wall", "roof", "flat_roof", "ground"}
    # every building's shell encloses a positive volume: faces are outward
    tris, tf = m.triangulate()
    p = m.points
    vol = np.einsum("ij,ij->i", p[tris[:, 0]], np.cross(p[tris[:, 1]], p[tris[:, 2]])) / 6.0
    per_object = np.bincount(m.attrs["object"][tf], weights=vol, minlength=len(city.ids))
    assert (per_object > 0).all()
