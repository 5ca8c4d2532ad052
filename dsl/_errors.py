"""Errors of the query language, in the project's one error tree (:class:`lsg_db.LSGError`).

Each error knows where in the statement it arose (``line``, ``column``, ``span``) when it has a
place, and renders the caret block the console prints (:meth:`QueryError.render`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from lsg_db import LSGError, ReadOnlyError

from ._ast import Span

__all__ = [
    "AmbiguousReferenceError",
    "CypherRefusedError",
    "InvalidQueryError",
    "PlanningUnavailableError",
    "QueryError",
    "QuerySyntaxError",
    "StatusMismatchError",
    "UnknownNameError",
    "WriteRefusedError",
    "caret_block",
    "clip",
    "clip_words",
]

#: Characters of a statement's line shown around an error (before, and in all).
_BEFORE, _WINDOW = 30, 100


def clip(text: str, width: int = 60) -> str:
    """``text`` cut to ``width`` characters (an ellipsis marks the cut), for echoing input."""
    return text if len(text) <= width else text[: width - 1] + "\u2026"


_LONG_WORD = re.compile(rf"\S{{{_WINDOW + 1},}}")


def clip_words(message: str) -> str:
    """``message`` with every run of more than 100 non-blank characters cut to its first
    70 and last 20 (an ellipsis between): an error never echoes a huge label or statement.

    >>> clip_words("no node labelled '" + "a" * 500 + "'").count("a") < 100
    True
    """
    return _LONG_WORD.sub(lambda m: f"{m.group(0)[:70]}\u2026{m.group(0)[-20:]}", message)


def caret_block(text: str, span: Span) -> str:
    """The statement's line that holds ``span``, with carets under the span.

    A long line is shown as a window of about 100 characters around the span (``…`` marks
    what is cut), so an error never echoes a whole long statement.
    """
    lines = text.split("\n")
    index = min(max(span.line - 1, 0), len(lines) - 1) if lines else 0
    line = lines[index] if lines else ""
    column = min(max(span.column - 1, 0), len(line))
    width = max(1, min(span.end - span.start, len(line) - column))
    first = max(0, column - _BEFORE) if len(line) > _WINDOW else 0
    last = min(len(line), first + _WINDOW)
    lead = "\u2026" if first > 0 else ""
    shown = lead + line[first:last].replace("\t", " ") + ("\u2026" if last < len(line) else "")
    pad = len(lead) + column - first
    width = max(1, min(width, last - column))
    return f"  {shown}\n  {' ' * pad}{'^' * width}"


class QueryError(LSGError):
    """Root of the query language's errors.

    Attributes
    ----------
    text
        The statement the error is about (``""`` when unknown).
    span
        Where in ``text``; None when the error concerns the statement as a whole.
    """

    def __init__(
        self,
        message: str,
        *,
        text: str = "",
        span: Span | None = None,
        suggestions: Sequence[str] = (),
    ) -> None:
        super().__init__(message, suggestions=suggestions)
        self.text = text
        self.span = span
        #: Lines before the statement in its script (``lsg query`` from stdin): ``line``
        #: counts from the script's first line, the caret block from the statement's.
        self.line_offset = 0

    @property
    def kind(self) -> str:
        """The error's class name, as ``--json`` reports it."""
        return type(self).__name__

    @property
    def line(self) -> int | None:
        return self.span.line + self.line_offset if self.span is not None else None

    @property
    def column(self) -> int | None:
        return self.span.column if self.span is not None else None

    def __str__(self) -> str:
        where = f"line {self.line}, column {self.column}: " if self.span is not None else ""
        return where + clip_words(LSGError.__str__(self))

    def render(self) -> str:
        """The one-line message, then (when the error has a place) the line with a caret."""
        if self.span is None or not self.text:
            return str(self)
        return f"{self}\n{caret_block(self.text, self.span)}"


class QuerySyntaxError(QueryError, ValueError):
    """The statement does not parse.

    Attributes
    ----------
    expected
        Human names of what could have come at that place (``'in'``, ``a label``, ...).
    found
        What was there instead (``'@'``, ``end of input``).
    """

    def __init__(
        self,
        message: str,
        *,
        text: str,
        span: Span,
        expected: Sequence[str] = (),
        found: str = "",
        suggestions: Sequence[str] = (),
    ) -> None:
        super().__init__(message, text=text, span=span, suggestions=suggestions)
        self.expected: tuple[str, ...] = tuple(expected)
        self.found = found


class UnknownNameError(QueryError, KeyError):
    """A label the mission does not hold (where the statement looks for it)."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return QueryError.__str__(self)


class AmbiguousReferenceError(QueryError, ValueError):
    """A reference that fits several nodes; ``candidates`` are their ids."""

    def __init__(
        self,
        message: str,
        *,
        candidates: Sequence[str],
        text: str = "",
        span: Span | None = None,
    ) -> None:
        super().__init__(message, text=text, span=span)
        self.candidates: tuple[str, ...] = tuple(candidates)


class StatusMismatchError(QueryError, ValueError):
    """A display label whose status letter is not the target's status (``Target-D-car-0`` for
    an inspected car-0)."""


class InvalidQueryError(QueryError, ValueError):
    """A statement that parses but asks for something that makes no sense (a filter on a field
    the layer has not, ``inspect`` of a feature, a number where a name belongs, ...)."""


class WriteRefusedError(QueryError, ReadOnlyError):
    """``cypher`` with a writing clause in a console that was not started writable."""


class CypherRefusedError(WriteRefusedError):
    """``cypher`` that the pass-through never runs, writable or not: file access (``LOAD
    FROM``, ``COPY``, ``ATTACH`` ...), ``CALL``, schema changes, transactions. A
    :class:`WriteRefusedError`, so one ``except`` catches every refusal."""


class PlanningUnavailableError(QueryError, NotImplementedError):
    """``path to`` was asked for but no planner is attached to the session."""
