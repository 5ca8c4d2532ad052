"""Hostile and damaged mission directories: a read-only open never writes, an unfinished
checkpoint names its fix and ``repair_mission`` does it, damaged files give one clear error,
and every statement runs under limits that say which one was hit."""

from __future__ import annotations

import importlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from lsg_db import (
    EngineConfig,
    Invariant,
    MemoryLimitError,
    MissionNotFoundError,
    MissionStore,
    Pose,
    QueryTimeoutError,
    ReadOnlyError,
    RecoveryPendingError,
    ValidationError,
    build_two_car_example,
    repair_mission,
    verify_mission,
    writing_statement,
)


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root`` with its size and modification time (ns)."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def mission(two_car_path: Path, tmp_path: Path) -> Path:
    """A private copy of the two-car mission (with images)."""
    shutil.copytree(two_car_path, tmp_path / "m")
    return tmp_path / "m"


# ----------------------------------------------------------------------------- read-only
@pytest.mark.parametrize("statement", [
    "CHECKPOINT",
    "checkpoint;",
    "MATCH (n:Target) RETURN n.label AS checkpoint; CHECKPOINT",
    "/* a comment */ CheckPoint",
    "EXPLAIN CHECKPOINT",
    "COPY (MATCH (n:Target) RETURN n.id) TO '{out}'",
])
def test_a_read_only_store_runs_no_writing_statement(mission: Path, tmp_path: Path,
                                                     statement: str) -> None:
    out = tmp_path / "leak.csv"
    before = _snapshot(mission)
    with MissionStore.open(mission, read_only=True) as store, \
            pytest.raises(ReadOnlyError, match=r"open read-only and .* writes files"):
        store.query(statement.format(out=out))
    assert _snapshot(mission) == before
    assert not out.exists()
    assert verify_mission(mission) == []


@pytest.mark.parametrize(("query", "keyword"), [
    ("RETURN 'a\\';CHECKPOINT' AS x", None),  # the engine reads \' as a quote in the string
    ("RETURN `a;` AS x; checkpoint", "CHECKPOINT"),
    ("MATCH (a)--(b) RETURN a; CHECKPOINT", "CHECKPOINT"),  # '--' is an edge, not a comment
    ("// CHECKPOINT\nMATCH (n) RETURN n", None),
    ("MATCH (n) RETURN n /* ; CHECKPOINT */", None),
    ("LOAD EXTENSION json", "LOAD EXTENSION"),
    ("LOAD FROM 'x.csv' RETURN *", None),
    ("EXPORT DATABASE '/tmp/x'", "EXPORT"),
    ("PROFILE COPY Target FROM 'x.csv'", "COPY"),
    ("ATTACH 'x.db' AS x", "ATTACH"),
])
def test_writing_statements_are_found_in_every_statement(query: str, keyword: str | None
                                                         ) -> None:
    assert writing_statement(query) == keyword


def test_reads_that_name_a_writing_keyword_still_run(mission: Path) -> None:
    with MissionStore.open(mission, read_only=True) as store:
        table = store.query("MATCH (n:Target) WHERE n.label <> 'CHECKPOINT; COPY' "
                            "RETURN n.label AS checkpoint ORDER BY checkpoint // CHECKPOINT")
    assert table.column("checkpoint").to_pylist() == ["car-0", "car-1", "truck-0"]


def _raw_read_only_checkpoint(mission: Path, engine: str) -> None:
    """What a user of the engine's own Python API can do to a mission (as the README shows)."""
    module = importlib.import_module(engine)
    db = module.Database(str(mission / "lsg.db"), read_only=True)
    conn = module.Connection(db)
    with pytest.raises(RuntimeError):
        conn.execute("CHECKPOINT")
    conn.close()
    db.close()


def test_an_unfinished_checkpoint_names_its_fix_and_repair_does_it(mission: Path,
                                                                   engine: str) -> None:
    with MissionStore.open(mission, read_only=True) as store:
        stats = store.stats()
    _raw_read_only_checkpoint(mission, engine)
    assert (mission / "lsg.db.shadow").exists()  # the engine itself wrote it
    with pytest.raises(RecoveryPendingError, match=f"run `lsg verify --repair {mission}`"):
        MissionStore.open(mission, read_only=True)
    found = verify_mission(mission)
    assert [(v.invariant, v.repairable) for v in found] == [(Invariant.RECOVERY, True)]
    done = repair_mission(mission)
    assert any("completed the unfinished checkpoint" in line for line in done)
    assert not (mission / "lsg.db.shadow").exists()
    assert not (mission / "lsg.db.wal").exists()
    assert verify_mission(mission) == []
    with MissionStore.open(mission, read_only=True) as store:
        assert store.stats() == stats


def test_repair_refuses_a_mission_a_live_writer_holds(mission: Path) -> None:
    from lsg_db import MissionLockedError

    with MissionStore.open(mission), pytest.raises(MissionLockedError, match="live writer"):
        repair_mission(mission)


# ----------------------------------------------------------------------------- verify
def test_a_sound_mission_verifies_clean(mission: Path) -> None:
    before = _snapshot(mission)
    assert verify_mission(mission) == []
    assert _snapshot(mission) == before  # verify writes nothing


def _pose_offset(mission: Path, node: str) -> int:
    """Where the 7 doubles of a pose's ``pose`` lie in ``lsg.db`` (found by their bytes)."""
    with MissionStore.open(mission, read_only=True) as store:
        pose = store.query(f"MATCH (p:Pose {{id: '{node}'}}) RETURN p.pose AS p"
                           ).column("p")[0].as_py()
    raw = (mission / "lsg.db").read_bytes()
    at = raw.find(np.array(pose, dtype="<f8").tobytes())
    assert at >= 0 and raw.count(np.array(pose, dtype="<f8").tobytes()) == 1
    return at


def test_zeroed_bytes_that_read_back_as_a_zero_pose_are_caught(mission: Path) -> None:
    node = "car-1/Level-0/pose-3"
    at = _pose_offset(mission, node)
    with open(mission / "lsg.db", "r+b") as f:  # zero the quaternion (qx, qy, qz, qw)
        f.seek(at + 24)
        f.write(bytes(32))
    with MissionStore.open(mission, read_only=True) as store:  # the engine reads it back
        assert store.query(f"MATCH (p:Pose {{id: '{node}'}}) RETURN p.pose AS p"
                           ).column("p")[0].as_py()[3:] == [0.0, 0.0, 0.0, 0.0]
    found = verify_mission(mission)
    assert [(v.invariant, v.where) for v in found] == [(Invariant.QUATERNION, f"Pose '{node}'")]
    assert "norm 0" in found[0].message
    assert verify_mission(mission, isolate=True) == found  # the same, from a child process


def test_verify_names_each_broken_file_and_the_manifest(mission: Path) -> None:
    images = mission / "images"
    (images / "car-0.png").unlink()  # missing
    (images / "car-1" / "Level-0" / "pose-3.png").write_bytes(b"GIF89a not a png")
    (images / "stray.png").write_bytes((images / "car-1.png").read_bytes())  # no node's
    with open(mission / "lsg.db", "ab") as f:
        f.write(b"garbage appended")
    manifest = json.loads((mission / "mission.json").read_text())
    manifest["mission_id"] = "20200101T000000-deadbeef"
    (mission / "mission.json").write_text(json.dumps(manifest))
    found = sorted((v.invariant.value, v.where, v.message) for v in verify_mission(mission))
    assert [(i, w) for i, w, _ in found] == [
        ("files", "lsg.db"),
        ("image", "Pose 'car-1/Level-0/pose-3'"),
        ("image", "Target 'car-0'"),
        ("image", "images/stray.png"),
        ("manifest", "LSGMeta mission_id"),
    ]
    messages = [m for _, _, m in found]
    assert "16 bytes were appended" in messages[0]
    assert "is not a PNG file" in messages[1]
    assert "images/car-0.png is missing" in messages[2]
    assert "no node names this image file" in messages[3]
    assert "20200101T000000-deadbeef" in messages[4]


def test_verify_catches_an_edge_across_local_graphs_and_a_missing_parent(
        tmp_path: Path, engine: str) -> None:
    """Rows no API would write (a database edited with the engine directly)."""
    build_two_car_example(tmp_path / "m", images=False).close()
    module = importlib.import_module(engine)
    db = module.Database(str(tmp_path / "m" / "lsg.db"))
    conn = module.Connection(db)
    conn.execute("MATCH (a:Pose {id: 'car-0/Level-0/pose-0'}), (b:Pose {id: "
                 "'car-1/Level-0/pose-0'}) CREATE (a)-[:POSE_EDGE {kind: 'weighted', "
                 "weight: 1.0, t_created: 1.0}]->(b)")
    conn.execute("MATCH (f:Feature) WITH f LIMIT 1 SET f.parent = 'car-9/Level-0/pose-0'")
    conn.close()
    db.close()
    found = verify_mission(tmp_path / "m")
    kinds = sorted(v.invariant.value for v in found)
    assert "edge" in kinds and "parent" in kinds, found
    assert any("different local graphs" in v.message for v in found)
    assert any("'car-9/Level-0/pose-0' does not exist" in v.message for v in found)


# ----------------------------------------------------------------------------- damaged files
def test_a_truncated_database_says_damaged_not_retry(mission: Path) -> None:
    with open(mission / "lsg.db", "r+b") as f:
        f.truncate(8192)
    with pytest.raises(Exception, match="damaged") as info:
        MissionStore.open(mission, read_only=True)
    assert "retry" not in str(info.value)
    assert [v.invariant for v in verify_mission(mission)] == [Invariant.DATABASE]


def test_an_empty_or_missing_database_is_named(mission: Path) -> None:
    (mission / "lsg.db").write_bytes(b"")
    with pytest.raises(ValidationError, match=r"lsg\.db is empty"):
        MissionStore.open(mission, read_only=True)
    (mission / "lsg.db").unlink()
    with pytest.raises(MissionNotFoundError, match=r"lsg\.db is missing"):
        MissionStore.open(mission, read_only=True)
    assert not (mission / "lsg.db").exists()  # the engine did not create an empty one


def test_an_unknown_engine_in_the_manifest_is_refused_without_suggesting_it(mission: Path
                                                                            ) -> None:
    manifest = json.loads((mission / "mission.json").read_text())
    manifest["engine"] = "sqlite"
    (mission / "mission.json").write_text(json.dumps(manifest))
    with pytest.raises(ValidationError, match="engine is 'sqlite', not one of ladybug, kuzu"
                       ) as info:
        MissionStore.open(mission, read_only=True)
    assert "LSG_ENGINE=sqlite" not in str(info.value)


# ----------------------------------------------------------------------------- limits
_HEAVY = "MATCH p=(a:Pose)-[:POSE_EDGE*1..30]-(b:Pose) RETURN count(*) AS n"


def test_a_runaway_statement_hits_the_timeout_and_says_so(mission: Path) -> None:
    config = EngineConfig(query_timeout_s=0.5)
    with MissionStore.open(mission, read_only=True, config=config) as store, \
            pytest.raises(QueryTimeoutError, match=r"query timeout of 0\.5 s.*"
                          "LSG_QUERY_TIMEOUT_S"):
        store.query(_HEAVY)


def test_a_statement_that_needs_more_memory_names_the_buffer_pool(mission: Path) -> None:
    config = EngineConfig(buffer_pool_mb=32)
    with MissionStore.open(mission, read_only=True, config=config) as store, \
            pytest.raises(MemoryLimitError, match=r"buffer pool of 32 MiB.*LSG_BUFFER_POOL_MB"):
        store.query(_HEAVY)


def test_the_limits_come_from_the_environment() -> None:
    config = EngineConfig.from_env({"LSG_QUERY_TIMEOUT_S": "2.5", "LSG_BUFFER_POOL_MB": "64"},
                                   threads=1)
    assert (config.query_timeout_s, config.buffer_pool_mb, config.threads) == (2.5, 64, 1)
    with pytest.raises(ValidationError, match="LSG_QUERY_TIMEOUT_S='soon' is not a number"):
        EngineConfig.from_env({"LSG_QUERY_TIMEOUT_S": "soon"})
    with pytest.raises(ValidationError, match="query_timeout_s"):
        EngineConfig(query_timeout_s=0)


# ----------------------------------------------------------------------------- images
def test_a_frame_killed_before_its_commit_leaves_no_png_and_open_sweeps(tmp_path: Path
                                                                        ) -> None:
    """A frame's image is a hidden pending file until the commit: what a kill leaves is swept
    by the next writable open (renamed into place when its frame was committed)."""
    root = tmp_path / "m"
    build_two_car_example(root).close()
    committed = root / "images" / "car-0.png"
    pending = root / "images" / ".car-0.png.pending"
    committed.rename(pending)  # killed after the commit, before the rename
    stray = root / "images" / "car-0" / "Level-0" / ".pose-99.png.pending"
    stray.write_bytes(b"\x89PNG half")  # killed before the commit
    found = verify_mission(root)
    assert {v.where for v in found if v.repairable} >= {
        "images/.car-0.png.pending", "images/car-0/Level-0/.pose-99.png.pending"}
    with MissionStore.open(root, read_only=True):
        pass
    assert pending.exists()  # a read-only open changes nothing
    with MissionStore.open(root) as store:
        with store.transaction(t=500.0) as tx:
            tx.add(Pose(parent="car-0/Level-0", index=99, pose=(0, 0, 0, 0, 0, 0, 1),
                        image=np.zeros((4, 4, 3), np.uint8)))
        assert not list((root / "images").rglob(".*"))  # no pending file left
    assert committed.exists() and not stray.exists()
    assert verify_mission(root) == []
