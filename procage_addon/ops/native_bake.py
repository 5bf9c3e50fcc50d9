"""Bake to native: the aged frames of a building's frame range as Blender's own data, so that the .blend plays back
and renders where the extension is not installed (a render farm).

Every simulation frame of the range becomes a mesh — the building as the viewport shows it at that frame (the hide
modifier applied), with its materials, the layers it carries (``rain``, ``composite``, ``wetness``, ``stain``,
``growth`` and the display colour) and the grid's ``shield`` and ``support`` carried to its points — held by an
object in a collection that is not linked to the scene (:data:`FRAMES_SUFFIX`; nothing of it is drawn or rendered
by itself). A plain mesh object, the *output* (:data:`OUTPUT_SUFFIX`, placed where the building is), has a Geometry
Nodes modifier (:data:`GROUP`) that shows the frame's mesh: Collection Info with separate children (one instance per
frame, in name order: the frame objects are named by their zero-padded scene frame) → Delete Geometry of every
instance whose index is not ``clamp(floor(scene frame) − first frame, 0, frames − 1)`` → Realize Instances. Before
the range the first frame shows, after it the last.

The output object is not a ProcAge building (its role is NONE): the frame handler leaves it alone. The building and
its grid are hidden in the viewport and in renders after a bake (*Show Building* in the Display panel, or the
Outliner's toggles, show them again); the operator then makes the output object active, and the ProcAge panels show
its building's stack for it. A new
bake of the same building replaces the frames of the previous one and keeps its output object.
"""

from __future__ import annotations

import time

import bpy
import numpy as np

from ...core.errors import FrameError, ProcAgeError
from .. import bridge
from ..timeline import aged, bake, handlers, runtime
from ..ui import poll

GROUP = "ProcAge Native Playback"
GROUP_VERSION = 1
OUTPUT_SUFFIX = " Native"
FRAMES_SUFFIX = " Native Frames"
MODIFIER = "ProcAge Native Playback"
OWNER_PROP = "procage_native_of"
"""Custom property of the output object and of its frames collection: the name of the building baked."""
RANGE_PROP = "procage_native_frames"
"""Custom property of the output object: the (first, last) scene frames baked."""
GRID_LAYERS = ("shield", "support")
"""Grid layers a frame's mesh gets besides the ones the building carries (each point takes its grid point's)."""


def playback_group() -> bpy.types.NodeTree:
    """The Geometry Nodes group showing one child of a collection per frame (made once, shared by the outputs).

    Inputs: ``Frames`` (a collection whose children are the frames, in name order), ``First Frame`` (the scene frame
    of its first child) and ``Count`` (the number of children)."""
    ng, current = runtime.versioned_node_group(GROUP, "procage_native", GROUP_VERSION)
    if current:
        return ng
    face = ng.interface
    face.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    face.new_socket("Frames", in_out="INPUT", socket_type="NodeSocketCollection")
    first = face.new_socket("First Frame", in_out="INPUT", socket_type="NodeSocketInt")
    count = face.new_socket("Count", in_out="INPUT", socket_type="NodeSocketInt")
    first.default_value, count.default_value, count.min_value = 1, 1, 1
    face.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    n = ng.nodes.new
    gin, gout = n("NodeGroupInput"), n("NodeGroupOutput")
    info = n("GeometryNodeCollectionInfo")
    info.transform_space = "ORIGINAL"
    info.inputs["Separate Children"].default_value = True
    info.inputs["Reset Children"].default_value = True
    clock = n("GeometryNodeInputSceneTime")
    floor, minus, top, lo, hi = (n("ShaderNodeMath") for _ in range(5))
    floor.operation, minus.operation, top.operation = "FLOOR", "SUBTRACT", "SUBTRACT"
    lo.operation, hi.operation = "MAXIMUM", "MINIMUM"
    top.inputs[1].default_value = 1.0
    lo.inputs[1].default_value = 0.0
    index = n("GeometryNodeInputIndex")
    other = n("FunctionNodeCompare")
    other.data_type, other.operation = "INT", "NOT_EQUAL"
    drop = n("GeometryNodeDeleteGeometry")
    drop.domain = "INSTANCE"
    real = n("GeometryNodeRealizeInstances")
    for node, xy in ((gin, (-900, 0)), (clock, (-900, -250)), (floor, (-700, -250)), (minus, (-500, -250)),
                     (top, (-500, -450)), (lo, (-300, -250)), (hi, (-100, -250)), (index, (-100, -450)),
                     (other, (100, -300)), (info, (-500, 100)), (drop, (300, 0)), (real, (500, 0)),
                     (gout, (700, 0))):
        node.location = xy
    link = ng.links.new
    link(gin.outputs["Frames"], info.inputs["Collection"])
    link(clock.outputs["Frame"], floor.inputs[0])
    link(floor.outputs[0], minus.inputs[0])
    link(gin.outputs["First Frame"], minus.inputs[1])
    link(gin.outputs["Count"], top.inputs[0])
    link(minus.outputs[0], lo.inputs[0])
    link(lo.outputs[0], hi.inputs[0])
    link(top.outputs[0], hi.inputs[1])
    link(index.outputs[0], other.inputs[2])  # A of the INT comparison
    link(hi.outputs[0], other.inputs[3])  # B
    link(info.outputs[0], drop.inputs["Geometry"])
    link(other.outputs[0], drop.inputs["Selection"])
    link(drop.outputs[0], real.inputs[0])
    link(real.outputs[0], gout.inputs[0])
    ng["procage_native"] = GROUP_VERSION
    return ng


def _set_input(mod, name: str, value) -> None:
    ident = mod.node_group.interface.items_tree[name].identifier
    mod[ident] = value


def building_of(obj) -> bpy.types.Object | None:
    """The building ``obj`` stands for (itself, its grid's or its native object's), when it has a grid node."""
    if obj is not None and obj.get(OWNER_PROP):
        obj = bpy.data.objects.get(obj[OWNER_PROP])
    return runtime.source_of(obj) if obj is not None else None


def output_of(building) -> bpy.types.Object | None:
    """The output object of ``building``'s native bake (looked up by its :data:`OWNER_PROP`), or None."""
    for ob in bpy.data.objects:
        if ob.get(OWNER_PROP) == building.name and ob.modifiers.get(MODIFIER) is not None:
            return ob
    return None


def _frames_collection(building, output) -> bpy.types.Collection:
    """The (emptied) collection of the frames of ``building``: the previous bake's, or a new one."""
    mod = output.modifiers.get(MODIFIER) if output is not None else None
    coll = None
    if mod is not None and mod.node_group is not None:
        coll = mod.get(mod.node_group.interface.items_tree["Frames"].identifier)
    if not isinstance(coll, bpy.types.Collection) or coll.get(OWNER_PROP) != building.name:
        coll = bpy.data.collections.new(building.name + FRAMES_SUFFIX)
        coll[OWNER_PROP] = building.name
    for ob in list(coll.objects):  # only what an earlier bake made: objects holding one frame mesh each
        me = ob.data
        bpy.data.objects.remove(ob)
        if me is not None and me.users == 0:
            bpy.data.meshes.remove(me)
    return coll


def _output_object(context, building, output) -> bpy.types.Object:
    if output is None:
        name = building.name + OUTPUT_SUFFIX
        output = bpy.data.objects.new(name, bpy.data.meshes.new(name))
        coll = building.users_collection[0] if building.users_collection else context.scene.collection
        coll.objects.link(output)
        output[OWNER_PROP] = building.name
    output.matrix_world = building.matrix_world.copy()
    mod = output.modifiers.get(MODIFIER) or output.modifiers.new(MODIFIER, "NODES")
    mod.node_group = playback_group()
    return output


def _frame_mesh(context, building, orun, frame: int) -> bpy.types.Mesh:
    """The building as shown now (``frame`` just shown by the handler) as a new mesh, with the grid's
    :data:`GRID_LAYERS` carried to its points (written on the building's mesh for the copy and removed again)."""
    me = building.data
    state = aged.kept_state(orun, frame)
    state = orun.run.state(frame) if state is None else state
    idx = orun.aged_map
    carried = []
    if idx is not None and len(idx) == len(me.vertices):
        for name in GRID_LAYERS:
            if me.attributes.get(name) is None:
                bridge.write_point_float(me, name, np.asarray(state.layer(name), np.float32).take(idx))
                carried.append(name)
    try:
        depsgraph = context.evaluated_depsgraph_get()
        out = bpy.data.meshes.new_from_object(building.evaluated_get(depsgraph), preserve_all_data_layers=True,
                                              depsgraph=depsgraph)
    finally:
        for name in carried:
            me.attributes.remove(me.attributes[name])
    hidden = out.attributes.get(runtime.HIDDEN_ATTR)
    if hidden is not None:  # every face left is shown: the flag means nothing in the copy
        out.attributes.remove(hidden)
    return out


def _hidden(context, ob) -> bool:
    return ob.name in context.view_layer.objects and ob.hide_get(view_layer=context.view_layer)


def _hide(context, ob, state: bool) -> None:
    if ob.name in context.view_layer.objects:
        ob.hide_set(state, view_layer=context.view_layer)


def bake_native(context, building, first: int | None = None, last: int | None = None, say=None,
                hide_building: bool = True) -> bpy.types.Object:
    """Bake simulation frames ``first``..``last`` (default: the building's frame range, from 1) of ``building``
    into Blender data (see the module docstring); missing frames are simulated and cached first. Returns the
    output object. The scene's current frame is restored. Raises FrameError for a frame that fails."""
    scene = context.scene
    own = bake.frame_range(building, scene)
    first = max(own[0] if first is None else first, 1)
    last = own[1] if last is None else last
    if last < first:
        raise ProcAgeError(f"Bake to Native {building.name}: empty frame range {first}–{last}")
    bake.bake_frames(building, first, last, say=say)
    name = building.name
    offset = handlers.frame_offset(building)
    saved = scene.frame_current
    output = output_of(building)
    coll = _frames_collection(building, output)
    output = _output_object(context, building, output)
    out_name = output.name
    output.hide_viewport = True  # not evaluated while the frames are taken
    was_hidden = (building.hide_viewport, _hidden(context, building))
    building.hide_viewport = False  # a hidden object may not be evaluated: its modifiers would not be applied
    _hide(context, building, False)
    t0 = time.perf_counter()
    try:
        for f in range(first, last + 1):
            scene.frame_set(f + offset)
            building = bpy.data.objects[name]
            failure = handlers.last_failure(name)
            if failure is not None:
                raise failure
            me = _frame_mesh(context, building, runtime.get(building), f)
            me.name = f"{f + offset:06d} {name}"
            ob = bpy.data.objects.new(me.name, me)
            coll.objects.link(ob)
            if say is not None:
                say(f"ProcAge native bake {name}: frame {f}/{last} ({len(me.vertices):,} points)")
    finally:
        bpy.data.objects[name].hide_viewport = was_hidden[0]
        _hide(context, bpy.data.objects[name], was_hidden[1])
        scene.frame_set(saved)
    output = bpy.data.objects[out_name]
    building = bpy.data.objects[name]
    mod = output.modifiers[MODIFIER]
    _set_input(mod, "Frames", coll)
    _set_input(mod, "First Frame", first + offset)
    _set_input(mod, "Count", last - first + 1)
    output[RANGE_PROP] = (first + offset, last + offset)
    output.hide_viewport = False
    if hide_building:
        grid = runtime.grid_object(building)
        for ob in (building, grid):
            if ob is not None:
                ob.hide_viewport = ob.hide_render = True
    output.update_tag()
    if say is not None:
        say(f"ProcAge native bake {name}: frames {first}–{last} in {output.name} "
            f"({time.perf_counter() - t0:.1f} s)")
    return output


class PROCAGE_OT_bake_native(bpy.types.Operator):
    """Bake the aged frames of the building's frame range into Blender's own data (a mesh per frame and a Geometry
    Nodes object showing the frame's mesh): the file then plays back and renders without ProcAge"""

    bl_idname = "procage.bake_native"
    bl_label = "Bake to Native"
    bl_options = {"REGISTER", "UNDO"}

    frame_start: bpy.props.IntProperty(name="Start", default=-1, min=-1,
                                       description="First simulation frame (-1: the building's frame range)")
    frame_end: bpy.props.IntProperty(name="End", default=-1, min=-1,
                                     description="Last simulation frame (-1: the building's frame range)")
    hide_building: bpy.props.BoolProperty(name="Hide Building", default=True,
                                          description="Hide the building and its grid in the viewport and in "
                                                      "renders afterwards: the baked object takes their place")

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            return poll.refuse(cls, "Works in Object Mode")
        ok = building_of(getattr(context, "active_object", None)) is not None
        return ok or poll.refuse(cls, "Select a ProcAge building with a grid node")

    def execute(self, context):
        building = building_of(context.active_object)
        first = self.frame_start if self.frame_start >= 0 else None
        last = self.frame_end if self.frame_end >= 0 else None
        try:
            out = bake_native(context, building, first, last, say=print, hide_building=self.hide_building)
        except (ProcAgeError, FrameError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        lo, hi = out[RANGE_PROP]
        if self.hide_building:  # a hidden building is no active object in the viewport: its native object is
            for ob in context.view_layer.objects:
                ob.select_set(ob == out)
            context.view_layer.objects.active = out
        self.report({"INFO"}, f"{out.name}: frames {lo}–{hi} baked into the file")
        return {"FINISHED"}


def draw_native(layout, context, obj) -> None:
    """The Bake to Native button and the output object of the last native bake, if any."""
    col = layout.column(align=True)
    col.operator(PROCAGE_OT_bake_native.bl_idname, icon="NODETREE")
    out = output_of(obj)
    if out is not None and RANGE_PROP in out:
        lo, hi = out[RANGE_PROP]
        col.label(text=f"{out.name}: frames {lo}–{hi}", icon="CHECKMARK")
        shown = not obj.hide_viewport
        col.operator(PROCAGE_OT_show_building.bl_idname, text="Hide Building" if shown else "Show Building",
                     icon="HIDE_OFF" if shown else "HIDE_ON", depress=shown)


class PROCAGE_OT_show_building(bpy.types.Operator):
    """Show or hide the building itself beside its native playback object; shown again, it is drawn at the current
    frame (while hidden in the viewport and in renders the frame handler does not age it)"""

    bl_idname = "procage.show_building"
    bl_label = "Show Building"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        building = bpy.data.objects.get(obj.get(OWNER_PROP, "")) if obj is not None else None
        building = building or obj
        if building is None or getattr(building, "procage", None) is None or building.procage.role != "BUILDING":
            return poll.refuse(cls, "Select a ProcAge building or its native playback object")
        return True

    def execute(self, context):
        obj = context.active_object
        building = bpy.data.objects.get(obj.get(OWNER_PROP, "")) or obj
        building.hide_viewport = not building.hide_viewport
        if not building.hide_viewport:
            try:
                handlers.show_frame(context.scene, building, force=True)
            except Exception as exc:  # noqa: BLE001 - shown as a failed frame
                handlers.show_failure(context.scene, building, exc)
        return {"FINISHED"}


def register() -> None:
    """Register the operators."""
    bpy.utils.register_class(PROCAGE_OT_bake_native)
    bpy.utils.register_class(PROCAGE_OT_show_building)


def unregister() -> None:
    """Unregister them."""
    bpy.utils.unregister_class(PROCAGE_OT_show_building)
    bpy.utils.unregister_class(PROCAGE_OT_bake_native)
