"""The syntax of CGA rule files: tokens and a recursive-descent parser into plain rule records.

:func:`parse` turns the text into ``attrs`` (evaluated), the lot (``footprint(…)``) and :class:`Rule` records;
:mod:`core.grammar.cga_file` compiles them into pipeline nodes. Every syntax problem is collected as a
:class:`core.errors.Problem` keyed ``line:column``; parsing goes on at the next line.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from ..errors import Problem

_TOKEN = re.compile(r"""\s*(?:(?P<num>\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+)|(?P<str>"[^"\n]*")|(?P<arrow>-->)|
                        (?P<id>[A-Za-z_][A-Za-z_0-9.]*)|(?P<op>&&|<=|>=|==|[{}()\[\]|:,*~'=+\-/%<>]))""", re.X)
OPERATORS = "--> { } ( ) [ ] | : , * ~ ' = + - / % < > <= >= == &&"
SCOPE_NAMES = ("scope.sx", "scope.sy", "split.index")
"""The shape values a ``case`` condition may compare: the face's width and height in its facade frame and the
index of the split piece (the face attribute ``floor``)."""
OCCLUSION = {"inside": "all", "overlaps": "overlaps", "touches": "touches"}
"""CGA's occlusion queries in a ``case`` condition and the ``occlusion`` mode of ``choose`` they compile to."""


@dataclass
class Tok:
    """One token: ``kind`` num, str, arrow, id, op or end; ``line`` and ``col`` count from 1."""

    kind: str
    text: str
    line: int
    col: int

    @property
    def at(self) -> str:
        """``line:column`` of the token."""
        return f"{self.line}:{self.col}"


@dataclass
class Op:
    """One operation ``name(args, key = value …){ block }``; ``block`` is what the operation's parser made."""

    tok: Tok
    name: str
    args: list = field(default_factory=list)
    kwargs: dict = field(default_factory=dict)
    block: object = None


@dataclass
class Branch:
    """``[ ops Successor ]``: operations on a copy of the current shape."""

    tok: Tok
    ops: list
    successor: str | None


@dataclass
class Choice:
    """``case cond: … else: …`` or ``p%: … else: …``: ``cases`` [(tok, conditions, [(weight, successor)])], the
    conditions [(name, operator, number)] (empty for a stochastic rule and for ``else``)."""

    tok: Tok
    cases: list


@dataclass
class Rule:
    """``Pred[, Pred …] --> body``: ``ops`` is a list of Op, Branch and Choice, ``successor`` the last name."""

    tok: Tok
    preds: list[str]
    ops: list
    successor: str | None


def tokens(text: str, where: str, problems: list[Problem]) -> list[Tok]:
    """The tokens of ``text`` (``#`` and ``//`` comments dropped), ending with an ``end`` token."""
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
                problems.append(Problem(where, f"{ln}:{col}", line[col - 1], f"a name, a number, a string or one of "
                                        f"{OPERATORS}"))
                break
            kind = m.lastgroup
            out.append(Tok(kind, m.group(kind), ln, m.start(kind) + 1))
            pos = m.end()
    out.append(Tok("end", "", len(text.splitlines()) + 1, 1))
    return out


class ParseError(Exception):
    """A syntax error at ``tok``: what was ``expected`` there."""

    def __init__(self, tok: Tok, expected: str):
        super().__init__(expected)
        self.tok, self.expected = tok, expected


class Parser:
    """Recursive descent over the tokens; fills ``rules``, ``attrs`` and ``footprint``."""

    def __init__(self, toks: list[Tok], attrs: dict[str, float], where: str, problems: list[Problem]):
        self.t, self.i, self.attrs, self.where, self.problems = toks, 0, attrs, where, problems
        self.rules: list[Rule] = []
        self.footprint: list[float] | None = None

    def peek(self, k: int = 0) -> Tok:
        return self.t[min(self.i + k, len(self.t) - 1)]

    def take(self, text: str | None = None, kind: str | None = None, expected: str = "") -> Tok:
        tok = self.peek()
        if (text is not None and tok.text != text) or (kind is not None and tok.kind != kind):
            raise ParseError(tok, expected or repr(text))
        self.i += 1
        return tok

    def file(self) -> None:
        """Parse every statement; a syntax error is recorded and parsing resumes at the next line."""
        while self.peek().kind != "end":
            try:
                self.statement()
            except ParseError as exc:
                self.problems.append(Problem(self.where, exc.tok.at, exc.tok.text or "end of file", exc.expected))
                line = exc.tok.line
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
            self.footprint = self.args(tok)[0]
        elif tok.kind == "id":
            preds = [self.take().text]
            while self.peek().text == ",":
                self.i += 1
                preds.append(self.take(kind="id", expected="a predecessor name").text)
            self.take("-->", expected="'-->' after the rule's predecessor")
            if self.peek().text == "case" or self._percent_next():
                self.rules.append(Rule(tok, preds, [self.choice()], None))
            else:
                ops, succ = self.body(self.t[self.i - 1].line)
                self.rules.append(Rule(tok, preds, ops, succ))
        else:
            raise ParseError(tok, "attr, footprint(...) or a rule 'Name --> ...'")

    def body(self, line: int, closing: str = "") -> tuple[list, str | None]:
        """Operations up to the end of ``line`` (or the ``closing`` bracket) and the successor name."""
        ops: list = []
        while (self.peek().line == line or closing) and self.peek().kind != "end":
            tok = self.peek()
            if closing and tok.text == closing:
                break
            if tok.text == "[":
                self.i += 1
                inner, succ = self.body(tok.line, "]")
                self.take("]", expected="']' closing the branch")
                ops.append(Branch(tok, inner, succ))
                continue
            tok = self.take(kind="id", expected="an operation or a successor name")
            if tok.text == "NIL":
                ops.append(Op(tok, "NIL"))
                continue
            if self.peek().text != "(":
                if closing and self.peek().text != closing:
                    raise ParseError(self.peek(), f"{closing!r}: the successor ends the branch")
                return ops, tok.text
            if tok.text == "comp":
                self.take("(")
                what = self.take(kind="id", expected="'f', 'e' or 'v' (components of faces, edges or vertices)")
                if what.text not in ("f", "e", "v"):
                    raise ParseError(what, "'f', 'e' or 'v' (components of faces, edges or vertices)")
                args, kwargs = self.args(tok, opened=True, first=[what.text])
            elif tok.text == "split":
                self.take("(")
                axis = self.take(kind="id", expected="an axis x, y or z").text
                if axis not in ("x", "y", "z"):
                    raise ParseError(self.t[self.i - 1], "an axis x, y or z")
                args, kwargs = self.args(tok, opened=True, first=[axis])
            else:
                args, kwargs = self.args(tok)
            block = self.block(tok.text == "split") if self.peek().text == "{" else None
            ops.append(Op(tok, tok.text, args, kwargs, block))
        return ops, None

    def args(self, op: Tok, opened: bool = False, first: list | None = None) -> tuple[list, dict]:
        """``(a, b, key = value)``: positional values and keyword values (kwargs name node parameters)."""
        if not opened:
            self.take("(")
        elif self.peek().text == ",":
            self.i += 1
        out, kw = list(first or []), {}
        while self.peek().text != ")":
            if self.peek().kind == "id" and self.peek(1).text == "=":
                key = self.take().text
                self.i += 1
                kw[key] = self.value()
            elif kw:
                raise ParseError(self.peek(), "a keyword argument 'name = value' (they follow the positional ones)")
            elif self.peek().text == "'":
                self.i += 1
                out.append(("'", self.expr()))  # a relative value (s('0.5, '1, '1): a factor of the scope)
            else:
                out.append(self.take().text[1:-1] if self.peek().kind == "str" else self.expr())
            if self.peek().text == ",":
                self.i += 1
            elif self.peek().text != ")":
                raise ParseError(self.peek(), "',' or ')'")
        self.take(")")
        return out, kw

    def value(self):
        """A keyword argument's value: a number expression, a string, a name, true/false or ``[v, …]``."""
        tok = self.peek()
        if tok.kind == "str":
            self.i += 1
            return tok.text[1:-1]
        if tok.text in ("true", "false"):
            self.i += 1
            return tok.text == "true"
        if tok.text == "[":
            self.i += 1
            items = []
            while self.peek().text != "]":
                items.append(self.value())
                if self.peek().text == ",":
                    self.i += 1
                elif self.peek().text != "]":
                    raise ParseError(self.peek(), "',' or ']'")
            self.i += 1
            return items
        if tok.kind == "id" and tok.text not in self.attrs:
            self.i += 1
            return tok.text
        return self.expr()

    def block(self, sizes: bool):
        self.take("{")
        items = []
        while True:
            if sizes and self.peek().text == "{":
                inner = self.block(True)
                if not inner[1]:
                    raise ParseError(self.peek(), "'*' after a repeat group")
                items.append({"repeat": inner[0]})
            elif sizes:
                kind = ""
                if self.peek().text in ("~", "'"):
                    kind = self.take().text
                value = self.expr()
                succ = ""  # a section without a successor keeps the predecessor's symbol
                if self.peek().text == ":":
                    self.i += 1
                    succ = self.take(kind="id", expected="a successor name").text
                size = f"~{value!r}" if kind == "~" else f"'{value!r}" if kind == "'" else value
                items.append({"size": size, "symbol": succ})
            else:
                sel = self.take(kind="id", expected="a selector")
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

    # ------------------------------------------------------------------------------------ case and p%
    def choice(self) -> Choice:
        """``case c: S … else: S`` (each branch a successor or a stochastic choice) or ``p%: S … else: S``."""
        first = self.peek()
        cases = []
        if first.text != "case":
            return Choice(first, [(first, [], self.stochastic())])
        while self.peek().text == "case":
            tok = self.take()
            conds = [self.condition()]
            while self.peek().text == "&&":
                self.i += 1
                conds.append(self.condition())
            self.take(":", expected="':' after the condition")
            cases.append((tok, conds, self.outcome()))
        tok = self.take("else", expected="'case' or 'else' (a case chain ends with else)")
        self.take(":", expected="':' after else")
        cases.append((tok, [], self.outcome()))
        return Choice(first, cases)

    def outcome(self) -> list:
        if self._percent_next():
            return self.stochastic()
        return [(100.0, self.successor())]

    def _percent_next(self) -> bool:
        """Whether a probability ``p%`` (a number, an attr or a parenthesized expression) comes next."""
        return self.peek(1).text == "%" or (self.peek().text == "(" and self._percent_ahead())

    def _percent_ahead(self) -> bool:
        depth, k = 0, 0
        while self.peek(k).kind != "end":
            text = self.peek(k).text
            depth += text == "("
            depth -= text == ")"
            if depth == 0:
                return self.peek(k + 1).text == "%"
            k += 1
        return False

    def successor(self) -> str:
        return self.take(kind="id", expected="a successor name (or NIL)").text

    def stochastic(self) -> list:
        """``p%: S q%: T else: U`` as [(weight, successor)]; the else takes what the percentages leave."""
        out, total, first = [], 0.0, self.peek()
        while self._percent_next():
            tok = self.peek()
            p = self.expr()
            self.take("%", expected="'%' after the probability")
            self.take(":", expected="':' after the probability")
            if p < 0:
                raise ParseError(tok, "a probability of 0 % or more")
            total += p
            out.append((p, self.successor()))
        rest = 100.0 - total
        if rest < -1e-9 * 100:
            raise ParseError(first, f"probabilities adding up to at most 100 % (they add up to {total:g} %)")
        if self.peek().text == "else":
            self.i += 1
            self.take(":", expected="':' after else")
            out.append((max(rest, 0.0), self.successor()))
        elif rest > 1e-9:
            out.append((rest, ""))  # the rest keeps the predecessor
        return out

    def condition(self) -> tuple[str, str, object]:
        """``scope.sx >= 4`` (or ``4 <= scope.sx``, or a comparison of attrs and numbers), or an occlusion query
        ``touches()``, ``inside(inter)``, ``overlaps(intra, "label")`` as ``(query, "occ", (target, label))``."""
        if self.peek().text in OCCLUSION and self.peek(1).text == "(":
            return self.occlusion()
        left = self._operand()
        op = self.take(kind="op", expected="a comparison < <= > >= ==")
        if op.text not in ("<", "<=", ">", ">=", "=="):
            raise ParseError(op, "a comparison < <= > >= ==")
        right = self._operand()
        flip = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "=="}
        if isinstance(left, str) and isinstance(right, str):
            raise ParseError(op, "a comparison of a shape value with a number")
        if isinstance(right, str):
            return right, flip[op.text], left
        if isinstance(left, str):
            return left, op.text, right
        holds = {"<": left < right, "<=": left <= right, ">": left > right, ">=": left >= right,
                 "==": left == right}[op.text]
        return "", "==", 0.0 if holds else 1.0  # constant: always or never true

    def occlusion(self) -> tuple[str, str, tuple[str, str]]:
        """``touches([intra|inter|all[, "label"]])`` and the like."""
        name = self.take().text
        self.take("(")
        target, label = "all", ""
        if self.peek().text != ")":
            tok = self.take(kind="id", expected="an occlusion target: intra, inter or all")
            if tok.text not in ("intra", "inter", "all"):
                raise ParseError(tok, "an occlusion target: intra, inter or all")
            target = tok.text
            if self.peek().text == ",":
                self.i += 1
                label = self.take(kind="str", expected='a label "name" (a symbol of the solids to test)').text[1:-1]
        self.take(")", expected=f"')' closing {name}(")
        return name, "occ", (target, label)

    def _operand(self):
        tok = self.peek()
        if tok.kind == "id" and tok.text in SCOPE_NAMES:
            self.i += 1
            return tok.text
        if tok.kind == "id" and "." in tok.text:
            raise ParseError(tok, f"a shape value ({', '.join(SCOPE_NAMES)}), an attr or a number")
        return self.expr()

    # ------------------------------------------------------------------------------------ arithmetic
    def expr(self) -> float:
        """expr := term (('+'|'-') term)*; term := atom (('*'|'/') atom)*."""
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
                raise ParseError(self.t[self.i - 1], "a non-zero divisor")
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
        raise ParseError(tok, "a number, an attr or '('" + (f" ({tok.text!r} is not a declared attr)"
                                                             if tok.kind == "id" else ""))
