"""core.schema: sizes, parameter kinds and bounds, generated parameter classes, the registry."""

import dataclasses

import pytest

from core.errors import ProblemList
from core.schema import (
    REGISTRY,
    FrozenDict,
    Node,
    NodeSchema,
    Param,
    Pipeline,
    Section,
    Size,
    get_node_type,
    node_types,
    parse_size,
    register,
)


@pytest.mark.parametrize("text, size", [
    (2, Size(2.0)), (0.8, Size(0.8)), ("0.8", Size(0.8)), (" 1.5 ", Size(1.5)), ("1r", Size(1.0, True)),
    ("2.5r", Size(2.5, True)), ("3 r", Size(3.0, True)), ("~", Size(1.0, True)), ("~2", Size(2.0, True)),
    ("1e1r", Size(10.0, True)),
])
def test_parse_size(text, size):
    assert parse_size(text) == size


@pytest.mark.parametrize("bad", [0, -1, 0.0, "0r", "-1r", "abc", "r", True, None, "inf", "nan", [1], float("inf")])
def test_parse_size_rejects(bad):
    with pytest.raises(ValueError):
        parse_size(bad)


def test_size_str_round_trips():
    for s in (Size(2.0), Size(0.26), Size(2.0, True), Size(0.5, True), Size(0.25, fraction=True)):
        assert parse_size(str(s)) == s


def test_param_kinds_coerce_and_reject():
    assert Param("a", "float", 1.0, "", min=0.0).coerce(3) == 3.0
    with pytest.raises(ValueError, match=r"in \[0, inf\]"):
        Param("a", "float", 1.0, "", min=0.0).coerce(-1)
    with pytest.raises(ValueError):
        Param("a", "float", 1.0, "").coerce(True)
    assert Param("n", "int", 1, "", min=1, max=5).coerce(5) == 5
    with pytest.raises(ValueError):
        Param("n", "int", 1, "").coerce(1.5)
    assert Param("e", "enum", "x", "", choices=("x", "y")).coerce("y") == "y"
    with pytest.raises(ValueError, match="one of 'x', 'y'"):
        Param("e", "enum", "x", "", choices=("x", "y")).coerce("z")
    assert Param("v", "vec3", (0, 0, 0), "").coerce([1, 2, 3]) == (1.0, 2.0, 3.0)
    with pytest.raises(ValueError):
        Param("v", "vec3", (0, 0, 0), "").coerce([1, 2])
    assert Param("s", "strs", ("*",), "").coerce("wall") == ("wall",)
    assert Param("f", "floats", (), "").coerce(2) == (2.0,)
    sections = Param("sec", "sections", (), "").coerce([{"size": "1r", "symbol": "a"}, 0.8])
    assert sections == (Section(Size(1.0, True), "a"), Section(Size(0.8), ""))
    # CGA: sizes of zero or less are accepted in a split (and never generated); a repeat group nests once
    assert Param("sec", "sections", (), "").coerce([0, -1.5])[1].size == Size(-1.5)
    group = Param("sec", "sections", (), "").coerce([1, {"repeat": ["~2", {"size": 0.2, "symbol": "p"}]}])
    assert group[1].repeat == (Section(Size(2.0, True)), Section(Size(0.2), "p"))
    assert Param("sec", "sections", (), "").coerce(["'0.5"])[0].size == Size(0.5, fraction=True)
    for bad in ([], [{"size": "x"}], [{"repeat": [{"repeat": [1]}]}], [{"repeat": [1]}, {"repeat": [1]}],
                [{"symbol": "a"}], [{"size": 1, "symbol": 2}], [{"size": 1, "extra": 1}], "x"):
        with pytest.raises(ValueError):
            Param("sec", "sections", (), "").coerce(bad)
    t = Param("t", "table", {}, "").coerce({"a": [1, 2]})
    assert isinstance(t, FrozenDict) and t["a"] == (1, 2)


def test_param_rejects_bad_definitions():
    with pytest.raises(ValueError):
        Param("a", "nonsense", 0, "")
    with pytest.raises(ValueError):
        Param("a", "enum", "z", "", choices=("x",))


SCHEMA = NodeSchema("test_node", "facade", "Test", "A test node.", (
    Param("width", "float", 1.0, "w", min=0.0),
    Param("sizes", "sections", ({"size": "1r", "symbol": "a"},), "s"),
    Param("names", "strs", ("*",), "n"),
))


def test_generated_params_are_frozen_and_hashable():
    p = SCHEMA.defaults()
    assert p.width == 1.0 and p.sizes == (Section(Size(1.0, True), "a"),)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.width = 2.0
    assert hash(p) == hash(SCHEMA.defaults())


def test_parse_collects_every_problem():
    params, problems = SCHEMA.parse({"width": -1, "sizes": [], "bogus": 3, "type": "test_node"}, "f.toml", "nodes[0]")
    assert params is None
    assert {p.key for p in problems} == {"nodes[0].width", "nodes[0].sizes", "nodes[0].bogus"}
    assert all(p.where == "f.toml" for p in problems)
    bogus = next(p for p in problems if p.key.endswith("bogus"))
    assert "width, sizes, names" in bogus.expected and bogus.value == 3


def test_make_and_to_table_round_trip():
    p = SCHEMA.make(width=2.5, sizes=[{"size": 2, "symbol": "x"}, {"size": "2r", "symbol": ""}], names="wall")
    table = SCHEMA.to_table(p)
    assert table == {"type": "test_node", "width": 2.5, "sizes": [{"size": 2.0, "symbol": "x"},
                                                                  {"size": "2r", "symbol": ""}], "names": ["wall"]}
    assert SCHEMA.make(**{k: v for k, v in table.items() if k != "type"}) == p
    with pytest.raises(ProblemList):
        SCHEMA.make(width="wide")


def test_schema_rejects_reserved_names_and_bad_stage():
    with pytest.raises(ValueError):
        NodeSchema("x", "facade", "X", "", (Param("type", "str", "", ""),))
    with pytest.raises(ValueError):
        NodeSchema("x", "nowhere", "X", "", ())
    with pytest.raises(ValueError, match="default of 'w'"):
        NodeSchema("x", "facade", "X", "", (Param("w", "float", -1.0, "", min=0.0),))


def test_defaults_are_converted_like_preset_values():
    schema = NodeSchema("x", "facade", "X", "", (Param("s", "size", 2, ""), Param("f", "float", 1, "")))
    p = schema.defaults()
    assert p.s == Size(2.0) and isinstance(p.f, float)


def test_registry_lists_grammar_nodes_by_stage():
    names = {t.schema.type for t in node_types("mass")}
    assert {"box", "cylinder", "extrude", "roof", "roof_extrude", "translate", "rotate", "scale"} <= names
    assert {t.schema.type for t in node_types("facade")} >= {"subdivide_scope", "subdivide_facade", "repeat",
                                                                "choose"}
    assert get_node_type("insert").schema.stage == "insert"
    with pytest.raises(KeyError, match="unknown node type 'nope'.*box"):
        get_node_type("nope")


def test_register_twice_is_refused():
    schema = NodeSchema("test_twice", "facade", "T", "", ())

    @register(schema)
    def one(model, params, ctx):
        return model

    try:
        with pytest.raises(ValueError):
            @register(schema)
            def two(model, params, ctx):
                return model
    finally:
        REGISTRY.pop("test_twice")


def test_pipeline_stage_keeps_order_and_skips_disabled():
    box = get_node_type("box").schema
    ins = get_node_type("insert").schema
    nodes = (Node("box", box.defaults()), Node("insert", ins.defaults()), Node("box", box.defaults(), enabled=False))
    pipe = Pipeline(nodes, "p")
    assert [n.type for n in pipe.stage("mass", "insert")] == ["box", "insert"]
    assert pipe.stage("grid") == []


def test_frozen_dict_is_read_only():
    d = FrozenDict({"a": 1})
    with pytest.raises(TypeError):
        d["b"] = 2
    assert hash(d) == hash(FrozenDict({"a": 1}))
