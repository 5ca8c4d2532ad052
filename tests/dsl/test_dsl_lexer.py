"""Lexing as the user sees it: keywords are whole, case-insensitive words; spans, lines and
columns of every name and every syntax error agree with the text they came from (computed
here independently of the parser)."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dsl import InvalidQueryError, Name, QuerySyntaxError, Ref, Visit, keywords, parse

WORDS = ["visit", "VISIT", "in", "of", "to", "go", "return", "base", "list", "targets",
         "levels", "poses", "features", "where", "class", "status", "and", "or", "not",
         "distance", "robot", "as", "limit", "nearest", "show", "count", "path", "cypher",
         "car-1", "Level-0", "front-bumper-1", "Target-D-car-0", "x_y", "é-1", '"q l"', "'a'",
         "=", "==", "!=", "<>", "<", "<=", ">", ">=", "(", ")", ",", "/", "0.8", "-2", "1e3",
         ".5", "@", "#", '"', "\n", "\t", "  ", "visitcar-1", "basement", "in-1"]
LABELS = ["car-1", "Level-0", "front-bumper-1", "x_y", "é-1", "basement", "in-1", "of_2",
          "Target-D-car-0"]
IGNORED = " \t\r\n\f"  # the whitespace the grammar skips (not \v, \x1f, ...)
SPACE = st.sampled_from([" ", "  ", "\t", "\n", " \n  ", "\r\n", "\f "])
SETTINGS = settings(max_examples=800, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


def line_column(text: str, offset: int) -> tuple[int, int]:
    before = text[:offset]
    return before.count("\n") + 1, offset - (before.rfind("\n") + 1) + 1


def test_keywords_are_whole_words() -> None:
    try:
        parse("visitcar-1")
    except QuerySyntaxError as exc:
        assert exc.found == "'visitcar-1'" and "'visit'" in exc.expected
        assert exc.suggestions[0] == "visit"  # the missing space
    else:  # pragma: no cover
        raise AssertionError("visitcar-1 parsed")
    # a word that starts with a keyword is a label where a label fits
    assert parse("visit basement") == Visit(Ref(Name("basement")))
    assert parse("visit base-1 in in-1 of of_2") == Visit(
        Ref(Name("base-1"), Name("in-1"), Name("of_2")))
    assert parse("VISIT car-1 AS OF 3") == Visit(Ref(Name("car-1")), 3.0)


def test_every_keyword_is_a_lowercase_word() -> None:
    kws = keywords()
    assert len(kws) == 36 and all(k.isalpha() and k.islower() for k in kws)


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(LABELS), SPACE), min_size=1, max_size=3), SPACE)
def test_names_carry_the_place_they_were_written(parts: list[tuple[str, str]],
                                                 lead: str) -> None:
    glue = ["", "in", "of"]
    text = lead + "visit"
    for k, (label, space) in enumerate(parts):
        if k:
            text += space + glue[k]
        text += space + label
    stmt = parse(text)
    assert isinstance(stmt, Visit)
    names = [stmt.ref.subject, stmt.ref.level, stmt.ref.target][: len(parts)]
    for (label, _), name in zip(parts, names, strict=True):
        assert isinstance(name, Name) and name.text == label
        span = name.span
        assert text[span.start : span.end] == label
        assert (span.line, span.column) == line_column(text, span.start)
    assert text[stmt.span.start : stmt.span.end] == text.strip(" \t\n\r\f")


@SETTINGS
@given(st.lists(st.one_of(st.sampled_from(WORDS), st.text(max_size=4)), max_size=12)
       .map(" ".join))
def test_syntax_errors_point_into_the_text(text: str) -> None:
    try:
        parse(text)
    except QuerySyntaxError as exc:
        span = exc.span
        assert span is not None and 0 <= span.start <= len(text)
        assert (span.line, span.column) == line_column(text, span.start)
        if exc.found not in ("end of input",):
            assert text[span.start] not in IGNORED
        else:
            assert text[span.start:].strip(IGNORED) == ""
        assert exc.expected and not any("__" in e or e.isupper() for e in exc.expected)
    except InvalidQueryError:
        pass


def test_cypher_text_is_kept_verbatim_over_lines() -> None:
    stmt = parse("cypher MATCH (n)\nRETURN n // visit")
    assert getattr(stmt, "text", None) == "MATCH (n)\nRETURN n // visit"
