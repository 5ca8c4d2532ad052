"""Fixtures of the notebook tests: a second two-car mission (another seed) for fleets, and a
short mission with an event log (phases, robot poses, recorded HP and VP routes)."""

from __future__ import annotations

import math
from pathlib import Path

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


def _phase(before: Phase, after: Phase, target: str | None = None) -> MissionEvent:
    return MissionEvent(after, "phase", target=target,
                        detail={"from": before.value, "to": after.value})


def _plan(planner: str, target: str | None, time_ms: float, length: float) -> MissionEvent:
    phase = Phase.TRAVEL if target else Phase.RETURN_TO_BASE
    return MissionEvent(phase, "plan", target=target,
                        detail={"planner": planner, "time_ms": time_ms, "length": length})


def build_short_mission(path: Path) -> MissionStore:
    """One car of the campus scenario (car-0 at (10, 0)) found, inspected from 8 view poses
    and returned from, written frame by frame with the events the mission loop logs (phase
    changes, registrations, plans, the operator's query) in the loop's detail format. Its HP
    routes are planned on the graph as it stood; its VP legs are (time, length) records."""
    store = MissionStore.create(path, agent=Agent(label="uav"), scenario="campus-two-cars",
                                params={"mission": {"seed": 0, "robot": "uav"}})
    car = (10.0, 0.0, 0.75)
    with store.transaction(t=4.0) as tx:
        cid = tx.add(Target("car-0", "car", car, 0.9, 30000, (320, 240)))
        tx.add(TargetEdge(store.agent, cid, EdgeKind.SYMBOLIC))
        tx.add(MissionEvent(Phase.EXPLORE_360, "register", target=cid,
                            detail={"robot": [0.0, 0.0, 1.0]}))
    with store.transaction(t=6.0) as tx:
        tx.add(_phase(Phase.EXPLORE_360, Phase.PRUNE_AND_RANK))
        tx.add(MissionEvent(Phase.PRUNE_AND_RANK, "select", target=cid))
    with store.transaction(t=7.0) as tx:
        tx.add(_phase(Phase.PRUNE_AND_RANK, Phase.TRAVEL, cid))
        tx.add(MissionEvent(Phase.TRAVEL, "arrived", detail={"robot": [7.0, 0.0, 1.0]}))
        tx.add(_plan("vp", cid, 41.5, 7.9))
    with store.transaction(t=12.0) as tx:
        tx.add(_phase(Phase.TRAVEL, Phase.INSPECT, cid))
        lid = tx.add(Level(cid, 0, (10.0, 0.0, 1.0)))
        tx.add(LevelEdge(cid, lid, EdgeKind.SYMBOLIC))
        tx.add(MissionEvent(Phase.INSPECT, "level_open", target=lid))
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
            previous = (pid, (x, y))
    with store.transaction(t=40.0) as tx:
        assert previous is not None
        tx.add(PoseEdge(previous[0], lid, weight=math.dist(previous[1], car[:2])))
        tx.set_status(cid, Status.INSPECTED, polygon=ring)
        tx.add(MissionEvent(Phase.INSPECT, "inspected", target=cid))
        tx.add(_phase(Phase.INSPECT, Phase.EXPLORE_LOCAL, cid))
    home = plan_route(store, [*ring[-1], 1.0], Terminal.base())
    with store.transaction(t=48.0) as tx:
        tx.add(_phase(Phase.EXPLORE_LOCAL, Phase.RETURN_TO_BASE))
        tx.add(_plan("hp", None, home.time_ms, home.length))
        tx.add(_plan("vp", None, 55.0, 4.1))
    query = "Visit door-4 in Level-0 of car-0"
    pose = store.local_graph(Layer.POSE, lid).children[4]
    visit = plan_route(store, [0.0, 0.0, 1.0], Terminal(cid, lid, pose))
    with store.transaction(t=60.0) as tx:
        tx.add(_phase(Phase.RETURN_TO_BASE, Phase.OPERATOR))
        tx.add(MissionEvent(Phase.OPERATOR, "query", detail={
            "statement": query, "terminal": {"target": cid, "level": lid, "pose": pose,
                                             "feature": None},
            "length": visit.length, "reached": True, "time_ms": visit.time_ms,
            "layers": {k.value: v for k, v in visit.by_layer().items()}, "vp": []}))
    with store.transaction(t=75.0) as tx:
        tx.add(MissionEvent(Phase.OPERATOR, "phase", detail={"from": "operator", "to": "done"}))
    return store


@pytest.fixture(scope="session")
def short_mission_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The short logged mission, written once."""
    path = tmp_path_factory.mktemp("short") / "mission"
    build_short_mission(path).close()
    return path
