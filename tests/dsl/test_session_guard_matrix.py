"""The read-only guard of :class:`dsl.Session` in every combination of writable session and
writable store, for each kind of statement that writes or reads.

A write may reach the database only when both the session (``writable=True``) and the store
(open read-write) allow it; otherwise it is refused with :class:`dsl.WriteRefusedError` naming
the clause, and the database's rows are exactly as before (read back through a fresh handle).
Reads answer the same rows in all four combinations.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from dsl import RowsResult, Session, TerminalResult, WriteRefusedError
from lsg_db import EdgeKind, LSGError, MissionStore, Target, TargetEdge

#: (clause, statement, a Cypher check whose rows change when it ran), applied in this order
WRITES: list[tuple[str, str, str]] = [
    ("CREATE", "CREATE (:LSGMeta {key: 'note', value: 'hi'})",
     "MATCH (m:LSGMeta {key: 'note'}) RETURN m.value AS v"),
    ("MERGE", "MERGE (m:LSGMeta {key: 'merged'}) ON CREATE SET m.value = 'x'",
     "MATCH (m:LSGMeta {key: 'merged'}) RETURN m.value AS v"),
    ("SET", "MATCH (t:Target {id: 'car-0'}) SET t.confidence = 0.125",
     "MATCH (t:Target {id: 'car-0'}) RETURN t.confidence AS v"),
    ("SET", "match (t:Target) where t.id = 'car-1' set t.label = 'renamed'",  # lower case
     "MATCH (t:Target {id: 'car-1'}) RETURN t.label AS v"),
    ("DELETE", "MATCH (:Agent)-[e:TARGET_EDGE]->(t:Target {id: 'car-1'}) DELETE e",
     "MATCH ()-[e:TARGET_EDGE]->(:Target {id: 'car-1'}) RETURN count(e) AS v"),
    ("SET", "MATCH (t:Target) /* a comment */ WITH t // and another\nSET t.status = 'pruned'",
     "MATCH (t:Target) RETURN collect(t.status) AS v"),
    ("CREATE", "RETURN 'CREATE' AS a UNION ALL CREATE (m:LSGMeta {key: 'u', value: 'v'}) "
     "RETURN m.key AS a",
     "MATCH (m:LSGMeta {key: 'u'}) RETURN m.value AS v"),
    ("DETACH", "MATCH (t:Target {id: 'car-1'}) DETACH DELETE t",
     "MATCH (t:Target) RETURN count(t) AS v"),
]

#: Statements that would change the store's shape or files: only their refusal is checked.
REFUSED_ONLY: list[tuple[str, str]] = [
    ("DROP", "DROP TABLE MissionEvent"),
    ("REMOVE", "MATCH (t:Target {id: 'car-0'}) REMOVE t.utility"),
    ("ALTER", "ALTER TABLE Target ADD extra STRING"),
    ("COPY", "COPY Target TO '/tmp/i15-tests-never-written.csv'"),
    ("CHECKPOINT", "CHECKPOINT"),
    ("BEGIN", "BEGIN TRANSACTION"),
    ("EXPORT", "EXPORT DATABASE '/tmp/i15-tests-never-exported'"),
]

READS: list[str] = [
    "cypher MATCH (t:Target) RETURN t.id AS id ORDER BY id",
    "cypher MATCH (t:Target) WHERE t.label = 'CREATE' OR t.label = \"SET x\" RETURN t.id AS id",
    "cypher /* DELETE everything */ MATCH (t:Target) RETURN count(*) AS n",
    "cypher MATCH (t:Target) RETURN t.id AS `SET` ORDER BY `SET`",
    "list targets",
    "count targets where confidence > 0.5",
    "show car-0",
]


def _build(path: Path) -> None:
    with MissionStore.create(path) as store, store.transaction(t=1.0) as tx:
        for label, x in (("car-0", 5.0), ("car-1", 12.0)):
            tx.add(Target(label, "car", (x, 0, 0.7), 0.9, 100, (64, 48), utility=0.5))
            tx.add(TargetEdge("agent", label, EdgeKind.SYMBOLIC))


@pytest.fixture
def mission_path(tmp_path: Path) -> Path:
    path = tmp_path / "m"
    _build(path)
    return path


def _rows(store: MissionStore) -> dict[str, Any]:
    """Every row of every table and of the Target graph's edges."""
    out: dict[str, Any] = {}
    for table in ("LSGMeta", "Agent", "Target", "Level", "Pose", "Feature", "MissionEvent"):
        out[table] = sorted(map(repr, store.query(f"MATCH (n:{table}) RETURN n.*").to_pylist()))
    out["edges"] = sorted(map(repr, store.query(
        "MATCH (a)-[e:TARGET_EDGE]->(b) RETURN a.id, b.id, e.kind, e.weight").to_pylist()))
    return out


def _snapshot(path: Path) -> dict[str, Any]:
    """:func:`_rows` through a fresh read-only handle."""
    with MissionStore.open(path, read_only=True) as store:
        return _rows(store)


@pytest.fixture(params=[(False, True), (False, False), (True, True), (True, False)],
                ids=["readonly-session/readonly-store", "readonly-session/rw-store",
                     "writable-session/readonly-store", "writable-session/rw-store"])
def combination(request: pytest.FixtureRequest, mission_path: Path
                ) -> Iterator[tuple[Session, bool]]:
    writable, read_only = request.param
    store = MissionStore.open(mission_path, read_only=read_only)
    try:
        yield Session(store, writable=writable), writable and not read_only
    finally:
        store.close()


def test_a_write_runs_only_when_session_and_store_both_allow_it(
        combination: tuple[Session, bool], mission_path: Path) -> None:
    session, allowed = combination
    store = session.store
    effects = []
    for clause, text, check in WRITES:  # in order: each changes what its check reads
        before_effect = store.query(check).to_pylist()
        if not allowed:
            before = _rows(store)
            with pytest.raises(WriteRefusedError) as info:
                session.run(f"cypher {text}")
            message = str(info.value)
            assert clause in message, text
            assert ("read-only (start it with --writable" in message) is (not session.writable)
            assert ("the mission is open read-only" in message) is session.writable
            assert _rows(store) == before, text
            continue
        result = session.run(f"cypher {text}")
        assert isinstance(result, RowsResult)
        after_effect = store.query(check).to_pylist()
        assert after_effect != before_effect, text  # the write happened, in this handle
        effects.append((check, after_effect))
    store.close()
    if not allowed:
        fresh = mission_path.parent / "fresh"
        _build(fresh)
        got, want = _snapshot(mission_path), _snapshot(fresh)
        got.pop("LSGMeta"), want.pop("LSGMeta")  # the mission ids differ, nothing else may
        assert got == want
        return
    with MissionStore.open(mission_path, read_only=True) as reopened:
        for check, after_effect in effects[-1:]:
            assert reopened.query(check).to_pylist() == after_effect  # and it is committed
        assert reopened.query("MATCH (m:LSGMeta) WHERE m.key IN ['note', 'merged', 'u'] "
                              "RETURN count(m) AS n").to_pylist() == [{"n": 3}]


@pytest.mark.parametrize(("writable", "read_only"), [(False, True), (False, False),
                                                     (True, True)])
def test_shape_changing_statements_are_refused(mission_path: Path, writable: bool,
                                               read_only: bool) -> None:
    before = _snapshot(mission_path)
    with MissionStore.open(mission_path, read_only=read_only) as store:
        session = Session(store, writable=writable)
        for clause, text in REFUSED_ONLY:
            with pytest.raises(WriteRefusedError, match=clause):
                session.run(f"cypher {text}")
    assert _snapshot(mission_path) == before
    assert not Path("/tmp/i15-tests-never-written.csv").exists()
    assert not Path("/tmp/i15-tests-never-exported").exists()


def test_reads_answer_alike_in_every_combination(mission_path: Path) -> None:
    answers: list[list[Any]] = []
    for writable, read_only in [(False, True), (False, False), (True, True), (True, False)]:
        with MissionStore.open(mission_path, read_only=read_only) as store:
            session = Session(store, writable=writable)
            got = []
            for text in READS:
                result = session.run(text)
                assert isinstance(result, RowsResult)
                got.append(list(result.rows))
            for text in ("visit car-0", "return to base"):
                assert isinstance(session.run(text), TerminalResult)
            answers.append(got)
    assert all(a == answers[0] for a in answers[1:])
    direct = answers[0]
    assert [r["id"] for r in direct[0]] == ["car-0", "car-1"]
    assert direct[1] == [] and direct[2] == [{"n": 2}]
    assert [r["id"] for r in direct[4]] == ["car-0", "car-1"]
    assert direct[5] == [{"count": 2}]


def test_a_refused_write_in_a_writable_store_leaves_the_session_usable(
        mission_path: Path) -> None:
    with MissionStore.open(mission_path) as store:
        session = Session(store)
        for _, text, _ in WRITES:
            with pytest.raises(WriteRefusedError):
                session.run(f"cypher {text}")
        assert [r["id"] for r in session.run("list targets").rows] == ["car-0", "car-1"]
        writable = Session(store, writable=True)
        writable.run("cypher CREATE (:LSGMeta {key: 'after', value: '1'})")
        assert store.query("MATCH (m:LSGMeta {key: 'after'}) RETURN m.value AS v"
                           ).to_pylist() == [{"v": "1"}]


def test_engine_errors_of_allowed_writes_are_project_errors(mission_path: Path) -> None:
    with MissionStore.open(mission_path) as store:
        session = Session(store, writable=True)
        with pytest.raises(LSGError):
            session.run("cypher CREATE (:Target {id: 'car-0'})")  # duplicate primary key
        assert store.query("MATCH (t:Target) RETURN count(t) AS n").to_pylist() == [{"n": 2}]
