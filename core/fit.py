"""Fit a scenario written for one building to another building's symbols.

A shipped scenario names the symbols of its own house (``wall``, ``tile``, ``window`` …). A building
imported from a city model or modelled by hand has others (``wall``, ``roof``, ``flat_roof``, ``ground``,
or its materials' names). :func:`fit_to_symbols` rewrites the scenario for that building:

- every symbol list of a node (``input``, ``weak_symbols``, ``weak_input``) keeps the symbols the
  building has and translates the ones that stand for the same part (:data:`SYMBOL_ROLES`: the
  scenario's roof ``tile`` is the building's ``roof``); a node whose list ends up empty is left out;
- the grid covers every symbol of the building but :data:`PASSIVE` ones;
- a gridded symbol that no material node covers gets the material preset of :data:`BUILDING_MATERIALS`
  (or the preset of its own name), and that preset's aging technique when no aging node acts on it.

Each change is reported as a sentence, so a user sees what was fitted.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

from .importers.classify import DEFAULT_SEMANTICS, FLAT_ROOF, GROUND, ROOF, WALL
from .schema import Node, Pipeline, get_node_type
from .semantics import TECHNIQUES, list_materials, load_material
from .stacks import AGING_STAGES, acts_on, symbol_presets

SYMBOL_ROLES = {"tile": "roof", "tiles": "roof", "roof_tile": "roof", "roof": "roof"}
"""A scenario symbol → the symbol that stands for the same part of an imported building."""
BUILDING_MATERIALS = {"wall": "brick", "roof": "roof_tile", "flat_roof": "flat_roof", "window": "glass",
                      "door": "door", "ground": "concrete", "floor": "concrete", "ceiling": "concrete"}
"""The material preset a symbol of an imported building gets when the scenario gives it none."""
PASSIVE = frozenset({"ground", "occluder"})
"""Symbols that are gridded only when the scenario names them (the ground under a building, neighbours)."""
SYMBOL_PARAMS = ("input", "weak_symbols", "weak_input")
"""Parameters that hold symbol lists."""


def _translate(names: Iterable[str], present: set[str]) -> tuple[str, ...]:
    out: list[str] = []
    for s in names:
        t = s if s == "*" or s in present else SYMBOL_ROLES.get(s)
        if t is not None and (t == "*" or t in present) and t not in out:
            out.append(t)
    return tuple(out)


def symbol_material(symbol: str) -> str | None:
    """The material preset a fitted stack gives ``symbol`` when its scenario gives it none: the preset of
    :data:`BUILDING_MATERIALS`, else the preset of the symbol's own name, else None."""
    known = set(list_materials())
    name = BUILDING_MATERIALS.get(symbol, symbol)
    return name if name in known else None


def known_symbols() -> list[str]:
    """The symbols a fitted stack knows what to do with, sorted: the parts of an imported building
    (:data:`BUILDING_MATERIALS`, the CityJSON table's symbols, walls / roofs / flat roofs / ground) and the
    name of every material preset: each gets a material preset from :func:`fit_to_symbols` whatever the
    scenario (``ground`` is passive: it blocks rain and is not gridded)."""
    names = set(BUILDING_MATERIALS) | set(list_materials())
    names |= {s for s in DEFAULT_SEMANTICS.values() if s} | {ROOF, FLAT_ROOF, WALL, GROUND}
    return sorted(names)


def propose_symbol(name: str, known: Iterable[str] | None = None) -> str | None:
    """The known symbol (:func:`known_symbols`, or ``known``) a material name or face attribute value stands
    for, or None: its CityJSON surface type (``WallSurface`` → ``wall``, case and blanks ignored), or its name
    in lower case with blanks and hyphens as underscores, with or without a trailing ``surface``."""
    known = set(known_symbols() if known is None else known)
    low = "_".join(str(name).strip().lower().replace("-", " ").split())
    semantics = {k.lower(): v for k, v in DEFAULT_SEMANTICS.items()}
    flat = low.replace("_", "")
    if flat in semantics:
        target = semantics[flat]
        return target if target in known else None
    for cand in (low, low.removesuffix("surface").rstrip("_")):
        if cand and cand in known:
            return cand
    return None


def _insert_at(nodes: list[Node], stage: str, before: str | None = None) -> int:
    """Index after the last node of ``stage`` (before the first node of type ``before`` when given)."""
    if before is not None:
        for i, n in enumerate(nodes):
            if n.type == before:
                return i
    idx = [i for i, n in enumerate(nodes) if n.schema.stage == stage]
    return idx[-1] + 1 if idx else len(nodes)


def fit_to_symbols(pipeline: Pipeline, symbols: Iterable[str]) -> tuple[Pipeline, list[str]]:
    """``pipeline`` fitted to a building whose faces carry ``symbols``; returns (pipeline, notes). Grammar
    nodes are kept as they are."""
    present = {s for s in symbols if s}
    notes: list[str] = []
    nodes: list[Node] = []
    for node in pipeline.nodes:
        if node.schema.stage not in AGING_STAGES:  # the building's own grammar nodes stay as they are
            nodes.append(node)
            continue
        changes = {}
        for name in SYMBOL_PARAMS:
            old = tuple(getattr(node.params, name, ()) or ())
            if not old or not any(p.name == name for p in node.schema.params):
                continue
            new = _translate(old, present)
            if new != old:
                changes[name] = new
        if node.schema.stage == "grid":
            wanted = changes.get("input", tuple(node.params.input))
            extra = () if "*" in wanted else tuple(sorted(present - PASSIVE - set(wanted)))
            if extra:
                changes["input"] = wanted + extra
        if "input" in changes and not changes["input"]:
            notes.append(f"{node.type} left out: none of its symbols {list(node.params.input)} is on this building")
            continue
        if changes:
            desc = ", ".join(f"{k} {list(getattr(node.params, k))} → {list(v)}" for k, v in changes.items())
            notes.append(f"{node.type}: {desc}")
            node = Node(node.type, dataclasses.replace(node.params, **changes), node.enabled)
        nodes.append(node)
    grid = [n for n in nodes if n.schema.stage == "grid" and n.enabled]
    gridded = sorted(present) if not grid or "*" in grid[-1].params.input else list(grid[-1].params.input)
    given = symbol_presets([n for n in nodes if n.schema.stage == "semantics" and n.enabled], gridded)
    material_schema = get_node_type("material").schema
    for sym in gridded:
        if sym in given:
            continue
        preset = symbol_material(sym)
        if preset is None:
            notes.append(f"symbol {sym!r} has no material preset: it keeps the default layers")
            continue
        material = Node("material", material_schema.make(input=[sym], preset=preset))
        nodes.insert(_insert_at(nodes, "semantics"), material)
        notes.append(f"material {preset!r} for {sym!r}")
        aging = [n for n in nodes if n.schema.stage == "aging" and n.enabled]
        mat = load_material(preset)
        if not any(acts_on(aging, t, sym) for t in TECHNIQUES):
            nodes.insert(_insert_at(nodes, "aging", before="debris"), mat.aging_node((sym,)))
            notes.append(f"{mat.technique} for {sym!r} (the {preset} preset's technique)")
    return dataclasses.replace(pipeline, nodes=tuple(nodes)), notes
