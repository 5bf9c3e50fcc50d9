"""Bake and free the frame cache: ``procage.bake`` and ``procage.free_cache``, and the Cache panel.

In the UI the bake is a modal timer operator: each timer tick simulates frames for a short time
slice, the window manager's progress bar and the Cache panel show how far it got, and ESC (or
right-click) cancels, keeping every frame done so far (each frame is written to the cache the
moment it is computed). In background mode (``blender -b``, the ``bpy`` module) ``INVOKE_DEFAULT``
calls ``execute()`` directly, timers never fire and progress bars draw nothing: ``execute()`` bakes
synchronously and prints one progress line per frame.

A stack without an enabled simulation node bakes frames that never change: the bake says so (a
WARNING report, printed in background mode) and so does the Cache panel (:func:`simulation_warning`).
"""

from __future__ import annotations

import textwrap
import time

import bpy

from ...core.errors import FrameError, ProcAgeError
from ..ui import hooks, poll
from . import handlers, runtime

TICK_SECONDS = 0.05  # modal timer interval
SLICE_SECONDS = 0.2  # simulate at most about this long per tick, so the UI stays responsive

_PROGRESS: dict[str, tuple[int, int, int]] = {}  # object name → (first, done up to, last)
_STARTING: set[str] = set()  # objects whose far-jump bake is scheduled but not started yet


def progress_of(name: str) -> tuple[int, int, int] | None:
    """(first frame, frame reached, last frame) of a bake running for object ``name``, or None."""
    return _PROGRESS.get(name)


def _target(op, context):
    obj = bpy.data.objects.get(op.object_name) if op.object_name else context.active_object
    return runtime.source_of(obj)


def _building(op, context, hint: str = ""):
    """The building ``op`` acts on (its ``object_name``, else the active object's); raises ProcAgeError when
    that is no building with a grid node (``hint`` ends the message)."""
    obj = _target(op, context)
    if obj is None or not runtime.is_source(obj):
        raise ProcAgeError(f"select a ProcAge building with a grid node{hint}")
    return obj


class _CacheOperator:
    """What the cache operators share: their options and the poll (the active object is, or belongs to, a
    building with a grid node)."""

    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return runtime.source_of(context.active_object) is not None or poll.refuse(
            cls, "Select a ProcAge building with a grid node (or its grid object)")


NO_SIMULATION = "no simulation step in the pipeline: nothing will change"


def simulation_warning(obj) -> str:
    """``"<object>: no simulation step in the pipeline: nothing will change"`` when the stack of ``obj`` has no
    enabled simulation node (every frame would equal frame 0), else "" (also for a stack that cannot be read:
    its own error is shown elsewhere)."""
    try:
        pipeline = runtime.pipeline_of(obj)
    except ProcAgeError:
        return ""
    return "" if pipeline.stage("simulation") else f"{obj.name}: {NO_SIMULATION}"


def frame_range_owner(obj, scene):
    """What holds the frame range of ``obj``: its own settings when they have ``frame_start`` and ``frame_end``,
    else the scene."""
    st = getattr(obj, "procage", None)
    if st is not None and hasattr(st, "frame_start") and hasattr(st, "frame_end"):
        return st
    return scene


def frame_range(obj, scene) -> tuple[int, int]:
    """(first, last) simulation frames of the frame range of ``obj`` (see :func:`frame_range_owner`), with the
    object's frame offset applied."""
    owner = frame_range_owner(obj, scene)
    return handlers.sim_frame(obj, owner.frame_start), handlers.sim_frame(obj, owner.frame_end)


def bake_range(op, context, obj) -> tuple[int, int]:
    """Simulation frames (first, last) to bake: the operator's, else the object's (or scene's) frame range;
    ``to_current`` ends at the current frame."""
    scene = context.scene
    own_first, own_last = frame_range(obj, scene)
    first = op.frame_start if op.frame_start >= 0 else own_first
    last = op.frame_end if op.frame_end >= 0 else own_last
    if op.to_current:
        last = handlers.sim_frame(obj, scene.frame_current)
    return max(first, 0), max(last, 0)


def bake_frames(obj, first: int, last: int, say=print, should_stop=None) -> int:
    """Bake frames ``first``..``last`` of building ``obj`` into its cache, synchronously.

    ``say(line)`` gets one progress line per frame; ``should_stop()`` returning True ends the bake
    early (frames done are kept). Returns the last frame baked. A frame that fails raises
    :class:`FrameError` naming it (the frames before it stay cached)."""
    orun = runtime.get(obj)
    run = orun.run
    done = first - 1
    t_all = time.perf_counter()
    for f in range(first, last + 1):
        if should_stop is not None and should_stop():
            break
        t0 = time.perf_counter()
        try:
            run.state(f)
        except Exception as exc:  # noqa: BLE001 - the frame is named, the frames before it stay cached
            _PROGRESS.pop(obj.name, None)
            if isinstance(exc, FrameError):
                raise
            raise FrameError(f, exc) from exc
        done = f
        _PROGRESS[obj.name] = (first, f, last)
        if say is not None:
            say(f"ProcAge bake {obj.name}: frame {f}/{last} ({(time.perf_counter() - t0) * 1000:.0f} ms)")
    _PROGRESS.pop(obj.name, None)
    if say is not None and done >= first:
        say(f"ProcAge bake {obj.name}: frames {first}–{done} cached in {orun.cache_dir} "
            f"({time.perf_counter() - t_all:.1f} s)")
    return done


def bake_jump(scene, obj, first: int, last: int) -> None:
    """The frame handler's far jump in the UI (handlers.set_jump_baker): the modal Bake of simulation frames
    ``first``..``last`` of ``obj``, started from a timer (the handler must not run operators), or — while one
    runs for ``obj`` — that bake extended to ``last``."""
    name = obj.name
    if progress_of(name) is not None or name in _STARTING:
        return  # the running bake reads handlers.pending() and extends itself

    def start():
        _STARTING.discard(name)
        wm = bpy.context.window_manager
        win = wm.windows[0] if wm is not None and wm.windows else None
        if bpy.data.objects.get(name) is None or win is None or progress_of(name) is not None:
            handlers.end_pending(name)
            return None
        area = next((a for a in win.screen.areas if a.type == "VIEW_3D"), None)
        try:
            with bpy.context.temp_override(window=win, screen=win.screen, area=area):
                got = bpy.ops.procage.bake("INVOKE_DEFAULT", object_name=name, frame_start=first, frame_end=last)
        except RuntimeError as exc:
            got = {"CANCELLED"}
            print(f"ProcAge {name}: could not bake frames {first}–{last}: {exc}")
        if "RUNNING_MODAL" not in got:
            handlers.end_pending(name)
        return None

    _STARTING.add(name)  # a bake is on its way: no second one
    bpy.app.timers.register(start, first_interval=0.0)


class PROCAGE_OT_bake(_CacheOperator, bpy.types.Operator):
    """Simulate and cache the frame range (ESC cancels and keeps the frames done)"""

    bl_idname = "procage.bake"
    bl_label = "Bake"

    object_name: bpy.props.StringProperty(name="Object", description="Building to bake (empty: the active one)",
                                          options={"SKIP_SAVE"})
    frame_start: bpy.props.IntProperty(name="Start", description="First frame (-1: the scene's start)",
                                       default=-1, min=-1, options={"SKIP_SAVE"})
    frame_end: bpy.props.IntProperty(name="End", description="Last frame (-1: the scene's end)", default=-1,
                                     min=-1, options={"SKIP_SAVE"})
    to_current: bpy.props.BoolProperty(name="To Current Frame", description="Bake up to the current frame",
                                       default=False, options={"SKIP_SAVE"})

    _timer = None
    _frames: list[int]
    _name: str

    def _prepare(self, context):
        obj = _building(self, context, " (run Subdivide Grid first)")
        if runtime.grid_object(obj) is None:
            raise ProcAgeError(f"{obj.name} has no grid object yet: run Subdivide Grid first")
        if obj.mode == "EDIT":
            raise ProcAgeError(f"{obj.name}: leave Edit Mode before baking")
        first, last = bake_range(self, context, obj)
        if last < first:
            raise ProcAgeError(f"nothing to bake: frame range {first}–{last} is empty")
        warning = simulation_warning(obj)
        if warning:
            self.report({"WARNING"}, warning)
        orun = runtime.get(obj)
        if orun.temporary:
            self.report({"WARNING"}, runtime.notice(obj))
        return obj, first, last

    def _finish(self, context, obj, simulate: bool = True) -> bool:
        shown = True
        try:
            shown = handlers.show_frame(context.scene, obj, force=True, simulate=simulate)
        except Exception as exc:  # noqa: BLE001 - shown as a failed frame, never as the last good one
            err = handlers.show_failure(context.scene, obj, exc)
            self.report({"ERROR"}, f"{obj.name}: {err}")
        for area in getattr(context.screen, "areas", ()) or ():
            area.tag_redraw()
        return shown

    def execute(self, context):
        try:
            obj, first, last = self._prepare(context)
            done = bake_frames(obj, first, last, say=lambda line: print(line, flush=True))
        except (ProcAgeError, FrameError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self._finish(context, obj)
        self.report({"INFO"}, f"{obj.name}: frames {first}–{done} cached")
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            obj, first, last = self._prepare(context)
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self._name = obj.name
        self._frames = list(range(first, last + 1))
        self._first, self._last = first, last
        _PROGRESS[obj.name] = (first, first - 1, last)
        wm = context.window_manager
        wm.progress_begin(0, len(self._frames))
        self._timer = wm.event_timer_add(TICK_SECONDS, window=context.window)
        wm.modal_handler_add(self)
        self.report({"INFO"}, f"baking {obj.name}: frames {first}–{last} (ESC to stop)")
        return {"RUNNING_MODAL"}

    def _stop(self, context, cancelled: bool):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        prog = _PROGRESS.pop(self._name, None)
        obj = bpy.data.objects.get(self._name)
        reached = prog[1] if prog else self._first - 1
        handlers.end_pending(self._name)
        # a stopped bake shows what it has: the frame is not simulated in the handler then
        shown = self._finish(context, obj, simulate=not cancelled) if obj is not None else True
        if cancelled:
            if not shown:
                handlers.show_stopped(obj, handlers.sim_frame(obj, context.scene.frame_current), reached)
            self.report({"WARNING"}, f"bake of {self._name} cancelled: frames up to {reached} kept")
            return {"CANCELLED"}
        self.report({"INFO"}, f"{self._name}: frames {self._first}–{reached} cached")
        return {"FINISHED"}

    def modal(self, context, event):
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            return self._stop(context, True)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        obj = bpy.data.objects.get(self._name)
        if obj is None:
            return self._stop(context, True)
        try:
            run = runtime.get(obj).run
            t0 = time.perf_counter()
            while self._frames:  # at least one frame per tick, then as many as fit in the slice
                f = self._frames.pop(0)
                try:
                    run.state(f)
                except Exception as exc:  # noqa: BLE001 - named with its frame
                    if isinstance(exc, FrameError):
                        raise
                    raise FrameError(f, exc) from exc
                _PROGRESS[self._name] = (self._first, f, self._last)
                if time.perf_counter() - t0 >= SLICE_SECONDS:
                    break
        except (ProcAgeError, FrameError) as exc:
            self.report({"ERROR"}, str(exc))
            return self._stop(context, True)
        want = handlers.pending(self._name)
        if want is not None and want[1] > self._last:  # the user jumped farther while baking
            self._frames += list(range(self._last + 1, want[1] + 1))
            self._last = want[1]
        context.window_manager.progress_update(self._last - self._first + 1 - len(self._frames))
        for area in context.screen.areas if context.screen else ():
            if area.type == "VIEW_3D":
                area.tag_redraw()
        if not self._frames:
            return self._stop(context, False)
        return {"RUNNING_MODAL"}

    def cancel(self, context):
        self._stop(context, True)


class PROCAGE_OT_free_cache(_CacheOperator, bpy.types.Operator):
    """Delete the cached frames (all, or from the current frame on)"""

    bl_idname = "procage.free_cache"
    bl_label = "Free Cache"

    object_name: bpy.props.StringProperty(name="Object", description="Building (empty: the active one)",
                                          options={"SKIP_SAVE"})
    from_current: bpy.props.BoolProperty(name="From Current Frame", default=False, options={"SKIP_SAVE"},
                                         description="Keep the frames before the current one")

    def execute(self, context):
        try:
            obj = _building(self, context)
            orun = runtime.get(obj)
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        if self.from_current:
            frame = max(handlers.sim_frame(obj, context.scene.frame_current), 1)
            orun.run.cache.invalidate_from(frame)
            what = f"frames from {frame} on"
        else:
            orun.run.cache.free()
            what = "every frame"
        runtime.forget(obj.name)  # the in-memory newest frame goes too
        self.report({"INFO"}, f"{obj.name}: freed {what}")
        return {"FINISHED"}


def failure_lines(obj, width: int = 48) -> list[str]:
    """What the Cache panel says about the frame the handler could not show for ``obj`` (or the last error it
    met): ``["Frame 23 failed (not shown)", <the cause, wrapped at width>…]``; [] when all is well."""
    failure = handlers.last_failure(obj.name)
    if failure is None:
        err = handlers.last_error(obj.name)
        return [err.splitlines()[0]] if err else []
    cause = failure.cause
    kind = "" if failure.user_error else f"{type(cause).__name__}: "
    text = " ".join(f"{kind}{cause}".split()) or type(cause).__name__
    lines = [f"Frame {failure.frame} failed (not shown)"]
    lines += [text[i:i + width] for i in range(0, min(len(text), width * 6), width)]
    return lines


def pending_line(obj) -> str:
    """What the Cache panel says while a far jump of ``obj`` is being baked, or ""."""
    got = handlers.pending(obj.name)
    return f"Simulating frames {got[0]}–{got[1]} (ESC stops)" if got else ""


def draw_failure(layout, obj) -> None:
    """An alert box with the failed frame and its cause (see :func:`failure_lines`), when there is one."""
    lines = failure_lines(obj)
    if not lines:
        return
    box = layout.box()
    box.alert = True
    for i, line in enumerate(lines):
        box.label(text=line, icon="ERROR" if i == 0 else "BLANK1")


def draw_cache(layout, context, obj) -> None:
    """The Cache panel: folder, status ("frames 1–37 cached" / "outdated"), bake and free buttons."""
    if obj is None:
        layout.label(text="Select a ProcAge building", icon="INFO")
        return
    col = layout.column()
    st = obj.procage
    if hasattr(st, "cache_dir"):
        col.prop(st, "cache_dir", text="Folder")
    status = runtime.cache_status(obj)
    icon = {"cached": "CHECKMARK", "outdated": "ERROR", "error": "CANCEL"}.get(status["state"], "INFO")
    col.label(text=status["text"], icon=icon)
    warning = simulation_warning(obj)
    if warning:
        box = col.box()
        box.alert = True
        box.label(text=NO_SIMULATION, icon="ERROR")
        box.label(text="add a step in the Simulation panel", icon="BLANK1")
    if status.get("folder"):
        col.label(text=status["folder"], icon="FILE_FOLDER")
    note = runtime.notice(obj)
    if note:
        box = col.box()
        for i, line in enumerate(textwrap.wrap(note, 34)):  # whole words: the sidebar holds some 34 characters
            box.label(text=line, icon="INFO" if i == 0 else "BLANK1")
    draw_failure(col, obj)
    if pending_line(obj):
        col.label(text=pending_line(obj), icon="TIME")
    prog = progress_of(obj.name)
    if prog is not None and hasattr(col, "progress"):
        first, reached, last = prog
        frac = (reached - first + 1) / max(last - first + 1, 1)
        col.progress(factor=frac, type="BAR", text=f"baking frame {reached}/{last}")
    row = col.row(align=True)
    row.operator("procage.bake", text="Bake", icon="RENDER_ANIMATION")
    op = row.operator("procage.bake", text="Bake to Current Frame")
    op.to_current = True
    row = col.row(align=True)
    row.operator("procage.free_cache", text="Free", icon="TRASH")
    op = row.operator("procage.free_cache", text="Free from Current Frame")
    op.from_current = True


CLASSES = (PROCAGE_OT_bake, PROCAGE_OT_free_cache)


def register():
    """Register the bake and free operators and the Cache panel's hook."""
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    hooks.provide("cache", draw_cache)
    handlers.set_jump_baker(bake_jump)


def unregister():
    """Unregister them."""
    handlers.set_jump_baker(None)
    hooks.withdraw("cache", draw_cache)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
