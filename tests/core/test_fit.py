"""core.fit: the symbols a fitted stack knows, and the symbol a material name or attribute value proposes."""

import pytest

from core.fit import BUILDING_MATERIALS, fit_to_symbols, known_symbols, propose_symbol, symbol_material
from core.importers.classify import DEFAULT_SEMANTICS
from core.presets import load_scenario, preset_path
from core.semantics import list_materials
from core.stacks import symbol_presets


def test_known_symbols_cover_building_parts_and_every_material_preset():
    known = known_symbols()
    assert known == sorted(set(known))
    assert {"wall", "roof", "flat_roof", "ground", "window", "door"} <= set(known)
    assert set(list_materials()) <= set(known) and set(BUILDING_MATERIALS) <= set(known)
    assert {s for s in DEFAULT_SEMANTICS.values() if s} <= set(known)


@pytest.mark.parametrize("name,symbol", [
    ("WallSurface", "wall"), ("RoofSurface", "roof"), ("GroundSurface", "ground"), ("Roof Surface", "roof"),
    ("wallsurface", "wall"), ("Wall", "wall"), ("  FLAT roof ", "flat_roof"), ("flat-roof", "flat_roof"),
    ("Brick", "brick"), ("Roof Tile", "roof_tile"), ("Window", "window"), ("OuterCeilingSurface", "ceiling"),
    ("Brick Wall", None), ("Material.001", None), ("", None), ("3", None), ("ClosureSurface", None)])
def test_propose_symbol(name, symbol):
    assert propose_symbol(name) == symbol


@pytest.mark.parametrize("scenario", ["general_degradation", "humidity_wall", "roof_beams"])
def test_every_known_symbol_gets_a_material_when_fitted_unless_passive(scenario):
    pipe = load_scenario(preset_path("scenarios", scenario))
    for sym in known_symbols():
        fitted, _ = fit_to_symbols(pipe, [sym, "ground"])
        grids = fitted.stage("grid")
        if sym == "ground":  # passive: gridded (and given a material) only when the scenario names it
            continue
        assert sym in grids[0].params.input or "*" in grids[0].params.input, sym
        preset = symbol_presets(fitted.stage("semantics"), [sym]).get(sym)
        assert preset is not None, sym
        if not any(sym in n.params.input for n in pipe.stage("semantics")):  # else the scenario's own preset
            assert preset == symbol_material(sym), sym
