"""Textual CGA rule files (a first subset) compiled into the node pipeline.

A file holds ``attr`` declarations, the lot (``footprint(x0, y0, x1, y1, …)``) and rules
``Pred --> op(args) … Succ``; the first rule's predecessor is the lot. The operations compile to the node types
of the pipeline (one schema per node stays the single source):

``extrude(h) S``, ``comp(f){ front: A | side: B | … }``, ``split(x|y|z){ 2: A | ~1: B | '0.5: C | {~1: D}* }``
(a split ending in ``}*`` repeats its whole block), ``roofGable|roofHip|roofShed|roofPyramid(angle[, overhang])
S``, ``i("asset")``, ``offset(d){ inside: A | border: B }``, ``setback(d){ front: A | remainder: B }``,
``t(x, y, z)``, ``r(x, y, z)``, ``NIL``. Arguments are numbers, attrs and ``+ - * /`` arithmetic. Rules are
compiled in the order their predecessors are derived from the lot. Every syntax and semantic problem is reported
at once with ``file:line:column`` and what was expected.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import Problem, ProblemList
from ..presets import parse_nodes
from ..schema import Pipeline

_TOKEN = re.compile(r"""\s*(?:(?P<num>\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+)|(?P<str>"[^"\n]*")|(?P<arrow>-->)|
                        (?P<id>[A-Za-z_][A-Za-z_0-9.]*)|(?P<op>[{}()|:,*~'=+\-/]))""", re.X)
ROOFS = {"roofGable": "gable", "roofHip": "hip", "roofShed": "shed", "roofPyramid": "pyramid"}
COMP = ("front", "back", "left", "right", "top", "bottom", "horizontal", "vertical", "aslant", "nutant", "side", "all")


@dataclass
class _Tok:
    kind: str
    text: str
    line: int
    col: int


def _tokens(text: str, where: str, problems: list[Problem]) -> list[_Tok]:
    out = []
    for ln, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].split("//", 1)[0]
        pos = 0
        while pos < len(line):
            if line[pos:].strip() == "":
                break
            m = _TOKEN.match(line, pos)
            if not m or m.end() == pos:
                col = pos + len(line[pos:]) - len(line[pos:].lstrip()) + 1
                problems.append(Problem(where, f"{ln}:{col}", line[col - 1], "a name, a number, a string or one of "
                                        "--> { } ( ) | : , * ~ ' = + - /"))
                break
            kind = m.lastgroup
            out.append(_Tok(kind, m.group(kind), ln, m.start(kind) + 1))
            pos = m.end()
    out.append(_Tok("end", "", len(text.splitlines()) + 1, 1))
    return out


class _Error(Exception):
    def __init__(self, tok: _Tok, expected: str):
        self.tok, self.expected = tok, expected


class _Parser:
    """Recursive descent over the tokens; ``rules`` {pred: (tok, ops, successor)}."""

    def __init__(self, toks: list[_Tok], attrs: dict[str, float], where: str, problems: list[Problem]):
        self.t, self.i, self.attrs, self.where, self.problems = toks, 0, attrs, where, problems
        self.rules: dict[str, tuple[_Tok, list, str | None]] = {}
        self.order: list[str] = []
        self.footprint: list[float] | None = None

    def peek(self, k: int = 0) -> _Tok:
        return self.t[min(self.i + k, len(self.t) - 1)]

    def take(self, text: str | None = None, kind: str | None = None, expected: str = "") -> _Tok:
        tok = self.peek()
        if (text is not None and tok.text != text) or (kind is not None and tok.kind != kind):
            raise _Error(tok, expected or repr(text))
        self.i += 1
        return tok

    def file(self) -> None:
        while self.peek().kind != "end":
            start = self.i
            try:
                self.statement()
            except _Error as exc:
                self.problems.append(Problem(self.where, f"{exc.tok.line}:{exc.tok.col}", exc.tok.text or "end of file",
                                             exc.expected))
                line = self.t[max(start, self.i)].line if self.i < len(self.t) else 0
                while self.peek().kind != "end" and self.peek().line <= line:  # skip to the next line
                    self.i += 1

    def statement(self) -> None:
        tok = self.peek()
        if tok.text == "attr":
            self.i += 1
            name = self.take(kind="id", expected="an attr name").text
            self.take("=", expected="'=' and the attr's value")
            value = self.expr()
            self.attrs.setdefault(name, value)  # a value given from outside (--attr) wins
        elif tok.text == "footprint" and self.peek(1).text == "(":
            self.i += 1
            self.footprint = self.args()
        elif tok.kind == "id":
            self.i += 1
            self.take("-->", expected="'-->' after the rule's predecessor")
            ops, succ = self.body()
            if tok.text in self.rules:
                raise _Error(tok, f"one rule per predecessor ({tok.text!r} is defined twice)")
            self.rules[tok.text] = (tok, ops, succ)
            self.order.append(tok.text)
        else:
            raise _Error(tok, "attr, footprint(...) or a rule 'Name --> ...'")

    def body(self) -> tuple[list, str | None]:
        ops: list = []
        line = self.t[self.i - 1].line
        while self.peek().kind == "id" and self.peek().line == line:
            tok = self.take()
            if tok.text == "NIL":
                ops.append((tok, "NIL", [], None))
                continue
            if self.peek().text != "(":
                return ops, tok.text  # the successor
            if tok.text == "comp":
                self.take("(")
                self.take("f", expected="'f' (components of faces)")
                self.take(")")
                args = []
            elif tok.text == "split":
                self.take("(")
                axis = self.take(kind="id", expected="an axis x, y or z").text
                if axis not in ("x", "y", "z"):
                    raise _Error(self.t[self.i - 1], "an axis x, y or z")
                self.take(")")
                args = [axis]
            else:
                args = self.args()
            block = self.block(tok.text == "split") if self.peek().text == "{" else None
            ops.append((tok, tok.text, args, block))
        return ops, None

    def args(self) -> list:
        self.take("(")
        out = []
        while self.peek().text != ")":
            out.append(self.take().text[1:-1] if self.peek().kind == "str" else self.expr())
            if self.peek().text == ",":
                self.i += 1
            elif self.peek().text != ")":
                raise _Error(self.peek(), "',' or ')'")
        self.take(")")
        return out

    def block(self, sizes: bool):
        self.take("{")
        items = []
        while True:
            if sizes and self.peek().text == "{":
                inner = self.block(True)
                if not inner[1]:
                    raise _Error(self.peek(), "'*' after a repeat group")
                items.append({"repeat": inner[0]})
            elif sizes:
                kind = ""
                if self.peek().text in ("~", "'"):
                    kind = self.take().text
                value = self.expr()
                self.take(":", expected="':' and the successor")
                succ = self.take(kind="id", expected="a successor name").text
                size = f"~{value:g}" if kind == "~" else f"'{value:g}" if kind == "'" else value
                items.append({"size": size, "symbol": succ})
            else:
                sel = self.take(kind="id", expected="a selector").text
                self.take(":", expected="':' and the successor")
                items.append((sel, self.take(kind="id", expected="a successor name").text))
            if self.peek().text == "|":
                self.i += 1
                continue
            self.take("}", expected="'|' or '}'")
            break
        star = self.peek().text == "*"
        if star:
            self.i += 1
        return items, star

    # arithmetic: expr := term (('+'|'-') term)*, term := atom (('*'|'/') atom)*
    def expr(self) -> float:
        v = self.term()
        while self.peek().text in ("+", "-"):
            op = self.take().text
            w = self.term()
            v = v + w if op == "+" else v - w
        return v

    def term(self) -> float:
        v = self.atom()
        while self.peek().text in ("*", "/") and not (self.peek().text == "*" and self.peek(1).text in ("|", "}")):
            op = self.take().text
            w = self.atom()
            if op == "/" and w == 0:
                raise _Error(self.t[self.i - 1], "a non-zero divisor")
            v = v * w if op == "*" else v / w
        return v

    def atom(self) -> float:
        tok = self.peek()
        if tok.text == "-":
            self.i += 1
            return -self.atom()
        if tok.text == "(":
            self.i += 1
            v = self.expr()
            self.take(")")
            return v
        if tok.kind == "num":
            self.i += 1
            return float(tok.text)
        if tok.kind == "id" and tok.text in self.attrs:
            self.i += 1
            return float(self.attrs[tok.text])
        raise _Error(tok, "a number, an attr or '('" + (f" ({tok.text!r} is not a declared attr)"
                                                         if tok.kind == "id" else ""))


def compile_rules(text: str, where: str, attrs: dict[str, float] | None = None) -> Pipeline:
    """The pipeline of the rule file ``text`` (its name ``where`` in messages); ``attrs`` override declared attrs.

    Raises ProblemList with every problem (``key`` = ``line:column``)."""
    problems: list[Problem] = []
    toks = _tokens(text, where, problems)
    p = _Parser(toks, dict(attrs or {}), where, problems)
    p.file()
    nodes: list[dict] = []
    if not p.order and not problems:
        problems.append(Problem(where, "1:1", "", "at least one rule 'Lot --> extrude(h) Mass'"))
    if p.order and p.footprint is None:
        problems.append(Problem(where, "1:1", "", "footprint(x0, y0, x1, y1, …): the lot the first rule starts from"))
    if problems:
        raise ProblemList(problems)
    kinds = {p.order[0]: "lot"}
    queue = [p.order[0]]
    done: set[str] = set()
    keys: list[str] = []
    while queue:  # derive from the lot, breadth first
        pred = queue.pop(0)
        if pred in done or pred not in p.rules:
            continue
        done.add(pred)
        tok, ops, succ = p.rules[pred]
        cur = pred
        for otok, name, args, block in ops:
            at = f"{otok.line}:{otok.col}"
            new, made = _node(name, args, block, cur, kinds.get(cur, "face"), succ, p.footprint, at, where, problems)
            for n in new:
                nodes.append(n)
                keys.append(at)
            for sym, kind in made:
                kinds.setdefault(sym, kind)
                queue.append(sym)
        if succ and succ != cur:
            queue.append(succ)
            kinds.setdefault(succ, kinds.get(cur, "face"))
    if problems:
        raise ProblemList(problems)
    parsed, probs = parse_nodes(nodes, where)
    if probs:
        raise ProblemList([Problem(where, keys[int(q.key.split("[")[1].split("]")[0])] if q.key.startswith("nodes[")
                                   else q.key, q.value, q.expected) for q in probs])
    return Pipeline(tuple(parsed), where, 0)


def _node(name, args, block, cur, kind, succ, footprint, at, where, problems):
    """The node tables of one operation on symbol ``cur`` and the symbols it makes ``[(symbol, kind)]``."""
    def need(n_min, n_max):
        if not n_min <= len(args) <= n_max:
            problems.append(Problem(where, at, name, f"{n_min}{'' if n_min == n_max else f'–{n_max}'} argument(s)"))
            return False
        return True

    out_sym = succ or cur
    if name == "NIL":
        return [{"type": "delete", "input": cur}], []
    if name == "extrude" and need(1, 1):
        return [{"type": "extrude", "footprint": footprint, "height": args[0], "symbol": out_sym}], [(out_sym, "mass")]
    if name == "comp":
        table = {"type": "component_split", "input": cur}
        made = []
        for sel, s in block[0] if block else []:
            if sel not in COMP:
                problems.append(Problem(where, at, sel, f"a comp(f) selector: {', '.join(COMP)}"))
                continue
            table[sel] = s
            made.append((s, "face"))
        return [table], made
    if name == "split" and block:
        items, star = block
        secs = list(items)
        nil = ["NIL"] if any(s["symbol"] == "NIL" for s in _flat(secs)) else []  # NIL pieces are removed
        if star:
            secs = [{"repeat": secs}]
        axis = args[0].upper()
        if kind == "face":
            if axis == "Z":
                problems.append(Problem(where, at, "z", "x or y for a split of a face"))
                return [], []
            table = {"type": "subdivide_facade", "input": cur, "axis": axis, "sections": secs}
        else:
            table = {"type": "subdivide_scope", "input": cur, "axis": axis, "sections": secs}
        made = [(s["symbol"], kind) for s in _flat(secs) if s["symbol"] and s["symbol"] != "NIL"]
        return [table] + [{"type": "delete", "input": n} for n in nil], made
    if name in ROOFS and need(1, 2):
        table = {"type": "roof", "input": cur, "kind": ROOFS[name], "pitch": args[0], "symbol": out_sym}
        if len(args) > 1:
            table["overhang"] = args[1]
        return [table], [(out_sym, "face")]
    if name == "i" and need(1, 1):
        return [{"type": "insert", "input": cur, "asset": str(args[0])}], []
    if name in ("offset", "setback") and need(1, 1):
        table = {"type": name, "input": cur, "distance": args[0]}
        made = []
        for sel, s in block[0] if block else []:
            key = {"inside": "inside", "border": "border", "remainder": "remainder"}.get(sel)
            if name == "setback" and key is None:
                table.setdefault("edges", []).append(sel)
                table["symbol"] = s
            elif key is None:
                problems.append(Problem(where, at, sel, "inside or border"))
                continue
            else:
                table[key] = s
            made.append((s, kind))
        return [table], made
    if name in ("t", "r") and need(3, 3):
        return [{"type": "translate" if name == "t" else "rotate", "input": cur,
                 "offset" if name == "t" else "angles": list(args)}], []
    if name not in ("extrude", "comp", "split", "i", "offset", "setback", "t", "r") and name not in ROOFS:
        problems.append(Problem(where, at, name, "an operation: extrude, comp, split, roofGable, roofHip, roofShed, "
                                "roofPyramid, i, offset, setback, t, r or NIL"))
    return [], []


def _flat(secs):
    for s in secs:
        yield from (s["repeat"] if "repeat" in s else (s,))


def load_rules(path: str, attrs: dict[str, float] | None = None) -> Pipeline:
    """The pipeline of the rule file at ``path`` (see :func:`compile_rules`)."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise ProblemList([Problem(path, "", path, f"a readable rule file ({exc.strerror})")]) from None
    return compile_rules(text, path, attrs)
