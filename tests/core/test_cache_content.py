"""The frame cache is keyed by content: the files a run reads (material presets, detail models, building
files) are hashed, relative paths resolve against the file that names them, and an edit marks the cache
outdated so no frame from before the edit is served."""

import os
import shutil

import numpy as np

from core.cache import file_digest, pipeline_hash
from core.presets import PRESETS_DIR, load_scenario, preset_path
from core.run import Run
from core.scenario import open_scenario

SHED = preset_path("buildings", "shed_house")


def _scenario(tmp_path, material: str) -> str:
    """A scenario over the shed house whose walls and ground take the material preset ``material``."""
    path = tmp_path / "scenario.toml"
    path.write_text(f'''[scenario]
name = "content"
building = "{SHED}"
[[nodes]]
type = "subdivide_grid"
input = ["tile", "wall", "window", "door", "ground"]
cell_size = 0.2
[[nodes]]
type = "material"
input = ["wall", "ground"]
preset = "{material}"
[[nodes]]
type = "ruin_shield"
p = 0.05
[[nodes]]
type = "rain_cast"
[[nodes]]
type = "corrode"
''')
    return str(path)


def test_editing_a_material_between_two_runs_recomputes_the_frames(tmp_path):
    shutil.copy(os.path.join(PRESETS_DIR, "materials", "plaster.toml"), tmp_path / "my_plaster.toml")
    scen = _scenario(tmp_path, "my_plaster.toml")
    cache = str(tmp_path / "cache")
    first = Run(load_scenario(scen), cache_dir=cache).state(5)
    again = Run(load_scenario(scen), cache_dir=cache)
    assert again.notice == ""  # unchanged files: the cached frames are served
    np.testing.assert_array_equal(again.state(5).shield, first.shield)
    text = (tmp_path / "my_plaster.toml").read_text().replace("shield = 0.9", "shield = 0.3")
    (tmp_path / "my_plaster.toml").write_text(text)
    edited = Run(load_scenario(scen), cache_dir=cache)
    assert "other parameters" in edited.notice
    fresh = Run(load_scenario(scen)).state(5)  # no cache at all
    got = edited.state(5)
    np.testing.assert_array_equal(got.shield, fresh.shield)
    assert got.shield.mean() < first.shield.mean() - 0.3


def test_a_relative_preset_resolves_against_the_scenario_not_the_working_directory(tmp_path, monkeypatch):
    shutil.copy(os.path.join(PRESETS_DIR, "materials", "stone.toml"), tmp_path / "local.toml")
    scen = _scenario(tmp_path, "local.toml")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "local.toml").write_text("not a material preset")
    monkeypatch.chdir(elsewhere)
    node = next(n for n in load_scenario(scen).nodes if n.type == "material")
    assert node.params.preset == str(tmp_path / "local.toml")
    run = Run(load_scenario(scen))
    walls = run.grid.select(["wall"])
    shield = run.initial().shield[walls]
    # stone's shield, read beside the scenario (the wall points along a window share their cells with it)
    assert (shield == np.float32(0.95)).mean() > 0.9 and np.all((shield >= np.float32(0.95)) & (shield <= 1.0))


def test_the_hash_covers_shipped_presets_and_detail_models_by_content(tmp_path):
    pipe = load_scenario(preset_path("scenarios", "general_degradation"))
    base = pipeline_hash(pipe, 1)
    assert base == pipeline_hash(load_scenario(preset_path("scenarios", "general_degradation")), 1)
    # an OBJ detail model: editing its bytes changes the hash
    asset = tmp_path / "knob.obj"
    asset.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    building = tmp_path / "b.toml"
    building.write_text(open(SHED, encoding="utf-8").read() + '''
[[nodes]]
type = "insert"
input = "window"
asset = "knob.obj"
depth = 0.1
''')
    scen = tmp_path / "s.toml"
    scen.write_text(f'[scenario]\nname = "s"\nbuilding = "{building}"\n[[nodes]]\ntype = "subdivide_grid"\n')
    h1 = pipeline_hash(load_scenario(str(scen)), 1)
    asset.write_text("v 0 0 0\nv 2 0 0\nv 0 2 0\nf 1 2 3\n")
    assert pipeline_hash(load_scenario(str(scen)), 1) != h1


def test_a_building_file_is_hashed_by_content(tmp_path):
    obj = tmp_path / "box.obj"
    obj.write_text("v 0 0 0\nv 2 0 0\nv 2 2 0\nv 0 2 0\nv 0 0 2\nv 2 0 2\nv 2 2 2\nv 0 2 2\n"
                   "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n")
    scen = preset_path("scenarios", "roof_beams")
    cache = str(tmp_path / "cache")
    open_scenario(scen, cache_dir=cache, building=str(obj), cell_size=0.5).state(2)
    assert open_scenario(scen, cache_dir=cache, building=str(obj), cell_size=0.5).notice == ""
    digest = file_digest(str(obj))
    obj.write_text(obj.read_text() + "# a comment changes the bytes\n")
    assert file_digest(str(obj)) != digest
    assert "other parameters" in open_scenario(scen, cache_dir=cache, building=str(obj), cell_size=0.5).notice
