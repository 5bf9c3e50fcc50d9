"""Textual CGA rule files compiled into the node pipeline (the syntax is in :mod:`core.grammar.cga_parse`).

A file holds ``attr`` declarations, the lot (``footprint(x0, y0, x1, y1, …)``, or a first rule starting with
``primitiveCube(sx, sy, sz)``) and rules ``Pred --> op(args) … Succ``. The operations compile to the node types
of the pipeline (one schema per node stays the single source):

``extrude(h)``, ``primitiveCube()``, ``primitiveCylinder(n)``, ``s()``, ``t()``, ``r()``, ``comp(f){ front: A | … }``,
``comp(e){ eave: A | ridge: B | hip: C | valley: D | rake: E }``, ``comp(v){ eave: A | ridge: B | peak: C | all: D }``,
``split(x|y|z){ 2: A | ~1: B | '0.5: C | {~1: D}* }`` (a split ending in ``}*`` repeats its whole block),
``roofGable|roofHip|roofShed|roofPyramid(angle[, overhang])``, ``roofExtrude(h[, inset])``, ``i("asset")``,
``offset(d){ inside: A | border: B }``, ``setback(d){ front: A | remainder: B }``, ``NIL``, branches
``[ s(…) t(…) A ]`` (operations on a copy of the shape), stochastic rules ``30%: A 20%: B else: C`` and case
chains ``case scope.sx > 4 && split.index == 0: A case …: 50%: B else: C else: D``. Any operation also takes
``name = value`` arguments: the parameters of its node (``i("window", depth = 0.25)``).

Rules compile in file order once their predecessors are made (a rule waits for the rule that makes its
predecessor); a predecessor may have several rules, applied in order, and ``A, B --> …`` applies one rule to
several predecessors as one node. Every syntax and semantic problem is reported at once with ``file:line:column``
and what was expected (a node parameter's problems, found when the nodes are read, once the rest is right).
"""

from __future__ import annotations

import math

from ..errors import Problem, ProblemList
from ..presets import parse_nodes
from ..schema import Pipeline
from .cga_parse import OCCLUSION, Branch, Choice, Op, Parser, Rule, tokens

ROOFS = {"roofGable": "gable", "roofHip": "hip", "roofShed": "shed", "roofPyramid": "pyramid"}
COMP = ("front", "back", "left", "right", "top", "bottom", "horizontal", "vertical", "aslant", "nutant", "side", "all")
EDGES = ("eave", "ridge", "hip", "valley", "rake")
VERTICES = ("eave", "ridge", "peak", "all")
OPERATIONS = ("extrude", "primitiveCube", "primitiveCylinder", "s", "t", "r", "comp", "split", *ROOFS, "roofExtrude",
              "i", "offset", "setback", "taper", "NIL")
_REPLACING = {"s": "scale", "t": "translate", "r": "rotate"}
_BOUNDS = {"scope.sx": ("min_width", "max_width"), "scope.sy": ("min_height", "max_height")}


def compile_rules(text: str, where: str, attrs: dict[str, float] | None = None,
                  lot: list[float] | None = None) -> Pipeline:
    """The pipeline of the rule file ``text`` (its name ``where`` in messages); ``attrs`` override declared attrs;
    ``lot`` (a flat x0, y0, x1, y1, … list, e.g. :meth:`core.grammar.lots.Lot.flat`) replaces the file's
    ``footprint(…)`` (a file may then leave it out).

    Raises ProblemList with every problem (``key`` = ``line:column``)."""
    problems: list[Problem] = []
    p = Parser(tokens(text, where, problems), dict(attrs or {}), where, problems)
    p.file()
    if not p.rules and not problems:
        problems.append(Problem(where, "1:1", "", "at least one rule 'Lot --> extrude(h) Mass'"))
    if not p.rules:
        raise ProblemList(problems)
    # the semantic problems of the rules that parsed come with the syntax problems (a predecessor no rule makes
    # is then left unsaid: the rule making it may be one that did not parse)
    c = _Compiler(p.footprint if lot is None else list(lot), where, problems, missing=not problems)
    c.run(p.rules)
    if lot is not None and not problems and not any(n["type"] == "extrude" for n in c.nodes):
        problems.append(Problem(where, p.rules[0].tok.at, p.rules[0].preds[0], "a first rule extruding the lot "
                                "('Lot --> extrude(h) …') for a lot given from outside the file"))
    if problems:
        raise ProblemList(problems)
    parsed, probs = parse_nodes(c.nodes, where)
    if probs:
        raise ProblemList([Problem(where, c.keys[int(q.key.split("[")[1].split("]")[0])] if q.key.startswith("nodes[")
                                   else q.key, q.value, q.expected) for q in probs])
    return Pipeline(tuple(parsed), where, 0)


class _Compiler:
    """Rules to node tables: ``nodes`` (tables as in a preset's [[nodes]]) and ``keys`` (``line:col`` of each)."""

    def __init__(self, footprint, where: str, problems: list[Problem], missing: bool = True):
        self.footprint, self.where, self.problems, self.missing = footprint, where, problems, missing
        self.nodes: list[dict] = []
        self.keys: list[str] = []
        self.kinds: dict[str, str] = {}  # symbol -> lot, mass or face

    def problem(self, tok, value, expected: str) -> None:
        self.problems.append(Problem(self.where, tok.at, value, expected))

    def emit(self, tok, table: dict) -> None:
        self.nodes.append(table)
        self.keys.append(tok.at)

    def run(self, rules: list[Rule]) -> None:
        """Compile the rules in file order, each once its predecessors are made."""
        first = rules[0]
        if self.footprint is None and not (first.ops and isinstance(first.ops[0], Op)
                                           and first.ops[0].name == "primitiveCube"):
            self.problem(first.tok, first.preds[0], "footprint(x0, y0, x1, y1, …) (the lot the first rule starts "
                         "from) or a first rule starting with primitiveCube(sx, sy, sz)")
            return
        self.kinds[first.preds[0]] = "lot"
        pending = list(rules)
        while pending:
            ready = next((r for r in pending if all(s in self.kinds for s in r.preds)), None)
            if ready is None:
                for r in pending if self.missing else ():
                    missing = [s for s in r.preds if s not in self.kinds]
                    self.problem(r.tok, missing[0], "a predecessor some rule makes (no rule makes "
                                 f"{missing[0]!r})")
                return
            pending.remove(ready)
            self.rule(ready)

    def rule(self, rule: Rule) -> None:
        cur = list(rule.preds)
        kind = self.kinds[cur[0]]
        self.sequence(rule.tok, rule.ops, cur, kind, rule.successor)

    def sequence(self, tok, ops: list, cur: list[str], kind: str, succ: str | None) -> tuple[list[str], str]:
        """Compile ``ops`` on the symbols ``cur`` (of ``kind``); the successor names the last operation's result.
        Returns the symbols and kind the sequence ends with."""
        last_named = False
        for k, op in enumerate(ops):
            last = k == len(ops) - 1
            if isinstance(op, Branch):
                self.branch(op, cur, kind)
                continue
            if isinstance(op, Choice):
                self.choice(op, cur, kind)
                continue
            cur, kind, last_named = self.op(op, cur, kind, succ if last else None)
        if succ and not last_named:
            if ops and isinstance(ops[-1], Op) and ops[-1].name in ("comp", "split", "offset", "setback", "NIL"):
                self.problem(ops[-1].tok, succ, f"no successor after {ops[-1].name} (its block names the successors)")
            elif succ not in cur:
                self.emit(tok, {"type": "choose", "input": cur, "symbols": [succ], "per": "face"})
                self.made(succ, kind)
            cur = [succ]
        return cur, kind

    def made(self, symbol: str, kind: str) -> None:
        if symbol and symbol != "NIL":
            self.kinds.setdefault(symbol, kind)

    def branch(self, br: Branch, cur: list[str], kind: str) -> None:
        """``[ s(…) t(…) A ]``: the first operation copies the shape (``copy = true``) and names the copy A."""
        first = br.ops[0] if br.ops else None
        if not isinstance(first, Op) or first.name not in _REPLACING or not br.successor:
            self.problem(br.tok, "[", "a branch '[ s(…)|t(…)|r(…) … Successor ]' (its first operation copies the "
                         "shape, the successor names the copy)")
            return
        self.op(first, cur, kind, br.successor, copy=True)
        self.sequence(br.tok, br.ops[1:], [br.successor], kind, br.successor)

    # ------------------------------------------------------------------------------------ one operation
    def op(self, op: Op, cur: list[str], kind: str, succ: str | None, copy: bool = False):
        """Compile one operation; returns ``(symbols, kind, whether succ named its result)``."""
        name, args, tok = op.name, op.args, op.tok

        def need(n_min: int, n_max: int) -> bool:
            if not n_min <= len(args) <= n_max:
                self.problem(tok, name, f"{n_min}{'' if n_min == n_max else f'–{n_max}'} argument(s)")
                return False
            return True

        def emit(table: dict) -> None:
            for key in op.kwargs:
                if key in ("type", "input"):
                    self.problem(tok, key, "a parameter of the operation's node (not type or input)")
            table.update(op.kwargs)
            self.emit(tok, table)

        out = succ or ""
        if name == "NIL":
            emit({"type": "delete", "input": cur})
            return cur, kind, False
        if name in _REPLACING and need(3, 3):
            table = {"type": _REPLACING[name], "input": cur, "symbol": out}
            if copy:
                table["copy"] = True
            rel = [isinstance(a, tuple) for a in args]
            values = [a[1] if isinstance(a, tuple) else a for a in args]
            if name == "s":
                if any(rel) and not all(rel):
                    self.problem(tok, name, "s() with three absolute sizes or three relative factors ('x)")
                table.update(factors=values, mode="factors" if all(rel) else "size")
            elif any(rel):
                self.problem(tok, name, f"{name}() with numbers (relative 'x values are for s())")
            else:
                table["offset" if name == "t" else "angles"] = values
            emit(table)
            self.made(out, kind)
            return ([out] if out else cur), kind, bool(out)
        if name == "extrude" and need(1, 1):
            if kind != "lot":
                emit({"type": "extrude_faces", "input": cur, "distance": args[0], "symbol": out})
                return ([out] if out else cur), "mass", bool(out)
            emit({"type": "extrude", "footprint": self.footprint, "height": args[0], "symbol": out or cur[0]})
            self.made(out or cur[0], "mass")
            return [out or cur[0]], "mass", bool(out)
        if name == "taper" and need(1, 1):
            emit({"type": "taper", "input": cur, "height": args[0], "symbol": out})
            self.made(out, "mass")
            return ([out] if out else cur), "mass", bool(out)
        if name == "primitiveCube" and need(0, 3):
            sym = out or cur[0]
            if kind == "lot":
                size = list(args) + [1.0] * (3 - len(args))
                emit({"type": "box", "size": size, "symbol": sym})
            else:
                emit({"type": "primitive", "input": cur, "shape": "box", "symbol": out})
            self.made(sym, "mass")
            return [sym], "mass", bool(out)
        if name == "primitiveCylinder" and need(0, 1):
            emit({"type": "primitive", "input": cur, "shape": "cylinder", "symbol": out,
                  **({"segments": int(args[0])} if args else {})})
            self.made(out, "mass")
            return ([out] if out else cur), "mass", bool(out)
        if name == "comp":
            what = args[0] if args and args[0] in ("e", "v") else "f"
            table = {"type": {"e": "component_edges", "v": "component_vertices"}.get(what, "component_split"),
                     "input": cur}
            selectors = {"e": EDGES, "v": VERTICES}.get(what, COMP)
            for sel, s in op.block[0] if op.block else []:
                if sel.text not in selectors:
                    self.problem(sel, sel.text, f"a comp({what}) selector: {', '.join(selectors)}")
                    continue
                table[sel.text] = s
                self.made(s, "face")
            emit(table)
            return cur, kind, False
        if name == "split" and op.block:
            self.split(op, emit, cur, kind)
            return cur, kind, False
        if name in ROOFS and need(1, 2):
            table = {"type": "roof", "input": cur, "kind": ROOFS[name], "pitch": args[0], "symbol": out or cur[0]}
            if len(args) > 1:
                table["overhang"] = args[1]
            emit(table)
            self.made(out or cur[0], "face")
            return cur, kind, bool(out)
        if name == "roofExtrude" and need(1, 2):
            table = {"type": "roof_extrude", "input": cur, "height": args[0], "symbol": out or cur[0]}
            if len(args) > 1:
                table["inset"] = args[1]
            emit(table)
            self.made(out or cur[0], "face")
            return cur, kind, bool(out)
        if name == "i" and need(1, 1):
            emit({"type": "insert", "input": cur, "asset": str(args[0])})
            return cur, kind, False
        if name in ("offset", "setback") and need(1, 1):
            table = {"type": name, "input": cur, "distance": args[0]}
            for sel, s in op.block[0] if op.block else []:
                key = {"inside": "inside", "border": "border", "remainder": "remainder"}.get(sel.text)
                if name == "setback" and key is None:
                    table.setdefault("edges", []).append(sel.text)
                    table["symbol"] = s
                elif key is None:
                    self.problem(sel, sel.text, "inside or border")
                    continue
                else:
                    table[key] = s
                self.made(s, kind)
            emit(table)
            return cur, kind, False
        if name not in OPERATIONS:
            self.problem(tok, name, f"an operation: {', '.join(OPERATIONS)}")
        elif name == "split":
            self.problem(tok, name, "split(axis) { size: Successor | … }")
        return cur, kind, False

    def split(self, op: Op, emit, cur: list[str], kind: str) -> None:
        items, star = op.block
        secs = [dict(s) if "size" in s else {"repeat": [dict(x) for x in s["repeat"]]} for s in items]
        for s in _flat(secs):
            if s["symbol"] in cur and len(cur) == 1:
                s["symbol"] = ""  # the predecessor's own symbol: kept
        axis = op.args[0].upper()
        if kind == "face" and axis == "Z":
            self.problem(op.tok, "z", "x or y for a split of a face")
            return
        one = secs[0] if len(secs) == 1 and "size" in secs[0] else None
        if star and one is not None:  # CGA's { size: A }*: the repeat node
            table = {"type": "repeat", "input": cur, "axis": axis, "size": one["size"], "symbol": one["symbol"]}
            if kind != "face":
                table["space"] = "world"
        else:
            if star:
                secs = [{"repeat": secs}]
            table = {"type": "subdivide_facade" if kind == "face" else "subdivide_scope", "input": cur, "axis": axis,
                     "sections": secs}
        if kind != "face" and axis == "Z":
            table["set_floor"] = True  # split.index of the stories
        emit(table)
        for s in _flat(secs):
            self.made(s["symbol"], kind)
        if any(s["symbol"] == "NIL" for s in _flat(secs)):
            self.emit(op.tok, {"type": "delete", "input": "NIL"})

    # ------------------------------------------------------------------------------------ case and p%
    def choice(self, ch: Choice, cur: list[str], kind: str) -> None:
        """A case chain (or one stochastic choice) as ``choose`` nodes, one per case: each renames the faces that
        meet its conditions, so a later case sees only the faces no earlier case took; ``else`` takes the rest."""
        cases = ch.cases
        parked: list[str] = []
        nil = False
        for n, (tok, conds, outcomes) in enumerate(cases):
            bounds = self.bounds(tok, conds)
            if bounds is None:
                continue  # a condition on attrs that never holds
            symbols = [s for _, s in outcomes]
            if n == len(cases) - 1 and all(s in cur or s == "" for s in symbols):
                continue  # else: keep
            later = n < len(cases) - 1
            if later and any(s in cur for s in symbols):
                # a case that keeps the predecessor's name parks its faces so later cases do not take them again
                symbols = [f"{s}.case{n}" if s in cur else s for s in symbols]
                parked += [s for s in symbols if s.endswith(f".case{n}")]
            table = {"type": "choose", "input": cur, "symbols": symbols, **bounds}
            if len(outcomes) > 1:  # CGA draws once per shape: here once per face
                table.update(weights=[w for w, _ in outcomes], per="face")
            self.emit(tok, table)
            nil |= "NIL" in symbols
            for s in symbols:
                self.made(s, kind)
        for s in dict.fromkeys(parked):
            self.emit(ch.tok, {"type": "choose", "input": s, "symbols": [s.rsplit(".case", 1)[0]], "per": "face"})
        if nil:
            self.emit(ch.tok, {"type": "delete", "input": "NIL"})

    def bounds(self, tok, conds) -> dict | None:
        """The ``choose`` bounds of ``conds`` [(name, op, value)]; None when they can never hold."""
        lo: dict[str, float] = {}
        hi: dict[str, float] = {}
        occ: dict = {}
        for name, op, v in conds:
            if op == "occ":
                if occ:
                    self.problem(tok, name, "one occlusion query per case")
                occ = {"occlusion": OCCLUSION[name], "occlusion_target": v[0], "occlusion_label": v[1]}
                continue
            if name == "":
                if v:  # a constant comparison that is false
                    return None
                continue
            if name == "split.index":
                lo_v = math.ceil(v) if op in (">=", "==") else math.floor(v) + 1 if op == ">" else None
                hi_v = math.floor(v) if op in ("<=", "==") else math.ceil(v) - 1 if op == "<" else None
                keys = ("min_floor", "max_floor")
            else:
                lo_v = v if op in (">=", "==") else math.nextafter(v, math.inf) if op == ">" else None
                hi_v = v if op in ("<=", "==") else math.nextafter(v, -math.inf) if op == "<" else None
                keys = _BOUNDS[name]
            if lo_v is not None:
                lo[keys[0]] = max(lo.get(keys[0], -math.inf), lo_v)
            if hi_v is not None:
                hi[keys[1]] = min(hi.get(keys[1], math.inf), hi_v)
        out: dict = {k: max(int(v), 0) if k == "min_floor" else max(v, 0.0) for k, v in lo.items()}
        out.update(occ)
        for k, v in hi.items():
            if v < 0 or (v == 0 and k != "max_floor"):
                return None  # sizes are never negative (and a bound of 0 would mean no limit)
            out[k] = int(v) if k == "max_floor" else v
        for a, b in (("min_width", "max_width"), ("min_height", "max_height"), ("min_floor", "max_floor")):
            if a in out and b in out and out[a] > out[b]:
                return None
        return out


def _flat(secs):
    for s in secs:
        yield from (s["repeat"] if "repeat" in s else (s,))


def attr_items(items: list[str], where: str = "--attr") -> dict[str, float]:
    """``name=value`` items (``--attr`` options, or Add Building's attrs) as ``{name: value}``; every malformed
    item is a Problem of ``where`` naming it (one ProblemList for all)."""
    out, problems = {}, []
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            problems.append(Problem(where, name.strip() or item, item, "name=number items, e.g. height=9"))
    if problems:
        raise ProblemList(problems)
    return out


def load_rules(path: str, attrs: dict[str, float] | None = None, lot: list[float] | None = None) -> Pipeline:
    """The pipeline of the rule file at ``path`` (see :func:`compile_rules`)."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise ProblemList([Problem(path, "", path, f"a readable rule file ({exc.strerror})")]) from None
    return compile_rules(text, path, attrs, lot)
