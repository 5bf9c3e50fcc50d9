"""The timeline: a persistent frame-change handler that shows each ProcAge object's state at the frame.

Rules it follows (docs/DEVELOPING.md, each one a bug shipped before):

- ``@persistent`` and exactly ``(scene, depsgraph)``; registered on ``frame_change_post`` after removing
  any handler with the same ``__name__`` (reloading the add-on never doubles it);
- idempotent: it fires again for the same frame, and then writes nothing;
- subframes (motion-blur renders) are skipped: the integer frame's data stays;
- objects in Edit Mode are skipped (their attribute data is empty there);
- objects are looked up by name on every call; no datablock, object or modifier is added or removed here:
  the :data:`runtime.HIDE_MODIFIER` modifier and its node group are made when the grid object is made and when a
  run is set up (runtime.ensure_hide_modifier); a building without them shows the plain aged mesh;
- a cached frame loads from disk; an uncached one is simulated from the last good frame (the gap after
  a jump ahead is simulated with progress) and saved — all through :class:`core.run.Run`, so the
  frame is the one ``python -m core simulate`` gives;
- a frame that fails (the simulation or the aging raising anything) is never shown as the last good
  one: the building shows nothing (every face of its aged shell hidden, or an empty mesh without the
  hide modifier), the grid object's layers are NaN and its colour the "failed" magenta, and the failure —
  :class:`core.errors.FrameError`, naming the frame and the cause — is printed, kept for the Cache panel
  (:func:`last_error`, :func:`last_failure`) and shown in the status bar. The next frame change tries again.

Per source object the handler writes the grid object's ``rain``, ``shield``, ``support`` and
``composite`` FLOAT point attributes, their ``wetness`` (``rain`` per reference cell: the same look at
any cell size) and its FLOAT_COLOR display attribute, and shows the aged frame on the building (with
``rain``, ``composite`` and ``wetness`` carried over, for the shipped material). The aged frame
comes as a shell (core.aging.shell): every face the pipeline can show, on a topology that stays the same
from frame to frame, with the faces a frame does not show flagged ``procage_hidden`` and removed by a
Geometry Nodes modifier. So scrubbing writes points and face flags only; the building's mesh is rebuilt
when the shell's topology changes (the first frame, a parameter change, more debris than it holds).
The aging work that does not depend on the frame is done once per run (the run's AgingPlan), and the
frames shown last are kept in memory for scrubbing back (``timeline/aged.py``); the writing into Blender is
``timeline/display.py``.
"""

from __future__ import annotations

import sys
import time

import bpy
from bpy.app.handlers import persistent

from ...core.cache import MANIFEST
from ...core.errors import FrameError
from ...core.state import LAYERS
from .. import bridge
from . import aged, display, runtime

_BUSY = [False]
JUMP_FRAMES = 3
"""In the UI, a frame change needing more simulated frames than this is baked by the modal Bake operator (progress
bar, ESC) rather than inside the handler (which cannot read events: it would freeze the window until done)."""
_JUMP: list = [None]  # fn(scene, obj, first, last) starting that bake (set by timeline/bake.py)
PENDING_COLOR = (0.5, 0.5, 0.5, 1.0)
"""Display colour of a grid object whose frame is being baked."""
_PENDING: dict[str, tuple[int, int]] = {}
_ERRORS: dict[str, str] = {}
_FAILURES: dict[str, FrameError] = {}
FAILED_COLOR = (1.0, 0.0, 1.0, 1.0)
"""Display colour of a grid object whose frame failed (Blender's own "missing" magenta)."""
FAILED_PROP = "procage_failed_frame"
"""Custom property of a building: the simulation frame that failed to show (absent when the frame shown is
good), for scripts and the batch."""
TIMINGS: dict[str, dict[str, float]] = {}
"""Per building: seconds spent by the last :func:`show_frame` in each part (state, grid write, aging, aged
mesh write, total)."""


# ---------------------------------------------------------------------------------------- settings access
def display_layer(obj) -> str:
    """The layer shown as colour (a name in LAYERS) for building ``obj``."""
    layer = str(runtime.setting(obj, "display_layer", "COMPOSITE")).lower()
    return layer if layer in LAYERS else "composite"


def is_live(obj) -> bool:
    """False when the user switched live simulation off: only cached frames are shown then."""
    return bool(runtime.setting(obj, "live", True))


def frame_offset(obj) -> int:
    """Blender frame of simulation frame 0 for ``obj`` (0 unless the settings say otherwise)."""
    return int(runtime.setting(obj, "frame_offset", 0))


def sim_frame(obj, scene_frame: int) -> int:
    """Simulation frame shown at Blender frame ``scene_frame`` (never below 0)."""
    return max(int(scene_frame) - frame_offset(obj), 0)


def last_error(name: str) -> str:
    """The last error the handler met for object ``name`` (shown in the Cache panel), or ""."""
    return _ERRORS.get(name, "")


def last_failure(name: str) -> FrameError | None:
    """The :class:`FrameError` of the frame the handler could not show for object ``name`` (None once a
    frame shows again): ``.frame``, ``.cause``, ``.user_error``."""
    return _FAILURES.get(name)


def _in_edit_mode(*objs) -> bool:
    return any(o is not None and o.mode == "EDIT" for o in objs)


class _Progress:
    """``progress(frame, seconds)`` for :meth:`Run.state`: started lazily at the first simulated frame (so a
    cached frame costs nothing), the window manager's progress bar in the UI, a printed line per frame in
    background mode when more than one frame is simulated."""

    def __init__(self, name: str, target: int) -> None:
        self.name, self.target = name, target
        self.first: int | None = None
        self.last: int | None = None
        self.wm = None

    def __call__(self, frame: int, seconds: float) -> None:
        self.last = frame
        if self.first is None:
            self.first = frame
            if not bpy.app.background:
                try:
                    self.wm = bpy.context.window_manager
                    self.wm.progress_begin(0, max(self.target - frame + 1, 1))
                except (AttributeError, RuntimeError):
                    self.wm = None
        if self.wm is not None:
            self.wm.progress_update(frame - self.first + 1)
        elif self.target > self.first:
            print(f"ProcAge {self.name}: simulated frame {frame}/{self.target} ({seconds * 1000:.0f} ms)",
                  flush=True)

    def done(self) -> None:
        if self.wm is not None:
            self.wm.progress_end()
            self.wm = None


def grid_drawn(grid_obj) -> bool:
    """Whether the grid object is drawn in the viewport (the layer view): only then are its colours made and
    written (the aged look hides it; a hidden grid's colours are written when it is shown: it is part of the
    frame's key)."""
    return not grid_obj.hide_viewport


def _key(frame: int, layer: str, *objs) -> tuple:
    out: list = [frame, layer, grid_drawn(objs[0]) if objs and objs[0] is not None else True]
    for o in objs:
        out += [o.data.as_pointer(), len(o.data.vertices)] if o is not None else [0, 0]
    return tuple(out)


def show_frame(scene, obj, scene_frame: int | None = None, force: bool = False, simulate: bool = True) -> bool:
    """Show building ``obj`` at ``scene_frame`` (default: the scene's current frame): the grid object's
    layers and the building's aged mesh.

    An uncached frame is simulated from the last good one (``simulate`` False: left as it is, False returned);
    in the UI a jump of more than :data:`JUMP_FRAMES` frames is handed to the modal bake instead (its progress
    bar, ESC stops it keeping the frames done) and the frame shows as pending (:func:`show_pending`) until the
    bake has it.

    Returns True when something was written. Skips objects in Edit Mode, and frames that are not
    cached while live simulation is off. Raises ProcAgeError for a pipeline that cannot run and
    :class:`FrameError` (naming the frame) when the simulation or the aging of the frame fails; nothing of
    that frame is written then (:func:`show_failure` shows the failure)."""
    grid_obj = runtime.grid_object(obj)
    if grid_obj is None or _in_edit_mode(obj, grid_obj):
        return False
    frame = sim_frame(obj, scene.frame_current if scene_frame is None else scene_frame)
    orun = runtime.get(obj, prepare=False)
    run = orun.run
    layer = display_layer(obj)
    if not force and orun.shown.get("key") == _key(frame, layer, grid_obj, obj):
        return False
    jumps = _JUMP[0] is not None and interactive()
    cached = run.cache.frames() if run.cache is not None and (jumps or not simulate or not is_live(obj)) else None
    if cached is not None and frame not in cached and frame not in run._memory:
        if not is_live(obj) or not simulate:
            return False
        first = max([f for f in cached if f < frame] + [f for f in run._memory if f < frame], default=-1) + 1
        if jumps and frame - first + 1 > JUMP_FRAMES:
            _JUMP[0](scene, obj, first, frame)  # a far jump: the UI bakes the gap (progress bar, ESC stops it)
            show_pending(obj, frame, first)
            return True
    progress = _Progress(obj.name, frame)
    t0 = time.perf_counter()
    state = aged.kept_state(orun, frame) if runtime.hide_ready(obj) else None
    try:
        state = run.state(frame, progress) if state is None else state
    except Exception as exc:  # noqa: BLE001 - any failure is reported with its frame, never swallowed
        raise FrameError(_failed_frame(run, progress, frame), exc) from exc
    finally:
        progress.done()
    t1 = time.perf_counter()
    if len(grid_obj.data.vertices) != run.grid.n:
        bridge.write_mesh(grid_obj.data, run.grid.mesh)
    try:
        shell = aged.aged_frame(orun, state, frame) if runtime.hide_ready(obj) else None
        mesh = aged.aged_mesh(orun, state, frame) if shell is None else None
    except Exception as exc:  # noqa: BLE001 - the aging of this frame failed: nothing of it is shown
        raise FrameError(frame, exc) from exc
    t2 = time.perf_counter()
    colors = display.write_grid_state(grid_obj, state, layer, display.wetness_scale(run.grid),
                                      colors=grid_drawn(grid_obj))
    t3 = time.perf_counter()
    if shell is not None:
        display.write_aged_shell(orun, obj, shell, state, layer, colors)
    else:  # no hide modifier (removed, or never set up): the plain aged mesh, and nothing is added
        display.write_aged_mesh(orun, obj, mesh, state, layer)
    t4 = time.perf_counter()
    _clear_failure(obj)
    if _PENDING.get(obj.name, (0, -1))[1] == frame:
        end_pending(obj.name)
    orun.shown["key"] = _key(frame, layer, grid_obj, obj)
    orun.shown["frame"] = frame
    TIMINGS[obj.name] = {"state_s": t1 - t0, "age_s": t2 - t1, "grid_write_s": t3 - t2, "aged_write_s": t4 - t3,
                         "total_s": t4 - t0}
    return True


# ---------------------------------------------------------------------------------------- handlers
@persistent
def procage_frame_change(scene, depsgraph):
    """frame_change_post: show every ProcAge object of ``scene`` at the current frame."""
    if _BUSY[0] or scene.frame_subframe != 0.0:
        return
    _BUSY[0] = True
    try:
        for name in runtime.source_names(scene):
            obj = bpy.data.objects.get(name)
            if obj is None or (obj.hide_viewport and obj.hide_render):
                continue  # drawn nowhere (e.g. after Bake to Native, whose object shows it): nothing to age
            try:
                show_frame(scene, obj)
                _ERRORS.pop(name, None)
            except Exception as exc:  # noqa: BLE001 - a failing frame is shown as failed, never as the last good one
                show_failure(scene, obj, exc)
    finally:
        _BUSY[0] = False


# ---------------------------------------------------------------------------------------- failed frames
def interactive() -> bool:
    """True in Blender's UI (timers fire, events reach modal operators), False in background mode."""
    return not bpy.app.background


def set_jump_baker(fn) -> None:
    """``fn(scene, obj, first, last)`` starts the bake of simulation frames first..last of ``obj`` in the UI
    (None: far jumps are simulated inside the handler, as in background mode)."""
    _JUMP[0] = fn


def pending(name: str) -> tuple[int, int] | None:
    """(first, last) frames being baked for a far jump of object ``name``, or None."""
    return _PENDING.get(name)


def show_pending(obj, frame: int, first: int) -> None:
    """Frame ``frame`` of ``obj`` is being baked (from ``first``): like a failed frame nothing of another frame
    is shown — the building shows nothing, the grid NaN layers in :data:`PENDING_COLOR` — and the Cache panel
    and the status bar say so."""
    _PENDING[obj.name] = (first, frame)
    _status(f"ProcAge {obj.name}: simulating frames {first}–{frame} (ESC stops)")
    orun = runtime.peek(obj.name)
    if orun is not None:
        orun.shown.clear()
    _show_nothing(obj, orun, PENDING_COLOR)


def show_stopped(obj, frame: int, reached: int) -> None:
    """The bake toward ``frame`` of ``obj`` was stopped after frame ``reached``: nothing of another frame is shown
    (as for a pending frame) and the Cache panel says the frame is not simulated."""
    _ERRORS[obj.name] = f"frame {frame} not simulated: the bake stopped after frame {reached}"
    orun = runtime.peek(obj.name)
    if orun is not None:
        orun.shown.clear()
    _show_nothing(obj, orun, PENDING_COLOR)


def end_pending(name: str) -> None:
    """The bake of a far jump of ``name`` ended (done or stopped)."""
    if _PENDING.pop(name, None) is not None:
        _status(None)


def _show_nothing(obj, orun, color) -> None:
    grid_obj = runtime.grid_object(obj)
    if _in_edit_mode(obj, grid_obj):
        return
    if grid_obj is not None and len(grid_obj.data.vertices):
        display.write_failed_grid(grid_obj, color)
    me = obj.data
    if runtime.hide_ready(obj):
        import numpy as np

        bridge.write_attribute(me, runtime.HIDDEN_ATTR, np.ones(len(me.polygons), bool), "BOOLEAN", "FACE")
        display.forget_written(me)
        me.update()
    elif len(me.polygons) and _shows_aged(obj, orun):
        me.clear_geometry()  # no hide modifier: the mesh is emptied (the next good frame rewrites it)
        orun.aged_topology = None


def _status(text: str | None) -> None:
    """The status bar text of every window (None clears it); nothing in background mode."""
    if bpy.app.background:
        return
    try:
        for window in bpy.context.window_manager.windows:
            window.workspace.status_text_set(text)
    except (AttributeError, RuntimeError, ReferenceError):
        pass


def _clear_failure(obj) -> None:
    _ERRORS.pop(obj.name, None)
    if _FAILURES.pop(obj.name, None) is not None:
        _status(None)
    if FAILED_PROP in obj:
        del obj[FAILED_PROP]


def show_failure(scene, obj, exc: BaseException, frame: int | None = None) -> FrameError:
    """Show that building ``obj`` could not be shown at the scene's frame (or simulation frame ``frame``):
    its aged mesh shows nothing, its grid object NaN layers in the failed colour (:data:`FAILED_COLOR`); the
    error (a :class:`FrameError`, made from ``exc`` when it is not one) is printed once, kept for the Cache
    panel and the status bar, and returned. Adds no data-block (it runs inside the frame handler)."""
    if frame is None:
        frame = sim_frame(obj, scene.frame_current)
    err = exc if isinstance(exc, FrameError) else FrameError(frame, exc)
    text = f"ProcAge {obj.name}: {err}"
    if _ERRORS.get(obj.name) != str(err):
        print(text, file=sys.stderr, flush=True)
    _ERRORS[obj.name] = str(err)
    _FAILURES[obj.name] = err
    obj[FAILED_PROP] = err.frame
    _status(f"{text} (see the Cache panel)")
    orun = runtime.peek(obj.name)
    if orun is not None:
        orun.shown.clear()  # the next frame change tries again
    _show_nothing(obj, orun, FAILED_COLOR)
    return err


def _shows_aged(obj, orun) -> bool:
    """True when ``obj``'s mesh is the handler's display (an aged frame was written to it) and not the only copy
    of a user's mesh made ageable."""
    if orun is None or orun.aged_topology is None or orun.aged_topology[0] != obj.data.as_pointer():
        return False
    st = obj.procage
    return st.source != "MESH" or (bool(st.source_mesh) and st.source_mesh != obj.data.name
                                   and bpy.data.meshes.get(st.source_mesh) is not None)


def _failed_frame(run, progress, frame: int) -> int:
    """The frame whose simulation failed on the way to ``frame``: the one after the last simulated (or after the
    last cached frame before ``frame`` when none was simulated)."""
    if progress.last is not None:
        return progress.last + 1
    try:
        done = [f for f in run.cache.frames() if f < frame] if run.cache is not None else []
    except Exception:  # noqa: BLE001 - only for the message
        done = []
    return min(max(done) + 1, frame) if done else frame


@persistent
def procage_load_post(*_args):
    """load_post: drop the in-memory runs of the previous file (their objects are gone)."""
    runtime.forget()
    forget_writes()
    _ERRORS.clear()
    _FAILURES.clear()
    _PENDING.clear()


def forget_writes() -> None:
    """Forget which values the display wrote on every mesh (the layers and face flags it skips while they are the same),
    so the next frame shown writes them all."""
    bridge.forget_kept()
    display.forget_written(None)


@persistent
def procage_undo_post(*_args):
    """undo_post and redo_post: the meshes may hold other values than the display wrote last: write them all again."""
    forget_writes()


def _on_change(obj, stage) -> None:
    """props change hook: a changed building must be rewritten on the next frame change (cheap; no
    simulation runs inside a property update); a changed display mode draws the frame again now, from what is
    cached."""
    from ..ui import props

    orun = runtime.peek(obj.name)
    if orun is not None:
        orun.shown.clear()
    if stage == props.DISPLAY_STAGE and orun is not None and bpy.context.scene is not None:
        # the display mode changed: draw the frame again now (a grid shown gets its colours), from what is cached
        try:
            show_frame(bpy.context.scene, obj, force=True, simulate=False)
        except Exception as exc:  # noqa: BLE001 - shown as a failed frame, never raised into the property update
            show_failure(bpy.context.scene, obj, exc)


@persistent
def procage_save_post(*_args):
    """save_post: a file saved for the first time takes its frames along — the temporary cache of each
    building is copied to its ``//procage_cache/<object>/`` folder (when that has no cache yet)."""
    import os
    import shutil

    for scene in bpy.data.scenes:
        for name in runtime.source_names(scene):
            orun = runtime.peek(name)
            obj = bpy.data.objects.get(name)
            if orun is None or obj is None or not orun.temporary:
                continue
            folder, temporary = runtime.cache_folder(obj)
            if temporary or folder == orun.cache_dir:
                continue
            try:
                if not os.path.exists(os.path.join(folder, MANIFEST)) and os.path.isdir(orun.cache_dir):
                    shutil.copytree(orun.cache_dir, folder, dirs_exist_ok=True)
                    print(f"ProcAge {name}: frame cache moved beside the saved file, to {folder}")
            except OSError as exc:
                print(f"ProcAge {name}: could not copy the cache to {folder}: {exc}", file=sys.stderr)
            runtime.forget(name)


_HANDLERS = (("frame_change_post", procage_frame_change), ("load_post", procage_load_post),
             ("save_post", procage_save_post), ("undo_post", procage_undo_post), ("redo_post", procage_undo_post))


def _remove(kind: str, name: str) -> None:
    lst = getattr(bpy.app.handlers, kind)
    for h in [h for h in lst if getattr(h, "__name__", "") == name]:
        lst.remove(h)


def register():
    """Install the handlers (removing earlier copies by name first)."""
    for kind, fn in _HANDLERS:
        _remove(kind, fn.__name__)
        getattr(bpy.app.handlers, kind).append(fn)
    from ..ui import props

    props.add_change_hook(_on_change)


def unregister():
    """Remove the handlers."""
    from ..ui import props

    props.remove_change_hook(_on_change)
    for kind, fn in _HANDLERS:
        _remove(kind, fn.__name__)
    runtime.forget()
