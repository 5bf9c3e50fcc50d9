"""Make Ageable: any existing building mesh (not made by the grammar) becomes a ProcAge building.

The faces' materials (or an INT/STRING face attribute) are mapped to symbols through an editable table
(``obj.procage.symbol_map``, one row per material or value, drawn with :class:`PROCAGE_UL_symbol_map`).
:func:`make_ageable` writes the per-face ``symbol`` attribute and the symbol table (bridge conventions),
keeps an unaged copy of the mesh (``obj.procage.source_mesh``, a fake-user datablock) as the model for
grid, simulation and aging, and gives the object a default aging pipeline: the grid, semantics,
simulation and aging nodes of the scenario preset ``general_degradation`` (or, without it, one node of
every registered type of those stages, with defaults: :func:`core.stacks.aging_pipeline`), fitted to the
symbols it has (:func:`core.stacks.fit_grid_input`).
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np

from ...core.errors import GeometryError, ProcAgeError
from ...core.stacks import AGING_STAGES, DEFAULT_SCENARIO, NO_MATERIAL, aging_pipeline, default_symbol, fit_grid_input
from .. import bridge
from ..ui import listeners, props
from . import models


# ---------------------------------------------------------------------------------------- the face keys
def _face_keys(obj: bpy.types.Object, me: bpy.types.Mesh) -> tuple[list[str], np.ndarray]:
    """Distinct keys (material names or attribute values) and the (F,) int64 key index of every face."""
    st = obj.procage
    n = len(me.polygons)
    if st.map_source == "MATERIAL":
        idx = np.zeros(n, np.int32)
        me.polygons.foreach_get("material_index", idx)
        mats = list(me.materials)
        names = [m.name if m is not None else NO_MATERIAL for m in mats] or [NO_MATERIAL]
        idx = np.clip(idx, 0, len(names) - 1).astype(np.int64)
        # slots sharing a material (or empty ones) share a row
        uniq, slot_row = np.unique(np.array(names, dtype=object), return_inverse=True)
        return [str(u) for u in uniq], slot_row.reshape(-1)[idx]
    name = st.map_attribute
    attr = me.attributes.get(name) if name else None
    if attr is None or attr.domain != "FACE":
        raise GeometryError(f"{obj.name}: no face attribute {name!r} to map (choose an INT or STRING face "
                            "attribute)")
    if attr.data_type == "STRING":
        # strings have no foreach_get: one pass over the faces, only when the map is made
        values = np.array([d.value.decode("utf-8", "replace") for d in attr.data], dtype=object)
        uniq, inv = np.unique(values, return_inverse=True) if n else (np.array([], object), np.zeros(0, int))
        return [str(u) for u in uniq], inv.reshape(-1).astype(np.int64)
    if attr.data_type in ("INT", "INT8", "BOOLEAN"):
        vals = bridge.read_attribute(me, name, "FACE").astype(np.int64)
        uniq, inv = np.unique(vals, return_inverse=True)
        return [str(int(u)) for u in uniq], inv.reshape(-1).astype(np.int64)
    raise GeometryError(f"{obj.name}: face attribute {name!r} is {attr.data_type}; expected INT or STRING")


def refresh_map(obj: bpy.types.Object) -> None:
    """Rebuild the symbol table rows from the mesh (one per material or value), keeping symbols already chosen
    for keys that are still there. Raises ProcAgeError."""
    st = obj.procage
    me = _source_mesh(obj)
    keys, face_key = _face_keys(obj, me)
    counts = np.bincount(face_key, minlength=len(keys)) if len(keys) else np.zeros(0, int)
    chosen = {row.name: row.symbol for row in st.symbol_map}
    with listeners.suspended():
        st.symbol_map.clear()
        for k, c in zip(keys, counts):
            row = st.symbol_map.add()
            row.name = k
            row.symbol = chosen.get(k, default_symbol(k))
            row.faces = int(c)
    st.symbol_map_index = min(st.symbol_map_index, max(len(keys) - 1, 0))


def _source_mesh(obj: bpy.types.Object) -> bpy.types.Mesh:
    st = obj.procage
    me = bpy.data.meshes.get(st.source_mesh) if st.source_mesh else None
    return me if me is not None else obj.data


def apply_map(obj: bpy.types.Object) -> list[str]:
    """Write the ``symbol`` face attribute and the symbol table from the map (rows missing for a key are
    added with the default symbol). Returns the symbol table."""
    st = obj.procage
    me = _source_mesh(obj)
    keys, face_key = _face_keys(obj, me)
    rows = {row.name: row.symbol for row in st.symbol_map}
    if any(k not in rows for k in keys):
        refresh_map(obj)
        rows = {row.name: row.symbol for row in st.symbol_map}
    names = [rows[k].strip() or default_symbol(k) for k in keys]
    symbols = list(dict.fromkeys(names)) or [NO_MATERIAL]
    key_symbol = np.array([symbols.index(s) for s in names], dtype=np.int32)  # per distinct key, not per face
    face_symbol = key_symbol[face_key] if len(face_key) else np.zeros(0, np.int32)
    targets = [me] + ([obj.data] if obj.data is not me and len(obj.data.polygons) == len(me.polygons) else [])
    for m in targets:
        bridge.write_attribute(m, bridge.SYMBOL_ATTR, face_symbol, "INT", "FACE")
        m[bridge.SYMBOLS_PROP] = symbols
    models.forget(obj.name)
    return symbols


def make_ageable(obj: bpy.types.Object, scenario: str = DEFAULT_SCENARIO) -> None:
    """Turn a mesh object into an ageable ProcAge building (see the module docstring). Raises ProcAgeError;
    the user's mesh keeps its geometry either way."""
    if obj is None or obj.type != "MESH":
        raise GeometryError("Make Ageable needs a mesh object")
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    st = obj.procage
    if props.has_grammar(obj):
        raise GeometryError(f"{obj.name} is already generated by a ProcAge pipeline")
    if len(obj.data.polygons) == 0:
        raise GeometryError(f"{obj.name} has no faces to age")
    if not st.symbol_map:
        refresh_map(obj)
    pipeline = fit_grid_input(aging_pipeline(scenario), apply_map(obj))
    src = bpy.data.meshes.get(st.source_mesh) if st.source_mesh else None
    if src is None or src is obj.data:
        src = obj.data.copy()
        src.name = f"{obj.name}.procage_source"
        src.use_fake_user = True
        st.source_mesh = src.name
    with listeners.suspended():
        st.role = "BUILDING"
        st.source = "MESH"
        if not any(props.stage_of(n.type) in AGING_STAGES for n in st.nodes):
            seed = st.seed
            props.load_pipeline(obj, pipeline, pipeline.name)
            st.seed = seed
    props.notify(obj, None)


def _on_change(obj: bpy.types.Object, stage: str | None) -> None:
    st = obj.procage
    if stage is None and st.source == "MESH" and st.role == "BUILDING" and st.symbol_map:
        try:
            apply_map(obj)
        except ProcAgeError as exc:
            st.last_error = str(exc)


# ---------------------------------------------------------------------------------------- UI
class PROCAGE_UL_symbol_map(bpy.types.UIList):
    """Material (or attribute value) → symbol rows."""

    bl_idname = "PROCAGE_UL_symbol_map"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        split = row.split(factor=0.45)
        split.label(text=item.name, icon="MATERIAL" if data.map_source == "MATERIAL" else "DOT")
        right = split.row(align=True)
        right.prop(item, "symbol", text="", emboss=True)
        right.label(text=str(item.faces))


def draw_map(layout: Any, obj: bpy.types.Object) -> None:
    """The map source, the editable table and the buttons (used by the Building panel)."""
    st = obj.procage
    col = layout.column()
    col.prop(st, "map_source", expand=True)
    if st.map_source == "ATTRIBUTE":
        col.prop_search(st, "map_attribute", obj.data, "attributes", text="Attribute")
    row = col.row()
    row.template_list("PROCAGE_UL_symbol_map", "", st, "symbol_map", st, "symbol_map_index", rows=3)
    side = row.column(align=True)
    side.operator("procage.symbol_map_refresh", text="", icon="FILE_REFRESH")
    col.operator("procage.make_ageable", icon="MOD_BUILD",
                 text="Update Symbols" if st.source == "MESH" and st.role == "BUILDING" else "Make Ageable")


class PROCAGE_OT_symbol_map_refresh(bpy.types.Operator):
    """Read the materials (or attribute values) of the active mesh into the symbol table"""

    bl_idname = "procage.symbol_map_refresh"
    bl_label = "Refresh Symbol Table"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == "MESH"

    def execute(self, context):
        obj = context.active_object
        if obj.mode == "EDIT":
            obj.update_from_editmode()
        try:
            refresh_map(obj)
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


class PROCAGE_OT_make_ageable(bpy.types.Operator):
    """Map this mesh's materials (or a face attribute) to ProcAge symbols and give it an aging pipeline"""

    bl_idname = "procage.make_ageable"
    bl_label = "Make Ageable"
    bl_options = {"REGISTER", "UNDO"}

    scenario: bpy.props.StringProperty(name="Scenario", default=DEFAULT_SCENARIO,
                                       description="Scenario preset whose aging nodes the object gets")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "MESH"

    def execute(self, context):
        obj = context.active_object
        try:
            make_ageable(obj, self.scenario)
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"{obj.name}: {len(obj.data[bridge.SYMBOLS_PROP])} symbols, "
                              f"{len(obj.procage.nodes)} aging nodes")
        return {"FINISHED"}


CLASSES = (PROCAGE_UL_symbol_map, PROCAGE_OT_symbol_map_refresh, PROCAGE_OT_make_ageable)


def register() -> None:
    """Register the list, the operators and the symbol-map hook."""
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    props.add_change_hook(_on_change)


def unregister() -> None:
    """Undo :func:`register`."""
    props.remove_change_hook(_on_change)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
