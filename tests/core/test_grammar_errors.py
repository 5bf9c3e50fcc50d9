"""Bad input gives the project's own error naming the file (or pipeline), the key and the value."""

import numpy as np
import pytest

from core.errors import ParameterError, ProblemList, ProcAgeError
from core.grammar import build
from core.presets import load_building
from core.schema import Pipeline

HEAD = '[building]\nname = "bad"\n\n[[nodes]]\ntype = "box"\nsize = [5, 4, 2.6]\nsymbol = "house"\n\n'


def load(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(HEAD + text, encoding="utf-8")
    return str(path)


def problems_of(tmp_path, text):
    """The problems of loading and building the document (loading first)."""
    path = load(tmp_path, text)
    with pytest.raises(ProblemList) as exc:
        build(load_building(path))
    return path, exc.value


@pytest.mark.parametrize("text, key, value", [
    ('[[nodes]]\ntype = "sudivide_facade"\n', "nodes[1].type", "'sudivide_facade'"),
    ('[[nodes]]\ntype = "box"\nsize = [0, 1, 1]\n', "nodes[1].size", "[0, 1, 1]"),
    ('[[nodes]]\ntype = "cylinder"\nradius = -1.0\n', "nodes[1].radius", "-1.0"),
    ('[[nodes]]\ntype = "subdivide_facade"\nsections = [{size = "~a", symbol = "a"}]\n', "nodes[1].sections", "~a"),
    ('[[nodes]]\ntype = "subdivide_facade"\nsections = [{repeat = [{repeat = [1]}]}]\n', "nodes[1].sections",
     "repeat"),
    ('[[nodes]]\ntype = "repeat"\nsize = 0\n', "nodes[1].size", "0"),
    ('[[nodes]]\ntype = "repeat"\nsize = -0.5\n', "nodes[1].size", "-0.5"),
    ('[[nodes]]\ntype = "roof"\nkind = "mansard"\n', "nodes[1].kind", "'mansard'"),
    ('[[nodes]]\ntype = "box"\ncolour = "red"\n', "nodes[1].colour", "'red'"),
])
def test_bad_presets_are_reported_on_loading(tmp_path, text, key, value):
    path = load(tmp_path, text)
    with pytest.raises(ProblemList) as exc:
        load_building(path)
    p = exc.value.problems[0]
    assert p.where == path and p.key == key
    assert value in str(exc.value) and key in str(exc.value) and path in str(exc.value)


@pytest.mark.parametrize("text, key, value, expected", [
    ('[[nodes]]\ntype = "subdivide_facade"\ninput = "hose"\n', "nodes[1].input", "'hose'", "a symbol of the model"),
    ('[[nodes]]\ntype = "insert"\ninput = "windw"\n', "nodes[1].input", "'windw'", "known: 'house'"),
    ('[[nodes]]\ntype = "repeat"\ninput = "house"\nsize = 1e-7\n', "nodes[1].size", "1e-07", "pieces"),
    ('[[nodes]]\ntype = "choose"\ninput = "house"\nsymbols = ["a", "b"]\nweights = [1.0]\n', "nodes[1].weights",
     "[1.0]", "2 weights"),
    ('[[nodes]]\ntype = "group_normal"\ninput = "house"\ndirection = [0, 0, 0]\n', "nodes[1].direction",
     "[0.0, 0.0, 0.0]", "non-zero"),
    ('[[nodes]]\ntype = "extrude"\nfootprint = [0, 0, 1, 1, 2]\n', "nodes[1].footprint", "[0.0, 0.0, 1.0, 1.0, 2.0]",
     "even number"),
    ('[[nodes]]\ntype = "insert"\ninput = "house"\nasset = "chimney"\n', "nodes[1].asset", "'chimney'",
     "unknown asset"),
    ('[[nodes]]\ntype = "scale"\ninput = "house"\nfactors = [1, 0, 1]\n', "nodes[1].factors", "[1.0, 0.0, 1.0]",
     "non-zero"),
    ('[[nodes]]\ntype = "extrude"\nfootprint = [0, 0, 4, 0, 2, 3]\n\n[[nodes]]\ntype = "roof"\n'
     'input = "building"\nkind = "gable"\n', "nodes[2].input", "['building']", "ridge for a gable roof"),
    ('[[nodes]]\ntype = "cylinder"\n\n[[nodes]]\ntype = "roof"\ninput = "building"\nkind = "gable"\n',
     "nodes[2].input", "['building']", "ridge"),
    ('[[nodes]]\ntype = "repeat"\ninput = "house"\naxis = "Z"\n', "nodes[1].axis", "'Z'", "space = 'world'"),
])
def test_bad_nodes_are_reported_on_building(tmp_path, text, key, value, expected):
    path, exc = problems_of(tmp_path, text)
    p = exc.problems[0]
    assert p.where == "bad" and p.key == key
    text = str(exc)
    assert key in text and value in text and expected in text


def test_malformed_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('[[nodes]]\ntype = "box"\nsize = [5, 4\n')
    with pytest.raises(ProblemList) as exc:
        load_building(str(path))
    assert str(path) in str(exc.value) and "valid TOML" in str(exc.value)


def test_bad_seed():
    with pytest.raises(ParameterError):
        build(Pipeline((), "p"), seed=-1)
    assert issubclass(ParameterError, ProcAgeError)


def test_a_symbol_made_only_by_a_choice_is_known_even_when_not_drawn(tmp_path):
    # "b" has weight 0 and is never drawn, but a later node may still name it
    path = load(tmp_path, '[[nodes]]\ntype = "choose"\ninput = "house"\nsymbols = ["a", "b"]\nweights = [1, 0]\n\n'
                '[[nodes]]\ntype = "subdivide_facade"\ninput = "b"\n')
    model = build(load_building(path))
    assert "b" not in model.mesh.symbol_counts() and model.mesh.symbol_counts()["a"] == 6


# ---------------------------------------------------------------------------------------------- random pipelines
SYMBOLS = ["house", "roof", "wall", "a", "b", "*"]


REGISTER = {"type": "choose", "input": "*", "symbols": ["house", "a", "b", "roof", "wall", "building", "window"],
            "weights": [1, 0, 0, 0, 0, 0, 0]}
"""Registers the symbols the random nodes pick from (every face stays "house")."""


def _param_strategy(p):
    """Mostly valid values for a parameter, sometimes odd ones (within what the preset reader accepts)."""
    from hypothesis import strategies as st

    lo = -20.0 if p.min is None else max(p.min, -20.0)
    hi = 20.0 if p.max is None else min(p.max, 20.0)
    size = st.sampled_from(["1r", "2r", "~1", "~0.3"]) | st.floats(0.05, 6.0)
    kinds = {
        "float": st.floats(lo, hi),
        "int": st.integers(int(max(lo, -3)), int(min(hi, 40))),
        "bool": st.booleans(),
        "str": st.sampled_from(["house", "roof", "wall", "a", "b", "", "window", "tile"]),
        "enum": st.sampled_from(p.choices),
        "vec3": st.lists(st.floats(lo, hi), min_size=3, max_size=3),
        "floats": st.lists(st.floats(max(lo, 0.0), hi), min_size=0, max_size=8),
        "strs": st.sampled_from([["house"], ["*"], ["house", "a"], ["*"], ["house"], ["a"], ["roof"], ["wall"]]),
        "size": size,
        "sections": st.lists(st.fixed_dictionaries({"size": size, "symbol": st.sampled_from(["", "a", "b", "wall"])}),
                             min_size=1, max_size=4),
    }
    return kinds[p.kind]


def _random_pipeline():
    from hypothesis import strategies as st

    from core.schema import node_types

    grammar = [t.schema for t in node_types() if t.schema.stage in ("mass", "component", "facade", "insert")]

    @st.composite
    def node(draw):
        schema = draw(st.sampled_from(grammar))
        table = {"type": schema.type}
        for p in schema.params:
            if p.kind in ("table", "tables"):
                continue
            if draw(st.integers(0, 2)):
                table[p.name] = draw(_param_strategy(p))
        if schema.type == "insert":
            table["asset"] = draw(st.sampled_from(["window", "door", "tile", "beam"]))
        return table

    # the first node names its faces "house" and registers the symbols later nodes pick from
    start = st.sampled_from([{"type": "box", "size": [5, 4, 3], "symbol": "house"},
                             {"type": "extrude", "footprint": [0, 0, 4, 0, 4, 1, 1, 1, 1, 3, 0, 3], "symbol": "house"}])
    return st.tuples(start, st.lists(node(), min_size=1, max_size=5))


def test_random_pipelines_build_or_raise_procage_errors():
    from hypothesis import HealthCheck, given, settings

    from core.presets import parse_nodes

    @settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(doc=_random_pipeline(), seed=st_seed())
    def check(doc, seed):
        start, rest = doc
        nodes, problems = parse_nodes([start, REGISTER, *rest], "random")
        if problems:
            return
        try:
            model = build(Pipeline(tuple(nodes), "random"), seed=seed)
        except ProcAgeError:
            return
        m = model.mesh
        assert m.n_faces == len(m.symbol) == len(m.facade) and all(len(v) == m.n_faces for v in m.attrs.values())
        ins = model.inserts
        assert (ins.slot < m.n_faces).all() and (m.attrs["slot"][ins.slot] == 1).all()
        assert np.isfinite(m.points).all()
        model.realize()

    check()


def st_seed():
    from hypothesis import strategies as st

    return st.integers(0, 2**32)
