"""Taking the aging elsewhere: *Apply Aging at Frame* (the building as shown now, a plain editable mesh) and *Export
Aging Animation* (the baked frame range as USD time samples, or a PLY per frame into a folder: see
``headless/export.py``). Both are in the Display panel and the Object menu's ProcAge submenu, with *Bake to Native*
(``ops/native_bake.py``)."""

from __future__ import annotations

import os

import bpy

from ...core.errors import FrameError, ProcAgeError
from ..headless import export
from ..timeline import bake, handlers, runtime
from ..ui import hooks, poll


def _building(context):
    obj = getattr(context, "active_object", None)
    src = runtime.source_of(obj) if obj is not None else None
    return src


def apply_aging(context, obj, hide_building: bool = True) -> bpy.types.Object:
    """A new plain mesh object holding building ``obj`` as the viewport shows it now (modifiers applied: the
    faces the frame lost are gone), with its materials and attributes, named ``<building> Aged <frame>``;
    the building is hidden in the viewport when ``hide_building`` (Alt+H shows it again)."""
    depsgraph = context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    frame = handlers.sim_frame(obj, context.scene.frame_current)
    me = bpy.data.meshes.new_from_object(evaluated, preserve_all_data_layers=True, depsgraph=depsgraph)
    me.name = f"{obj.name} Aged {frame}"
    new = bpy.data.objects.new(me.name, me)
    new.matrix_world = obj.matrix_world.copy()
    coll = obj.users_collection[0] if obj.users_collection else context.scene.collection
    coll.objects.link(new)
    if hide_building:
        obj.hide_set(True)
    for ob in context.view_layer.objects:
        ob.select_set(ob == new)
    context.view_layer.objects.active = new
    return new


class PROCAGE_OT_apply_aging(bpy.types.Operator):
    """Make the building as it is shown at this frame a plain, editable mesh object (the building is kept)"""

    bl_idname = "procage.apply_aging"
    bl_label = "Apply Aging at Frame"
    bl_options = {"REGISTER", "UNDO"}

    hide_building: bpy.props.BoolProperty(name="Hide Building", default=True,
                                          description="Hide the ProcAge building in the viewport afterwards")

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            return poll.refuse(cls, "Works in Object Mode")
        return _building(context) is not None or poll.refuse(cls, "Select a ProcAge building with a grid node")

    def execute(self, context):
        obj = _building(context)
        failure = handlers.last_failure(obj.name)
        if failure is not None:
            self.report({"ERROR"}, f"this frame failed, nothing to apply: {failure}")
            return {"CANCELLED"}
        new = apply_aging(context, obj, self.hide_building)
        self.report({"INFO"}, f"{new.name}: {len(new.data.polygons):,} faces")
        return {"FINISHED"}


class PROCAGE_OT_export_aging(bpy.types.Operator):
    """Export the building's aging over its frame range: USD with time samples (.usd/.usda/.usdc) or one PLY per
    frame (a folder); missing frames are baked first"""

    bl_idname = "procage.export_aging"
    bl_label = "Export Aging Animation"
    bl_options = {"REGISTER"}

    filepath: bpy.props.StringProperty(name="File", subtype="FILE_PATH", default="//aged.usdc",
                                       description="A .usd/.usda/.usdc file, or a folder ending in / for PLY files")
    filter_glob: bpy.props.StringProperty(default="*.usd;*.usda;*.usdc", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return _building(context) is not None or poll.refuse(cls, "Select a ProcAge building with a grid node")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        obj = _building(context)
        first, last = bake.frame_range(obj, context.scene)
        first = max(first, 1)
        path = bpy.path.abspath(self.filepath)
        try:
            bake.bake_frames(obj, first, last, say=lambda line: None)
            if export.is_sequence(path):
                outs = export.export_sequence([obj], (first, last), path)
                self.report({"INFO"}, f"{len(outs)} PLY files in {path}")
            else:
                out = export.export_animation(context, [obj], (first, last), path)
                self.report({"INFO"}, f"frames {first}–{last} exported to {os.path.basename(out)}")
        except (ProcAgeError, FrameError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


def draw_display(layout, context, obj) -> None:
    """Display panel hook: take the aging elsewhere."""
    col = layout.column(align=True)
    col.operator(PROCAGE_OT_apply_aging.bl_idname, icon="MESH_DATA")
    col.operator(PROCAGE_OT_export_aging.bl_idname, icon="EXPORT")
    from . import native_bake

    native_bake.draw_native(layout, context, obj)


CLASSES = (PROCAGE_OT_apply_aging, PROCAGE_OT_export_aging)


def register() -> None:
    """Register the operators and the Display panel's hook."""
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    hooks.provide("display", draw_display)


def unregister() -> None:
    """Unregister them."""
    hooks.withdraw("display", draw_display)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
