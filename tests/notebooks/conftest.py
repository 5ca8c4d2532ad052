"""Fixtures of the notebook tests: a second two-car mission (another seed) for fleets, and a
short mission with an event log (phases, robot poses, recorded HP and VP routes)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lsg_db import (
    Agent,
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    Level,
    LevelEdge,
    MissionEvent,
    MissionStore,
    Phase,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
    build_two_car_example,
)
from planner import Terminal, plan_route


@pytest.fixture(scope="session")
def second_mission_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A two-car mission with another seed and mission id, written once."""
    path = tmp_path_factory.mktemp("two-car-b") / "mission"
    build_two_car_example(path, seed=3).close()
    return path


def _hp(route: Any) -> dict[str, Any]:
    return {"time_ms": route.time_ms, "length": route.length,
            "layers": {k.value: v for k, v in route.by_layer().items()}}


def build_short_mission(path: Path) -> MissionStore:
    """One car of the campus scenario (car-0 at (10, 0)) found, inspected from 8 view poses
    and returned from, logged frame by frame with the loop's events; the HP routes it records
    are planned on the graph as it stood, the VP legs are the loop's (time, length) records."""
    store = MissionStore.create(path, agent=Agent(label="uav"), scenario="campus-two-cars",
                                params={"seed": 0, "robot": "uav"})
    car = (10.0, 0.0, 0.75)
    with store.transaction(t=0.0) as tx:
        tx.add(MissionEvent(Phase.EXPLORE_360, "phase", detail={"robot": [0.0, 0.0, 1.0]}))
    with store.transaction(t=4.0) as tx:
        cid = tx.add(Target("car-0", "car", car, 0.9, 30000, (320, 240)))
        tx.add(TargetEdge(store.agent, cid, EdgeKind.SYMBOLIC))
        tx.add(MissionEvent(Phase.EXPLORE_360, "register", target=cid,
                            detail={"robot": [0.0, 0.0, 1.0]}))
    with store.transaction(t=6.0) as tx:
        tx.add(MissionEvent(Phase.PRUNE_AND_RANK, "rank", target=cid))
    with store.transaction(t=7.0) as tx:
        tx.add(MissionEvent(Phase.TRAVEL, "travel", target=cid,
                            detail={"to": cid, "vp": [{"time_ms": 41.5, "length": 7.9}],
                                    "robot": [7.0, 0.0, 1.0]}))
    with store.transaction(t=12.0) as tx:
        lid = tx.add(Level(cid, 0, (10.0, 0.0, 1.0)))
        tx.add(LevelEdge(cid, lid, EdgeKind.SYMBOLIC))
        tx.add(MissionEvent(Phase.INSPECT, "level", target=lid))
    rng = np.random.default_rng(0)
    ring = []
    previous = None
    for i in range(8):
        a = math.pi + i * math.pi / 4
        x, y = car[0] + 3.0 * math.cos(a), car[1] + 3.0 * math.sin(a)
        yaw = a + math.pi
        ring.append((x, y))
        with store.transaction(t=14.0 + 3 * i) as tx:
            image = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
            pid = tx.add(Pose(lid, i, (x, y, 1.0, 0.0, 0.0, math.sin(yaw / 2),
                                       math.cos(yaw / 2)), image=image))
            if previous is None:
                tx.add(PoseEdge(lid, pid, weight=math.dist((x, y), car[:2])))
            else:
                tx.add(PoseEdge(previous[0], pid, weight=math.dist(previous[1], (x, y))))
            fid = tx.add(Feature(pid, f"door-{i}", "door", (car[0] + 0.9 * math.cos(a),
                                                         car[1] + 0.9 * math.sin(a), 0.8),
                                 0.8, 900))
            tx.add(FeatureEdge(pid, fid, EdgeKind.SYMBOLIC))
            tx.add(MissionEvent(Phase.INSPECT, "pose", target=pid))
            previous = (pid, (x, y))
    with store.transaction(t=40.0) as tx:
        assert previous is not None
        tx.add(PoseEdge(previous[0], lid, weight=math.dist(previous[1], car[:2])))
        tx.set_status(cid, Status.INSPECTED, polygon=ring)
        tx.add(MissionEvent(Phase.EXPLORE_LOCAL, "phase", target=cid))
    home = plan_route(store, [*ring[-1], 1.0], Terminal.base())
    with store.transaction(t=48.0) as tx:
        tx.add(MissionEvent(Phase.RETURN_TO_BASE, "travel",
                            detail={"to": "base", "hp": _hp(home),
                                    "vp": [{"time_ms": 55.0, "length": 4.1}]}))
    query = "Visit door-4 in Level-0 of car-0"
    pose = store.local_graph(Layer.POSE, lid).children[4]
    visit = plan_route(store, [0.0, 0.0, 1.0], Terminal(cid, lid, pose))
    with store.transaction(t=60.0) as tx:
        tx.add(MissionEvent(Phase.OPERATOR, "query", target=pose,
                            detail={"query": query, "hp": _hp(visit),
                                    "robot": [0.0, 0.0, 1.0]}))
    with store.transaction(t=75.0) as tx:
        tx.add(MissionEvent(Phase.OPERATOR, "done", detail={"robot": visit.waypoints[-1].tolist()}))
    return store


@pytest.fixture(scope="session")
def short_mission_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The short logged mission, written once."""
    path = tmp_path_factory.mktemp("short") / "mission"
    build_short_mission(path).close()
    return path
