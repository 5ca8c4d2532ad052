"""Parsing statements of the operator query language into the AST (:mod:`dsl._ast`).

The grammar (:mod:`dsl._grammar`) is compiled once per process into lark's LALR(1) parser
with its contextual lexer (a word is a keyword only where the parser accepts it) and
``cache=True``; the AST is built while parsing (:class:`~dsl._build.AstBuilder`, lark's inline
transformer), so a statement parses in tens of microseconds (``bench/query.py``). Only lark's
public API is used. Every failure is a :class:`~dsl.QuerySyntaxError` (with line, column, a
caret and what was expected, in words) or an :class:`~dsl.InvalidQueryError`; lark's own
exceptions never escape. :func:`lex` and :func:`expected_at` serve the console.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from typing import NamedTuple, cast

from lark import Lark
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from ._ast import GoTo, Inspect, Name, Ref, Span, Statement, Visit
from ._build import AstBuilder
from ._errors import InvalidQueryError, QueryError, QuerySyntaxError, clip
from ._grammar import (
    describe_expected,
    grammar_text,
    interactive_parser,
    iter_keywords,
    keyword_terminals,
)
from ._suggest import suggest

__all__ = ["MAX_LENGTH", "LexedToken", "expected_at", "lex", "parse", "position"]

#: Longest statement accepted, characters.
MAX_LENGTH = 100_000

_WORD = re.compile(r"[\w\-]+|\S")


# ----------------------------------------------------------------------------- the parser
@functools.cache
def _lark() -> Lark:
    """The LALR(1) parser that builds the AST while it parses (lark's inline transformer: no
    parse tree), with lark's contextual lexer. ``cache=True`` keeps lark's grammar analysis in
    a file under the system's temporary directory (a warm start loads it in ~25 ms)."""
    return Lark(
        grammar_text(),
        parser="lalr",
        lexer="contextual",
        # spans travel from the tokens into every AST node (lark's propagate_positions only
        # annotates parse-tree nodes, which the inline transformer never builds)
        propagate_positions=False,
        maybe_placeholders=False,
        transformer=AstBuilder(),
        cache=True,
    )


# ----------------------------------------------------------------------------- the fast path
# The navigation statements a question to the planner usually is (``visit <label> [in <label>]
# [of <label>] [as of <number>]``, ``go to ...``, ``inspect ...``; plain labels, one line)
# are read by one regular expression instead of lark's LALR loop (~10 us against ~90 us),
# into the very AST lark's transformer builds, spans included. Its pieces are the grammar's
# own terminals (``grammars/lsg.lark``: the keywords, NAME, NUMBER and the ignored
# whitespace) with the same flags, and it accepts only what the LALR parser reads the same
# way: where the grammar takes a keyword a word must be that keyword, a subject that is the
# keyword ``base`` is left to lark, and anything else -- quoted labels, paths, newlines, a
# number out of range, any text it does not match -- goes to lark, which parses it or
# raises its error. ``tests/dsl/test_parser_fast_path.py`` checks it against lark.
def _kw(word: str) -> str:
    """A keyword terminal of the grammar, ``/word(?![\\w\\-])/i``."""
    return rf"(?:{word})(?![\w\-])"


_WS = r"[ \t\r\f]"  # the grammar's %ignore'd whitespace, but newlines (they move lines)
_NAME = r"[^\W\d][\w\-]*"  # the grammar's NAME
_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"  # the grammar's NUMBER
_FAST = re.compile(
    rf"{_WS}*(?:(?P<visit>{_kw('visit')})|(?P<inspect>{_kw('inspect')})"
    rf"|(?P<go>{_kw('go')}){_WS}*(?P<to>{_kw('to')}))"
    rf"{_WS}*(?P<subject>{_NAME})"
    rf"(?:{_WS}+(?P<in>{_kw('in')}){_WS}*(?P<level>{_NAME}))?"
    rf"(?:{_WS}+(?P<of>{_kw('of')}){_WS}*(?P<target>{_NAME}))?"
    rf"(?:{_WS}+(?P<as>{_kw('as')}){_WS}*{_kw('of')}{_WS}*(?P<number>{_NUMBER}))?"
    rf"{_WS}*\Z",
    re.IGNORECASE,
)
_BASE = re.compile(_kw("base"), re.IGNORECASE)


def _fast(text: str) -> Statement | None:
    """The statement as lark's parser builds it, or None to leave it to lark."""
    m = _FAST.match(text)
    if m is None:
        return None
    start, end = m.start, m.end
    if _BASE.match(text, start("subject")):  # the keyword base, not a label
        return None
    as_of: float | None = None
    last = end("target") if m["target"] else end("level") if m["level"] else end("subject")
    ref_end = last
    if m["number"] is not None:
        as_of = float(m["number"])
        if not math.isfinite(as_of):
            return None  # lark's transformer names the number out of range
        last = end("number")
    # one line: a token's column is its offset + 1 (lark's line counter)
    subject = start("subject")
    ref = Ref(_fast_name(m, "subject"),
              _fast_name(m, "level") if m["level"] else None,
              _fast_name(m, "target") if m["target"] else None,
              Span(subject, ref_end, 1, subject + 1))
    if m["visit"] is not None:
        first = start("visit")
        return Visit(ref, as_of, Span(first, last, 1, first + 1))
    if m["inspect"] is not None:
        first = start("inspect")
        return Inspect(ref, as_of, Span(first, last, 1, first + 1))
    first = start("go")
    return GoTo(ref, as_of, Span(first, last, 1, first + 1))


def _fast_name(m: re.Match[str], group: str) -> Name:
    at = m.start(group)
    return Name(m[group], False, Span(at, m.end(group), 1, at + 1))


# ----------------------------------------------------------------------------- errors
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
                    found = repr(clip(word))
                width = len(word)
            else:
                width, found = len(value), repr(clip(value))
    elif isinstance(exc, UnexpectedCharacters):
        offset = exc.pos_in_stream or 0
        expected = set(exc.allowed or ())
        char = text[offset : offset + 1]
        width, found = 1, repr(char) if char else "end of input"
    else:  # pragma: no cover - UnexpectedEOF is Earley-only
        offset, width, found = len(text), 1, "end of input"
    offset = min(max(offset, 0), len(text))
    line, column = position(text, offset)
    names = describe_expected(expected)
    suggestions: list[str] = []
    if found.startswith("'") and expected:
        word = found[1:-1].lower()
        kws = list(iter_keywords(expected))
        suggestions = suggest(word, kws, cutoff=0.7)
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
    >>> from dsl import Name, Ref, Visit
    >>> parse("Visit front-bumper-1 in Level-0 of car-1") == Visit(Ref(
    ...     Name("front-bumper-1"), Name("Level-0"), Name("car-1")))
    True
    """
    if not isinstance(text, str):
        raise InvalidQueryError(f"a statement is text, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise InvalidQueryError(f"the statement is {len(text)} characters long; the most is "
                                f"{MAX_LENGTH}")
    fast = _fast(text)
    if fast is not None:
        return fast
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
        return self.type in keyword_terminals()


def lex(text: str) -> tuple[list[LexedToken], int | None]:
    """Tokens as the parser sees them, up to the first syntax error.

    Returns the tokens and the offset where the statement stops parsing (None when all of it
    parses as a prefix of a statement). Used by the console's highlighter.
    """
    tokens: list[LexedToken] = []
    if len(text) > MAX_LENGTH:
        return tokens, 0
    ip = interactive_parser().parse_interactive(text)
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
    ip = interactive_parser().parse_interactive(text)
    try:
        ip.exhaust_lexer()
        accepted: set[str] = set(ip.accepts())  # type: ignore[no-untyped-call]
    except (UnexpectedInput, LarkError):
        return None
    return accepted
