"""Textual CGA rule files compiled into the node pipeline: the same model as the TOML twin (rules compiled in
file order once their predecessors are made), attrs, errors with line and column."""

import numpy as np
import pytest
from grammar_util import run

from core.errors import ProblemList
from core.grammar import build
from core.grammar.cga_file import compile_rules, load_rules
from core.presets import PRESETS_DIR

RULES = """
attr height = 6
footprint(0, 0, 12, 0, 12, 8, 0, 8)
Lot --> extrude(height) Mass
Mass --> comp(f) { front: Front | side: Wall | top: Top }
Top --> roofHip(30, 0.4) Roof
Front --> split(x) { 1: Wall | { ~1: Wall | 1.2: Win | ~1: Wall }* | 1: Wall }
Win --> i("window")
"""

TWIN = [
    {"type": "extrude", "footprint": [0, 0, 12, 0, 12, 8, 0, 8], "height": 6, "symbol": "Mass"},
    {"type": "component_split", "input": "Mass", "front": "Front", "side": "Wall", "top": "Top"},
    {"type": "roof", "input": "Top", "kind": "hip", "pitch": 30, "overhang": 0.4, "symbol": "Roof"},
    {"type": "subdivide_facade", "input": "Front", "axis": "X",
     "sections": [{"size": 1, "symbol": "Wall"},
                  {"repeat": [{"size": "~1", "symbol": "Wall"}, {"size": 1.2, "symbol": "Win"},
                              {"size": "~1", "symbol": "Wall"}]},
                  {"size": 1, "symbol": "Wall"}]},
    {"type": "insert", "input": "Win", "asset": "window"},
]


def test_a_rule_file_gives_the_model_of_its_toml_twin():
    a = build(compile_rules(RULES, "house.cga"))
    b = run(*TWIN)
    assert a.mesh.symbol_counts() == b.mesh.symbol_counts() and a.inserts.counts() == b.inserts.counts()
    np.testing.assert_allclose(a.mesh.points[a.mesh.face_points], b.mesh.points[b.mesh.face_points])
    assert a.inserts.counts() == {"window": 3}


def test_attrs_are_overridden_from_outside_and_arithmetic_works():
    text = RULES.replace("extrude(height)", "extrude(height * 2 - (1 + 1))")
    a = build(compile_rules(text, "house.cga", {"height": 4.0}))
    assert a.mesh.bounds()[1][2] == pytest.approx(6 + 4 * np.tan(np.radians(30)))


def test_errors_name_line_and_column_all_at_once():
    text = ("footprint(0, 0, 4, 0, 4, 4)\nLot --> extrude(hieght) Mass\nMass --> comp(f) { frnt: A }\n"
            "A --> split(w) { 1: B }\nB --> bogus(1)\n")
    with pytest.raises(ProblemList) as exc:
        build(compile_rules(text, "bad.cga"))
    keys = {(p.key, str(p.value)) for p in exc.value.problems}
    assert ("2:17", "hieght") in keys and ("4:13", "w") in keys
    text2 = ("footprint(0, 0, 4, 0, 4, 4)\nLot --> extrude(3) Mass\nMass --> comp(f) { frnt: A | side: B }\n"
             "B --> bogus(1)\n")
    with pytest.raises(ProblemList) as exc:
        compile_rules(text2, "bad.cga")
    keys = {(p.key, str(p.value)) for p in exc.value.problems}
    assert ("3:20", "frnt") in keys and ("4:7", "bogus") in keys
    assert all(p.where == "bad.cga" for p in exc.value.problems)


def test_nil_pieces_and_a_missing_footprint():
    a = build(compile_rules("footprint(0, 0, 10, 0, 10, 4)\nLot --> extrude(3) M\nM --> comp(f) { side: S }\n"
                            "S --> split(x) { ~1: W | 1: NIL | ~1: W }\n", "nil.cga"))
    assert "NIL" not in a.mesh.symbol_counts()
    with pytest.raises(ProblemList, match="footprint"):
        compile_rules("Lot --> extrude(3) M\n", "x.cga")


def test_the_shipped_rule_file_builds(tmp_path):
    from core.__main__ import main

    path = f"{PRESETS_DIR}/rules/street_house.cga"
    model = build(load_rules(path))
    assert model.inserts.counts()["window"] == 6 and "Roof" in model.mesh.symbol_counts()
    out = tmp_path / "m.ply"
    assert main(["build", path, "-o", str(out), "--attr", "height=9"]) == 0 and out.exists()
    assert main(["build", path, "-o", str(out), "--attr", "height"]) == 2


def test_the_shipped_corner_building_on_an_l_lot():
    """presets/rules/street_corner.cga: three storeys on an L-shaped lot, doors on the ground floor, window bays
    above, a hip roof over both wings at the pitch; the splits and inserts leave the solid's volume as it is."""
    import numpy as np
    from grammar_util import signed_volume

    model = build(load_rules(f"{PRESETS_DIR}/rules/street_corner.cga"))
    assert model.inserts.counts() == {"door": 10, "window": 28}
    mesh = model.mesh
    sym = np.array(mesh.symbols)[mesh.symbol]
    up = mesh.normals()[sym == "Roof"]
    up = up[up[:, 2] > 0]
    np.testing.assert_allclose(np.degrees(np.arccos(up[:, 2])), 35.0, atol=1e-9)
    z = model.inserts.transform[:, 2, 3]
    names = np.array(model.inserts.names)[model.inserts.asset]
    assert (z[names == "door"] < 3.6).all() and (z[names == "window"] > 3.6).all()
    plain = build(compile_rules("footprint(0, 0, 16, 0, 16, 7, 7, 7, 7, 12, 0, 12)\nLot --> extrude(9.6) Mass\n"
                                "Mass --> comp(f) { top: Top }\nTop --> roofHip(35, 0.5) Roof\n", "plain.cga"))
    assert abs(signed_volume(mesh) - signed_volume(plain.mesh)) < 1e-9
    assert signed_volume(mesh) > 147 * 9.6
