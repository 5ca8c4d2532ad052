"""The analysis functions the notebooks draw from, against the missions' own facts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from adapters.analysis import (
    PAPER_QUERIES,
    end_position,
    map_layers,
    open_mission,
    phase_at,
    phase_spans,
    recorded_plans,
    scenario_of,
    table_one,
    trajectory,
)
from lsg_db import Layer, MissionNotFoundError, Phase, Status


def test_phase_spans_follow_the_event_log(short_mission_path: Path) -> None:
    with open_mission(short_mission_path) as store:
        spans = phase_spans(store)
        assert [(s.phase, s.start, s.end) for s in spans] == [
            (Phase.EXPLORE_360, 0.0, 6.0), (Phase.PRUNE_AND_RANK, 6.0, 7.0),
            (Phase.TRAVEL, 7.0, 12.0), (Phase.INSPECT, 12.0, 40.0),
            (Phase.EXPLORE_LOCAL, 40.0, 48.0), (Phase.RETURN_TO_BASE, 48.0, 60.0),
            (Phase.OPERATOR, 60.0, 75.0)]
        assert phase_at(spans, np.array([-1.0, 0.0, 39.9, 40.0, 99.0])) == [
            None, Phase.EXPLORE_360, Phase.INSPECT, Phase.EXPLORE_LOCAL, Phase.OPERATOR]


def test_no_events_no_phases(two_car_path: Path) -> None:
    with open_mission(two_car_path) as store:
        assert phase_spans(store) == []


def test_trajectory_is_the_start_the_view_poses_and_the_logged_poses(
        short_mission_path: Path) -> None:
    with open_mission(short_mission_path) as store:
        path = trajectory(store)
        assert list(path.t) == sorted(path.t)
        assert len(path.t) == 1 + 8 + 2  # agent, view poses, events with a robot pose
        poses = [v for v in path.view_pose if v is not None]
        assert poses == [f"car-0/Level-0/pose-{i}" for i in range(8)]
        ring = path.positions[[i for i, v in enumerate(path.view_pose) if v]]
        assert np.allclose(np.hypot(ring[:, 0] - 10.0, ring[:, 1]), 3.0)
        by_hand = sum(math.dist(a, b) for a, b in zip(path.positions, path.positions[1:],
                                                      strict=False))
        assert path.length == pytest.approx(by_hand)


def test_map_layers_count_what_the_store_counts(two_car_path: Path) -> None:
    with open_mission(two_car_path) as store:
        layers = map_layers(store)
        assert layers.status_counts() == {Status.DETECTED: 0, Status.INSPECTED: 2,
                                          Status.PRUNED: 1}
        assert len(layers.poses) == 45 and len(layers.features) == 157
        polygons = {t["id"]: t["polygon"] for t in layers.targets}
        assert polygons["truck-0"] is None and len(polygons["car-1"]) >= 3


def test_scenario_only_for_simulated_missions(two_car_path: Path,
                                              short_mission_path: Path) -> None:
    with open_mission(two_car_path) as store:
        assert scenario_of(store) is None  # the field example is not a simulation
    with open_mission(short_mission_path) as store:
        world = scenario_of(store)
        assert world is not None and world.name == "campus-two-cars"
        assert any(o.name == "building-0" for o in world.obstacles)


def test_table_one_on_the_two_car_mission_matches_the_papers_graph(two_car_path: Path) -> None:
    with open_mission(two_car_path) as store:
        plans = table_one(store, repeats=1)
    assert [p.query for p in plans] == list(PAPER_QUERIES)
    assert all(p.source == "planned" for p in plans)
    door = plans[2].layers[Layer.TARGET]  # car-1 -> car-0 over the traversal edge
    assert door.length == pytest.approx(9.798, abs=1e-3) and door.edges_nodes == "3/3"
    assert plans[1].layers[Layer.POSE].order in (23, 24)  # car-1's pose graph, one graph


def test_table_one_recorded_operator_routes_first(short_mission_path: Path) -> None:
    with open_mission(short_mission_path) as store:
        plans = table_one(store, repeats=1)
        assert [(p.query, p.source, p.t) for p in plans] == [
            ("Visit door-4 in Level-0 of car-0", "events", 60.0),
            ("Return to Base", "planned", None),
            ("Visit door-4 in Level-0 of car-0", "planned", None)]
        # the recorded route is the one the loop logged: one pose graph of 9 nodes, 9 edges
        assert plans[0].layers[Layer.POSE].edges_nodes == "9/9"
        # the robot ended at the query's terminal pose, so planning home starts there
        assert end_position(store)[:2] == pytest.approx([13.0, 0.0], abs=1e-9)
        every = recorded_plans(store, phase=None, planner=None)
        assert sorted((p.detail["phase"], p.detail["planner"]) for p in every) == [
            ("operator", "hp"), ("return_to_base", "hp"), ("return_to_base", "vp"),
            ("travel", "vp")]
        vp = [p for p in every if p.detail["planner"] == "vp"]
        assert sorted((p.total_ms, p.length) for p in vp) == [(41.5, 7.9), (55.0, 4.1)]


def test_default_mission_missing_is_a_clear_error(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("LSG_MISSION", raising=False)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MissionNotFoundError, match=r"\$LSG_MISSION is not set and the default "
                                                   r"missions/small-city does not exist"):
        open_mission()
