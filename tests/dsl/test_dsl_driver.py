"""The parser's own LALR loop gives exactly what lark's loop gives, on valid and broken input."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from dsl._parser import _drive, _lark, _Unexpected

WORDS = ["visit", "go", "to", "inspect", "return", "base", "in", "of", "list", "targets",
         "levels", "poses", "features", "where", "class", "status", "confidence", "area",
         "distance", "and", "or", "not", "count", "show", "path", "nearest", "robot", "as",
         "limit", "=", "<", ">=", "!=", "(", ")", ",", "/", "0.8", "3", "car-1", "Level-0",
         "front-bumper-1", "Target-D-car-0", '"my label"', "cypher", "MATCH (n) RETURN n"]
GOLDEN = [
    "Visit front-bumper-1 in Level-0 of car-1", "return to base", "visit Target-D-car-0",
    "go to car-0", "inspect car-1", "visit car-1/Level-0/front-bumper-1",
    "list targets where class = car and confidence > 0.8 limit 5 as of 100",
    "list features of car-1 where distance to robot < 3", "count poses of car-0",
    "show car-1", "path to tailgate-1 of car-1", "nearest door to robot",
    "list targets where not (status = pruned or area >= 100)",
    "list features of car-1 where class in (door, hood)", "cypher MATCH (n) RETURN n",
]


def outcome(text: str, fast: bool) -> object:
    try:
        return _drive(text) if fast else _lark().parse(text)
    except _Unexpected:
        return "syntax error"
    except Exception as exc:  # lark's errors and the project's, compared by kind
        name = type(exc).__name__
        return "syntax error" if name.startswith("Unexpected") else name


def test_golden_statements_agree() -> None:
    for text in GOLDEN:
        result = outcome(text, fast=True)
        assert result != "syntax error", text
        assert result == outcome(text, fast=False), text


@settings(max_examples=1500, deadline=None)
@given(st.lists(st.sampled_from(WORDS), min_size=0, max_size=12))
def test_random_token_sequences_agree(words: list[str]) -> None:
    text = " ".join(words)
    assert outcome(text, fast=True) == outcome(text, fast=False)
