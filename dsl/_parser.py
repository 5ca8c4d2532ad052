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
import re
from collections.abc import Sequence
from typing import NamedTuple, cast

from lark import Lark
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from ._ast import Span, Statement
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
