"""The 3D Viewport sidebar tab "ProcAge": Building, Grid, Semantics, Simulation (with the Cache sub-panel) and
Aging (with the Display sub-panel).

Each stage panel draws the object's pipeline stack entries of its stages like a modifier stack: one collapsible
panel per node (``layout.panel_prop`` where Blender has it) with a header (enable toggle, name, move up/down,
remove), a short description whose tooltip is the whole one, and its parameters through
:func:`schema_props.draw_params`, then an "Add Node" menu grouped by stage.

After its own content every panel calls its hook (``ui/hooks.py``: the function another module provides for
that panel, e.g. ``bake.draw_cache`` for the Cache panel). The Cache panel shows only its hook; without one it
says so.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import bpy
import numpy as np

from ...core.errors import ProcAgeError
from ...core.grammar.build import GRAMMAR_STAGES
from ...core.schema import get_node_type, node_types
from .. import bridge
from ..ops import ageable
from . import estimate, hooks, props, schema_props
from .estimate import draw_grid_estimate

STAGE_ICON = {"mass": "MESH_CUBE", "component": "SNAP_FACE", "facade": "MOD_TRIANGULATE", "insert": "MOD_INSTANCE",
              "grid": "MESH_GRID", "semantics": "GROUP_VERTEX", "simulation": "PHYSICS", "aging": "MOD_DECIM"}

def building_of(obj: bpy.types.Object | None) -> bpy.types.Object | None:
    """The building an object stands for: itself, or the building of a grid object, a weak point or the object a
    Bake to Native made of it (``ops/native_bake.py``)."""
    if obj is None or getattr(obj, "procage", None) is None:
        return None
    if obj.get("procage_native_of"):
        return bpy.data.objects.get(obj["procage_native_of"])
    st = obj.procage
    if st.role in ("GRID", "WEAK_POINT"):
        return bpy.data.objects.get(st.building)
    return obj if st.role == "BUILDING" else None


# ---------------------------------------------------------------------------------------- the stack
SHORT_LABEL = 30
"""Characters of a node description shown in its box (what the sidebar's default width holds); the whole
description is the label's tooltip."""


def short_label(text: str, limit: int = SHORT_LABEL) -> str:
    """The first clause of ``text`` (up to its first ". ", ": ", "; " or " (") when it fits in ``limit``
    characters, else its first words that do, with "…": never cut inside a word."""
    text = " ".join(text.split())
    for sep in (". ", ": ", "; ", " ("):
        head = text.split(sep, 1)[0]
        if len(head) <= limit and head != text:
            text = head
            break
    text = text.rstrip(".")
    if len(text) <= limit:
        return text
    words = text[:limit].rsplit(" ", 1)[0] if " " in text[:limit] else text[:limit - 1]
    return words.rstrip(",;:( ") + "…"


class PROCAGE_OT_node_info(bpy.types.Operator):
    """What a node type does"""

    bl_idname = "procage.node_info"
    bl_label = "Node Description"
    bl_options = {"INTERNAL"}

    node_type: bpy.props.StringProperty(name="Node Type", options={"HIDDEN"})

    @classmethod
    def description(cls, context, properties):
        try:
            return get_node_type(properties.node_type).schema.description
        except KeyError:
            return f"unknown node type {properties.node_type!r}"

    def execute(self, context):
        self.report({"INFO"}, self.description(context, self))
        return {"FINISHED"}


def _node_panel(layout: Any, node: Any) -> tuple[Any, Any]:
    """(header row, body or None when collapsed) of a node: ``layout.panel_prop`` on its ``expanded`` flag where
    Blender has it (4.1+), else a box with a collapse arrow."""
    if hasattr(layout, "panel_prop"):
        return layout.panel_prop(node, "expanded")
    box = layout.box()
    row = box.row(align=True)
    row.prop(node, "expanded", text="", icon="TRIA_DOWN" if node.expanded else "TRIA_RIGHT", emboss=False)
    return row, (box.column() if node.expanded else None)


def draw_node(layout: Any, obj: bpy.types.Object, index: int, node: Any) -> None:
    """One pipeline entry as a collapsible panel: header (enable toggle, name, move up/down, remove), then a
    short description (the full one as its tooltip) and the parameters."""
    try:
        schema = get_node_type(node.type).schema
    except KeyError:
        schema = None
    stage = schema.stage if schema is not None else ""
    head, body = _node_panel(layout, node)
    row = head.row(align=True)
    row.prop(node, "enabled", text="")
    row.label(text=node.name or node.type, icon=STAGE_ICON.get(stage, "QUESTION"))
    sub = row.row(align=True)
    for direction, icon in (("UP", "TRIA_UP"), ("DOWN", "TRIA_DOWN")):
        op = sub.operator("procage.node_move", text="", icon=icon)
        op.index, op.direction, op.object_name = index, direction, obj.name
    op = sub.operator("procage.node_remove", text="", icon="X")
    op.index, op.object_name = index, obj.name
    if body is None:
        return
    if schema is None:
        body.label(text=f"unknown node type {node.type!r}", icon="ERROR")
        return
    body = body.column()
    body.active = node.enabled
    if schema.description:
        op = body.operator("procage.node_info", text=short_label(schema.description), icon="INFO", emboss=False)
        op.node_type = node.type
    schema_props.draw_params(body, schema, props.node_params(node))


def draw_stack(layout: Any, obj: bpy.types.Object, stages: tuple[str, ...], menu: str) -> None:
    """The entries of ``stages`` in stack order, then the Add Node menu ``menu``."""
    col = layout.column()
    for i, node in enumerate(obj.procage.nodes):
        if props.stage_of(node.type) in stages or (props.stage_of(node.type) is None and stages[0] == "mass"):
            draw_node(col, obj, i, node)
    col.menu(menu, icon="ADD")


def draw_stage(layout: Any, context: Any, stage: str, content: Callable[[Any, Any, Any], None] | None = None,
               stack: str | None = "after") -> None:
    """A stage panel's body for the building of the active object: ``content(layout, context, obj)`` with the
    building's stack entries of ``stage`` and its Add Node menu ``stack`` ("before" or "after" it, None: no
    stack), then the panel's hook (:func:`hooks.call`)."""
    obj = building_of(context.active_object)
    if stack == "before":
        draw_stack(layout, obj, (stage,), MENUS[stage].bl_idname)
    if content is not None:
        content(layout, context, obj)
    if stack == "after":
        draw_stack(layout, obj, (stage,), MENUS[stage].bl_idname)
    hooks.call(stage, layout, context, obj)


def _menu_class(key: str, stages: tuple[str, ...]) -> type:
    def draw(self, context):
        target = building_of(context.active_object) or context.active_object
        layout = self.layout
        for stage in stages:
            types = node_types(stage)
            if not types:
                continue
            if len(stages) > 1:
                layout.label(text=stage.capitalize(), icon=STAGE_ICON.get(stage, "DOT"))
            for t in types:
                op = layout.operator("procage.node_add", text=t.schema.label or t.schema.type)
                op.node_type = t.schema.type
                op.object_name = target.name if target is not None else ""
            if len(stages) > 1:
                layout.separator()

    return type(f"PROCAGE_MT_add_node_{key}", (bpy.types.Menu,), {
        "bl_idname": f"PROCAGE_MT_add_node_{key}", "bl_label": "Add Node", "draw": draw,
        "__doc__": f"Add a node of stage {', '.join(stages)}"})


MENUS = {key: _menu_class(key, stages) for key, stages in (
    ("building", GRAMMAR_STAGES), ("grid", ("grid",)), ("semantics", ("semantics",)),
    ("simulation", ("simulation",)), ("aging", ("aging",)))}


class PROCAGE_MT_object(bpy.types.Menu):
    """ProcAge in the 3D Viewport's Object menu: the grammar tools, Make Ageable and the grid and cache tools"""

    bl_idname = "PROCAGE_MT_object"
    bl_label = "ProcAge"

    def draw(self, context):
        from ..ops import grammar

        layout = self.layout
        layout.operator("procage.make_ageable", icon="MOD_BUILD")
        layout.operator("procage.subdivide_grid", icon="MESH_GRID")
        for idname in OBJECT_MENU_EXTRA:
            mod, name = idname.split(".")
            if name in dir(getattr(bpy.ops, mod)):
                layout.operator(idname)
        layout.separator()
        layout.operator("procage.bake", icon="RENDER_ANIMATION")
        layout.operator("procage.free_cache", icon="TRASH")
        layout.separator()
        layout.label(text="On the selected faces:")
        for idname in grammar.tool_operators():
            layout.operator(idname)


OBJECT_MENU_EXTRA = ("procage.weak_point_add", "procage.apply_aging", "procage.export_aging", "procage.bake_native")
"""Operators of the Object menu drawn when registered (weak points, Apply Aging at Frame, the animated export, the
bake to native data)."""


def object_menu(self, context):
    """The ProcAge submenu at the end of the Object menu."""
    self.layout.separator()
    self.layout.menu(PROCAGE_MT_object.bl_idname, icon="HOME")


# ---------------------------------------------------------------------------------------- panels
class _Panel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ProcAge"

    @classmethod
    def poll(cls, context):
        return building_of(context.active_object) is not None


class PROCAGE_PT_building(_Panel, bpy.types.Panel):
    """The building: its grammar stack, seed and state, or Make Ageable for other meshes"""

    bl_label = "Building"
    bl_order = 0

    @classmethod
    def poll(cls, context):
        return True

    def draw(self, context):
        layout = self.layout
        obj = building_of(context.active_object)
        if obj is None:
            layout.menu("VIEW3D_MT_mesh_add", text="Add Building", icon="ADD")
            active = context.active_object
            if active is not None and active.type == "MESH":
                box = layout.box()
                box.label(text=f"Age {active.name}:", icon="MOD_BUILD")
                ageable.draw_map(box, active)
            hooks.call("building", layout, context, active)
            return
        st = obj.procage
        head = layout.row(align=True)
        head.label(text=obj.name, icon="HOME")
        if st.preset:
            head.label(text=st.preset)
        row = layout.row(align=True)
        row.prop(st, "seed")
        if st.source == "GRAMMAR":
            row.prop(st, "auto_update", text="", icon="FILE_REFRESH")
            row.operator("procage.rebuild", text="", icon="PLAY")
        if st.last_error:
            err = layout.box()
            err.alert = True
            for line in st.last_error.splitlines()[:6]:
                err.label(text=line.strip(), icon="ERROR")
        if st.source == "MESH":
            ageable.draw_map(layout.box(), obj)
        else:
            draw_stack(layout, obj, GRAMMAR_STAGES, MENUS["building"].bl_idname)
        hooks.call("building", layout, context, obj)


class PROCAGE_PT_grid(_Panel, bpy.types.Panel):
    """The grid surface: cell size and the point count and memory it would cost"""

    bl_label = "Grid"
    bl_order = 1

    def draw(self, context):
        draw_stage(self.layout, context, "grid", draw_grid_estimate, stack="before")


def _palette():
    try:
        from .. import shading
    except ImportError:  # pragma: no cover - materials are optional
        return None
    return getattr(shading, "palette_key", None)


def semantics_rows(obj: bpy.types.Object) -> list[dict[str, Any]]:
    """One row per symbol of the building's model (faces > 0), in symbol-table order:
    ``{"symbol", "faces", "preset" (material preset name or ""), "technique" (its suggested aging technique
    or ""), "present" (an enabled aging node of that technique acts on the symbol), "error" (why the material
    cannot be read, or "")}``."""
    from ..ops import building as ops_building
    from ..ops import models

    try:
        counts = models.model_of(obj).mesh.symbol_counts()
    except ProcAgeError:
        me = obj.data
        names = bridge.symbols_of(me)
        sym = bridge.read_attribute(me, bridge.SYMBOL_ATTR, "FACE")
        counts = {}
        if sym is not None and len(sym):
            per = np.bincount(np.clip(sym, 0, len(names) - 1), minlength=len(names))
            counts = {n: int(c) for n, c in zip(names, per) if c}
    presets = ops_building.symbol_materials(obj, list(counts))
    rows = []
    for name, faces in counts.items():
        row = {"symbol": name, "faces": int(faces), "preset": presets.get(name, ""), "technique": "",
               "present": False, "error": ""}
        if row["preset"]:
            mat = ops_building.material(row["preset"])
            if isinstance(mat, str):
                row["error"] = mat
            else:
                row["technique"] = mat.technique
                row["present"] = ops_building.has_technique(obj, mat.technique, name)
        rows.append(row)
    return rows


class PROCAGE_PT_semantics(_Panel, bpy.types.Panel):
    """Symbols of the model, their material presets and suggested aging, and the semantics nodes"""

    bl_label = "Semantics"
    bl_order = 2
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        draw_stage(self.layout, context, "semantics", _draw_semantics_table)


def _draw_semantics_table(layout: Any, context: Any, obj: bpy.types.Object) -> None:
    """One line per symbol (:func:`semantics_rows`): faces, material preset, technique, and an Add button for a
    technique no aging node covers."""
    rows = semantics_rows(obj)
    if not rows:
        return
    box = layout.box()
    box.label(text="Symbol → material → aging", icon="GROUP_VERTEX")
    palette = _palette()
    col = box.column(align=True)
    for r in rows:
        line = col.row(align=True)
        name = r["symbol"] or "(none)"
        if not r["preset"]:
            hint = f" (colour: {palette(r['symbol'])})" if palette else ""
            line.label(text=f"{name}: {r['faces']} faces, no material{hint}", icon="DOT")
        elif r["error"]:
            line.alert = True
            line.label(text=f"{name}: {r['preset']}: {r['error']}"[:120], icon="ERROR")
        else:
            line.label(text=f"{name}: {r['faces']} faces → {r['preset']} → {r['technique']}",
                       icon="CHECKMARK" if r["present"] else "DOT")
            if not r["present"]:
                op = line.operator("procage.technique_add", text=f"Add {r['technique']}", icon="ADD")
                op.symbol, op.object_name = r["symbol"], obj.name


class PROCAGE_PT_simulation(_Panel, bpy.types.Panel):
    """The simulation: seed, frame range and live toggle, then the steps run every frame, in order"""

    bl_label = "Simulation"
    bl_order = 3

    def draw(self, context):
        draw_stage(self.layout, context, "simulation", _draw_simulation_settings)


def _draw_simulation_settings(layout: Any, context: Any, obj: bpy.types.Object) -> None:
    """Seed, frame range (the object's or the scene's), live toggle, the scenario the stack came from, and a
    warning when no simulation step would change anything."""
    from ..ops import building as ops_building
    from ..timeline import bake, handlers

    st = obj.procage
    scene = getattr(context, "scene", None) or bpy.context.scene
    col = layout.column(align=True)
    col.prop(st, "seed")
    owner = bake.frame_range_owner(obj, scene)
    row = col.row(align=True)
    row.prop(owner, "frame_start", text="Start")
    row.prop(owner, "frame_end", text="End")
    if hasattr(st, "frame_offset"):
        col.prop(st, "frame_offset")
    first, last = bake.frame_range(obj, scene)
    where = "object" if owner is not scene else "scene"
    col.label(text=f"simulation frames {first}–{last} ({where} range)", icon="TIME")
    if hasattr(st, "live"):
        col.prop(st, "live", icon="PLAY" if handlers.is_live(obj) else "PAUSE")
    origin = obj.get(ops_building.SCENARIO_PROP, "")
    if origin:
        col.label(text=f"aging stack from {origin}", icon="PRESET")
    warning = bake.simulation_warning(obj)
    if warning:
        box = layout.box()
        box.alert = True
        box.label(text=bake.NO_SIMULATION, icon="ERROR")
    from ..ops import weak_points

    weak_points.draw_weak_points(layout, context, obj)


class PROCAGE_PT_cache(_Panel, bpy.types.Panel):
    """The frame cache: folder, status, bake and free"""

    bl_label = "Cache"
    bl_parent_id = "PROCAGE_PT_simulation"
    bl_order = 4

    def draw(self, context):
        obj = building_of(context.active_object)
        if not hooks.call("cache", self.layout, context, obj):
            self.layout.label(text="Frame cache not available", icon="INFO")


class PROCAGE_PT_aging(_Panel, bpy.types.Panel):
    """The aging techniques that turn a frame's state into the aged mesh"""

    bl_label = "Aging"
    bl_order = 5

    def draw(self, context):
        draw_stage(self.layout, context, "aging")


class PROCAGE_PT_display(_Panel, bpy.types.Panel):
    """What the viewport shows: the aged look (grid object hidden) or a layer view (the grid drawn over the
    building in the colour of a layer)"""

    bl_label = "Display"
    bl_parent_id = "PROCAGE_PT_aging"
    bl_order = 6

    def draw(self, context):
        draw_stage(self.layout, context, "display", _draw_display, stack=None)


def _draw_display(layout: Any, context: Any, obj: bpy.types.Object) -> None:
    """The aged look / layer view switch, and the layer shown as colour."""
    st = obj.procage
    layout.row().prop(st, "display_mode", expand=True)
    col = layout.column()
    col.active = st.display_mode == "LAYER"
    col.label(text="Layer shown as colour:")
    col.row().prop(st, "display_layer", expand=True)
    if not st.grid:
        layout.label(text="no grid object yet: Subdivide Grid in the Grid panel", icon="INFO")


PANELS = (PROCAGE_PT_building, PROCAGE_PT_grid, PROCAGE_PT_semantics, PROCAGE_PT_simulation, PROCAGE_PT_cache,
          PROCAGE_PT_aging, PROCAGE_PT_display)


def register() -> None:
    """Register the node description operator, the Add Node menus and the panels (parents before sub-panels)."""
    for cls in (PROCAGE_OT_node_info, PROCAGE_MT_object, *MENUS.values(), *PANELS):
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_object.append(object_menu)


def unregister() -> None:
    """Unregister the panels, menus and the node description operator."""
    bpy.types.VIEW3D_MT_object.remove(object_menu)
    for cls in reversed((PROCAGE_OT_node_info, PROCAGE_MT_object, *MENUS.values(), *PANELS)):
        bpy.utils.unregister_class(cls)
    estimate.forget()
