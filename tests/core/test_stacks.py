"""core.stacks: the pipeline a building object starts with, fitted to its symbols, and what a stack gives a symbol."""

import dataclasses

import pytest

from core.errors import ParameterError
from core.presets import list_presets, load_building, load_scenario, preset_path
from core.schema import STAGES, Node, Pipeline, get_node_type, node_types
from core.stacks import (
    AGING_STAGES,
    AUTO_SCENARIO,
    DEFAULT_SCENARIO,
    NO_MATERIAL,
    NO_SCENARIO,
    acts_on,
    aging_pipeline,
    covers,
    default_stack,
    default_symbol,
    fit_grid_input,
    peeling_layers,
    scenarios_for,
    symbol_presets,
)

GRAMMAR = tuple(s for s in STAGES if s not in AGING_STAGES)


def building(name):
    return load_building(preset_path("buildings", name))


def scenario(name):
    return load_scenario(preset_path("scenarios", name))


def node(node_type, **values):
    return Node(node_type, get_node_type(node_type).schema.make(**values))


def test_aging_stages_are_the_stages_after_the_grammar():
    assert AGING_STAGES == STAGES[-len(AGING_STAGES):]
    assert "mass" in GRAMMAR and not set(GRAMMAR) & set(AGING_STAGES)


def test_default_symbol():
    assert default_symbol("  Red Brick ") == "red brick"
    assert default_symbol("   ") == NO_MATERIAL == default_symbol("")


def test_aging_pipeline_of_a_scenario_keeps_its_aging_nodes():
    full = scenario(DEFAULT_SCENARIO)
    got = aging_pipeline(DEFAULT_SCENARIO)
    assert got.nodes == tuple(n for n in full.nodes if n.schema.stage in AGING_STAGES)
    assert (got.name, got.seed) == (full.name, full.seed)


def test_aging_pipeline_without_a_scenario_has_one_default_node_per_type():
    got = aging_pipeline("")
    want = [t.schema.type for stage in AGING_STAGES for t in node_types(stage)]
    assert [n.type for n in got.nodes] == want
    assert all(n.params == get_node_type(n.type).schema.defaults() for n in got.nodes)
    assert got.name == "aging"


def test_aging_pipeline_of_an_unknown_scenario_lists_the_shipped_ones():
    with pytest.raises(ParameterError) as err:
        aging_pipeline("general_degradaton")
    assert "general_degradaton" in str(err.value)
    for name in list_presets("scenarios"):
        assert name in str(err.value)


def test_fit_grid_input_keeps_the_symbols_the_model_has():
    grid = node("subdivide_grid", input=["wall", "roof", "door"])
    other = node("material", input="wall", preset="plaster")
    pipe = Pipeline((grid, other), "p", 3)
    got = fit_grid_input(pipe, ["roof", "wall", "chimney"])
    assert got.nodes[0].params.input == ("wall", "roof")
    assert got.nodes[1] is other and (got.name, got.seed) == ("p", 3)
    assert fit_grid_input(pipe, ["glass"]).nodes[0].params.input == ("*",)  # nothing left: everything
    assert fit_grid_input(pipe, ["wall", "roof", "door"]) == pipe


def test_fit_grid_input_keeps_a_star_and_the_enabled_flag():
    grid = Node("subdivide_grid", get_node_type("subdivide_grid").schema.make(input=["*", "gone"]), False)
    got = fit_grid_input(Pipeline((grid,)), ["wall"]).nodes[0]
    assert got.params.input == ("*",) and got.enabled is False


def test_scenarios_for_names_the_scenarios_written_for_a_building():
    assert DEFAULT_SCENARIO in scenarios_for(preset_path("buildings", "mudbrick_house"))
    for name in list_presets("buildings"):
        for sc in scenarios_for(preset_path("buildings", name)):
            assert sc in list_presets("scenarios")
    assert scenarios_for("") == []


def test_default_stack_of_a_building_with_its_own_scenario_is_that_scenario():
    path = preset_path("buildings", "mudbrick_house")
    own = scenarios_for(path)[0]
    stack, used, mine = default_stack(building("mudbrick_house"), path)
    full = scenario(own)
    assert (used, mine) == (own, True)
    assert stack.nodes == full.nodes and stack.seed == full.seed


def test_default_stack_with_another_scenario_adds_its_aging_nodes_only():
    bld = building("shed_house")
    stack, used, mine = default_stack(bld, preset_path("buildings", "shed_house"), DEFAULT_SCENARIO)
    assert (used, mine) == (DEFAULT_SCENARIO, False)
    n = len(bld.nodes)
    assert stack.nodes[:n] == bld.nodes and stack.seed == bld.seed
    assert stack.nodes[n:] == aging_pipeline(DEFAULT_SCENARIO).nodes


def test_default_stack_without_a_building_file_takes_the_default_scenario():
    bld = building("cga_example")
    stack, used, mine = default_stack(bld, "", AUTO_SCENARIO)
    assert (used, mine) == (DEFAULT_SCENARIO, False)
    assert stack.nodes[len(bld.nodes):] == aging_pipeline(DEFAULT_SCENARIO).nodes


def test_default_stack_none_and_a_stack_that_ages_already_are_kept():
    bld = building("mudbrick_house")
    assert default_stack(bld, preset_path("buildings", "mudbrick_house"), NO_SCENARIO) == (bld, "", False)
    full = scenario(DEFAULT_SCENARIO)
    assert default_stack(full, "", DEFAULT_SCENARIO) == (full, "", False)


def test_default_stack_rejects_an_unknown_scenario():
    with pytest.raises(ParameterError, match="no_such_scenario"):
        default_stack(building("mudbrick_house"), "", "no_such_scenario")


def test_covers():
    assert covers("wall", "wall") and covers(("roof", "wall"), "wall") and covers(["*"], "anything")
    assert not covers("roof", "wall") and not covers((), "wall") and not covers(None, "wall")


def test_symbol_presets_last_material_node_wins():
    nodes = [node("material", input="*", preset="stone"), node("material", input=["wall"], preset="plaster"),
             node("subdivide_grid")]
    assert symbol_presets(nodes, ["wall", "roof"]) == {"wall": "plaster", "roof": "stone"}
    assert symbol_presets(nodes[1:], ["roof"]) == {}


def test_acts_on():
    nodes = [node("deepening", input="tile"), node("no_insert", input=["window", "door"])]
    assert acts_on(nodes, "deepening", "tile") and acts_on(nodes, "no_insert", "door")
    assert not acts_on(nodes, "deepening", "wall") and not acts_on(nodes, "peeling", "tile")


def test_peeling_layers():
    full = scenario(DEFAULT_SCENARIO)
    peel = next(n for n in full.nodes if n.type == "peeling")
    want = [str(t.get("name", f"layer{i}")) for i, t in enumerate(peel.params.layers)]
    assert peeling_layers(full) == want and want
    off = dataclasses.replace(full, nodes=tuple(dataclasses.replace(n, enabled=n.type != "peeling")
                                                for n in full.nodes))
    assert peeling_layers(off) == []
