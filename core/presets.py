"""TOML presets → pipelines, with every problem of a document reported at once.

A building preset::

    [building]
    name = "mudbrick_house"
    seed = 1

    [[nodes]]
    type = "box"
    size = [5.0, 4.0, 2.6]

A scenario preset has a ``[scenario]`` table instead; its ``building`` key names a building preset
(relative to the scenario file) whose nodes come first, then the scenario's own ``[[nodes]]``
(grid, semantics, simulation, aging). ``frames`` and ``seed`` are the run defaults.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping
from typing import Any

from .errors import Problem, ProblemList, ProcAgeError
from .importers.refs import is_mesh_file, split_reference
from .node_files import FILE_PARAMS, looks_like_path
from .schema import STAGES, VALIDATORS, FrozenDict, Node, Pipeline, get_node_type

HEADERS = {
    "building": {"name": str, "seed": int, "description": str},
    "scenario": {"name": str, "seed": int, "description": str, "building": str, "frames": int},
}

PRESETS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "presets")


def preset_path(kind: str, name: str) -> str:
    """Path of a shipped preset: ``kind`` is "buildings", "scenarios" or "materials"."""
    return os.path.join(PRESETS_DIR, kind, name if name.endswith(".toml") else name + ".toml")


def list_presets(kind: str) -> list[str]:
    """Names (without .toml) of the shipped presets of one kind, sorted."""
    folder = os.path.join(PRESETS_DIR, kind)
    if not os.path.isdir(folder):
        return []
    return sorted(f[:-5] for f in os.listdir(folder) if f.endswith(".toml"))


MAX_FRAMES = 100_000
"""The most frames a scenario or one command runs (a typo of a few more digits would run for days)."""


def read_toml(path: str) -> dict[str, Any]:
    """Parse a TOML file; raise ProblemList naming the file and the parser's message."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ProblemList([Problem(path, "", path, "an existing TOML file")]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ProblemList([Problem(path, "", "(malformed TOML)", f"valid TOML: {exc}")]) from None
    except UnicodeDecodeError as exc:
        raise ProblemList([Problem(path, "", f"(byte {exc.start}: not UTF-8)", "a UTF-8 encoded TOML file")]) from None
    except OSError as exc:
        raise ProblemList([Problem(path, "", path, f"a readable file ({exc.strerror})")]) from None
    except RecursionError:
        raise ProblemList([Problem(path, "", "(nested too deep)", "TOML nested at most a few hundred levels "
                                   "deep")]) from None


def parse_nodes(items: Any, where: str, key: str = "nodes") -> tuple[list[Node], list[Problem]]:
    """Parse a ``[[nodes]]`` array into Nodes; returns (nodes, problems)."""
    problems: list[Problem] = []
    nodes: list[Node] = []
    if not isinstance(items, list):
        return [], [Problem(where, key, items, "an array of tables [[nodes]]")]
    last_stage = -1
    for i, item in enumerate(items):
        k = f"{key}[{i}]"
        if not isinstance(item, Mapping):
            problems.append(Problem(where, k, item, "a table with a 'type' key"))
            continue
        t = item.get("type")
        if not isinstance(t, str):
            problems.append(Problem(where, f"{k}.type", t, "the name of a node type"))
            continue
        try:
            nt = get_node_type(t)
        except KeyError as exc:
            problems.append(Problem(where, f"{k}.type", t, str(exc.args[0]).replace("unknown node type", "a node "
                                                                                   "type, not")))
            continue
        enabled = item.get("enabled", True)
        if not isinstance(enabled, bool):
            problems.append(Problem(where, f"{k}.enabled", enabled, "true or false"))
            continue
        params, probs = nt.schema.parse(item, where, k)
        problems.extend(probs)
        if params is not None and t in FILE_PARAMS:
            params = _beside(params, FILE_PARAMS[t][0], where)
        check = VALIDATORS.get(t)
        if params is not None and check is not None:
            try:
                check(params)
            except ProblemList as exc:
                problems.extend(Problem(where, f"{k}.{p.key}" if p.key else k, p.value, p.expected)
                                for p in exc.problems)
                params = None
            except ProcAgeError as exc:
                problems.append(Problem(where, k, t, f"valid {t} parameters: {exc}"))
                params = None
        stage = STAGES.index(nt.schema.stage)
        if stage < last_stage and nt.schema.stage not in ("mass", "component", "facade", "insert"):
            problems.append(Problem(where, f"{k}.type", t, f"a node of stage {STAGES[last_stage]!r} or later "
                                    f"(data flows {' → '.join(STAGES)})"))
        last_stage = max(last_stage, stage)
        if params is not None:
            nodes.append(Node(t, params, enabled))
    return nodes, problems


def _beside(params: Any, name: str, where: str) -> Any:
    """``params`` with the relative path in its parameter ``name`` resolved against the preset file
    ``where`` that names it, when a file is there (otherwise the value is kept: a shipped preset name,
    or a path inside the shipped presets)."""
    value = getattr(params, name)
    if not looks_like_path(value) or os.path.isabs(value) or not os.path.isfile(where):
        return params
    beside = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(where)), value))
    return dataclasses.replace(params, **{name: beside}) if os.path.isfile(beside) else params


def _header(doc: Mapping[str, Any], kind: str, where: str, problems: list[Problem]) -> dict[str, Any]:
    head = doc.get(kind, {})
    if not isinstance(head, Mapping):
        problems.append(Problem(where, kind, head, "a table"))
        return {}
    spec = HEADERS[kind]
    out = {}
    for k, v in head.items():
        if k not in spec:
            problems.append(Problem(where, f"{kind}.{k}", v, "one of " + ", ".join(spec)))
        elif not isinstance(v, spec[k]) or (spec[k] is int and isinstance(v, bool)):
            problems.append(Problem(where, f"{kind}.{k}", v, f"a {spec[k].__name__}"))
        else:
            out[k] = v
    if "seed" in out and out["seed"] < 0:
        problems.append(Problem(where, f"{kind}.seed", out["seed"], "a whole number >= 0"))
    if "frames" in out and not 1 <= out["frames"] <= MAX_FRAMES:
        problems.append(Problem(where, f"{kind}.frames", out["frames"], f"a whole number from 1 to {MAX_FRAMES}"))
    return out


def load_building(path: str) -> Pipeline:
    """Read a building preset into a Pipeline; raise ProblemList with every problem found."""
    doc = read_toml(path)
    problems: list[Problem] = []
    for k, v in doc.items():
        if k not in ("building", "nodes"):
            problems.append(Problem(path, k, v if not isinstance(v, Mapping) else "{…}",
                                    "a building preset has only [building] and [[nodes]]"))
    head = _header(doc, "building", path, problems)
    nodes, probs = parse_nodes(doc.get("nodes", []), path)
    problems.extend(probs)
    for i, node in enumerate(nodes):
        if node.schema.stage not in STAGES[:4]:  # grid, semantics, simulation and aging belong to scenarios
            problems.append(Problem(path, f"nodes[{i}].type", node.type, f"a grammar node ({', '.join(STAGES[:4])}): "
                                    f"a building preset builds; put {node.schema.stage} nodes in a scenario"))
    if problems:
        raise ProblemList(problems)
    name = head.get("name", os.path.splitext(os.path.basename(path))[0])
    return Pipeline(tuple(nodes), name, head.get("seed", 0), FrozenDict(head))


def load_scenario(path: str) -> Pipeline:
    """Read a scenario preset (building nodes first, then its own) into a Pipeline; raise ProblemList."""
    doc = read_toml(path)
    problems: list[Problem] = []
    for k, v in doc.items():
        if k not in ("scenario", "nodes"):
            problems.append(Problem(path, k, v if not isinstance(v, Mapping) else "{…}",
                                    "a scenario preset has only [scenario] and [[nodes]]"))
    head = _header(doc, "scenario", path, problems)
    building_nodes: list[Node] = []
    if "building" in head:
        bpath, oid = split_reference(head["building"])
        if not os.path.isabs(bpath):
            bpath = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), bpath))
        if is_mesh_file(bpath):  # a CityJSON, OBJ or PLY building: read when the scenario runs
            if not os.path.isfile(bpath):
                problems.append(Problem(path, "scenario.building", head["building"], "an existing building file"))
            head["building"] = bpath + (f"#{oid}" if oid else "")
        else:
            try:
                building_nodes = list(load_building(bpath).nodes)
            except ProblemList as exc:
                problems.extend(exc.problems)
    nodes, probs = parse_nodes(doc.get("nodes", []), path)
    problems.extend(probs)
    if problems:
        raise ProblemList(problems)
    name = head.get("name", os.path.splitext(os.path.basename(path))[0])
    return Pipeline(tuple(building_nodes + nodes), name, head.get("seed", 0), FrozenDict(head))


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_value(v: Any) -> str:
    """``v`` (a table, list, string, number or bool) as TOML inline text (what :func:`read_toml` reads back)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, dict) or hasattr(v, "items"):
        parts = [f"{k if _BARE.match(str(k)) else json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()]
        return "{" + ", ".join(parts) + "}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {v!r}")
