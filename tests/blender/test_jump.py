"""A jump far ahead of the cache: headless it is simulated inside the handler with a printed line per frame; in
the UI it is handed to the modal bake (progress bar, ESC) and the frame shows as pending, never as the last
frame shown. The UI path is driven here by making the handler believe it runs interactively."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")


def _shown_faces(obj) -> int:
    return len(obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.polygons)


def test_a_far_jump_headless_prints_every_simulated_frame(blender, building_with_grid, grid_layers, capsys):
    obj = building_with_grid(frames=20, cell_size=0.3)
    name = obj.name
    runtime = blender.mod("procage_addon.timeline.runtime")
    capsys.readouterr()
    bpy.context.scene.frame_set(60)
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith(f"ProcAge {name}: simulated frame")]
    assert len(lines) == 40 and "frame 21/60" in lines[0] and "frame 60/60" in lines[-1], out[-2000:]
    obj = bpy.data.objects[name]
    assert runtime.cache_status(obj)["frames"] == list(range(1, 61))
    run = runtime.peek(name).run
    np.testing.assert_array_equal(grid_layers(obj)["composite"], run.state(60).composite)


def test_a_far_jump_in_the_ui_is_baked_by_the_modal_bake_and_shows_pending_until_then(
        blender, building_with_grid, grid_layers, monkeypatch):
    obj = building_with_grid(frames=20, cell_size=0.3)
    name = obj.name
    handlers = blender.mod("procage_addon.timeline.handlers")
    runtime = blender.mod("procage_addon.timeline.runtime")
    bake = blender.mod("procage_addon.timeline.bake")
    bridge = blender.mod("procage_addon.bridge")
    scene = bpy.context.scene
    scene.frame_set(20)
    assert _shown_faces(bpy.data.objects[name]) > 0
    jumps = []
    monkeypatch.setattr(handlers, "interactive", lambda: True)
    monkeypatch.setattr(handlers, "_JUMP", [lambda sc, ob, first, last: jumps.append((ob.name, first, last))])
    scene.frame_set(22)  # two frames ahead: simulated in the handler
    assert jumps == [] and runtime.cache_status(bpy.data.objects[name])["frames"][-1] == 22
    scene.frame_set(60)
    obj = bpy.data.objects[name]
    assert jumps == [(name, 23, 60)]
    assert runtime.cache_status(obj)["frames"][-1] == 22  # nothing simulated inside the handler
    assert handlers.pending(name) == (23, 60)
    assert bake.pending_line(obj) == "Simulating frames 23–60 (ESC stops)"
    assert _shown_faces(obj) == 0  # frame 22 is not presented as frame 60
    grid = runtime.grid_object(obj)
    assert np.isnan(bridge.read_point_float(grid.data, "composite")).all()
    # the bake (here its synchronous execute) caches the gap and then shows the frame
    assert bpy.ops.procage.bake(frame_start=23, frame_end=60) == {"FINISHED"}
    obj = bpy.data.objects[name]
    assert handlers.pending(name) is None and bake.pending_line(obj) == ""
    assert _shown_faces(obj) > 0
    run = runtime.peek(name).run
    np.testing.assert_array_equal(grid_layers(obj)["composite"], run.state(60).composite)


def test_a_stopped_bake_leaves_the_frame_unsimulated_and_says_so(blender, building_with_grid):
    obj = building_with_grid(frames=5, cell_size=0.3)
    name = obj.name
    handlers = blender.mod("procage_addon.timeline.handlers")
    runtime = blender.mod("procage_addon.timeline.runtime")
    bake = blender.mod("procage_addon.timeline.bake")
    scene = bpy.context.scene
    scene.frame_set(5)
    scene.frame_current = 30  # no handler: as when ESC stopped the bake toward frame 30
    assert handlers.show_frame(scene, obj, force=True, simulate=False) is False
    assert runtime.cache_status(obj)["frames"][-1] == 5
    handlers.show_stopped(obj, 30, 5)
    assert _shown_faces(bpy.data.objects[name]) == 0
    assert "frame 30 not simulated: the bake stopped after frame 5" in bake.failure_lines(obj)


def test_the_far_jump_bake_is_scheduled_once_and_needs_a_window(blender, building_with_grid, monkeypatch):
    obj = building_with_grid(frames=2, cell_size=0.3)
    handlers = blender.mod("procage_addon.timeline.handlers")
    bake = blender.mod("procage_addon.timeline.bake")
    timers = []
    monkeypatch.setattr(bpy.app.timers, "register", lambda fn, first_interval=0.0: timers.append(fn))
    handlers._PENDING[obj.name] = (3, 40)
    bake.bake_jump(bpy.context.scene, obj, 3, 40)
    bake.bake_jump(bpy.context.scene, obj, 3, 41)  # the handler fires again: no second bake
    assert len(timers) == 1
    timers[0]()  # background mode has no window: the pending state ends, nothing is baked
    assert handlers.pending(obj.name) is None and bake.progress_of(obj.name) is None


class _WindowManager:
    """The window manager calls of the modal bake, recorded (the background bpy module has no window)."""

    def __init__(self):
        self.progress: list = []

    def progress_begin(self, lo, hi):
        self.progress.append(("begin", lo, hi))

    def progress_update(self, value):
        self.progress.append(("update", value))

    def progress_end(self):
        self.progress.append(("end",))


class _Event:
    def __init__(self, type_, value="NOTHING"):
        self.type, self.value = type_, value


def test_a_far_jump_in_the_ui_shows_its_progress_and_esc_stops_it_keeping_the_frames_done(
        blender, building_with_grid, monkeypatch):
    """The whole UI path of a far jump, the modal bake driven tick by tick as its timer would (the background bpy
    module cannot run a modal operator): the handler hands the gap to the bake, every tick advances the progress
    bar and the Cache panel's line, ESC stops it with the frames done cached, and the frame asked for is shown as
    not simulated, never as the last frame shown."""
    import types

    obj = building_with_grid(frames=5, cell_size=0.3)
    name = obj.name
    handlers = blender.mod("procage_addon.timeline.handlers")
    runtime = blender.mod("procage_addon.timeline.runtime")
    bake = blender.mod("procage_addon.timeline.bake")
    scene = bpy.context.scene
    scene.frame_set(5)
    timers = []
    monkeypatch.setattr(handlers, "interactive", lambda: True)
    monkeypatch.setattr(bpy.app.timers, "register", lambda fn, first_interval=0.0: timers.append(fn))
    monkeypatch.setattr(bake, "SLICE_SECONDS", 0.0)  # one frame per tick
    scene.frame_set(30)
    assert len(timers) == 1 and handlers.pending(name) == (6, 30)  # the bake is on its way; nothing simulated yet
    assert runtime.cache_status(bpy.data.objects[name])["frames"][-1] == 5
    assert _shown_faces(bpy.data.objects[name]) == 0
    # what invoke() does, then the timer's ticks
    wm = _WindowManager()
    ctx = types.SimpleNamespace(scene=scene, window_manager=wm, screen=None)
    op = types.SimpleNamespace(reports=[], _timer=None, _name=name, _first=6, _last=30, _frames=list(range(6, 31)))
    op.report = lambda kind, text: op.reports.append((set(kind), text))
    for meth in ("modal", "_stop", "_finish"):
        setattr(op, meth, getattr(bake.PROCAGE_OT_bake, meth).__get__(op))
    bake._PROGRESS[name] = (6, 5, 30)
    assert op.modal(ctx, _Event("MOUSEMOVE")) == {"PASS_THROUGH"}  # the UI stays responsive
    for _ in range(3):
        assert op.modal(ctx, _Event("TIMER")) == {"RUNNING_MODAL"}
    assert [p for p in wm.progress if p[0] == "update"] == [("update", 1), ("update", 2), ("update", 3)]
    assert bake.progress_of(name) == (6, 8, 30)
    assert bake.pending_line(bpy.data.objects[name]) == "Simulating frames 6–30 (ESC stops)"
    assert op.modal(ctx, _Event("ESC", "PRESS")) == {"CANCELLED"}
    assert wm.progress[-1] == ("end",)
    obj = bpy.data.objects[name]
    assert runtime.cache_status(obj)["frames"] == list(range(1, 9))  # the frames done stay cached
    assert handlers.pending(name) is None and bake.progress_of(name) is None
    assert _shown_faces(obj) == 0  # frame 8 is not passed off as frame 30
    assert "frame 30 not simulated: the bake stopped after frame 8" in bake.failure_lines(obj)
    assert any("cancelled" in text and "8" in text for _, text in op.reports)
    scene.frame_set(8)
    assert _shown_faces(bpy.data.objects[name]) > 0
