"""Building operators: Add › Mesh › ProcAge Building, regeneration from the stack, and stack editing.

A building object's mesh is a pure function of its stack's grammar nodes and seed: any change of
those (a parameter, a toggle, the order, the seed) regenerates the mesh in place through
:func:`regenerate` — synchronously inside the property update, so that the undo step Blender pushes
for the change holds the matching mesh. A failing regeneration keeps the previous mesh and stores the
message in ``obj.procage.last_error`` (drawn in red by the Building panel).

Public API for other modules: :func:`model_of` (the ProceduralModel of a building object, cached),
:func:`regenerate`, :func:`create_building`.
"""

from __future__ import annotations

import os
import traceback
from typing import Any

import bpy

from ..core.errors import GeometryError, ProcAgeError
from ..core.grammar.model import ProceduralModel
from ..core.presets import list_presets, load_building, preset_path
from ..core.schema import Pipeline, get_node_type
from . import ageable, bridge, props

_models: dict[str, tuple[Any, ProceduralModel]] = {}


# ---------------------------------------------------------------------------------------- model
def _grammar_build(pipeline: Pipeline, seed: int) -> ProceduralModel:
    try:
        from ..core.grammar import build
    except ImportError as exc:  # pragma: no cover - only while the grammar package is incomplete
        raise GeometryError(f"the grammar is not available ({exc})") from None
    return build(pipeline, seed)


def model_of(obj: bpy.types.Object) -> ProceduralModel:
    """The procedural model of a building object: built from its stack's grammar nodes (cached until they
    or the seed change), or for a mesh made ageable, its unaged source mesh. Raises ProcAgeError."""
    st = obj.procage
    if st.source == "MESH":
        me = bpy.data.meshes.get(st.source_mesh) if st.source_mesh else None
        me = me if me is not None else obj.data
        key = ("MESH", me.name, len(me.vertices), len(me.polygons), tuple(bridge.symbols_of(me)))
        hit = _models.get(obj.name)
        if hit is not None and hit[0] == key:
            return hit[1]
        model = ProceduralModel(bridge.read_mesh(me, ("material_index",)))
        _models[obj.name] = (key, model)
        return model
    pipeline = props.pipeline_from_object(obj, props.GRAMMAR_STAGES)
    hit = _models.get(obj.name)
    if hit is not None and hit[0] == pipeline:
        return hit[1]
    model = _grammar_build(pipeline, pipeline.seed)
    _models[obj.name] = (pipeline, model)
    return model


def forget(obj_name: str | None = None) -> None:
    """Drop the cached model of one object (or of all)."""
    if obj_name is None:
        _models.clear()
    else:
        _models.pop(obj_name, None)


def regenerate(obj: bpy.types.Object) -> ProceduralModel:
    """Rebuild the mesh of a grammar building from its stack, in place (the object and mesh datablock stay).
    Raises ProcAgeError (the mesh is left untouched then)."""
    if obj.mode == "EDIT":
        raise GeometryError(f"{obj.name}: leave Edit Mode to regenerate the building")
    model = model_of(obj)
    mesh = model.realize()
    bridge.write_mesh(obj.data, mesh)
    _assign_materials(obj, mesh)
    obj.procage.last_error = ""
    return model


def _assign_materials(obj: bpy.types.Object, mesh: Any) -> None:
    try:
        from . import shading
    except ImportError:  # pragma: no cover - materials are optional
        return
    shading.assign_symbol_materials(obj, list(mesh.symbols), mesh.symbol)


def try_regenerate(obj: bpy.types.Object) -> bool:
    """:func:`regenerate`, storing any error in ``obj.procage.last_error`` instead of raising."""
    try:
        regenerate(obj)
        return True
    except ProcAgeError as exc:
        obj.procage.last_error = str(exc)
    except Exception as exc:  # an update callback must not raise into Blender's UI
        traceback.print_exc()
        obj.procage.last_error = f"{type(exc).__name__}: {exc}"
    return False


def _on_change(obj: bpy.types.Object, stage: str | None) -> None:
    st = obj.procage
    if st.role != "BUILDING" or not st.auto_update or not props.has_grammar(obj):
        return
    if stage is None or stage in props.GRAMMAR_STAGES:
        try_regenerate(obj)


def create_building(context: Any, pipeline: Pipeline, name: str, preset: str = "",
                    seed: int | None = None) -> bpy.types.Object:
    """A new building object for ``pipeline`` at the 3D cursor, linked to the active collection, selected
    and active. Raises ProcAgeError (nothing is left behind then)."""
    me = bpy.data.meshes.new(name)
    obj = bpy.data.objects.new(name, me)
    try:
        obj.procage.role = "BUILDING"
        obj.procage.source = "GRAMMAR"
        props.load_pipeline(obj, pipeline, preset or pipeline.name)
        if seed is not None:
            with props.schema_props.suspended():
                obj.procage.seed = seed
        regenerate(obj)
    except BaseException:
        forget(obj.name)
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(me)
        raise
    coll = context.collection if context.collection is not None else context.scene.collection
    coll.objects.link(obj)
    obj.location = context.scene.cursor.location
    for other in context.view_layer.objects:
        if other.select_get():
            other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    return obj


# ---------------------------------------------------------------------------------------- add building
_preset_items: list[tuple[str, str, str]] = []


def _presets(self: Any, context: Any) -> list[tuple[str, str, str]]:
    names = list_presets("buildings")
    # Blender keeps only a borrowed reference: the list must outlive the call
    _preset_items[:] = [(n, n.replace("_", " ").title(), f"presets/buildings/{n}.toml") for n in names] or [
        ("NONE", "No Presets", "presets/buildings is empty")]
    return _preset_items


class PROCAGE_OT_add_building(bpy.types.Operator):
    """Add a procedural building from a preset (its pipeline is kept on the object for editing)"""

    bl_idname = "procage.add_building"
    bl_label = "ProcAge Building"
    bl_options = {"REGISTER", "UNDO"}

    preset: bpy.props.EnumProperty(name="Preset", description="Building preset", items=_presets)
    filepath: bpy.props.StringProperty(name="File", description="A building TOML file instead of a preset",
                                       subtype="FILE_PATH", options={"SKIP_SAVE"})
    seed: bpy.props.IntProperty(name="Seed", description="Seed of the stochastic choices (-1: the preset's)",
                                default=-1, min=-1)

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT"

    def execute(self, context):
        path = bpy.path.abspath(self.filepath) if self.filepath else preset_path("buildings", self.preset)
        name = os.path.splitext(os.path.basename(path))[0]
        try:
            pipeline = load_building(path)
            create_building(context, pipeline, name, name, None if self.seed < 0 else self.seed)
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


class PROCAGE_OT_rebuild(bpy.types.Operator):
    """Regenerate the active building from its pipeline"""

    bl_idname = "procage.rebuild"
    bl_label = "Rebuild"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and props.has_grammar(obj)

    def execute(self, context):
        obj = context.active_object
        forget(obj.name)
        try:
            regenerate(obj)
        except ProcAgeError as exc:
            obj.procage.last_error = str(exc)
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


# ---------------------------------------------------------------------------------------- stack editing
def _target(op: Any, context: Any) -> bpy.types.Object | None:
    return bpy.data.objects.get(op.object_name) if op.object_name else context.active_object


class _StackOp:
    object_name: bpy.props.StringProperty(name="Object", description="Object (empty: the active one)",
                                          options={"HIDDEN", "SKIP_SAVE"})

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == "MESH"


class PROCAGE_OT_node_add(_StackOp, bpy.types.Operator):
    """Add a node to the pipeline (placed after the nodes of its stage)"""

    bl_idname = "procage.node_add"
    bl_label = "Add Node"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    node_type: bpy.props.StringProperty(name="Node Type")

    def execute(self, context):
        obj = _target(self, context)
        if obj is None or obj.type != "MESH":
            self.report({"ERROR"}, "no mesh object to add a node to")
            return {"CANCELLED"}
        try:
            stage = get_node_type(self.node_type).schema.stage
        except KeyError as exc:
            self.report({"ERROR"}, str(exc.args[0]))
            return {"CANCELLED"}
        if obj.procage.role == "NONE":
            obj.procage.role = "BUILDING"
        idx = props.insert_index(obj, self.node_type)
        props.add_node(obj, self.node_type, index=idx)
        obj.procage.active_node = idx
        props.notify(obj, stage)
        return {"FINISHED"}


class PROCAGE_OT_node_remove(_StackOp, bpy.types.Operator):
    """Remove this node from the pipeline"""

    bl_idname = "procage.node_remove"
    bl_label = "Remove Node"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    index: bpy.props.IntProperty(min=0)

    def execute(self, context):
        obj = _target(self, context)
        if obj is None or self.index >= len(obj.procage.nodes):
            return {"CANCELLED"}
        stage = props.stage_of(obj.procage.nodes[self.index].type)
        obj.procage.nodes.remove(self.index)
        obj.procage.active_node = min(obj.procage.active_node, max(len(obj.procage.nodes) - 1, 0))
        props.notify(obj, stage)
        return {"FINISHED"}


def _group(stage: str | None) -> str | None:
    """Grammar nodes may be reordered freely among themselves; the later stages keep their order."""
    return "grammar" if stage in props.GRAMMAR_STAGES else stage


class PROCAGE_OT_node_move(_StackOp, bpy.types.Operator):
    """Move this node up or down (grammar nodes among themselves, the others within their stage)"""

    bl_idname = "procage.node_move"
    bl_label = "Move Node"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    index: bpy.props.IntProperty(min=0)
    direction: bpy.props.EnumProperty(items=[("UP", "Up", ""), ("DOWN", "Down", "")])

    def execute(self, context):
        obj = _target(self, context)
        nodes = obj.procage.nodes if obj is not None else []
        i = self.index
        j = i - 1 if self.direction == "UP" else i + 1
        if obj is None or not (0 <= i < len(nodes) and 0 <= j < len(nodes)):
            return {"CANCELLED"}
        stage = props.stage_of(nodes[i].type)
        if _group(props.stage_of(nodes[j].type)) != _group(stage):
            self.report({"INFO"}, "nodes stay in data-flow order (grammar, grid, semantics, simulation, aging)")
            return {"CANCELLED"}
        nodes.move(i, j)
        obj.procage.active_node = j
        props.notify(obj, stage)
        return {"FINISHED"}


def menu_func(self: Any, context: Any) -> None:
    """Add › Mesh › ProcAge Building (a submenu with one entry per preset)."""
    self.layout.operator_menu_enum(PROCAGE_OT_add_building.bl_idname, "preset", text="ProcAge Building",
                                   icon="HOME")


CLASSES = (PROCAGE_OT_add_building, PROCAGE_OT_rebuild, PROCAGE_OT_node_add, PROCAGE_OT_node_remove,
           PROCAGE_OT_node_move)


def register() -> None:
    """Register the building operators, the Add menu entry, Make Ageable and the regeneration hook."""
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    ageable.register_classes()
    bpy.types.VIEW3D_MT_mesh_add.append(menu_func)
    props.add_change_hook(_on_change)


def unregister() -> None:
    """Undo :func:`register`."""
    props.remove_change_hook(_on_change)
    bpy.types.VIEW3D_MT_mesh_add.remove(menu_func)
    ageable.unregister_classes()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
    forget()

