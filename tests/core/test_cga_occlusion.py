"""Occlusion queries: inside / overlaps / touches of a slot, against the building's own parts (intra), other
buildings given to the build (inter) and labelled solids; ``case touches(): … else: …`` in rule files."""

import pytest
from grammar_util import run

from core.grammar import build
from core.grammar.cga_file import compile_rules
from core.presets import parse_nodes
from core.schema import Pipeline

# a 5 × 4 × 2.6 m house whose front (y = 0) has one window slot: x 2 … 3, z 1 … 2.2
HOUSE = [
    {"type": "box", "size": [5, 4, 2.6], "symbol": "house"},
    {"type": "group_normal", "input": "house", "direction": [0, -1, 0], "symbol": "front"},
    {"type": "subdivide_facade", "input": "front", "axis": "X",
     "sections": [{"size": "1r", "symbol": "wall"}, {"size": 1.0, "symbol": "col"}, {"size": "1r", "symbol": "wall"}]},
    {"type": "subdivide_facade", "input": "col", "axis": "Y",
     "sections": [{"size": 1.0, "symbol": "wall"}, {"size": 1.2, "symbol": "window"},
                  {"size": "1r", "symbol": "wall"}]},
]


def box(x0, y0, z0, x1, y1, z1, symbol="shed"):
    return {"type": "box", "size": [x1 - x0, y1 - y0, z1 - z0], "position": [x0, y0, z0], "symbol": symbol}


FLUSH = box(1.5, -0.5, 0.5, 3.5, 0.0, 2.5)  # against the wall in front of the whole window
HALF = box(1.5, -0.5, 0.5, 2.5, 0.0, 2.5)  # in front of its left half
THROUGH = box(1.5, -0.5, 0.5, 3.5, 0.5, 2.5)  # through the wall: the window face lies in its interior
AHEAD = box(1.5, -0.6, 0.5, 3.5, -0.1, 2.5)  # 0.1 m in front of the window
BEHIND = box(1.5, 0.0, 0.5, 3.5, 2.0, 2.5)  # inside the house, its front face on the wall


def query(extra, mode, depth=0.0, **kw):
    """Whether the window slot meets the occlusion query (a choose renaming it 'hit')."""
    model = run(*HOUSE[:1], extra, *HOUSE[1:], {"type": "choose", "input": "window", "symbols": ["hit"],
                                                  "occlusion": mode, "occlusion_depth": depth, **kw})
    return "hit" in model.mesh.symbol_counts()


@pytest.mark.parametrize("solid, inside, overlaps, touches, any_", [
    (FLUSH, True, False, True, True),  # on its surface: inside, in planar contact, not overlapping
    (HALF, False, False, True, True),  # half of it in contact
    (THROUGH, True, True, True, True),  # in its interior
    (AHEAD, False, False, False, False),  # a gap of 0.1 m
    (BEHIND, False, False, True, False),  # contact from behind the face
])
def test_the_face_queries(solid, inside, overlaps, touches, any_):
    assert query(solid, "all") is inside
    assert query(solid, "overlaps") is overlaps
    assert query(solid, "touches") is touches
    assert query(solid, "any") is any_
    assert query(solid, "off") is True  # no query: every face


def test_a_box_in_front_of_the_face_reaches_the_solid_ahead():
    # the query box 0.2 m deep reaches the solid 0.1 m ahead: overlap (and so touch), not inside
    assert query(AHEAD, "overlaps", 0.2) and query(AHEAD, "touches", 0.2) and not query(AHEAD, "all", 0.2)
    assert not query(AHEAD, "touches", 0.09)
    # a 0.5 m box ends inside the flush solid: overlap; a 0.6 m box leaves it: no longer inside
    assert query(FLUSH, "overlaps", 0.5) and query(FLUSH, "all", 0.5) and not query(FLUSH, "all", 0.6)


def test_insert_touches_skips_a_window_with_a_solid_behind_it():
    window = {"type": "insert", "input": "window"}
    assert run(*HOUSE[:1], BEHIND, *HOUSE[1:], dict(window, occlusion="any")).inserts.n == 1
    assert run(*HOUSE[:1], BEHIND, *HOUSE[1:], dict(window, occlusion="touches")).inserts.n == 0
    assert run(*HOUSE[:1], BEHIND, *HOUSE[1:], dict(window, occlusion="overlaps")).inserts.n == 1
    # the default insert box (0.2 m) overlaps the flush solid
    assert run(*HOUSE[:1], FLUSH, *HOUSE[1:], dict(window, occlusion="overlaps")).inserts.n == 0


def test_labels_choose_the_solids_tested():
    tree = box(10, 10, 0, 11, 11, 3, "tree")
    nodes = [*HOUSE[:1], FLUSH, tree, *HOUSE[1:]]
    window = {"type": "insert", "input": "window"}
    assert run(*nodes, window).inserts.n == 0
    assert run(*nodes, dict(window, occlusion_label="tree")).inserts.n == 1
    assert run(*nodes, dict(window, occlusion_label="shed")).inserts.n == 0
    assert run(*nodes, dict(window, occlusion_label="nothing")).inserts.n == 1
    # the building's own walls carry 'house': the house itself is the slot's own part and never occludes it
    assert run(*nodes, dict(window, occlusion_label="house")).inserts.n == 1


def _pipeline(*nodes):
    parsed, problems = parse_nodes(list(nodes), "test")
    assert not problems
    return Pipeline(tuple(parsed), "test", 0)


def test_other_buildings_given_to_the_build_occlude():
    neighbour = run(FLUSH).mesh  # a closed box in front of the window, not part of the building
    window = {"type": "insert", "input": "window"}
    assert build(_pipeline(*HOUSE, window)).inserts.n == 1
    assert build(_pipeline(*HOUSE, window), occluders=neighbour).inserts.n == 0
    assert build(_pipeline(*HOUSE, window), occluders=[neighbour, None]).inserts.n == 0
    assert build(_pipeline(*HOUSE, dict(window, occlusion_target="intra")), occluders=neighbour).inserts.n == 1
    assert build(_pipeline(*HOUSE, dict(window, occlusion_target="inter")), occluders=neighbour).inserts.n == 0
    # inter leaves out the building's own parts
    assert build(_pipeline(*HOUSE[:1], FLUSH, *HOUSE[1:], dict(window, occlusion_target="inter"))).inserts.n == 1
    # the occluders stay out of the model
    assert build(_pipeline(*HOUSE), occluders=neighbour).mesh.n_faces == run(*HOUSE).mesh.n_faces


RULES = """footprint(0, 0, 4, 0, 4, 4, 0, 4)
Lot --> extrude(3) Mass
Mass --> comp(f) { side: Wall }
Wall --> case {query}: Blind else: Open
"""


@pytest.mark.parametrize("query, blind", [
    ("touches()", 1), ("touches(inter)", 1), ("touches(intra)", 0), ("inside()", 1), ("overlaps()", 0),
    ('touches(all, "occluder")', 1), ('touches(all, "other")', 0),
    ("touches() && scope.sx > 5", 0),
])
def test_case_occlusion_in_a_rule_file(query, blind):
    # a 4 × 4 × 3 m neighbour against the east wall (x = 4)
    neighbour = run(box(4, 0, 0, 8, 4, 3, "occluder")).mesh
    pipe = compile_rules(RULES.replace("{query}", query), "t.cga")
    counts = build(pipe, occluders=neighbour).mesh.symbol_counts()
    assert counts.get("Blind", 0) == blind and counts["Open"] == 4 - blind
    if blind:
        m = build(pipe, occluders=neighbour).mesh
        assert m.centroids()[m.select("Blind")][0].tolist() == pytest.approx([4.0, 2.0, 1.5])


def test_occlusion_query_syntax_errors():
    from core.errors import ProblemList

    with pytest.raises(ProblemList) as e:
        compile_rules(RULES.replace("{query}", "touches(near)"), "t.cga")
    assert "4:" in str(e.value) and "intra, inter or all" in str(e.value)
    with pytest.raises(ProblemList) as e:
        compile_rules(RULES.replace("{query}", "touches() && inside()"), "t.cga")
    assert "one occlusion query per case" in str(e.value)
