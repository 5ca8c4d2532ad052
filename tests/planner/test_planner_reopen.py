"""Caches live with the graph they were derived from: a mission planned on, closed, grown
(a new inspected target with its view poses and a feature) and reopened plans and resolves on
the grown graph. Checked against references built here from the graph's own nodes and edges:
a brute-force nearest pose and networkx shortest paths, never the planner's helpers."""

from __future__ import annotations

import math
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

import dsl
from lsg_db import (
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    Level,
    LevelEdge,
    LSGView,
    MissionStore,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
    Terminal,
)
from planner import Route, localise, plan_route

RING = 8


def add_inspected_target(store: MissionStore, label: str, centre: tuple[float, float],
                         t: float, *, linked_to: str | None) -> None:
    """One inspected car with a Level-0 ring of view poses, a feature seen from pose-2, and a
    traversal edge to ``linked_to``."""
    cx, cy = centre
    level = f"{label}/Level-0"
    ring = []
    with store.transaction(t=t) as tx:
        tx.add(Target(label, "car", (cx, cy, 0.75), 0.9, 1000, (640, 480)))
        tx.add(TargetEdge(store.agent, label, EdgeKind.SYMBOLIC))
    with store.transaction(t=t + 1) as tx:
        tx.add(Level(label, 0, (cx, cy, 0.7)))
        tx.add(LevelEdge(label, level, EdgeKind.SYMBOLIC))
        for j in range(RING):
            a = 2 * math.pi * j / RING
            x, y = cx + 3.5 * math.cos(a), cy + 3.5 * math.sin(a)
            yaw = math.atan2(cy - y, cx - x)
            tx.add(Pose(level, j, (x, y, 0.7, 0, 0, math.sin(yaw / 2), math.cos(yaw / 2))))
            tx.add(PoseEdge(f"{level}/pose-{j - 1}" if j else level, f"{level}/pose-{j}"))
            ring.append((x, y))
        tx.add(PoseEdge(level, f"{level}/pose-{RING - 1}"))
        pose = f"{level}/pose-2"
        tx.add(Feature(pose, f"{label}-hood-0", "hood", (cx, cy + 1, 1.0), 0.9, 300))
        tx.add(FeatureEdge(pose, f"{pose}/{label}-hood-0", EdgeKind.SYMBOLIC))
    with store.transaction(t=t + 2) as tx:
        tx.set_status(label, Status.INSPECTED, polygon=ring)
        if linked_to is not None:
            tx.add(TargetEdge(linked_to, label, EdgeKind.TRAVERSAL))


def brute_nearest_pose(view: LSGView, point: np.ndarray) -> str:
    best, best_d = "", math.inf
    for target in view.targets(Status.INSPECTED):
        for level in view.local_graph(Layer.LEVEL, target).children:
            g = view.local_graph(Layer.POSE, level)
            for node, pos in zip(g.ids[1:], g.positions[1:], strict=True):
                d = float(np.linalg.norm(pos - point))
                if d < best_d:
                    best, best_d = node, d
    return best


def reference_length(view: LSGView, layer: Layer, parent: str, a: str, b: str) -> float:
    g = view.local_graph(layer, parent)
    ref = nx.Graph()
    ref.add_nodes_from(g.ids)
    ref.add_weighted_edges_from((u, v, w) for u, v, k, w in g.edges()
                                if w is not None and k is not EdgeKind.SYMBOLIC)
    if layer is not Layer.TARGET and parent not in (a, b):
        ref.remove_node(parent)  # a local graph's parent is no shortcut
    return float(nx.shortest_path_length(ref, a, b, weight="weight"))


def check_against_references(view: LSGView, route: Route) -> None:
    for seg in route.segments:
        assert seg.length == pytest.approx(
            reference_length(view, seg.layer, seg.parent, seg.nodes[0], seg.nodes[-1]))


def test_a_reopened_grown_mission_plans_on_its_new_poses(tmp_path: Path) -> None:
    path = tmp_path / "grown"
    store = MissionStore.create(path)
    add_inspected_target(store, "car-0", (0.0, 0.0), 1.0, linked_to=None)
    add_inspected_target(store, "car-1", (12.0, 0.0), 10.0, linked_to="car-0")
    store.close()

    t = 20.0
    for round_ in range(2, 6):  # several close/grow/reopen cycles, each planned on first
        store = MissionStore.open(path, read_only=True)
        first = plan_route(store, store.local_graph(Layer.POSE, "car-0/Level-0").positions[1],
                           Terminal("car-1"))  # fills the pose index and hand-over memos
        assert first.landmarks == ("car-0", "car-1")
        session = dsl.Session(store)
        session.run("visit car-1-hood-0")  # fills the label index
        store.close()

        new = f"car-{round_}"
        centre = (12.0 * round_, 10.0 * (round_ % 2))
        store = MissionStore.open(path)
        add_inspected_target(store, new, centre, t, linked_to=f"car-{round_ - 1}")
        store.close()
        t += 10

        store = MissionStore.open(path, read_only=True)
        try:
            start = store.local_graph(Layer.POSE, f"{new}/Level-0").position_of(
                f"{new}/Level-0/pose-4") + np.array([0.3, 0.0, 0.0])
            assert localise(store, start).pose == brute_nearest_pose(store, start)
            assert localise(store, start).pose == f"{new}/Level-0/pose-4"
            route = plan_route(store, start, Terminal("car-0"))
            chain = [f"car-{k}" for k in range(round_, 1, -1)] + ["car-1", "car-0"]
            assert route.landmarks == tuple(dict.fromkeys(chain))
            assert route.start.target == new
            assert route.segments[0].parent == f"{new}/Level-0"
            assert route.segments[0].nodes[0] == f"{new}/Level-0/pose-4"
            targets = [s for s in route.segments if s.layer is Layer.TARGET]
            assert targets and targets[0].nodes == route.landmarks
            check_against_references(store, route)
            # the resolver sees the new target's feature too
            found = dsl.Session(store).run(f"visit {new}-hood-0")
            assert isinstance(found, dsl.TerminalResult)
            assert found.terminal == Terminal(new, f"{new}/Level-0", f"{new}/Level-0/pose-2",
                                              f"{new}/Level-0/pose-2/{new}-hood-0")
        finally:
            store.close()


def test_a_commit_in_the_same_process_is_planned_on(tmp_path: Path) -> None:
    """Without closing: the live view's caches go stale at the commit and are rebuilt."""
    store = MissionStore.create(tmp_path / "live")
    try:
        add_inspected_target(store, "car-0", (0.0, 0.0), 1.0, linked_to=None)
        plan_route(store, store.local_graph(Layer.POSE, "car-0/Level-0").positions[1],
                   Terminal("car-0", pose="car-0/Level-0/pose-5"))
        assert dsl.Session(store).run("count targets").rows == ({"count": 1},)  # type: ignore[union-attr]
        add_inspected_target(store, "car-1", (20.0, 0.0), 10.0, linked_to="car-0")
        start = store.local_graph(Layer.POSE, "car-1/Level-0").positions[3]
        assert localise(store, start).pose == brute_nearest_pose(store, start)
        route = plan_route(store, start, Terminal("car-0", pose="car-0/Level-0/pose-5"))
        assert route.landmarks == ("car-1", "car-0")
        check_against_references(store, route)
    finally:
        store.close()
