"""Bake and free in real Blender (background mode: the bake runs synchronously and prints progress)."""

from __future__ import annotations

import os


def test_bake_in_background_is_synchronous_and_prints_progress(blender, building_with_grid, capfd):
    import bpy

    name = building_with_grid().name
    runtime = blender.mod("procage_addon.timeline.runtime")
    # INVOKE_DEFAULT calls execute() directly in background mode: the frames are done on return
    assert bpy.ops.procage.bake("INVOKE_DEFAULT", frame_start=1, frame_end=4) == {"FINISHED"}
    obj = bpy.data.objects[name]
    assert runtime.cache_status(obj)["frames"] == [1, 2, 3, 4]
    out = capfd.readouterr().out
    for f in range(1, 5):
        assert f"frame {f}/4" in out
    files = os.listdir(runtime.cache_status(obj)["folder"])
    assert len(files) >= 5  # frames 0..4 plus the manifest


def test_bake_to_current_frame_and_scene_range(blender, building_with_grid):
    import bpy

    obj = building_with_grid()
    runtime = blender.mod("procage_addon.timeline.runtime")
    scene = bpy.context.scene
    scene.frame_current = 3  # no frame change handler: nothing simulated yet beyond what the grid needed
    assert bpy.ops.procage.bake(to_current=True) == {"FINISHED"}
    assert runtime.cache_status(obj)["frames"][-1] == 3
    scene.frame_start, scene.frame_end = 1, 5
    assert bpy.ops.procage.bake() == {"FINISHED"}
    assert runtime.cache_status(obj)["frames"] == [1, 2, 3, 4, 5]


def test_free_from_current_frame_and_free_all(blender, building_with_grid):
    import bpy

    obj = building_with_grid(frames=6)
    runtime = blender.mod("procage_addon.timeline.runtime")
    bpy.context.scene.frame_current = 4
    assert bpy.ops.procage.free_cache(from_current=True) == {"FINISHED"}
    assert runtime.cache_status(obj)["frames"] == [1, 2, 3]
    assert bpy.ops.procage.free_cache() == {"FINISHED"}
    st = runtime.cache_status(obj)
    assert st["frames"] == [] and st["text"] == "not cached"


def test_bake_without_grid_object_is_a_clear_error(blender):
    import bpy

    assert bpy.ops.procage.add_building(preset="mudbrick_house") == {"FINISHED"}
    try:
        bpy.ops.procage.bake(frame_start=1, frame_end=2)
    except RuntimeError as exc:
        assert "Subdivide Grid" in str(exc)
    else:
        raise AssertionError("bake of a building without grid node should fail")


class _Recorder:
    """A stand-in for ``UILayout`` that records what a draw function asks for."""

    def __init__(self, log):
        self.log = log

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.log.append((name, args, kwargs))
            return _Recorder(self.log)

        return call

    def __setattr__(self, name, value):
        if name == "log":
            object.__setattr__(self, name, value)
        else:
            self.log.append(("set", name, value))


def test_cache_panel_and_tool_hooks_draw(blender, building_with_grid):
    import bpy

    obj = building_with_grid(frames=2)
    bake = blender.mod("procage_addon.timeline.bake")
    ops_sim = blender.mod("procage_addon.ops.sim")
    log: list = []
    bake.draw_cache(_Recorder(log), bpy.context, obj)
    labels = [kw.get("text", a[0] if a else "") for op, a, kw in log if op == "label"]
    assert "frames 1–2 cached" in labels
    ops = [a[0] for op, a, kw in log if op == "operator"]
    assert ops.count("procage.bake") == 2 and ops.count("procage.free_cache") == 2
    assert ("set", "to_current", True) in log and ("set", "from_current", True) in log
    for hook in (ops_sim.draw_grid, ops_sim.draw_semantics, ops_sim.draw_simulation, ops_sim.draw_aging):
        log.clear()
        hook(_Recorder(log), bpy.context, obj)
        for op, a, _kw in log:
            if op == "operator":
                assert hasattr(bpy.ops.procage, a[0].split(".")[1]), a[0]
    # an outdated cache says so
    props = blender.mod("procage_addon.ui.props")
    item = next(i for i in obj.procage.nodes if i.type == "corrode")
    props.node_params(item).rate = props.node_params(item).rate * 2
    log.clear()
    bake.draw_cache(_Recorder(log), bpy.context, obj)
    assert any("outdated" in str(kw.get("text", "")) for op, a, kw in log if op == "label")


class _ModalBake:
    """The bake operator's modal methods on a plain object (modal operators need a window, which the
    background bpy module has not): ticks simulate frames, ESC stops and keeps what was done."""

    def __init__(self, op_cls, name, first, last):
        self.reports = []
        self._timer = None
        self._name, self._first, self._last = name, first, last
        self._frames = list(range(first, last + 1))
        for meth in ("modal", "_stop", "_finish"):
            setattr(self, meth, getattr(op_cls, meth).__get__(self))

    def report(self, kind, text):
        self.reports.append((set(kind), text))


class _Event:
    def __init__(self, type_, value="NOTHING"):
        self.type, self.value = type_, value


def test_modal_bake_ticks_and_esc_keeps_the_frames_done(blender, building_with_grid, monkeypatch):
    import bpy

    name = building_with_grid().name
    bake = blender.mod("procage_addon.timeline.bake")
    runtime = blender.mod("procage_addon.timeline.runtime")
    monkeypatch.setattr(bake, "SLICE_SECONDS", 0.0)  # one frame per tick
    op = _ModalBake(bake.PROCAGE_OT_bake, name, 1, 10)
    ctx = bpy.context
    assert op.modal(ctx, _Event("MOUSEMOVE")) == {"PASS_THROUGH"}
    for _ in range(3):
        assert op.modal(ctx, _Event("TIMER")) == {"RUNNING_MODAL"}
    assert bake.progress_of(name) == (1, 3, 10)
    assert op.modal(ctx, _Event("ESC", "PRESS")) == {"CANCELLED"}
    assert any("cancelled" in text and "3" in text for _, text in op.reports)
    assert runtime.cache_status(bpy.data.objects[name])["frames"] == [1, 2, 3]
    assert bake.progress_of(name) is None
    # a full run finishes by itself
    op = _ModalBake(bake.PROCAGE_OT_bake, name, 1, 4)
    results = [op.modal(ctx, _Event("TIMER")) for _ in range(4)]
    assert results[-1] == {"FINISHED"} and results[:-1] == [{"RUNNING_MODAL"}] * 3
    assert runtime.cache_status(bpy.data.objects[name])["frames"] == [1, 2, 3, 4]
