"""Every rate per area or per metre: each shipped scenario gives the same destroyed fraction and mean composite
per group at its last frame on grids of 0.05, 0.1 and 0.2 m cells (within 15 % of the 0.1 m figure)."""

import pytest

from core.presets import load_scenario, preset_path
from core.run import Run, frame_stats
from core.scenario import with_cell_size

SCENARIOS = ("general_degradation", "humidity_unprotected", "humidity_wall", "roof_no_beams", "roof_beams",
             "weathering_marks")
REL = 0.15
FLOOR = 0.15 * 0.05
"""Absolute tolerance of small figures: 15 % of 5 % (a group with 1 % destroyed may read 0.5 % or 1.5 %)."""

_CACHE: dict = {}


def _last(name: str, cell: float) -> dict:
    key = (name, cell)
    if key not in _CACHE:
        pipeline = with_cell_size(load_scenario(preset_path("scenarios", name)), cell)
        run = Run(pipeline)
        frames = int(dict(pipeline.settings).get("frames", 30))
        _CACHE[key] = frame_stats(run.grid, run.state(frames))
    return _CACHE[key]


@pytest.mark.parametrize("name, cell", [pytest.param(n, c, id=f"{n}-{c}") for n in SCENARIOS for c in (0.05, 0.2)])
def test_last_frame_figures_agree_across_cell_sizes(name, cell):
    ref, got = _last(name, 0.1), _last(name, cell)
    bad = []
    for group, g in ref["groups"].items():
        if g["points"] < 0.01 * ref["all"]["points"] or group not in got["groups"]:
            continue
        for key in ("destroyed", "composite"):
            a, b = g[key], got["groups"][group][key]
            if abs(b - a) > max(REL * a, FLOOR):
                bad.append(f"{group}.{key}: {b:.3f} at {cell} m vs {a:.3f} at 0.1 m")
    assert not bad, bad
