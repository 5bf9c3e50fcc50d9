"""Rule files beyond the first subset: stochastic p%, case/else on scope.sx, scope.sy and split.index, s(),
branches, keyword arguments; the shipped thesis example and mudbrick house against their TOML twins; parse
errors with line:column, all at once."""

import numpy as np
import pytest
from grammar_util import run, signed_volume

from core.errors import ProblemList
from core.grammar import build
from core.grammar.cga_file import compile_rules, load_rules
from core.presets import PRESETS_DIR, load_building

LOT = "footprint(0, 0, 12, 0, 12, 8, 0, 8)\nLot --> extrude(6) M\n"


def counts(text, seed=0):
    return build(compile_rules(text, "t.cga"), seed).mesh.symbol_counts()


def _sorted_centroids(mesh):
    c = np.add.reduceat(mesh.points[mesh.face_points], mesh.face_offsets[:-1]) / mesh.face_sizes()[:, None]
    return c[np.lexsort(np.round(c, 9).T[::-1])]


@pytest.mark.parametrize("name, seed", [("mudbrick_house", 1), ("cga_example", 3)])
def test_the_shipped_rule_files_give_the_model_of_their_toml_twins(name, seed):
    a = build(load_rules(f"{PRESETS_DIR}/rules/{name}.cga"), seed)
    b = build(load_building(f"{PRESETS_DIR}/buildings/{name}.toml"))
    ra, rb = a.realize(), b.realize()
    assert ra.n_faces == rb.n_faces and ra.symbol_counts() == rb.symbol_counts()
    assert a.inserts.counts() == b.inserts.counts()
    assert signed_volume(a.mesh) == pytest.approx(signed_volume(b.mesh), rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(_sorted_centroids(ra), _sorted_centroids(rb), atol=1e-9)


def test_the_twins_numbers():
    a = build(load_rules(f"{PRESETS_DIR}/rules/mudbrick_house.cga"), 1)
    assert a.inserts.counts() == {"window": 3, "door": 1, "tile": 1104}
    assert signed_volume(a.mesh) == pytest.approx(63.52, rel=1e-12)  # the 52 m³ box and the 11.52 m³ roof
    b = build(load_rules(f"{PRESETS_DIR}/rules/cga_example.cga"), 3)
    assert b.inserts.counts() == {"window": 40, "door": 3, "tile": 2711}
    assert signed_volume(b.mesh) == pytest.approx(2194.202719449185, rel=1e-12)


def test_stochastic_rules_draw_like_the_choose_node():
    text = LOT + "M --> comp(f) { side: W }\nW --> split(x) { 1: P }*\nP --> 30%: A 20%: B else: C\n"
    got = counts(text)
    twin = run({"type": "extrude", "footprint": [0, 0, 12, 0, 12, 8, 0, 8], "height": 6, "symbol": "M"},
               {"type": "component_split", "input": "M", "side": "W"},
               {"type": "repeat", "input": "W", "axis": "X", "size": 1, "symbol": "P"},
               {"type": "choose", "input": "P", "symbols": ["A", "B", "C"], "weights": [30, 20, 50], "per": "face"})
    assert got == twin.mesh.symbol_counts() == {"M": 2, "A": 13, "B": 12, "C": 15}
    assert counts(text.replace("30%: A 20%: B", "0%: A 100%: B")) == {"M": 2, "B": 40}
    # without else the rest keeps the predecessor's symbol; probabilities from attrs and arithmetic
    assert counts("attr p = 25\n" + text.replace("30%: A 20%: B else: C", "(p * 4)%: A")) == {"M": 2, "A": 40}


def test_case_on_scope_size_and_split_index():
    text = LOT + ("M --> split(z) { ~1 | ~1 }\nM --> comp(f) { side: W }\n"
                  "W --> case scope.sx > 10: Long\n      case split.index == 1: Upper\n      else: Other\n")
    # walls 12, 8, 12, 8 m wide on two 3 m floors: the long ones on both floors, then the upper short ones
    assert counts(text) == {"M": 4, "Long": 4, "Upper": 2, "Other": 2}
    assert counts(text.replace("scope.sx > 10", "scope.sx > 12")) == {"M": 4, "Upper": 4, "Other": 4}
    assert counts(text.replace("scope.sx > 10", "scope.sx >= 12")) == {"M": 4, "Long": 4, "Upper": 2, "Other": 2}
    assert counts(text.replace("scope.sx > 10", "8 >= scope.sx")) == {"M": 4, "Long": 4, "Upper": 2, "Other": 2}
    assert counts(text.replace("scope.sx > 10", "scope.sy < 3")) == {"M": 4, "Upper": 4, "Other": 4}
    assert counts(text.replace("scope.sx > 10", "scope.sy <= 3 && split.index < 1")) == {"M": 4, "Long": 4,
                                                                                         "Upper": 4}
    # a case that keeps the predecessor's name: later cases do not take its faces
    kept = text.replace("Long", "W")
    assert counts(kept) == {"M": 4, "W": 4, "Upper": 2, "Other": 2}
    # a condition on attrs is decided at compile time
    assert counts("attr big = 1\n" + text.replace("scope.sx > 10", "big > 2")) == {"M": 4, "Upper": 4, "Other": 4}
    # a stochastic choice inside a case, NIL as an outcome
    nil = text.replace("Upper\n", "50%: NIL else: NIL\n")
    assert counts(nil) == {"M": 4, "Long": 4, "Other": 2}


def test_s_sets_sizes_and_scales_by_factors():
    box = "Lot --> primitiveCube(2, 2, 2) B\n"
    m = build(compile_rules(box + "B --> s(6, 4, 3) C\n", "s.cga"))
    lo, hi = m.mesh.bounds()
    assert lo.tolist() == [0, 0, 0] and hi.tolist() == [6, 4, 3] and m.mesh.symbol_counts() == {"C": 6}
    m = build(compile_rules(box + "B --> s('2, '1, '0.5) t(1, 0, 0)\n", "s.cga"))
    lo, hi = m.mesh.bounds()
    assert lo.tolist() == [1, 0, 0] and hi.tolist() == [5, 2, 1]
    # a branch copies: the original stays
    m = build(compile_rules(box + "B --> [ t(3, 0, 0) C ] [ s(1, 1, 4) D ]\n", "s.cga"))
    assert m.mesh.symbol_counts() == {"B": 6, "C": 6, "D": 6}
    assert signed_volume(m.mesh) == pytest.approx(8 + 8 + 4)


def test_keyword_arguments_reach_the_node():
    text = LOT + "M --> split(z, close = false) { ~1 | ~1 }\n"
    assert counts(text) == {"M": 10}  # two open bands of 4 walls, the top and the bottom
    assert counts(LOT + "M --> split(z) { ~1 | ~1 }\n") == {"M": 12}


def test_parse_errors_name_line_and_column_all_at_once():
    text = ("footprint(0, 0, 4, 0, 4, 4)\n"
            "Lot --> extrude(3) M\n"
            "M --> comp(f) { side: W }\n"
            "W --> case scope.sz > 1: A else: B\n"
            "X --> 60%: A 50%: B\n"
            "M --> [ comp(f) { top: T } ] Q\n"
            "M --> split(z, bogus = 2) { 1: F }\n"
            "Nobody --> NIL\n"
            "W --> i(\"window\", depth = 0.2, 3)\n")
    with pytest.raises(ProblemList) as exc:
        compile_rules(text, "bad.cga")
    got = [(p.key, str(p.value)) for p in exc.value.problems]
    # the syntax problems, then the semantic ones of the rules that parsed (the branch on line 6)
    assert got == [("4:12", "scope.sz"), ("5:7", "60"), ("9:32", "3"), ("6:7", "[")]
    assert "110 %" in exc.value.problems[1].expected and all(p.where == "bad.cga" for p in exc.value.problems)
    # the semantic problems, all at once: a branch that does not copy, a predecessor no rule makes
    lines = text.splitlines()
    with pytest.raises(ProblemList) as exc:
        compile_rules("\n".join(lines[:3] + lines[5:8]), "bad.cga")
    assert [(p.key, str(p.value)) for p in exc.value.problems] == [("4:7", "["), ("6:1", "Nobody")]
    # an unknown node parameter given as a keyword argument: at the operation's line and column
    with pytest.raises(ProblemList) as exc:
        compile_rules("\n".join(lines[:3] + [lines[6]]), "bad.cga")
    assert [(p.key, p.value) for p in exc.value.problems] == [("4:7", 2.0)]
    assert "a parameter of 'subdivide_scope'" in exc.value.problems[0].expected
