"""The one parameter schema of every node type.

A node type (a thesis tool: ``subdivide_facade``, ``rain_cast`` …) is described once by a
:class:`NodeSchema`: its parameters with name, kind, default, bounds, choices and description. From
that one definition come the frozen parameter dataclass the core function receives, the keys of TOML
presets (:func:`NodeSchema.parse`), and — in ``procage_addon`` — the Blender properties and panels.

Parameter kinds
---------------
``float``, ``int``, ``bool``, ``str``, ``enum`` (one of ``choices``), ``vec3`` (three floats),
``floats`` (list of floats), ``strs`` (list of strings; a TOML string is accepted as one item),
``size`` (a split size: a positive number of metres, a string ``"~<w>"`` (or the thesis' ``"<w>r"``) for a
floating weight, or ``"'<f>"`` for a fraction of the scope), ``sections`` (a list of ``{size, symbol}`` tables,
the successors of a split; sizes of zero or less are allowed there and never generated, and an item
``{repeat = [...]}`` is CGA's repeat group ``{…}*``), ``table``
(a free TOML table, for node-specific structured data such as peeling layers).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from .errors import Problem, ProblemList
from .split_sizes import Section, Size, parse_size  # noqa: F401  (Size and Section are part of its interface)

STAGES = ("mass", "component", "facade", "insert", "grid", "semantics", "simulation", "aging")
"""Pipeline stages in data-flow order; a pipeline's nodes must not go back to an earlier stage."""

@dataclass(frozen=True)
class Param:
    """One parameter of a node type."""

    name: str
    kind: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] = ()
    unit: str = ""  # "m" for lengths, "deg" for angles, "" otherwise
    label: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"parameter {self.name!r}: unknown kind {self.kind!r}")
        if self.kind == "enum" and self.default not in self.choices:
            raise ValueError(f"parameter {self.name!r}: default {self.default!r} not in {self.choices}")

    @property
    def title(self) -> str:
        """Human label for panels."""
        return self.label or self.name.replace("_", " ").capitalize()

    def coerce(self, value: Any) -> Any:
        """Convert a TOML/Python value to this parameter's type; raise ValueError(expected) when it does not fit."""
        return KIND_TABLE[self.kind].coerce(self, value)

    def _bounded(self, v: float) -> float:
        if (self.min is not None and v < self.min) or (self.max is not None and v > self.max):
            raise ValueError(self.expected())
        return v

    def expected(self) -> str:
        """A sentence describing the accepted values."""
        rng = ""
        if self.min is not None or self.max is not None:
            lo = "-inf" if self.min is None else f"{self.min:g}"
            hi = "inf" if self.max is None else f"{self.max:g}"
            rng = f" in [{lo}, {hi}]"
        return KIND_TABLE[self.kind].expected(self, rng)


class FrozenDict(dict):
    """A hashable read-only dict for ``table`` parameters (parameter dataclasses are frozen and hashed)."""

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted(self.items())))

    def _ro(self, *_a: Any, **_k: Any) -> None:
        raise TypeError("parameter tables are read-only")

    __setitem__ = __delitem__ = update = pop = popitem = clear = setdefault = _ro  # type: ignore[assignment]


def _freeze(value: Any) -> Any:
    if isinstance(value, Mapping):
        return FrozenDict({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


# ---------------------------------------------------------------------------------------- the kinds
@dataclass(frozen=True)
class Kind:
    """One parameter kind: how a value is read (from TOML, Python or the schema's default) and what it may be.

    coerce : ``(param, value) -> value`` of the kind's type, raising ValueError (``param.expected()``) when the
    value does not fit; expected : ``(param, range) -> sentence`` describing the accepted values (``range`` is
    `` in [lo, hi]`` for a bounded parameter, else "")."""

    coerce: Callable[[Param, Any], Any]
    expected: Callable[[Param, str], str]


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _coerce_float(p: Param, value: Any) -> float:
    if not _is_number(value):
        raise ValueError(p.expected())
    return p._bounded(float(value))


def _coerce_int(p: Param, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(p.expected())
    return int(p._bounded(value))


def _coerce_instance(cls: type) -> Callable[[Param, Any], Any]:
    def coerce(p: Param, value: Any) -> Any:
        if not isinstance(value, cls):
            raise ValueError(p.expected())
        return value

    return coerce


def _coerce_enum(p: Param, value: Any) -> str:
    if value not in p.choices:
        raise ValueError(p.expected())
    return value


def _coerce_vec3(p: Param, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, list | tuple) or len(value) != 3 or not all(_is_number(v) for v in value):
        raise ValueError(p.expected())
    return tuple(float(p._bounded(float(v))) for v in value)


MAX_ITEMS = {"floats": 200_000, "strs": 1_000, "sections": 1_000, "tables": 10_000}
"""The most items a list parameter takes (a footprint of 100 000 corners, 1 000 split sections …): past it a
value is refused with its length before anything is built from it."""


def _check_length(p: Param, value: Any) -> None:
    limit = MAX_ITEMS.get(p.kind)
    if limit is not None and isinstance(value, list | tuple) and len(value) > limit:
        raise ValueError(f"{p.expected()}, at most {limit:,} items (got {len(value):,})")


def _coerce_floats(p: Param, value: Any) -> tuple[float, ...]:
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = [value]
    _check_length(p, value)
    if not isinstance(value, list | tuple) or not all(_is_number(v) for v in value):
        raise ValueError(p.expected())
    return tuple(float(p._bounded(float(v))) for v in value)


def _coerce_strs(p: Param, value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    _check_length(p, value)
    if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
        raise ValueError(p.expected())
    return tuple(value)


def _coerce_size(p: Param, value: Any) -> Size:
    try:
        return parse_size(value)
    except ValueError as exc:
        raise ValueError(f"{p.expected()} ({exc})") from None


def _coerce_sections(p: Param, value: Any, nested: bool = False) -> tuple[Section, ...]:
    if not isinstance(value, list | tuple) or not value:
        raise ValueError(p.expected())
    _check_length(p, value)
    out = []
    for i, item in enumerate(value):
        if isinstance(item, Section):
            out.append(item)
            continue
        if isinstance(item, Mapping) and "repeat" in item:
            if nested or set(item) != {"repeat"}:
                raise ValueError(f"{p.expected()} (item {i}: a repeat group is {{repeat = [...]}} alone, "
                                 "not inside another repeat group)")
            try:
                group = _coerce_sections(p, item["repeat"], nested=True)
            except ValueError as exc:
                raise ValueError(f"{exc} (in the repeat group of item {i})") from None
            out.append(Section(Size(1.0, True), "", group))
            continue
        if isinstance(item, Mapping):
            unknown = set(item) - {"size", "symbol"}
            if unknown or "size" not in item:
                raise ValueError(f"{p.expected()} (item {i}: keys size and symbol)")
            size, symbol = item["size"], item.get("symbol", "")
        else:
            size, symbol = item, ""
        if not isinstance(symbol, str):
            raise ValueError(f"{p.expected()} (item {i}: symbol must be a string)")
        try:
            out.append(Section(parse_size(size, positive=False), symbol))
        except ValueError as exc:
            raise ValueError(f"{p.expected()} (item {i}: {exc})") from None
    if sum(1 for s in out if s.repeat) > 1:
        raise ValueError(f"{p.expected()} (one repeat group per split)")
    return tuple(out)


def _coerce_table(p: Param, value: Any) -> FrozenDict:
    if not isinstance(value, Mapping):
        raise ValueError(p.expected())
    return _freeze(value)


def _coerce_tables(p: Param, value: Any) -> tuple[FrozenDict, ...]:
    _check_length(p, value)
    if not isinstance(value, list | tuple) or not all(isinstance(v, Mapping) for v in value):
        raise ValueError(p.expected())
    return tuple(_freeze(v) for v in value)


def _says(text: str) -> Callable[[Param, str], str]:
    return lambda p, rng: text


KIND_TABLE: dict[str, Kind] = {
    "float": Kind(_coerce_float, lambda p, rng: f"a number{rng}"),
    "int": Kind(_coerce_int, lambda p, rng: f"a whole number{rng}"),
    "bool": Kind(_coerce_instance(bool), _says("true or false")),
    "str": Kind(_coerce_instance(str), _says("a string")),
    "enum": Kind(_coerce_enum, lambda p, rng: "one of " + ", ".join(repr(c) for c in p.choices)),
    "vec3": Kind(_coerce_vec3, lambda p, rng: f"a list of three numbers{rng}"),
    "floats": Kind(_coerce_floats, lambda p, rng: f"a list of numbers{rng}"),
    "strs": Kind(_coerce_strs, _says("a string or a list of strings")),
    "size": Kind(_coerce_size, _says("a positive size in metres or a floating weight such as '~1' (or '1r')")),
    "sections": Kind(_coerce_sections,
                     _says("a non-empty list of {size = <metres, '~N' (or 'Nr') or \"'F\">, symbol = '<name>'} "
                           "tables (or {repeat = [...]} for a repeat group)")),
    "table": Kind(_coerce_table, _says("a table")),
    "tables": Kind(_coerce_tables, _says("a list of tables")),
}
"""Every parameter kind (see the module docstring) and how its values are read and described; the Blender side
has the matching table of property factories (``procage_addon/ui/schema_props.py``)."""

KINDS = tuple(KIND_TABLE)
"""The parameter kinds, in the order of :data:`KIND_TABLE`."""


@dataclass(frozen=True)
class NodeSchema:
    """A node type: its id, stage, description and parameters.

    ``params_class`` is a frozen dataclass generated from ``params``; it is what the core function
    receives. ``reads``/``writes`` name the state layers a simulation step uses.
    """

    type: str
    stage: str
    label: str
    description: str
    params: tuple[Param, ...]
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()
    params_class: type = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise ValueError(f"node {self.type!r}: unknown stage {self.stage!r}")
        names = [p.name for p in self.params]
        if len(set(names)) != len(names) or {"type", "enabled"} & set(names):
            raise ValueError(f"node {self.type!r}: duplicate or reserved parameter names {names}")
        defaults = {}
        for p in self.params:
            # the default goes through the same conversion as a preset value (a sections default written
            # as TOML-like tables becomes Section objects, a size default a Size)
            try:
                defaults[p.name] = p.coerce(p.default)
            except ValueError as exc:
                raise ValueError(f"node {self.type!r}: default of {p.name!r} is invalid: {exc}") from None
        cls = dataclasses.make_dataclass(
            "".join(w.capitalize() for w in self.type.split("_")) + "Params",
            [(p.name, Any, dataclasses.field(default=defaults[p.name])) for p in self.params],
            frozen=True,
        )
        cls.__doc__ = f"Parameters of the {self.type!r} node: " + ", ".join(names)
        object.__setattr__(self, "params_class", cls)

    def param(self, name: str) -> Param:
        """The parameter called ``name``."""
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)

    def defaults(self) -> Any:
        """A parameter instance with every default."""
        return self.params_class()

    def parse(self, table: Mapping[str, Any], where: str = "", key: str = "") -> tuple[Any, list[Problem]]:
        """Build a parameter instance from a TOML table; collect every problem instead of stopping at one.

        Returns ``(params or None, problems)``. Unknown keys are problems too.
        """
        problems: list[Problem] = []
        values: dict[str, Any] = {}
        known = {p.name: p for p in self.params}
        for k, v in table.items():
            if k in ("type", "enabled"):
                continue
            p = known.get(k)
            if p is None:
                problems.append(Problem(where, f"{key}.{k}" if key else k, v,
                                        f"a parameter of {self.type!r}: " + ", ".join(known) if known
                                        else f"no parameters ({self.type!r} takes none)"))
                continue
            try:
                values[k] = p.coerce(v)
            except ValueError as exc:
                problems.append(Problem(where, f"{key}.{k}" if key else k, v, str(exc)))
        if problems:
            return None, problems
        return self.params_class(**values), []

    def make(self, **values: Any) -> Any:
        """Build a parameter instance from keyword values, validating each; raise ProblemList."""
        params, problems = self.parse(values, where=self.type)
        if problems:
            raise ProblemList(problems)
        return params

    def to_table(self, params: Any) -> dict[str, Any]:
        """The TOML-able table of a parameter instance (inverse of :meth:`parse`)."""
        out: dict[str, Any] = {"type": self.type}
        for p in self.params:
            out[p.name] = _plain(getattr(params, p.name))
        return out


def _plain(v: Any) -> Any:
    if isinstance(v, Size):
        return str(v) if v.relative or v.fraction else v.value
    if isinstance(v, Section):
        if v.repeat:
            return {"repeat": [_plain(x) for x in v.repeat]}
        return {"size": _plain(v.size), "symbol": v.symbol}
    if isinstance(v, Mapping):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, tuple | list):
        return [_plain(x) for x in v]
    return v


@dataclass
class NodeType:
    """A registered node type: its schema and the function that runs it."""

    schema: NodeSchema
    run: Callable[..., Any]


REGISTRY: dict[str, NodeType] = {}

VALIDATORS: dict[str, Callable[[Any], None]] = {}
"""Checks beyond the schema's kinds and bounds (e.g. the tables of weak points or peeling layers):
``fn(params)`` raises a ProcAgeError naming the parameter and value. Presets run them at load time."""


def validator(schema: NodeSchema) -> Callable[[Callable[[Any], None]], Callable[[Any], None]]:
    """Decorator: register ``fn(params) -> None`` as the load-time check of ``schema``'s node type."""

    def deco(fn: Callable[[Any], None]) -> Callable[[Any], None]:
        VALIDATORS[schema.type] = fn
        return fn

    return deco


def register(schema: NodeSchema) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: register ``fn`` as the implementation of ``schema``; ``fn.schema`` is set too."""

    def deco(fn: Callable[..., Any]) -> Callable[..., Any]:
        if schema.type in REGISTRY and REGISTRY[schema.type].run is not fn:
            raise ValueError(f"node type {schema.type!r} registered twice")
        REGISTRY[schema.type] = NodeType(schema, fn)
        fn.schema = schema  # type: ignore[attr-defined]
        return fn

    return deco


def node_types(stage: str | None = None) -> list[NodeType]:
    """Registered node types, in registration order, optionally of one stage (loads every node module)."""
    from . import nodes  # noqa: F401  (import side effect: registration)

    return [t for t in REGISTRY.values() if stage is None or t.schema.stage == stage]


def get_node_type(name: str) -> NodeType:
    """The node type called ``name``; KeyError lists the known ones."""
    from . import nodes  # noqa: F401

    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown node type {name!r}; known: {', '.join(sorted(REGISTRY))}") from None


@dataclass(frozen=True)
class Node:
    """One node of a pipeline: its type, its parameters and whether it is enabled."""

    type: str
    params: Any
    enabled: bool = True

    @property
    def schema(self) -> NodeSchema:
        """The node type's schema."""
        return get_node_type(self.type).schema


def enabled_nodes(nodes, *stages: str) -> list[tuple[Node, NodeType]]:
    """``(node, node type)`` of the enabled nodes among ``nodes`` whose stage is one of ``stages``, in order."""
    out = []
    for node in nodes:
        if node.enabled:
            nt = get_node_type(node.type)
            if nt.schema.stage in stages:
                out.append((node, nt))
    return out


@dataclass(frozen=True)
class Pipeline:
    """An ordered list of nodes (the thesis' Houdini network); presets are pipelines."""

    nodes: tuple[Node, ...]
    name: str = ""
    seed: int = 0
    settings: Any = field(default_factory=FrozenDict)

    def stage(self, *stages: str) -> list[Node]:
        """The enabled nodes of the given stages, in order."""
        return [n for n, _ in enabled_nodes(self.nodes, *stages)]
