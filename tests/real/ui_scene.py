"""The real Blender UI for the real tier (tests/real/run.sh): the extension is installed, a building is added with
its grid, baked, and shown in Material Preview with the ProcAge sidebar tab open at one frame.

Run as ``blender --python tests/real/ui_scene.py -- FRAME [PANELS [MODE [MODAL]]]`` under a virtual screen; prints
``PROCAGE READY`` (the screenshot can be taken) and, a few seconds later, ``PROCAGE DRAWN`` once the panels have
been drawn, and every Python error the panels raise goes to the log (the run checks there is none).
PANELS (optional, comma separated) names the node types left expanded; the others are collapsed so the sidebar
shows the panels in one screen ("-": none); MODE is the Display panel's AGED (default) or LAYER, followed by any of
``+NATIVE`` (Bake to Native of frames 1..FRAME after the bake: the viewport shows the native object), ``+de_DE`` (the
interface in German: the ProcAge translations) and ``+PLACE`` (the Place Weak Points tool started as its button
starts it; the run clicks on the wall, and every weak point count is printed as ``PROCAGE weak points: N``) and
``+PAINT`` (Paint Damage as its button runs it, a patch of the front painted: Weight Paint on the grid object).
A weak point is placed on the front wall (an empty at the 3D cursor) before the bake. MODAL (a frame count) replaces
the bake by the modal bake of frames 1..MODAL on a fine grid, started as the Bake button starts it; its progress and
end (ESC keeps the frames done) are printed.
"""

import sys
import traceback

import bpy
import mathutils

ARGS = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
FRAME = int(ARGS[0]) if ARGS else 30
EXPANDED = set(ARGS[1].split(",")) if len(ARGS) > 1 and ARGS[1] != "-" else set()
MODE, *EXTRAS = (ARGS[2] if len(ARGS) > 2 else "AGED").split("+")
MODAL = int(ARGS[3]) if len(ARGS) > 3 else 0  # > 0: no bake in the set-up; the modal bake of 1..MODAL instead
MODAL_CELL = 0.04  # a fine grid, so the modal bake is still running when the screenshot is taken
PACKAGE = "bl_ext.user_default.procage"


def setup():
    import addon_utils

    if addon_utils.check(PACKAGE) != (True, True):
        addon_utils.enable(PACKAGE, default_set=True)
    print("PROCAGE enabled:", addon_utils.check(PACKAGE), flush=True)
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    bpy.ops.procage.add_building(preset="mudbrick_house")
    obj = bpy.context.active_object
    name = obj.name
    bpy.ops.procage.subdivide_grid(**({"cell_size": MODAL_CELL} if MODAL else {}))
    obj = bpy.data.objects[name]
    grid = bpy.data.objects[obj.procage.grid]
    # a weak point placed in the viewport, on the front wall beside the door
    front = min(grid.data.vertices, key=lambda v: (v.co.y, abs(v.co.z - 1.3) + abs(v.co.x - 1.2)))
    bpy.context.scene.cursor.location = obj.matrix_world @ front.co
    bpy.context.view_layer.objects.active = obj
    bpy.ops.procage.weak_point_add(radius=0.45, damage=0.9)
    bpy.context.view_layer.objects.active = obj
    obj.procage.display_mode = MODE
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 60
    if not MODAL:
        bpy.ops.procage.bake(frame_start=1, frame_end=max(FRAME, 1))
    obj = bpy.data.objects[name]
    for node in obj.procage.nodes:
        node.expanded = node.type in EXPANDED
    scene.frame_set(FRAME)
    if "NATIVE" in EXTRAS:
        bpy.context.view_layer.objects.active = obj
        print("PROCAGE native bake:", bpy.ops.procage.bake_native(frame_start=1, frame_end=FRAME), flush=True)
        from bl_ext.user_default.procage.procage_addon.ops import native_bake

        out = native_bake.output_of(bpy.data.objects[name])
        print(f"PROCAGE native: {out.name} frames {tuple(out['procage_native_frames'])}", flush=True)
        obj = out  # active now, standing for the hidden building in the panels
    if "de_DE" in EXTRAS:
        view = bpy.context.preferences.view
        view.language = "de_DE"
        view.use_translate_interface = True
        print(f"PROCAGE language {view.language}: {bpy.app.translations.pgettext_iface('Building')}", flush=True)
    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)  # active but not selected: the panels show it, the viewport draws no outline
    bpy.context.view_layer.objects.active = obj
    return obj


def frame_view(obj):
    """Material Preview, the sidebar open (the run clicks its ProcAge tab: Region.active_panel_category is
    read-only), the building framed from the front left."""
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type != "VIEW_3D":
                continue
            space = area.spaces.active
            space.shading.type = "MATERIAL"
            space.show_region_ui = True
            space.overlay.show_floor = True
            for region in area.regions:
                if region.type == "WINDOW":
                    with bpy.context.temp_override(window=window, area=area, region=region):
                        r3d = space.region_3d
                        r3d.view_rotation = mathutils.Euler((1.15, 0.0, 0.75)).to_quaternion()
                        obj.select_set(True)
                        bpy.ops.view3d.view_selected()
                        obj.select_set(False)
                        r3d.view_distance *= 1.15


def paint(obj):
    """Paint Damage as its button runs it (in the viewport), then weight 1 on a patch of the front wall."""
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                region = next(r for r in area.regions if r.type == "WINDOW")
                with bpy.context.temp_override(window=window, area=area, region=region):
                    print("PROCAGE paint damage:", bpy.ops.procage.paint_damage(), flush=True)
                break
    grid = bpy.data.objects[obj.procage.grid]
    patch = [v.index for v in grid.data.vertices if v.co.y < 0.01 and 2.5 < v.co.x < 4.0 and 0.3 < v.co.z < 2.0]
    grid.vertex_groups["procage_damage"].add(patch, 1.0, "REPLACE")
    grid.data.update()
    print(f"PROCAGE painted {len(patch)} points; mode {bpy.context.mode}", flush=True)


def start():
    try:
        obj = setup()
        if "PAINT" in EXTRAS:
            paint(obj)
        frame_view(obj)
        grid = bpy.data.objects.get(obj.procage.grid)
        print(f"PROCAGE grid hidden in viewport: {grid is None or grid.hide_viewport}; "
              f"frame {bpy.context.scene.frame_current}", flush=True)
        print("PROCAGE READY", flush=True)
        bpy.app.timers.register(drawn, first_interval=8.0)  # counted from the end of the set-up, however long
    except Exception:
        traceback.print_exc()
        print("PROCAGE FAILED", flush=True)
    return None


def start_modal_bake():
    """The Bake button's operator as the UI runs it (INVOKE_DEFAULT: the modal bake with its progress bar)."""
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                with bpy.context.temp_override(window=window, area=area):
                    print("PROCAGE modal bake:", bpy.ops.procage.bake("INVOKE_DEFAULT", frame_start=1,
                                                                     frame_end=MODAL), flush=True)
                bpy.app.timers.register(watch_bake, first_interval=0.5)
                return None
    print("PROCAGE FAILED: no 3D viewport for the modal bake", flush=True)
    return None


_seen = {"running": False}


def watch_bake():
    """Print the bake's progress every second, and once it ends (finished, or stopped by ESC) the cached frames."""
    from bl_ext.user_default.procage.procage_addon.timeline import bake, runtime

    obj = bpy.context.view_layer.objects.active
    prog = bake.progress_of(obj.name)
    if prog is not None:
        _seen["running"] = True
        print(f"PROCAGE baking frame {prog[1]}/{prog[2]}", flush=True)
        return 1.0
    if not _seen["running"]:
        return 0.5
    print(f"PROCAGE bake ended: {runtime.cache_status(obj)['text']}", flush=True)
    return None


def start_place():
    """The Place Weak Points tool as its button starts it (INVOKE_DEFAULT, in the viewport's main region)."""
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type != "VIEW_3D":
                continue
            region = next(r for r in area.regions if r.type == "WINDOW")
            with bpy.context.temp_override(window=window, area=area, region=region):
                print("PROCAGE place tool:", bpy.ops.procage.weak_point_place("INVOKE_DEFAULT"), flush=True)
            bpy.app.timers.register(watch_weak_points, first_interval=0.5)
            return None
    print("PROCAGE FAILED: no 3D viewport for the place tool", flush=True)
    return None


_count = {"n": -1}


def watch_weak_points():
    """Print the number of weak point empties whenever it changes."""
    n = sum(1 for ob in bpy.data.objects
            if getattr(ob, "procage", None) is not None and ob.procage.role == "WEAK_POINT")
    if n != _count["n"]:
        _count["n"] = n
        print(f"PROCAGE weak points: {n}", flush=True)
    return 0.5


def drawn():
    print("PROCAGE DRAWN", flush=True)
    return None


bpy.app.timers.register(start, first_interval=1.0)
if MODAL:
    bpy.app.timers.register(start_modal_bake, first_interval=8.0)
if "PLACE" in EXTRAS:
    bpy.app.timers.register(start_place, first_interval=8.0)
