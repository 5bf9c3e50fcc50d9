"""Blender properties generated from the core node schemas (core/schema.py) — never written by hand.

For every node type one PropertyGroup class ``PROCAGE_PG_<type>`` is generated; operators get the same
properties from :func:`annotations` with ``operator=True``. Parameter kinds map to:

=========  ====================================================================================
float      FloatProperty (min/max from the schema; unit "m" → DISTANCE, "deg" → ANGLE in radians)
int        IntProperty; bool BoolProperty; str StringProperty; enum EnumProperty
vec3       FloatVectorProperty (XYZ_LENGTH for "m", EULER for "deg")
floats     StringProperty "1, 2.5, 3"; strs StringProperty "wall, roof" (comma separated)
size       FloatProperty ``<name>`` plus BoolProperty ``<name>_relative``
sections   CollectionProperty of :class:`PROCAGE_PG_section` (value, relative, symbol); operators also get
           ``<name>_count`` (the number of rows, for their redo panel)
table(s)   StringProperty holding JSON or a TOML inline value, validated through the schema
=========  ====================================================================================

:func:`to_params` turns properties into the core's frozen parameters through ``NodeSchema.parse`` (so
every error is the core's, naming the key and the value); :func:`from_params` is its inverse and
:func:`draw_params` draws any of them.

Float properties are stored as float32 by Blender; values read back are the shortest decimal that
gives the same float32 (0.8 stays 0.8), so a preset loaded into Blender gives the same parameters.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import tomllib
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import bpy
import numpy as np

from ...core.errors import ProblemList
from ...core.schema import NodeSchema, Section, Size, get_node_type, node_types

_INT_MIN, _INT_MAX = -(2**31), 2**31 - 1
_OPERATOR_RESERVED = {"bl_idname", "bl_label", "bl_options", "bl_description", "layout", "properties", "report",
                      "options", "name", "type", "execute", "invoke", "draw", "poll", "modal", "cancel"}

_GROUPS: dict[str, type] = {}
_listeners: list[Callable[[Any, Any], None]] = []
_suspend = 0


# ---------------------------------------------------------------------------------------- change listeners
def add_listener(fn: Callable[[Any, Any], None]) -> None:
    """Call ``fn(changed_struct, context)`` after any generated property changes (not while suspended)."""
    if fn not in _listeners:
        _listeners.append(fn)


def remove_listener(fn: Callable[[Any, Any], None]) -> None:
    """Stop calling ``fn``."""
    if fn in _listeners:
        _listeners.remove(fn)


@contextlib.contextmanager
def suspended() -> Iterator[None]:
    """No listener is called inside this block (bulk edits such as loading a preset)."""
    global _suspend
    _suspend += 1
    try:
        yield
    finally:
        _suspend -= 1


def is_suspended() -> bool:
    """True inside :func:`suspended`."""
    return _suspend > 0


def _changed(self: Any, context: Any) -> None:
    if _suspend:
        return
    for fn in list(_listeners):
        fn(self, context)


# ---------------------------------------------------------------------------------------- the section row
class PROCAGE_PG_section(bpy.types.PropertyGroup):
    """One successor of a split: its size (metres or relative weight) and the symbol it gets."""

    value: bpy.props.FloatProperty(name="Size", description="Metres, or a weight when relative", default=1.0,
                                   min=0.0, soft_max=100.0, update=_changed)
    relative: bpy.props.BoolProperty(name="Relative", description="A relative weight (r) instead of metres",
                                     default=False, update=_changed)
    symbol: bpy.props.StringProperty(name="Symbol", description="Symbol of this section (empty keeps the old one)",
                                     default="", update=_changed)


# ---------------------------------------------------------------------------------------- generation
def _f32(v: float) -> float:
    """The shortest decimal with the same float32 value (what Blender stores)."""
    return float(str(np.float32(v)))


def _fmt(v: float) -> str:
    return repr(float(v))


def _bounds(p: Any, angle: bool) -> dict[str, float]:
    out: dict[str, float] = {}
    conv = math.radians if angle else float
    if p.min is not None:
        out["min"] = conv(p.min)
    if p.max is not None:
        out["max"] = conv(p.max)
    return out


def _int_bounds(p: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    if p.min is not None:
        out["min"] = int(max(_INT_MIN, math.ceil(p.min)))
    if p.max is not None:
        out["max"] = int(min(_INT_MAX, math.floor(p.max)))
    return out


def aux_names(schema: NodeSchema, operator: bool = False) -> set[str]:
    """Names of the helper properties generated beside the parameters (``<size>_relative``, ``<sections>_count``)."""
    out = set()
    for p in schema.params:
        if p.kind == "size":
            out.add(f"{p.name}_relative")
        elif p.kind == "sections" and operator:
            out.add(f"{p.name}_count")
    return out


def annotations(schema: NodeSchema, operator: bool = False) -> dict[str, Any]:
    """Blender property definitions for every parameter of ``schema`` (for a PropertyGroup, or for an
    operator when ``operator``)."""
    names = {p.name for p in schema.params}
    clash = names & aux_names(schema, operator)
    if operator:
        clash |= names & _OPERATOR_RESERVED
    if clash:
        raise ValueError(f"node {schema.type!r}: parameter names {sorted(clash)} clash with generated properties")
    ann: dict[str, Any] = {}
    for p in schema.params:
        kw: dict[str, Any] = {"name": p.title, "description": p.description or p.title, "update": _changed}
        k = p.kind
        if k == "float":
            angle = p.unit == "deg"
            d = float(p.default)
            if angle:
                ann[p.name] = bpy.props.FloatProperty(default=math.radians(d), subtype="ANGLE", unit="ROTATION",
                                                      **_bounds(p, True), **kw)
            elif p.unit == "m":
                ann[p.name] = bpy.props.FloatProperty(default=d, subtype="DISTANCE", unit="LENGTH",
                                                      **_bounds(p, False), **kw)
            else:
                ann[p.name] = bpy.props.FloatProperty(default=d, **_bounds(p, False), **kw)
        elif k == "int":
            ann[p.name] = bpy.props.IntProperty(default=int(p.default), **_int_bounds(p), **kw)
        elif k == "bool":
            ann[p.name] = bpy.props.BoolProperty(default=bool(p.default), **kw)
        elif k == "str":
            ann[p.name] = bpy.props.StringProperty(default=str(p.default), **kw)
        elif k == "enum":
            items = [(c, c.replace("_", " ").capitalize() if c.islower() else c, f"{p.title}: {c}")
                     for c in p.choices]
            ann[p.name] = bpy.props.EnumProperty(items=items, default=p.default, **kw)
        elif k == "vec3":
            angle = p.unit == "deg"
            d = tuple(float(v) for v in p.default)
            sub = "EULER" if angle else ("XYZ_LENGTH" if p.unit == "m" else "XYZ")
            ann[p.name] = bpy.props.FloatVectorProperty(
                size=3, subtype=sub, default=tuple(math.radians(v) for v in d) if angle else d,
                **_bounds(p, angle), **kw)
        elif k == "floats":
            ann[p.name] = bpy.props.StringProperty(default=", ".join(_fmt(v) for v in p.default), **kw)
        elif k == "strs":
            ann[p.name] = bpy.props.StringProperty(default=", ".join(p.default), **kw)
        elif k == "size":
            size = Size(1.0) if p.default is None else _as_size(p.default)
            ann[p.name] = bpy.props.FloatProperty(default=size.value, min=0.0, soft_max=100.0, **kw)
            ann[f"{p.name}_relative"] = bpy.props.BoolProperty(
                name="Relative", description=f"{p.title} is a relative weight (r) instead of metres",
                default=size.relative, update=_changed)
        elif k == "sections":
            ann[p.name] = bpy.props.CollectionProperty(type=PROCAGE_PG_section, name=p.title,
                                                       description=p.description)
            if operator:
                ann[f"{p.name}_count"] = bpy.props.IntProperty(
                    name="Sections", description="Number of sections", default=0, min=0, max=256,
                    options={"SKIP_SAVE"})
        elif k in ("table", "tables"):
            ann[p.name] = bpy.props.StringProperty(default=json.dumps(p.default), **kw)
        else:  # pragma: no cover - KINDS is closed
            raise AssertionError(k)
    return ann


def _as_size(v: Any) -> Size:
    from ...core.schema import parse_size

    return parse_size(v)


def group_class(schema_or_type: NodeSchema | str) -> type:
    """The generated PropertyGroup class of a node type (created on first use, registered by :func:`register`)."""
    schema = schema_or_type if isinstance(schema_or_type, NodeSchema) else get_node_type(schema_or_type).schema
    cls = _GROUPS.get(schema.type)
    if cls is None:
        cls = type(f"PROCAGE_PG_{schema.type}", (bpy.types.PropertyGroup,), {
            "__annotations__": annotations(schema),
            "__doc__": f"Parameters of the {schema.label or schema.type} node (generated from its schema)",
        })
        _GROUPS[schema.type] = cls
    return cls


def all_schemas() -> list[NodeSchema]:
    """Every registered node schema, in registration order."""
    return [t.schema for t in node_types()]


# ---------------------------------------------------------------------------------------- values
def _split(text: str) -> list[str]:
    return [t.strip() for t in re.split(r"[,;]", text) if t.strip()]


def _number_or_raw(tok: str) -> Any:
    try:
        return float(tok)
    except ValueError:
        return tok


def _parse_text_table(text: str) -> Any:
    text = text.strip()
    if not text:
        return text
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return tomllib.loads("v = " + text)["v"]
    except tomllib.TOMLDecodeError:
        return text  # the schema rejects it, naming the key and the text


def _size_value(value: float, relative: bool) -> Any:
    v = _f32(value)
    return f"{_fmt(v)}r" if relative else v


def fill_defaults(schema: NodeSchema, props: Any, only_empty: bool = True) -> None:
    """Give empty section collections their schema default (collections have no default of their own)."""
    with suspended():
        for p in schema.params:
            if p.kind == "sections" and (not only_empty or len(getattr(props, p.name)) == 0):
                _set_sections(getattr(props, p.name), p.coerce(p.default) if p.default else ())


def sync_counts(schema: NodeSchema, props: Any) -> None:
    """Operators: resize section collections to their ``<name>_count`` (when set), then record the count."""
    with suspended():
        for p in schema.params:
            if p.kind != "sections":
                continue
            coll, key = getattr(props, p.name), f"{p.name}_count"
            want = getattr(props, key, 0)
            if want and want != len(coll):
                while len(coll) < want:
                    item = coll.add()
                    item.value, item.relative = 1.0, True
                while len(coll) > want:
                    coll.remove(len(coll) - 1)
            if hasattr(props, key):
                setattr(props, key, len(coll))


def to_table(schema: NodeSchema, props: Any) -> dict[str, Any]:
    """The raw parameter table of ``props`` as a preset would hold it (not validated)."""
    out: dict[str, Any] = {}
    for p in schema.params:
        v = getattr(props, p.name)
        k = p.kind
        if k == "float":
            out[p.name] = _f32(math.degrees(v)) if p.unit == "deg" else _f32(v)
        elif k == "int":
            out[p.name] = int(v)
        elif k in ("bool", "str", "enum"):
            out[p.name] = v
        elif k == "vec3":
            out[p.name] = [_f32(math.degrees(x)) if p.unit == "deg" else _f32(x) for x in v]
        elif k == "floats":
            out[p.name] = [_number_or_raw(t) for t in _split(v)]
        elif k == "strs":
            out[p.name] = _split(v)
        elif k == "size":
            out[p.name] = _size_value(v, getattr(props, f"{p.name}_relative"))
        elif k == "sections":
            out[p.name] = [{"size": _size_value(s.value, s.relative), "symbol": s.symbol} for s in v]
        elif k in ("table", "tables"):
            out[p.name] = _parse_text_table(v)
    return out


def to_params(schema: NodeSchema, props: Any, where: str = "", key: str = "") -> Any:
    """The core parameter instance of ``props``, validated by ``NodeSchema.parse``; raises ProblemList."""
    params, problems = schema.parse(to_table(schema, props), where or schema.type, key)
    if problems:
        raise ProblemList(problems)
    return params


def _set_sections(coll: Any, sections: Any) -> None:
    coll.clear()
    for s in sections:
        if not isinstance(s, Section):
            s = Section(_as_size(s))
        item = coll.add()
        item.value = s.size.value
        item.relative = s.size.relative
        item.symbol = s.symbol


def from_params(schema: NodeSchema, params: Any, props: Any) -> None:
    """Set ``props`` from a parameter instance, or from a raw table (validated through the schema first,
    raising ProblemList). No listener fires; the caller decides what to update."""
    table = dict(params) if isinstance(params, Mapping) else schema.to_table(params)
    parsed, problems = schema.parse(table, schema.type)  # also coerces raw defaults ("1r" → Size)
    if problems:
        raise ProblemList(problems)
    params = parsed
    plain = schema.to_table(params)
    with suspended():
        for p in schema.params:
            v = getattr(params, p.name)
            k = p.kind
            if k == "float":
                setattr(props, p.name, math.radians(v) if p.unit == "deg" else float(v))
            elif k in ("int", "bool", "str", "enum"):
                setattr(props, p.name, v)
            elif k == "vec3":
                setattr(props, p.name, tuple(math.radians(x) if p.unit == "deg" else float(x) for x in v))
            elif k == "floats":
                setattr(props, p.name, ", ".join(_fmt(x) for x in v))
            elif k == "strs":
                setattr(props, p.name, ", ".join(v))
            elif k == "size":
                setattr(props, p.name, v.value)
                setattr(props, f"{p.name}_relative", v.relative)
            elif k == "sections":
                _set_sections(getattr(props, p.name), v)
                if hasattr(props, f"{p.name}_count"):
                    setattr(props, f"{p.name}_count", len(v))
            elif k in ("table", "tables"):
                setattr(props, p.name, json.dumps(plain[p.name]))


def section_args(sections: list[Any]) -> list[dict[str, Any]]:
    """Operator keyword value for a ``sections`` parameter from sizes or ``{size, symbol}`` tables, e.g.
    ``section_args([2, "1r", {"size": 0.8, "symbol": "window"}])`` (scripts must give every field)."""
    out = []
    for s in sections:
        size, symbol = (s.get("size"), s.get("symbol", "")) if isinstance(s, Mapping) else (s, "")
        z = _as_size(size)
        out.append({"name": "", "value": z.value, "relative": z.relative, "symbol": symbol})
    return out


# ---------------------------------------------------------------------------------------- drawing
def _owner_id(props: Any) -> Any:
    idd = getattr(props, "id_data", None)
    return idd if isinstance(idd, bpy.types.Object | bpy.types.Scene) else None


def draw_params(layout: Any, schema: NodeSchema, props: Any, skip: tuple[str, ...] = ()) -> None:
    """Draw every parameter of ``schema`` from ``props`` (a generated group or an operator's properties)."""
    col = layout.column(align=False)
    col.use_property_split = True
    col.use_property_decorate = False
    for p in schema.params:
        if p.name in skip:
            continue
        if p.kind == "size":
            row = col.row(align=True)
            row.prop(props, p.name)
            row.prop(props, f"{p.name}_relative", text="", icon="FULLSCREEN_ENTER")
        elif p.kind == "sections":
            _draw_sections(col, p, props)
        elif p.kind == "enum" and len(p.choices) <= 4:
            row = col.row(align=True)
            row.prop(props, p.name, expand=True)
        else:
            col.prop(props, p.name)


def _draw_sections(layout: Any, p: Any, props: Any) -> None:
    box = layout.box()
    coll = getattr(props, p.name)
    head = box.row()
    head.label(text=f"{p.title} ({len(coll)})")
    owner = _owner_id(props)
    path = props.path_from_id(p.name) if owner is not None else ""
    if owner is None and hasattr(props, f"{p.name}_count"):
        head.prop(props, f"{p.name}_count", text="")
    grid = box.column(align=True)
    for i, s in enumerate(coll):
        row = grid.row(align=True)
        row.prop(s, "value", text="")
        row.prop(s, "relative", text="r", toggle=True)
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
    action: bpy.props.EnumProperty(items=[("ADD", "Add", ""), ("REMOVE", "Remove", ""), ("UP", "Up", ""),
                                          ("DOWN", "Down", "")])
    index: bpy.props.IntProperty(min=0)

    def execute(self, context):
        coll_of = {"Object": bpy.data.objects, "Scene": bpy.data.scenes}.get(self.id_type)
        owner = coll_of.get(self.id_name) if coll_of is not None else None
        if owner is None:
            self.report({"ERROR"}, f"{self.id_type} {self.id_name!r} not found")
            return {"CANCELLED"}
        try:
            coll = owner.path_resolve(self.data_path)
        except ValueError:
            self.report({"ERROR"}, f"{self.data_path!r} not found on {self.id_name!r}")
            return {"CANCELLED"}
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
        _changed(parent, context)
        return {"FINISHED"}


# ---------------------------------------------------------------------------------------- registration
def register() -> None:
    """Register the section row, the editing operator and one PropertyGroup per registered node type."""
    bpy.utils.register_class(PROCAGE_PG_section)
    bpy.utils.register_class(PROCAGE_OT_section_edit)
    for schema in all_schemas():
        bpy.utils.register_class(group_class(schema))


def unregister() -> None:
    """Unregister everything :func:`register` registered."""
    for cls in reversed(list(_GROUPS.values())):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
    _GROUPS.clear()
    bpy.utils.unregister_class(PROCAGE_OT_section_edit)
    bpy.utils.unregister_class(PROCAGE_PG_section)
