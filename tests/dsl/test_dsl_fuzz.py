"""Fuzzing: generated and mutated statements raise nothing but the project's errors.

Three property tests, each example checking a batch of inputs (a statement and its mutations),
together well over 10,000 inputs: parsed, and when they parse, resolved and executed against the
two-car mission (``cypher`` pass-through is only parsed: its text goes to the engine verbatim).
"""

from __future__ import annotations

import contextlib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dsl import Cypher, Session, complete, highlight, parse
from lsg_db import LSGError

KEYWORDS = ["visit", "go", "to", "inspect", "return", "base", "robot", "in", "of", "list",
            "count", "show", "path", "nearest", "targets", "target", "levels", "poses",
            "features", "feature", "where", "and", "or", "not", "limit", "as", "class",
            "status", "confidence", "area", "label", "utility", "distance", "cypher"]
LABELS = ["car-0", "car-1", "truck-0", "spot", "Level-0", "Level-1", "pose-3", "pose-10",
          "front-bumper-1", "front-bumpr-1", "tailgate-1", "front-right-door-1", "hood-0",
          "Target-D-car-0", "Target-I-car-1", "Target-X-car-1", "car-1/Level-0",
          "car-1/Level-0/front-bumper-1", "car-1/Level-0/pose-10/front-bumper-1", "car",
          "tailgate", "detected", "inspected", "pruned", '"quoted label"', "'it\\'s'", "x/"]
SYMBOLS = ["=", "==", "!=", "<>", "<", "<=", ">", ">=", "(", ")", ",", "/", "0", "0.8", "-1",
           "100", "1e999", "5000", "@", '"', "'", "\n", "\t", "#", ";", "\\"]
TEMPLATES = [
    "Visit {l} in Level-0 of {t}", "visit {l}", "visit {l} of {t}", "go to {t}", "inspect {t}",
    "return to base", "list targets where class = {c} and confidence > {n}",
    "list features of {t} where distance to robot < {n} limit 3", "count poses of {l} of {t}",
    "show {l}", "path to {l} of {t}", "nearest {c} to {t}", "list targets as of {n}",
    "visit {l} as of {n}", "list targets where status in ({c}, {c}) or not area < {n}",
    "count features where class = {c}", "list levels of {t}", "nearest {c}",
]

_label = st.sampled_from(LABELS)
_number = st.sampled_from(["0", "0.5", "0.8", "3", "100", "170", "-4", "1e3"])
_templated = st.builds(
    lambda tpl, lab, t, c, n: tpl.format(l=lab, t=t, c=c, n=n),
    st.sampled_from(TEMPLATES), _label, _label, _label, _number)
_token_soup = st.lists(st.sampled_from(KEYWORDS + LABELS + SYMBOLS), max_size=14).map(" ".join)
_raw = st.text(max_size=60)
_mutations = st.lists(st.tuples(st.sampled_from(["insert", "delete", "replace", "swap"]),
                                st.integers(0, 200), st.characters()), min_size=1, max_size=4)

SETTINGS = settings(max_examples=1500, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


def mutate(text: str, ops: list[tuple[str, int, str]]) -> str:
    for op, pos, ch in ops:
        i = pos % (len(text) + 1)
        if op == "insert":
            text = text[:i] + ch + text[i:]
        elif op == "delete":
            text = text[:i] + text[i + 1:]
        elif op == "replace":
            text = text[:i] + ch + text[i + 1:]
        elif len(text) > 1:
            j = (i + 1) % len(text)
            chars = list(text)
            chars[i % len(text)], chars[j] = chars[j], chars[i % len(text)]
            text = "".join(chars)
    return text


def check(session: Session, text: str) -> None:
    """Parse, resolve and execute; only LSGError may come out (and highlight never fails)."""
    assert "".join(piece for _, piece in highlight(text)) == text
    try:
        statement = parse(text)
    except LSGError:
        return
    if isinstance(statement, Cypher):
        return
    with contextlib.suppress(LSGError):
        session.execute(statement)


@SETTINGS
@given(text=_templated, ops=_mutations)
def test_templates_and_their_mutations(session: Session, text: str,
                                       ops: list[tuple[str, int, str]]) -> None:
    check(session, text)
    for k in range(1, len(ops) + 1):
        check(session, mutate(text, ops[:k]))


@SETTINGS
@given(text=_token_soup, ops=_mutations)
def test_token_soup_and_its_mutations(session: Session, text: str,
                                      ops: list[tuple[str, int, str]]) -> None:
    check(session, text)
    check(session, mutate(text, ops))
    check(session, text.upper())


@SETTINGS
@given(text=_raw, prefix=st.sampled_from(["", "visit ", "list targets where ", "show "]))
def test_arbitrary_text(session: Session, text: str, prefix: str) -> None:
    check(session, text)
    check(session, prefix + text)
    with contextlib.suppress(LSGError):
        complete(prefix + text, session.labels, session.classes)
