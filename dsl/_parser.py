"""Parsing statements of the operator query language into the AST (:mod:`dsl._ast`).

The grammar is ``grammars/lsg.lark`` (package data), compiled once per process into an LALR(1)
parser. Its lexer is lark's contextual lexer specialised to this grammar (:class:`_Lexer`: one
regex; a word is a keyword only where the parser accepts it), and the AST is built while
parsing (an inline transformer, no intermediate parse tree), which keeps a typical statement's
parse in the tens of microseconds. Every AST node carries its :class:`~dsl.Span`.
Every failure is a :class:`~dsl.QuerySyntaxError` (with line, column, a caret and what was
expected, in words) or an :class:`~dsl.InvalidQueryError`; lark's own exceptions never escape.
"""

from __future__ import annotations

import difflib
import functools
import itertools
import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any, NamedTuple, cast

from lark import Lark, Token, Transformer
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedInput, UnexpectedToken
from lark.lexer import Lexer, PatternStr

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


def _value(item: Any) -> float | Name:
    return item if isinstance(item, Name) else float(item.value)


def _unquote(text: str) -> str:
    body = text[1:-1]
    return re.sub(r"\\(.)", r"\1", body, flags=re.DOTALL)


class _Build(Transformer[Token, Statement]):
    """Callbacks of the LALR parser: each rule reduces straight to its AST node."""

    # --- statements
    def start(self, c: list[Any]) -> Statement:
        statement: Statement = c[0]
        return statement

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
        return Nearest(c[1], origin.value if origin else None, where.value if where else None,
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

    def comparison(self, c: list[Any]) -> _Wrapped:
        span = _cover(c)
        return self._cond(Comparison(c[0].value, c[1].value, _value(c[2]), span), span, 0)

    def membership(self, c: list[Any]) -> _Wrapped:
        span = _cover(c)
        values = tuple(_value(x) for x in c[3:-1:2])
        return self._cond(Membership(c[0].value, values, span), span, 0)

    def distance(self, c: list[Any]) -> _Wrapped:
        span = _cover(c)
        origin: Origin | None = c[1].value if len(c) == 4 else None
        return self._cond(Distance(origin, c[-2].value, _number(c[-1]), span), span, 0)

    def field(self, c: list[Token]) -> _Wrapped:
        return _Wrapped("field", _FIELDS[c[0].type], _tspan(c[0]))

    def comparator(self, c: list[Token]) -> _Wrapped:
        return _Wrapped("op", _OPS[c[0].type], _tspan(c[0]))

    def number(self, c: list[Token]) -> _Wrapped:
        return _Wrapped("value", _number(c[0]), _tspan(c[0]))

    # --- references
    def ref(self, c: list[Any]) -> Ref:
        subject: Node = c[0]
        level: Node | None = None
        target: Node | None = None
        for i in range(1, len(c) - 1, 2):
            if c[i].type == "IN":
                level = c[i + 1]
            else:
                target = c[i + 1]
        return Ref(subject, level, target, _cover(c))

    def path(self, c: list[Any]) -> Path:
        return Path(tuple(x for x in c if isinstance(x, Name)), _cover(c))

    def base(self, c: list[Token]) -> Base:
        return Base(_tspan(c[0]))

    def name(self, c: list[Token]) -> Name:
        tok = c[0]
        if tok.type == "STRING":
            text = _unquote(str(tok))
            if not text:
                raise InvalidQueryError("an empty quoted label names nothing", span=_tspan(tok))
            return Name(text, True, _tspan(tok))
        return Name(str(tok), False, _tspan(tok))


# ----------------------------------------------------------------------------- the lexer
_PUNCT_TYPES = {"=": "EQ", "==": "EQ", "!=": "NE", "<>": "NE", "<": "LT", "<=": "LE", ">": "GT",
                ">=": "GE", "(": "LPAR", ")": "RPAR", ",": "COMMA", "/": "SLASH"}
_MASTER = re.compile(
    r"(?P<WS>[ \t\r\n\f]+)"
    r"|(?P<NAME>[^\W\d][\w\-]*)"
    r"|(?P<NUMBER>[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<STRING>\"(?:[^\"\\\n]|\\.)*\"|'(?:[^'\\\n]|\\.)*')"
    r"|(?P<OP><=|>=|!=|<>|==|[=<>(),/])")


class _Token(Token):
    """lark's Token, built without lark's generic constructor (a third of the lexer's time)."""

    __slots__ = ()

    def __new__(cls, type: str, value: str, start_pos: int, line: int, column: int,
                end_line: int, end_column: int, end_pos: int) -> _Token:
        self = str.__new__(cls, value)
        self.type = type
        self.value = value
        self.start_pos = start_pos
        self.line = line
        self.column = column
        self.end_line = end_line
        self.end_column = end_column
        self.end_pos = end_pos
        return self


class _Lexer(Lexer):
    """lark's contextual lexer, specialised to this grammar: one master regex, and a word is
    a keyword exactly where the parser's current state accepts that keyword (else a label).

    Where nothing matches, the rest of the input becomes one ``CYPHER_TEXT`` token, as lark's
    contextual lexer falls back to its root lexer (whose ``CYPHER_TEXT`` matches anything): the
    parser then reports the unexpected token. ``tests/dsl/test_dsl_lexer.py`` checks that this
    lexer and lark's own contextual lexer parse every input alike.
    """

    __future_interface__ = 2

    def __init__(self, conf: Any) -> None:
        self._keywords: dict[str, str] = {}
        for term in conf.terminals:
            pattern = term.pattern
            if isinstance(pattern, PatternStr) and pattern.value.isalpha():
                self._keywords[pattern.value.lower()] = term.name

    def lex(self, lexer_state: Any, parser_state: Any) -> Iterator[Token]:
        text: str = lexer_state.text.text
        states = parser_state.parse_conf.parse_table.states
        keywords = self._keywords
        match = _MASTER.match
        pos, line, line_start, end = 0, 1, 0, len(text)
        while pos < end:
            m = match(text, pos)
            kind = m.lastgroup if m is not None else None
            if kind == "WS":
                assert m is not None
                value = m.group()
                newlines = value.count("\n")
                if newlines:
                    line += newlines
                    line_start = pos + value.rindex("\n") + 1
                pos = m.end()
                continue
            column = pos - line_start + 1
            accepts = states[parser_state.position]
            if m is None or "CYPHER_TEXT" in accepts:
                value = text[pos:]
                if value[0].isspace():  # whitespace the grammar does not ignore (\v, ...)
                    yield _Token("UNEXPECTED", value[0], pos, line, column, line, column + 1,
                                pos + 1)
                    return
                nl = value.count("\n")
                last = value.rfind("\n")
                yield _Token("CYPHER_TEXT", value, pos, line, column, line + nl,
                            (len(value) - last) if nl else column + len(value), end)
                return
            value = m.group()
            if kind == "NAME":
                kw = keywords.get(value.lower())
                if kw is not None and (kw in accepts or "NAME" not in accepts):
                    kind = kw
            elif kind == "OP":
                kind = _PUNCT_TYPES[value]
                if kind not in accepts:  # lark's root-lexer fallback: the rest, verbatim
                    yield _Token("CYPHER_TEXT", text[pos:], pos, line, column, line,
                                column + end - pos, end)
                    return
            assert kind is not None
            stop = m.end()
            yield _Token(kind, value, pos, line, column, line, column + len(value), stop)
            pos = stop


@functools.cache
def _lark() -> Lark:
    return Lark(
        grammar_text(),
        parser="lalr",
        lexer=_Lexer,
        # spans travel from the tokens into every AST node (lark's propagate_positions only
        # annotates parse-tree nodes, which the inline transformer never builds)
        propagate_positions=False,
        maybe_placeholders=False,
        transformer=_Build(),
    )


@functools.cache
def _lark_tree() -> Lark:
    """The same grammar without the transformer: for the interactive parser (completion,
    highlighting), which needs the bare parse state."""
    return Lark(grammar_text(), parser="lalr", lexer=_Lexer, propagate_positions=True)


@functools.cache
def _lark_reference() -> Lark:
    """The grammar with lark's own contextual lexer (the reference the fast lexer follows)."""
    return Lark(grammar_text(), parser="lalr", lexer="contextual", propagate_positions=True,
                maybe_placeholders=False, transformer=_Build())


# ----------------------------------------------------------------------------- the LALR loop
class _Tables(NamedTuple):
    """lark's LALR tables for :func:`_lark`, flattened for :func:`_drive`: per state, token
    type -> (shift?, next state or rule number); per rule, (size, lhs name, callback)."""

    actions: dict[int, dict[str, tuple[bool, int]]]
    rules: list[tuple[int, str, Any, Any]]
    start: int
    end: int
    lark_states: Any


@functools.cache
def _tables() -> _Tables:
    from lark.parse_tree_builder import ExpandSingleChild
    from lark.parsers.lalr_analysis import Shift

    parser = _lark().parser.parser.parser
    table = parser.parse_table
    rule_number: dict[Any, int] = {}
    rules: list[tuple[int, str, Any, Any]] = []
    actions: dict[int, dict[str, tuple[bool, int]]] = {}
    for state, row in table.states.items():
        flat: dict[str, tuple[bool, int]] = {}
        for key, (action, arg) in row.items():
            symbol = str(key)  # lark's rule names are Tokens: slow to hash and compare
            if action is Shift:
                flat[symbol] = (True, arg)
            else:
                if arg not in rule_number:
                    rule_number[arg] = len(rules)
                    callback = parser.callbacks[arg]
                    # a '?rule' with one child reduces to that child: no call needed
                    inline = isinstance(callback, ExpandSingleChild)
                    rules.append((len(arg.expansion), str(arg.origin.name),
                                  None if inline else callback, callback))
                flat[symbol] = (False, rule_number[arg])
        actions[state] = flat
    return _Tables(actions, rules, table.start_states["start"], table.end_states["start"],
                   table.states)


class _LexState:
    """What :class:`_Lexer` reads of a parser state: the table and the current state (set by
    :func:`_drive` at every shift, the only moment the lexer looks)."""

    __slots__ = ("parse_conf", "position")

    def __init__(self, lark_states: Any, position: int) -> None:
        self.parse_conf = _LexConf(lark_states)
        self.position = position


class _LexConf:
    __slots__ = ("parse_table",)

    def __init__(self, states: Any) -> None:
        self.parse_table = _LexTable(states)


class _LexTable:
    __slots__ = ("states",)

    def __init__(self, states: Any) -> None:
        self.states = states


class _Unexpected(Exception):
    """The fast loop met a token the table has no action for: lark reports it."""


def _drive(text: str) -> Any:
    """lark's LALR loop over the same tables and callbacks, without its per-token overhead
    (Rule and Token comparisons in dictionary lookups). On a syntax error it raises
    :class:`_Unexpected`, and :func:`parse` lets lark parse the text again to describe it."""
    tables = _tables()
    actions, rules, end = tables.actions, tables.rules, tables.end
    stack = [tables.start]
    values: list[Any] = []
    lex_state = _LexState(tables.lark_states, tables.start)
    lexer = _lark().parser.lexer
    for token in itertools.chain(lexer.lex(_TextState(text), lex_state), (None,)):
        kind = "$END" if token is None else token.type
        while True:
            action = actions[stack[-1]].get(kind)
            if action is None:
                raise _Unexpected
            shift, arg = action
            if shift:
                stack.append(arg)
                values.append(token)
                lex_state.position = arg
                break
            size, origin, callback, general = rules[arg]
            if callback is None and size == 1:  # an inlined '?rule' of one child
                del stack[-1]
            else:
                if size:
                    children = values[-size:]
                    del stack[-size:]
                    del values[-size:]
                else:
                    children = []
                values.append((callback or general)(children))
            stack.append(actions[stack[-1]][origin][1])
            if token is None and stack[-1] == end:
                return values[-1]
    raise _Unexpected


class _TextState:
    """What :class:`_Lexer` reads of lark's lexer state: the text."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = _Text(text)


class _Text:
    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text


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
    out = {}
    for term in _lark_tree().terminals:
        pattern = term.pattern
        if isinstance(pattern, PatternStr) and pattern.value.isalpha():
            out[term.name] = pattern.value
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
        try:
            statement = cast(Statement, _drive(text))
        except _Unexpected:
            statement = cast(Statement, _lark().parse(text))  # raises lark's own description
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
