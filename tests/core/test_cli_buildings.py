"""Scenarios on buildings nobody wrote them for: --building, --cell-size, --occluders, --aged, fitting,
failing frames and their exit codes, and build's missing output folders."""

import json
import os

import numpy as np
import pytest

from core.__main__ import main
from core.errors import GeometryError, ProblemList
from core.fit import fit_to_symbols
from core.meshio import read_ply
from core.presets import load_scenario, preset_path
from core.run import Run
from core.scenario import open_scenario, parse_frames, simulate
from core.simulation.simulator import Simulator
from tests.cityjson_files import cube_pair

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data", "cityjson")
BOX_OBJ = """v 0 0 0\nv 4 0 0\nv 4 4 0\nv 0 4 0\nv 0 0 3\nv 4 0 3\nv 4 4 3\nv 0 4 3\nv 2 0 5\nv 2 4 5
f 1 4 3 2\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8
f 5 6 9\nf 7 8 10\nf 6 7 10 9\nf 8 5 9 10
"""
GENERAL = preset_path("scenarios", "general_degradation")


@pytest.fixture
def box_obj(tmp_path):
    path = tmp_path / "box.obj"
    path.write_text(BOX_OBJ)
    return str(path)


def test_fit_translates_symbols_and_fills_in_materials():
    pipe = load_scenario(GENERAL)
    fitted, notes = fit_to_symbols(pipe, ["wall", "roof", "flat_roof", "ground"])
    grid = fitted.stage("grid")[0]
    assert tuple(grid.params.input) == ("wall", "roof", "flat_roof")  # tile → roof; ground stays passive
    mats = {tuple(n.params.input): n.params.preset for n in fitted.stage("semantics")}
    assert mats == {("wall",): "plaster", ("roof",): "roof_tile", ("flat_roof",): "flat_roof"}
    aging = [(n.type, tuple(getattr(n.params, "input", ()))) for n in fitted.stage("aging")]
    assert ("deepening", ("roof",)) in aging and ("deepening", ("flat_roof",)) in aging
    assert all(t != "no_insert" for t, _ in aging)  # no window or door on this building
    assert aging[-1][0] == "debris"  # added techniques run before the debris
    assert any("no_insert left out" in n for n in notes)
    same, none = fit_to_symbols(pipe, ["wall", "window", "door", "tile"])
    assert same.nodes == pipe.nodes and none == []  # the scenario's own symbols: nothing to fit


def test_a_symbol_without_preset_is_reported():
    _, notes = fit_to_symbols(load_scenario(GENERAL), ["wall", "gargoyle"])
    assert any("'gargoyle' has no material preset" in n for n in notes)


def test_open_scenario_ages_an_obj_with_its_scenario_fitted(box_obj, tmp_path):
    run = open_scenario(GENERAL, building=box_obj, cell_size=0.25)
    assert run.grid.cell_size == 0.25
    assert set(run.grid.symbols) >= {"wall", "roof"}
    assert not run.pipeline.stage("mass", "component", "facade", "insert")  # no grammar node left
    assert run.fitted
    # a cache of the OBJ building is outdated when the file changes
    cache = tmp_path / "cache"
    open_scenario(GENERAL, cache_dir=str(cache), building=box_obj, cell_size=0.25).state(2)
    again = open_scenario(GENERAL, cache_dir=str(cache), building=box_obj, cell_size=0.25)
    assert again.notice == ""
    with open(box_obj, "a") as fh:
        fh.write("# edited\n")
    edited = open_scenario(GENERAL, cache_dir=str(cache), building=box_obj, cell_size=0.25)
    assert "other parameters" in edited.notice


def test_cli_ages_a_building_file_and_writes_aged_frames(box_obj, tmp_path, capsys):
    pattern = str(tmp_path / "out" / "aged_{frame:03d}.ply")
    stats = tmp_path / "stats.json"
    code = main(["simulate", GENERAL, "--frames", "4", "--building", box_obj, "--cell-size", "0.2", "--aged",
                 pattern, "--aged-frames", "2,4", "--stats", str(stats), "--quiet"])
    assert code == 0
    assert sorted(os.listdir(tmp_path / "out")) == ["aged_002.ply", "aged_004.ply"]
    aged = read_ply(str(tmp_path / "out" / "aged_004.ply"))
    assert aged.n_faces > 0 and {"wall", "roof"} <= set(aged.symbols)
    doc = json.loads(stats.read_text())
    assert doc["cell_size"] == 0.2 and len(doc["frames"]) == 4 and "roof" in doc["frames"][0]["groups"]


def test_aged_frames_are_parsed_and_checked():
    assert parse_frames("1,3-5,3", 10) == [1, 3, 4, 5]
    for bad in ("0", "4-2", "11", "x"):
        with pytest.raises(Exception, match="--aged-frames"):
            parse_frames(bad, 10)


def test_several_aged_frames_need_a_frame_pattern(box_obj, tmp_path, capsys):
    code = main(["simulate", GENERAL, "--frames", "3", "--building", box_obj, "--cell-size", "0.3", "--aged",
                 str(tmp_path / "one.ply"), "--aged-frames", "1-2", "--quiet"])
    assert code == 2 and "{frame}" in capsys.readouterr().err


@pytest.mark.parametrize("error, code", [(RuntimeError("boom"), 1), (GeometryError("bad face"), 2)])
def test_a_failing_frame_names_itself_and_exits_non_zero(monkeypatch, capsys, error, code):
    real = Simulator.step

    def step(self, state, frame):
        if frame == 3:
            raise error
        return real(self, state, frame)

    monkeypatch.setattr(Simulator, "step", step)
    assert main(["simulate", preset_path("scenarios", "roof_beams"), "--frames", "5", "--quiet"]) == code
    err = capsys.readouterr().err
    assert "frame 3 failed" in err and str(error) in err and "Traceback" not in err


def test_bad_building_and_cell_size_are_user_errors(tmp_path, capsys):
    assert main(["simulate", GENERAL, "--building", str(tmp_path / "nope.toml"), "--frames", "1"]) == 2
    assert "nope.toml" in capsys.readouterr().err
    assert main(["simulate", GENERAL, "--cell-size", "-1", "--frames", "1"]) == 2
    assert "--cell-size" in capsys.readouterr().err


def test_scenario_may_name_a_mesh_building(box_obj, tmp_path):
    scen = tmp_path / "s.toml"
    text = open(GENERAL, encoding="utf-8").read().replace('"../buildings/mudbrick_house.toml"', '"box.obj"')
    scen.write_text(text)
    pipe = load_scenario(str(scen))
    assert pipe.settings["building"] == box_obj and not pipe.stage("mass")
    stats = simulate(str(scen), frames=2, cell_size=0.3)
    assert stats["points"] > 0 and "roof" in stats["frames"][-1]["groups"]


def test_build_makes_missing_output_folders(tmp_path, capsys):
    out = tmp_path / "a" / "b" / "house.ply"
    assert main(["build", preset_path("buildings", "shed_house"), "-o", str(out), "--json",
                 str(tmp_path / "c" / "s.json")]) == 0
    assert out.is_file() and (tmp_path / "c" / "s.json").is_file()


@pytest.mark.skipif(not os.path.isdir(DATA), reason="shared CityJSON data not present")
def test_cityjson_building_with_id_has_its_neighbours_as_occluders():
    path = os.path.join(DATA, "DH_01_subs.city.json")
    doc = json.load(open(path))
    first = next(k for k, v in doc["CityObjects"].items() if v["type"] == "Building")
    run = open_scenario(GENERAL, building=f"{path}#{first}", cell_size=0.3)
    assert run.occluders is not None
    alone = open_scenario(GENERAL, building=path, cell_size=0.3)
    assert run.grid.n < alone.grid.n
    np.testing.assert_array_less(-1e-9, run.grid.points[:, 2])


def test_the_other_buildings_of_the_file_cast_rain_shadows(tmp_path):
    """Rain slanting from the east: the west cube's east wall is sheltered by its neighbour."""
    scen = tmp_path / "rain.toml"
    scen.write_text('[scenario]\nname = "rain"\n[[nodes]]\ntype = "subdivide_grid"\ninput = "*"\ncell_size = 0.25\n'
                    '[[nodes]]\ntype = "rain_cast"\ndirection = [-1.0, 0.0, -1.0]\n')
    pair = cube_pair(tmp_path)
    run = open_scenario(str(scen), building=f"{pair}#west")
    east_wall = run.grid.normals[:, 0] > 0.9
    alone = Run(run.pipeline, model=run.model)  # the same building without its neighbour
    sheltered, open_ = run.state(1).runoff[east_wall].mean(), alone.state(1).runoff[east_wall].mean()
    assert open_ > 0 and sheltered < 0.5 * open_


def test_a_step_that_makes_the_state_non_finite_is_named_with_its_frame(tmp_path, monkeypatch, capsys):
    from core.schema import REGISTRY, NodeType

    real = REGISTRY["corrode"]

    def poisoned(ctx, grid, state, params):
        real.run(ctx, grid, state, params)
        if ctx.frame == 2:
            state.composite[:3] = np.nan

    monkeypatch.setitem(REGISTRY, "corrode", NodeType(real.schema, poisoned))
    code = main(["simulate", preset_path("scenarios", "roof_beams"), "--frames", "3", "--quiet",
                 "--stats", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    assert code == 2 and "frame 2" in err and "'corrode'" in err and "non-finite" in err
    assert not (tmp_path / "s.json").exists()


def test_rain_amount_is_bounded():
    from core.simulation import make_node

    with pytest.raises(ProblemList, match="amount"):
        make_node("rain_cast", amount=1e39)
