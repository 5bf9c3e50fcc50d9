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
table      StringProperty holding JSON or a TOML inline value, validated through the schema
tables     CollectionProperty of :class:`tables.PROCAGE_PG_table_row` (one TOML inline table per row, drawn as a
           UIList with add/remove/move) plus ``<name>_index``, the active row
=========  ====================================================================================

Each kind is one row of :data:`PROP_KINDS`: its property factory, read, write and draw (core/schema.py's
``KIND_TABLE`` holds the same kinds' parsing and checks). :func:`to_params` turns properties into the core's
frozen parameters through ``NodeSchema.parse`` (so every error is the core's, naming the key and the value);
:func:`from_params` is its inverse and :func:`draw_params` draws any of them. The section rows are in
``ui/sections.py``, the change listeners every property calls in ``ui/listeners.py``.

Float properties are stored as float32 by Blender; values read back are the shortest decimal that
gives the same float32 (0.8 stays 0.8), so a preset loaded into Blender gives the same parameters.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import bpy
import numpy as np

from ...core.errors import ProblemList
from ...core.schema import KINDS, NodeSchema, Size, get_node_type, node_types
from . import sections, tables
from .listeners import changed, suspended

_INT_MIN, _INT_MAX = -(2**31), 2**31 - 1
_OPERATOR_RESERVED = {"bl_idname", "bl_label", "bl_options", "bl_description", "layout", "properties", "report",
                      "options", "name", "type", "execute", "invoke", "draw", "poll", "modal", "cancel"}

_GROUPS: dict[str, type] = {}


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


# ---------------------------------------------------------------------------------------- the kinds
def _float_kw(p: Any) -> tuple[dict[str, Any], Callable[[float], float]]:
    """Subtype/unit keywords of a float parameter and the conversion of its values into Blender's (radians
    for "deg")."""
    if p.unit == "deg":
        return {"subtype": "ANGLE", "unit": "ROTATION"}, math.radians
    if p.unit == "m":
        return {"subtype": "DISTANCE", "unit": "LENGTH"}, float
    return {}, float


def _define_float(p: Any, kw: dict[str, Any], operator: bool) -> dict[str, Any]:
    extra, conv = _float_kw(p)
    return {p.name: bpy.props.FloatProperty(default=conv(float(p.default)), **extra,
                                            **_bounds(p, p.unit == "deg"), **kw)}


def _define_enum(p: Any, kw: dict[str, Any], operator: bool) -> dict[str, Any]:
    items = [(c, c.replace("_", " ").capitalize() if c.islower() else c, f"{p.title}: {c}") for c in p.choices]
    return {p.name: bpy.props.EnumProperty(items=items, default=p.default, **kw)}


def _define_vec3(p: Any, kw: dict[str, Any], operator: bool) -> dict[str, Any]:
    angle = p.unit == "deg"
    d = tuple(float(v) for v in p.default)
    sub = "EULER" if angle else ("XYZ_LENGTH" if p.unit == "m" else "XYZ")
    return {p.name: bpy.props.FloatVectorProperty(size=3, subtype=sub, default=tuple(math.radians(v) for v in d)
                                                  if angle else d, **_bounds(p, angle), **kw)}


def _define_string(text: Callable[[Any], str]) -> Callable[[Any, dict[str, Any], bool], dict[str, Any]]:
    """A StringProperty holding ``text(p.default)`` by default."""
    return lambda p, kw, operator: {p.name: bpy.props.StringProperty(default=text(p.default), **kw)}


def _define_size(p: Any, kw: dict[str, Any], operator: bool) -> dict[str, Any]:
    size = Size(1.0) if p.default is None else _as_size(p.default)
    return {p.name: bpy.props.FloatProperty(default=size.value, min=0.0, soft_max=100.0, **kw),
            f"{p.name}_relative": bpy.props.BoolProperty(
                name="Relative", description=f"{p.title} is a relative weight (r) instead of metres",
                default=size.relative, update=changed)}


def _define_sections(p: Any, kw: dict[str, Any], operator: bool) -> dict[str, Any]:
    out = {p.name: bpy.props.CollectionProperty(type=sections.PROCAGE_PG_section, name=p.title,
                                                description=p.description)}
    if operator:
        out[f"{p.name}_count"] = bpy.props.IntProperty(name="Sections", description="Number of sections",
                                                       default=0, min=0, max=256, options={"SKIP_SAVE"})
    return out


def _define_tables(p: Any, kw: dict[str, Any], operator: bool) -> dict[str, Any]:
    return {p.name: bpy.props.CollectionProperty(type=tables.PROCAGE_PG_table_row, name=p.title,
                                                description=p.description),
            f"{p.name}_index": bpy.props.IntProperty(name="Active Row", min=0, default=0,
                                                     description=f"The row of {p.title} being edited")}


def _read_tables(p: Any, props: Any) -> Any:
    return [_parse_text_table(row.text) for row in getattr(props, p.name)]


def _write_tables(p: Any, props: Any, value: Any, plain: Any) -> None:
    tables.set_rows(getattr(props, p.name), plain)
    setattr(props, f"{p.name}_index", 0)


def _read_float(p: Any, props: Any) -> float:
    v = getattr(props, p.name)
    return _f32(math.degrees(v)) if p.unit == "deg" else _f32(v)


def _read_vec3(p: Any, props: Any) -> list[float]:
    return [_f32(math.degrees(x)) if p.unit == "deg" else _f32(x) for x in getattr(props, p.name)]


def _read_as_is(p: Any, props: Any) -> Any:
    return getattr(props, p.name)


def _write_as_is(p: Any, props: Any, value: Any, plain: Any) -> None:
    setattr(props, p.name, value)


def _write_float(p: Any, props: Any, value: Any, plain: Any) -> None:
    setattr(props, p.name, math.radians(value) if p.unit == "deg" else float(value))


def _write_vec3(p: Any, props: Any, value: Any, plain: Any) -> None:
    setattr(props, p.name, tuple(math.radians(x) if p.unit == "deg" else float(x) for x in value))


def _write_text(text: Callable[[Any], str]) -> Callable[[Any, Any, Any, Any], None]:
    """Write ``text(value)`` into the parameter's StringProperty."""
    return lambda p, props, value, plain: setattr(props, p.name, text(value))


def _write_size(p: Any, props: Any, value: Any, plain: Any) -> None:
    setattr(props, p.name, value.value)
    setattr(props, f"{p.name}_relative", value.relative)


def _write_sections(p: Any, props: Any, value: Any, plain: Any) -> None:
    sections.set_sections(getattr(props, p.name), value)
    if hasattr(props, f"{p.name}_count"):
        setattr(props, f"{p.name}_count", len(value))


def _draw_prop(layout: Any, p: Any, props: Any) -> None:
    layout.prop(props, p.name)


def _draw_enum(layout: Any, p: Any, props: Any) -> None:
    if len(p.choices) <= 4:
        row = layout.row(align=True)
        row.prop(props, p.name, expand=True)
    else:
        layout.prop(props, p.name)


def _draw_size(layout: Any, p: Any, props: Any) -> None:
    row = layout.row(align=True)
    row.prop(props, p.name)
    row.prop(props, f"{p.name}_relative", text="", icon="FULLSCREEN_ENTER")


@dataclass(frozen=True)
class PropKind:
    """The Blender side of one parameter kind (a row of :data:`PROP_KINDS`; core/schema.py's ``KIND_TABLE``
    reads and checks the values).

    define : ``(param, kw, operator) -> {name: property}``: the parameter's property (``kw``: its name,
    description and update callback) and the helper properties beside it (for an operator when ``operator``);
    read : ``(param, props) -> value`` as a preset would hold it (not validated);
    write : ``(param, props, value, plain)``: set the properties from the parsed ``value`` (``plain``: its
    TOML-able form); draw : ``(layout, param, props)``: the parameter's row in a panel."""

    define: Callable[[Any, dict[str, Any], bool], dict[str, Any]]
    read: Callable[[Any, Any], Any]
    write: Callable[[Any, Any, Any, Any], None]
    draw: Callable[[Any, Any, Any], None] = _draw_prop


_JSON = PropKind(_define_string(json.dumps), lambda p, props: _parse_text_table(getattr(props, p.name)),
                 lambda p, props, value, plain: setattr(props, p.name, json.dumps(plain)))

PROP_KINDS: dict[str, PropKind] = {
    "float": PropKind(_define_float, _read_float, _write_float),
    "int": PropKind(lambda p, kw, op: {p.name: bpy.props.IntProperty(default=int(p.default), **_int_bounds(p),
                                                                     **kw)},
                    lambda p, props: int(getattr(props, p.name)), _write_as_is),
    "bool": PropKind(lambda p, kw, op: {p.name: bpy.props.BoolProperty(default=bool(p.default), **kw)},
                     _read_as_is, _write_as_is),
    "str": PropKind(_define_string(str), _read_as_is, _write_as_is),
    "enum": PropKind(_define_enum, _read_as_is, _write_as_is, _draw_enum),
    "vec3": PropKind(_define_vec3, _read_vec3, _write_vec3),
    "floats": PropKind(_define_string(lambda v: ", ".join(_fmt(x) for x in v)),
                       lambda p, props: [_number_or_raw(t) for t in _split(getattr(props, p.name))],
                       _write_text(lambda v: ", ".join(_fmt(x) for x in v))),
    "strs": PropKind(_define_string(", ".join), lambda p, props: _split(getattr(props, p.name)),
                     _write_text(", ".join)),
    "size": PropKind(_define_size,
                     lambda p, props: _size_value(getattr(props, p.name), getattr(props, f"{p.name}_relative")),
                     _write_size, _draw_size),
    "sections": PropKind(_define_sections,
                         lambda p, props: sections.rows_table(getattr(props, p.name), _f32, _fmt),
                         _write_sections, sections.draw_sections),
    "table": _JSON,
    "tables": PropKind(_define_tables, _read_tables, _write_tables, tables.draw_tables),
}
"""Per parameter kind: the Blender property factory, read, write and draw (see :class:`PropKind`)."""

if set(PROP_KINDS) != set(KINDS):  # pragma: no cover - a kind added to core/schema.py needs its row here
    raise AssertionError(f"PROP_KINDS and core.schema.KINDS differ: {sorted(set(PROP_KINDS) ^ set(KINDS))}")


# ---------------------------------------------------------------------------------------- generation
def aux_names(schema: NodeSchema, operator: bool = False) -> set[str]:
    """Names of the helper properties generated beside the parameters (``<size>_relative``, ``<sections>_count``)."""
    out = set()
    for p in schema.params:
        out |= set(PROP_KINDS[p.kind].define(p, {}, operator)) - {p.name}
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
        kw: dict[str, Any] = {"name": p.title, "description": p.description or p.title, "update": changed}
        ann.update(PROP_KINDS[p.kind].define(p, kw, operator))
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
    """Give empty section and table collections their schema default (collections have no default of their
    own)."""
    with suspended():
        for p in schema.params:
            if p.kind == "sections" and (not only_empty or len(getattr(props, p.name)) == 0):
                sections.set_sections(getattr(props, p.name), p.coerce(p.default) if p.default else ())
            elif p.kind == "tables" and (not only_empty or len(getattr(props, p.name)) == 0):
                tables.set_rows(getattr(props, p.name), [dict(t) for t in p.default])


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
    return {p.name: PROP_KINDS[p.kind].read(p, props) for p in schema.params}


_PARSED: dict = {}
"""Parameter instances made by :func:`to_params`, by schema and raw table: the frame handler asks for the stack's
parameters on every frame, and a table parses to the same frozen instance every time."""
_PARSED_MAX = 512


def _hashable(value: Any) -> Any:
    """A hashable twin of a raw table value (lists and tuples as tuples, dicts as sorted item tuples), tagged by
    type so that values that compare equal across types (1 and 1.0 and True) stay apart."""
    if isinstance(value, Mapping):
        return ("m", tuple(sorted((str(k), _hashable(v)) for k, v in value.items())))
    if isinstance(value, list | tuple):
        return ("l", tuple(_hashable(v) for v in value))
    if isinstance(value, float):  # -0.0 and 0.0 (and every NaN) apart
        return ("f", repr(value))
    return (type(value).__name__, value)


def to_params(schema: NodeSchema, props: Any, where: str = "", key: str = "") -> Any:
    """The core parameter instance of ``props``, validated by ``NodeSchema.parse``; raises ProblemList (a table
    that parsed once gives the kept instance: parameter instances are frozen)."""
    table = to_table(schema, props)
    try:
        memo = (schema.type, _hashable(table))
        hash(memo)
    except TypeError:
        memo = None
    hit = _PARSED.get(memo) if memo is not None else None
    if hit is not None:
        return hit
    params, problems = schema.parse(table, where or schema.type, key)
    if problems:
        raise ProblemList(problems)
    if memo is not None:
        if len(_PARSED) >= _PARSED_MAX:
            _PARSED.clear()
        _PARSED[memo] = params
    return params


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
            PROP_KINDS[p.kind].write(p, props, getattr(params, p.name), plain[p.name])


def section_args(sections: list[Any]) -> list[dict[str, Any]]:
    """Operator keyword value for a ``sections`` parameter from sizes, ``{size, symbol}`` tables and one
    ``{repeat = [...]}`` group, e.g.
    ``section_args([2, "1r", {"size": 0.8, "symbol": "window"}])`` (scripts must give every field)."""
    out = []
    for s in sections:
        if isinstance(s, Mapping) and "repeat" in s:  # a repeat group: its rows marked repeat
            out.extend(dict(row, repeat=True) for row in section_args(list(s["repeat"])))
            continue
        size, symbol = (s.get("size"), s.get("symbol", "")) if isinstance(s, Mapping) else (s, "")
        z = _as_size(size)
        out.append({"name": "", "value": z.value, "relative": z.relative, "fraction": z.fraction, "repeat": False,
                    "symbol": symbol})
    return out


# ---------------------------------------------------------------------------------------- drawing
def draw_params(layout: Any, schema: NodeSchema, props: Any, skip: tuple[str, ...] = ()) -> None:
    """Draw every parameter of ``schema`` from ``props`` (a generated group or an operator's properties)."""
    col = layout.column(align=False)
    col.use_property_split = True
    col.use_property_decorate = False
    for p in schema.params:
        if p.name in skip:
            continue
        PROP_KINDS[p.kind].draw(col, p, props)


# ---------------------------------------------------------------------------------------- registration
def register() -> None:
    """Register the section row, the editing operator and one PropertyGroup per registered node type."""
    for cls in (*sections.CLASSES, *tables.CLASSES):
        bpy.utils.register_class(cls)
    for schema in all_schemas():
        bpy.utils.register_class(group_class(schema))


def unregister() -> None:
    """Unregister everything :func:`register` registered."""
    for cls in reversed(list(_GROUPS.values())):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
    _GROUPS.clear()
    for cls in reversed((*sections.CLASSES, *tables.CLASSES)):
        bpy.utils.unregister_class(cls)
