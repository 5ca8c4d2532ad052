"""The parser's own lexer behaves as lark's contextual lexer on the same grammar: every input
of whitespace-separated words parses to the same AST (spans included) or fails at the same
place. One difference is deliberate: lark's contextual lexer matches a keyword as a prefix of a
longer word where no label is accepted (``visitcar-1`` lexes as ``visit car-1``); ours wants a
keyword to be a whole word."""

from __future__ import annotations

import re

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from lark import Lark
from lark.exceptions import UnexpectedInput

from dsl import QueryError, keywords
from dsl._parser import _lark, _lark_reference, _syntax_error

WORDS = ["visit", "VISIT", "in", "of", "to", "go", "return", "base", "list", "targets",
         "levels", "poses", "features", "where", "class", "status", "and", "or", "not",
         "distance", "robot", "as", "limit", "nearest", "show", "count", "path", "cypher",
         "car-1", "Level-0", "front-bumper-1", "Target-D-car-0", "x_y", "é-1", '"q l"', "'a'",
         "=", "==", "!=", "<>", "<", "<=", ">", ">=", "(", ")", ",", "/", "0.8", "-2", "1e3",
         ".5", "@", "#", '"', "\n", "\t", "  "]


_WORD = re.compile(r"[^\W\d][\w\-]*")


def prefix_quirk(text: str) -> bool:
    """Whether a word starts with a keyword without being it (where lark's lexer differs)."""
    kws = keywords()
    return any(w.lower() != k and w.lower().startswith(k)
               for w in _WORD.findall(text) for k in kws)


def outcome(parser: Lark, text: str) -> str:
    try:
        return repr(parser.parse(text))
    except UnexpectedInput as exc:
        err = _syntax_error(text, exc)
        # where it fails is the same; how the garbage is shown may differ (lark's root lexer
        # takes an unexpected operator as itself or as the rest of the input)
        return f"syntax error at {err.line}:{err.column}"
    except QueryError as exc:
        return f"{type(exc).__name__} {exc.message}"


@settings(max_examples=2500, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(st.lists(st.one_of(st.sampled_from(WORDS), st.text(max_size=4)), max_size=12)
       .map(" ".join))
def test_fast_lexer_matches_larks_contextual_lexer(text: str) -> None:
    assume(not prefix_quirk(text))
    assert outcome(_lark(), text) == outcome(_lark_reference(), text)


def test_spans_and_lines_agree_on_a_multiline_statement() -> None:
    text = "list features\n  of car-1/Level-0\n\twhere confidence >= 0.9 and\n class = 'hood'"
    assert outcome(_lark(), text) == outcome(_lark_reference(), text)
    assert outcome(_lark(), "cypher MATCH (n)\nRETURN n") == outcome(
        _lark_reference(), "cypher MATCH (n)\nRETURN n")


def test_keywords_are_whole_words() -> None:
    from dsl import QuerySyntaxError, parse

    assert "Visit" in outcome(_lark_reference(), "visitcar-1")  # lark's quirk
    try:
        parse("visitcar-1")
    except QuerySyntaxError as exc:
        assert exc.found == "'visitcar-1'" and "'visit'" in exc.expected
    else:  # pragma: no cover
        raise AssertionError("visitcar-1 parsed")
