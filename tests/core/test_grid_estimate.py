"""The grid estimate (core.grid.estimate_points, the Grid panel's point count) against the built grid: within
15 % on every shipped building preset, on the shipped scenarios' own grids and on the shared CityJSON buildings."""

import os

import pytest

from core.grammar.build import build
from core.grid import estimate_points, subdivide_grid
from core.grid.node import GRID_SCHEMA
from core.importers.building import load_mesh_building
from core.presets import list_presets, load_building, preset_path
from core.scenario import open_scenario

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "cityjson")
CITY = ("rotterdam_one.json", "delft_1b.json", "DH_01_subs.city.json#GUID_13974D93-CB4F-4B5A-AB1E-577DD9928CF2")
TOLERANCE = 0.15


def _close(mesh, cell: float, symbols=("*",)) -> None:
    params = GRID_SCHEMA.make(input=tuple(symbols), cell_size=cell, max_points=10**8)
    built = subdivide_grid(mesh, params).n
    est = estimate_points(mesh.subset(mesh.select(symbols)), cell)
    assert abs(est - built) <= TOLERANCE * built, f"estimate {est:,} vs {built:,} built at {cell} m"


@pytest.mark.parametrize("cell", [0.1, 0.25])
@pytest.mark.parametrize("name", list_presets("buildings"))
def test_building_presets(name, cell):
    model = build(load_building(preset_path("buildings", name)), 1)
    _close(model.mesh, cell)


@pytest.mark.parametrize("name", list_presets("scenarios"))
def test_scenario_grids(name):
    run = open_scenario(preset_path("scenarios", name))
    grid = run.pipeline.stage("grid")[-1].params
    est = estimate_points(run.model.mesh.subset(run.model.mesh.select(grid.input)), grid.cell_size)
    assert abs(est - run.grid.n) <= TOLERANCE * run.grid.n, (est, run.grid.n)


@pytest.mark.parametrize("cell", [0.1, 0.25])
@pytest.mark.parametrize("ref", CITY)
def test_cityjson_buildings(ref, cell):
    path = os.path.join(DATA, ref.split("#")[0])
    if not os.path.exists(path):
        if os.environ.get("CI") == "true":
            pytest.fail(f"the shared CityJSON buildings are missing at {DATA}")
        pytest.skip("shared CityJSON data not present")
    _close(load_mesh_building(os.path.join(DATA, ref)).model.mesh, cell)
