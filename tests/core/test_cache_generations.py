"""A parameter change keeps the old frames as a generation beside the new ones, and changing back brings them
back: no simulated frame is lost to a parameter change, and none is served for other parameters."""

import os

import numpy as np

from core.cache import GENERATIONS, KEEP_GENERATIONS, FrameCache
from core.presets import load_scenario, preset_path
from core.run import Run

PATH = preset_path("scenarios", "roof_beams")


def test_changing_back_restores_the_earlier_frames(tmp_path):
    cache = str(tmp_path / "cache")
    first = Run(load_scenario(PATH), seed=1, cache_dir=cache)
    s1 = first.state(3)
    other = Run(load_scenario(PATH), seed=2, cache_dir=cache)
    assert "kept in" in other.notice and other.cache.frames() == []
    s2 = other.state(2)
    back = Run(load_scenario(PATH), seed=1, cache_dir=cache)
    assert "came back" in back.notice and back.cache.frames() == [0, 1, 2, 3]
    np.testing.assert_array_equal(back.cache.read(3).composite, s1.composite)  # the same bits, not recomputed
    again = Run(load_scenario(PATH), seed=2, cache_dir=cache)
    assert again.cache.frames() == [0, 1, 2]
    np.testing.assert_array_equal(again.cache.read(2).rain, s2.rain)


def test_generations_are_bounded_and_freed_with_the_cache(tmp_path):
    folder = tmp_path / "c"
    for k in range(KEEP_GENERATIONS + 3):
        c = FrameCache(folder, f"hash{k}", 4)
        if c.outdated:
            c.switch_generation()
        c.write(0, _state(k))
    kept = os.listdir(folder / GENERATIONS)
    assert len(kept) == KEEP_GENERATIONS
    c.free()
    assert not (folder / GENERATIONS).exists()


def _state(k):
    from core.state import LAYERS, State

    return State(*(np.full(4, k, np.float32) for _ in range(len(LAYERS))))
