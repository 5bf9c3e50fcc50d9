"""Bad input gives the project's own error naming the file (or pipeline), the key and the value."""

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
    ('[[nodes]]\ntype = "subdivide_facade"\nsections = [{size = 0, symbol = "a"}]\n', "nodes[1].sections", "'size': 0"),
    ('[[nodes]]\ntype = "subdivide_facade"\nsections = [{size = "-1r", symbol = "a"}]\n', "nodes[1].sections", "-1r"),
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
    ('[[nodes]]\ntype = "subdivide_facade"\ninput = "house"\nsections = [3, "1r", 3]\n', "nodes[1].sections",
     "['3', '1r', '3']", "no room"),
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
    ('[[nodes]]\ntype = "cylinder"\n\n[[nodes]]\ntype = "roof"\ninput = "building"\nkind = "hip"\n',
     "nodes[2].input", "['building']", "rectangular"),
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
