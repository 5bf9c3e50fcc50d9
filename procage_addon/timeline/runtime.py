"""Per-object simulation runs kept in memory, their cache folders and the cache status shown in panels.

A ProcAge object (a building, or any mesh made ageable) holds a pipeline. Its simulation is a
:class:`core.run.Run` — the same runner ``python -m core simulate`` uses — so Blender frame N is the
core's frame N. Runs are kept in memory keyed by object name and parameter hash: a parameter change
gives a new hash, a new Run and (through the cache manifest) an "outdated" cache, so a stale frame
is never served.

Objects are always looked up by name (Python references to Blender data die on undo and file load);
this module keeps names and numpy data only.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import re
import shutil
import tempfile
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import bpy
import numpy as np

from ...core.cache import MANIFEST, FrameCache, pipeline_hash, read_manifest
from ...core.errors import ProcAgeError
from ...core.schema import Pipeline

CACHE_ROOT = "//procage_cache"


@dataclass
class ObjectRun:
    """The in-memory simulation of one source object.

    name : source object name; key : parameter hash; cache_dir : absolute cache folder;
    temporary : the folder is a temporary one (the .blend is unsaved); run : the core runner;
    shown : what the handler last wrote ((frame, mesh pointers)), for idempotence;
    aged_topology : what the building's mesh holds (pointer, sizes, corners) when the handler wrote it;
    aged_map : (P,) int grid point whose state each point of the shown aged mesh carries;
    lookup : the grid's point hash (built once); plan : the core.aging.AgingPlan of the run (the
    state-independent aging work, done once and reused by every frame); aged_stats : the last frame's
    aging statistics; aged_cache : the aged meshes of the frames shown last (in memory, for scrubbing
    back) and their size in bytes; material_key : the symbols and layers the material slots were made for.
    """

    name: str
    key: str
    cache_dir: str
    temporary: bool
    run: object
    shown: dict = field(default_factory=dict)
    aged_topology: tuple | None = None
    aged_map: np.ndarray | None = None
    lookup: object = None
    plan: object = None
    aged_stats: dict = field(default_factory=dict)
    aged_cache: OrderedDict = field(default_factory=OrderedDict)
    aged_cache_bytes: int = 0
    material_key: tuple | None = None


HIDDEN_ATTR = "procage_hidden"
"""BOOLEAN face attribute of an aged shell: faces the frame does not show (deleted by :data:`HIDE_MODIFIER`)."""
HIDE_MODIFIER = "ProcAge Hide"
HIDE_GROUP = "ProcAge Hide Faces"

_RUNS: dict[str, ObjectRun] = {}
_NOTICES: dict[str, str] = {}


# ---------------------------------------------------------------------------------------- objects and settings
def setting(obj, name: str, default):
    """An object setting: ``obj.procage.<name>`` when the property exists, else the custom property
    ``procage_<name>`` (scripts may set it), else ``default``."""
    st = getattr(obj, "procage", None)
    if st is not None and hasattr(st, name):
        return getattr(st, name)
    return obj.get(f"procage_{name}", default)


def pipeline_of(obj) -> Pipeline:
    """The full pipeline (building, grid, semantics, simulation, aging nodes) of ``obj``'s stack.

    Raises ProblemList (a ProcAgeError) naming every bad parameter."""
    from ..ui import props

    return props.pipeline_from_object(obj)


def source_model(obj):
    """The procedural model ``obj`` ages: its grammar output, or the unaged mesh of a mesh made ageable."""
    from ..ops import models

    return models.model_of(obj)


def is_source(obj) -> bool:
    """True for a building object (role BUILDING) whose stack has a grid node, i.e. one that can be aged."""
    if obj is None or obj.type != "MESH" or getattr(obj, "procage", None) is None:
        return False
    if obj.procage.role != "BUILDING":
        return False
    try:
        return bool(pipeline_of(obj).stage("grid"))
    except (ProcAgeError, KeyError):
        return False


def grid_object(obj):
    """The grid object of building ``obj`` (looked up by name), or None."""
    name = obj.procage.grid if obj is not None else ""
    ob = bpy.data.objects.get(name) if name else None
    return ob if ob is not None and ob.type == "MESH" else None


def source_of(obj):
    """The building of a grid object, the object itself for a building, else None."""
    if obj is None or getattr(obj, "procage", None) is None:
        return None
    role = obj.procage.role
    if role == "BUILDING":
        return obj
    if role == "GRID" and obj.procage.building:
        return bpy.data.objects.get(obj.procage.building)
    return None


def source_names(scene) -> list[str]:
    """Names of the buildings in ``scene`` that have a grid object: the ones the frame handler ages."""
    out = []
    for ob in scene.objects:
        st = getattr(ob, "procage", None)
        if st is not None and st.role == "BUILDING" and st.grid and ob.type == "MESH":
            out.append(ob.name)
    return out


def _model_digest(model) -> str:
    m = model.mesh
    h = hashlib.sha256()
    for arr in (m.points, m.face_offsets, m.face_points, m.symbol):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update("\0".join(m.symbols).encode())
    return h.hexdigest()[:16]


_HASHES: dict = {}  # (pipeline, extra) -> parameter hash: the frame handler asks on every frame
_DIGESTS: dict = {}  # (path, size, mtime) -> sha256 of a neighbours file


def _neighbour_source(obj) -> tuple[str, list[str], list[float]] | None:
    """``(file, ids, shift)`` of an object imported from a CityJSON file whose file is still there, else None."""
    from ..ops.importer import FILE_PROP, IDS_PROP, SHIFT_PROP

    path = obj.get(FILE_PROP)
    if not isinstance(path, str) or not os.path.isfile(path):
        return None
    return path, [str(i) for i in obj.get(IDS_PROP, [])], [float(v) for v in obj.get(SHIFT_PROP, (0, 0, 0))]


def _file_digest(path: str) -> str:
    st = os.stat(path)
    key = (path, st.st_size, st.st_mtime_ns)
    hit = _DIGESTS.get(key)
    if hit is None:
        from ...core.cache import file_digest

        hit = _DIGESTS[key] = file_digest(path)
    return hit


def occluders_of(obj):
    """The rain occluders of ``obj``: for an object imported from a CityJSON file, the file's other buildings
    where the import put them (as ``python -m core simulate --building FILE#ID`` has them); else None."""
    src = _neighbour_source(obj)
    if src is None:
        return None
    from ...core.importers.cityjson import neighbours

    mesh = neighbours(src[0], src[1], np.asarray(src[2]))
    return mesh if mesh.n_faces else None


def param_hash(obj) -> str:
    """The parameter hash of ``obj``'s simulation (what the cache manifest records)."""
    pipeline = pipeline_of(obj)
    extra = {"model": _model_digest(source_model(obj))} if obj.procage.source == "MESH" else None
    src = _neighbour_source(obj)
    if src is not None:  # the file's other buildings shelter this one: their file is part of the key
        extra = dict(extra or {}, neighbours=(_file_digest(src[0]), tuple(src[1])))
    try:
        key = (pipeline, None if extra is None else tuple(sorted(extra.items())))
        hit = _HASHES.get(key)
    except TypeError:  # a parameter value that cannot be hashed: no memo
        return pipeline_hash(pipeline, pipeline.seed, extra)
    if hit is None:
        hit = pipeline_hash(pipeline, pipeline.seed, extra)
        if len(_HASHES) >= 256:
            _HASHES.clear()
        _HASHES[key] = hit
    return hit


# ---------------------------------------------------------------------------------------- cache folders
def _clean(name: str) -> str:
    return re.sub(r"[^\w\-. ]+", "_", name).strip() or "object"


def cache_setting(obj) -> str:
    """The cache folder setting of ``obj`` (Blender path, may start with ``//``)."""
    return setting(obj, "cache_dir", "") or CACHE_ROOT


UNSAVED_MAX_AGE = 24 * 3600
"""Seconds after which another process's unsaved-file cache is removed even if that process still runs."""
_UNSAVED: list[str] = []


def unsaved_base() -> str:
    """This process's folder for the caches of an unsaved .blend (``<tmp>/procage_cache/unsaved-<pid>``). The
    first call removes the folders of processes that are gone or older than :data:`UNSAVED_MAX_AGE`, and
    arranges for this process's folder to go when it exits (an unsaved file's frames outlive nothing)."""
    root = os.path.join(tempfile.gettempdir(), "procage_cache")
    base = os.path.join(root, f"unsaved-{os.getpid()}")
    if not _UNSAVED:
        _UNSAVED.append(base)
        _sweep_unsaved(root, base)
        atexit.register(shutil.rmtree, base, True)
    return base


def _sweep_unsaved(root: str, mine: str) -> None:
    from ...core.cachelock import process_alive

    try:
        names = os.listdir(root)
    except OSError:
        return
    now = time.time()
    for n in names:
        path = os.path.join(root, n)
        pid = n.removeprefix("unsaved-")
        if path == mine or not n.startswith("unsaved-") or not pid.isdigit():
            continue
        try:
            old = now - os.path.getmtime(path) > UNSAVED_MAX_AGE
        except OSError:
            continue
        if old or not process_alive(int(pid)):
            shutil.rmtree(path, ignore_errors=True)


def cache_folder(obj) -> tuple[str, bool]:
    """(absolute folder, temporary) of ``obj``'s frame cache: ``<setting>/<object name>/``.

    A ``//`` path needs a saved .blend: with an unsaved file ``//`` would resolve against the working
    directory, so the cache goes to a temporary folder instead (``temporary`` True) and the user is
    told (:func:`notice`)."""
    setting = cache_setting(obj)
    name = _clean(obj.name)
    if setting.startswith("//") and not bpy.data.filepath:
        base = unsaved_base()
        folder = os.path.join(base, name)
        _NOTICES[obj.name] = (f"The .blend file is not saved: the frame cache of {obj.name!r} is kept in "
                              f"{folder} until you save")
        return folder, True
    _NOTICES.pop(obj.name, None)
    return os.path.join(os.path.normpath(bpy.path.abspath(setting)), name), False


def notice(obj) -> str:
    """A message for the user about ``obj``'s cache (e.g. an unsaved file), or ""."""
    return _NOTICES.get(obj.name, "") if obj is not None else ""


# ---------------------------------------------------------------------------------------- hide modifier
HIDE_VERSION = 2
"""Version of the :data:`HIDE_GROUP` node tree (its ``procage_hide`` property). 1: Delete Geometry of the hidden faces
with their edges and the points no other face uses; 2: the faces and their edges only, the points stay (a shell's
points are nearly all used by a shown face, and keeping them leaves the point attributes shared with the building's
mesh instead of copied: a third of the cost), and nothing at all when no face is left. Groups of either version
show the same faces; :func:`hide_group` brings an older one up to date."""


def versioned_node_group(name: str, tag: str, version: int):
    """``(group, current)``: the Geometry Nodes group ``name`` and whether its custom property ``tag`` says it is
    of ``version`` already; when not, the group (made if missing) comes back emptied, nodes and interface, for
    the caller to build and tag."""
    ng = bpy.data.node_groups.get(name)
    if ng is not None and ng.bl_idname == "GeometryNodeTree" and ng.get(tag) == version:
        return ng, True
    if ng is None or ng.bl_idname != "GeometryNodeTree":
        ng = bpy.data.node_groups.new(name, "GeometryNodeTree")
    ng.nodes.clear()
    ng.interface.clear()
    return ng, False


def hide_group():
    """The Geometry Nodes group that deletes the faces whose :data:`HIDDEN_ATTR` is set (made once; call
    outside the frame handler).

    The faces go with the edges only they use (Delete Geometry, "Edges and Faces": no loose edge is left to be drawn
    as a wire); the points stay, those no shown face uses as loose points, which are neither drawn in Object Mode nor
    rendered. When every face is hidden (a frame that failed or is being baked) the output is empty."""
    ng, current = versioned_node_group(HIDE_GROUP, "procage_hide", HIDE_VERSION)
    if current:
        return ng
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gin = ng.nodes.new("NodeGroupInput")
    gout = ng.nodes.new("NodeGroupOutput")
    flag = ng.nodes.new("GeometryNodeInputNamedAttribute")
    flag.data_type = "BOOLEAN"
    flag.inputs["Name"].default_value = HIDDEN_ATTR
    delete = ng.nodes.new("GeometryNodeDeleteGeometry")
    delete.domain = "FACE"
    delete.mode = "EDGE_FACE"
    size = ng.nodes.new("GeometryNodeAttributeDomainSize")
    size.component = "MESH"
    none = ng.nodes.new("FunctionNodeCompare")
    none.data_type = "INT"
    none.operation = "EQUAL"
    none.inputs[3].default_value = 0  # B of the INT comparison
    switch = ng.nodes.new("GeometryNodeSwitch")
    switch.input_type = "GEOMETRY"  # True (no face left): its unconnected input, an empty geometry
    for node, xy in ((gin, (-600, 0)), (flag, (-600, -150)), (delete, (-350, 0)), (size, (-150, -200)),
                     (none, (50, -200)), (switch, (250, 0)), (gout, (450, 0))):
        node.location = xy
    ng.links.new(gin.outputs[0], delete.inputs["Geometry"])
    ng.links.new(flag.outputs["Attribute"], delete.inputs["Selection"])
    ng.links.new(delete.outputs[0], size.inputs[0])
    ng.links.new(size.outputs["Face Count"], none.inputs[2])  # A of the INT comparison
    ng.links.new(none.outputs[0], switch.inputs["Switch"])
    ng.links.new(delete.outputs[0], switch.inputs["False"])
    ng.links.new(switch.outputs[0], gout.inputs[0])
    ng["procage_hide"] = HIDE_VERSION
    return ng


def ensure_hide_modifier(obj) -> None:
    """Give ``obj`` the modifier that removes the hidden faces of an aged shell (first in the stack) and the
    file its node group. Call outside the frame handler (it adds data): when the grid object is made and
    when a run is set up."""
    mod = obj.modifiers.get(HIDE_MODIFIER)
    if mod is not None and mod.type != "NODES":
        obj.modifiers.remove(mod)
        mod = None
    if mod is None:
        mod = obj.modifiers.new(HIDE_MODIFIER, "NODES")
        if len(obj.modifiers) > 1:
            obj.modifiers.move(len(obj.modifiers) - 1, 0)
    group = hide_group()
    if mod.node_group is not group:
        mod.node_group = group


def hide_ready(obj) -> bool:
    """True when ``obj`` has the :data:`HIDE_MODIFIER` modifier with a hide node group of any version (adds nothing;
    the frame handler shows the plain aged mesh otherwise)."""
    mod = obj.modifiers.get(HIDE_MODIFIER)
    ng = mod.node_group if mod is not None and mod.type == "NODES" else None
    if ng is None or ng.bl_idname != "GeometryNodeTree":
        return False
    version = ng.get("procage_hide")
    return isinstance(version, int) and 1 <= version <= HIDE_VERSION


# ---------------------------------------------------------------------------------------- runs
def get(obj, create: bool = True, prepare: bool = True) -> ObjectRun | None:
    """The current :class:`ObjectRun` of source object ``obj``: reused while its name, parameter hash and
    cache folder stay the same, rebuilt otherwise (``create`` False returns None instead of building).

    A run set up with ``prepare`` also gives the building its :data:`HIDE_MODIFIER` (:func:`ensure_hide_modifier`);
    the frame handler passes ``prepare=False``: it adds no data."""
    key = param_hash(obj)
    folder, temporary = cache_folder(obj)
    cur = _RUNS.get(obj.name)
    if cur is not None and cur.key == key and cur.cache_dir == folder:
        return cur
    if not create:
        return None
    from ...core.run import Run

    pipeline = pipeline_of(obj)
    run = Run(pipeline, pipeline.seed, None, model=source_model(obj), occluders=occluders_of(obj))
    cache = FrameCache(folder, key, run.grid.n)
    if cache.outdated:
        # frames of other parameters are never served: they move aside as a generation (and this parameter
        # set's own earlier frames come back when they were kept)
        reason = cache.status()["reason"]
        moved = cache.switch_generation()
        print(f"ProcAge {obj.name}: cache in {folder} was outdated ({reason}); {moved or 'starting anew'}")
    run.cache = cache
    cur = ObjectRun(obj.name, key, folder, temporary, run)
    _RUNS[obj.name] = cur
    if prepare:
        ensure_hide_modifier(obj)
    return cur


def peek(name: str) -> ObjectRun | None:
    """The run kept for object ``name`` whatever its hash (no checks), or None."""
    return _RUNS.get(name)


def forget(name: str | None = None) -> None:
    """Drop the in-memory run of object ``name`` (of every object when None). The disk cache stays."""
    if name is None:
        _RUNS.clear()
    else:
        _RUNS.pop(name, None)


def _ranges(frames: list[int]) -> str:
    if not frames:
        return ""
    out, start, prev = [], frames[0], frames[0]
    for f in frames[1:]:
        if f == prev + 1:
            prev = f
            continue
        out.append((start, prev))
        start = prev = f
    out.append((start, prev))
    return ", ".join(f"{a}–{b}" if a != b else f"{a}" for a, b in out)


def cache_status(obj) -> dict:
    """The cache status of source object ``obj`` without simulating or changing anything:

    ``{"state": "empty" | "cached" | "outdated" | "error", "frames": [int], "text": str, "folder": str,
    "temporary": bool}``. ``frames`` lists the cached frames from 1 on (frame 0, the initial state, is
    cached too but not counted); ``text`` is what the Cache panel shows, e.g. "frames 1–37 cached"."""
    try:
        folder, temporary = cache_folder(obj)
        key = param_hash(obj)
    except ProcAgeError as exc:
        return {"state": "error", "frames": [], "text": str(exc).splitlines()[0], "folder": "",
                "temporary": False}
    out = {"folder": folder, "temporary": temporary}
    cur = _RUNS.get(obj.name)
    if cur is not None and cur.key == key and cur.cache_dir == folder:
        cache = cur.run.cache
    else:
        man = read_manifest(folder)
        if man is None and not os.path.isfile(os.path.join(folder, MANIFEST)):
            return {**out, "state": "empty", "frames": [], "text": "not cached"}
        if not isinstance(man, dict) or man.get("param_hash") != key:  # unreadable, or other parameters
            return {**out, "state": "outdated", "frames": [], "text": "outdated (parameters changed)"}
        n = man.get("n_points")
        cache = FrameCache(folder, key, int(n)) if isinstance(n, int) and n >= 0 else None
        if cache is None:
            return {**out, "state": "outdated", "frames": [], "text": "outdated (unreadable manifest)"}
    if cache.outdated:
        return {**out, "state": "outdated", "frames": [], "text": "outdated (parameters changed)"}
    frames = [f for f in cache.frames() if f >= 1]
    if not frames:
        return {**out, "state": "empty", "frames": [], "text": "not cached"}
    return {**out, "state": "cached", "frames": frames, "text": f"frames {_ranges(frames)} cached"}
