"""Each statement form parses to the expected AST (spans aside), keywords in any case."""

from __future__ import annotations

import pytest

from dsl import (
    And,
    Base,
    Comparator,
    Comparison,
    CountNodes,
    Cypher,
    Distance,
    Field,
    GoTo,
    Inspect,
    InvalidQueryError,
    ListNodes,
    Membership,
    Name,
    Nearest,
    Not,
    Or,
    Path,
    PathTo,
    Ref,
    ReturnToBase,
    Robot,
    Show,
    Span,
    Statement,
    Visit,
    keywords,
    parse,
)
from lsg_db import Layer

N = Name


def ref(subject: str, level: str | None = None, target: str | None = None) -> Ref:
    return Ref(N(subject), N(level) if level else None, N(target) if target else None)


GOLDEN: list[tuple[str, Statement]] = [
    ("Visit front-bumper-1 in Level-0 of car-1", Visit(ref("front-bumper-1", "Level-0", "car-1"))),
    ("visit front-bumper-1 of car-1", Visit(ref("front-bumper-1", target="car-1"))),
    ("visit front-bumper-1 in Level-0", Visit(ref("front-bumper-1", "Level-0"))),
    ("visit car-1", Visit(ref("car-1"))),
    ("visit Target-D-car-0", Visit(ref("Target-D-car-0"))),
    ("visit car-1/Level-0/front-bumper-1",
     Visit(Ref(Path((N("car-1"), N("Level-0"), N("front-bumper-1")))))),
    ("visit base", Visit(Ref(Base()))),
    ('visit "my odd label"', Visit(ref("my odd label"))),
    ("go to car-0", GoTo(ref("car-0"))),
    ("GO TO car-0 AS OF 100", GoTo(ref("car-0"), as_of=100.0)),
    ("inspect Target-D-car-0", Inspect(ref("Target-D-car-0"))),
    ("return to base", ReturnToBase()),
    ("Return To Base as of 12.5", ReturnToBase(as_of=12.5)),
    ("list targets", ListNodes(Layer.TARGET)),
    ("list target limit 3", ListNodes(Layer.TARGET, limit=3)),
    ("list targets where class = door and confidence > 0.8",
     ListNodes(Layer.TARGET, where=And((Comparison(Field.CLASS, Comparator.EQ, N("door")),
                                        Comparison(Field.CONFIDENCE, Comparator.GT, 0.8))))),
    ("list targets where status in (detected, inspected) or not area < 5 as of 100",
     ListNodes(Layer.TARGET, where=Or((
         Membership(Field.STATUS, (N("detected"), N("inspected"))),
         Not(Comparison(Field.AREA, Comparator.LT, 5.0)))), as_of=100.0)),
    ("list targets where (class != car or utility >= 0.5) and label == car-1",
     ListNodes(Layer.TARGET, where=And((
         Or((Comparison(Field.CLASS, Comparator.NE, N("car")),
             Comparison(Field.UTILITY, Comparator.GE, 0.5))),
         Comparison(Field.LABEL, Comparator.EQ, N("car-1")))))),
    ("list levels of car-1", ListNodes(Layer.LEVEL, scope=ref("car-1"))),
    ("list poses of Level-0 of car-1", ListNodes(Layer.POSE, scope=ref("Level-0", target="car-1"))),
    ("list features in car-1/Level-0 where distance to robot <= 2.5",
     ListNodes(Layer.FEATURE, scope=Ref(Path((N("car-1"), N("Level-0")))),
               where=Distance(Robot(), Comparator.LE, 2.5))),
    ("list features where distance < 3",
     ListNodes(Layer.FEATURE, where=Distance(None, Comparator.LT, 3.0))),
    ("list features where distance to front-bumper-1 of car-1 < 3",
     ListNodes(Layer.FEATURE,
               where=Distance(ref("front-bumper-1", target="car-1"), Comparator.LT, 3.0))),
    ("count targets where status = pruned", CountNodes(
        Layer.TARGET, where=Comparison(Field.STATUS, Comparator.EQ, N("pruned")))),
    ("count features of car-0 as of 300", CountNodes(Layer.FEATURE, scope=ref("car-0"),
                                                     as_of=300.0)),
    ("show car-1", Show(ref("car-1"))),
    ("show tailgate-1 in Level-0 of car-1 as of 200",
     Show(ref("tailgate-1", "Level-0", "car-1"), as_of=200.0)),
    ("path to front-bumper-1 in Level-0 of car-1",
     PathTo(ref("front-bumper-1", "Level-0", "car-1"))),
    ("path to base", PathTo(Ref(Base()))),
    ("nearest car", Nearest(N("car"))),
    ("nearest tailgate to robot", Nearest(N("tailgate"), Robot())),
    ("nearest door to car-1 where confidence > 0.7",
     Nearest(N("door"), ref("car-1"), Comparison(Field.CONFIDENCE, Comparator.GT, 0.7))),
    ("cypher MATCH (t:Target) RETURN t.label", Cypher("MATCH (t:Target) RETURN t.label")),
    ("CYPHER\n  MATCH (n)\n  RETURN count(*)  ", Cypher("MATCH (n)\n  RETURN count(*)")),
]


@pytest.mark.parametrize(("text", "expected"), GOLDEN, ids=[g[0] for g in GOLDEN])
def test_golden_ast(text: str, expected: Statement) -> None:
    assert parse(text) == expected


def test_every_statement_form_is_covered() -> None:
    kinds = {type(e) for _, e in GOLDEN}
    assert kinds == {Visit, GoTo, Inspect, ReturnToBase, ListNodes, CountNodes, Show, PathTo,
                     Nearest, Cypher}


@pytest.mark.parametrize("text", ["VISIT car-1", "visit car-1", "ViSiT car-1", "  visit   car-1  "])
def test_keywords_are_case_insensitive(text: str) -> None:
    assert parse(text) == Visit(ref("car-1"))


def test_labels_keep_their_case() -> None:
    assert parse("visit LEVEL-0 of CAR-1") == Visit(ref("LEVEL-0", target="CAR-1"))


def test_keywords_are_labels_where_no_keyword_fits() -> None:
    # contextual lexing: after 'visit' a word is a label unless it is 'base'
    assert parse("visit in of to") == Visit(ref("in", target="to"))
    assert parse("show where") == Show(ref("where"))
    assert parse('visit "base"') == Visit(ref("base"))  # quoted: the label, not the agent
    assert parse("list targets where class = list") == ListNodes(
        Layer.TARGET, where=Comparison(Field.CLASS, Comparator.EQ, N("list")))


def test_quoted_labels_unescape() -> None:
    stmt = parse(r"""show 'it\'s' """)
    assert stmt == Show(ref("it's"))
    assert isinstance(stmt, Show) and isinstance(stmt.ref.subject, Name)
    assert stmt.ref.subject.quoted


def test_spans_locate_every_reference() -> None:
    text = "visit front-bumper-1 in Level-0\n  of car-1"
    stmt = parse(text)
    assert isinstance(stmt, Visit)
    subject, level, target = stmt.ref.subject, stmt.ref.level, stmt.ref.target
    assert isinstance(subject, Name) and isinstance(level, Name) and isinstance(target, Name)
    assert subject.span == Span(6, 20, 1, 7)
    assert text[level.span.start : level.span.end] == "Level-0"
    assert (target.span.line, target.span.column) == (2, 6)
    assert text[stmt.span.start : stmt.span.end] == text
    where = parse("list targets where confidence > 0.8")
    assert isinstance(where, ListNodes) and where.where is not None
    assert isinstance(where.where, Comparison)
    assert (where.where.span.start, where.where.span.end) == (19, 35)


@pytest.mark.parametrize(("text", "message"), [
    ("as of", None),
    ("list targets limit 1.5", "whole number"),
    ("list targets limit -1", "whole number"),
    ("visit car-1 as of 1e999", "out of range"),
    ('visit ""', "empty quoted label"),
    ("list targets where " + "not " * 80 + "area > 1", "nested"),
    ("list targets where " + "(" * 70 + "area > 1" + ")" * 70, "nested"),
])
def test_malformed_but_parsable_statements(text: str, message: str | None) -> None:
    from lsg_db import LSGError

    with pytest.raises(LSGError) as info:
        parse(text)
    if message is not None:
        assert isinstance(info.value, InvalidQueryError) and message in str(info.value)


def test_limit_of_length() -> None:
    with pytest.raises(InvalidQueryError, match="characters long"):
        parse("visit " + "a" * 200_000)


def test_keywords_list() -> None:
    kws = keywords()
    assert {"visit", "return", "base", "where", "nearest", "cypher"} <= set(kws)
    assert list(kws) == sorted(kws)
