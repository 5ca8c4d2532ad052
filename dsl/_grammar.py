"""The grammar of the query language (``grammars/lsg.lark``, package data) and what is known
of its terminals: which are keywords, and the words that name each in error messages.

Keywords are the grammar's ``/word(?![\\w\\-])/i`` terminals; nothing here lists them again.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable, Iterator
from importlib import resources

from lark import Lark

__all__ = [
    "describe_expected",
    "grammar_text",
    "interactive_parser",
    "iter_keywords",
    "keyword_terminals",
    "keywords",
    "terminal_description",
]

_GRAMMAR = ("grammars", "lsg.lark")
_KEYWORD = re.compile(r"^([a-z]+)\(\?!")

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


def grammar_text() -> str:
    """The grammar's source (``dsl/grammars/lsg.lark``)."""
    return resources.files(__package__).joinpath(*_GRAMMAR).read_text(encoding="utf-8")


@functools.cache
def interactive_parser() -> Lark:
    """The grammar's LALR parser without an AST builder: for lark's interactive parser
    (completion, highlighting), which needs the bare parse state."""
    return Lark(grammar_text(), parser="lalr", lexer="contextual", maybe_placeholders=False,
                cache=True)


@functools.cache
def keyword_terminals() -> dict[str, str]:
    """Terminal name -> keyword text, for the grammar's keyword terminals (``/visit(?!...)/i``:
    a word, then the look-ahead that makes it a whole word)."""
    out = {}
    for term in interactive_parser().terminals:
        m = _KEYWORD.match(term.pattern.value)
        if m is not None:
            out[term.name] = m.group(1)
    return out


def keywords() -> tuple[str, ...]:
    """Every keyword of the language, lower case, sorted."""
    return tuple(sorted(set(keyword_terminals().values())))


def terminal_description(name: str) -> str:
    """A terminal's human name: ``'visit'``, ``'<='``, ``a label``, ``end of input``."""
    if name in _PUNCTUATION:
        return _PUNCTUATION[name]
    if name in _CLASSES:
        return _CLASSES[name]
    kw = keyword_terminals().get(name)
    if kw is not None:
        return f"'{kw}'"
    return name.lower()


def _rank(name: str) -> tuple[int, str]:
    kws = keyword_terminals()
    if name in kws:
        return (0, kws[name])
    if name in _PUNCTUATION:
        return (1, _PUNCTUATION[name])
    return (2 if name != "$END" else 3, name)


def describe_expected(names: Iterable[str]) -> list[str]:
    """Human names of terminals: keywords first (alphabetically), then punctuation, then
    classes of tokens, end of input last."""
    return [terminal_description(n) for n in sorted(set(names), key=_rank)]


def iter_keywords(names: Iterable[str]) -> Iterator[str]:
    """The keyword texts among terminal names."""
    kws = keyword_terminals()
    for n in sorted(names):
        if n in kws:
            yield kws[n]
