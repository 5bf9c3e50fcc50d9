"""The simulate command's user errors: every one a clear message and exit code 2, never a traceback."""

import os
import subprocess
import sys

import numpy as np
import pytest

from core.errors import ProblemList
from core.meshio import read_obj
from core.presets import load_scenario, preset_path

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _simulate(*args):
    return subprocess.run([sys.executable, "-m", "core", "simulate", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def _shed_scenario(tmp_path, nodes: str):
    """A scenario file over the shed house: its grid node, then ``nodes`` (TOML [[nodes]] tables)."""
    path = tmp_path / "bad.toml"
    path.write_text(f'''[scenario]
name = "bad"
building = "{preset_path("buildings", "shed_house")}"
[[nodes]]
type = "subdivide_grid"
''' + nodes)
    return path


def test_an_unwritable_stats_path_is_named_in_the_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    out = _simulate(preset_path("scenarios", "roof_beams"), "--frames", "1", "--stats", str(blocker / "s.json"))
    assert out.returncode == 2
    assert str(blocker / "s.json") in out.stderr and "Traceback" not in out.stderr


def test_step_parameters_are_checked_when_the_scenario_loads(tmp_path):
    bad = _shed_scenario(tmp_path, '''[[nodes]]
type = "ruin_shield"
weak_points = [{ position = [1, 2], radius = 0.5 }]
[[nodes]]
type = "rain_cast"
direction = [0.0, 0.0, 1.0]
''')
    with pytest.raises(ProblemList) as err:
        load_scenario(str(bad))
    keys = [p.key for p in err.value.problems]
    assert keys == ["nodes[1]", "nodes[2]"]  # both reported at once, with the file
    text = str(err.value)
    assert "weak_points[0].position" in text and "direction" in text and str(bad) in text
    out = _simulate(str(bad))
    assert out.returncode == 2 and "Traceback" not in out.stderr


def test_a_mesh_file_with_non_finite_coordinates_is_refused(tmp_path):
    obj = tmp_path / "bad.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with pytest.raises(ProblemList) as err:
        read_obj(str(obj))
    assert err.value.problems[0].key == "vertex 3" and str(obj) in str(err.value)
    good = tmp_path / "good.obj"
    good.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert np.isfinite(read_obj(str(good)).points).all()


def test_peeling_layers_are_checked_when_the_scenario_loads(tmp_path):
    bad = _shed_scenario(tmp_path, '''[[nodes]]
type = "peeling"
layers = [{ name = "plaster", min = 0.5, max = 0.2, depth = 0.0 }]
''')
    with pytest.raises(ProblemList) as err:
        load_scenario(str(bad))
    assert [p.key.split(".")[0] for p in err.value.problems] == ["nodes[1]"]
    assert "layers[0]" in str(err.value) and str(bad) in str(err.value)
