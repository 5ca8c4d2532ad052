"""The guard of the ``cypher`` pass-through, checked against the engine for real.

Every statement the guard lets through a read-only session runs on a *writable* copy of the
two-car mission (so the engine itself would not stop a write) and must leave every row of
every table as it was and touch no file; every statement it refuses is run on a scratch copy
without the guard and shown to write, to read a file or to change the engine's settings.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dsl
from dsl import (
    CypherRefusedError,
    InvalidQueryError,
    Refusal,
    Session,
    WriteRefusedError,
    check_cypher,
    is_write,
)
from lsg_db import LSGError, MissionStore


def dump(store: MissionStore) -> list[tuple[str, list[tuple[Any, ...]]]]:
    """Every row of every node and rel table, and the engine's table list: what a statement
    that leaves the database unchanged must leave equal."""
    out = []
    schema = store.schema
    queries = [(table, "MATCH (n:{t}) RETURN " + ", ".join(f"n.{c} AS {c}" for c, _ in cols))
               for table, cols in schema.node_tables().items()]
    queries += [(table, "MATCH (a)-[r:{t}]->(b) RETURN " + ", ".join(
        ["a.id AS a", "b.id AS b", *(f"r.{c} AS {c}" for c, _ in cols)]))
        for table, cols in schema.rel_tables().items()]
    for table, query in queries:
        try:
            rows = store.query(query.format(t=table)).to_pylist()
        except LSGError:  # a table that a statement dropped
            out.append((table, [("missing",)]))
            continue
        out.append((table, sorted(tuple(repr(v) for v in r.values()) for r in rows)))
    tables = store.query("CALL show_tables() RETURN *").to_pylist()
    out.append(("tables", sorted(tuple(repr(v) for v in r.values()) for r in tables)))
    return out


@pytest.fixture(scope="module")
def writable(two_car_path: Path, tmp_path_factory: pytest.TempPathFactory
             ) -> Iterator[MissionStore]:
    """A writable copy of the two-car mission (reads must leave it as it is)."""
    path = tmp_path_factory.mktemp("guard") / "mission"
    shutil.copytree(two_car_path, path)
    store = MissionStore.open(path)
    yield store
    store.close()


@pytest.fixture
def scratch(two_car_path: Path, tmp_path: Path) -> Iterator[MissionStore]:
    """A throw-away writable copy, for running refused statements without the guard."""
    path = tmp_path / "scratch"
    shutil.copytree(two_car_path, path)
    store = MissionStore.open(path)
    yield store
    store.close()


# ----------------------------------------------------------------------------- reads pass
READS = [
    "MATCH (t:Target) RETURN t.id AS use ORDER BY t.id",
    "MATCH (t:Target) RETURN t.id AS set, t.label AS begin ORDER BY t.id",
    "MATCH (t:Target) RETURN t.id AS `create`, t.class AS `load from`",
    "WITH 1 AS set RETURN set",
    "MATCH (n:Target) RETURN n.id AS set ORDER BY set",
    "MATCH (t:Target) RETURN 'CREATE (x); DROP TABLE Target' AS note, t.id",
    'MATCH (t:Target) RETURN "LOAD FROM \'/etc/passwd\'" AS s',
    "MATCH (t:Target) RETURN 'it\\'s SET' AS s",
    "MATCH (t:Target) // SET t.label = 'x'\nRETURN t.id",
    "MATCH (t:Target) /* DETACH DELETE t; CALL file_search_path='/' */ RETURN t.id",
    "MATCH (t:Target) RETURN t.id AS `a``SET`",
    "RETURN {set: 1, use: 2, begin: 3, copy: 4} AS m",
    "MATCH (p:Pose) WHERE p.id STARTS WITH 'car-1' RETURN count(*) AS n",
    "MATCH (t:Target) WHERE EXISTS { MATCH (t)-[:TARGET_EDGE]->(:Target) } RETURN t.id",
    "OPTIONAL MATCH (t:Target {id: 'nope'}) RETURN t.id",
    "UNWIND [1, 2, 3] AS load RETURN sum(load) AS s",
    "MATCH (t:Target) RETURN t.id UNION MATCH (l:Level) RETURN l.id",
    "MATCH (t:Target) RETURN t.id ORDER BY t.id DESC SKIP 1 LIMIT 1",
    "MATCH (t:Target)-[e:TARGET_EDGE]->(u) RETURN t.id, e.kind, u.id",
    "MATCH (t:Target) RETURN t.id;",
    "EXPLAIN MATCH (t:Target) RETURN t.id",
    "match (t:Target) return t.id as Use",
]


@pytest.mark.parametrize("text", READS)
def test_reads_pass_and_leave_the_database_unchanged(writable: MissionStore,
                                                     text: str, tmp_path: Path) -> None:
    before = dump(writable)
    session = Session(writable)  # the store could write; the session may not
    result = session.run(f"cypher {text}")
    assert isinstance(result, dsl.RowsResult)
    assert dump(writable) == before


def test_aliases_named_like_keywords_come_back_as_named(writable: MissionStore) -> None:
    rows = Session(writable).run(
        "cypher MATCH (t:Target) RETURN t.id AS use, t.id AS set, t.id AS begin "
        "ORDER BY t.id").rows
    ids = sorted(r["id"] for r in writable.query("MATCH (t:Target) RETURN t.id AS id")
                 .to_pylist())
    assert [r["use"] for r in rows] == [r["set"] for r in rows] == [r["begin"] for r in rows] \
        == ids


# ----------------------------------------------------------------------------- refused
def _csv(tmp_path: Path) -> Path:
    path = tmp_path / "secret.csv"
    path.write_text("canary-4711\n")
    return path


# (statement with {dir} for a temporary directory, refusal, how to show what it would do)
REFUSED: list[tuple[str, Refusal, str]] = [
    ("MATCH (t:Target) SET t.label = 'x'", Refusal.WRITE, "rows"),
    ("MATCH (t:Target) WITH t AS begin SET begin.label = 'x'", Refusal.WRITE, "rows"),
    # AS, MATCH and RETURN may be names in the engine: as names they hide no clause
    ("MATCH (t:Target) WITH t, 1 AS match WHERE 1 = match SET t.label = 'm'",
     Refusal.WRITE, "rows"),
    ("MATCH (t:Target) WITH t, 1 AS as WHERE 1 = as SET t.label = 'a'", Refusal.WRITE, "rows"),
    ("MATCH (t:Target) WITH t, 1 AS return WHERE return = 1 SET t.label = 'r'",
     Refusal.WRITE, "rows"),
    ("MATCH (t:Target) WITH t ORDER BY t.id DESC SET t.label = 'd'", Refusal.WRITE, "none"),
    ("MATCH (t:Target) WITH t, 1 AS set SET t.label = 'y'", Refusal.WRITE, "rows"),
    ("CREATE (:Agent {{id: 'x2'}})", Refusal.WRITE, "rows"),
    ("MERGE (:Agent {{id: 'x3'}})", Refusal.WRITE, "rows"),
    ("MATCH (f:Feature) DETACH DELETE f", Refusal.WRITE, "rows"),
    ("MATCH ()-[e:FEATURE_EDGE]->() DELETE e", Refusal.WRITE, "rows"),
    ("MATCH (t:Target) REMOVE t.label", Refusal.WRITE, "none"),
    ("MATCH (t:Target) RETURN t.id // x\rSET t.label = 'z'", Refusal.WRITE, "none"),
    ("LOAD FROM '{dir}/secret.csv' (header=false) RETURN *", Refusal.FILES, "reads"),
    ("MATCH (t:Target) WITH t LOAD FROM '{dir}/secret.csv' (header=false) RETURN *",
     Refusal.FILES, "none"),
    ("COPY (MATCH (t:Target) RETURN t.id) TO '{dir}/out.csv'", Refusal.FILES, "writes"),
    ("EXPORT DATABASE '{dir}/export'", Refusal.FILES, "none"),
    ("IMPORT DATABASE '{dir}/export'", Refusal.FILES, "none"),
    ("ATTACH '{dir}/other.db' AS other (dbtype lbug)", Refusal.FILES, "none"),
    ("INSTALL json", Refusal.FILES, "none"),
    ("LOAD EXTENSION json", Refusal.FILES, "none"),
    ("CALL file_search_path = '{dir}'", Refusal.CALL, "settings"),
    ("CALL show_tables() RETURN *", Refusal.CALL, "none"),
    ("CREATE NODE TABLE Extra (id STRING, PRIMARY KEY (id))", Refusal.SCHEMA, "rows"),
    ("DROP TABLE FEATURE_EDGE", Refusal.SCHEMA, "rows"),
    ("ALTER TABLE Target ADD extra STRING", Refusal.SCHEMA, "none"),
    ("BEGIN TRANSACTION", Refusal.SESSION, "none"),
    ("USE other", Refusal.SESSION, "none"),
    ("CHECKPOINT", Refusal.WRITE, "none"),
]


@pytest.mark.parametrize(("template", "refusal", "effect"), REFUSED)
def test_refused_statements_would_have_written_or_read_files(
        writable: MissionStore, scratch: MissionStore, tmp_path: Path,
        template: str, refusal: Refusal, effect: str) -> None:
    text = template.format(dir=tmp_path)
    _csv(tmp_path)
    check = check_cypher(text)
    assert check.refusal is refusal, check
    expected = WriteRefusedError if refusal is Refusal.WRITE else CypherRefusedError
    before = dump(writable)
    with pytest.raises(expected) as info:
        Session(writable).run(f"cypher {text}")
    assert dump(writable) == before
    assert "cypher:" in str(info.value) and info.value.span is not None
    if refusal is not Refusal.WRITE:  # never, even writable
        with pytest.raises(CypherRefusedError):
            Session(writable, writable=True).run(f"cypher {text}")
        assert dump(writable) == before
    # what the statement does when nothing stops it (on a scratch copy, guard bypassed)
    if effect == "rows":
        old = dump(scratch)
        scratch.query(text)
        assert dump(scratch) != old
    elif effect == "reads":
        rows = scratch.query(text).to_pylist()
        assert any("canary-4711" in map(str, r.values()) for r in rows)
    elif effect == "writes":
        scratch.query(text)
        assert any(p.name != "secret.csv" for p in tmp_path.iterdir())
    elif effect == "settings":
        scratch.query(text)
        (row,) = scratch.query(
            "CALL current_setting('file_search_path') RETURN *").to_pylist()
        assert str(tmp_path) in map(str, row.values())


def test_writable_sessions_write_data_but_never_touch_files(scratch: MissionStore,
                                                            tmp_path: Path) -> None:
    session = Session(scratch, writable=True)
    before = dump(scratch)
    session.run("cypher MATCH (t:Target {id: 'car-1'}) SET t.label = 'renamed'")
    after = dump(scratch)
    assert after != before
    (row,) = scratch.query("MATCH (t:Target {id: 'car-1'}) RETURN t.label AS l").to_pylist()
    assert row["l"] == "renamed"
    csv = _csv(tmp_path)
    with pytest.raises(CypherRefusedError, match="files"):
        session.run(f"cypher LOAD FROM '{csv}' (header=false) RETURN *")
    with pytest.raises(CypherRefusedError, match="CALL"):
        session.run("cypher CALL file_search_path = '/'")
    assert dump(scratch) == after


def test_every_statement_the_engine_knows_is_judged(writable: MissionStore) -> None:
    """The engine's parser lists every statement start it knows; the guard must know each
    (allow it as a read, or refuse it for a reason: never 'not a statement I know')."""
    with pytest.raises(LSGError) as info:
        writable.query("RETURN 1 ; ;")
    listed = re.search(r"expecting \{([^}]*)\}", getattr(info.value, "engine_message", ""))
    assert listed is not None, info.value
    words = [w.strip() for w in listed.group(1).split(",") if w.strip() not in ("SP", "")]
    assert len(words) > 20
    for word in words:
        if word in ("EXPLAIN", "PROFILE"):
            assert check_cypher(f"{word} MATCH (n) RETURN n").refusal is None
            continue
        check = check_cypher(f"{word} x")
        if word in ("MATCH", "OPTIONAL", "WITH", "UNWIND", "RETURN"):
            assert check.refusal is None, word
        else:
            assert check.refusal not in (None, Refusal.SHAPE), (word, check)


# ----------------------------------------------------------------------------- shape
def test_two_statements_are_one_clear_error(session: Session) -> None:
    text = "cypher MATCH (t:Target) RETURN t.id; MATCH (p:Pose) RETURN count(*)"
    with pytest.raises(InvalidQueryError, match="one statement per 'cypher' line") as info:
        session.run(text)
    assert info.value.column == text.index(";") + 1
    # a trailing ';' is one statement
    assert len(session.run("cypher MATCH (t:Target) RETURN t.id ;").rows) >= 2


def test_as_of_on_cypher_says_it_is_a_question_clause(session: Session) -> None:
    text = "cypher MATCH (t:Target) RETURN t.id as of 1"
    with pytest.raises(InvalidQueryError, match="'as of' belongs to the query language") as e:
        session.run(text)
    assert e.value.column == text.index("as of") + 1


def test_unclosed_strings_and_comments_are_refused(session: Session) -> None:
    for text in ("MATCH (t) RETURN 'abc", "MATCH (t) RETURN 1 /* SET", "RETURN `x"):
        with pytest.raises(InvalidQueryError, match="not closed"):
            session.run(f"cypher {text}")


def test_errors_point_into_multi_line_cypher(session: Session) -> None:
    with pytest.raises(WriteRefusedError) as info:
        session.run("cypher MATCH (t:Target)\n  SET t.label = 'x'")
    assert (info.value.line, info.value.column) == (2, 3)


def test_is_write_names_data_writes_only() -> None:
    assert is_write("MATCH (t) RETURN t.id AS set") is None
    assert is_write("MATCH (t) SET t.x = 1") == "SET"
    assert is_write("LOAD FROM 'x' RETURN *") is None  # refused, but no write


# ----------------------------------------------------------------------------- properties
# keywords the engine also takes as names (CREATE and INSTALL it does not)
_KEYWORDS = ["set", "use", "begin", "load", "copy", "call", "drop", "merge", "delete",
             "detach", "checkpoint", "attach", "export", "commit", "match", "return", "as"]
_NOISE = st.lists(st.sampled_from(
    [*"ab ;'\"`/*\\\n\r\x0b", *(f" {k} " for k in _KEYWORDS), " SET t.label = 'x' ", " //",
     " /*", "*/ "]), max_size=10).map("".join)


def _quote_string(body: str) -> str:
    return "'" + body.replace("\\", "\\\\").replace("'", "\\'") + "'"


def _quote_name(body: str) -> str:
    return "`" + body.replace("`", "``") + "`"


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(alias=st.sampled_from(_KEYWORDS), body=_NOISE, comment=_NOISE, name=_NOISE)
def test_hidden_keywords_never_refuse_a_read(writable: MissionStore, alias: str, body: str,
                                             comment: str, name: str) -> None:
    """Keywords as aliases, inside strings, block comments and back-quoted names are no
    clauses: the read passes the guard and the engine returns what it was asked."""
    comment = comment.replace("*/", "* /")
    name = name.replace("`", "") or "n"  # kuzu keeps a doubled `` in the name, ladybug one `
    text = (f"MATCH (t:Target) /* {comment} */ RETURN {_quote_string(body)} AS {alias}, "
            f"t.id AS {_quote_name(name)} ORDER BY t.id LIMIT 1")
    check = check_cypher(text)
    assert check.refusal is None, (text, check.message)
    (row,) = Session(writable).run(f"cypher {text}").rows
    assert row[alias] == body and row[name] == "car-0"


_STATEMENTS = st.lists(st.sampled_from([
    "MATCH (t:Target)", " RETURN t.id", " AS set", " AS x", " SET t.label = 'w'", " WITH t",
    " CREATE (:Agent {{id: 'h'}})", " RETURN *",
    " //", "\n", "\r", "\x0b", " /*", " */", " '", " \\'", ' "', " `", " ;", " CALL threads=1",
    " DETACH DELETE t", " ORDER BY set", " EXPORT DATABASE '{export}'",
    " LOAD FROM '{canary}' (header=false)", " COPY Target TO '{export}.csv'",
]), min_size=1, max_size=8).map("".join)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A canary file to read and a place to export to: neither may be touched."""
    root = tmp_path_factory.mktemp("guard-files")
    (root / "canary.csv").write_text("canary-4711\n")
    return {"canary": root / "canary.csv", "export": root / "export"}


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(template=_STATEMENTS)
def test_whatever_passes_the_guard_changes_nothing(writable: MissionStore,
                                                   files: dict[str, Path],
                                                   template: str) -> None:
    """Random statements from reads, writes, file access and every way to hide a clause:
    if the guard lets one through, running it on the writable store changes no row, reads
    no file and writes none."""
    text = template.format(**{k: str(v) for k, v in files.items()})
    check = check_cypher(text)
    if check.refusal is not None:
        return
    before = dump(writable)
    try:
        rows = writable.query(check.text).to_pylist()
    except LSGError:
        rows = []  # the engine refused it: nothing ran
    assert dump(writable) == before, text
    assert not any("canary-4711" in str(v) for r in rows for v in r.values()), text
    assert sorted(p.name for p in files["canary"].parent.iterdir()) == ["canary.csv"], text


def test_guard_refusal_names_the_keyword_and_the_way_out() -> None:
    check = check_cypher("MATCH (t:Target) WITH t, 1 AS set WHERE t.id = set RETURN t")
    assert check.refusal is Refusal.WRITE
    assert "back-quote it: `set`" in check.message
