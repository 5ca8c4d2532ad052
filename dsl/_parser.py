"""Parsing statements of the operator query language into the AST (:mod:`dsl._ast`).

The grammar is ``grammars/lsg.lark`` (package data), compiled once per process into lark's
LALR(1) parser with its contextual lexer (a word is a keyword only where the parser accepts
it) and ``cache=True``. The AST is built while parsing (lark's inline transformer, no
intermediate parse tree), so a statement parses in tens of microseconds (``bench/query.py``).
Only lark's public API is used. Every AST node carries its :class:`~dsl.Span`.
Every failure is a :class:`~dsl.QuerySyntaxError` (with line, column, a caret and what was
expected, in words) or an :class:`~dsl.InvalidQueryError`; lark's own exceptions never escape.
"""

from __future__ import annotations

import difflib
import functools
import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any, NamedTuple, cast

from lark import Lark, Token, Transformer
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedInput, UnexpectedToken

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
from ._errors import InvalidQueryError, QueryError, QuerySyntaxError

__all__ = [
    "MAX_DEPTH",
    "MAX_LENGTH",
    "LexedToken",
    "expected_at",
    "grammar_text",
    "keywords",
    "lex",
    "parse",
    "terminal_description",
]

#: Longest statement accepted, characters.
MAX_LENGTH = 100_000
#: Deepest nesting of ``not`` and parentheses in a filter.
MAX_DEPTH = 64

_GRAMMAR = ("grammars", "lsg.lark")

_PUNCTUATION = {
    "EQ": "'='",
    "NE": "'!='",
    "LT": "'<'",
    "LE": "'<='",
    "GT": "'>'",
    "GE": "'>='",
    "LPAR": "'('",
    "RPAR": "')'",
    "COMMA": "','",
    "SLASH": "'/'",
}
_CLASSES = {
    "NAME": "a label",
    "STRING": "a quoted label",
    "NUMBER": "a number",
    "CYPHER_TEXT": "Cypher text",
    "$END": "end of input",
}
_LAYERS = {
    "TARGETS": Layer.TARGET, "TARGET": Layer.TARGET,
    "LEVELS": Layer.LEVEL, "LEVEL": Layer.LEVEL,
    "POSES": Layer.POSE, "POSE": Layer.POSE,
    "FEATURES": Layer.FEATURE, "FEATURE": Layer.FEATURE,
}
_OPS = {"EQ": Comparator.EQ, "NE": Comparator.NE, "LT": Comparator.LT, "LE": Comparator.LE,
        "GT": Comparator.GT, "GE": Comparator.GE}
_FIELDS = {f.name: f for f in Field}
_WORD = re.compile(r"[\w\-]+|\S")
_KEYWORD = re.compile(r"^([a-z]+)\(\?!")


def grammar_text() -> str:
    """The grammar's source (``dsl/grammars/lsg.lark``)."""
    return resources.files(__package__).joinpath(*_GRAMMAR).read_text(encoding="utf-8")


# ----------------------------------------------------------------------------- building the AST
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


@dataclass(frozen=True, slots=True)
class _Wrapped:
    """A clause (or a condition being built) on its way into a statement."""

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


class _Build(Transformer[Token, Statement]):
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
        return Cypher(str(c[1]).rstrip(), _cover(c))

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
        value = _number(c[1])
        if value != int(value) or value < 0:
            raise InvalidQueryError(f"limit must be a whole number >= 0, got {c[1]!s}",
                                    span=_tspan(c[1]))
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


# ----------------------------------------------------------------------------- the parsers
@functools.cache
def _lark() -> Lark:
    """The LALR(1) parser that builds the AST while it parses (lark's inline transformer: no
    parse tree), with lark's contextual lexer. ``cache=True`` keeps lark's grammar analysis in
    a file under the system's temporary directory (a warm start loads it in ~10 ms)."""
    return Lark(
        grammar_text(),
        parser="lalr",
        lexer="contextual",
        # spans travel from the tokens into every AST node (lark's propagate_positions only
        # annotates parse-tree nodes, which the inline transformer never builds)
        propagate_positions=False,
        maybe_placeholders=False,
        transformer=_Build(),
        cache=True,
    )


@functools.cache
def _lark_tree() -> Lark:
    """The same grammar without the transformer: for the interactive parser (completion,
    highlighting), which needs the bare parse state."""
    return Lark(grammar_text(), parser="lalr", lexer="contextual", maybe_placeholders=False,
                cache=True)


# ----------------------------------------------------------------------------- errors
def terminal_description(name: str) -> str:
    """A terminal's human name: ``'visit'``, ``'<='``, ``a label``, ``end of input``."""
    if name in _PUNCTUATION:
        return _PUNCTUATION[name]
    if name in _CLASSES:
        return _CLASSES[name]
    kw = _keyword_terminals().get(name)
    if kw is not None:
        return f"'{kw}'"
    return name.lower()


@functools.cache
def _keyword_terminals() -> dict[str, str]:
    """Terminal name -> keyword text, for the grammar's keyword terminals (``/visit(?!...)/i``:
    a word, then the look-ahead that makes it a whole word)."""
    out = {}
    for term in _lark_tree().terminals:
        m = _KEYWORD.match(term.pattern.value)
        if m is not None:
            out[term.name] = m.group(1)
    return out


def keywords() -> tuple[str, ...]:
    """Every keyword of the language, lower case, sorted."""
    return tuple(sorted(set(_keyword_terminals().values())))


def _rank(name: str) -> tuple[int, str]:
    if name in _keyword_terminals():
        return (0, _keyword_terminals()[name])
    if name in _PUNCTUATION:
        return (1, _PUNCTUATION[name])
    return (2 if name != "$END" else 3, name)


def _describe_expected(names: set[str]) -> list[str]:
    return [terminal_description(n) for n in sorted(names, key=_rank)]


def _join(items: Sequence[str]) -> str:
    if len(items) <= 1:
        return "".join(items)
    return f"{', '.join(items[:-1])} or {items[-1]}"


def position(text: str, offset: int) -> tuple[int, int]:
    """1-based (line, column) of a character offset."""
    line = text.count("\n", 0, offset) + 1
    column = offset - (text.rfind("\n", 0, offset) + 1) + 1
    return line, column


def _syntax_error(text: str, exc: UnexpectedInput) -> QuerySyntaxError:
    expected: set[str] = set()
    if isinstance(exc, UnexpectedToken):
        tok = exc.token
        expected = set(exc.accepts or exc.expected)
        if tok.type == "$END":
            offset = len(text.rstrip())
            width, found = 1, "end of input"
        else:
            offset = tok.start_pos or 0
            value = str(tok)
            if tok.type == "CYPHER_TEXT" and "CYPHER_TEXT" not in expected:
                # the contextual lexer fell back to the root lexer: show the offending word
                if value[:1] in "\"'":
                    word, found = value.split("\n")[0], "an unterminated quoted label"
                else:
                    m = _WORD.match(value)
                    word = m.group(0) if m else value[:1]
                    found = repr(word)
                width = len(word)
            else:
                width, found = len(value), repr(value)
    elif isinstance(exc, UnexpectedCharacters):
        offset = exc.pos_in_stream or 0
        expected = set(exc.allowed or ())
        char = text[offset : offset + 1]
        width, found = 1, repr(char) if char else "end of input"
    else:  # pragma: no cover - UnexpectedEOF is Earley-only
        offset, width, found = len(text), 1, "end of input"
    offset = min(max(offset, 0), len(text))
    line, column = position(text, offset)
    names = _describe_expected(expected)
    suggestions: list[str] = []
    if found.startswith("'") and expected:
        word = found[1:-1].lower()
        kws = [_keyword_terminals()[n] for n in expected if n in _keyword_terminals()]
        suggestions = difflib.get_close_matches(word, kws, n=3, cutoff=0.7)
        # a keyword run into the next word ('visitcar-1'): suggest the keyword
        glued = [k for k in kws if word.startswith(k) and k not in suggestions]
        suggestions = sorted(glued, key=len, reverse=True)[:1] + suggestions
    message = f"syntax error: unexpected {found}"
    if names:
        message += f"; expected {_join(names)}"
    return QuerySyntaxError(
        message, text=text, span=Span(offset, offset + max(width, 1), line, column),
        expected=names, found=found, suggestions=suggestions,
    )


def _locate(err: QueryError, text: str) -> QueryError:
    """Give an error raised while building the AST the statement it came from."""
    err.text = text
    return err


# ----------------------------------------------------------------------------- entry points
def parse(text: str) -> Statement:
    """Parse one statement.

    Raises
    ------
    QuerySyntaxError
        The statement does not parse (line, column, caret, expected tokens).
    InvalidQueryError
        It parses but is malformed (a number out of range, an empty quoted label, a filter
        nested too deeply, a statement that is too long).

    Examples
    --------
    >>> parse("Visit front-bumper-1 in Level-0 of car-1") == Visit(Ref(
    ...     Name("front-bumper-1"), Name("Level-0"), Name("car-1")))
    True
    """
    if not isinstance(text, str):
        raise InvalidQueryError(f"a statement is text, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise InvalidQueryError(f"the statement is {len(text)} characters long; the most is "
                                f"{MAX_LENGTH}")
    try:
        statement = cast(Statement, _lark().parse(text))
    except UnexpectedInput as exc:
        raise _syntax_error(text, exc) from None
    except QueryError as exc:
        raise _locate(exc, text) from None
    except LarkError as exc:  # pragma: no cover - defensive: no other lark error is expected
        line, column = position(text, 0)
        raise QuerySyntaxError(f"syntax error: {exc}", text=text,
                               span=Span(0, 1, line, column)) from None
    return statement


class LexedToken(NamedTuple):
    """A token of a (possibly incomplete) statement, for highlighting."""

    type: str
    start: int
    end: int
    text: str

    @property
    def keyword(self) -> bool:
        return self.type in _keyword_terminals()


def lex(text: str) -> tuple[list[LexedToken], int | None]:
    """Tokens as the parser sees them, up to the first syntax error.

    Returns the tokens and the offset where the statement stops parsing (None when all of it
    parses as a prefix of a statement). Used by the console's highlighter.
    """
    tokens: list[LexedToken] = []
    if len(text) > MAX_LENGTH:
        return tokens, 0
    ip = _lark_tree().parse_interactive(text)
    try:
        for tok in ip.iter_parse():
            tokens.append(LexedToken(tok.type, tok.start_pos or 0, tok.end_pos or 0, str(tok)))
    except UnexpectedInput as exc:
        if isinstance(exc, UnexpectedToken):
            tok = exc.token
            if tok.type == "$END":
                return tokens, None
            return tokens, tok.start_pos or 0
        if isinstance(exc, UnexpectedCharacters):
            return tokens, exc.pos_in_stream
        return tokens, len(text)  # pragma: no cover
    except LarkError:  # pragma: no cover - defensive
        return tokens, 0
    return tokens, None


def expected_at(text: str) -> set[str] | None:
    """The terminals the parser accepts after ``text`` (a statement's beginning), or None when
    ``text`` itself does not parse as the beginning of a statement."""
    if len(text) > MAX_LENGTH:
        return None
    ip = _lark_tree().parse_interactive(text)
    try:
        ip.exhaust_lexer()
        accepted: set[str] = set(ip.accepts())  # type: ignore[no-untyped-call]
    except (UnexpectedInput, LarkError):
        return None
    return accepted


def iter_keywords(names: set[str]) -> Iterator[str]:
    """The keyword texts among terminal names."""
    kws = _keyword_terminals()
    for n in sorted(names):
        if n in kws:
            yield kws[n]
