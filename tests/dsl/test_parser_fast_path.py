"""The parser's fast path (one regular expression for plain navigation statements) against
lark's LALR parser, the reference: every statement the fast path reads must be the very AST
lark builds for it, spans and all; everything else must be left to lark (``_fast`` gives None).

Statements are generated from words that sit on every edge of the grammar's lexing: keywords
in any case and in places where the grammar takes them as labels, ``base`` in each slot,
Unicode case variants that Python's regular expressions fold onto ASCII letters, labels that
begin with a digit, paths, quotes, numbers out of range, and every kind of whitespace.
"""

from __future__ import annotations

import dataclasses
import random
from typing import Any

import pytest

from dsl import GoTo, Inspect, Name, QueryError, Ref, Span, Visit, parse
from dsl._parser import _fast, _lark

VERBS = ["visit", "Visit", "VISIT", "inspect", "INSPECT", "go to", "Go  To", "go\tto", "goto",
         "go", "to", "show", "path to", "return to", "viſit", "visıt", "vİsit", "visit-",
         "visitx"]
WORDS = ["front-bumper-3", "Level-1", "car-512", "car-0", "x", "_y", "a-", "Élan", "naïve",
         "ǅ", "in", "IN", "In", "of", "OF", "as", "AS", "base", "BASE", "Base", "baſe",
         "basement", "base-1", "visit", "to", "go", "robot", "targets", "K", "1abc", "3",
         "-a", "٣x", "x٣", "a/b", "car-1/Level-0", '"quoted"', "'q'", "a.b", "a@b", "ınx",
         "of-1", "as-of", "inx", "İn"]
NUMBERS = ["5", "+1.5", ".5", "5.", "-3", "1e5", "1E-2", "1e999", "-1e999", "0", "1.5.3",
           "5x", "e5", "1e", "+", "nan"]
SEPARATORS = [" ", " ", " ", "  ", "\t", "\r", "\f", "\n", "\v", "\xa0", "", " \n "]


def deep(value: Any) -> Any:
    """A value with every field, spans included (the AST's equality ignores spans)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__name__,
                tuple((f.name, deep(getattr(value, f.name))) for f in dataclasses.fields(value)))
    if isinstance(value, tuple):
        return tuple(deep(v) for v in value)
    if isinstance(value, float):
        return ("float", repr(value))
    return value


def lark_reading(text: str) -> Any:
    """What lark makes of ``text``: the AST with its spans, or the error's type and message."""
    try:
        return deep(_lark().parse(text))
    except Exception as exc:  # lark's own errors (parse() turns them into QueryErrors)
        return ("error", type(exc).__name__)


def statement(rng: random.Random) -> str:
    def sep() -> str:
        return rng.choice(SEPARATORS) if rng.random() < 0.25 else " "

    parts = [rng.choice(["", " ", "\t "]) if rng.random() < 0.2 else "", rng.choice(VERBS),
             sep(), rng.choice(WORDS)]
    for keyword in ("in", "of"):
        if rng.random() < 0.6:
            parts += [sep(), rng.choice([keyword, keyword.upper(), rng.choice(WORDS)]), sep(),
                      rng.choice(WORDS)]
    if rng.random() < 0.35:
        parts += [sep(), rng.choice(["as", "AS", "As"]), sep(), rng.choice(["of", "Of", "in"]),
                  sep(), rng.choice(NUMBERS)]
    if rng.random() < 0.1:
        parts.append(rng.choice([" ", "\t", " x", " in", " of", "/", " as of 5"]))
    return "".join(parts)


def test_fast_path_builds_what_lark_builds() -> None:
    rng = random.Random(15)
    fast = left = 0
    for _ in range(12_000):
        text = statement(rng)
        got = _fast(text)
        if got is None:
            left += 1
            continue
        fast += 1
        assert deep(got) == lark_reading(text), text
    # both ways are well exercised
    assert fast > 1_000 and left > 5_000, (fast, left)


@pytest.mark.parametrize("text", [
    "visit front-bumper-3 in Level-1 of car-512",
    "  Visit x   in\tLevel-0  of  car-1  as of 12.5 \t",
    "go to car-0 as of +1e3", "GO\fTO car-0", "inspect car-1 AS OF .5",
    "visit in", "visit of of x", "visit as as of 5", "visit x in base", "visit x of base",
    "visit x in of of y", "visit visit", "visit basement", "visit Élan in ǅ of naïve",
])
def test_fast_path_reads_these(text: str) -> None:
    got = _fast(text)
    assert got is not None
    assert deep(got) == lark_reading(text)
    assert isinstance(got, (Visit, GoTo, Inspect))


@pytest.mark.parametrize("text", [
    "visit base", "visit BASE as of 3", "visit baſe", "visit car-1/Level-0", 'visit "q"',
    "visit x\nin y", "visit x as of 1e999", "visit x of y in z", "visit x in y z",
    "visitx y", "goto x", "visit 1abc", "visit x\v", "show x", "return to base",
    "visit x in inx y", "visit x as of 5x", "visit x as in 5",
])
def test_fast_path_leaves_these_to_lark(text: str) -> None:
    assert _fast(text) is None
    # and parse() answers as lark does
    want = lark_reading(text)
    try:
        got = deep(parse(text))
    except QueryError:
        assert want[0] == "error", text
    else:
        assert got == want, text


def test_fast_path_spans_by_hand() -> None:
    """An independent reading of one statement's spans, counted by hand."""
    text = "  go to pose-3 in Level-0 as of 7"
    assert deep(_fast(text)) == deep(GoTo(
        Ref(Name("pose-3", False, Span(8, 14, 1, 9)), Name("Level-0", False, Span(18, 25, 1, 19)),
            None, Span(8, 25, 1, 9)),
        7.0, Span(2, 33, 1, 3)))
