"""core.presets: TOML presets → pipelines, every problem at once; random documents never crash the reader."""

import json
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import ProblemList, ProcAgeError
from core.presets import list_presets, load_building, load_scenario, preset_path, read_toml, toml_value
from core.schema import get_node_type


def write(tmp_path, text, name="b.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_shipped_building_presets_load():
    names = list_presets("buildings")
    assert {"mudbrick_house", "cga_example", "shed_house", "roof_test"} <= set(names)
    for name in names:
        pipe = load_building(preset_path("buildings", name))
        assert pipe.nodes and pipe.name


def test_a_small_building(tmp_path):
    path = write(tmp_path, """
[building]
name = "tiny"
seed = 7

[[nodes]]
type = "box"
size = [2, 3, 4]

[[nodes]]
type = "subdivide_facade"
input = "building"
enabled = false
sections = [{size = "1r", symbol = "a"}, {size = 0.5, symbol = "b"}]
""")
    pipe = load_building(path)
    assert pipe.name == "tiny" and pipe.seed == 7
    assert [n.type for n in pipe.nodes] == ["box", "subdivide_facade"]
    assert pipe.nodes[0].params.size == (2.0, 3.0, 4.0)
    assert not pipe.nodes[1].enabled
    assert str(pipe.nodes[1].params.sections[0].size) == "1r"


def test_every_problem_is_reported_at_once(tmp_path):
    path = write(tmp_path, """
[building]
seed = -3
colour = "red"

[[nodes]]
type = "box"
size = [0, 1, 1]

[[nodes]]
type = "no_such_node"

[[nodes]]
type = "subdivide_facade"
sections = [{size = "~x", symbol = "a"}]
axis = "Q"

[extra]
x = 1
""")
    with pytest.raises(ProblemList) as exc:
        load_building(path)
    problems = exc.value.problems
    keys = {p.key for p in problems}
    assert {"building.seed", "building.colour", "nodes[0].size", "nodes[1].type", "nodes[2].sections",
            "nodes[2].axis", "extra"} <= keys
    assert all(p.where == path for p in problems)
    text = str(exc.value)
    assert "nodes[1].type = 'no_such_node'" in text and "box" in text
    assert "nodes[0].size = [0, 1, 1]" in text
    assert "floating weight" in next(p.expected for p in problems if p.key == "nodes[2].sections")


@pytest.mark.parametrize("text", ["[building\nname = 1", "nodes = [1, 2", "a = = 1", "[[nodes]]\ntype = box"])
def test_malformed_toml_names_the_file(tmp_path, text):
    path = write(tmp_path, text)
    with pytest.raises(ProblemList) as exc:
        load_building(path)
    assert exc.value.problems[0].where == path and "valid TOML" in str(exc.value)


def test_not_utf8_and_missing_files_are_problems(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"\xff\xfe name = 1")
    with pytest.raises(ProblemList, match="UTF-8"):
        read_toml(str(path))
    with pytest.raises(ProblemList, match="an existing TOML file"):
        load_building(str(tmp_path / "missing.toml"))


def test_nodes_must_be_tables_with_a_type(tmp_path):
    for text, key in (("nodes = 3", "nodes"), ("nodes = [1]", "nodes[0]"), ("[[nodes]]\nsize = 1", "nodes[0].type"),
                      ("[[nodes]]\ntype = 'box'\nenabled = 1", "nodes[0].enabled")):
        with pytest.raises(ProblemList) as exc:
            load_building(write(tmp_path, text))
        assert exc.value.problems[0].key == key


def test_scenario_puts_the_building_first(tmp_path):
    write(tmp_path, '[[nodes]]\ntype = "box"\n', "house.toml")
    path = write(tmp_path, '[scenario]\nname = "s"\nbuilding = "house.toml"\nframes = 3\n\n'
                 '[[nodes]]\ntype = "repeat"\ninput = "building"\n', "s.toml")
    pipe = load_scenario(path)
    assert [n.type for n in pipe.nodes] == ["box", "repeat"]
    assert pipe.settings["frames"] == 3
    bad = write(tmp_path, '[scenario]\nbuilding = "nowhere.toml"\nframes = 0\n', "bad.toml")
    with pytest.raises(ProblemList) as exc:
        load_scenario(bad)
    assert {"scenario.frames", ""} <= {p.key for p in exc.value.problems}


# ---------------------------------------------------------------------------------------------- random documents
NODE_TYPES = ["box", "cylinder", "extrude", "roof", "roof_extrude", "subdivide_facade", "subdivide_scope", "repeat",
              "choose", "insert", "component_split", "group_normal", "translate", "nonsense"]
KEYS = ["size", "position", "symbol", "input", "sections", "axis", "kind", "pitch", "height", "count", "symbols",
        "weights", "asset", "depth", "offset", "enabled", "radius", "segments", "footprint", "bogus", "type"]
scalars = (st.integers(-2**40, 2**40) | st.floats(allow_nan=True) | st.booleans()
           | st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=8)
           | st.sampled_from(["1r", "~2", "0.8", "-1r", "X", "Y", "Z", "wall", "*", "gable", "window"]))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.sampled_from(["size", "symbol", "x"]), inner, max_size=3), max_leaves=8)
node = st.fixed_dictionaries({"type": st.sampled_from(NODE_TYPES)},
                             optional={k: values for k in KEYS if k != "type"})
document = st.fixed_dictionaries({}, optional={
    "building": st.dictionaries(st.sampled_from(["name", "seed", "description", "x"]), values, max_size=3) | values,
    "nodes": st.lists(node, max_size=4) | values,
    "other": values,
})


def kind_values(p):
    """Values for a parameter of the schema: mostly of its kind (sometimes out of bounds or of another kind)."""
    lo = -1e3 if p.min is None else p.min
    hi = 1e3 if p.max is None else p.max
    num = st.floats(lo - 1, hi + 1, allow_nan=False)
    size = st.sampled_from(["1r", "2r", "~1", "0r", "-1r", "x"]) | st.floats(-1, 10, allow_nan=False)
    by_kind = {
        "float": num | st.integers(int(max(lo, -1e9)) - 1, int(min(hi, 1e9)) + 1),
        "int": st.integers(int(max(lo, -1e9)) - 1, int(min(hi, 1e9)) + 1),
        "bool": st.booleans(),
        "str": st.text(max_size=6),
        "enum": st.sampled_from(list(p.choices) + ["bogus"]),
        "vec3": st.lists(num, min_size=2, max_size=4),
        "floats": st.lists(num, max_size=6),
        "strs": st.text(max_size=5) | st.lists(st.sampled_from(["wall", "*", "roof", ""]), max_size=3),
        "size": size,
        "sections": st.lists(size | st.fixed_dictionaries({"size": size}, optional={"symbol": st.text(max_size=4)}),
                             max_size=4),
        "table": st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
        "tables": st.lists(st.dictionaries(st.text(max_size=3), st.integers(), max_size=2), max_size=2),
    }
    return by_kind[p.kind] | scalars


@st.composite
def schema_node(draw):
    t = draw(st.sampled_from(NODE_TYPES[:-1]))
    schema = get_node_type(t).schema
    out = {"type": t}
    for p in schema.params:
        if draw(st.booleans()):
            out[p.name] = draw(kind_values(p))
    return out


schema_document = st.fixed_dictionaries({"nodes": st.lists(schema_node(), min_size=1, max_size=4)},
                                        optional={"building": st.fixed_dictionaries({}, optional={
                                            "name": st.text(max_size=5), "seed": st.integers(-3, 2**40)})})


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                    HealthCheck.too_slow])
@given(doc=document | schema_document)
def test_random_documents_load_exactly_or_raise_problems(tmp_path, doc):
    text = "\n".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in doc.items())
    path = write(tmp_path, text, "random.toml")
    try:
        pipe = load_building(path)
    except ProcAgeError as exc:
        assert isinstance(exc, ProblemList) and exc.problems
        assert all(p.where == path for p in exc.problems)
        return
    # it loaded: every node is there, with exactly the values given
    nodes = doc.get("nodes", [])
    assert len(pipe.nodes) == len(nodes)
    for n, given_node in zip(pipe.nodes, nodes):
        assert n.type == given_node["type"]
        schema = get_node_type(n.type).schema
        table = schema.to_table(n.params)
        reparsed, problems = schema.parse({k: v for k, v in table.items() if k != "type"})
        assert not problems and reparsed == n.params
        for k, v in given_node.items():
            if k not in ("type", "enabled"):
                assert getattr(n.params, k) == schema.param(k).coerce(v)
        assert n.enabled == given_node.get("enabled", True)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200))
def test_random_text_never_crashes_the_reader(tmp_path, text):
    path = write(tmp_path, text, "text.toml")
    try:
        load_building(path)
    except ProcAgeError as exc:
        assert isinstance(exc, ProblemList)


def test_preset_path_helpers():
    assert preset_path("buildings", "mudbrick_house").endswith(os.path.join("buildings", "mudbrick_house.toml"))
    assert list_presets("no_such_kind") == []
