"""Errors: syntax errors with a caret and the expected tokens in words; unknown names with
did-you-mean; ambiguity with the candidates; every error in the project's tree."""

from __future__ import annotations

import pytest

import lsg_db
from dsl import (
    AmbiguousReferenceError,
    InvalidQueryError,
    QueryError,
    QuerySyntaxError,
    Session,
    StatusMismatchError,
    UnknownNameError,
    parse,
)

# (statement, column of the caret, found, some of the expected tokens)
MALFORMED = [
    ("", 1, "end of input", {"'visit'", "'list'", "'return'", "'cypher'"}),
    ("visit", 6, "end of input", {"a label", "a quoted label", "'base'"}),
    ("vist car-1", 1, "'vist'", {"'visit'", "'go'", "'show'"}),
    ("visit car-1 @", 13, "'@'", {"'in'", "'of'", "'/'", "'as'", "end of input"}),
    ("visit car-1 in", 15, "end of input", {"a label"}),
    ("visit car-1 of car-0 in Level-0", 22, "'in'", {"'as'", "end of input"}),
    ("return base", 8, "'base'", {"'to'"}),
    ("go car-1", 4, "'car-1'", {"'to'"}),
    ("list cars", 6, "'cars'", {"'targets'", "'levels'", "'poses'", "'features'"}),
    ("list targets where class car", 26, "'car'", {"'='", "'!='", "'in'"}),
    ("list targets where confidence > ", 32, "end of input", {"a number", "a label"}),
    ("list targets where (class = car", 32, "end of input", {"')'"}),
    ("list targets where class = car and", 35, "end of input", {"'class'", "'not'", "'('"}),
    ("list targets of car-1", 14, "'of'", {"'where'", "'limit'", "'as'", "end of input"}),
    ("visit car-1 as of yesterday", 19, "'yesterday'", {"a number"}),
    ("visit car-1/", 13, "end of input", {"a label"}),
    ('visit "unterminated', 7, "an unterminated quoted label", {"a label"}),
    ("nearest", 8, "end of input", {"a label"}),
    ("cypher", 7, "end of input", {"Cypher text"}),
    ("visit car-1\nof", 3, "end of input", {"a label"}),
]


@pytest.mark.parametrize(("text", "column", "found", "expected"), MALFORMED,
                         ids=[m[0] or "<empty>" for m in MALFORMED])
def test_syntax_errors_point_at_the_problem(text: str, column: int, found: str,
                                            expected: set[str]) -> None:
    with pytest.raises(QuerySyntaxError) as info:
        parse(text)
    err = info.value
    assert err.column == column, err.render()
    assert err.found == found
    assert expected <= set(err.expected), err.expected
    assert not any("__" in e or e.isupper() for e in err.expected)  # human names only
    assert isinstance(err, ValueError) and isinstance(err, lsg_db.LSGError)


def test_caret_block_sits_under_the_offending_token() -> None:
    with pytest.raises(QuerySyntaxError) as info:
        parse("visit car-1 @ now")
    lines = info.value.render().splitlines()
    assert lines[0] == ("line 1, column 13: syntax error: unexpected '@'; expected 'as', 'in', "
                        "'of', '/' or end of input")
    assert lines[1] == "  visit car-1 @ now"
    assert lines[2] == "  " + " " * 12 + "^"


def test_caret_on_the_second_line() -> None:
    with pytest.raises(QuerySyntaxError) as info:
        parse("list targets\n where class ~ car")
    err = info.value
    assert (err.line, err.column) == (2, 14)
    assert err.render().splitlines()[1:] == ["   where class ~ car", "  " + " " * 13 + "^"]


def test_misspelt_keyword_gets_a_suggestion() -> None:
    with pytest.raises(QuerySyntaxError) as info:
        parse("vist car-1")
    assert info.value.suggestions[0] == "visit"
    assert "did you mean 'visit'" in str(info.value)


@pytest.mark.parametrize(("text", "label", "suggestion"), [
    ("visit front-bumpr-1 in Level-0 of car-1", "front-bumpr-1", "front-bumper-1"),
    ("visit car-7", "car-7", "car-1"),
    ("go to car-7", "car-7", "car-0"),
    ("visit front-bumper-1 in Levl-0 of car-1", "Levl-0", "Level-0"),
    ("visit front-bumper-1 of car-2", "car-2", "car-1"),
    ("visit car-1/Level-0/tailgat-1", "tailgat-1", "tailgate-1"),
    ("visit Target-I-car-3", "Target-I-car-3", "Target-I-car-1"),
    ("visit hod-1 of car-0", "hod-1", "hood-1"),
])
def test_unknown_names_suggest_the_missions_labels(session: Session, text: str, label: str,
                                                   suggestion: str) -> None:
    with pytest.raises(UnknownNameError) as info:
        session.run(text)
    err = info.value
    assert suggestion in err.suggestions, err.suggestions
    assert isinstance(err, KeyError) and f"{label!r}" in str(err)
    assert err.span is not None and text[err.span.start : err.span.end] == label
    assert "^" * len(label) in err.render()


def test_unknown_class_and_status_suggest(session: Session) -> None:
    with pytest.raises(UnknownNameError) as info:
        session.run("list targets where class = cra")
    assert info.value.suggestions == ("car",)
    with pytest.raises(UnknownNameError) as status:
        session.run("list targets where status = inspectd")
    assert status.value.suggestions == ("inspected",)
    with pytest.raises(UnknownNameError) as nearest:
        session.run("nearest tailgat")
    assert "tailgate" in nearest.value.suggestions


@pytest.mark.parametrize(("text", "candidates"), [
    ("visit front-bumper-1", {"car-0/Level-0/pose-10/front-bumper-1",
                              "car-1/Level-0/pose-10/front-bumper-1"}),
    ("visit Level-0", {"car-0/Level-0", "car-1/Level-0"}),
    ("visit pose-3 in Level-0", {"car-0/Level-0/pose-3", "car-1/Level-0/pose-3"}),
])
def test_ambiguous_references_list_the_candidates(session: Session, text: str,
                                                  candidates: set[str]) -> None:
    with pytest.raises(AmbiguousReferenceError) as info:
        session.run(text)
    assert set(info.value.candidates) == candidates
    assert all(c in str(info.value) for c in candidates)
    assert "of <target>" in str(info.value)


def test_display_label_must_match_the_status(session: Session) -> None:
    with pytest.raises(StatusMismatchError) as info:
        session.run("visit Target-D-car-0")  # car-0 is inspected at the end of the mission
    assert info.value.suggestions == ("Target-I-car-0",)
    assert "inspected" in str(info.value)
    with pytest.raises(StatusMismatchError):
        session.run("visit Target-I-car-0 as of 100")  # still detected then
    with pytest.raises(StatusMismatchError, match="no status letter"):
        session.run("visit Target-Q-car-0")


@pytest.mark.parametrize(("text", "message"), [
    ("inspect front-bumper-1 of car-1", "inspect takes a target"),
    ("inspect base", "inspect takes a target"),
    ("visit base of car-1", "'base' stands alone"),
    ("visit car-1/Level-0 of car-1", "a path names its target"),
    ("visit front-bumper-1 of Level-0", "no target 'Level-0'"),
    ("list poses where class = car", "poses have no class"),
    ("list targets where confidence = high", "confidence is a number"),
    ("list targets where class > car", "not ordered"),
    ("list features of base", "'base' has none"),
    ("list levels of front-bumper-1 of car-1", "listed of a node above them"),
    ("visit truck-0", "was pruned"),
    ("visit car-0 as of 1", "at t=1"),
    ("visit front-bumper-1 of car-0 as of 100", "no levels"),
    ("visit car-1/Level-0/pose-1/pose-2/x", "too deep"),
    ("path to car-1", "planning is not available yet"),
    ("cypher CREATE (:Target {id: 'x'})", "read-only"),
    ("cypher MATCH (n:Target) SET n.label = 'x'", "SET writes"),
])
def test_meaningless_statements_are_reported(session: Session, text: str, message: str) -> None:
    with pytest.raises(QueryError, match=message):
        session.run(text)


def test_engine_errors_of_cypher_stay_in_the_tree(session: Session) -> None:
    with pytest.raises(lsg_db.CypherSyntaxError):
        session.run("cypher MATCH (n RETURN n")
    with pytest.raises(InvalidQueryError, match="starts with MATCH") as info:
        session.run("cypher MATC (n) RETURN n")  # the guard knows every statement start
    assert "MATCH" in info.value.suggestions
    with pytest.raises(lsg_db.CypherError):
        session.run("cypher MATCH (n:Nope) RETURN n")


def test_writes_are_detected_outside_literals() -> None:
    from dsl import is_write

    assert is_write("MATCH (n) RETURN 'CREATE' AS x, `SET` AS y // DELETE") is None
    assert is_write("match (n) detach delete n") == "DETACH"
    assert is_write("MERGE (:Target {id: 'a'})") == "MERGE"
    assert is_write("COPY Target TO 'x.csv'") is None  # file access: refused, not a write
    assert is_write("MATCH (n) RETURN n.id AS set ORDER BY n.id") is None


def test_error_json_carries_kind_and_position(session: Session) -> None:
    from dsl import error_to_json

    with pytest.raises(QueryError) as info:
        session.run("visit front-bumpr-1 in Level-0 of car-1")
    body = error_to_json(info.value)["error"]
    assert body["kind"] == "UnknownNameError" and (body["line"], body["column"]) == (1, 7)
    assert "front-bumper-1" in body["suggestions"]
    assert not body["message"].startswith("line")


def test_invalid_query_error_is_a_value_error() -> None:
    assert issubclass(InvalidQueryError, ValueError)
    assert issubclass(UnknownNameError, KeyError)
    assert all(issubclass(e, lsg_db.LSGError) for e in (
        QuerySyntaxError, UnknownNameError, AmbiguousReferenceError, StatusMismatchError))
