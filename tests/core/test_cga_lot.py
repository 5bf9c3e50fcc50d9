"""A rule file's lot from outside the file: GeoJSON polygons and CityJSON building footprints (ground surface,
lowest wall edges, convex hull), recentred; the CityJSON file's other buildings occlude; ``--lot`` and
``--occluders`` of ``python -m core build``."""

import json
import os

import numpy as np
import pytest
from grammar_util import signed_volume

from core.__main__ import main
from core.errors import ProblemList
from core.grammar import build
from core.grammar.cga_file import compile_rules
from core.grammar.lots import read_lot
from core.importers.cityjson import read_cityjson
from core.meshio import read_ply
from core.presets import preset_path

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "cityjson")
ROTTERDAM = os.path.join(DATA, "rotterdam_one.json") + "#{CD98680D-A8DD-4106-A18E-15EE2A908D75}"
DELFT = os.path.join(DATA, "delft_1b.json") + "#b1105d28c-00ba-11e6-b420-2bdcc4ab5d7f"
DH = os.path.join(DATA, "DH_01_subs.city.json")
needs_data = pytest.mark.skipif(not os.path.isdir(DATA), reason="shared CityJSON data not present")

MASS = "Lot --> extrude(3) Mass\n"
L_RING = [[1000, 2000], [1012, 2000], [1012, 2004], [1004, 2004], [1004, 2010], [1000, 2010], [1000, 2000]]


def area(ring):
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def geojson(tmp_path, name="lots.geojson"):
    rect = [[500, 500], [510, 500], [510, 506], [500, 506], [500, 500]]
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [rect]}},
        {"type": "Feature", "properties": {}, "geometry": {"type": "MultiPolygon", "coordinates": [
            [[[0, 0], [1, 0], [1, 1], [0, 0]]], [L_RING, [[1001, 2001], [1002, 2001], [1002, 2002], [1001, 2001]]]]}},
    ]}
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return str(path)


def test_geojson_features_are_recentred_lots(tmp_path):
    path = geojson(tmp_path)
    first = read_lot(path)
    np.testing.assert_allclose(first.footprint, [[-5, -3], [5, -3], [5, 3], [-5, 3]])  # closing corner dropped
    np.testing.assert_allclose(first.shift, [505, 503, 0])
    assert first.occluders is None
    assert read_lot(path + "#0").flat() == first.flat()
    # a MultiPolygon gives its largest polygon's outer ring (the hole is left out)
    lot = read_lot(path + "#1")
    np.testing.assert_allclose(lot.shift, [1006, 2005, 0])
    np.testing.assert_allclose(lot.footprint, np.array(L_RING[:-1]) - [1006, 2005])
    model = build(compile_rules(MASS, "t.cga", lot=lot.flat()))
    assert signed_volume(model.mesh) == pytest.approx(3 * 72.0, rel=1e-12)  # 12 × 4 + 4 × 6 m² × 3 m


def test_a_lot_replaces_the_file_footprint(tmp_path):
    lot = read_lot(geojson(tmp_path))
    text = "footprint(0, 0, 2, 0, 2, 2, 0, 2)\n" + MASS
    assert signed_volume(build(compile_rules(text, "t.cga")).mesh) == pytest.approx(12.0)
    assert signed_volume(build(compile_rules(text, "t.cga", lot=lot.flat())).mesh) == pytest.approx(180.0)
    with pytest.raises(ProblemList, match="a first rule extruding the lot"):
        compile_rules("Lot --> primitiveCube(2, 2, 2) Mass\n", "t.cga", lot=lot.flat())


def test_lot_errors_name_the_file(tmp_path):
    path = geojson(tmp_path)
    with pytest.raises(ProblemList, match=r"a feature index in 0\.\.1"):
        read_lot(path + "#2")
    with pytest.raises(ProblemList, match="a whole number"):
        read_lot(path + "#x")
    point = tmp_path / "p.geojson"
    point.write_text(json.dumps({"type": "Point", "coordinates": [0, 0]}))
    with pytest.raises(ProblemList, match="a Polygon or MultiPolygon geometry"):
        read_lot(str(point))
    with pytest.raises(ProblemList, match="a readable GeoJSON or CityJSON file"):
        read_lot(str(tmp_path / "missing.geojson"))


@needs_data
def test_cityjson_ground_surface_is_the_lot():
    lot = read_lot(ROTTERDAM)
    assert len(lot.footprint) == 4 and lot.occluders is None
    assert abs(area(lot.footprint)) == pytest.approx(61.089361, abs=1e-5)
    np.testing.assert_allclose(lot.footprint.min(axis=0), [-5.551, -5.765], atol=1e-9)
    np.testing.assert_allclose(lot.footprint.max(axis=0), [5.551, 5.765], atol=1e-9)
    np.testing.assert_allclose(lot.shift, [90938.528, 435647.363, 0.0], atol=1e-6)
    model = build(compile_rules(MASS, "t.cga", lot=lot.flat()))
    assert signed_volume(model.mesh) == pytest.approx(3 * 61.089361, abs=1e-4)


@needs_data
def test_cityjson_without_ground_takes_its_walls_lowest_edges():
    # an LoD1 building of 75 roof and 154 wall faces and no ground: a concave outline of 77 corners
    lot = read_lot(DELFT)
    assert len(lot.footprint) == 77
    assert abs(area(lot.footprint)) == pytest.approx(992.931005, abs=1e-5)
    np.testing.assert_allclose(np.abs(lot.footprint).max(axis=0), [36.608, 21.6955], atol=1e-9)
    model = build(compile_rules(MASS + "Mass --> comp(f) { top: Top }\nTop --> roofHip(30) Roof\n", "t.cga",
                                lot=lot.flat()))
    assert model.mesh.symbol_counts()["Roof"] >= 77


def test_cityjson_hull_when_the_lowest_edges_make_no_loop(tmp_path):
    # two walls of a corner, no ground: the lowest corners (0,0), (4,0), (4,3) give their convex hull
    verts = [[0, 0, 0], [4, 0, 0], [4, 3, 0], [0, 0, 3], [4, 0, 3], [4, 3, 3]]
    objects = {"b": {"type": "Building", "geometry": [
        {"type": "MultiSurface", "lod": "1", "boundaries": [[[0, 1, 4, 3]], [[1, 2, 5, 4]]]}]}}
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"type": "CityJSON", "version": "2.0", "CityObjects": objects, "vertices": verts}))
    lot = read_lot(f"{path}#b")
    assert abs(area(lot.footprint)) == pytest.approx(6.0)
    np.testing.assert_allclose(np.sort(lot.footprint + lot.shift[:2], axis=0), [[0, 0], [4, 0], [4, 3]])
    with pytest.raises(ProblemList, match="FILE.json#ID"):
        read_lot(str(path))


def _city(tmp_path):
    """Two 4 m cubes side by side (x 0 … 4 and 4 … 8) as CityJSON buildings 'a' and 'b' with ground surfaces."""
    def cube(x0):
        v = [[x0, 0, 0], [x0 + 4, 0, 0], [x0 + 4, 4, 0], [x0, 4, 0], [x0, 0, 4], [x0 + 4, 0, 4], [x0 + 4, 4, 4],
             [x0, 4, 4]]
        return v, [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]

    va, fa = cube(0)
    vb, fb = cube(4)
    sem = {"surfaces": [{"type": "GroundSurface"}, {"type": "RoofSurface"}, {"type": "WallSurface"}],
           "values": [[0, 1, 2, 2, 2, 2]]}
    objects = {k: {"type": "Building", "geometry": [{"type": "Solid", "lod": "2", "semantics": sem,
                                                        "boundaries": [[[[o + i for i in f]] for f in faces]]}]}
               for k, o, faces in (("a", 0, fa), ("b", 8, fb))}
    path = tmp_path / "two.json"
    path.write_text(json.dumps({"type": "CityJSON", "version": "2.0", "CityObjects": objects,
                                "vertices": [[x + 100, y + 200, z] for x, y, z in va + vb]}))
    return str(path)


PARTY = MASS + "Mass --> comp(f) { side: Wall }\nWall --> case touches(inter): Party else: Open\n"


def test_the_other_buildings_of_the_file_occlude(tmp_path):
    lot = read_lot(_city(tmp_path) + "#a")
    np.testing.assert_allclose(lot.shift, [102, 202, 0])
    np.testing.assert_allclose(lot.occluders.points[np.unique(lot.occluders.face_points)].min(axis=0), [2, -2, 0])
    mesh = build(compile_rules(PARTY, "t.cga", lot=lot.flat()), occluders=lot.occluders).mesh
    assert mesh.symbol_counts()["Party"] == 1 and mesh.symbol_counts()["Open"] == 3
    assert mesh.centroids()[mesh.select("Party")][0].tolist() == pytest.approx([2.0, 0.0, 1.5])


def test_cli_lot_and_occluders(tmp_path, capsys):
    city = _city(tmp_path)
    rules = tmp_path / "party.cga"
    rules.write_text(PARTY)
    out, summary = tmp_path / "m.ply", tmp_path / "m.json"
    assert main(["build", str(rules), "--lot", city + "#a", "-o", str(out), "--json", str(summary)]) == 0
    assert json.loads(summary.read_text())["symbols"] == {"Mass": 2, "Party": 1, "Open": 3}
    # a GeoJSON lot beside another building given with --occluders (moved as the lot was)
    lots = tmp_path / "a.geojson"
    lots.write_text(json.dumps({"type": "Polygon", "coordinates": [[[100, 200], [104, 200], [104, 204], [100, 204]]]}))
    assert main(["build", str(rules), "--lot", str(lots), "--occluders", city + "#b", "-o", str(out),
                 "--json", str(summary)]) == 0
    assert json.loads(summary.read_text())["symbols"] == {"Mass": 2, "Party": 1, "Open": 3}
    assert main(["build", str(rules), "--lot", str(lots), "-o", str(out), "--json", str(summary)]) == 0
    assert json.loads(summary.read_text())["symbols"] == {"Mass": 2, "Open": 4}
    # a TOML preset: its extrude footprint is replaced; a preset without an extrude node is refused
    toml = tmp_path / "lot.toml"
    toml.write_text('[building]\nname = "lot"\n\n[[nodes]]\ntype = "extrude"\nheight = 2.0\nsymbol = "m"\n')
    assert main(["build", str(toml), "--lot", str(lots), "-o", str(out)]) == 0
    assert signed_volume(read_ply(str(out))) == pytest.approx(32.0)
    assert main(["build", preset_path("buildings", "mudbrick_house"), "--lot", str(lots), "-o", str(out)]) == 2
    assert "a preset with an extrude node" in capsys.readouterr().err
    assert main(["build", str(rules), "--lot", str(tmp_path / "none.geojson"), "-o", str(out)]) == 2
    assert "none.geojson" in capsys.readouterr().err


@needs_data
def test_dh_neighbours_keep_their_places():
    ids = ["GUID_3D7D60B9-8F3A-4D3B-A3E5-CD9B5565A5B2", "GUID_8CE54418-E2F7-49A7-9A8D-C3D172BA62C4"]
    a, b = read_lot(f"{DH}#{ids[0]}"), read_lot(f"{DH}#{ids[1]}")
    assert len(a.footprint) == 4 and abs(area(a.footprint)) == pytest.approx(51.8856695, abs=1e-6)
    # the neighbours are moved by the lot's shift: building 2 stands in a's occluders where it stands in the file
    occ = a.occluders
    part = occ.subset(occ.attrs["object"] == 0)
    pts = part.points[np.unique(part.face_points)]
    own = read_cityjson(DH.split("#")[0], ids[1])
    np.testing.assert_allclose(pts.min(axis=0), own.mesh.points.min(axis=0) + own.shift - a.shift, atol=1e-9)
    np.testing.assert_allclose(pts.max(axis=0), own.mesh.points.max(axis=0) + own.shift - a.shift, atol=1e-9)
    assert occ.n_faces == 61 and len(b.footprint) == 4


@needs_data
def test_party_walls_of_a_delft_row_house():
    # a row house of Delft's LoD1 blocks: its neighbours in the file (159 buildings, moved as it was) stand against
    # three of its eight walls
    lot = read_lot(os.path.join(DATA, "delft.json") + "#b11267a1d-00ba-11e6-b420-2bdcc4ab5d7f")
    assert len(lot.footprint) == 8 and len(np.unique(lot.occluders.attrs["object"])) == 159
    counts = build(compile_rules(PARTY, "t.cga", lot=lot.flat()), occluders=lot.occluders).mesh.symbol_counts()
    assert counts["Party"] == 3 and counts["Open"] == 5
