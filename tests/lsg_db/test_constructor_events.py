"""Mission events passed to a constructor call commit in that call's transaction, or not at all."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lsg_db import (
    Detection,
    LSGConstructor,
    MissionEvent,
    MissionStore,
    Phase,
    PruneDecision,
    Registration,
    Status,
    ValidationError,
)

Q = (0.0, 0.0, 0.0, 1.0)


def det(x: float, *, conf: float = 0.8) -> Detection:
    return Detection("car", (x, 0.0, 0.75), conf, 1000, (64, 48))


def rows(store: MissionStore) -> list[tuple[float, str, str, str | None, object]]:
    return [(r["t"], r["phase"], r["kind"], r["target"],
             json.loads(r["detail"]) if r["detail"] else None)
            for r in store.events().to_pylist()]


def test_events_of_a_result_commit_with_it(store: MissionStore) -> None:
    c = LSGConstructor(store, d_valid=5.0)

    def registered(r: Registration) -> list[MissionEvent]:
        return [MissionEvent(Phase.EXPLORE_360, "register", target=t) for t in r.registered]

    def pruned(ds: tuple[PruneDecision, ...]) -> list[MissionEvent]:
        return [MissionEvent(Phase.PRUNE_AND_RANK, "prune", target=d.target,
                             detail={"by": d.by, "rule": d.rule.value}) for d in ds]

    c.register_detections(1, [det(0, conf=0.9), det(3, conf=0.5)], events=registered)
    c.prune(2, events=pruned)
    c.rank((0, 0, 0), t=3, events=[MissionEvent(Phase.PRUNE_AND_RANK, "rank")])
    c.start_inspection(4, "car-0", events=[MissionEvent(Phase.INSPECT, "start", target="car-0")])
    c.open_level(4, 0.7, events=lambda level: [MissionEvent(Phase.INSPECT, "level",
                                                             target=level)])
    for k, (x, y) in enumerate([(-2, -2), (2, -2), (0, 2)]):
        c.add_view_pose(5 + k, (x, y, 0.7, *Q))
    c.close_level(8, events=lambda level: [MissionEvent(Phase.INSPECT, "level-done",
                                                         target=level)])
    c.finish_inspection(9, events=lambda i: [MissionEvent(
        Phase.INSPECT, "inspected", target=i.target, detail={"poses": i.poses})])
    assert rows(store) == [
        (1.0, "explore_360", "register", "car-0", None),
        (1.0, "explore_360", "register", "car-1", None),
        (2.0, "prune_and_rank", "prune", "car-1", {"by": "car-0", "rule": "neighbourhood"}),
        (3.0, "prune_and_rank", "rank", None, None),
        (4.0, "inspect", "start", "car-0", None),
        (4.0, "inspect", "level", "car-0/Level-0", None),
        (8.0, "inspect", "level-done", "car-0/Level-0", None),
        (9.0, "inspect", "inspected", "car-0", {"poses": 3}),
    ]


def test_a_bad_event_writes_nothing_of_the_call(store: MissionStore) -> None:
    c = LSGConstructor(store, d_valid=5.0)
    c.register_detections(1, [det(0, conf=0.9), det(3, conf=0.5)])
    with pytest.raises(ValidationError, match=r"events\[0\] must be a MissionEvent"):
        c.prune(2, events=["pruned car-1"])  # type: ignore[list-item]
    with pytest.raises(ValidationError, match="'car-9' is not a node of this mission"):
        c.prune(2, events=[MissionEvent(Phase.PRUNE_AND_RANK, "prune", target="car-9")])
    assert store.targets(Status.PRUNED) == [] and store.events().num_rows == 0
    assert [d.target for d in c.prune(2)] == ["car-1"]  # the call itself was fine


def test_rank_without_t_writes_no_events(store: MissionStore) -> None:
    c = LSGConstructor(store)
    c.register_detections(1, [det(0)])
    with pytest.raises(ValidationError, match="pass t"):
        c.rank((0, 0, 0), events=[MissionEvent(Phase.PRUNE_AND_RANK, "rank")])
    assert c.rank((0, 0, 0))[0].target == "car-0"


def test_events_survive_a_reopen_with_the_graph(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as store:
        LSGConstructor(store).register_detections(
            1, [det(0)], events=lambda r: [MissionEvent(Phase.EXPLORE_360, "register",
                                                        target=r.registered[0])])
    with MissionStore.open(tmp_path / "m", read_only=True) as store:
        assert rows(store) == [(1.0, "explore_360", "register", "car-0", None)]
        assert store.targets() == ["car-0"]
