"""List parameters of tables (``tables`` kind: weak points, peeling layers …) as a list the artist edits row by row.

A ``tables`` parameter is a CollectionProperty of :class:`PROCAGE_PG_table_row`, one row per table, each row's text a
TOML inline table (``{relative = [0.5, 0.5, 0.9], radius = 0.6, damage = 0.8}``), plus ``<name>_index`` (the active
row). Panels draw it as a UIList with add, remove and move buttons (:class:`PROCAGE_OT_table_edit`) and the active row
in full below; the rows are read through the schema like every parameter (``schema_props.to_params``), so a bad row
is the core's error naming ``<name>`` and its value.
"""

from __future__ import annotations

import json
from typing import Any

import bpy

from ...core.presets import toml_value
from .listeners import changed, suspended
from .rows import owner_id, resolve_rows


def row_text(table: Any) -> str:
    """One row's text: the table as TOML inline text (JSON when TOML cannot hold a value)."""
    try:
        return toml_value(dict(table))
    except TypeError:
        return json.dumps(table)


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list | tuple):
        return " ".join(_short(x) for x in v)
    return str(v)


def row_summary(text: str) -> str:
    """A row's values in a few characters for the list (``relative 0.5 0.25 1 · radius 0.4 · damage 0.9``); the text
    itself when it is not a table."""
    import tomllib

    try:
        table = json.loads(text) if text.strip().startswith('{"') else tomllib.loads("v = " + text)["v"]
    except (ValueError, tomllib.TOMLDecodeError):
        return text
    if not isinstance(table, dict):
        return text
    return " · ".join(f"{k} {_short(v)}" for k, v in table.items()) or "(empty)"


class PROCAGE_PG_table_row(bpy.types.PropertyGroup):
    """One table of a list parameter, as TOML inline text."""

    text: bpy.props.StringProperty(name="Table", update=changed,
                                   description="One table as TOML inline text, e.g. {radius = 0.5, damage = 0.8}")


def set_rows(coll: Any, tables: Any) -> None:
    """Make the rows of ``coll`` the ``tables``."""
    coll.clear()
    for t in tables:
        coll.add().text = row_text(t)


class PROCAGE_UL_table_rows(bpy.types.UIList):
    """The rows of a list parameter"""

    bl_idname = "PROCAGE_UL_table_rows"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        layout.label(text=row_summary(item.text), icon="DOT")  # the active row's text is edited below the list


def draw_tables(layout: Any, p: Any, props: Any) -> None:
    """A ``tables`` parameter: a UIList of its rows with add/remove/move buttons and the active row in full (an
    operator's redo panel, which has no owner to edit, gets the rows as text fields)."""
    coll = getattr(props, p.name)
    box = layout.box()
    box.label(text=f"{p.title} ({len(coll)})")
    owner = owner_id(props)
    if owner is None:
        for item in coll:
            box.prop(item, "text", text="")
        return
    row = box.row()
    row.template_list(PROCAGE_UL_table_rows.bl_idname, props.path_from_id(p.name), props, p.name, props,
                      f"{p.name}_index", rows=3)
    side = row.column(align=True)
    path = props.path_from_id(p.name)
    index = getattr(props, f"{p.name}_index")
    for action, icon in (("ADD", "ADD"), ("REMOVE", "REMOVE"), ("UP", "TRIA_UP"), ("DOWN", "TRIA_DOWN")):
        op = side.operator(PROCAGE_OT_table_edit.bl_idname, text="", icon=icon)
        op.id_type, op.id_name, op.data_path, op.action, op.index = type(owner).__name__, owner.name, path, action, \
            index
    if 0 <= index < len(coll):
        box.prop(coll[index], "text", text="")


class PROCAGE_OT_table_edit(bpy.types.Operator):
    """Add, remove or move a row of a list parameter"""

    bl_idname = "procage.table_edit"
    bl_label = "Edit Row"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    id_type: bpy.props.StringProperty(options={"HIDDEN"})
    id_name: bpy.props.StringProperty(options={"HIDDEN"})
    data_path: bpy.props.StringProperty(options={"HIDDEN"})
    action: bpy.props.EnumProperty(items=[("ADD", "Add", "Add a row after the active one (a copy of it)"),
                                          ("REMOVE", "Remove", "Remove the active row"),
                                          ("UP", "Up", "Move the active row one place up"),
                                          ("DOWN", "Down", "Move the active row one place down")])
    index: bpy.props.IntProperty(min=0)

    @classmethod
    def description(cls, context, properties):
        return {"ADD": "Add a row (a copy of the active one)", "REMOVE": "Remove the active row",
                "UP": "Move the active row up", "DOWN": "Move the active row down"}.get(properties.action, "")

    def execute(self, context):
        got = resolve_rows(self)
        if got is None:
            return {"CANCELLED"}
        owner, coll = got
        parent_path, _, name = self.data_path.rpartition(".")
        parent = owner.path_resolve(parent_path) if parent_path else owner
        n, i = len(coll), self.index
        with suspended():
            if self.action == "ADD":
                item = coll.add()
                item.text = coll[i].text if i < n else "{}"
                coll.move(len(coll) - 1, min(i + 1, len(coll) - 1))
                j = min(i + 1, len(coll) - 1)
            elif self.action == "REMOVE" and i < n:
                coll.remove(i)
                j = max(min(i, len(coll) - 1), 0)
            elif self.action == "UP" and 0 < i < n:
                coll.move(i, i - 1)
                j = i - 1
            elif self.action == "DOWN" and i < n - 1:
                coll.move(i, i + 1)
                j = i + 1
            else:
                return {"CANCELLED"}
            setattr(parent, f"{name}_index", j)
        changed(parent, context)
        return {"FINISHED"}


CLASSES = (PROCAGE_PG_table_row, PROCAGE_UL_table_rows, PROCAGE_OT_table_edit)
"""Registered by ``ui/schema_props.register`` before the groups that use the row."""
