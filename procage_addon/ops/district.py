"""Bake a district: the imported buildings of a CityJSON file aged in the background, then scrubbed together.

**Bake District** (``procage.district_bake``) runs ``python -m core district`` — the extension's own copy of
``core``, in a subprocess of Blender's Python — on the buildings imported from one CityJSON file (the selected
ones, or every one of the file when none is selected): each building is aged with its neighbours as rain
occluders into its own frame cache and writes its aged model of every frame as PLY (``--aged``), on Dask when
it is installed (a LocalCluster of the machine's cores), else one building after the other. The operator
returns at once; a timer (:func:`poll_bake`) reads the subprocess's progress line from its log, shows it in
the District panel and, when the subprocess ends, points each building at its folder of the district
(:data:`DIR_PROP`, :data:`FOLDER_PROP`, :data:`DELTA_PROP`, :data:`FRAMES_PROP`). Blender stays responsive: the
work is in other processes and the timer only reads a file.

Scrubbing: the frame handler :func:`procage_district_frame` shows on each such building its own aged frame
(frame 0: the unaged model; after the last frame baked, the last one), read from the district's PLY, moved from
the district's coordinates into the object's (``DELTA_PROP``: the district's shift minus the import's), with
the aging material of each face's symbol. A building that has a grid object of its own is aged by the
building timeline instead (timeline/handlers.py) and is left alone here. The district folder is
``//procage_cache/district-<file>`` beside a saved .blend, a temporary folder otherwise; a second bake of the
same buildings and settings resumes or skips what is there (the district command's resume).
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ...core.district.job import aged_file
from ...core.errors import ProcAgeError
from ...core.meshio import read_ply
from ...core.presets import preset_path
from .. import bridge, shading
from . import ageable, models
from .importer import FILE_PROP, IDS_PROP, SHIFT_PROP

DIR_PROP = "procage_district_dir"
"""Custom property of a baked building: the absolute folder of its district (``--out``)."""
FOLDER_PROP = "procage_district_folder"
"""Custom property: the building's folder inside the district folder."""
DELTA_PROP = "procage_district_delta"
"""Custom property: (3,) metres added to the district's aged coordinates to give the object's."""
FRAMES_PROP = "procage_district_frames"
"""Custom property: the number of frames the district baked."""
LOG = "bake.log"
POLL_SECONDS = 0.5


@dataclass
class Bake:
    """A district bake: the subprocess, its district folder ``out``, the objects it ages (name → building id)
    and what the panel shows (``state`` running / done / failed, ``progress``: the last progress line,
    ``message``: the outcome)."""

    out: str
    proc: Any
    objects: dict[str, str]
    frames: int
    started: float = field(default_factory=time.perf_counter)
    state: str = "running"
    progress: str = ""
    message: str = ""
    timer: Any = None


_BAKES: dict[str, Bake] = {}
_SHOWN: dict[str, tuple] = {}  # object name -> what the handler wrote last (idempotence)


def core_root() -> str:
    """The folder holding the extension's ``core`` package (``python -m core`` runs from there)."""
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def district_objects(context: Any) -> list[bpy.types.Object]:
    """The buildings a bake ages: the selected objects imported (one Building each) from the file of the active
    (or first selected) imported object; when only that one is selected, every such object of its file."""
    sel = [ob for ob in context.selected_objects if ob.get(FILE_PROP)]
    active = context.active_object if context.active_object is not None and \
        context.active_object.get(FILE_PROP) else (sel[0] if sel else None)
    if active is None:
        return []
    path = os.path.realpath(str(active[FILE_PROP]))

    def mine(ob) -> bool:
        return ob.type == "MESH" and bool(ob.get(FILE_PROP)) and os.path.realpath(str(ob[FILE_PROP])) == path \
            and len(ob.get(IDS_PROP, ())) == 1

    picked = [ob for ob in sel if mine(ob)]
    if len(picked) <= 1:
        picked = [ob for ob in context.scene.objects if mine(ob)]
    return sorted(picked, key=lambda ob: ob.name)


def district_folder(path: str) -> str:
    """The district folder of the CityJSON file ``path``: beside the saved .blend, else a temporary one."""
    from ..timeline import runtime

    stem = re.sub(r"[^\w\-.]+", "_", os.path.basename(path).removesuffix(".json").removesuffix(".city"))
    base = os.path.normpath(bpy.path.abspath(runtime.CACHE_ROOT)) if bpy.data.filepath else runtime.unsaved_base()
    return os.path.join(base, f"district-{stem}")


def command(path: str, scenario: str, frames: int, out: str, ids: list[str], cell_size: float = 0.0,
            workers: int = -1, radius: float = 50.0) -> list[str]:
    """The ``python -m core district`` command line of a bake (``workers`` < 0: Dask with every core when it is
    installed, else in the subprocess itself; 0: never Dask)."""
    if workers < 0:
        workers = -1 if importlib.util.find_spec("distributed") is not None else 0
    cmd = [sys.executable, "-m", "core", "district", path, "--scenario", scenario, "--frames", str(int(frames)),
           "--out", out, "--only", ",".join(ids), "--radius", repr(float(radius)), "--aged",
           "--aged-frames", f"1-{int(frames)}", "--dashboard", "none"]
    if workers >= 0:
        cmd += ["--workers", str(int(workers))]
    if cell_size > 0:
        cmd += ["--cell-size", repr(float(cell_size))]
    return cmd


def start_bake(context: Any, objects: list[bpy.types.Object], frames: int, scenario: str, cell_size: float = 0.0,
               workers: int = -1, radius: float = 50.0) -> Bake:
    """Start the district bake of ``objects`` (imported from one file) and its timer; returns at once."""
    if not objects:
        raise ProcAgeError("Bake District: select buildings imported from a CityJSON file (File › Import › "
                           "CityJSON (ProcAge))")
    ids = {ob.name: str(ob[IDS_PROP][0]) for ob in objects}
    bad = [i for i in ids.values() if "," in i]
    if bad:
        raise ProcAgeError(f"Bake District: building id {bad[0]!r} holds a comma (the district's --only list)")
    if frames < 1:
        raise ProcAgeError(f"Bake District: frames {frames}: at least 1")
    if workers > 0 and importlib.util.find_spec("distributed") is None:
        raise ProcAgeError(f"Bake District: {workers} workers need Dask (pip install 'dask[distributed]'); "
                           "0 workers bakes without it")
    path = os.path.abspath(str(objects[0][FILE_PROP]))
    out = district_folder(path)
    running = _BAKES.get(out)
    if running is not None and running.state == "running":
        raise ProcAgeError(f"Bake District: the district of {os.path.basename(path)} is being baked")
    os.makedirs(out, exist_ok=True)
    cmd = command(path, preset_path("scenarios", scenario), frames, out, sorted(ids.values()), cell_size, workers,
                  radius)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([core_root()] + [p for p in [os.environ.get("PYTHONPATH")]
                                                                       if p]), PYTHONUNBUFFERED="1")
    with open(os.path.join(out, LOG), "wb") as log:
        proc = subprocess.Popen(cmd, cwd=core_root(), env=env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
    bake = Bake(out, proc, ids, int(frames))
    _BAKES[out] = bake
    bake.timer = functools.partial(poll_bake, out)
    bpy.app.timers.register(bake.timer, first_interval=POLL_SECONDS)
    return bake


def _last_line(path: str) -> str:
    try:
        with open(path, "rb") as fh:
            fh.seek(max(os.path.getsize(path) - 4096, 0))
            lines = [ln.strip() for ln in fh.read().decode("utf-8", "replace").replace("\r", "\n").splitlines()]
    except OSError:
        return ""
    return next((ln for ln in reversed(lines) if ln), "")


def _redraw() -> None:
    wm = getattr(bpy.context, "window_manager", None)
    for win in getattr(wm, "windows", ()):
        for area in win.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


def poll_bake(out: str) -> float | None:
    """The bake timer of district folder ``out``: the progress line while the subprocess runs (returns the
    seconds to the next call), then :func:`finish` (returns None: the timer stops)."""
    bake = _BAKES.get(out)
    if bake is None or bake.state != "running":
        return None
    bake.progress = _last_line(os.path.join(out, LOG))
    if bake.proc.poll() is None:
        _redraw()
        return POLL_SECONDS
    finish(bake)
    _redraw()
    return None


def finish(bake: Bake) -> None:
    """Point each baked object at its folder of the district, give it the material of every symbol its aged
    frames carry and show the current frame; failed buildings are named in ``bake.message``."""
    try:
        with open(os.path.join(bake.out, "district.json"), encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        bake.state = "failed"
        bake.message = f"python -m core district ended with code {bake.proc.returncode}: {bake.progress}"
        print(f"ProcAge Bake District: {bake.message} (log {os.path.join(bake.out, LOG)})")
        return
    shift = np.asarray(doc.get("shift", (0, 0, 0)), np.float64)
    done, failed = [], []
    for name, bid in bake.objects.items():
        ob = bpy.data.objects.get(name)
        entry = doc["buildings"].get(bid, {})
        if entry.get("status") not in ("aged", "complete"):
            failed.append(f"{bid}: {entry.get('error', 'not aged')}")
            continue
        if ob is None:
            continue
        ob[DIR_PROP] = bake.out
        ob[FOLDER_PROP] = entry["folder"]
        ob[DELTA_PROP] = [float(v) for v in shift - np.asarray(ob.get(SHIFT_PROP, (0, 0, 0)), np.float64)]
        ob[FRAMES_PROP] = bake.frames
        symbols = list(dict.fromkeys(list(models.model_of(ob).mesh.symbols) + ["debris"]))
        shading.assign_symbol_materials(ob, [s for s in symbols if s])
        _SHOWN.pop(name, None)
        done.append(name)
    bake.state = "done" if not failed else "failed"
    secs = time.perf_counter() - bake.started
    bake.message = f"{len(done)} buildings baked, {bake.frames} frames, {secs:.0f} s" + \
        (f"; failed: {'; '.join(failed)}" if failed else "")
    scene = bpy.context.scene
    if scene is not None:
        for name in done:
            ob = bpy.data.objects.get(name)
            if ob is not None:
                show_frame(ob, scene.frame_current)


def bake_of(obj: Any) -> Bake | None:
    """The latest bake of the district ``obj`` belongs to (by its folder), or None."""
    if obj is None or not obj.get(FILE_PROP):
        return None
    out = obj.get(DIR_PROP) or district_folder(os.path.abspath(str(obj[FILE_PROP])))
    return _BAKES.get(str(out))


# ---------------------------------------------------------------------------------------- scrubbing
def shown_file(obj: Any, frame: int) -> str | None:
    """The aged PLY ``obj`` shows at simulation ``frame`` (None for frame 0: the unaged model)."""
    if frame < 1:
        return None
    last = int(obj.get(FRAMES_PROP, 1))
    return aged_file(os.path.join(str(obj[DIR_PROP]), str(obj[FOLDER_PROP])), min(int(frame), last))


def show_frame(obj: Any, scene_frame: int) -> bool:
    """Write ``obj``'s aged frame at Blender frame ``scene_frame`` into its mesh (nothing when it is shown
    already); returns True when it wrote. Raises ProcAgeError for a missing or unreadable file."""
    from ..timeline.handlers import sim_frame

    path = shown_file(obj, sim_frame(obj, scene_frame))
    stamp = os.stat(path).st_mtime_ns if path is not None and os.path.isfile(path) else None
    key = (path, stamp, obj.data.as_pointer())
    if _SHOWN.get(obj.name) == key:
        return False
    if path is None:
        mesh = models.model_of(obj).mesh.copy()
    else:
        mesh = read_ply(path)
        mesh.points = mesh.points + np.asarray(obj.get(DELTA_PROP, (0, 0, 0)), np.float64)
    slots = {m.name: i for i, m in enumerate(obj.data.materials) if m is not None}
    table = np.array([slots.get(shading.PREFIX + (s or "surface"), 0) for s in mesh.symbols], np.int32)
    bridge.write_mesh(obj.data, mesh)
    if len(obj.data.polygons):
        obj.data.polygons.foreach_set("material_index", table[mesh.symbol] if len(table) else
                                      np.zeros(mesh.n_faces, np.int32))
        obj.data.update()
    _SHOWN[obj.name] = (path, stamp, obj.data.as_pointer())
    return True


@persistent
def procage_district_frame(scene, depsgraph):
    """frame_change_post: each building baked in a district shows its own aged frame."""
    if scene.frame_subframe != 0.0:
        return
    for ob in scene.objects:
        if ob.type != "MESH" or not ob.get(DIR_PROP) or ob.mode == "EDIT":
            continue
        if getattr(ob, "procage", None) is not None and ob.procage.grid:
            continue  # aged by the building timeline
        try:
            show_frame(ob, scene.frame_current)
        except (ProcAgeError, OSError) as exc:
            print(f"ProcAge {ob.name}: district frame {scene.frame_current}: {exc}")


# ---------------------------------------------------------------------------------------- operator and panel
class PROCAGE_OT_district_bake(bpy.types.Operator):
    """Age the imported buildings of a CityJSON file in the background (python -m core district, on Dask when it
    is installed), then scrub them together"""

    bl_idname = "procage.district_bake"
    bl_label = "Bake District"
    bl_options = {"REGISTER"}

    frames: bpy.props.IntProperty(name="Frames", default=0, min=0,
                                  description="Frames to age (0: up to the scene's end frame)")
    scenario: bpy.props.EnumProperty(name="Scenario", items=ageable.scenario_items,
                                     description="Shipped scenario run on every building (fitted to its symbols)")
    cell_size: bpy.props.FloatProperty(name="Cell Size", default=0.0, min=0.0, unit="LENGTH",
                                       description="Grid cell size in metres (0: the scenario's)")
    workers: bpy.props.IntProperty(name="Workers", default=-1, min=-1,
                                   description="Dask worker processes (-1: every core when Dask is installed; "
                                               "0: no Dask, one building after the other)")
    radius: bpy.props.FloatProperty(name="Neighbours Within", default=50.0, min=0.0, unit="LENGTH",
                                    description="Buildings this near block a building's rain (metres)")

    @classmethod
    def poll(cls, context):
        return bool(district_objects(context))

    def execute(self, context):
        frames = self.frames or max(int(context.scene.frame_end), 1)
        try:
            bake = start_bake(context, district_objects(context), frames, self.scenario, self.cell_size,
                              self.workers, self.radius)
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Baking {len(bake.objects)} buildings in the background -> {bake.out}")
        return {"FINISHED"}


class PROCAGE_PT_district(bpy.types.Panel):
    """The district of an imported building: Bake District and its progress"""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ProcAge"
    bl_label = "District"
    bl_order = 1

    @classmethod
    def poll(cls, context):
        ob = context.active_object
        return ob is not None and bool(ob.get(FILE_PROP))

    def draw(self, context):
        layout = self.layout
        bake = bake_of(context.active_object)
        n = len(district_objects(context))
        layout.operator(PROCAGE_OT_district_bake.bl_idname, text=f"Bake District ({n} buildings)", icon="WORLD")
        if bake is not None:
            layout.label(text=bake.progress if bake.state == "running" else bake.message,
                         icon="TIME" if bake.state == "running" else ("CHECKMARK" if bake.state == "done"
                                                                       else "ERROR"))


_CLASSES = (PROCAGE_OT_district_bake, PROCAGE_PT_district)


def _remove_handler() -> None:
    lst = bpy.app.handlers.frame_change_post
    for h in [h for h in lst if getattr(h, "__name__", "") == procage_district_frame.__name__]:
        lst.remove(h)


def register() -> None:
    """Register the operator, the panel and the frame handler."""
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    _remove_handler()
    bpy.app.handlers.frame_change_post.append(procage_district_frame)


def unregister() -> None:
    """Undo :func:`register` (a running bake's subprocess goes on; its timer stops)."""
    _remove_handler()
    for bake in _BAKES.values():
        if bake.timer is not None and bpy.app.timers.is_registered(bake.timer):
            bpy.app.timers.unregister(bake.timer)
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
