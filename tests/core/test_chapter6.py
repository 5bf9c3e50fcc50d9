"""Thesis chapter 6 as numbers, through the shipped scenario presets and the headless runner."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from core.presets import load_scenario, preset_path
from core.run import Run, frame_stats
from core.scenario import simulate
from core.state import LAYERS

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope="module")
def humidity():
    return {name: simulate(preset_path("scenarios", name)) for name in ("humidity_unprotected", "humidity_wall")}


@pytest.fixture(scope="module")
def roofs():
    return {name: simulate(preset_path("scenarios", name)) for name in ("roof_no_beams", "roof_beams")}


def _first_frame(stats, group, key, threshold):
    for f in stats["frames"]:
        if f["groups"][group][key] >= threshold:
            return f["frame"]
    return None


def test_stats_document_has_the_contract_shape(humidity):
    st = humidity["humidity_unprotected"]
    assert set(st) == {"scenario", "seed", "cell_size", "points", "frames"}
    assert st["scenario"] == "humidity_unprotected" and st["cell_size"] == pytest.approx(0.1)
    assert [f["frame"] for f in st["frames"]] == list(range(1, 41))
    for f in st["frames"]:
        assert set(f) == {"frame", "groups", "all"}
        assert f["all"]["points"] == st["points"]
        assert sum(g["points"] for g in f["groups"].values()) == st["points"]
        for g in (*f["groups"].values(), f["all"]):
            # design §6: the contract's keys, and every newer layer beside them
            assert set(g) == {"points", "destroyed", "composite", "rain", "shield", "support", *LAYERS}
            assert 0.0 <= g["destroyed"] <= 1.0 and 0.0 <= g["composite"] <= 1.0
            assert g["rain"] >= 0.0 and 0.0 <= g["shield"] <= 1.0 and g["runoff"] >= 0.0
            assert 0.0 <= g["stain"] <= 1.0 and 0.0 <= g["growth"] <= 1.0


def test_unprotected_roof_collapses_at_least_twice_as_fast_as_the_walled_one(humidity):
    """6.3: the unprotected roof reaches 20 % destroyed in at most half the frames the walled one needs."""
    fast = _first_frame(humidity["humidity_unprotected"], "tile", "destroyed", 0.2)
    slow = _first_frame(humidity["humidity_wall"], "tile", "destroyed", 0.2)
    assert fast is not None, "the unprotected roof should collapse within the run"
    assert slow is None or fast <= slow / 2, (fast, slow)
    # the wall keeps the rain off: the walled roof is drier at every frame
    for a, b in zip(humidity["humidity_unprotected"]["frames"], humidity["humidity_wall"]["frames"]):
        assert b["groups"]["tile"]["rain"] < a["groups"]["tile"]["rain"]


def test_beams_slow_the_growth_of_a_roof_hole(roofs):
    """6.4: with beams the roof's destroyed fraction at the last frame is at most 60 % of the one without."""
    bare = roofs["roof_no_beams"]["frames"][-1]["groups"]["tile"]["destroyed"]
    held = roofs["roof_beams"]["frames"][-1]["groups"]["tile"]["destroyed"]
    assert bare > 0.3, "without beams the hole should keep spreading"
    assert held <= 0.6 * bare, (held, bare)
    # and the hole grows without limit when nothing holds it: destroyed never decreases
    d = [f["groups"]["tile"]["destroyed"] for f in roofs["roof_no_beams"]["frames"]]
    assert all(b >= a for a, b in zip(d, d[1:])) and d[-1] > 3 * d[0]


def test_collapse_takes_the_roof_but_not_the_walls(roofs):
    """Collapse under gravity: in roof_no_beams at frame 40 the roof has fallen in (6.4) while the walls lose
    at most a third of the 27.9 % they lost when holes pulled their neighbours up the walls."""
    last = roofs["roof_no_beams"]["frames"][-1]["groups"]
    assert last["tile"]["destroyed"] > 0.6
    assert last["wall"]["destroyed"] <= 0.279 / 3
    assert last["ground"]["destroyed"] == 0.0  # the ground holds
    held = roofs["roof_beams"]["frames"][-1]["groups"]
    assert held["wall"]["destroyed"] <= 0.279 / 3


def test_damage_spreads_from_weak_points_to_their_neighbours():
    """6.2: the destroyed area starts at the weak points and grows outward from them."""
    pipeline = load_scenario(preset_path("scenarios", "general_degradation"))
    run = Run(pipeline)
    grid = run.grid
    s0 = run.state(0)
    weak = s0.composite >= 1.0
    assert weak.any() and weak.mean() < 0.1
    s20 = run.state(20)
    grown = (s20.composite >= 1.0) & ~weak
    assert grown.sum() > weak.sum()  # the damaged area grew
    # points destroyed since frame 0 lie close to the weak points: nearer on average than the others
    wp = grid.points[weak]

    def nearest(p):
        d = np.full(len(p), np.inf)
        for i in range(0, len(wp), 256):
            chunk = wp[i:i + 256]
            d = np.minimum(d, np.linalg.norm(p[:, None, :] - chunk[None, :, :], axis=2).min(axis=1))
        return d

    alive = s20.composite < 1.0
    assert np.median(nearest(grid.points[grown])) < 0.5 * np.median(nearest(grid.points[alive]))


def test_same_seed_twice_gives_identical_stats_and_another_seed_differs():
    path = preset_path("scenarios", "roof_no_beams")
    a = simulate(path, frames=8, seed=3)
    b = simulate(path, frames=8, seed=3)
    c = simulate(path, frames=8, seed=4)
    assert a == b
    assert a["frames"][-1] != c["frames"][-1]


def test_thirty_frames_equal_twenty_then_resume_from_the_cache(tmp_path):
    path = preset_path("scenarios", "humidity_unprotected")
    straight = simulate(path, frames=30, seed=2)
    cache = str(tmp_path / "cache")
    simulate(path, frames=20, seed=2, cache_dir=cache)
    resumed = simulate(path, frames=30, seed=2, cache_dir=cache)
    assert resumed == straight
    # a fresh Run over the same cache serves frame 30 bit-identically, by loading it
    run = Run(load_scenario(path), seed=2, cache_dir=cache)
    st = run.state(30)
    again = Run(load_scenario(path), seed=2).state(30)
    for layer in ("rain", "shield", "support", "composite"):
        np.testing.assert_array_equal(getattr(st, layer), getattr(again, layer))
    assert frame_stats(run.grid, st) == {k: straight["frames"][29][k] for k in ("groups", "all")}


def test_jumping_to_a_frame_equals_stepping_to_it():
    pipeline = load_scenario(preset_path("scenarios", "roof_beams"))
    stepped = Run(pipeline, seed=5)
    for f in range(1, 13):
        s = stepped.state(f)
    jumped = Run(pipeline, seed=5).state(12)
    for layer in ("rain", "shield", "support", "composite"):
        np.testing.assert_array_equal(getattr(s, layer), getattr(jumped, layer))


def test_cli_simulate_writes_stats_and_progress(tmp_path):
    stats = tmp_path / "stats.json"
    out = subprocess.run([sys.executable, "-m", "core", "simulate", preset_path("scenarios", "roof_beams"),
                          "--frames", "3", "--seed", "1", "--stats", str(stats), "--cache", str(tmp_path / "c")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = [line for line in out.stdout.splitlines() if line.startswith("frame ")]
    assert len(lines) == 3 and lines[0].startswith("frame 1/3")
    doc = json.loads(stats.read_text())
    assert doc["scenario"] == "roof_beams" and doc["seed"] == 1 and len(doc["frames"]) == 3
    assert doc == simulate(preset_path("scenarios", "roof_beams"), frames=3, seed=1)


def test_cli_simulate_bad_input_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nname = "x"\nframes = 0\n[[nodes]]\ntype = "rain_cast"\namount = -1\n')
    out = subprocess.run([sys.executable, "-m", "core", "simulate", str(bad)], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2
    assert "scenario.frames" in out.stderr and "amount" in out.stderr and str(bad) in out.stderr
    assert "Traceback" not in out.stderr


def test_a_changed_parameter_outdates_the_cache_and_the_run_starts_anew(tmp_path):
    path = preset_path("scenarios", "roof_beams")
    cache = str(tmp_path / "cache")
    simulate(path, frames=4, seed=1, cache_dir=cache)
    lines = []
    other = simulate(path, frames=4, seed=2, cache_dir=cache, progress=lines.append)
    assert any("other parameters" in line and "kept in" in line for line in lines)
    assert other == simulate(path, frames=4, seed=2)  # nothing of the seed-1 frames was served
    assert Run(load_scenario(path), seed=2, cache_dir=cache).cache.frames() == [0, 1, 2, 3, 4]


def test_general_degradation_shows_all_three_aging_techniques():
    """6.2: deepening removes roof tiles, peeling shows the inner layers of the walls, no_insert drops a
    window, and what fell leaves debris."""
    from core.aging import age_model

    pipeline = load_scenario(preset_path("scenarios", "general_degradation"))
    run = Run(pipeline)
    nodes = pipeline.stage("aging")
    assert {n.type for n in nodes} >= {"deepening", "peeling", "no_insert", "debris"}
    fresh = age_model(run.model, run.grid, run.state(0), nodes, frame=0, seed=run.seed)
    aged = age_model(run.model, run.grid, run.state(60), nodes, frame=60, seed=run.seed)
    ins = run.model.inserts
    tiles = ins.asset == ins.names.index("tile")
    windows = ins.asset == ins.names.index("window")
    assert aged.kept[tiles].sum() < 0.8 * fresh.kept[tiles].sum()  # tiles fell through the roof holes
    assert aged.kept[windows].sum() < windows.sum()  # the weak west window dropped out
    layers = aged.mesh.attrs["layer"]
    # bricks show through the plaster on more and more of the walls (a weak spot shows them from frame 0)
    assert (layers >= 1).sum() > 2 * max((fresh.mesh.attrs["layer"] >= 1).sum(), 1)
    assert aged.debris.n_faces > 0 and fresh.debris.n_faces <= aged.debris.n_faces
