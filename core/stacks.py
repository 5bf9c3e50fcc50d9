"""Stacks: the pipeline a building object starts with, and the rules the Blender side applies to a stack.

A building object in Blender holds one pipeline (its "stack"): grammar nodes, then grid, semantics, simulation
and aging nodes. What goes into a new stack, and what a stack says about a symbol, is decided here, without
Blender, so it can be tested on its own:

- :func:`aging_pipeline`: the aging part of a stack (the non-grammar nodes of a scenario preset, or one default
  node of every registered type of those stages);
- :func:`default_stack`: a building's grammar nodes followed by the aging nodes of a scenario, the scenario
  written for that building when there is one (:func:`scenarios_for`);
- :func:`fit_grid_input`: a stack written for another building cut down to the symbols this one has;
- :func:`symbol_presets`, :func:`acts_on`, :func:`covers`: which material preset and which aging technique a
  stack gives a symbol;
- :func:`peeling_layers`: the layer names of a stack's peeling node;
- :func:`default_symbol`: the symbol proposed for a material name or a face attribute value.

Stage-neutral: it uses the schema and the presets, never a stage's code.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable
from typing import Any

from .errors import ParameterError, ProcAgeError
from .presets import list_presets, load_scenario, preset_path, read_toml
from .schema import Node, Pipeline, node_types

DEFAULT_SCENARIO = "general_degradation"
"""The scenario whose aging nodes a building or a mesh made ageable gets when nothing else is asked for."""
AGING_STAGES = ("grid", "semantics", "simulation", "aging")
"""The stages of a stack after the grammar: what an aging stack holds."""
AUTO_SCENARIO = "auto"
"""``default_stack`` scenario: the one written for the building, else :data:`DEFAULT_SCENARIO`."""
NO_SCENARIO = "none"
"""``default_stack`` scenario: the grammar nodes only."""
NO_MATERIAL = "surface"
"""The symbol of faces without a material (and of a name that is only blanks)."""


def default_symbol(name: str) -> str:
    """The symbol proposed for a material or attribute value: its name in lower case, spaces kept."""
    return name.strip().lower() or NO_MATERIAL


def aging_pipeline(scenario: str = DEFAULT_SCENARIO) -> Pipeline:
    """The default aging pipeline: the non-grammar nodes of the scenario preset ``scenario``, or with
    ``scenario`` empty one default node of every registered grid/semantics/simulation/aging type.

    Raises ParameterError, listing the shipped scenarios, for a name no shipped scenario has."""
    if scenario:
        shipped = list_presets("scenarios")
        if scenario not in shipped:
            raise ParameterError(f"scenario {scenario!r}: expected one of {', '.join(shipped) or '(none shipped)'}")
        full = load_scenario(preset_path("scenarios", scenario))
        nodes = tuple(n for n in full.nodes if n.schema.stage in AGING_STAGES)
        return Pipeline(nodes, full.name, full.seed, full.settings)
    nodes = []
    for stage in AGING_STAGES:
        for t in node_types(stage):
            nodes.append(Node(t.schema.type, t.schema.defaults()))
    return Pipeline(tuple(nodes), "aging")


def fit_grid_input(pipeline: Pipeline, symbols: Iterable[str]) -> Pipeline:
    """``pipeline`` with the ``input`` of every grid node cut down to the symbols in ``symbols`` (those a
    model's faces carry), or ``("*",)`` when none of them is there, so that a stack written for another
    building grids this one. Other nodes are unchanged."""
    present = set(symbols)
    nodes = []
    for node in pipeline.nodes:
        wanted = tuple(getattr(node.params, "input", ()) or ())
        if node.schema.stage == "grid" and wanted:
            keep = tuple(s for s in wanted if s == "*" or s in present) or ("*",)
            if keep != wanted:
                node = Node(node.type, dataclasses.replace(node.params, input=keep), node.enabled)
        nodes.append(node)
    return dataclasses.replace(pipeline, nodes=tuple(nodes))


# ---------------------------------------------------------------------------------------- scenarios of a building
def _same_file(a: str, b: str) -> bool:
    return bool(a) and bool(b) and os.path.realpath(a) == os.path.realpath(b)


def _scenario_building(path: str) -> str:
    """Absolute path of the building file a scenario preset names (``[scenario] building``), or ""."""
    try:
        head = read_toml(path).get("scenario", {})
    except ProcAgeError:
        return ""
    bpath = head.get("building") if isinstance(head, dict) else None
    if not isinstance(bpath, str) or not bpath:
        return ""
    return bpath if os.path.isabs(bpath) else os.path.normpath(os.path.join(os.path.dirname(path), bpath))


def scenarios_for(building_path: str) -> list[str]:
    """Names of the shipped scenarios (sorted) whose ``building`` is the file ``building_path``."""
    if not building_path:
        return []
    return [n for n in list_presets("scenarios")
            if _same_file(_scenario_building(preset_path("scenarios", n)), building_path)]


def default_stack(building: Pipeline, building_path: str = "", scenario: str = AUTO_SCENARIO
                  ) -> tuple[Pipeline, str, bool]:
    """The pipeline a new building object gets: ``building`` (grammar nodes) followed by an aging stack.

    scenario : "auto" — the first shipped scenario written for ``building_path`` (see :func:`scenarios_for`),
    else the default of :func:`aging_pipeline`; "none" — no aging stack; or a shipped scenario name.
    A scenario written for this building contributes all its own nodes (a protective wall included) and its
    seed, so the object equals ``python -m core simulate`` of that scenario; another scenario contributes its
    grid, semantics, simulation and aging nodes only (fit them with :func:`fit_grid_input`). A
    pipeline that already has nodes of those stages is kept as it is.

    Returns (pipeline, scenario used — "" for none, own — True when the scenario is the building's own).
    Raises ParameterError for an unknown scenario and ProblemList for a broken preset."""
    if scenario == NO_SCENARIO or any(n.schema.stage in AGING_STAGES for n in building.nodes):
        return building, "", False
    shipped = list_presets("scenarios")
    if scenario == AUTO_SCENARIO:
        mine = scenarios_for(building_path)
        scenario = mine[0] if mine else (DEFAULT_SCENARIO if DEFAULT_SCENARIO in shipped else "")
    elif scenario not in shipped:
        raise ParameterError(f"scenario {scenario!r}: expected one of {', '.join(shipped) or '(none shipped)'}, "
                             f"{AUTO_SCENARIO!r} or {NO_SCENARIO!r}")
    if scenario and scenario in scenarios_for(building_path):
        full = load_scenario(preset_path("scenarios", scenario))
        n = len(building.nodes)
        if full.nodes[:n] == building.nodes:
            return Pipeline(building.nodes + full.nodes[n:], building.name, full.seed, building.settings), \
                scenario, True
    aging = aging_pipeline(scenario)
    nodes = building.nodes + tuple(node for node in aging.nodes if node.schema.stage in AGING_STAGES)
    return Pipeline(nodes, building.name, building.seed, building.settings), scenario or "defaults", False


# ---------------------------------------------------------------------------------------- what a stack says
def covers(inputs: Any, symbol: str) -> bool:
    """True when a node ``input`` (one symbol or several) names ``symbol`` or ``"*"``."""
    names = (inputs,) if isinstance(inputs, str) else tuple(inputs or ())
    return "*" in names or symbol in names


def symbol_presets(nodes: Iterable[Node], symbols: Iterable[str]) -> dict[str, str]:
    """Symbol → material preset name given by the ``material`` nodes among ``nodes`` (the last node whose input
    covers a symbol wins, as the nodes run in order); symbols no material node covers are left out. Pass the
    enabled semantics nodes (``pipeline.stage("semantics")``)."""
    symbols = list(symbols)
    out: dict[str, str] = {}
    for node in nodes:
        if node.type != "material":
            continue
        for sym in symbols:
            if covers(node.params.input, sym):
                out[sym] = node.params.preset
    return out


def acts_on(nodes: Iterable[Node], technique: str, symbol: str) -> bool:
    """True when one of ``nodes`` (the enabled aging nodes) is of type ``technique`` and its input covers
    ``symbol``."""
    return any(n.type == technique and covers(getattr(n.params, "input", ("*",)), symbol) for n in nodes)


def peeling_layers(pipeline: Pipeline) -> list[str]:
    """Names of the layers of the first enabled peeling node (outermost first), or []."""
    for node in pipeline.stage("aging"):
        if node.type == "peeling":
            return [str(t.get("name", f"layer{i}")) for i, t in enumerate(getattr(node.params, "layers", ()))]
    return []
