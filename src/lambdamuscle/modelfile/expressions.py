"""Coordinate predicates written as data, parsed without ``eval``.

Grammar (lowest precedence first; ``and``/``or``/``not`` act on comparisons, comparisons on
numbers, and comparisons chain like Python's: ``0 < x < 1e-3``)::

    expr    := and ('or' and)*
    and     := not ('and' not)*
    not     := 'not' not | cmp
    cmp     := sum (('<' | '<=' | '>' | '>=' | '==' | '!=') sum)*
    sum     := prod (('+' | '-') prod)*
    prod    := unary (('*' | '/') unary)*
    unary   := ('-' | '+') unary | power
    power   := atom ('^' unary)?
    atom    := NUMBER | 'x' | 'y' | 'z' | 'pi' | FUNC '(' expr (',' expr)* ')' | '(' expr ')'
    FUNC    := 'abs' | 'sqrt' | 'min' | 'max'

x, y, z are node coordinates (or cell centroids) in metres, after the mesh's ``scale``.
The whole expression must be a comparison (or several joined by and/or). Expressions are
limited in length and nesting depth, so no input can exhaust the parser.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["ExpressionError", "Predicate", "parse_predicate"]

MAX_LENGTH = 2000
MAX_DEPTH = 60

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op><=|>=|==|!=|\*\*|[<>+\-*/^(),]))"
)
_FUNCS = {"abs": (1, np.abs), "sqrt": (1, np.sqrt), "min": (2, np.minimum),
          "max": (2, np.maximum)}
_CMP = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal,
        "==": np.equal, "!=": np.not_equal}
_ARITH = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "^": np.power}
_WORDS = {"and", "or", "not"}


class ExpressionError(ValueError):
    """A predicate does not parse; the message gives the column and what was expected."""


@dataclass(frozen=True)
class _Tok:
    kind: str  # num, name, op, end
    text: str
    col: int


def _tokenize(text: str) -> list[_Tok]:
    toks: list[_Tok] = []
    pos = 0
    n = len(text)
    while pos < n:
        if text[pos:].strip() == "":
            break
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            col = pos + len(text[pos:]) - len(text[pos:].lstrip()) + 1
            bad = text[col - 1] if col - 1 < n else ""
            raise ExpressionError(f"column {col}: unexpected character {bad!r}")
        kind = m.lastgroup
        toks.append(_Tok(kind, m.group(kind), m.start(kind) + 1))
        pos = m.end()
    if any(t.text == "**" for t in toks):
        toks = [_Tok("op", "^", t.col) if t.text == "**" else t for t in toks]
    toks.append(_Tok("end", "", n + 1))
    return toks


# A node is (kind, evaluator): kind "num" or "bool"; evaluator maps xyz (n, 3) -> array/scalar
_Node = tuple[str, Callable[[np.ndarray], object]]


class _Parser:
    def __init__(self, text: str):
        self.toks = _tokenize(text)
        self.i = 0
        self.depth = 0

    # -- helpers
    @property
    def tok(self) -> _Tok:
        return self.toks[self.i]

    def _describe(self, t: _Tok) -> str:
        return "the end of the expression" if t.kind == "end" else repr(t.text)

    def error(self, expected: str, t: _Tok | None = None) -> ExpressionError:
        t = t or self.tok
        return ExpressionError(f"column {t.col}: expected {expected}, found {self._describe(t)}")

    def accept(self, *texts: str) -> _Tok | None:
        t = self.tok
        if t.kind in ("op", "name") and t.text in texts:
            self.i += 1
            return t
        return None

    def expect(self, text: str) -> None:
        if not self.accept(text):
            raise self.error(repr(text))

    def enter(self) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise ExpressionError(f"column {self.tok.col}: nested more than {MAX_DEPTH} deep")

    def need(self, node: _Node, kind: str, t: _Tok) -> _Node:
        if node[0] != kind:
            what = "a comparison (e.g. x < 0.001)" if kind == "bool" else "a number"
            got = "a comparison" if node[0] == "bool" else "a number"
            raise ExpressionError(f"column {t.col}: expected {what}, found {got}")
        return node

    # -- grammar
    def parse(self) -> _Node:
        node = self.expr()
        if self.tok.kind != "end":
            raise self.error("'and', 'or', an operator or the end")
        return node

    def expr(self) -> _Node:
        self.enter()
        node = self._chain(self.and_, "or", np.logical_or)
        self.depth -= 1
        return node

    def and_(self) -> _Node:
        return self._chain(self.not_, "and", np.logical_and)

    def _chain(self, sub, word: str, combine) -> _Node:
        """sub (word sub)*, evaluated in a loop (no deep closures for long chains)."""
        t0 = self.tok
        node = sub()
        if self.tok.text != word or self.tok.kind != "name":
            return node
        parts = [self.need(node, "bool", t0)[1]]
        while self.accept(word) is not None:
            t1 = self.tok
            parts.append(self.need(sub(), "bool", t1)[1])

        def evaluate(X, parts=parts):
            out = parts[0](X)
            for g in parts[1:]:
                out = combine(out, g(X))
            return out

        return ("bool", evaluate)

    def not_(self) -> _Node:
        if self.accept("not") is not None:
            self.enter()
            t = self.tok
            inner = self.need(self.not_(), "bool", t)[1]
            self.depth -= 1
            return ("bool", lambda X, a=inner: np.logical_not(a(X)))
        return self.cmp()

    def cmp(self) -> _Node:
        t0 = self.tok
        node = self.sum_()
        terms = []
        while (t := self.accept(*_CMP)) is not None:
            left = self.need(node, "num", t0)[1] if not terms else terms[-1][2]
            t1 = self.tok
            right = self.need(self.sum_(), "num", t1)[1]
            terms.append((t.text, left, right))
            node = ("bool", None)
        if not terms:
            return node

        def evaluate(X, terms=terms):
            out = None
            with np.errstate(all="ignore"):
                for op, a, b in terms:
                    r = _CMP[op](a(X), b(X))
                    out = r if out is None else np.logical_and(out, r)
            return out

        return ("bool", evaluate)

    def _binary(self, sub, ops: tuple[str, ...]) -> _Node:
        t0 = self.tok
        node = sub()
        if not (self.tok.kind == "op" and self.tok.text in ops):
            return node
        first = self.need(node, "num", t0)[1]
        rest = []
        while (t := self.accept(*ops)) is not None:
            t1 = self.tok
            rest.append((_ARITH[t.text], self.need(sub(), "num", t1)[1]))

        def evaluate(X, first=first, rest=rest):
            out = first(X)
            with np.errstate(all="ignore"):
                for f, g in rest:
                    out = f(out, g(X))
            return out

        return ("num", evaluate)

    def sum_(self) -> _Node:
        return self._binary(self.prod, ("+", "-"))

    def prod(self) -> _Node:
        return self._binary(self.unary, ("*", "/"))

    def unary(self) -> _Node:
        if (t := self.accept("-", "+")) is not None:
            self.enter()
            t1 = self.tok
            inner = self.need(self.unary(), "num", t1)[1]
            self.depth -= 1
            if t.text == "+":
                return ("num", inner)
            return ("num", lambda X, a=inner: _safe(np.negative, a(X)))
        return self.power()

    def power(self) -> _Node:
        t0 = self.tok
        node = self.atom()
        if self.accept("^") is not None:
            base = self.need(node, "num", t0)[1]
            self.enter()
            t1 = self.tok
            exp = self.need(self.unary(), "num", t1)[1]
            self.depth -= 1
            node = ("num", lambda X, a=base, b=exp: _safe(np.power, a(X), b(X)))
        return node

    def atom(self) -> _Node:
        t = self.tok
        if t.kind == "num":
            self.i += 1
            v = float(t.text)
            if not math.isfinite(v):
                raise ExpressionError(f"column {t.col}: number {t.text} is not finite")
            return ("num", lambda X, v=v: v)
        if t.kind == "name":
            self.i += 1
            name = t.text
            if name in ("x", "y", "z"):
                k = "xyz".index(name)
                return ("num", lambda X, k=k: X[:, k])
            if name == "pi":
                return ("num", lambda X: math.pi)
            if name in _FUNCS:
                nargs, f = _FUNCS[name]
                self.expect("(")
                args = []
                for j in range(nargs):
                    if j:
                        self.expect(",")
                    t1 = self.tok
                    args.append(self.need(self.expr(), "num", t1)[1])
                if self.tok.text == ",":
                    raise ExpressionError(f"column {self.tok.col}: {name}() takes {nargs} "
                                          f"argument{'s' if nargs > 1 else ''}")
                self.expect(")")
                return ("num", lambda X, f=f, a=args: _safe(f, *(g(X) for g in a)))
            if name in _WORDS:
                raise self.error("a number, x, y, z or '('", t)
            raise ExpressionError(
                f"column {t.col}: unknown name {name!r}; allowed: x, y, z, pi, "
                f"{', '.join(_FUNCS)}, and, or, not")
        if self.accept("(") is not None:
            node = self.expr()
            self.expect(")")
            return node
        raise self.error("a number, x, y, z, a function or '('")


def _safe(f, *args):
    with np.errstate(all="ignore"):
        return f(*args)


@dataclass(frozen=True)
class Predicate:
    """A parsed predicate: ``p(xyz)`` with xyz of shape (n, 3) gives a bool array (n,)."""

    text: str
    _eval: Callable[[np.ndarray], object]

    def __call__(self, xyz: np.ndarray) -> np.ndarray:
        X = np.asarray(xyz, dtype=float).reshape(-1, 3)
        out = np.asarray(self._eval(X))
        return np.broadcast_to(out, (X.shape[0],)).astype(bool, copy=True)


def parse_predicate(text: str) -> Predicate:
    """Parse ``text`` (e.g. ``"x < 0.001 and abs(y) <= 2e-3"``); ExpressionError if it is not
    a valid predicate."""
    if not isinstance(text, str):
        raise ExpressionError(f"a predicate must be a string, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"longer than {MAX_LENGTH} characters")
    if not text.strip():
        raise ExpressionError("empty; give comparisons of x, y, z such as 'x < 0.001'")
    p = _Parser(text)
    kind, f = p.parse()
    if kind != "bool":
        raise ExpressionError("the expression is a number, not a condition; compare it, "
                              "e.g. 'x < 0.001'")
    return Predicate(text, f)
