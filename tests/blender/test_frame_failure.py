"""A frame that fails in the frame handler is shown as failed, never as the last good frame: the aged building
shows nothing, the grid object NaN layers in the failed colour, the Cache panel the frame and the cause.
Failures are injected by patching the installed extension's own core functions."""

from __future__ import annotations

import types

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


class _Labels:
    """A layout that records the text of its labels (the Cache panel's drawing)."""

    def __init__(self, log):
        object.__setattr__(self, "log", log)

    def __setattr__(self, name, value):
        pass

    def _child(self, *args, **kwargs):
        return _Labels(self.log)

    row = column = box = split = _child

    def label(self, text="", **kwargs):
        self.log.append(text)

    def prop(self, *args, **kwargs):
        pass

    def progress(self, *args, **kwargs):
        pass

    def operator(self, *args, **kwargs):
        return types.SimpleNamespace()


def _cache_panel(blender, obj) -> list[str]:
    bake = blender.mod("procage_addon.timeline.bake")
    log: list[str] = []
    bake.draw_cache(_Labels(log), bpy.context, obj)
    return log


def _shown_faces(obj) -> int:
    return len(obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.polygons)


def _raise(*args, **kwargs):
    raise RuntimeError("injected aging failure")


def test_a_failing_aging_frame_shows_nothing_and_says_which_frame_and_why(blender, building_with_grid,
                                                                          monkeypatch, capsys):
    obj = building_with_grid(frames=4)
    name = obj.name
    handlers = blender.mod("procage_addon.timeline.handlers")
    runtime = blender.mod("procage_addon.timeline.runtime")
    bridge = blender.mod("procage_addon.bridge")
    scene = bpy.context.scene
    scene.frame_set(2)
    good = _shown_faces(obj)
    assert good > 0 and handlers.last_failure(name) is None

    monkeypatch.setattr(blender.mod("core.aging"), "age_model", _raise)
    scene.frame_set(4)
    obj = bpy.data.objects[name]
    failure = handlers.last_failure(name)
    assert failure is not None and failure.frame == 4 and not failure.user_error
    assert "injected aging failure" in str(failure) and "frame 4" in str(failure)
    assert "frame 4 failed" in capsys.readouterr().err
    assert obj[handlers.FAILED_PROP] == 4
    # the building shows nothing (not frame 2 presented as frame 4); the grid says "no value"
    assert _shown_faces(obj) == 0
    grid = runtime.grid_object(obj)
    for layer in ("rain", "shield", "support", "composite"):
        assert np.isnan(bridge.read_point_float(grid.data, layer)).all(), layer
    col = np.empty(len(grid.data.vertices) * 4, np.float32)
    grid.data.attributes[bridge.COLOR_ATTR].data.foreach_get("color", col)
    np.testing.assert_allclose(col.reshape(-1, 4)[:, :3], np.array(handlers.FAILED_COLOR[:3])[None].repeat(
        len(grid.data.vertices), 0))
    panel = _cache_panel(blender, obj)
    assert "Frame 4 failed (not shown)" in panel
    assert any("RuntimeError: injected aging failure" in line for line in panel), panel

    # the same frame firing again reports once; a good frame shows again and clears the failure
    scene.frame_set(4)
    assert capsys.readouterr().err.count("frame 4 failed") <= 1
    monkeypatch.undo()
    scene.frame_set(3)
    obj = bpy.data.objects[name]
    assert handlers.last_failure(name) is None and handlers.FAILED_PROP not in obj
    assert _shown_faces(obj) > 0
    assert not np.isnan(bridge.read_point_float(grid.data, "composite")).any()
    assert not any("failed" in line for line in _cache_panel(blender, obj))


def test_a_failing_simulation_step_names_the_frame_that_failed_on_a_jump(blender, building_with_grid,
                                                                          monkeypatch):
    obj = building_with_grid(frames=3)
    name = obj.name
    handlers = blender.mod("procage_addon.timeline.handlers")
    errors = blender.mod("core.errors")
    simulator = blender.mod("core.simulation.simulator").Simulator
    real = simulator.step

    def step(self, state, frame):
        if frame >= 6:
            raise errors.GeometryError("the roof is gone")
        return real(self, state, frame)

    monkeypatch.setattr(simulator, "step", step)
    scene = bpy.context.scene
    scene.frame_set(9)  # frames 4 and 5 simulate, frame 6 fails
    failure = handlers.last_failure(name)
    assert failure is not None and failure.frame == 6 and failure.user_error
    assert "the roof is gone" in str(failure)
    assert _shown_faces(bpy.data.objects[name]) == 0
    runtime = blender.mod("procage_addon.timeline.runtime")
    assert runtime.cache_status(bpy.data.objects[name])["frames"] == [1, 2, 3, 4, 5]
    assert "Frame 6 failed (not shown)" in _cache_panel(blender, bpy.data.objects[name])


def test_a_failing_frame_in_the_bake_is_named(blender, building_with_grid, monkeypatch):
    obj = building_with_grid(frames=0)
    simulator = blender.mod("core.simulation.simulator").Simulator
    real = simulator.step
    monkeypatch.setattr(simulator, "step", lambda self, state, frame: (
        (_ for _ in ()).throw(ValueError("bad number")) if frame == 3 else real(self, state, frame)))
    bake = blender.mod("procage_addon.timeline.bake")
    errors = blender.mod("core.errors")
    with pytest.raises(errors.FrameError) as info:
        bake.bake_frames(obj, 1, 5, say=None)
    assert info.value.frame == 3 and "ValueError: bad number" in str(info.value)
    with pytest.raises(RuntimeError, match="frame 3 failed"):  # the operator reports ERROR, a script gets it
        bpy.ops.procage.bake(frame_start=1, frame_end=5)
