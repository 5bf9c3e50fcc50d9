"""Material presets (``presets/materials/*.toml``): the layer values of a material, its box fraction and
the aging technique it suggests; the ``material`` node (core/semantics/nodes.py) applies one."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import Problem, ProblemList
from ..presets import PRESETS_DIR, read_toml
from ..schema import FrozenDict, Node, Param, _freeze, get_node_type
from ..state import LAYERS

LAYER_NAMES = LAYERS
"""The state layers, in the order of :data:`core.state.LAYERS`."""

TECHNIQUES = ("deepening", "peeling", "no_insert")


@dataclass(frozen=True)
class Material:
    """A material preset.

    name, description : str
    layers : FrozenDict layer name → initial value (shield, support, composite; rain optional)
    fraction : float, share of each value the ring around the faces gets (transfer_support's fraction)
    technique : str, the aging technique it suggests ("deepening", "peeling" or "no_insert")
    technique_params : FrozenDict of that technique's parameters (its node's schema keys)
    path : str, the file it was read from
    """

    name: str
    description: str
    layers: FrozenDict
    fraction: float
    technique: str
    technique_params: FrozenDict
    path: str = ""

    def aging_node(self, symbols: tuple[str, ...] | None = None) -> Node:
        """The suggested aging step as a pipeline Node, its parameters checked by the technique's schema
        (raises ProblemList naming this material's file when they do not fit)."""
        schema = get_node_type(self.technique).schema
        table = dict(self.technique_params)
        if symbols is not None and any(p.name == "input" for p in schema.params):
            table["input"] = list(symbols)
        params, problems = schema.parse(table, self.path or self.name, "aging.params")
        if problems:
            raise ProblemList(problems)
        return Node(self.technique, params)


_SECTIONS = {
    "material": {"name": Param("name", "str", "", "Material name"),
                 "description": Param("description", "str", "", "What the material is"),
                 "fraction": Param("fraction", "float", 0.5, "Ring share", min=0.0, max=1.0)},
    "layers": {k: Param(k, "float", 0.0, f"Initial {k}", min=0.0, max=(None if k == "rain" else 1.0))
               for k in LAYER_NAMES},
    "aging": {"technique": Param("technique", "enum", "deepening", "Aging technique", choices=TECHNIQUES),
              "params": Param("params", "table", {}, "Technique parameters")},
}
_REQUIRED = {"layers": ("shield", "support", "composite"), "aging": ("technique",)}


def material_path(name: str) -> str:
    """Path of material ``name``: a shipped preset name, or a path to a .toml file."""
    if name.endswith(".toml") or os.sep in name or "/" in name:
        return name
    return os.path.join(PRESETS_DIR, "materials", name + ".toml")


def list_materials() -> list[str]:
    """Names of the shipped material presets (presets/materials/*.toml), sorted."""
    folder = os.path.join(PRESETS_DIR, "materials")
    if not os.path.isdir(folder):
        return []
    return sorted(f[:-5] for f in os.listdir(folder) if f.endswith(".toml"))


def parse_material(doc: Mapping[str, Any], where: str) -> Material:
    """Check a material document (a parsed TOML table) and build the Material; raise ProblemList with
    every problem found (file, key, value and what was expected)."""
    problems: list[Problem] = []
    values: dict[str, dict[str, Any]] = {k: {} for k in _SECTIONS}
    for sec, body in doc.items():
        if sec not in _SECTIONS:
            problems.append(Problem(where, sec, body if not isinstance(body, Mapping) else "{…}",
                                    "one of the tables " + ", ".join(f"[{k}]" for k in _SECTIONS)))
            continue
        if not isinstance(body, Mapping):
            problems.append(Problem(where, sec, body, "a table"))
            continue
        spec = _SECTIONS[sec]
        for k, v in body.items():
            p = spec.get(k)
            if p is None:
                problems.append(Problem(where, f"{sec}.{k}", v, f"a key of [{sec}]: " + ", ".join(spec)))
                continue
            try:
                values[sec][k] = p.coerce(v)
            except ValueError as exc:
                problems.append(Problem(where, f"{sec}.{k}", v, str(exc)))
    for sec, keys in _REQUIRED.items():
        for k in keys:
            if k not in values[sec] and not any(p.key == f"{sec}.{k}" for p in problems):
                problems.append(Problem(where, f"{sec}.{k}", "(missing)", _SECTIONS[sec][k].expected()))
    if problems:
        raise ProblemList(problems)
    head, aging = values["material"], values["aging"]
    name = head.get("name") or os.path.splitext(os.path.basename(where))[0]
    return Material(name, head.get("description", ""), _freeze(values["layers"]), float(head.get("fraction", 0.5)),
                    aging["technique"], aging.get("params", FrozenDict()), where)


def load_material(name: str) -> Material:
    """Read material ``name`` (a shipped preset name or a .toml path); raise ProblemList on any problem."""
    path = material_path(name)
    if not os.path.exists(path) and not name.endswith(".toml"):
        known = ", ".join(list_materials()) or "none"
        raise ProblemList([Problem(path, "", name, f"the name of a material preset ({known}) or a .toml file")])
    return parse_material(read_toml(path), path)
