"""Inputs a hostile user or a broken pipe gives: every one a clear, short message and the right exit code."""

import os
import subprocess
import sys

import pytest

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
