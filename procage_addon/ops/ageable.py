"""Make Ageable: any existing building mesh (not made by the grammar) becomes a ProcAge building.

The faces' materials (or an INT/STRING face attribute) are mapped to symbols through an editable table
(``obj.procage.symbol_map``, one row per material or value, drawn with :class:`PROCAGE_UL_symbol_map`). A row
proposes the known symbol its name stands for (:func:`core.fit.propose_symbol`: ``WallSurface`` → ``wall``,
``Brick`` → ``brick``; the ``ProcAge `` prefix of the add-on's own materials is ignored), else
:data:`BY_NORMAL`: its faces become walls, roofs, flat roofs and ground by their normals
(:func:`core.importers.classify.classify_by_normal`, flat below ``obj.procage.flat_slope`` degrees). Rows choose
from the known symbols (``obj.procage.known_symbols``) and the table warns about a symbol no material preset
covers.

:func:`make_ageable` writes the per-face ``symbol`` attribute and the symbol table (bridge conventions), keeps an
unaged copy of the mesh (``obj.procage.source_mesh``, a fake-user datablock) as the model for grid, simulation
and aging, and gives the object the grid, semantics, simulation and aging nodes of a shipped scenario
(``general_degradation`` by default) fitted to its symbols with :func:`core.fit.fit_to_symbols` (roofs get the
roof material and its technique, flat roofs ``flat_roof``, …). Run again ("Update Symbols") it refits the
object's own stack to the symbols the table gives now.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np

from ...core.errors import GeometryError, ProcAgeError
from ...core.fit import PASSIVE, fit_to_symbols, known_symbols, propose_symbol
from ...core.importers.classify import classify_by_normal
from ...core.meshio import check_finite
from ...core.presets import list_presets
from ...core.schema import Pipeline
from ...core.stacks import AGING_STAGES, DEFAULT_SCENARIO, NO_MATERIAL, aging_pipeline, symbol_presets
from .. import bridge, shading
from ..ui import listeners, poll, props
from . import models

BY_NORMAL = "by_normal"
"""The symbol-map choice that names a row's faces by their normals (walls, roofs, flat roofs, ground)."""
FIT_NOTES_PROP = "procage_fit_notes"
"""Custom property of an object made ageable: how its stack was fitted to its symbols (one note per change)."""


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


def proposed_symbol(key: str) -> str:
    """The symbol a row proposes for a material name or attribute value ``key``: the known symbol it stands for
    (the add-on's own ``ProcAge <symbol>`` materials included), else :data:`BY_NORMAL`."""
    name = key[len(shading.PREFIX):] if key.startswith(shading.PREFIX) else key
    return propose_symbol(name) or BY_NORMAL


def fill_known_symbols(obj: bpy.types.Object) -> None:
    """Fill ``obj.procage.known_symbols``, the choices of the symbol-map rows: :data:`BY_NORMAL` and
    :func:`core.fit.known_symbols`."""
    st = obj.procage
    names = [BY_NORMAL, *known_symbols()]
    if [k.name for k in st.known_symbols] == names:
        return
    with listeners.suspended():
        st.known_symbols.clear()
        for n in names:
            st.known_symbols.add().name = n


def refresh_map(obj: bpy.types.Object) -> None:
    """Rebuild the symbol table rows from the mesh (one per material or value), keeping symbols already chosen
    for keys that are still there and proposing :func:`proposed_symbol` for new ones. Raises ProcAgeError."""
    st = obj.procage
    me = _source_mesh(obj)
    keys, face_key = _face_keys(obj, me)
    counts = np.bincount(face_key, minlength=len(keys)) if len(keys) else np.zeros(0, int)
    chosen = {row.name: row.symbol for row in st.symbol_map}
    fill_known_symbols(obj)
    with listeners.suspended():
        st.symbol_map.clear()
        for k, c in zip(keys, counts):
            row = st.symbol_map.add()
            row.name = k
            row.symbol = chosen.get(k, proposed_symbol(k))
            row.faces = int(c)
    st.symbol_map_index = min(st.symbol_map_index, max(len(keys) - 1, 0))


def set_map(obj: bpy.types.Object, symbols: dict[str, str]) -> None:
    """Set the rows of the symbol table: material name (or attribute value) → symbol, for the keys the mesh has
    (others are ignored; keys missing here get their proposal). Raises ProcAgeError."""
    st = obj.procage
    with listeners.suspended():
        st.symbol_map.clear()
        for k, v in symbols.items():
            row = st.symbol_map.add()
            row.name, row.symbol = k, v
    refresh_map(obj)


def _source_mesh(obj: bpy.types.Object) -> bpy.types.Mesh:
    st = obj.procage
    me = bpy.data.meshes.get(st.source_mesh) if st.source_mesh else None
    return me if me is not None else obj.data


def apply_map(obj: bpy.types.Object) -> list[str]:
    """Write the ``symbol`` face attribute and the symbol table from the map (rows missing for a key are
    added with their proposal; the faces of :data:`BY_NORMAL` rows, or of an empty symbol, are named by their
    normals). Returns the symbol table."""
    st = obj.procage
    me = _source_mesh(obj)
    keys, face_key = _face_keys(obj, me)
    rows = {row.name: row.symbol for row in st.symbol_map}
    if any(k not in rows for k in keys):
        refresh_map(obj)
        rows = {row.name: row.symbol for row in st.symbol_map}
    names = [rows[k].strip() or BY_NORMAL for k in keys]
    symbols = list(dict.fromkeys(n for n in names if n != BY_NORMAL))
    key_symbol = np.array([symbols.index(n) if n != BY_NORMAL else -1 for n in names], dtype=np.int32)
    face_symbol = key_symbol[face_key] if len(face_key) else np.zeros(0, np.int32)
    by_normal = face_symbol < 0
    if by_normal.any():
        normals = bridge.read_mesh(me).normals()[by_normal]
        found, inv = np.unique(classify_by_normal(normals, float(st.flat_slope)).astype(str), return_inverse=True)
        symbols += [str(f) for f in found if str(f) not in symbols]
        ids = np.array([symbols.index(str(f)) for f in found], dtype=np.int32)
        face_symbol[by_normal] = ids[inv.reshape(-1)]
    symbols = symbols or [NO_MATERIAL]
    targets = [me] + ([obj.data] if obj.data is not me and len(obj.data.polygons) == len(me.polygons) else [])
    for m in targets:
        bridge.write_attribute(m, bridge.SYMBOL_ATTR, face_symbol, "INT", "FACE")
        m[bridge.SYMBOLS_PROP] = symbols
    models.forget(obj.name)
    return symbols


def symbol_counts(obj: bpy.types.Object) -> dict[str, int]:
    """Faces per symbol of a mesh made ageable (its ``symbol`` attribute and table), symbols without faces
    left out."""
    me = _source_mesh(obj)
    names = bridge.symbols_of(me)
    sym = bridge.read_attribute(me, bridge.SYMBOL_ATTR, "FACE")
    if sym is None or not len(sym):
        return {}
    per = np.bincount(np.clip(sym, 0, len(names) - 1), minlength=len(names))
    return {n: int(c) for n, c in zip(names, per) if c}


_fitted: dict[tuple, tuple[Pipeline, list[str]]] = {}


def fitted_stack(scenario: str, symbols: list[str] | tuple[str, ...]) -> tuple[Pipeline, list[str]]:
    """The aging stack of the shipped scenario ``scenario`` fitted to ``symbols`` and the fitting notes
    (:func:`core.fit.fit_to_symbols`; memoised). Raises ParameterError listing the shipped scenarios for an
    unknown name."""
    key = (scenario, tuple(sorted(symbols)))
    hit = _fitted.get(key)
    if hit is None:
        hit = fit_to_symbols(aging_pipeline(scenario), key[1])
        if len(_fitted) > 64:
            _fitted.clear()
        _fitted[key] = hit
    return hit


def has_aging_stack(obj: bpy.types.Object) -> bool:
    """True when the object's stack has grid, semantics, simulation or aging nodes."""
    return any(props.stage_of(n.type) in AGING_STAGES for n in obj.procage.nodes)


def row_presets(obj: bpy.types.Object, symbols: list[str]) -> dict[str, str]:
    """Symbol → the material preset it gets: from the object's stack once it is ageable, else from the default
    scenario fitted to the symbols the table gives; symbols without a preset are left out."""
    if has_aging_stack(obj):
        try:
            nodes = props.pipeline_from_object(obj, ("semantics",)).stage("semantics")
        except ProcAgeError:
            return {}
    else:
        nodes = fitted_stack(DEFAULT_SCENARIO, symbols)[0].stage("semantics")
    return symbol_presets(nodes, symbols)


def missing_presets(obj: bpy.types.Object) -> list[str]:
    """The symbols the table's rows choose (not :data:`BY_NORMAL`) that no material preset covers and that are
    not passive (``ground`` only blocks rain)."""
    chosen = list(dict.fromkeys(r.symbol.strip() for r in obj.procage.symbol_map))
    chosen = [s for s in chosen if s and s != BY_NORMAL and s not in PASSIVE]
    if not chosen:
        return []
    given = row_presets(obj, chosen)
    return [s for s in chosen if s not in given]


def make_ageable(obj: bpy.types.Object, scenario: str = DEFAULT_SCENARIO) -> list[str]:
    """Turn a mesh object into an ageable ProcAge building (see the module docstring); returns how the stack
    was fitted (also kept in the custom property :data:`FIT_NOTES_PROP`). Raises ProcAgeError (ParameterError
    listing the shipped scenarios for an unknown ``scenario``); the user's mesh keeps its geometry either way."""
    if obj is None or obj.type != "MESH":
        raise GeometryError("Make Ageable needs a mesh object")
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    st = obj.procage
    if props.has_grammar(obj):
        raise GeometryError(f"{obj.name} is already generated by a ProcAge pipeline")
    if len(obj.data.polygons) == 0:
        raise GeometryError(f"{obj.name} has no faces to age")
    check_finite(bridge.read_points(obj.data), obj.name)  # a NaN vertex is named now, not in a later frame
    if scenario and scenario not in list_presets("scenarios"):
        aging_pipeline(scenario)  # raises, naming the shipped scenarios
    if not st.symbol_map:
        refresh_map(obj)
    fill_known_symbols(obj)
    symbols = apply_map(obj)
    present = list(symbol_counts(obj)) or symbols
    if has_aging_stack(obj):  # Update Symbols: the object's own stack, fitted to the symbols it has now
        pipeline, notes = fit_to_symbols(props.pipeline_from_object(obj), present)
    else:
        pipeline, notes = fitted_stack(scenario, present)
    src = bpy.data.meshes.get(st.source_mesh) if st.source_mesh else None
    if src is None or src is obj.data:
        src = obj.data.copy()
        src.name = f"{obj.name}.procage_source"
        src.use_fake_user = True
        st.source_mesh = src.name
    with listeners.suspended():
        st.role = "BUILDING"
        st.source = "MESH"
        seed = st.seed
        props.load_pipeline(obj, pipeline, pipeline.name)
        st.seed = seed
    obj[FIT_NOTES_PROP] = list(notes)
    props.notify(obj, None)
    return list(notes)


def _on_change(obj: bpy.types.Object, stage: str | None) -> None:
    st = obj.procage
    if stage is None and st.source == "MESH" and st.role == "BUILDING" and st.symbol_map:
        try:
            apply_map(obj)
        except ProcAgeError as exc:
            st.last_error = str(exc)


# ---------------------------------------------------------------------------------------- UI
class PROCAGE_UL_symbol_map(bpy.types.UIList):
    """Material (or attribute value) → symbol rows; the symbol is chosen from the known symbols."""

    bl_idname = "PROCAGE_UL_symbol_map"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        split = layout.split(factor=0.5, align=True)
        # the add-on's own materials are "ProcAge <symbol>": the prefix only takes room in a narrow sidebar
        key = item.name.removeprefix(shading.PREFIX) if data.map_source == "MATERIAL" else item.name
        split.label(text=f"{key} ({item.faces})", icon="MATERIAL" if data.map_source == "MATERIAL" else "DOT")
        split.prop_search(item, "symbol", data, "known_symbols", text="", icon="NONE")


def draw_map(layout: Any, obj: bpy.types.Object) -> None:
    """The map source, the editable table, a warning per chosen symbol without a material preset and the
    buttons (used by the Building panel)."""
    st = obj.procage
    col = layout.column()
    col.prop(st, "map_source", expand=True)
    if st.map_source == "ATTRIBUTE":
        col.prop_search(st, "map_attribute", obj.data, "attributes", text="Attribute")
    row = col.row()
    row.template_list("PROCAGE_UL_symbol_map", "", st, "symbol_map", st, "symbol_map_index", rows=3)
    side = row.column(align=True)
    side.operator("procage.symbol_map_refresh", text="", icon="FILE_REFRESH")
    if any(r.symbol.strip() in ("", BY_NORMAL) for r in st.symbol_map):
        col.prop(st, "flat_slope")
    known = {k.name for k in st.known_symbols}
    for sym in missing_presets(obj):
        warn = col.row()
        warn.alert = True
        text = f"{sym}: unknown, no preset" if known and sym not in known else f"{sym}: no material preset"
        warn.label(text=text, icon="ERROR")  # short: the sidebar is narrow
    col.operator("procage.make_ageable", icon="MOD_BUILD",
                 text="Update Symbols" if st.source == "MESH" and st.role == "BUILDING" else "Make Ageable")


class PROCAGE_OT_symbol_map_refresh(bpy.types.Operator):
    """Read the materials (or attribute values) of the active mesh into the symbol table"""

    bl_idname = "procage.symbol_map_refresh"
    bl_label = "Refresh Symbol Table"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    @classmethod
    def poll(cls, context):
        return poll.mesh_object(cls, context)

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


_scenario_items: list[tuple[str, str, str]] = []


def scenario_items(self: Any, context: Any) -> list[tuple[str, str, str]]:
    """The shipped scenarios, :data:`DEFAULT_SCENARIO` first (an EnumProperty's items callback)."""
    names = sorted(list_presets("scenarios"), key=lambda n: (n != DEFAULT_SCENARIO, n))
    # Blender keeps only a borrowed reference: the list must outlive the call
    _scenario_items[:] = [(n, n.replace("_", " ").title(), f"Aging stack of presets/scenarios/{n}.toml")
                          for n in names] or [("", "Default Nodes", "One default node of every aging stage type")]
    return _scenario_items


class PROCAGE_OT_make_ageable(bpy.types.Operator):
    """Map this mesh's materials (or a face attribute) to ProcAge symbols and give it an aging pipeline"""

    bl_idname = "procage.make_ageable"
    bl_label = "Make Ageable"
    bl_options = {"REGISTER", "UNDO"}

    scenario: bpy.props.EnumProperty(name="Scenario", items=scenario_items,
                                     description="Shipped scenario whose aging nodes the object gets, fitted to "
                                                 "its symbols (an object that ages already keeps its own)")

    @classmethod
    def poll(cls, context):
        return poll.mesh_object(cls, context, "a mesh to age")

    def execute(self, context):
        obj = context.active_object
        try:
            notes = make_ageable(obj, self.scenario)
        except ProcAgeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for note in notes:
            print(f"ProcAge {obj.name}: {note}")
        self.report({"INFO"}, f"{obj.name}: {len(symbol_counts(obj))} symbols, {len(obj.procage.nodes)} aging "
                              f"nodes ({len(notes)} fitted to its symbols)")
        return {"FINISHED"}


CLASSES = (PROCAGE_UL_symbol_map, PROCAGE_OT_symbol_map_refresh, PROCAGE_OT_make_ageable)


def register() -> None:
    """Register the list, the operators and the symbol-map hook."""
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    props.add_change_hook(_on_change)


def unregister() -> None:
    """Undo :func:`register`."""
    _fitted.clear()
    props.remove_change_hook(_on_change)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
