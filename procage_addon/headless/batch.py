"""Headless batch: age every ProcAge building of a .blend (or the default building), render, export.

Inside Blender::

    blender -b scene.blend -P procage_addon/batch.py -- [--frames A-B] [--render DIR] [--export FILE]

Through the ``bpy`` module::

    python procage_addon/batch.py --blend scene.blend [--frames A-B] [--render DIR] [--export FILE]
    python procage_addon/batch.py --demo out

- Every building of the scene with a grid node is baked over the frames (``A-B``, or ``N`` for 1–N;
  default: the scene's frame range), each frame printed as it is simulated; the cache goes to the
  usual ``//procage_cache/<object>/`` folder (a temporary folder for an unsaved file, said so).
- Without ``--blend`` (and with no ProcAge object in the open file) the default building is made:
  the mudbrick house with the ``general_degradation`` scenario (``--scenario`` picks another).
  Without a file the batch starts from an empty scene (no startup cube) and adds a sun, a sky and a camera
  framing the buildings.
- ``--building FILE[#ID]`` ages that building instead: a TOML building preset, or a CityJSON (``#ID``: one
  CityObject), OBJ or PLY file made ageable with the scenario fitted to its symbols (as
  ``python -m core simulate --building`` does).
- A frame that fails (its simulation or its aging) ends the batch with the frame and the cause on stderr and
  exit code 2 when the cause is the input's (a ProcAgeError), 1 for an internal error; a failed frame is never
  rendered or exported.
- ``--render DIR`` renders every frame of the range with Cycles on the CPU to ``DIR/frame_NNNN.png``
  (a camera, sun and sky are added when the scene has none).
- ``--export FILE`` writes the aged buildings and their grids: USD (``.usd``, ``.usda``, ``.usdc``) over the
  whole frame range as time samples (the layers as primvars; one frame when the range is one frame), glTF
  (``.glb``, ``.gltf``; attributes as ``_RAIN``, ``_COMPOSITE`` …) at the last frame; ``--export DIR/`` (a
  folder) writes the aged mesh of every frame as PLY (``<building>_NNNN.ply``, per-face ``symbol``), for a
  Blender without the USD exporter. A Blender without the exporter a file needs exits 2 saying so
  (``headless/export.py``).
- ``--bake-native`` bakes the aged frames of the range into Blender's own data (``ops/native_bake.py``: a mesh
  per frame and a Geometry Nodes object showing the frame's one), so that the file saved with ``--save`` plays
  back and renders without the extension.
- ``--save FILE`` saves the .blend afterwards (pipeline, parameters and cache link are kept).
- ``--assets OUTDIR`` (``make assets``): the building and scenario presets as an asset library with rendered
  thumbnails (``headless/assets.py``).
- ``--demo OUTDIR`` (``make demo``): builds the mudbrick house and renders it, ages it over 60 frames
  with ``general_degradation`` (or ``--scenario``: ``make demo`` also runs ``weathering_marks``), bakes the
  cache, renders frames 0, 30 and 60 and writes ``stats.json`` and the plot ``curves.png`` (when matplotlib
  is installed).

``procage_addon/batch.py`` is the entry that runs this as a script; this module is its implementation.
"""

from __future__ import annotations

import argparse
import os
import time

import bpy

from ...core.presets import MAX_FRAMES
from .. import bridge
from ..ops import building as ops_building
from ..ops import sim as ops_sim
from ..timeline import bake, handlers, runtime
from ..ui import props
from . import export, render

DEFAULT_SCENARIO = "general_degradation"

DEMO_VIEWS = {"weathering_marks": (
    ("", {"azimuth_deg": -140.0, "elevation_deg": 16.0, "lens_mm": 50.0, "margin": 0.9}),
    ("_sw", {"azimuth_deg": -48.0, "elevation_deg": 12.0, "lens_mm": 55.0, "margin": 0.85}))}
"""Cameras of the demo renders per scenario: (file name suffix, render.frame_camera's arguments) per view; one
default view otherwise. The weathering marks are seen from the north-west (the moss of the shaded north wall,
the streaks under the west window) and from the south-west (the streaks under the windows and the holes)."""
DEMO_LIGHT = {"weathering_marks": {"sun_strength": 2.2, "sky_strength": 0.12}}
"""Sun and sky of the demo renders per scenario (render.setup_lighting's arguments): the walls in the sun's
shadow are lit by the sky, the sunlit plaster is not washed out, so the marks show on both."""


# ---------------------------------------------------------------------------------------- helpers
def parse_frames(text: str | None) -> tuple[int, int] | None:
    """``"A-B"`` → (A, B); ``"N"`` → (1, N); None → None. Raises ValueError for anything else."""
    if text is None:
        return None
    t = text.replace("–", "-").strip()
    try:
        if "-" in t[1:]:
            a, b = t.split("-", 1) if not t.startswith("-") else (t, "")
            first, last = int(a), int(b)
        else:
            first, last = 1, int(t)
    except ValueError:
        raise ValueError(f"--frames {text!r}: expected A-B (e.g. 1-60) or N") from None
    if first < 0 or last < first or last > MAX_FRAMES:
        raise ValueError(f"--frames {text!r}: expected 0 <= A <= B <= {MAX_FRAMES}")
    return first, last


def make_default_building(context, scenario: str = DEFAULT_SCENARIO, name: str | None = None,
                          cell_size: float | None = None):
    """The default building: a scenario's pipeline (building + grid, semantics, simulation, aging nodes)
    on a new building object (``cell_size`` overrides the grid node's). Returns the building; its grid
    object is made by :func:`ensure_grid`."""
    from ...core.presets import load_scenario, preset_path

    pipeline = load_scenario(preset_path("scenarios", scenario))
    obj = ops_building.create_building(context, pipeline, name or pipeline.name or scenario, scenario)
    if cell_size is not None:
        item = next((i for i in obj.procage.nodes if i.type == "subdivide_grid"), None)
        if item is None:
            raise ValueError(f"scenario {scenario!r} has no subdivide_grid node to set the cell size of")
        props.node_params(item).cell_size = float(cell_size)
    return obj


def _set_cell_size(obj, cell_size: float | None, what: str) -> None:
    if cell_size is None:
        return
    item = next((i for i in obj.procage.nodes if i.type == "subdivide_grid"), None)
    if item is None:
        raise ValueError(f"{what} has no subdivide_grid node to set the cell size of")
    props.node_params(item).cell_size = float(cell_size)


def _scenario_path(scenario: str) -> str:
    from ...core.presets import preset_path

    return scenario if scenario.lower().endswith(".toml") else preset_path("scenarios", scenario)


def make_file_building(context, ref: str, scenario: str = DEFAULT_SCENARIO, cell_size: float | None = None):
    """A building object for ``--building FILE[#ID]``: a TOML building preset gets the stack Add Building gives
    it (``scenario``'s aging nodes); a CityJSON, OBJ or PLY building (``core.importers.building``) becomes a mesh
    made ageable as Make Ageable does it — one symbol-table row per symbol the importer gave, the unaged copy kept
    as the model — with the scenario fitted to its symbols by :func:`core.fit.fit_to_symbols`, the same nodes
    ``python -m core simulate --building`` runs (the neighbours of a CityJSON building do not block rain here).
    Returns the building, selected and active; raises ProcAgeError (exit 2) for a bad file."""
    from ...core.errors import Problem, ProblemList
    from ...core.fit import fit_to_symbols
    from ...core.importers.building import load_mesh_building
    from ...core.importers.refs import is_mesh_file, split_reference
    from ...core.presets import load_building, load_scenario
    from ...core.scenario import scenario_nodes
    from ..ops import ageable
    from ..ui import listeners

    path, oid = split_reference(ref)
    if not os.path.isfile(path):
        raise ProblemList([Problem("--building", "", ref, "an existing building file (.toml, .json, .obj or .ply)")])
    if not is_mesh_file(ref):
        obj = ops_building.create_building(context, load_building(path), os.path.splitext(os.path.basename(path))[0],
                                           scenario=scenario, building_path=os.path.abspath(path))
        _set_cell_size(obj, cell_size, f"--building {ref}")
        return obj
    mesh = load_mesh_building(ref).model.mesh
    name = oid or os.path.splitext(os.path.basename(path))[0]
    me = bpy.data.meshes.new(name)
    bridge.write_mesh(me, mesh)
    obj = bpy.data.objects.new(name, me)
    coll = context.collection if context.collection is not None else context.scene.collection
    coll.objects.link(obj)
    for other in context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    st = obj.procage
    with listeners.suspended():  # the table maps the importer's symbol attribute, row by row
        st.map_source = "ATTRIBUTE"
        st.map_attribute = bridge.SYMBOL_ATTR
    ageable.refresh_map(obj)
    with listeners.suspended():
        for row in st.symbol_map:
            row.symbol = mesh.symbols[int(row.name)]
    ageable.make_ageable(obj, scenario if not scenario.lower().endswith(".toml") else "")
    full = load_scenario(_scenario_path(scenario))
    from ...core.schema import Pipeline

    own = Pipeline(scenario_nodes(full), full.name, full.seed, full.settings)
    fitted, notes = fit_to_symbols(own, mesh.symbol_counts())
    props.load_pipeline(obj, fitted, full.name)
    _set_cell_size(obj, cell_size, f"scenario {scenario!r}")
    props.notify(obj, None)
    for line in notes:
        print(f"note: {line}", flush=True)
    return obj


def ensure_grid(context, obj) -> None:
    """Create the grid object of a building whose stack has a grid node but no grid object yet."""
    if runtime.grid_object(obj) is None:
        orun = runtime.get(obj)
        grid_obj = ops_sim.ensure_grid_object(context, obj)
        bridge.write_mesh(grid_obj.data, orun.run.grid.mesh)


def sources(context) -> list:
    """The buildings of the current scene that can be aged (their stack has a grid node)."""
    return [ob for ob in context.scene.objects if runtime.is_source(ob) and ob.name in bpy.data.objects]


def setup_render(context, objects, width: int, height: int, samples: int, ground: bool = True) -> None:
    """Cycles CPU settings; camera, sun and sky only when the scene lacks them."""
    scene = context.scene
    render.configure_cycles(scene, width, height, samples)
    has_light = any(ob.type == "LIGHT" for ob in scene.objects)
    if not has_light or scene.world is None:
        render.setup_lighting(scene)
        if ground:
            render.add_ground(scene, objects)
    if scene.camera is None or scene.camera.name == render.CAMERA:
        render.frame_camera(scene, objects)


# ---------------------------------------------------------------------------------------- the batch
def age_all(context, frames: tuple[int, int] | None, say=print) -> tuple[list, tuple[int, int]]:
    """Bake every source building of the scene over ``frames`` (default: the scene's range)."""
    objs = sources(context)
    if not objs:
        raise RuntimeError("no ProcAge building with a grid node in this scene")
    scene = context.scene
    if frames is None:
        frames = (handlers.sim_frame(objs[0], scene.frame_start), handlers.sim_frame(objs[0], scene.frame_end))
    first, last = frames
    for ob in objs:
        ensure_grid(context, ob)
        runtime.get(ob)
        note = runtime.notice(ob)
        if note:
            say(f"note: {note}")
        bake.bake_frames(ob, max(first, 1), last, say=say)
    return objs, frames


def stage_scene(context, objects) -> None:
    """A light (sun and sky) and a camera framing ``objects``, for a batch that started from an empty scene."""
    scene = context.scene
    if not any(ob.type == "LIGHT" for ob in scene.objects):
        render.setup_lighting(scene)
    if scene.camera is None or scene.camera.name == render.CAMERA:
        render.frame_camera(scene, objects)


def show(scene, names: list[str], frame: int) -> None:
    """Go to simulation ``frame`` of the buildings ``names`` (the frame handler shows it); raises the
    :class:`FrameError` of a building whose frame failed, so a failed frame is never rendered or exported as
    that frame."""
    scene.frame_set(frame + handlers.frame_offset(bpy.data.objects[names[0]]))
    for name in names:
        failure = handlers.last_failure(name)
        if failure is not None:
            raise failure


def exit_code(exc: BaseException) -> int:
    """The batch's exit code for ``exc`` (docs/DEVELOPING.md, "Contracts"): 2 for a user error (a
    ProcAgeError, or a frame that failed because of one), 1 for an internal error."""
    from ...core.errors import FrameError, ProcAgeError

    if isinstance(exc, FrameError):
        return 2 if exc.user_error else 1
    return 2 if isinstance(exc, ProcAgeError) else 1


def _check_render_folder(ap, folder: str, frames, overwrite: bool) -> None:
    """Refuse (exit 2) a --render folder that is a file, or that holds frame images of the range unless
    ``overwrite``: an earlier render is never replaced by surprise."""
    if os.path.exists(folder) and not os.path.isdir(folder):
        ap.error(f"--render {folder}: a file, not a folder")
    if overwrite or not os.path.isdir(folder):
        return
    taken = sorted(n for n in os.listdir(folder) if n.startswith("frame_") and n.endswith(".png"))
    if frames is not None:
        wanted = {f"frame_{f:04d}.png" for f in range(frames[0], frames[1] + 1)}
        taken = [n for n in taken if n in wanted]
    if taken:
        ap.error(f"--render {folder}: {len(taken)} frame image(s) already there ({taken[0]} …): pass --overwrite "
                 "to replace them, or render to another folder")


def main(argv: list[str] | None = None) -> int:
    """The batch command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="batch.py", description="Age ProcAge buildings headless.")
    ap.add_argument("--blend", help="the .blend to open (bpy module mode; blender -b opens it itself)")
    ap.add_argument("--frames", help="A-B or N (1-N); default: the scene's frame range")
    ap.add_argument("--render", metavar="DIR", help="render every frame to DIR/frame_NNNN.png with Cycles")
    ap.add_argument("--overwrite", action="store_true", help="let --render replace frame images already in DIR")
    ap.add_argument("--export", metavar="FILE", help="export the last frame to .glb/.gltf/.usd/.usda/.usdc")
    ap.add_argument("--bake-native", action="store_true",
                    help="bake the aged frames into Blender data (the saved file plays back without ProcAge)")
    ap.add_argument("--save", metavar="FILE", help="save the .blend afterwards")
    ap.add_argument("--building", metavar="FILE[#ID]",
                    help="age this building: a TOML preset, a CityJSON (#ID: one of its objects), OBJ or PLY file")
    ap.add_argument("--scenario", default=DEFAULT_SCENARIO, help="scenario of the default building")
    ap.add_argument("--cell-size", type=float, help="grid cell size (metres) of the default building")
    ap.add_argument("--resolution", default="640x480", help="render size WxH")
    ap.add_argument("--samples", type=int, default=32, help="Cycles samples")
    ap.add_argument("--demo", metavar="OUTDIR", help="the README demo: house, aging, renders, stats, plot")
    ap.add_argument("--assets", metavar="OUTDIR", help="the presets as an asset library with thumbnails (make assets)")
    args = ap.parse_args(argv)
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
        frames = parse_frames(args.frames)
    except ValueError as exc:
        ap.error(str(exc))
    if args.render:
        _check_render_folder(ap, args.render, frames, args.overwrite)
    if args.export:
        export.check_target(args.export)  # a format this Blender cannot write is refused before any work
    if args.assets:
        from . import assets

        assets.build_library(args.assets, samples=args.samples)
        return 0
    if args.demo:
        return demo(args.demo, frames[1] if frames else 60, width, height, args.samples, args.scenario)

    if args.blend:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(args.blend))
    empty = not args.blend and not bpy.data.filepath
    if empty:  # no file: an empty scene (no startup cube), a camera and a light are added for the building
        bpy.ops.wm.read_homefile(use_empty=True)
    context = bpy.context
    if args.building:
        make_file_building(context, args.building, args.scenario, args.cell_size)
    elif not sources(context):
        if args.blend or bpy.data.filepath:
            print(f"no ProcAge building with a grid in {bpy.data.filepath}: adding the default building")
        make_default_building(context, args.scenario, cell_size=args.cell_size)
    t0 = time.perf_counter()
    objs, (first, last) = age_all(context, frames, say=lambda line: print(line, flush=True))
    names = [o.name for o in objs]
    scene = context.scene
    if empty:
        stage_scene(context, [bpy.data.objects[n] for n in names])
    if args.render:
        setup_render(context, [bpy.data.objects[n] for n in names], width, height, args.samples)
        for f in range(first, last + 1):
            show(scene, names, f)
            out = render.render_png(scene, os.path.join(args.render, f"frame_{f:04d}.png"))
            print(f"rendered frame {f}: {out}", flush=True)
    if args.export:
        objs = [bpy.data.objects[n] for n in names]
        if export.is_sequence(args.export):
            outs = export.export_sequence(objs, (first, last), args.export)
            print(f"exported frames {first}–{last}: {len(outs)} PLY files in {os.path.abspath(args.export)}",
                  flush=True)
        elif export.is_usd(args.export) and last > first:
            out = export.export_animation(context, objs, (first, last), args.export)
            print(f"exported frames {first}–{last} as USD time samples: {out}", flush=True)
        else:
            show(scene, names, last)
            out = export.export_frame(context, objs, args.export)
            print(f"exported frame {last}: {out}", flush=True)
    if args.bake_native:
        from ..ops import native_bake

        for n in names:
            native_bake.bake_native(context, bpy.data.objects[n], max(first, 1), last,
                                    say=lambda line: print(line, flush=True))
    if args.save:
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.save))
        print(f"saved {os.path.abspath(args.save)}")
    print(f"aged {', '.join(names)} over frames {first}–{last} in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


def demo(outdir: str, frames: int = 60, width: int = 640, height: int = 480, samples: int = 32,
         scenario: str = DEFAULT_SCENARIO) -> int:
    """``make demo``: the mudbrick house generated and rendered, aged, baked, rendered at 0, frames/2 and
    frames; ``stats.json`` and ``curves.png`` beside them. Everything goes to ``outdir``."""
    from ...core.atomic import write_json_atomic
    from ...core.cli.plots import plot_stats
    from ...core.run import frame_stats

    outdir = os.path.abspath(outdir)
    os.makedirs(outdir, exist_ok=True)
    t_all = time.perf_counter()
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0  # no demo.blend1 backups
    context = bpy.context
    scene = context.scene
    scene.frame_start, scene.frame_end = 0, frames
    scene.frame_current = 0
    obj = make_default_building(context, scenario)
    name = obj.name
    # save first so that the cache lives beside the .blend: OUTDIR/procage_cache/<name>/
    blend = os.path.join(outdir, "demo.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    obj = bpy.data.objects[name]
    setup_render(context, [obj], width, height, samples)
    key = os.path.splitext(os.path.basename(scenario))[0]
    views = DEMO_VIEWS.get(key, (("", None),))
    if views[0][1]:
        render.frame_camera(scene, [obj], **views[0][1])
    if key in DEMO_LIGHT:
        render.setup_lighting(scene, **DEMO_LIGHT[key])
    house = render.render_png(scene, os.path.join(outdir, "house.png"))
    print(f"rendered the generated house: {house}", flush=True)

    ensure_grid(context, bpy.data.objects[name])
    obj = bpy.data.objects[name]
    orun = runtime.get(obj)
    print(f"{name}: {orun.run.grid.n:,} grid points at {orun.run.grid.cell_size:g} m; cache {orun.cache_dir}",
          flush=True)
    bake.bake_frames(obj, 1, frames, say=lambda line: print(line, flush=True))
    run = orun.run
    stats = {"scenario": run.pipeline.name, "seed": run.seed, "cell_size": run.grid.cell_size,
             "points": run.grid.n, "frames": []}
    for f in range(1, frames + 1):
        stats["frames"].append({"frame": f, **frame_stats(run.grid, run.state(f))})
    write_json_atomic(os.path.join(outdir, "stats.json"), stats)
    if plot_stats(stats, os.path.join(outdir, "curves.png")):
        print(f"wrote {os.path.join(outdir, 'curves.png')}")
    else:
        print("note: the plot needs matplotlib (pip install matplotlib); curves.png not written")
    outs = []
    for f in sorted({0, frames // 2, frames}):
        show(scene, [name], f)
        for suffix, view in views:
            if view:
                render.frame_camera(scene, [bpy.data.objects[name]], **view)
            outs.append(render.render_png(scene, os.path.join(outdir, f"aged_{f:03d}{suffix}.png")))
            a = stats["frames"][f - 1]["all"] if f >= 1 else None
            extra = f" (destroyed {a['destroyed']:.3f}, composite {a['composite']:.3f})" if a else ""
            print(f"rendered frame {f}: {outs[-1]}{extra}", flush=True)
    bpy.ops.wm.save_mainfile()
    print(f"demo done in {time.perf_counter() - t_all:.0f} s: {', '.join(os.path.basename(p) for p in outs)}, "
          f"stats.json in {outdir}", flush=True)
    return 0
