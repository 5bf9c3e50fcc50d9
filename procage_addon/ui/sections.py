"""The sections of a split (``sections`` parameters): the row each one is, drawn as an editable list.

A ``sections`` parameter is a CollectionProperty of :class:`PROCAGE_PG_section`: per row a size with its CGA kind
(metres, floating ``~x`` or a fraction ``'x`` of the scope), whether it belongs to the split's repeat group
``{…}*`` (the rows marked ``*`` together, one group per split) and the symbol. :func:`rows_table` and
:func:`set_sections` turn rows into the ``sections`` value of a preset and back, so a preset's fractions and repeat
group survive the panel. In a panel (:func:`draw_sections`) the rows of an object's or a scene's node get
up/down/remove buttons and an Add Section button: the operator :class:`PROCAGE_OT_section_edit`; an operator's
redo panel gets the row count.
"""

from __future__ import annotations

from typing import Any

import bpy

from ...core.schema import Section, parse_size
from .listeners import changed, suspended
from .rows import owner_id, resolve_rows


def _one_kind(name: str, other: str):
    """Update callback of the ``name`` flag: a size is floating or a fraction, not both (setting one clears the
    other), then the usual listeners."""
    def update(self: Any, context: Any) -> None:
        if getattr(self, name) and getattr(self, other):
            setattr(self, other, False)  # its own update calls the listeners
            return
        changed(self, context)
    return update


class PROCAGE_PG_section(bpy.types.PropertyGroup):
    """One successor of a split: its size (metres, a floating weight or a fraction of the scope), whether it is part
    of the split's repeat group, and the symbol it gets."""

    value: bpy.props.FloatProperty(name="Size", description="Metres; a weight when floating; a share of the scope's "
                                   "length when a fraction", default=1.0, min=0.0, soft_max=100.0, update=changed)
    relative: bpy.props.BoolProperty(name="Floating", description="A floating weight (CGA ~x, the thesis' xr): "
                                     "shares what the absolute sizes leave", default=False,
                                     update=_one_kind("relative", "fraction"))
    fraction: bpy.props.BoolProperty(name="Fraction", description="A fraction of the scope's length (CGA 'x)",
                                     default=False, update=_one_kind("fraction", "relative"))
    repeat: bpy.props.BoolProperty(name="Repeat", description="Part of the split's repeat group (CGA {…}*): the "
                                   "rows marked together repeat along the room the others leave", default=False,
                                   update=changed)
    symbol: bpy.props.StringProperty(name="Symbol", description="Symbol of this section (empty keeps the old one)",
                                     default="", update=changed)


def _size_of(row: Any, f32: Any, fmt: Any) -> Any:
    v = f32(row.value)
    if row.fraction:
        return f"'{fmt(v)}"
    return f"{fmt(v)}r" if row.relative else v


def rows_table(coll: Any, f32: Any = float, fmt: Any = "{:g}".format) -> list[Any]:
    """The ``sections`` value of the rows of ``coll`` (as a preset holds it): ``{size, symbol}`` tables, the rows
    marked repeat together as ``{repeat = [...]}`` in their place (rows marked apart make two groups, which the
    schema refuses: one repeat group per split). ``f32``/``fmt``: how a row's value is rounded and written."""
    out: list[Any] = []
    group: list[Any] | None = None
    for row in coll:
        item = {"size": _size_of(row, f32, fmt), "symbol": row.symbol}
        if row.repeat:
            if group is None:
                group = []
                out.append({"repeat": group})
            group.append(item)
        else:
            group = None
            out.append(item)
    return out


def set_sections(coll: Any, sections: Any) -> None:
    """Make the rows of ``coll`` the ``sections`` (Section objects or sizes); a repeat group's sections become rows
    marked repeat."""
    coll.clear()
    for s in sections:
        if not isinstance(s, Section):
            s = Section(parse_size(s))
        for one, rep in ((x, True) for x in s.repeat) if s.repeat else ((s, False),):
            item = coll.add()
            item.value = one.size.value
            item.relative = one.size.relative
            item.fraction = one.size.fraction
            item.repeat = rep
            item.symbol = one.symbol


def draw_sections(layout: Any, p: Any, props: Any) -> None:
    """The rows of the ``sections`` parameter ``p`` of ``props``, with their editing buttons."""
    box = layout.box()
    coll = getattr(props, p.name)
    head = box.row()
    head.label(text=f"{p.title} ({len(coll)})")
    owner = owner_id(props)
    path = props.path_from_id(p.name) if owner is not None else ""
    if owner is None and hasattr(props, f"{p.name}_count"):
        head.prop(props, f"{p.name}_count", text="")
    grid = box.column(align=True)
    for i, s in enumerate(coll):
        row = grid.row(align=True)
        row.prop(s, "value", text="")
        row.prop(s, "relative", text="~", toggle=True)
        row.prop(s, "fraction", text="'", toggle=True)
        row.prop(s, "repeat", text="*", toggle=True)
        row.prop(s, "symbol", text="")
        if owner is not None:
            for action, icon in (("UP", "TRIA_UP"), ("DOWN", "TRIA_DOWN"), ("REMOVE", "X")):
                op = row.operator("procage.section_edit", text="", icon=icon)
                op.id_type, op.id_name, op.data_path, op.action, op.index = (
                    type(owner).__name__, owner.name, path, action, i)
    if owner is not None:
        op = box.operator("procage.section_edit", text="Add Section", icon="ADD")
        op.id_type, op.id_name, op.data_path, op.action, op.index = (type(owner).__name__, owner.name, path,
                                                                     "ADD", len(coll))


class PROCAGE_OT_section_edit(bpy.types.Operator):
    """Add, remove or move a section of a split"""

    bl_idname = "procage.section_edit"
    bl_label = "Edit Section"
    bl_options = {"REGISTER", "UNDO", "INTERNAL"}

    id_type: bpy.props.StringProperty(options={"HIDDEN"})
    id_name: bpy.props.StringProperty(options={"HIDDEN"})
    data_path: bpy.props.StringProperty(options={"HIDDEN"})
    action: bpy.props.EnumProperty(items=[("ADD", "Add", "Add a section"), ("REMOVE", "Remove", "Remove the section"),
                                          ("UP", "Up", "Move the section one place up"),
                                          ("DOWN", "Down", "Move the section one place down")])
    index: bpy.props.IntProperty(min=0)

    def execute(self, context):
        got = resolve_rows(self)
        if got is None:
            return {"CANCELLED"}
        owner, coll = got
        n, i = len(coll), self.index
        with suspended():
            if self.action == "ADD":
                item = coll.add()
                item.value, item.relative = 1.0, True
                coll.move(len(coll) - 1, min(i, len(coll) - 1))
            elif self.action == "REMOVE" and i < n:
                coll.remove(i)
            elif self.action == "UP" and 0 < i < n:
                coll.move(i, i - 1)
            elif self.action == "DOWN" and i < n - 1:
                coll.move(i, i + 1)
            else:
                return {"CANCELLED"}
        parent = owner.path_resolve(self.data_path.rsplit(".", 1)[0]) if "." in self.data_path else owner
        changed(parent, context)
        return {"FINISHED"}


CLASSES = (PROCAGE_PG_section, PROCAGE_OT_section_edit)
"""Registered by ``ui/schema_props.register`` before the groups that use the row."""
