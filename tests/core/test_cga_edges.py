"""comp(e): the edges of roof planes as eaves, ridges, hips, valleys and rakes, with their lengths."""

import numpy as np
import pytest
from grammar_util import run

from core.grammar import build
from core.grammar.cga_file import compile_rules

EDGES = {"type": "component_edges", "input": "roof", "eave": "eave", "ridge": "ridge", "hip": "hip",
         "valley": "valley", "rake": "rake"}
RECT = [0, 0, 10, 0, 10, 6, 0, 6]
L_LOT = [0, 0, 10, 0, 10, 4, 4, 4, 4, 10, 0, 10]
T30 = np.tan(np.radians(30))


def lengths(fp, kind, overhang=0.0, width=0.2):
    lot = {"type": "extrude", "footprint": fp, "height": 3, "symbol": "m"}
    m = run(lot, {"type": "roof", "input": "m", "kind": kind, "pitch": 30, "overhang": overhang},
            dict(EDGES, width=width)).mesh
    counts = m.symbol_counts()
    return {k: (counts[k], round(float(m.areas()[m.select(k)].sum()) / width, 9)) for k in EDGES
            if k in counts}, m


def test_a_hip_roof_on_a_rectangle():
    got, m = lengths(RECT, "hip")
    hip = np.sqrt(3 ** 2 + 3 ** 2 + (3 * T30) ** 2)
    assert got == {"eave": (4, 32.0), "ridge": (1, 4.0), "hip": (4, pytest.approx(4 * hip))}
    strips = m.attrs["part"] < 0
    assert strips.sum() == 9 and (m.normals()[strips][:, 2] > 0).all()  # facing up and out, on no solid
    ridge = m.subset(m.select("ridge"))
    np.testing.assert_allclose(ridge.normals(), [[0, 0, 1]], atol=1e-12)
    assert ridge.bounds()[1][2] == pytest.approx(3 + 3 * T30)


def test_a_gable_and_a_shed_roof_have_rakes():
    got, _ = lengths(RECT, "gable")
    assert got == {"eave": (2, 20.0), "ridge": (1, 10.0), "rake": (4, pytest.approx(4 * 3 / np.cos(np.radians(30))))}
    got, _ = lengths(RECT, "shed")
    assert got == {"eave": (1, 10.0), "ridge": (1, 10.0), "rake": (2, pytest.approx(2 * 6 / np.cos(np.radians(30))))}


def test_an_l_shaped_lot_has_a_valley():
    diag = np.sqrt(2 ** 2 + 2 ** 2 + (2 * T30) ** 2)  # from a corner to the ridge's end, 2 m in and 2 tan 30° up
    got, _ = lengths(L_LOT, "hip")
    assert got["eave"] == (6, 40.0) and got["ridge"] == (2, 12.0) and got["valley"] == (1, pytest.approx(diag))
    assert got["hip"] == (5, pytest.approx(5 * diag))
    got, _ = lengths(L_LOT, "gable")
    assert got == {"eave": (4, 32.0), "ridge": (2, 16.0), "hip": (1, pytest.approx(diag)),
                   "valley": (1, pytest.approx(diag)), "rake": (4, pytest.approx(4 * 2 / np.cos(np.radians(30))))}


def test_overhang_lengthens_the_eaves_and_split_pieces_are_no_component():
    got, _ = lengths(RECT, "gable", overhang=0.5)
    assert got["eave"] == (2, 22.0) and got["ridge"] == (1, 11.0)
    lot = {"type": "extrude", "footprint": RECT, "height": 3, "symbol": "m"}
    m = run(lot, {"type": "roof", "input": "m", "kind": "gable", "pitch": 30},
            {"type": "repeat", "input": "roof", "axis": "X", "size": 1.0}, EDGES).mesh
    # both planes cut at the same 1 m steps: ten ridge pieces, twenty eave pieces, the cuts themselves are none
    assert {k: v for k, v in m.symbol_counts().items() if k in EDGES} == {"eave": 20, "ridge": 10, "rake": 4}


def test_rule_files_take_comp_e_and_place_ridge_tiles():
    text = ("footprint(0, 0, 10, 0, 10, 6, 0, 6)\nLot --> extrude(3) M\nM --> roofGable(30) Roof\n"
            "Roof --> comp(e, width = 0.3) { eave: Gutter | ridge: RidgeStrip }\nRidgeStrip --> i(\"tile\")\n")
    model = build(compile_rules(text, "e.cga"))
    assert model.mesh.symbol_counts()["Gutter"] == 2 and model.inserts.counts() == {"tile": 1}
    gutter = model.mesh.subset(model.mesh.select("Gutter"))
    assert gutter.areas() == pytest.approx([10 * 0.3] * 2)
