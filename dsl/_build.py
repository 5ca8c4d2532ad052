"""Building the AST (:mod:`dsl._ast`) while lark's LALR parser reduces: one callback per rule
of ``grammars/lsg.lark`` (lark's inline transformer; no parse tree is built).

Every node gets the :class:`~dsl.Span` of the text it came from. Numbers out of range, empty
quoted labels, limits that are no whole number and filters nested deeper than
:data:`MAX_DEPTH` raise :class:`~dsl.InvalidQueryError` (the parser gives it the statement).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any, NamedTuple

from lark import Token, Transformer

from lsg_db import Layer

from ._ast import (
    And,
    Base,
    Comparator,
    Comparison,
    Condition,
    CountNodes,
    Cypher,
    Distance,
    Field,
    GoTo,
    Inspect,
    ListNodes,
    Membership,
    Name,
    Nearest,
    Node,
    Not,
    Or,
    Origin,
    Path,
    PathTo,
    Ref,
    ReturnToBase,
    Robot,
    Show,
    Span,
    Statement,
    Visit,
)
from ._errors import InvalidQueryError, clip

__all__ = ["MAX_DEPTH", "MAX_LIMIT", "AstBuilder"]

#: Deepest nesting of ``not`` and parentheses in a filter.
MAX_DEPTH = 64
#: The largest ``limit`` (the engine takes a signed 64-bit integer).
MAX_LIMIT = 2**63 - 1

_LAYERS = {
    "TARGETS": Layer.TARGET, "TARGET": Layer.TARGET,
    "LEVELS": Layer.LEVEL, "LEVEL": Layer.LEVEL,
    "POSES": Layer.POSE, "POSE": Layer.POSE,
    "FEATURES": Layer.FEATURE, "FEATURE": Layer.FEATURE,
}
_OPS = {"EQ": Comparator.EQ, "NE": Comparator.NE, "LT": Comparator.LT, "LE": Comparator.LE,
        "GT": Comparator.GT, "GE": Comparator.GE}
_FIELDS = {f.name: f for f in Field}


def _tspan(tok: Token) -> Span:
    return Span(tok.start_pos or 0, tok.end_pos or 0, tok.line or 1, tok.column or 1)


def _span(item: Any) -> Span:
    if isinstance(item, Token):
        return _tspan(item)
    span: Span = item.span
    return span


def _cover(children: Sequence[Any]) -> Span:
    """The span from the first child to the last (``_span(first).to(_span(last))``, built
    without the two intermediate spans: this runs once per reduction)."""
    first, last = children[0], children[-1]
    if isinstance(first, Token):
        start, line, column = first.start_pos or 0, first.line or 1, first.column or 1
        first_end = first.end_pos or 0
    else:
        span = first.span
        start, line, column, first_end = span.start, span.line, span.column, span.end
    last_end = (last.end_pos or 0) if isinstance(last, Token) else last.span.end
    return Span(start, max(first_end, last_end), line, column)


class _Wrapped(NamedTuple):
    """A clause (or a condition being built) on its way into a statement (transient, never
    in the AST: a tuple, which builds in a quarter of a frozen dataclass's time)."""

    kind: str
    value: Any
    span: Span
    depth: int = 0


def _number(tok: Token) -> float:
    value = float(tok)
    if not math.isfinite(value):
        raise InvalidQueryError(f"number {str(tok)!r} is out of range", span=_tspan(tok))
    return value


def _value(tok: Token) -> float | Name:
    """A comparison's value: a number, a label or a quoted label."""
    return _number(tok) if tok.type == "NUMBER" else _name(tok)


def _name(tok: Token) -> Name:
    if tok.type == "STRING":
        text = _unquote(str(tok))
        if not text:
            raise InvalidQueryError("an empty quoted label names nothing", span=_tspan(tok))
        return Name(text, True, _tspan(tok))
    return Name(str(tok), False, _tspan(tok))


def _node(item: Token | Path) -> Node:
    """A reference's part: a label, a quoted label, ``base`` or a path (already built)."""
    if isinstance(item, Token):
        return Base(_tspan(item)) if item.type == "BASE" else _name(item)
    return item


def _unquote(text: str) -> str:
    body = text[1:-1]
    return re.sub(r"\\(.)", r"\1", body, flags=re.DOTALL)


class AstBuilder(Transformer[Token, Statement]):
    """Callbacks of the LALR parser: each rule reduces straight to its AST node."""

    # --- statements (``?start`` reduces to the statement itself)
    @staticmethod
    def _clauses(c: Sequence[Any]) -> dict[str, _Wrapped]:
        return {x.kind: x for x in c if isinstance(x, _Wrapped)}

    @staticmethod
    def _as_of(clauses: dict[str, _Wrapped]) -> float | None:
        w = clauses.get("as_of")
        return None if w is None else float(w.value)

    def visit(self, c: list[Any]) -> Visit:
        return Visit(c[1], self._as_of(self._clauses(c)), _cover(c))

    def go_to(self, c: list[Any]) -> GoTo:
        return GoTo(c[2], self._as_of(self._clauses(c)), _cover(c))

    def inspect(self, c: list[Any]) -> Inspect:
        return Inspect(c[1], self._as_of(self._clauses(c)), _cover(c))

    def return_to_base(self, c: list[Any]) -> ReturnToBase:
        return ReturnToBase(self._as_of(self._clauses(c)), _cover(c))

    def list_nodes(self, c: list[Any]) -> ListNodes:
        k = self._clauses(c)
        scope = k.get("scope")
        where = k.get("where")
        limit = k.get("limit")
        return ListNodes(k["layer"].value, scope.value if scope else None,
                         where.value if where else None, limit.value if limit else None,
                         self._as_of(k), _cover(c))

    def count_nodes(self, c: list[Any]) -> CountNodes:
        k = self._clauses(c)
        scope = k.get("scope")
        where = k.get("where")
        return CountNodes(k["layer"].value, scope.value if scope else None,
                          where.value if where else None, self._as_of(k), _cover(c))

    def show(self, c: list[Any]) -> Show:
        return Show(c[1], self._as_of(self._clauses(c)), _cover(c))

    def path_to(self, c: list[Any]) -> PathTo:
        return PathTo(c[2], self._as_of(self._clauses(c)), _cover(c))

    def nearest(self, c: list[Any]) -> Nearest:
        k = self._clauses(c)
        origin = k.get("origin")
        where = k.get("where")
        return Nearest(_name(c[1]), origin.value if origin else None,
                       where.value if where else None,
                       self._as_of(k), _cover(c))

    def cypher(self, c: list[Any]) -> Cypher:
        return Cypher(str(c[1]).rstrip(), _cover(c), _tspan(c[1]))

    # --- clauses
    def target_set(self, c: list[Token]) -> _Wrapped:
        return _Wrapped("layer", _LAYERS[c[0].type], _tspan(c[0]))

    child_set = target_set

    def scope(self, c: list[Any]) -> _Wrapped:
        return _Wrapped("scope", c[1], _cover(c))

    def origin(self, c: list[Any]) -> _Wrapped:
        return _Wrapped("origin", c[1], _cover(c))

    def robot(self, c: list[Any]) -> _Wrapped:
        return _Wrapped("origin", Robot(_span(c[1])), _cover(c))

    def limit(self, c: list[Token]) -> _Wrapped:
        digits = str(c[1]).lstrip("+")
        value: float = int(digits) if digits.isdigit() and digits.isascii() else _number(c[1])
        if value != int(value) or value < 0:
            raise InvalidQueryError(f"limit must be a whole number >= 0, got {clip(str(c[1]))}",
                                    span=_tspan(c[1]))
        if int(value) > MAX_LIMIT:
            raise InvalidQueryError(f"limit {clip(str(c[1]))} is too large; the most is "
                                    f"{MAX_LIMIT} (2**63 - 1)", span=_tspan(c[1]))
        return _Wrapped("limit", int(value), _cover(c))

    def as_of(self, c: list[Token]) -> _Wrapped:
        return _Wrapped("as_of", _number(c[2]), _cover(c))

    # --- filters (conditions travel wrapped, with their nesting depth)
    def where(self, c: list[Any]) -> _Wrapped:
        cond: _Wrapped = c[1]
        return _Wrapped("where", cond.value, _cover(c))

    @staticmethod
    def _cond(value: Condition, span: Span, depth: int) -> _Wrapped:
        if depth > MAX_DEPTH:
            raise InvalidQueryError(f"the filter is nested more than {MAX_DEPTH} levels deep",
                                    span=span)
        return _Wrapped("cond", value, span, depth)

    def disjunction(self, c: list[Any]) -> _Wrapped:
        terms = [x for x in c if isinstance(x, _Wrapped)]
        span = _cover(c)
        return self._cond(Or(tuple(t.value for t in terms), span), span,
                          1 + max(t.depth for t in terms))

    def conjunction(self, c: list[Any]) -> _Wrapped:
        terms = [x for x in c if isinstance(x, _Wrapped)]
        span = _cover(c)
        return self._cond(And(tuple(t.value for t in terms), span), span,
                          1 + max(t.depth for t in terms))

    def negate(self, c: list[Any]) -> _Wrapped:
        span = _cover(c)
        return self._cond(Not(c[1].value, span), span, c[1].depth + 1)

    def atom(self, c: list[Any]) -> _Wrapped:  # ( condition )
        inner: _Wrapped = c[1]
        return self._cond(inner.value, _cover(c), inner.depth + 1)

    def comparison(self, c: list[Token]) -> _Wrapped:
        span = _cover(c)
        return self._cond(Comparison(_FIELDS[c[0].type], _OPS[c[1].type], _value(c[2]), span),
                          span, 0)

    def membership(self, c: list[Token]) -> _Wrapped:
        span = _cover(c)
        values = tuple(_value(x) for x in c[3:-1:2])
        return self._cond(Membership(_FIELDS[c[0].type], values, span), span, 0)

    def distance(self, c: list[Any]) -> _Wrapped:
        span = _cover(c)
        origin: Origin | None = c[1].value if len(c) == 4 else None
        return self._cond(Distance(origin, _OPS[c[-2].type], _number(c[-1]), span), span, 0)

    # --- references
    def ref(self, c: list[Any]) -> Ref:
        subject = _node(c[0])
        level: Node | None = None
        target: Node | None = None
        for i in range(1, len(c) - 1, 2):
            if c[i].type == "IN":
                level = _node(c[i + 1])
            else:
                target = _node(c[i + 1])
        return Ref(subject, level, target, _cover(c))

    def path(self, c: list[Token]) -> Path:
        return Path(tuple(_name(x) for x in c[::2]), _cover(c))
