"""Cypher's tokens as the engine's lexer splits them: the one tokenizer behind every guard.

Strings with backslash escapes, ```quoted``` names with doubled back-quotes, ``//`` and
``/* */`` comments, Unicode white space; words are ASCII only. The store's read-only check
(:func:`lsg_db.writing_statement`) and the query language's ``cypher`` guard both read
statements through it, so they cannot disagree on where a string or a comment ends.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ._errors import LSGError

__all__ = ["CypherLexError", "CypherToken", "tokenize_cypher"]


@dataclass(frozen=True, slots=True)
class CypherToken:
    """One token: ``kind`` is ``word``, ``name`` (back-quoted), ``string``, ``number``,
    ``punct`` or ``other`` (a character the guard does not classify)."""

    kind: str
    text: str
    start: int
    end: int


_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NUMBER = re.compile(r"[0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?|\.[0-9]+(?:[eE][+-]?[0-9]+)?")


class CypherLexError(LSGError, ValueError):
    """An unterminated string, quoted name or comment (``start`` is where it began)."""

    def __init__(self, message: str, start: int) -> None:
        super().__init__(message)
        self.start = start


def _ends_comment(ch: str) -> bool:
    # A line comment ends at a new line; any other vertical white space ends it here too, so
    # the guard never takes for comment what the engine reads as text.
    return ch.isspace() and ch not in " \t"


def tokenize_cypher(text: str) -> list[CypherToken]:
    """Tokens of a Cypher statement; white space and comments are dropped.

    Words are ASCII letters, digits and ``_`` only: any other character is a token of its
    own, so a word never swallows a character the engine would read as a separator.

    Raises
    ------
    CypherLexError
        A string, back-quoted name or ``/*`` comment is not closed.
    """
    out: list[CypherToken] = []
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch.isspace():
            i += 1
        elif text.startswith("//", i):
            i += 2
            while i < n and not _ends_comment(text[i]):
                i += 1
        elif text.startswith("/*", i):
            end = text.find("*/", i + 2)
            if end < 0:
                raise CypherLexError("a /* comment is not closed", i)
            i = end + 2
        elif ch in "'\"":
            j = i + 1
            while j < n and text[j] != ch:
                j += 2 if text[j] == "\\" else 1
            if j >= n:
                raise CypherLexError("a string is not closed", i)
            out.append(CypherToken("string", text[i : j + 1], i, j + 1))
            i = j + 1
        elif ch == "`":
            j = i + 1
            while True:
                j = text.find("`", j)
                if j < 0:
                    raise CypherLexError("a `quoted name` is not closed", i)
                if text.startswith("``", j):
                    j += 2
                    continue
                break
            out.append(CypherToken("name", text[i : j + 1], i, j + 1))
            i = j + 1
        elif (m := _WORD.match(text, i)) is not None:
            out.append(CypherToken("word", m.group(0), i, m.end()))
            i = m.end()
        elif (m := _NUMBER.match(text, i)) is not None:
            out.append(CypherToken("number", m.group(0), i, m.end()))
            i = m.end()
        elif ch.isascii():
            out.append(CypherToken("punct", ch, i, i + 1))
            i += 1
        else:
            out.append(CypherToken("other", ch, i, i + 1))
            i += 1
    return out
