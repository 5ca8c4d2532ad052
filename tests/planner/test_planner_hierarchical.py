"""Hierarchical planning: the paper's field queries, the cases of the issue, and an oracle."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from lsg_db import (
    EdgeKind,
    Layer,
    MissionStore,
    Status,
    UnknownNodeError,
    ValidationError,
    synthetic_lsg,
)
from planner import NoRouteError, Place, Terminal, localise, plan_route


def feature_pose(store: MissionStore, target: str, label: str) -> str:
    for pose in store.local_graph(Layer.POSE, f"{target}/Level-0").children:
        if label in store.local_graph(Layer.FEATURE, pose).labels:
            return pose
    raise AssertionError(label)


def last_pose(store: MissionStore, level: str) -> np.ndarray:
    g = store.local_graph(Layer.POSE, level)
    return g.pose_of(g.ids[-1])


def shape(route: object) -> dict[str, tuple[int, int]]:
    return {layer.value: (int(r["edges"]), int(r["order"]))
            for layer, r in route.by_layer().items()}  # type: ignore[attr-defined]


def test_paper_field_queries(two_car: MissionStore, feasible: Callable[..., None]) -> None:
    """The robot answers the paper's queries in sequence, each from where the last one ended."""
    t175 = two_car.at(175.0)  # car-1 inspected, car-0 only detected
    first = plan_route(t175, last_pose(two_car, "car-1/Level-0"), Terminal("car-0"))
    assert shape(first) == {"pose": (23, 23)}  # Table I: target and level layers Nil
    assert first.handover == "car-0" and first.handover_length > 0
    feasible(t175, first)

    robot = last_pose(two_car, "car-0/Level-0")  # end of the mission, at car-0
    queries = [
        ("Return to Base", Terminal.base(), {"target": (3, 3), "pose": (47, 47)}),
        # from the base: straight to car-1's nearest view pose, then around car-1
        ("Visit front-bumper-1 in Level-0 of car-1",
         Terminal("car-1", "car-1/Level-0", feature_pose(two_car, "car-1", "front-bumper-1")),
         {"pose": (23, 23)}),
        ("Visit front-right-door-1 in Level-0 of car-0",
         Terminal("car-0", "car-0/Level-0", feature_pose(two_car, "car-0", "front-right-door-1")),
         {"target": (3, 3), "pose": (47, 47)}),
        ("Visit tailgate-1 in Level-0 of car-1",
         Terminal("car-1", "car-1/Level-0", feature_pose(two_car, "car-1", "tailgate-1")),
         {"target": (3, 3), "pose": (47, 47)}),
    ]
    for name, terminal, expected in queries:
        route = plan_route(two_car, robot, terminal)
        assert shape(route) == expected, name
        feasible(two_car, route)
        for target_seg in (s for s in route.segments if s.layer is Layer.TARGET):
            assert target_seg.length == pytest.approx(9.798, abs=1e-3)
        assert route.table_row(name).startswith(name)
        if terminal.pose is not None:
            assert route.segments[-1].nodes[-1] == terminal.pose
            assert np.allclose(route.waypoints[-1],
                               two_car.local_graph(Layer.POSE, terminal.level).pose_of(
                                   terminal.pose))
        else:
            assert np.allclose(route.waypoints[-1],
                               two_car.local_graph(Layer.TARGET).pose_of("spot"))
        robot = route.waypoints[-1]


def test_route_json_shape(two_car: MissionStore) -> None:
    route = plan_route(two_car, last_pose(two_car, "car-0/Level-0"),
                       Terminal("car-1", "car-1/Level-0", "car-1/Level-0/pose-4"))
    data = route.to_json()
    assert set(data) >= {"length", "segments", "waypoints"}
    assert data["length"] == pytest.approx(sum(s["length"] for s in data["segments"]))
    assert all(len(w) == 7 for w in data["waypoints"])
    assert {s["layer"] for s in data["segments"]} == {"target", "pose"}


def test_localise(two_car: MissionStore) -> None:
    g = two_car.local_graph(Layer.POSE, "car-1/Level-0")
    at = localise(two_car, g.positions[5] + [0.2, 0.1, 0.0])
    assert (at.target, at.level, at.pose) == ("car-1", "car-1/Level-0", g.ids[5])
    away = localise(two_car, (-30.0, -30.0, 0.7))
    assert away.target is None and away.distance is not None and away.distance > 1.0


def test_robot_not_at_any_target_starts_from_the_agent(
    two_car: MissionStore, feasible: Callable[..., None]
) -> None:
    route = plan_route(two_car, (0.0, 0.0, 0.7),
                       Terminal("car-1", "car-1/Level-0", "car-1/Level-0/pose-12"))
    assert [s.layer for s in route.segments] == [Layer.POSE]
    entry = route.segments[0].nodes[0]
    g = two_car.local_graph(Layer.POSE, "car-1/Level-0")
    nearest = g.ids[1 + int(np.argmin(np.linalg.norm(g.positions[1:] - [0, 0, 0.7], axis=1)))]
    assert entry == nearest
    feasible(two_car, route)


def test_terminal_is_the_current_target(two_car: MissionStore) -> None:
    robot = two_car.local_graph(Layer.POSE, "car-1/Level-0").pose_of("car-1/Level-0/pose-2")
    route = plan_route(two_car, robot, Terminal("car-1", "car-1/Level-0", "car-1/Level-0/pose-9"))
    assert [s.layer for s in route.segments] == [Layer.POSE]
    assert route.segments[0].nodes[0] == "car-1/Level-0/pose-2"
    assert route.segments[0].nodes[-1] == "car-1/Level-0/pose-9"
    assert plan_route(two_car, robot, Terminal("car-1")).segments == ()


def test_bad_terminals(two_car: MissionStore) -> None:
    robot = last_pose(two_car, "car-0/Level-0")
    with pytest.raises(UnknownNodeError):
        plan_route(two_car, robot, Terminal("truck-0"))  # pruned
    with pytest.raises(ValidationError, match="not a level of"):
        plan_route(two_car, robot, Terminal("car-1", "car-0/Level-0"))
    with pytest.raises(ValidationError, match="not a view pose of"):
        plan_route(two_car, robot, Terminal("car-1", "car-1/Level-0", "car-0/Level-0/pose-1"))
    with pytest.raises(ValidationError):
        plan_route(two_car, (np.nan, 0, 0), Terminal("car-1"))


@pytest.mark.parametrize("random_lsg", range(12), indirect=True)
def test_routes_are_feasible_and_shortest_per_layer(
    random_lsg: MissionStore, feasible: Callable[..., None]
) -> None:
    """Oracle: on random LSGs, every route is feasible, its landmark route is the shortest over
    all simple paths of the Target graph, each local segment equals networkx's shortest path over
    the same local graph without the parent as a shortcut, and hand-overs use nearest poses."""
    store = random_lsg
    targets = store.local_graph(Layer.TARGET)
    tgraph = nx.Graph()
    for u, v, kind, w in targets.edges():
        if kind is EdgeKind.TRAVERSAL:
            tgraph.add_edge(u, v, weight=w)
    rng = np.random.default_rng(0)
    names = list(targets.children)
    for source, goal in itertools.permutations(names, 2):
        levels = store.local_graph(Layer.LEVEL, source).children
        level = levels[int(rng.integers(len(levels)))]
        poses = store.local_graph(Layer.POSE, level).children
        start = store.local_graph(Layer.POSE, level).pose_of(poses[int(rng.integers(len(poses)))])
        goal_levels = store.local_graph(Layer.LEVEL, goal).children
        goal_level = goal_levels[-1]
        goal_pose = store.local_graph(Layer.POSE, goal_level).children[0]
        route = plan_route(store, start, Terminal(goal, goal_level, goal_pose))
        feasible(store, route)
        best = min(nx.path_weight(tgraph, p, "weight")
                   for p in nx.all_simple_paths(tgraph, source, goal))
        target_seg = [s for s in route.segments if s.layer is Layer.TARGET]
        assert len(target_seg) == 1 and target_seg[0].length == pytest.approx(best)
        for seg in route.segments:
            if seg.layer is Layer.TARGET:
                continue
            g = store.local_graph(seg.layer, seg.parent)
            local = nx.Graph()
            for u, v, _kind, w in g.edges():
                if w is not None:
                    local.add_edge(u, v, weight=w)
            ends = {seg.nodes[0], seg.nodes[-1]}
            if g.parent not in ends and g.parent in local:
                local.remove_node(g.parent)
            expected = nx.dijkstra_path_length(local, seg.nodes[0], seg.nodes[-1])
            assert seg.length == pytest.approx(expected)
        assert route.segments[-1].nodes[-1] == goal_pose


def test_unlinked_targets_raise_no_route(
    tmp_path: Path, random_lsg_builder: Callable[[Path, int], MissionStore]
) -> None:
    lsg = random_lsg_builder(tmp_path / "unlinked", 3)
    try:
        with lsg.transaction(t=lsg.t_last + 1) as tx:
            from lsg_db import Level, LevelEdge, Pose, PoseEdge, Target, TargetEdge

            tx.add(Target("car-9", "car", (200, 200, 0.75), 0.9, 100, (640, 480)))
            tx.add(TargetEdge("agent", "car-9", EdgeKind.SYMBOLIC))
            tx.add(Level("car-9", 0, (200, 200, 0.7)))
            tx.add(LevelEdge("car-9", "car-9/Level-0", EdgeKind.SYMBOLIC))
            for j, (x, y) in enumerate(((197, 200), (200, 197), (203, 200))):
                tx.add(Pose("car-9/Level-0", j, (x, y, 0.7, 0, 0, 0, 1)))
                tx.add(PoseEdge(f"car-9/Level-0/pose-{j - 1}" if j else "car-9/Level-0",
                                f"car-9/Level-0/pose-{j}"))
            tx.set_status("car-9", Status.INSPECTED, polygon=[(197, 200), (200, 197), (203, 200)])
        robot = lsg.local_graph(Layer.POSE, "car-0/Level-0").pose_of("car-0/Level-0/pose-0")
        with pytest.raises(NoRouteError) as info:
            plan_route(lsg, robot, Terminal("car-9"))
        assert info.value.layer is Layer.TARGET and info.value.target == "car-9"
        assert "traversal" in str(info.value)
    finally:
        lsg.close()


@pytest.mark.parametrize("random_lsg", [4], indirect=True)
def test_changing_level_within_a_target(random_lsg: MissionStore,
                                        feasible: Callable[..., None]) -> None:
    store = random_lsg
    target = next(t for t in store.local_graph(Layer.TARGET).children
                  if store.local_graph(Layer.LEVEL, t).order >= 3)
    level0, level1 = store.local_graph(Layer.LEVEL, target).children[:2]
    robot_pose = store.local_graph(Layer.POSE, level1).children[-1]
    robot = store.local_graph(Layer.POSE, level1).pose_of(robot_pose)
    goal = store.local_graph(Layer.POSE, level0).children[0]
    route = plan_route(store, robot, Terminal(target, level0, goal))
    assert [(s.layer, s.parent) for s in route.segments] == [
        (Layer.POSE, level1), (Layer.LEVEL, target), (Layer.POSE, level0)]
    assert route.segments[0].nodes[-1] == level1 and route.segments[2].nodes[0] == level0
    feasible(store, route)


def test_place_can_be_given_directly(two_car: MissionStore) -> None:
    g = two_car.local_graph(Layer.POSE, "car-1/Level-0")
    place = Place(tuple(g.positions[3]), "car-1", "car-1/Level-0", g.ids[3])  # type: ignore[arg-type]
    route = plan_route(two_car, place, Terminal("car-1", pose=g.ids[6]))
    assert route.segments[0].nodes == tuple(g.ids[3:7])


@pytest.mark.parametrize("random_lsg", [1, 2], indirect=True)
def test_lazy_landmarks_plan_only_the_ends(random_lsg: MissionStore) -> None:
    store = random_lsg
    names = list(store.local_graph(Layer.TARGET).children)
    for source, goal in itertools.permutations(names, 2):
        start = store.local_graph(Layer.POSE, f"{source}/Level-0").poses[1]
        full = plan_route(store, start, Terminal(goal))
        lazy = plan_route(store, start, Terminal(goal), expand_landmarks=False)
        assert lazy.landmarks == full.landmarks
        crossed = {store.parent_of(s.parent) for s in lazy.segments if s.layer is Layer.POSE}
        assert crossed <= {source, goal}
        if len(full.landmarks) > 2:
            assert len(lazy.segments) < len(full.segments)


@pytest.mark.parametrize("random_lsg", range(4), indirect=True)
def test_localise_finds_the_nearest_pose_of_any_inspected_target(random_lsg: MissionStore) -> None:
    """Against brute force over every view pose of every inspected target's every level."""
    store = random_lsg
    points, owners = [], []
    for target in store.local_graph(Layer.TARGET).children:
        if store.status(target) is not Status.INSPECTED:
            continue
        for level in store.local_graph(Layer.LEVEL, target).children:
            g = store.local_graph(Layer.POSE, level)
            for pose in g.children:
                points.append(g.position_of(pose))
                owners.append((target, level, pose))
    xyz = np.array(points)
    rng = np.random.default_rng(1)
    probes = [xyz[k] + rng.normal(0, 0.3, 3) for k in rng.integers(len(xyz), size=25)]
    probes += [rng.uniform(-60, 60, 3) for _ in range(10)]
    for p in probes:
        d = np.linalg.norm(xyz - p, axis=1)
        k = int(np.argmin(d))
        place = localise(store, p, snap_radius=1.0)
        if d[k] <= 1.0:
            assert (place.target, place.level, place.pose) == owners[k]
            assert place.distance == pytest.approx(d[k])
        else:
            assert place.pose is None and place.distance == pytest.approx(d[k])


def test_new_and_repeated_questions_get_the_routes_of_a_fresh_store(tmp_path: Path) -> None:
    """The landmark crossings kept for later questions change no answer. On a 4×4 grid of
    targets (inner ones have four neighbours, so one entry pose leads to several exits), every
    route asked in one order, then again, and in the reverse order on a second open of the
    mission (other kept crossings at each question) is the same; and every hand-over leaves at
    the Level-0 pose nearest the next landmark and enters at the pose nearest that exit (brute
    force over the poses)."""
    store = synthetic_lsg(tmp_path / "grid", 16, levels=2, poses=8, features=1)
    targets = store.local_graph(Layer.TARGET)
    questions = []
    for a, b in itertools.permutations(range(16), 2):
        start = last_pose(store, f"car-{a}/Level-1")
        goal_level = f"car-{b}/Level-0"
        questions.append((start, Terminal(f"car-{b}", goal_level, f"{goal_level}/pose-3")))

    def answer(route: object) -> list[tuple[str, str, tuple[str, ...], float]]:
        return [(s.layer.value, s.parent, s.nodes, round(s.length, 9))
                for s in route.segments]  # type: ignore[attr-defined]

    routes = [plan_route(store, s, t) for s, t in questions]
    forward = [answer(r) for r in routes]
    again = [answer(plan_route(store, s, t)) for s, t in questions]
    crossings = 0
    for route in routes:
        poses = [s for s in route.segments if s.layer is Layer.POSE]
        for x, y in itertools.pairwise(poses):
            tx, ty = store.parent_of(x.parent), store.parent_of(y.parent)
            if tx == ty:
                continue
            gx = store.local_graph(Layer.POSE, x.parent)
            gy = store.local_graph(Layer.POSE, y.parent)
            toward = targets.position_of(ty)  # type: ignore[arg-type]
            exit_pose = min(gx.children, key=lambda p: np.linalg.norm(gx.position_of(p) - toward))
            here = gx.position_of(exit_pose)
            entry = min(gy.children, key=lambda p: np.linalg.norm(gy.position_of(p) - here))
            assert (x.nodes[-1], y.nodes[0]) == (exit_pose, entry)
            crossings += 1
    assert crossings > len(questions)  # most routes cross intermediate landmarks
    path = store.path
    store.close()
    other = MissionStore.open(path, read_only=True)
    try:
        backward = [answer(plan_route(other, s, t)) for s, t in reversed(questions)]
    finally:
        other.close()
    assert forward == again == backward[::-1]
