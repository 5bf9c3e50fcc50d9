"""Inputs a hostile user or a broken pipe gives: every one a clear, short message and the right exit code."""

import os
import subprocess
import sys
import tracemalloc

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.__main__ import main
from core.errors import Problem, ProblemList, brief
from core.presets import MAX_FRAMES, load_scenario, preset_path, read_toml

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_messages_show_at_most_80_characters_of_a_value():
    huge = list(range(10**6))
    text = str(Problem("f.toml", "nodes[0].size", huge, "three numbers"))
    assert len(text) < 200 and "characters)" in text
    assert brief("short") == "'short'"


def test_a_vec3_with_a_million_items_gives_a_one_line_error(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text("[[nodes]]\ntype = \"box\"\nsize = [" + ", ".join("1" for _ in range(10**6)) + "]\n")
    from core.presets import load_building

    with pytest.raises(ProblemList) as err:
        load_building(str(path))
    assert len(str(err.value)) < 400


def test_deeply_nested_toml_is_a_problem_not_a_recursion_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ProblemList, match="nested too deep"):
        read_toml(str(path))


def test_frames_are_bounded(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", preset_path("scenarios", "roof_beams"), "--frames", "1" + "0" * 20])
    assert exc.value.code == 2 and f"1 to {MAX_FRAMES}" in capsys.readouterr().err
    scen = tmp_path / "s.toml"
    scen.write_text(open(preset_path("scenarios", "roof_beams"), encoding="utf-8").read().replace(
        "frames = 40", f"frames = {MAX_FRAMES + 1}").replace('"../buildings/', f'"{ROOT}/presets/buildings/'))
    with pytest.raises(ProblemList, match="scenario.frames"):
        load_scenario(str(scen))


def test_a_broken_pipe_ends_quietly_with_the_stats_written(tmp_path):
    stats = tmp_path / "stats.json"
    cmd = (f"{sys.executable} -m core simulate {preset_path('scenarios', 'roof_beams')} --frames 4 "
           f"--stats {stats} | head -n 1")
    out = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("\n") == 1 and "Traceback" not in out.stderr and "BrokenPipe" not in out.stderr
    assert stats.is_file() and '"frame": 4' in stats.read_text()


SHED = preset_path("buildings", "shed_house")


def _scenario(tmp_path, building: str, nodes: str) -> str:
    path = tmp_path / "s.toml"
    path.write_text(f'[scenario]\nname = "s"\nbuilding = "{building}"\n' + nodes)
    return str(path)


def test_a_symbol_the_building_lacks_is_an_error_naming_the_ones_it_has(tmp_path, capsys):
    scen = _scenario(tmp_path, SHED, '[[nodes]]\ntype = "subdivide_grid"\ninput = ["wall", "wal"]\n'
                     '[[nodes]]\ntype = "material"\ninput = "rooof"\npreset = "plaster"\n')
    assert main(["simulate", scen, "--frames", "1"]) == 2
    err = capsys.readouterr().err
    assert "subdivide_grid.input = 'wal'" in err and "material.input = 'rooof'" in err and "wall" in err


def test_a_simulation_node_in_a_building_file_is_an_error(tmp_path):
    from core.presets import load_building

    bad = tmp_path / "b.toml"
    bad.write_text(open(SHED, encoding="utf-8").read() + '\n[[nodes]]\ntype = "rain_cast"\n')
    with pytest.raises(ProblemList, match="rain_cast.*put simulation nodes in a scenario"):
        load_building(str(bad))


def test_an_empty_building_is_an_error(tmp_path, capsys):
    empty = tmp_path / "empty.obj"
    empty.write_text("v 0 0 0\n")
    scen = _scenario(tmp_path, SHED, '[[nodes]]\ntype = "subdivide_grid"\n')
    assert main(["simulate", scen, "--building", str(empty), "--frames", "1"]) == 2
    assert "faces = 0" in capsys.readouterr().err


def test_inward_faces_are_reported_with_their_count(tmp_path, capsys):
    box = tmp_path / "inside_out.obj"
    box.write_text("v 0 0 0\nv 2 0 0\nv 2 2 0\nv 0 2 0\nv 0 0 2\nv 2 0 2\nv 2 2 2\nv 0 2 2\n"  # reversed faces
                   "f 2 3 4 1\nf 8 7 6 5\nf 5 6 2 1\nf 6 7 3 2\nf 7 8 4 3\nf 8 5 1 4\n")
    scen = _scenario(tmp_path, SHED, '[[nodes]]\ntype = "subdivide_grid"\ncell_size = 0.5\n')
    assert main(["simulate", scen, "--building", str(box), "--frames", "1"]) == 0
    out = capsys.readouterr().out
    assert "6 of 6 faces enclose a negative volume" in out


@settings(deadline=None, max_examples=60)
@given(st.lists(st.text(st.characters(exclude_categories=("Cs",)), max_size=12), min_size=1, max_size=4,
                unique=True))
def test_any_symbol_name_survives_a_ply_round_trip(tmp_path_factory, names):
    import numpy as np

    from core.mesh import Mesh
    from core.meshio import read_ply, write_ply

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    mesh = Mesh.from_faces(pts, [[0, 1, 2]] * len(names))
    mesh.symbols = list(names)
    mesh.symbol = np.arange(len(names), dtype=np.int32)
    path = str(tmp_path_factory.mktemp("ply") / "m.ply")
    write_ply(path, mesh)
    back = read_ply(path)
    assert [back.symbols[i] for i in back.symbol] == list(names)


def test_a_grid_over_the_memory_budget_is_refused_before_anything_is_allocated():
    from core.errors import BudgetError
    from core.grammar import build
    from core.grid import GRID_SCHEMA, subdivide_grid

    mesh = build(load_scenario(preset_path("scenarios", "general_degradation")), 1).mesh
    tracemalloc.start()
    with pytest.raises(BudgetError, match=r"over the memory budget of .*cell_size of ([0-9.]+) m or more"):
        subdivide_grid(mesh, GRID_SCHEMA.make(cell_size=0.001, max_points=10**12))
    assert tracemalloc.get_traced_memory()[1] < 100e6  # refused from the estimate, before allocating
    tracemalloc.stop()
    with pytest.raises(BudgetError, match="256 MiB"):
        subdivide_grid(mesh, GRID_SCHEMA.make(cell_size=0.01, max_memory=0.25))
    assert subdivide_grid(mesh, GRID_SCHEMA.make(cell_size=0.2, max_memory=0.25)).n > 0


def test_building_an_empty_model_is_an_error(tmp_path, capsys):
    empty = tmp_path / "empty.toml"
    empty.write_text('[building]\nname = "nothing"\n')
    assert main(["build", str(empty), "-o", str(tmp_path / "x.ply")]) == 2
    assert "empty model" in capsys.readouterr().err and not (tmp_path / "x.ply").exists()


@pytest.mark.parametrize("node, key, value", [
    ("extrude", "footprint", [0.0] * 200_002),
    ("subdivide_grid", "input", ["wall"] * 1_001),
    ("subdivide_facade", "sections", [{"size": "1r"}] * 1_001),
    ("ruin_shield", "weak_points", [{"relative": [0.5, 0.5, 0.5], "radius": 1.0}] * 10_001),
])
def test_list_parameters_are_bounded_with_their_length_in_the_message(node, key, value):
    from core.schema import get_node_type

    with pytest.raises(ProblemList, match=r"at most [0-9,]+ items \(got [0-9,]+\)") as err:
        get_node_type(node).schema.make(**{key: value})
    assert len(str(err.value)) < 400


def test_the_core_version_is_part_of_the_cache_key(monkeypatch):
    import core.cache_key
    from core.cache import pipeline_hash

    pipe = load_scenario(preset_path("scenarios", "roof_beams"))
    before = pipeline_hash(pipe, 1)
    monkeypatch.setattr(core.cache_key, "__version__", "9.9.9")
    assert pipeline_hash(pipe, 1) != before
