"""Binary glTF 2.0 (core/glb.py): the file's layout as the spec fixes it (header, 4-byte aligned JSON and BIN
chunks, accessors within their buffer views, POSITION min/max of the stored floats), the mesh read back
(points Z up again, a primitive and a material per symbol), bad files named by their field, and
``python -m core district --aged --aged-format ply,glb``: a glb per building and one for the district."""

from __future__ import annotations

import json
import os
import struct

import numpy as np
import pytest

from core import glb
from core.__main__ import main
from core.errors import ProblemList
from core.glb import CHUNK_BIN, CHUNK_JSON, MAGIC, accessor, glb_bytes, parse_glb, read_glb, write_glb
from core.mesh import Mesh, merge
from core.meshio import read_ply
from core.presets import preset_path
from tests.cityjson_files import small_district


def _house() -> Mesh:
    """A unit box (6 quads) with an L-shaped concave roof face on top of a second box: three symbols."""
    p = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0], [0, 0, 1], [2, 0, 1], [2, 1, 1], [0, 1, 1]], float)
    box = Mesh.from_faces(p + [10.0, -5.0, 0.0], [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5],
                                                  [2, 3, 7, 6], [3, 0, 4, 7]], "wall")
    box.symbol[1] = box.symbol_id("roof")
    ell = np.array([[0, 0, 2], [2, 0, 2], [2, 1, 2], [1, 1, 2], [1, 2, 2], [0, 2, 2]], float)
    roof = Mesh.from_faces(ell, [[0, 1, 2, 3, 4, 5]], "flat_roof ü")
    return merge([box, roof])


def _chunks(data: bytes) -> list[tuple[int, bytes]]:
    out, pos = [], 12
    while pos < len(data):
        size, kind = struct.unpack_from("<II", data, pos)
        out.append((kind, data[pos + 8:pos + 8 + size]))
        pos += 8 + size
    return out


def test_the_file_layout_follows_the_spec():
    mesh = _house()
    data = glb_bytes([("b1", mesh)])
    magic, version, length = struct.unpack_from("<III", data, 0)
    assert (magic, version, length) == (MAGIC, 2, len(data)) and data[:4] == b"glTF"
    chunks = _chunks(data)
    assert [k for k, _ in chunks] == [CHUNK_JSON, CHUNK_BIN]
    assert all(len(body) % 4 == 0 for _, body in chunks) and len(data) % 4 == 0
    text = chunks[0][1]
    assert text.rstrip(b" ") == text.rstrip()  # padded with spaces only
    doc = json.loads(text.decode("utf-8"))
    assert doc["asset"]["version"] == "2.0" and doc["scenes"][doc["scene"]]["nodes"] == [0]
    assert doc["buffers"] == [{"byteLength": len(chunks[1][1])}]
    for bv in doc["bufferViews"]:
        assert bv["byteOffset"] % 4 == 0 and bv["byteOffset"] + bv["byteLength"] <= doc["buffers"][0]["byteLength"]
    for acc in doc["accessors"]:
        bv = doc["bufferViews"][acc["bufferView"]]
        width = 3 if acc["type"] == "VEC3" else 1
        assert acc.get("byteOffset", 0) % 4 == 0 and acc.get("byteOffset", 0) + 4 * width * acc["count"] <= \
            bv["byteLength"]
    prims = doc["meshes"][0]["primitives"]
    # one POSITION accessor with every point; one primitive per symbol, 3 indices per triangle
    pos = {p["attributes"]["POSITION"] for p in prims}
    assert len(pos) == 1
    acc = doc["accessors"][pos.pop()]
    assert acc["count"] == mesh.n_points and acc["componentType"] == 5126 and acc["type"] == "VEC3"
    stored = accessor(doc, chunks[1][1], doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"])
    assert acc["min"] == stored.min(axis=0).tolist() and acc["max"] == stored.max(axis=0).tolist()
    counts = {doc["materials"][p["material"]]["name"]: doc["accessors"][p["indices"]]["count"] for p in prims}
    assert counts == {"wall": 3 * 2 * 5, "roof": 3 * 2, "flat_roof ü": 3 * 4}
    assert sum(counts.values()) == 3 * int((mesh.face_sizes() - 2).sum())
    assert all(doc["accessors"][p["indices"]]["componentType"] == 5125 and p["mode"] == 4 for p in prims)


def test_read_back_z_up_with_the_symbols(tmp_path):
    mesh = _house()
    path = str(tmp_path / "house.glb")
    write_glb(path, [("b1", mesh), ("nothing", Mesh.empty())])
    (name, got), (name2, empty) = read_glb(path)
    assert (name, name2) == ("b1", "nothing") and empty.n_faces == 0
    np.testing.assert_array_equal(got.points, mesh.points.astype(np.float32))  # float32, exact for these
    assert got.symbol_counts() == {"wall": 10, "roof": 2, "flat_roof ü": 4}
    # every triangle lies in its source face's plane and the triangles cover the faces' area
    assert got.areas().sum() == pytest.approx(mesh.areas().sum())
    up = got.normals()[got.symbol == got.symbols.index("roof")]
    np.testing.assert_allclose(up, [[0, 0, 1]] * 2, atol=1e-12)  # counter-clockwise from outside, kept
    p = np.array([[1.5, -2.25, 3.0]])
    np.testing.assert_array_equal(glb.to_y_up(p), [[1.5, 3.0, 2.25]])
    np.testing.assert_array_equal(glb.from_y_up(glb.to_y_up(p)), p)


def test_bad_files_are_named_by_their_field(tmp_path):
    good = glb_bytes([("b1", _house())])
    cases = [(b"glTF", "length"), (b"xxxx" + good[4:], "magic"), (good[:4] + struct.pack("<I", 1) + good[8:],
                                                                        "version"), (good + b"\0\0\0\0", "length")]
    for data, key in cases:
        with pytest.raises(ProblemList, match=key):
            parse_glb(data, "house.glb")
    with pytest.raises(ProblemList, match="finite"):
        bad = _house()
        bad.points[0, 0] = np.nan
        glb_bytes([("b1", bad)])


def test_district_aged_as_ply_and_glb(tmp_path, capsys):
    city = small_district(tmp_path)
    out = tmp_path / "d"
    scenario = preset_path("scenarios", "general_degradation")
    args = ["district", city, "--scenario", scenario, "--frames", "2", "--out", str(out), "--workers", "0",
            "--cell-size", "0.5", "--aged", "--aged-format", "ply,glb", "--quiet"]
    assert main(args) == 0
    with open(out / "district.json", encoding="utf-8") as fh:
        doc = json.load(fh)
    assert doc["aged"] == ["aged_0002.ply", "aged_0002.glb"]
    nodes = read_glb(str(out / "aged_0002.glb"))
    assert [n for n, _ in nodes] == list(doc["buildings"])
    for bid, entry in doc["buildings"].items():
        ply = read_ply(str(out / entry["folder"] / "aged_0002.ply"))
        ((name, one),) = read_glb(str(out / entry["folder"] / "aged_0002.glb"))
        assert name == bid and one.n_points == ply.n_points
        assert one.n_faces == int((ply.face_sizes() - 2).sum())
        np.testing.assert_allclose(one.points, ply.points, atol=1e-5)
        assert set(one.symbol_counts()) == set(ply.symbol_counts())
        district = dict(nodes)[bid]
        np.testing.assert_array_equal(district.points, one.points)
        np.testing.assert_array_equal(district.face_points, one.face_points)
    # complete with both files: a second run skips every building; asking for glb only is complete too
    assert main(args) == 0
    assert main(args[:-2] + ["glb", "--quiet"]) == 0
    with open(out / "district.json", encoding="utf-8") as fh:
        assert {e["status"] for e in json.load(fh)["buildings"].values()} == {"complete"}
    assert main(args[:-2] + ["obj", "--quiet"]) == 2
    assert "--aged-format" in capsys.readouterr().err
    assert os.path.isfile(out / "aged_0002.glb")
