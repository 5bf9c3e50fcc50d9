"""Symbol pickers: a ``strs`` parameter that selects symbols (its description starts with "Symbols") gets a button
beside its text that offers the building's own symbols, several at once.

The parameter stays the schema's one StringProperty ("wall, window"); :class:`PROCAGE_OT_symbols_pick` shows the
building's symbols (:func:`building_symbols`: its model's face and insert symbols, then the symbols its stack names)
as a multi-select list with "every symbol" (``*``) first, and writes the chosen ones back through the property's
path, so undo, the change listeners and presets see an ordinary edit.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import bpy

from ...core.errors import ProcAgeError
from . import schema_props
from .poll import refuse

ALL = "*"
MAX_ITEMS = 32
"""A multi-select enum holds at most 32 items: ``*`` and the first 31 symbols."""


def is_symbol_param(p: Any) -> bool:
    """True for a parameter that selects existing symbols (not one that names new ones, like Choice's)."""
    return p.kind == "strs" and p.description.startswith("Symbols")


def building_symbols(obj: bpy.types.Object | None) -> list[str]:
    """The symbols a node of ``obj``'s stack can select: the building model's face symbols and insert symbols and
    asset names, then every symbol the stack's sections and choices name (in that order, without repeats)."""
    if obj is None:
        return []
    from ..ops import models
    from . import props

    names: list[str] = []
    try:
        model = models.model_of(obj)
        mesh = model.mesh
        used = set(mesh.symbol.tolist())
        ins = getattr(model, "inserts", None)
        if ins is not None and ins.n:
            used |= set(ins.symbol.tolist())
        names += [mesh.symbols[i] for i in sorted(used) if 0 <= i < len(mesh.symbols)]
        if ins is not None:
            names += list(ins.names)
    except ProcAgeError:
        pass
    for node in obj.procage.nodes:
        group = props.node_params(node) if hasattr(node, node.type) else None
        for s in getattr(group, "sections", ()) if group is not None else ():
            names.append(s.symbol)
        if node.type == "choose" and group is not None:
            names += [t.strip() for t in getattr(group, "symbols", "").split(",")]
    out: list[str] = []
    for n in names:
        if n and n != ALL and n not in out:
            out.append(n)
    return out


_items: list[tuple[str, str, str, int]] = []


def _building(obj: bpy.types.Object | None) -> bpy.types.Object | None:
    """The building ``obj`` stands for: itself, or the building of a grid object."""
    st = getattr(obj, "procage", None)
    if st is None:
        return None
    if st.role == "GRID":
        return bpy.data.objects.get(st.building)
    return obj if st.role == "BUILDING" else None


def _owner(op: Any) -> bpy.types.Object | None:
    return bpy.data.objects.get(op.object_name) if op.object_name else None


def symbol_items(op: Any, context: Any) -> list[tuple[str, str, str, int]]:
    """The multi-select items of the picker: ``*`` and the building's symbols (an EnumProperty items callback)."""
    obj = _owner(op) if op is not None else None
    if obj is None and context is not None:
        obj = getattr(context, "active_object", None)
    names = building_symbols(_building(obj))[:MAX_ITEMS - 1]
    # Blender keeps only a borrowed reference: the list must outlive the call
    _items[:] = [(ALL, "Every Symbol", "'*': every face or point, whatever its symbol", 1)] + [
        (n, n, f"Faces and points of symbol {n!r}", 1 << (i + 1)) for i, n in enumerate(names)]
    return _items


class PROCAGE_OT_symbols_pick(bpy.types.Operator):
    """Pick the symbols of this parameter from the building's own symbols (several at once)"""

    bl_idname = "procage.symbols_pick"
    bl_label = "Pick Symbols"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    object_name: bpy.props.StringProperty(name="Object", options={"HIDDEN", "SKIP_SAVE"})
    data_path: bpy.props.StringProperty(name="Property", description="Path of the parameter on the object",
                                        options={"HIDDEN", "SKIP_SAVE"})
    symbols: bpy.props.EnumProperty(name="Symbols", description="The symbols the parameter selects",
                                    items=symbol_items, options={"ENUM_FLAG"})

    @classmethod
    def poll(cls, context):
        if _building(getattr(context, "active_object", None)) is None:
            return refuse(cls, "Select a ProcAge building: its symbols are offered")
        return True

    def _target(self):
        obj = _owner(self)
        if obj is None or not self.data_path:
            return None, None, None
        group_path, _, name = self.data_path.rpartition(".")
        try:
            group = obj.path_resolve(group_path) if group_path else obj
        except ValueError:
            return obj, None, None
        return obj, group, name if hasattr(group, name) else None

    def invoke(self, context, event):
        obj, group, name = self._target()
        if name is None:
            self.report({"ERROR"}, f"{self.data_path!r} not found on {self.object_name!r}")
            return {"CANCELLED"}
        offered = {item[0] for item in symbol_items(self, context)}
        current = [t.strip() for t in getattr(group, name).split(",") if t.strip()]
        self.symbols = {t for t in current if t in offered}
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        col = self.layout.column(align=True)
        col.prop(self, "symbols", expand=True)

    def execute(self, context):
        obj, group, name = self._target()
        if name is None:
            self.report({"ERROR"}, f"{self.data_path!r} not found on {self.object_name!r}")
            return {"CANCELLED"}
        order = [item[0] for item in symbol_items(self, context)]
        chosen = [n for n in order if n in self.symbols]
        if ALL in chosen:
            chosen = [ALL]
        setattr(group, name, ", ".join(chosen))  # the property's own update runs the change listeners
        return {"FINISHED"}


def draw_strs(layout: Any, p: Any, props: Any) -> None:
    """A ``strs`` parameter: its text, and for a symbol parameter of an object's node the picker button."""
    idd = getattr(props, "id_data", None)
    if not is_symbol_param(p) or not isinstance(idd, bpy.types.Object):
        layout.prop(props, p.name)
        return
    row = layout.row(align=True)
    row.prop(props, p.name)
    op = row.operator(PROCAGE_OT_symbols_pick.bl_idname, text="", icon="DOWNARROW_HLT")
    op.object_name = idd.name
    op.data_path = props.path_from_id(p.name)


_PLAIN: list = []


def register() -> None:
    """Register the picker and draw symbol parameters with it (the ``strs`` row of ``schema_props.PROP_KINDS``)."""
    bpy.utils.register_class(PROCAGE_OT_symbols_pick)
    kind = schema_props.PROP_KINDS["strs"]
    _PLAIN[:] = [kind]
    schema_props.PROP_KINDS["strs"] = dataclasses.replace(kind, draw=draw_strs)


def unregister() -> None:
    """Unregister the picker; symbol parameters are drawn as plain text again."""
    if _PLAIN:
        schema_props.PROP_KINDS["strs"] = _PLAIN.pop()
    bpy.utils.unregister_class(PROCAGE_OT_symbols_pick)
