"""Completion (keywords from the LALR parser's accepted tokens, labels from the mission) and
highlighting."""

from __future__ import annotations

from dsl import Session, complete, expected_at, highlight


def texts(session: Session, text: str) -> list[str]:
    return [c.text for c in complete(text, session.labels, session.classes)]


def test_keywords_come_from_the_parser(session: Session) -> None:
    assert texts(session, "") == ["count", "cypher", "go", "inspect", "list", "nearest", "path",
                                  "return", "show", "visit"]
    assert texts(session, "vi") == ["visit"]
    assert texts(session, "visit front-bumper-1 ") == ["as", "in", "of"]
    assert texts(session, "return ") == ["to"]
    assert expected_at("return to ") == {"BASE"}
    assert expected_at("visit @") is None


def test_labels_in_context(session: Session) -> None:
    fro = texts(session, "visit fro")
    assert "front-bumper-0" in fro and "front-right-door-1" in fro
    assert all(t.startswith("fro") for t in fro)
    assert texts(session, "visit front-bumper-1 in ") == ["Level-0"]
    of = texts(session, "visit front-bumper-1 in Level-0 of ")
    assert {"car-0", "car-1", "Target-I-car-0"} <= set(of) and "truck-0" not in of
    assert texts(session, "visit car-1/") == ["Level-0"]
    assert "pose-10" in texts(session, "visit car-1/Level-0/pose-1")
    assert texts(session, "list targets where status = ins") == ["inspected"]
    assert texts(session, "nearest tail") == ["tailgate"]
    classes = texts(session, "list targets where class = ")
    assert {"car", "truck", "tailgate"} <= set(classes) and "Level-0" not in classes


def test_no_completion_inside_cypher_or_after_an_error(session: Session) -> None:
    assert texts(session, "cypher MAT") == []
    assert texts(session, "visit car-1 @ ") == []


def test_completion_start_replaces_the_prefix(session: Session) -> None:
    (c,) = complete("list targets wh", session.labels, session.classes)
    assert (c.text, c.start, c.kind) == ("where", -2, "keyword")


def test_highlight_covers_the_text_and_marks_the_error() -> None:
    text = "visit front-bumper-1 in Level-0 of car-1"
    parts = highlight(text)
    assert "".join(p for _, p in parts) == text
    assert [k for k, _ in parts if k != "space"] == ["keyword", "name", "keyword", "name",
                                                     "keyword", "name"]
    bad = highlight("list targets where confidence > 0.8 @ x")
    assert bad[-1] == ("error", "@ x") and ("number", "0.8") in bad
    assert highlight("cypher MATCH (n) RETURN n")[-1] == ("cypher", "MATCH (n) RETURN n")
    assert highlight("") == []
