"""The timeline: a persistent frame-change handler that shows each ProcAge object's state at the frame.

Rules it follows (design.md §8, each one a bug shipped before):

- ``@persistent`` and exactly ``(scene, depsgraph)``; registered on ``frame_change_post`` after removing
  any handler with the same ``__name__`` (reloading the add-on never doubles it);
- idempotent: it fires again for the same frame, and then writes nothing;
- subframes (motion-blur renders) are skipped: the integer frame's data stays;
- objects in Edit Mode are skipped (their attribute data is empty there);
- objects are looked up by name on every call; no datablock, object or modifier is added or removed here:
  the :data:`HIDE_MODIFIER` modifier and its node group are made when the grid object is made and when a
  run is set up (runtime.ensure_hide_modifier); a building without them shows the plain aged mesh;
- a cached frame loads from disk; an uncached one is simulated from the last good frame (the gap after
  a jump ahead is simulated with progress) and saved — all through :class:`core.run.Run`, so the
  frame is the one ``python -m core simulate`` gives.

Per source object the handler writes the grid object's ``rain``, ``shield``, ``support`` and
``composite`` FLOAT point attributes, their ``wetness`` (``rain`` per reference cell: the same look at
any cell size) and its FLOAT_COLOR display attribute, and shows the aged frame on the building (with
``rain``, ``composite`` and ``wetness`` carried over, for the shipped material). The aged frame
comes as a shell (core.aging.shell): every face the pipeline can show, on a topology that stays the same
from frame to frame, with the faces a frame does not show flagged ``procage_hidden`` and removed by a
Geometry Nodes modifier. So scrubbing writes points and face flags only; the building's mesh is rebuilt
when the shell's topology changes (the first frame, a parameter change, more debris than it holds).
The aging work that does not depend on the frame is done once per run (the run's AgingPlan), and the
frames shown last are kept in memory for scrubbing back.
"""

from __future__ import annotations

import sys
import time

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ...core.cache import MANIFEST
from ...core.errors import ProcAgeError
from ...core.stacks import peeling_layers
from ...core.state import LAYERS
from .. import bridge
from . import runtime

_BUSY = [False]
_ERRORS: dict[str, str] = {}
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


# ---------------------------------------------------------------------------------------- writing
def _in_edit_mode(*objs) -> bool:
    return any(o is not None and o.mode == "EDIT" for o in objs)


def _write_colors(me, values: np.ndarray, hi: float) -> None:
    bridge.write_layer_color(me, values, 0.0, hi)


def _write_color_rows(me, rows: np.ndarray) -> None:
    """Write (P, 4) float32 colours (``bridge.layer_colors`` of a layer) as the display colour attribute."""
    bridge.write_attribute(me, bridge.COLOR_ATTR, rows, "FLOAT_COLOR", "POINT")
    colors = me.color_attributes
    if colors.active_color_name != bridge.COLOR_ATTR:
        colors.active_color_name = bridge.COLOR_ATTR


def _display_max(state, layer: str) -> float:
    return max(float(state.rain.max(initial=0.0)), 1.0) if layer == "rain" else 1.0


WETNESS_ATTR = "wetness"
"""FLOAT point attribute the shipped material darkens with: :func:`wetness` of ``rain``."""


def wetness(rain: np.ndarray, cell_size: float | None) -> np.ndarray:
    """(N,) float32 wetness of (N,) ``rain``: ``rain`` is a water volume per grid point, growing with the
    surface a point stands for (cell_size², core.simulation.rain_cast), so it is scaled back to the
    reference cell — ``max(rain, 0) · (REFERENCE_CELL / cell_size)²`` — and looks the same at any cell
    size. ``cell_size`` None or not positive: ``max(rain, 0)``."""
    from ...core.simulation.step import REFERENCE_CELL

    out = np.maximum(np.asarray(rain, np.float32), np.float32(0.0))
    if cell_size is not None and cell_size > 0.0:
        out *= np.float32((REFERENCE_CELL / float(cell_size)) ** 2)
    return out


def write_grid_state(grid_obj, state, layer: str = "composite", cell_size: float | None = None) -> np.ndarray:
    """Write the four layers of ``state`` ((N,) float32 each), their :data:`WETNESS_ATTR` (for the grid's
    ``cell_size``, see :func:`wetness`) and the colour of ``layer`` onto the grid object's mesh (N points);
    returns the (N, 4) float32 colours (the aged mesh shows the same ones)."""
    me = grid_obj.data
    bridge.write_point_layers(me, {name: state.layer(name) for name in LAYERS})
    bridge.write_point_float(me, WETNESS_ATTR, wetness(state.rain, cell_size))
    rows = bridge.layer_colors(state.layer(layer), 0.0, _display_max(state, layer))
    _write_color_rows(me, rows)
    me.update()
    return rows


def _same_topology(orun, me, mesh, key) -> bool:
    """True when ``me`` still holds what was last written for ``orun`` and ``mesh`` has the same faces and
    corners: the same shell ``key``, or (``key`` None) the same corner array."""
    last = orun.aged_topology
    if last is None:
        return False
    pointer, last_key, n_points, n_faces, n_corners, face_points = last
    if not (pointer == me.as_pointer() and last_key == key and n_points == mesh.n_points == len(me.vertices)
            and n_faces == mesh.n_faces == len(me.polygons) and n_corners == len(mesh.face_points) == len(me.loops)):
        return False
    return key is not None or np.array_equal(face_points, mesh.face_points)


_NOT_WRITTEN = ("uid", "record")  # working ids of the aging (int64, beyond Blender's 32-bit INT attributes)
HIDDEN_ATTR = runtime.HIDDEN_ATTR
HIDE_MODIFIER = runtime.HIDE_MODIFIER


def material_index(mesh, layers: list[str]) -> np.ndarray:
    """(F,) int32 material slot of every face of an aged ``mesh`` for the slots of
    ``shading.assign_aged_materials`` (one per symbol, then one per peeling layer): a face whose ``layer``
    attr is a layer shows that layer's material, the others their symbol's."""
    idx = np.ascontiguousarray(mesh.symbol, dtype=np.int32).copy()
    lay = mesh.attrs.get("layer")
    if lay is not None and len(layers):
        lay = np.asarray(lay)
        peeled = (lay >= 0) & (lay < len(layers))
        idx[peeled] = len(mesh.symbols) + lay[peeled].astype(np.int32)
    return idx


def _blender_mesh(mesh, layers: list[str], hidden: np.ndarray | None = None):
    """``mesh`` as written to Blender: without the working ids, with ``material_index`` as a face attribute
    (one attribute write instead of a per-polygon property loop) and the shell's ``hidden`` flags."""
    from ...core.mesh import Mesh

    attrs = {k: v for k, v in mesh.attrs.items() if k not in _NOT_WRITTEN}
    attrs["material_index"] = material_index(mesh, layers)
    if hidden is not None:
        attrs[HIDDEN_ATTR] = np.asarray(hidden, bool)
    return Mesh(mesh.points, mesh.face_offsets, mesh.face_points, mesh.symbol, mesh.symbols, mesh.facade, attrs)


def _write_topology(orun, aged_obj, mesh, layers: list[str], key, hidden=None) -> None:
    me = aged_obj.data
    bridge.write_mesh(me, _blender_mesh(mesh, layers, hidden))
    mkey = (me.as_pointer(), tuple(mesh.symbols), tuple(layers))
    if orun.material_key != mkey or len(me.materials) != len(mesh.symbols) + len(layers):
        from .. import shading

        shading.assign_aged_materials(aged_obj, list(mesh.symbols), mesh.symbol, mesh.attrs.get("layer"), layers)
        orun.material_key = mkey
    orun.aged_topology = (me.as_pointer(), key, mesh.n_points, mesh.n_faces, len(mesh.face_points),
                          None if key is not None else mesh.face_points)


def _write_face_attrs(me, out) -> None:
    """Rewrite the face attributes of ``out`` (a :func:`_blender_mesh`) on ``me`` (same faces)."""
    bridge.write_attribute(me, bridge.SYMBOL_ATTR, out.symbol, "INT", "FACE")
    bridge.write_attribute(me, bridge.FACADE_ATTR, out.facade, "INT", "FACE")
    for k, v in out.attrs.items():
        bridge.write_attribute(me, k, v, bridge.blender_type(np.asarray(v).dtype), "FACE")


def _carry_layers(me, state, grid_index: np.ndarray, layer: str, colors: np.ndarray | None = None,
                  cell_size: float | None = None) -> None:
    """``rain``, ``composite``, the wetness (for ``cell_size``) and the display colour of ``layer`` of each
    point's grid point; ``colors``: the grid's (N, 4) colours of ``layer`` when already made (gathered
    instead of made again)."""
    idx = np.asarray(grid_index, np.intp)
    rain = state.rain[idx]
    bridge.write_point_layers(me, {"rain": rain, "composite": state.composite[idx],
                                   WETNESS_ATTR: wetness(rain, cell_size)})
    if colors is not None and len(colors) == state.n:
        _write_color_rows(me, colors[idx])
    else:
        _write_colors(me, state.layer(layer)[idx], _display_max(state, layer))
    me.update()


def write_aged_mesh(orun, aged_obj, mesh, state, layer: str = "composite", frame: int | None = None,
                    grid_index: np.ndarray | None = None) -> None:
    """Replace the building's geometry by the aged ``mesh`` (positions only when the topology is
    unchanged) and carry ``rain``, ``composite`` and the display colour of ``layer`` over from the grid.

    grid_index : (P,) int grid point each mesh point shows (``AgedModel.grid_index``); the nearest grid
    point of each mesh point when None. ``frame`` is accepted for callers that name it (unused)."""
    me = aged_obj.data
    layers = peeling_layers(orun.run.pipeline)
    if grid_index is None:
        from ...core.aging import grid_hash, nearest_grid_points

        if orun.lookup is None:
            orun.lookup = grid_hash(orun.run.grid)
        grid_index = nearest_grid_points(orun.lookup, mesh.points) if mesh.n_points else np.zeros(0, np.int64)
    out = _blender_mesh(mesh, layers)
    if not _same_topology(orun, me, mesh, None):
        _write_topology(orun, aged_obj, mesh, layers, None)
    else:  # same corners: move the points and rewrite the face attributes (other instances or layers)
        bridge.write_points(me, mesh.points)
        _write_face_attrs(me, out)
    orun.aged_map = np.asarray(grid_index, np.int64)
    _carry_layers(me, state, orun.aged_map, layer, cell_size=orun.run.grid.cell_size)


def write_aged_shell(orun, aged_obj, shell, state, layer: str = "composite", colors: np.ndarray | None = None) -> None:
    """Show an aged frame given as a shell (``AgedModel.shell``): while the building holds the shell's
    topology only the points, the ``hidden`` and ``layer`` face flags and the material slots are written;
    the faces the frame does not show are removed by the :data:`HIDE_MODIFIER` Geometry Nodes modifier
    (which the building must already have: :func:`runtime.hide_ready`).
    ``rain``, ``composite`` and the display colour are carried over from the grid as for a mesh
    (``colors``: the grid's colours of ``layer`` when :func:`write_grid_state` just made them)."""
    me = aged_obj.data
    mesh = shell.mesh
    layers = peeling_layers(orun.run.pipeline)
    if not _same_topology(orun, me, mesh, shell.key):
        _write_topology(orun, aged_obj, mesh, layers, shell.key, shell.hidden)
    else:
        bridge.write_points(me, mesh.points)
        bridge.write_attribute(me, HIDDEN_ATTR, shell.hidden, "BOOLEAN", "FACE")
        bridge.write_attribute(me, "material_index", material_index(mesh, layers), "INT", "FACE")
        if "layer" in mesh.attrs:
            bridge.write_attribute(me, "layer", mesh.attrs["layer"], "INT", "FACE")
    orun.aged_map = shell.grid_index
    _carry_layers(me, state, orun.aged_map, layer, colors, orun.run.grid.cell_size)


AGED_CACHE_BYTES = 256 * 2**20  # aged frames kept in memory per building, for scrubbing back and forth


def _frame_bytes(shown) -> int:
    if hasattr(shown, "hidden"):  # a shell: its faces are shared by the frames, count what is its own
        return int(shown.mesh.points.nbytes + shown.hidden.nbytes + shown.grid_index.nbytes
                   + shown.mesh.attrs["layer"].nbytes)
    mesh, grid_index = shown
    return int(mesh.points.nbytes + mesh.face_points.nbytes + mesh.face_offsets.nbytes + mesh.symbol.nbytes
               + mesh.facade.nbytes + sum(a.nbytes for a in mesh.attrs.values()) + grid_index.nbytes)


def aging_plan(orun):
    """The run's :class:`core.aging.AgingPlan` (made on first use): the aging work that does not depend
    on the frame — done once, so that every frame, seen or not, ages in a few milliseconds."""
    from ...core.aging import AgingPlan, grid_hash

    run = orun.run
    if orun.plan is None or orun.plan.model is not run.model or orun.plan.grid is not run.grid:
        if orun.lookup is None:
            orun.lookup = grid_hash(run.grid)
        orun.plan = AgingPlan(run.model, run.grid, orun.lookup)
    return orun.plan


def aged_frame(orun, state, frame: int):
    """``orun``'s model aged by ``state`` at ``frame`` as a shell (core.aging.age_model with the run's plan;
    the debris that fell included). The frames shown last are kept (up to :data:`AGED_CACHE_BYTES`),
    since a frame's aged model is a function of its cached state and the parameters only."""
    from ...core.aging import age_model

    cache = orun.aged_cache
    hit = cache.get(frame)
    shown = orun.aged_topology[1] if orun.aged_topology else None  # the shell key the building holds
    boxes = shown[-1] if shown else 0
    # a kept frame on the shell shown but with fewer debris boxes would flip the topology back and forth
    if hit is not None and not (shown and hit.key[:-1] == shown[:-1] and hit.boxes < boxes):
        cache.move_to_end(frame)
        return hit
    if hit is not None:
        orun.aged_cache_bytes -= _frame_bytes(cache.pop(frame))
    run = orun.run
    aged = age_model(run.model, run.grid, state, run.pipeline.stage("aging"), frame=frame, seed=run.seed,
                     plan=aging_plan(orun), shell=boxes)
    orun.aged_stats = aged.stats
    out = aged.shell
    # kept as Blender takes them: float32 points, int32 grid points (half the memory, no conversion later)
    out.mesh.points = np.ascontiguousarray(out.mesh.points, dtype=np.float32)
    out.grid_index = out.grid_index.astype(np.int32)
    size = _frame_bytes(out)
    if size <= AGED_CACHE_BYTES:
        cache[frame] = out
        orun.aged_cache_bytes += size
        while orun.aged_cache_bytes > AGED_CACHE_BYTES and len(cache) > 1:
            _, old = cache.popitem(last=False)
            orun.aged_cache_bytes -= _frame_bytes(old)
    return out


def aged_mesh(orun, state, frame: int):
    """The aged mesh of ``orun``'s model at ``frame`` with its debris merged in (core.aging.age_model with
    the run's plan)."""
    from ...core.aging import age_model
    from ...core.mesh import merge

    run = orun.run
    aged = age_model(run.model, run.grid, state, run.pipeline.stage("aging"), frame=frame, seed=run.seed,
                     plan=aging_plan(orun))
    return merge([aged.mesh, aged.debris]) if aged.debris.n_faces else aged.mesh


class _Progress:
    """``progress(frame, seconds)`` for :meth:`Run.state`: started lazily at the first simulated frame (so a
    cached frame costs nothing), the window manager's progress bar in the UI, a printed line per frame in
    background mode when more than one frame is simulated."""

    def __init__(self, name: str, target: int) -> None:
        self.name, self.target = name, target
        self.first: int | None = None
        self.wm = None

    def __call__(self, frame: int, seconds: float) -> None:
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


def _key(frame: int, layer: str, *objs) -> tuple:
    out: list = [frame, layer]
    for o in objs:
        out += [o.data.as_pointer(), len(o.data.vertices)] if o is not None else [0, 0]
    return tuple(out)


def show_frame(scene, obj, scene_frame: int | None = None, force: bool = False) -> bool:
    """Show building ``obj`` at ``scene_frame`` (default: the scene's current frame): the grid object's
    layers and the building's aged mesh.

    Returns True when something was written. Skips objects in Edit Mode, and frames that are not
    cached while live simulation is off. Raises ProcAgeError for a pipeline that cannot run."""
    grid_obj = runtime.grid_object(obj)
    if grid_obj is None or _in_edit_mode(obj, grid_obj):
        return False
    frame = sim_frame(obj, scene.frame_current if scene_frame is None else scene_frame)
    orun = runtime.get(obj, prepare=False)
    run = orun.run
    layer = display_layer(obj)
    if not force and orun.shown.get("key") == _key(frame, layer, grid_obj, obj):
        return False
    if not is_live(obj) and frame not in run.cache.frames():
        return False
    progress = _Progress(obj.name, frame)
    t0 = time.perf_counter()
    try:
        state = run.state(frame, progress)
    finally:
        progress.done()
    t1 = time.perf_counter()
    if len(grid_obj.data.vertices) != run.grid.n:
        bridge.write_mesh(grid_obj.data, run.grid.mesh)
    colors = write_grid_state(grid_obj, state, layer, run.grid.cell_size)
    t2 = time.perf_counter()
    if runtime.hide_ready(obj):
        shell = aged_frame(orun, state, frame)
        t3 = time.perf_counter()
        write_aged_shell(orun, obj, shell, state, layer, colors)
    else:  # no hide modifier (removed, or never set up): the plain aged mesh, and nothing is added
        mesh = aged_mesh(orun, state, frame)
        t3 = time.perf_counter()
        write_aged_mesh(orun, obj, mesh, state, layer)
    t4 = time.perf_counter()
    orun.shown["key"] = _key(frame, layer, grid_obj, obj)
    orun.shown["frame"] = frame
    TIMINGS[obj.name] = {"state_s": t1 - t0, "grid_write_s": t2 - t1, "age_s": t3 - t2, "aged_write_s": t4 - t3,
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
            if obj is None:
                continue
            try:
                show_frame(scene, obj)
                _ERRORS.pop(name, None)
            except ProcAgeError as exc:
                if _ERRORS.get(name) != str(exc):
                    print(f"ProcAge {name}: {exc}", file=sys.stderr)
                _ERRORS[name] = str(exc)
    finally:
        _BUSY[0] = False


@persistent
def procage_load_post(*_args):
    """load_post: drop the in-memory runs of the previous file (their objects are gone)."""
    runtime.forget()
    _ERRORS.clear()


def _on_change(obj, stage) -> None:
    """props change hook: a changed building must be rewritten on the next frame change (cheap; no
    simulation runs inside a property update)."""
    orun = runtime.peek(obj.name)
    if orun is not None:
        orun.shown.clear()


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
             ("save_post", procage_save_post))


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
