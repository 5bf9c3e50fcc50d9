"""Building operators: Add › Mesh › ProcAge Building, regeneration from the stack, and stack editing.

A building object's mesh is a pure function of its stack's grammar nodes and seed: any change of
those (a parameter, a toggle, the order, the seed) regenerates the mesh in place through
:func:`regenerate` — synchronously inside the property update, so that the undo step Blender pushes
for the change holds the matching mesh. A failing regeneration keeps the previous mesh and stores the
message in ``obj.procage.last_error`` (drawn in red by the Building panel).

A building made from a preset gets an aging stack with it (:func:`core.stacks.default_stack`), so that
Subdivide Grid and Bake age it at once: the nodes of the shipped scenario written for that building (e.g.
``general_degradation`` for ``mudbrick_house``), or of the scenario the user picks, or — for a building no
scenario uses — the default of :func:`core.stacks.aging_pipeline`. ``scenario="none"`` keeps the grammar only.

Public API for other modules: :func:`regenerate`, :func:`create_building`, and the semantics helpers
:func:`symbol_materials`, :func:`material`, :func:`has_technique` (the model of a building object is
:func:`ops.models.model_of`).
"""

from __future__ import annotations

import os
import traceback
from typing import Any

import bpy

from ...core.errors import GeometryError, Problem, ProblemList, ProcAgeError
from ...core.grammar.build import GRAMMAR_STAGES
from ...core.grammar.model import ProceduralModel
from ...core.presets import PRESETS_DIR, list_presets, load_building, preset_path
from ...core.schema import Node, Pipeline, get_node_type
from ...core.stacks import AUTO_SCENARIO, NO_SCENARIO, acts_on, default_stack, fit_grid_input, symbol_presets
from .. import bridge, prefs
from ..ui import poll, props
from . import lots, models

SCENARIO_PROP = "procage_scenario"
"""Custom property of a building: the scenario its aging stack came from ("" for none)."""


# ---------------------------------------------------------------------------------------- regeneration
def regenerate(obj: bpy.types.Object) -> ProceduralModel:
    """Rebuild the mesh of a grammar building from its stack, in place (the object and mesh datablock stay).
    Raises ProcAgeError (the mesh is left untouched then)."""
    if obj.mode == "EDIT":
        raise GeometryError(f"{obj.name}: leave Edit Mode to regenerate the building")
    model = models.model_of(obj)
    mesh = model.realize()
    bridge.write_mesh(obj.data, mesh)
    _assign_materials(obj, mesh)
    obj.procage.last_error = ""
    return model


def _assign_materials(obj: bpy.types.Object, mesh: Any) -> None:
    try:
        from .. import shading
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
    if stage is None or stage in GRAMMAR_STAGES:
        try_regenerate(obj)


# ---------------------------------------------------------------------------------------- creation
def create_building(context: Any, pipeline: Pipeline, name: str, preset: str = "",
                    seed: int | None = None, scenario: str = AUTO_SCENARIO,
                    building_path: str = "") -> bpy.types.Object:
    """A new building object for ``pipeline`` at the 3D cursor, linked to the active collection, selected
    and active. A grammar-only ``pipeline`` gets the aging stack of ``scenario`` (:func:`default_stack`;
    ``building_path`` is the building file, by default the shipped preset ``preset``). Raises ProcAgeError
    (nothing is left behind then)."""
    if not building_path and preset and preset in list_presets("buildings"):
        building_path = preset_path("buildings", preset)
    stack, used, own = default_stack(pipeline, building_path, scenario)
    if seed is not None:
        stack = Pipeline(stack.nodes, stack.name, int(seed), stack.settings)
    me = bpy.data.meshes.new(name)
    obj = bpy.data.objects.new(name, me)
    try:
        obj.procage.role = "BUILDING"
        obj.procage.source = "GRAMMAR"
        preset = preset or pipeline.name
        props.load_pipeline(obj, stack, preset)
        model = regenerate(obj)
        if used and not own:  # a stack written for another building: grid the symbols this one has
            fitted = fit_grid_input(stack, model.mesh.symbol_counts())
            if fitted != stack:
                props.load_pipeline(obj, fitted, preset)
        obj[SCENARIO_PROP] = used
    except BaseException:
        models.forget(obj.name)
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


RULES_PREFIX = "rules/"
"""Identifier prefix of the shipped CGA rule files (``presets/rules/*.cga``) among the Add Building presets."""


def rule_files() -> list[str]:
    """Names (without .cga) of the shipped CGA rule files, sorted."""
    folder = os.path.join(PRESETS_DIR, "rules")
    return sorted(f[:-4] for f in os.listdir(folder) if f.endswith(".cga")) if os.path.isdir(folder) else []


def building_file(preset: str) -> str:
    """The file of an Add Building preset identifier: ``presets/buildings/<name>.toml``, or for ``rules/<name>``
    the rule file ``presets/rules/<name>.cga``."""
    if preset.startswith(RULES_PREFIX):
        return os.path.join(PRESETS_DIR, "rules", preset[len(RULES_PREFIX):] + ".cga")
    return preset_path("buildings", preset)


def load_building_file(path: str, attrs: dict[str, float] | None = None, lot: list[float] | None = None) -> Pipeline:
    """The pipeline of a building TOML file, or of a CGA rule file (``.cga``, compiled into the same nodes, with
    ``attrs`` overriding its attrs); ``lot`` (a flat x, y list) replaces its footprint (a TOML preset's
    ``extrude`` footprint)."""
    if path.lower().endswith(".cga"):
        from ...core.grammar.cga_file import load_rules

        return load_rules(path, attrs, lot)
    if attrs:
        raise ProblemList([Problem(path, "attrs", ", ".join(attrs), "attrs for a rule file (.cga) only")])
    pipeline = load_building(path)
    if lot is not None:
        from ...core.scenario import with_lot

        pipeline = with_lot(pipeline, lot)
    return pipeline


def _presets(self: Any, context: Any) -> list[tuple[str, str, str]]:
    names = list_presets("buildings")
    # Blender keeps only a borrowed reference: the list must outlive the call
    _preset_items[:] = [(n, n.replace("_", " ").title(), f"presets/buildings/{n}.toml") for n in names] + [
        (RULES_PREFIX + n, n.replace("_", " ").title() + " (CGA)", f"CGA rule file presets/rules/{n}.cga, compiled "
         "into grammar nodes") for n in rule_files()] or [("NONE", "No Presets", "presets/buildings is empty")]
    return _preset_items


_scenario_items: list[tuple[str, str, str]] = []


def _scenarios(self: Any, context: Any) -> list[tuple[str, str, str]]:
    _scenario_items[:] = [
        (AUTO_SCENARIO, "Matching Scenario", "The shipped scenario made for this building (else a default aging "
                                             "stack)"),
        (NO_SCENARIO, "None", "Grammar nodes only: no grid, semantics, simulation or aging nodes"),
        *[(n, n.replace("_", " ").title(), f"Aging stack of presets/scenarios/{n}.toml")
          for n in list_presets("scenarios")]]
    return _scenario_items


class PROCAGE_OT_add_building(bpy.types.Operator):
    """Add a procedural building from a preset (its pipeline is kept on the object for editing)"""

    bl_idname = "procage.add_building"
    bl_label = "ProcAge Building"
    bl_options = {"REGISTER", "UNDO"}

    preset: bpy.props.EnumProperty(name="Preset", description="Building preset", items=_presets)
    filepath: bpy.props.StringProperty(name="File", description="A building TOML file or CGA rule file (.cga) "
                                                                "instead of a preset",
                                       subtype="FILE_PATH", options={"SKIP_SAVE"})
    seed: bpy.props.IntProperty(name="Seed", description="Seed of the stochastic choices (-1: the preset's)",
                                default=-1, min=-1)
    scenario: bpy.props.EnumProperty(name="Aging", items=_scenarios,
                                     description="Aging stack (grid, semantics, simulation and aging nodes) the "
                                                 "building starts with")
    attrs: bpy.props.StringProperty(name="Attrs", description="A rule file's attrs to override, as name=value "
                                    "items (e.g. height=9, storey=3.2)", options={"SKIP_SAVE"})
    lot_from_selection: bpy.props.BoolProperty(
        name="Lot from Selected Face", default=False, options={"SKIP_SAVE"},
        description="The face selected on the active mesh is the lot: the building is made on it, where it is")

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT" or poll.refuse(cls, "Leave Edit Mode first: buildings are added in Object Mode")

    def execute(self, context):
        path = bpy.path.abspath(self.filepath) if self.filepath else building_file(self.preset)
        name = os.path.splitext(os.path.basename(path))[0]
        try:
            lot = centre = None
            if self.lot_from_selection:
                lot, centre = lots.selected_lot(context.active_object)
            pipeline = load_building_file(path, lots.parse_attrs(self.attrs), lot)
            obj = create_building(context, pipeline, name, name, None if self.seed < 0 else self.seed,
                                  self.scenario, path)
            if centre is not None:
                obj.location = centre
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
        if obj is None:
            return poll.refuse(cls, "Select a ProcAge building")
        return props.has_grammar(obj) or poll.refuse(cls, f"{obj.name} has no grammar nodes to rebuild from")

    def execute(self, context):
        obj = context.active_object
        models.forget(obj.name)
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
        return poll.mesh_object(cls, context)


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
        params = None
        if self.node_type == "subdivide_grid":  # a new grid starts at the preferred cell size
            params = get_node_type("subdivide_grid").schema.make(cell_size=prefs.default_cell_size())
        props.add_node(obj, self.node_type, params, index=idx)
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
    return "grammar" if stage in GRAMMAR_STAGES else stage


class PROCAGE_OT_node_move(_StackOp, bpy.types.Operator):
    """Move this node up or down (grammar nodes among themselves, the others within their stage)"""

    bl_idname = "procage.node_move"
    bl_label = "Move Node"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    index: bpy.props.IntProperty(min=0)
    direction: bpy.props.EnumProperty(items=[("UP", "Up", "Move the node one place up the stack"),
                                             ("DOWN", "Down", "Move the node one place down the stack")])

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


# ---------------------------------------------------------------------------------------- semantics
_materials: dict[tuple[str, float], Any] = {}


def material(name: str) -> Any:
    """The :class:`core.semantics.Material` of preset ``name`` (a shipped name or a .toml path), read once per
    file version; a ``str`` saying why when it cannot be read."""
    from ...core.semantics import load_material, material_path

    path = material_path(name)
    try:
        key = (path, os.path.getmtime(path))
    except OSError:
        key = (path, -1.0)
    hit = _materials.get(key)
    if hit is None:
        try:
            hit = load_material(name)
        except ProcAgeError as exc:
            hit = str(exc).splitlines()[0]
        if len(_materials) > 64:
            _materials.clear()
        _materials[key] = hit
    return hit


def symbol_materials(obj: bpy.types.Object, symbols: list[str]) -> dict[str, str]:
    """Symbol → material preset name given by the stack's enabled ``material`` nodes (the last node whose input
    covers a symbol wins, as the nodes run in order); symbols no material node covers are left out."""
    try:
        nodes = props.pipeline_from_object(obj, ("semantics",)).stage("semantics")
    except ProcAgeError:
        return {}
    return symbol_presets(nodes, symbols)


def has_technique(obj: bpy.types.Object, technique: str, symbol: str) -> bool:
    """True when an enabled aging node of type ``technique`` acts on ``symbol`` (its input names it or "*")."""
    try:
        nodes = props.pipeline_from_object(obj, ("aging",)).stage("aging")
    except ProcAgeError:
        return False
    return acts_on(nodes, technique, symbol)


class PROCAGE_OT_technique_add(_StackOp, bpy.types.Operator):
    """Add the aging node the symbol's material suggests (or the technique named), acting on that symbol"""

    bl_idname = "procage.technique_add"
    bl_label = "Add Suggested Aging"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    symbol: bpy.props.StringProperty(name="Symbol", description="Symbol whose material's technique to add")
    technique: bpy.props.StringProperty(name="Technique", description="Aging technique to add instead of the "
                                                                      "material's (deepening, peeling, no_insert)")

    def execute(self, context):
        from ...core.semantics import TECHNIQUES

        obj = _target(self, context)
        if obj is None or obj.type != "MESH":
            self.report({"ERROR"}, "no mesh object to add an aging node to")
            return {"CANCELLED"}
        technique = self.technique.strip()
        if technique and technique not in TECHNIQUES:
            self.report({"ERROR"}, f"technique {technique!r}: expected one of {', '.join(TECHNIQUES)}")
            return {"CANCELLED"}
        try:
            symbols = list(models.model_of(obj).mesh.symbol_counts())
        except ProcAgeError:
            symbols = []
        if symbols and self.symbol not in symbols:
            self.report({"ERROR"}, f"{obj.name}: no symbol {self.symbol!r}; its symbols are {', '.join(symbols)}")
            return {"CANCELLED"}
        preset = symbol_materials(obj, [self.symbol]).get(self.symbol)
        mat = material(preset) if preset is not None else None
        if isinstance(mat, str):
            self.report({"ERROR"}, mat)
            return {"CANCELLED"}
        if mat is None and not technique:
            covered = ", ".join(symbol_materials(obj, symbols)) or "none"
            self.report({"ERROR"}, f"{obj.name}: no material node covers symbol {self.symbol!r} (symbols with a "
                                   f"material: {covered}); name a technique: {', '.join(TECHNIQUES)}")
            return {"CANCELLED"}
        technique = technique or mat.technique
        if has_technique(obj, technique, self.symbol):
            self.report({"INFO"}, f"{obj.name}: {technique} already acts on {self.symbol!r}")
            return {"CANCELLED"}
        try:
            if mat is not None and mat.technique == technique:
                node = mat.aging_node((self.symbol,))
            else:
                node = Node(technique, get_node_type(technique).schema.make(input=[self.symbol]))
        except ProblemList as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        idx = props.insert_index(obj, node.type)
        props.add_node(obj, node.type, node.params, index=idx)
        obj.procage.active_node = idx
        props.notify(obj, "aging")
        self.report({"INFO"}, f"{obj.name}: {node.type} added for {self.symbol!r}"
                              + (f" ({mat.name})" if mat is not None else ""))
        return {"FINISHED"}


def menu_func(self: Any, context: Any) -> None:
    """Add › Mesh › ProcAge Building (a submenu with one entry per preset)."""
    self.layout.operator_menu_enum(PROCAGE_OT_add_building.bl_idname, "preset", text="ProcAge Building",
                                   icon="HOME")


CLASSES = (PROCAGE_OT_add_building, PROCAGE_OT_rebuild, PROCAGE_OT_node_add, PROCAGE_OT_node_remove,
           PROCAGE_OT_node_move, PROCAGE_OT_technique_add)


def register() -> None:
    """Register the building operators, the Add menu entry and the regeneration hook."""
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_mesh_add.append(menu_func)
    props.add_change_hook(_on_change)


def unregister() -> None:
    """Undo :func:`register`."""
    props.remove_change_hook(_on_change)
    bpy.types.VIEW3D_MT_mesh_add.remove(menu_func)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
    models.forget()
    _materials.clear()

