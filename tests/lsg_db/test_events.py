"""Mission events: written with the graph change they explain, read back by time, phase, kind."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from lsg_db import (
    EdgeKind,
    MissionEvent,
    MissionStore,
    Phase,
    Schema,
    SchemaVersionError,
    Target,
    TargetEdge,
    ValidationError,
    default_schema,
    export_parquet,
    import_parquet,
    migrate_mission,
)

V1_SCHEMA = Path(__file__).parent / "data" / "schema-v1"


def _car(label: str, x: float) -> Target:
    return Target(label, "car", (x, 2.0, 0.8), 0.9, 500, (640, 480))


def test_event_is_written_with_its_frame(store: MissionStore) -> None:
    with store.transaction(t=1.5) as tx:
        car = tx.add(_car("car-0", 4.0))
        first = tx.add(MissionEvent(Phase.EXPLORE_360, "register", target=car,
                                    detail={"confidence": 0.9, "pixels": 500}))
        second = tx.add(MissionEvent(Phase.EXPLORE_360, "phase"))
    with store.transaction(t=3.0) as tx:
        third = tx.add(MissionEvent(Phase.TRAVEL, "plan", target="car-0",
                                    detail={"planner": "hp", "length_m": 4.5}))
    assert (first, second, third) == ("event-00000000", "event-00000001", "event-00000002")
    rows = store.events().to_pylist()
    assert [r["id"] for r in rows] == [first, second, third]
    assert [r["t"] for r in rows] == [1.5, 1.5, 3.0]
    assert rows[0]["phase"] == "explore_360" and rows[0]["target"] == "car-0"
    assert json.loads(rows[0]["detail"]) == {"confidence": 0.9, "pixels": 500}
    assert rows[1]["target"] is None and rows[1]["detail"] is None
    # the database holds the same rows as the mirror
    db = store.query("MATCH (e:MissionEvent) RETURN e.id AS id, e.t AS t, e.phase AS phase, "
                     "e.kind AS kind, e.target AS target, e.detail AS detail "
                     "ORDER BY e.t, e.id").to_pylist()
    assert db == rows
    assert [r["id"] for r in store.events(phase=Phase.TRAVEL).to_pylist()] == [third]
    assert [r["id"] for r in store.events(kind="phase").to_pylist()] == [second]
    assert store.events(phase=Phase.INSPECT).num_rows == 0
    assert [r["id"] for r in store.at(2.0).events().to_pylist()] == [first, second]
    assert store.at(1.0).events().num_rows == 0


def test_failed_frame_writes_no_event(store: MissionStore) -> None:
    with pytest.raises(ValidationError, match="does not exist"), store.transaction(t=1.0) as tx:
        tx.add(MissionEvent(Phase.EXPLORE_360, "register"))
        tx.add(TargetEdge(store.agent, "car-9", EdgeKind.SYMBOLIC))
    assert store.events().num_rows == 0
    assert store.query("MATCH (e:MissionEvent) RETURN count(*) AS n").to_pylist() == [{"n": 0}]
    with store.transaction(t=1.0) as tx:
        assert tx.add(MissionEvent(Phase.EXPLORE_360, "phase")) == "event-00000000"


def test_ids_continue_after_reopen(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as store, store.transaction(t=1.0) as tx:
        for _ in range(11):
            tx.add(MissionEvent(Phase.EXPLORE_360, "phase"))
    with MissionStore.open(tmp_path / "m") as store:
        assert store.events().num_rows == 11
        with store.transaction(t=2.0) as tx:
            assert tx.add(MissionEvent(Phase.INSPECT, "level")) == "event-00000011"
        ids = store.events().column("id").to_pylist()
    assert ids == sorted(ids) and len(set(ids)) == 12


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"phase": "fly", "kind": "phase"}, "phase"),
        ({"phase": Phase.TRAVEL, "kind": ""}, "kind"),
        ({"phase": Phase.TRAVEL, "kind": " plan"}, "kind"),
        ({"phase": Phase.TRAVEL, "kind": "plan", "detail": {"when": object()}}, "detail"),
        ({"phase": Phase.TRAVEL, "kind": "plan", "detail": {"length": float("nan")}}, "detail"),
        ({"phase": Phase.TRAVEL, "kind": "plan", "detail": [1, 2]}, "detail"),
        ({"phase": Phase.TRAVEL, "kind": "plan", "target": "a//b"}, "target"),
    ],
)
def test_bad_events_are_rejected(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValidationError) as info:
        MissionEvent(**kwargs)  # type: ignore[arg-type]
    assert info.value.field == field


def test_event_about_an_unknown_node_is_rejected(store: MissionStore) -> None:
    with pytest.raises(ValidationError, match="car-0"), store.transaction(t=1.0) as tx:
        tx.add(MissionEvent(Phase.PRUNE_AND_RANK, "prune", target="car-0"))


def test_phase_accepts_its_value_and_detail_is_canonical() -> None:
    a = MissionEvent("travel", "plan", detail={"b": 1, "a": [1, 2]})  # type: ignore[arg-type]
    b = MissionEvent(Phase.TRAVEL, "plan", detail={"a": [1, 2], "b": 1})
    assert a.phase is Phase.TRAVEL and a == b and a.detail_json == '{"a": [1, 2], "b": 1}'


def test_events_survive_parquet(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as store:
        with store.transaction(t=1.0) as tx:
            tx.add(_car("car-0", 3.0))
            tx.add(MissionEvent(Phase.EXPLORE_360, "register", target="car-0",
                                detail={"score": 0.5}))
        with store.transaction(t=2.0) as tx:
            tx.add(MissionEvent(Phase.RETURN_TO_BASE, "phase"))
        export_parquet(store, tmp_path / "ds")
        original = store.events()
    assert pq.read_table(tmp_path / "ds" / "missionevent").num_rows == 2
    with import_parquet(tmp_path / "ds", tmp_path / "copy") as copy:
        assert copy.events().equals(original)
        with copy.transaction(t=3.0) as tx:
            assert tx.add(MissionEvent(Phase.OPERATOR, "query")) == "event-00000002"


def _v1_mission(path: Path) -> None:
    v1 = Schema.load(V1_SCHEMA)
    assert v1.version == 1 and "MissionEvent" not in v1.node_tables()
    with MissionStore.create(path, schema=v1) as store:
        with store.transaction(t=1.0) as tx:
            tx.add(_car("car-0", 3.0))
            tx.add(TargetEdge(store.agent, "car-0", EdgeKind.SYMBOLIC))
        with pytest.raises(SchemaVersionError, match="lsg migrate"), \
                store.transaction(t=2.0) as tx:
            tx.add(MissionEvent(Phase.TRAVEL, "plan"))


def test_a_real_v1_mission_migrates_to_events(tmp_path: Path) -> None:
    _v1_mission(tmp_path / "m")
    with pytest.raises(SchemaVersionError, match="lsg migrate"):
        MissionStore.open(tmp_path / "m")
    now = default_schema().version  # every step from version 1 runs
    assert migrate_mission(tmp_path / "m") == now - 1
    assert json.loads((tmp_path / "m" / "mission.json").read_text())["schema_version"] == now
    with MissionStore.open(tmp_path / "m") as store:
        assert store.targets() == ["car-0"]
        assert store.events().num_rows == 0
        with store.transaction(t=2.0) as tx:
            tx.add(MissionEvent(Phase.INSPECT, "level", target="car-0", detail={"level": 0}))
    with MissionStore.open(tmp_path / "m", read_only=True) as store:
        assert store.events().column("target").to_pylist() == ["car-0"]
    assert migrate_mission(tmp_path / "m") == 0

