"""Exports of the aged buildings: one frame (glTF or USD), the baked frame range as USD time samples, or a folder
of PLY files, one per building and frame.

- :func:`export_frame`: the buildings and their grids at the current frame; glTF keeps the layers as ``_RAIN``,
  ``_COMPOSITE`` … (it drops attributes not starting with "_"), USD as primvars.
- :func:`export_animation`: USD with ``export_animation``: the exporter steps the scene through the frames, the frame
  handler shows each baked frame, so points, faces and the layer primvars are written as time samples.
- :func:`export_sequence`: ``DIR/<building>_NNNN.ply`` per frame, the aged model of the frame's cached state
  (debris included) with per-face ``symbol``, as ``python -m core simulate --aged`` writes it.

The USD and glTF exporters are optional parts of a Blender build (Debian's 4.3 has no USD): a missing one is a
ProcAgeError naming it and the alternatives (exit 2), never a traceback.
"""

from __future__ import annotations

import os

import bpy
import numpy as np

from ...core.errors import ProcAgeError
from ...core.state import LAYERS
from ..timeline import handlers, runtime

USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
GLTF_SUFFIXES = (".glb", ".gltf")
EXPORT_MODIFIER = "ProcAge Export"
EXPORTERS = {"usd": ("wm", "usd_export"), "gltf": ("export_scene", "gltf")}


def is_sequence(path: str) -> bool:
    """True for a folder target (ends with a separator, is a folder, or has no suffix): a PLY per frame."""
    return path.endswith(("/", os.sep)) or os.path.isdir(path) or not os.path.splitext(path)[1]


def is_usd(path: str) -> bool:
    """True for a USD file name."""
    return os.path.splitext(path)[1].lower() in USD_SUFFIXES


def has_exporter(kind: str) -> bool:
    """True when the running Blender has the exporter ``kind`` ("usd" or "gltf")."""
    mod, name = EXPORTERS[kind]
    try:
        getattr(getattr(bpy.ops, mod), name).get_rna_type()
    except (KeyError, AttributeError):
        return False
    return True


def _need(kind: str, path: str) -> None:
    if not has_exporter(kind):
        mod, name = EXPORTERS[kind]
        raise ProcAgeError(f"--export {path}: this Blender ({bpy.app.version_string}) has no "
                           f"{'USD' if kind == 'usd' else 'glTF'} exporter (bpy.ops.{mod}.{name}); export a mesh "
                           f"sequence instead (--export DIR/: one PLY per frame)"
                           + (" or glTF (.glb, one frame)" if kind == "usd" and has_exporter("gltf") else ""))


def check_target(path: str) -> None:
    """Refuse (ProcAgeError) an export target this Blender cannot write, before anything is aged: a suffix no
    exporter takes, or a missing exporter."""
    if is_sequence(path):
        return
    ext = os.path.splitext(path)[1].lower()
    if ext not in GLTF_SUFFIXES + USD_SUFFIXES:
        raise ProcAgeError(f"--export {path}: expected a .glb, .gltf, .usd, .usda or .usdc file, or a folder/")
    _need("usd" if ext in USD_SUFFIXES else "gltf", path)


def _with_grids(objects) -> list:
    chosen = []
    for ob in objects:
        chosen.append(ob)
        g = runtime.grid_object(ob)
        if g is not None:
            chosen.append(g)
    return chosen


class _Selected:
    """Select exactly ``objects`` (grids hidden for the aged look shown while the exporter runs)."""

    def __init__(self, context, objects):
        self.context, self.objects = context, objects

    def __enter__(self):
        self.hidden = [ob for ob in self.objects if ob.hide_viewport]
        for ob in self.hidden:
            ob.hide_viewport = False
        for ob in self.context.view_layer.objects:
            ob.select_set(ob in self.objects)
        return self

    def __exit__(self, *exc):
        for ob in self.hidden:
            ob.hide_viewport = True


def _usd(path: str, animation: bool) -> None:
    known = {p.identifier for p in bpy.ops.wm.usd_export.get_rna_type().properties}
    kw = {"selected_objects_only": True, "export_materials": True, "export_animation": animation,
          "evaluation_mode": "VIEWPORT"}  # grids are hidden in renders; RENDER mode would drop them
    bpy.ops.wm.usd_export(filepath=path, **{k: v for k, v in kw.items() if k in known})


def _gltf(chosen, path: str, ext: str) -> None:
    added: list[tuple] = []
    try:
        for ob in chosen:  # glTF keeps only application attributes whose names start with "_"
            me = ob.data
            for name in LAYERS:
                a = me.attributes.get(name)
                if a is None or a.domain != "POINT":
                    continue
                vals = np.empty(len(me.vertices), np.float32)
                a.data.foreach_get("value", vals)
                tmp = me.attributes.get("_" + name) or me.attributes.new("_" + name, "FLOAT", "POINT")
                tmp.data.foreach_set("value", vals)
                added.append((me.name, "_" + name))
        bpy.ops.export_scene.gltf(filepath=path, export_format="GLB" if ext == ".glb" else "GLTF_SEPARATE",
                                  use_selection=True, export_attributes=True, export_apply=True)
    finally:
        for me_name, attr in added:
            me = bpy.data.meshes.get(me_name)
            if me is not None and me.attributes.get(attr) is not None:
                me.attributes.remove(me.attributes[attr])


def export_frame(context, objects, path: str) -> str:
    """Export ``objects`` (and their grids) at the current frame to glTF or USD, with the attributes."""
    path = os.path.abspath(path)
    ext = os.path.splitext(path)[1].lower()
    check_target(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    chosen = _with_grids(objects)
    with _Selected(context, chosen):
        if ext in GLTF_SUFFIXES:
            _gltf(chosen, path, ext)
        else:
            _usd(path, animation=False)
    if not os.path.isfile(path):
        raise RuntimeError(f"export wrote no file at {path}")
    return path


def export_animation(context, objects, frames: tuple[int, int], path: str) -> str:
    """Export ``objects`` (and their grids) over the simulation ``frames`` (first, last) as USD with time samples.
    The frames must be baked (the exporter's frame changes load them from the cache); the scene's frame range
    is set to them for the export and restored."""
    path = os.path.abspath(path)
    if not is_usd(path):
        raise ProcAgeError(f"--export {path}: an animation is exported as USD (.usd, .usda, .usdc)")
    _need("usd", path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    scene = context.scene
    offset = handlers.frame_offset(objects[0])
    saved = scene.frame_start, scene.frame_end, scene.frame_current
    scene.frame_start, scene.frame_end = frames[0] + offset, frames[1] + offset
    chosen = _with_grids(objects)
    # the exporter samples a mesh per frame only when something evaluates it (a modifier): the grids get a
    # pass-through one (the hide group; a grid has no hidden faces) while it runs, so their layers are sampled too
    added = []
    for ob in chosen:
        if ob.type == "MESH" and not ob.modifiers:
            mod = ob.modifiers.new(EXPORT_MODIFIER, "NODES")
            mod.node_group = runtime.hide_group()
            added.append(ob.name)
    try:
        with _Selected(context, chosen):
            _usd(path, animation=True)
    finally:
        for name in added:
            ob = bpy.data.objects.get(name)
            mod = ob.modifiers.get(EXPORT_MODIFIER) if ob is not None else None
            if mod is not None:
                ob.modifiers.remove(mod)
        scene.frame_start, scene.frame_end = saved[0], saved[1]
        scene.frame_set(saved[2])
    for ob in objects:
        failure = handlers.last_failure(ob.name)
        if failure is not None:
            raise failure
    if not os.path.isfile(path):
        raise RuntimeError(f"export wrote no file at {path}")
    return path


def _file_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip() or "building"


def export_sequence(objects, frames: tuple[int, int], folder: str) -> list[str]:
    """Write the aged model of every building of ``objects`` at every simulation frame of ``frames`` to
    ``folder/<building>_NNNN.ply`` (in the building's own coordinates, debris included, per-face ``symbol``);
    returns the paths."""
    from ...core.aging import age_model
    from ...core.mesh import merge
    from ...core.meshio import write_ply
    from ..timeline import aged

    folder = os.path.abspath(folder)
    os.makedirs(folder, exist_ok=True)
    out = []
    for ob in objects:
        orun = runtime.get(ob)
        run = orun.run
        plan = aged.aging_plan(orun)
        for f in range(frames[0], frames[1] + 1):
            state = run.state(f)
            model = age_model(run.model, run.grid, state, run.pipeline.stage("aging"), frame=f, seed=run.seed,
                              plan=plan)
            parts = [model.mesh] + ([model.debris] if model.debris.n_faces else [])
            path = os.path.join(folder, f"{_file_name(ob.name)}_{f:04d}.ply")
            write_ply(path, merge(parts))
            out.append(path)
    return out
