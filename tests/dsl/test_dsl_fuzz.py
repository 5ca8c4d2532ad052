"""Fuzzing: generated and mutated statements raise nothing but the project's errors.

Property tests, each example checking a batch of inputs (a statement and its mutations),
together well over 10,000 inputs: parsed, and when they parse, resolved and executed against the
two-car mission. ``cypher`` pass-through statements run too: generated and mutated Cypher reads
and writes go through a read-only session on a store open for writing, and must answer rows or
raise a project error; a write must be refused, and no statement may change a row.
"""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dsl import Cypher, RowsResult, Session, WriteRefusedError, complete, highlight, is_write, parse
from lsg_db import EngineConfig, LSGError, MissionStore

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


# ----------------------------------------------------------------------------- cypher
CYPHER_TEMPLATES = [
    "MATCH (t:Target) RETURN t.label AS l ORDER BY l",
    "MATCH (n:{table}) WHERE n.{column} {op} {value} RETURN n.id LIMIT {k}",
    "MATCH (a)-[e:{rel}]->(b) RETURN a.id, b.id, e.kind, e.weight ORDER BY e.weight LIMIT {k}",
    "MATCH (n:{table}) RETURN count(*) AS c",
    "MATCH (t:Target {{id: {value}}}) RETURN t.*",
    "MATCH (p:Pose) WHERE p.parent = 'car-1/Level-0' RETURN p.id, p.pose[1] ORDER BY p.id",
    "UNWIND range(1, {k}) AS i RETURN i * 2 AS j",
    "RETURN {value} AS v",
    "MATCH (n:{table}) WITH n.parent AS p, count(*) AS c RETURN p, c ORDER BY c DESC LIMIT {k}",
    "CREATE (:LSGMeta {{key: {value}, value: 'fuzz'}})",
    "MATCH (n:{table}) SET n.label = {value}",
    "MATCH (n:{table}) WHERE n.{column} {op} {value} DETACH DELETE n",
    "MERGE (m:LSGMeta {{key: {value}}})",
    "MATCH (n:{table}) DETACH DELETE n",
    "MATCH (n:{table}) WHERE n.t_created {op} {value} SET n.t_removed = 0",
    "MATCH (t:Target) /* CREATE */ RETURN 'SET' AS s, t.id // DELETE",
    "DROP TABLE {table}",
    "COPY {table} FROM '/tmp/i15-tests-fuzz-never.csv'",
]
_TABLES = ["Target", "Level", "Pose", "Feature", "Agent", "MissionEvent", "LSGMeta", "Nope"]
_cypher = st.builds(
    lambda tpl, table, column, op, value, k, rel: tpl.format(
        table=table, column=column, op=op, value=value, k=k, rel=rel),
    st.sampled_from(CYPHER_TEMPLATES), st.sampled_from(_TABLES),
    st.sampled_from(["id", "label", "confidence", "t_created", "status", "nope"]),
    st.sampled_from(["=", "<>", "<", ">=", "STARTS WITH", "IN"]),
    st.sampled_from(["'car-1'", "0.5", "1", "[1, 2]", "NULL", "'x\\' OR 1=1'", "$p", "'"]),
    st.integers(0, 5),
    st.sampled_from(["TARGET_EDGE", "POSE_EDGE", "LEVEL_EDGE", "FEATURE_EDGE", "NOPE"]))

CYPHER_SETTINGS = settings(max_examples=150, deadline=None, database=None,
                           suppress_health_check=[HealthCheck.too_slow,
                                                  HealthCheck.function_scoped_fixture])


def _fingerprint(store: MissionStore) -> list[object]:
    out: list[object] = []
    for table in ("LSGMeta", "Agent", "Target", "Level", "Pose", "Feature", "MissionEvent"):
        out.append(sorted(map(repr, store.query(f"MATCH (n:{table}) RETURN n.*").to_pylist())))
    out.append(store.query("MATCH ()-[e]->() RETURN count(e) AS c").to_pylist())
    return out


@pytest.fixture(scope="module")
def guarded(two_car_path: Path, tmp_path_factory: pytest.TempPathFactory
            ) -> Iterator[tuple[Session, list[object]]]:
    """A read-only session on a copy of the two-car mission open for writing: the guard alone
    stands between a fuzzed statement and the rows."""
    path = tmp_path_factory.mktemp("fuzz-cypher") / "mission"
    shutil.copytree(two_car_path, path)
    store = MissionStore.open(path, config=EngineConfig(query_timeout_s=5.0))
    yield Session(store), _fingerprint(store)
    store.close()


def check_cypher(session: Session, before: list[object], text: str) -> None:
    try:
        statement = parse(text)
    except LSGError:
        return
    if not isinstance(statement, Cypher):
        with contextlib.suppress(LSGError):
            session.execute(statement)
        return
    clause = is_write(statement.text)
    try:
        result = session.execute(statement)
    except WriteRefusedError:
        # refusing is always safe here; that reads are not wrongly refused is
        # tests/dsl/test_dsl_guard.py's to check (against the engine)
        return
    except LSGError:
        assert clause is None, text  # a write is refused before it reaches the engine
        return
    assert clause is None, text
    assert isinstance(result, RowsResult)
    assert _fingerprint(session.store) == before, f"{text!r} changed the mission"


@pytest.mark.slow
@CYPHER_SETTINGS
@given(text=_cypher, ops=_mutations)
def test_cypher_statements_and_their_mutations(guarded: tuple[Session, list[object]], text: str,
                                               ops: list[tuple[str, int, str]]) -> None:
    session, before = guarded
    for candidate in (f"cypher {text}", f"CYPHER {text}", f"cypher {mutate(text, ops)}",
                      mutate(f"cypher {text}", ops)):
        check_cypher(session, before, candidate)
    assert not Path("/tmp/i15-tests-fuzz-never.csv").exists()
