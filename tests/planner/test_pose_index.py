"""The pose index :func:`planner.localise` reads, against brute force over the engine's rows.

The reference reads the Target, Level and Pose rows back from the database with Cypher (not
from the mirror or its node arrays), decides as of each time ``t`` which targets are inspected
and which levels and poses are alive, and finds the nearest view pose by brute force. Asked at
the exact instants of creation, inspection and pruning, between them, and live.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lsg_db import (
    EdgeKind,
    Level,
    LevelEdge,
    LSGView,
    MissionStore,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
)
from planner import localise

EVENT_TIMES = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)


def _ring(tx: Any, level: str, centre: tuple[float, float], z: float, k: int,
          phase: float) -> list[tuple[float, float]]:
    out = []
    for j in range(k):
        a = phase + 2 * math.pi * j / k
        x, y = centre[0] + 3.0 * math.cos(a), centre[1] + 3.0 * math.sin(a)
        tx.add(Pose(level, j, (x, y, z, 0, 0, 0, 1)))
        tx.add(PoseEdge(f"{level}/pose-{j - 1}" if j else level,
                        f"{level}/pose-{j}"))
        out.append((x, y))
    return out


def _target(store: MissionStore, label: str, centre: tuple[float, float], t: float,
            levels: int) -> list[tuple[float, float]]:
    ring: list[tuple[float, float]] = []
    with store.transaction(t=t) as tx:
        tx.add(Target(label, "car", (*centre, 0.75), 0.9, 1000, (640, 480)))
        tx.add(TargetEdge(store.agent, label, EdgeKind.SYMBOLIC))
        for lv in range(levels):
            level = f"{label}/Level-{lv}"
            tx.add(Level(label, lv, (*centre, 0.7 + 2 * lv)))
            tx.add(LevelEdge(label, level, EdgeKind.SYMBOLIC))
            got = _ring(tx, level, centre, 0.7 + 2 * lv, 5 + lv, 0.3 * lv)
            ring = ring or got
    return ring


@pytest.fixture
def mission(tmp_path: Path) -> Iterator[MissionStore]:
    """car-0 inspected at 3; car-1 detected at 2, inspected at 6; car-2 detected at 4, pruned
    at 5; a Level-1 of car-0 pruned at 7; a pose of car-1 pruned at 8."""
    store = MissionStore.create(tmp_path / "m")
    ring0 = _target(store, "car-0", (0.0, 0.0), 1.0, 3)
    ring1 = _target(store, "car-1", (12.0, 2.0), 2.0, 2)
    with store.transaction(t=3.0) as tx:
        tx.set_status("car-0", Status.INSPECTED, polygon=ring0)
    _target(store, "car-2", (4.0, 9.0), 4.0, 2)
    with store.transaction(t=5.0) as tx:
        tx.prune("car-2", reason="a false detection")
    with store.transaction(t=6.0) as tx:
        tx.set_status("car-1", Status.INSPECTED, polygon=ring1)
    with store.transaction(t=7.0) as tx:
        tx.prune("car-0/Level-1", reason="occluded")
    with store.transaction(t=8.0) as tx:
        tx.prune("car-1/Level-0/pose-2", reason="unreachable")
    yield store
    store.close()


def _alive(row: dict[str, Any], t: float | None) -> bool:
    removed = row["t_removed"]
    if t is None:
        return removed is None
    return float(row["t_created"]) <= t and (removed is None or t < float(removed))


def _reference(store: MissionStore, t: float | None) -> tuple[Any, list[tuple[str, str, str]]]:
    """(points, (target, level, pose)) of every alive view pose of every inspected target."""
    def rows(table: str, extra: str = "") -> list[dict[str, Any]]:
        got: list[dict[str, Any]] = store.query(
            f"MATCH (n:{table}) RETURN n.id AS id, n.parent AS parent, "
            f"n.t_created AS t_created, n.t_removed AS t_removed, "
            f"n.position AS position{extra}").to_pylist()
        return got

    inspected = set()
    for row in rows("Target", ", n.t_inspected AS t_inspected, n.status AS status"):
        if not _alive(row, t):
            continue
        if (row["status"] == "inspected") if t is None else (
                row["t_inspected"] is not None and float(row["t_inspected"]) <= t):
            inspected.add(row["id"])
    level_target = {r["id"]: r["parent"] for r in rows("Level")
                    if _alive(r, t) and r["parent"] in inspected}
    points, owners = [], []
    for r in rows("Pose"):
        if _alive(r, t) and r["parent"] in level_target:
            points.append(r["position"])
            owners.append((level_target[r["parent"]], r["parent"], r["id"]))
    return np.asarray(points, dtype=np.float64).reshape(-1, 3), owners


def _check(view: LSGView, store: MissionStore, t: float | None) -> int:
    xyz, owners = _reference(store, t)
    rng = np.random.default_rng(7)
    probes = [rng.uniform((-6, -6, -1), (18, 15, 6)) for _ in range(60)]
    if len(xyz):
        probes += [xyz[k] + rng.normal(0, 0.05, 3) for k in range(len(xyz))]
    for p in probes:
        place = localise(view, p.tolist(), snap_radius=math.inf)
        if not len(xyz):
            assert place.pose is None, (t, p)
            continue
        d = np.linalg.norm(xyz - p, axis=1)
        k = int(np.argmin(d))
        assert (place.target, place.level, place.pose) == owners[k], (t, p)
        assert place.distance == pytest.approx(d[k])
    return len(xyz)


@pytest.mark.parametrize("t", [0.5, *EVENT_TIMES, 2.5, 5.5, 7.5, 100.0])
def test_the_pose_index_as_of_t_is_the_nearest_alive_pose_of_an_inspected_target(
    mission: MissionStore, t: float
) -> None:
    _check(mission.at(t), mission, t)


def test_the_live_pose_index_after_inspection_and_pruning(mission: MissionStore) -> None:
    n = _check(mission, mission, None)
    # car-0: Level-0 (5 poses) and Level-2 (7), its Level-1 pruned; car-1: 5 + 6 poses less one
    assert n == 5 + 7 + 5 + 6 - 1


def test_the_pose_index_follows_a_commit(mission: MissionStore) -> None:
    """The live index is rebuilt after a commit: a newly inspected target's poses appear."""
    before = localise(mission, (30.0, 0.0, 0.7), snap_radius=math.inf)
    ring = _target(mission, "car-3", (30.0, 0.0), 9.0, 1)
    assert localise(mission, (30.0, 0.0, 0.7), snap_radius=math.inf).target == before.target
    with mission.transaction(t=10.0) as tx:
        tx.set_status("car-3", Status.INSPECTED, polygon=ring)
    assert localise(mission, (30.0, 0.0, 0.7), snap_radius=math.inf).target == "car-3"
    _check(mission, mission, None)
    _check(mission.at(9.5), mission, 9.5)
