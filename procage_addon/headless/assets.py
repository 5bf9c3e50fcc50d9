"""The presets as an asset library (``make assets``): one .blend holding every building preset and every scenario
preset as an object asset with a rendered thumbnail, and its catalogue file.

- A building preset (``presets/buildings/*.toml``) becomes its building with the matching aging stack, in the
  catalogue :data:`BUILDINGS`; its thumbnail shows it new.
- A scenario preset (``presets/scenarios/*.toml``) becomes the scenario's building with the scenario's whole stack, in
  :data:`SCENARIOS`; its thumbnail shows it aged at the scenario's last frame (at most :data:`THUMB_FRAMES`), rendered
  from a copy that is then removed: the asset itself has no grid object, cache or aged mesh.

Add the folder in Preferences › File Paths › Asset Libraries and drag an asset into the viewport (Append): the
building arrives with its stack, ready for Subdivide Grid and Bake. Thumbnails are Cycles renders (CPU) written into
each asset's preview. Catalogue ids are fixed (uuid5 of their paths), so a library made again keeps them.
"""

from __future__ import annotations

import os
import tempfile
import uuid

import bpy
import numpy as np

from ...core.presets import list_presets, load_building, load_scenario, preset_path
from ...core.stacks import AUTO_SCENARIO
from .. import bridge
from ..ops import building as ops_building
from ..ops import sim as ops_sim
from ..timeline import bake, runtime
from . import render

LIBRARY = "procage_presets.blend"
CATALOGUE_FILE = "blender_assets.cats.txt"
BUILDINGS = "ProcAge/Buildings"
SCENARIOS = "ProcAge/Scenarios"
THUMB_FRAMES = 40
"""Last frame a scenario's thumbnail is aged to (the scenario's own ``frames`` when fewer)."""
_NAMESPACE = uuid.UUID("5a1d5c4e-6b1f-4f7e-9a57-70726f636167")


def catalogue_id(path: str) -> str:
    """The fixed catalogue UUID (text) of catalogue ``path``."""
    return str(uuid.uuid5(_NAMESPACE, path))


def write_catalogues(folder: str) -> str:
    """Write the catalogue definition file of :data:`BUILDINGS` and :data:`SCENARIOS` into ``folder``."""
    path = os.path.join(folder, CATALOGUE_FILE)
    lines = ["# Asset catalogues of the ProcAge presets (written by `make assets`).", "VERSION 1", ""]
    lines += [f"{catalogue_id(p)}:{p}:{p.replace('/', '-')}" for p in (BUILDINGS, SCENARIOS)]
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


def _mark(obj, catalogue: str, description: str, tags: tuple[str, ...]) -> None:
    obj.asset_mark()
    data = obj.asset_data
    data.catalog_id = catalogue_id(catalogue)
    data.description = description
    data.author = "ProcAge"
    for t in tags:
        data.tags.new(t, skip_if_exists=True)


def set_preview(obj, png: str) -> None:
    """Make the image ``png`` the preview (thumbnail) of ``obj``."""
    img = bpy.data.images.load(png, check_existing=False)
    try:
        w, h = img.size
        pixels = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(img)
    preview = obj.preview_ensure()
    preview.image_size = (w, h)
    preview.image_pixels_float.foreach_set(pixels)


def _thumbnail(context, objs, png: str, size: int, samples: int) -> str:
    scene = context.scene
    shown = {ob.name for ob in objs}
    for ob in scene.objects:
        if ob.type == "MESH" and ob.name != render.GROUND:
            ob.hide_render = ob.name not in shown
    render.configure_cycles(scene, size, size, samples)
    if scene.world is None or not any(ob.type == "LIGHT" for ob in scene.objects):
        render.setup_lighting(scene)
    render.add_ground(scene, objs)
    render.frame_camera(scene, objs)
    return render.render_png(scene, png)


def _scenario_building(context, name: str, object_name: str):
    """A building with the whole stack of scenario preset ``name`` (as the batch's default building)."""
    pipeline = load_scenario(preset_path("scenarios", name))
    return ops_building.create_building(context, pipeline, object_name, name)


def _remove(obj) -> None:
    grid = runtime.grid_object(obj)
    for ob in (grid, obj):
        if ob is not None:
            me = ob.data
            bpy.data.objects.remove(ob)
            if me is not None and me.users == 0:
                bpy.data.meshes.remove(me)


def build_library(folder: str, size: int = 128, samples: int = 16, only: tuple[str, ...] | None = None,
                  frames: int | None = None, say=print) -> str:
    """Write the asset library into ``folder`` (:data:`LIBRARY` and :data:`CATALOGUE_FILE`); returns the .blend's
    path. ``only``: the preset names to include (default: all); ``frames``: the frame scenario thumbnails are aged
    to (default: the scenario's ``frames``, at most :data:`THUMB_FRAMES`); ``size`` and ``samples``: the renders'."""
    folder = os.path.abspath(folder)
    os.makedirs(folder, exist_ok=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    context = bpy.context
    made = []
    with tempfile.TemporaryDirectory(prefix="procage-assets-") as work:
        for name in list_presets("buildings"):
            if only is not None and name not in only:
                continue
            path = preset_path("buildings", name)
            pipeline = load_building(path)
            obj = ops_building.create_building(context, pipeline, name, name, None, AUTO_SCENARIO, path)
            _mark(obj, BUILDINGS, str(pipeline.settings.get("description", name)), ("ProcAge", "building"))
            set_preview(obj, _thumbnail(context, [obj], os.path.join(work, f"b_{name}.png"), size, samples))
            made.append(obj.name)
            say(f"asset {obj.name} (building)")
        for name in list_presets("scenarios"):
            if only is not None and name not in only:
                continue
            pipeline = load_scenario(preset_path("scenarios", name))
            last = min(int(pipeline.settings.get("frames", THUMB_FRAMES)), THUMB_FRAMES) if frames is None else frames
            aged = _scenario_building(context, name, f"{name} thumbnail")
            bridge.write_mesh(ops_sim.ensure_grid_object(context, aged).data, runtime.get(aged).run.grid.mesh)
            bake.bake_frames(aged, 1, last, say=None)
            context.scene.frame_set(last)
            png = _thumbnail(context, [aged], os.path.join(work, f"s_{name}.png"), size, samples)
            runtime.forget(aged.name)
            _remove(aged)
            context.scene.frame_set(1)
            obj = _scenario_building(context, name, name)
            _mark(obj, SCENARIOS, str(pipeline.settings.get("description", name)), ("ProcAge", "scenario"))
            set_preview(obj, png)
            made.append(obj.name)
            say(f"asset {obj.name} (scenario, thumbnail at frame {last})")
    for ob in list(context.scene.objects):  # the render set-up goes; the assets stay, visible in renders
        if ob.name in made:
            ob.hide_render = False
        elif ob.name in (render.CAMERA, render.SUN, render.GROUND):
            bpy.data.objects.remove(ob)
    write_catalogues(folder)
    out = os.path.join(folder, LIBRARY)
    bpy.ops.wm.save_as_mainfile(filepath=out, compress=True)
    say(f"{len(made)} assets in {out}")
    return out
