"""Landmark routes under the anchor-distance bound, against networkx; and the fast path of
``plan_route`` (the common question, in batch numbers over the kept search space) against the
per-graph way.

The bound must never exceed the true distance to the goal (else A* may return a longer route)
and must be consistent (else A*'s closed set may keep a longer path to a node): both are
checked against networkx's all-pairs distances on random Target graphs with parallel edges of
different lengths, zero-length edges, symbolic edges, self-loops and several components.
"""

from __future__ import annotations

import itertools
import math
import random
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from lsg_db import (
    EdgeKind,
    Layer,
    LocalGraph,
    LSGError,
    Status,
    Terminal,
    UnknownNodeError,
    ValidationError,
    synthetic_lsg,
)
from planner import plan_route
from planner._bounds import TargetBounds
from planner._search import search_space
from planner._space_route import plan_in_space, robot_index

from .test_batched_planning import assert_same_route

KINDS = (EdgeKind.TRAVERSAL, EdgeKind.WEIGHTED, EdgeKind.SYMBOLIC)


def random_target_graph(seed: int, n: int) -> LocalGraph:
    """An agent (node 0, only symbolic edges) and ``n`` targets on a jittered grid: grid
    edges, some of them twice with another length, a few long chords, zero-length edges
    between targets placed on top of each other, self-loops, and a cut-off corner."""
    rng = random.Random(seed)
    side = max(2, int(math.sqrt(n)))
    xy = [(0.0, 0.0)] + [((k % side) * 10 + rng.uniform(-2, 2), (k // side) * 10 +
                          rng.uniform(-2, 2)) for k in range(n)]
    dup = rng.randrange(1, n + 1)
    twin = rng.randrange(1, n + 1)
    xy[twin] = xy[dup]  # two targets at the same place
    edges: list[tuple[int, int, EdgeKind, float]] = []

    def length(a: int, b: int, stretch: float = 1.0) -> float:
        return stretch * math.dist(xy[a], xy[b])

    cut = {n} if n > 4 else set()  # the last target: in a component of its own
    for k in range(n):
        i = k + 1
        for j in (i + 1 if (k + 1) % side else None, i + side if k + side < n else None):
            if j is None or i in cut or j in cut:
                continue
            edges.append((i, j, rng.choice(KINDS[:2]), length(i, j, rng.uniform(1.0, 1.3))))
            if rng.random() < 0.2:  # a parallel edge, shorter or longer
                edges.append((j, i, EdgeKind.TRAVERSAL, length(i, j, rng.uniform(1.0, 1.5))))
    for _ in range(max(1, n // 10)):
        a, b = rng.sample(range(1, n + 1), 2)
        if a not in cut and b not in cut:
            edges.append((a, b, EdgeKind.WEIGHTED, length(a, b, rng.uniform(1.0, 2.0))))
    edges.append((dup, twin, EdgeKind.TRAVERSAL, 0.0))
    edges.append((1, 1, EdgeKind.TRAVERSAL, 3.0))
    for k in range(1, n + 1):
        edges.append((0, k, EdgeKind.SYMBOLIC, math.nan))
    rng.shuffle(edges)
    ids = ("spot", *(f"car-{k}" for k in range(n)))
    return LocalGraph(
        Layer.TARGET, "spot", ids, ("spot", *ids[1:]),
        np.array([(x, y, 0.75) for x, y in xy]), np.full((n + 1, 4), np.nan),
        np.array([(a, b) for a, b, _, _ in edges], dtype=np.int64),
        tuple(kind for _, _, kind, _ in edges), np.array([w for _, _, _, w in edges]),
        index={x: i for i, x in enumerate(ids)})


def networkx_graph(g: LocalGraph) -> nx.Graph:
    out = nx.Graph()
    out.add_nodes_from(range(1, g.order))  # the agent is never passed through
    for (a, b), kind, w in zip(g.edge_index.tolist(), g.edge_kind, g.edge_weight.tolist(),
                               strict=True):
        if kind is EdgeKind.SYMBOLIC or 0 in (a, b):
            continue
        if not out.has_edge(a, b) or out[a][b]["weight"] > w:
            out.add_edge(a, b, weight=w)
    return out


@pytest.mark.parametrize(("seed", "n"), [(0, 80), (1, 100), (2, 150), (3, 400)])
def test_the_bound_is_a_consistent_lower_bound(seed: int, n: int) -> None:
    g = random_target_graph(seed, n)
    bounds = TargetBounds(g)
    assert bounds.anchors and 0 not in bounds.anchors
    ref = networkx_graph(g)
    far = dict(nx.all_pairs_dijkstra_path_length(ref))
    rng = random.Random(seed)
    for t in rng.sample(range(1, g.order), 12):
        h = bounds.to(t)
        assert h is not None  # these graphs are all above the size searched without one
        for v in range(1, g.order):
            if t in far[v]:
                assert h[v] <= far[v][t] + 1e-9, (v, t)
        for a, b, w in ref.edges(data="weight"):
            assert abs(h[a] - h[b]) <= w + 1e-9, (a, b, t)


@pytest.mark.parametrize(("seed", "n"), [(4, 100), (5, 300)])
def test_landmark_routes_are_networkx_shortest_paths(seed: int, n: int, tmp_path: Path,
                                                    kernel: str) -> None:
    from planner._bounds import target_route

    g = random_target_graph(seed, n)
    ref = networkx_graph(g)

    class View:  # what target_route reads of a view: its Target graph, kept derived values
        def __init__(self) -> None:
            self.kept: dict[str, object] = {}

        def local_graph(self, layer: Layer) -> LocalGraph:
            assert layer is Layer.TARGET
            return g

        def derived(self, name: str, build: object) -> object:
            if name not in self.kept:
                self.kept[name] = build(self)  # type: ignore[operator]
            return self.kept[name]

    view = View()
    rng = random.Random(seed)
    for _ in range(60):
        a, b = rng.randrange(1, g.order), rng.randrange(1, g.order)
        found = target_route(view, g.neighbours, a, b)  # type: ignore[arg-type]
        if not nx.has_path(ref, a, b):
            assert found is None
            continue
        assert found is not None
        path, length = found
        assert path[0] == a and path[-1] == b and 0 not in path
        assert length == pytest.approx(nx.dijkstra_path_length(ref, a, b), abs=1e-9)
        walked = sum(ref[x][y]["weight"] for x, y in itertools.pairwise(path))
        assert walked == pytest.approx(length, abs=1e-9)


def test_the_fast_path_answers_the_common_question_as_the_per_graph_way(
        tmp_path: Path, kernel: str) -> None:
    """A robot at a view pose, the goal at another inspected target (its Level-0, another
    level, a view pose): the fast path gives a route (it is not silently skipped), and it is
    the route of plan_route(batched=False) in every segment."""
    store = synthetic_lsg(tmp_path / "grid", 100, levels=3, poses=12, features=0, seed=9,
                          spacing=12.0)
    try:
        space = search_space(store)
        poses = store.layer_nodes(Layer.POSE)
        targets = [t for t in store.targets() if store.status(t) is Status.INSPECTED]
        rng = random.Random(9)
        asked = 0
        for _ in range(40):
            k = rng.randrange(len(poses))
            start = np.concatenate([poses.positions[k], poses.orientations[k]])
            goal = rng.choice(targets)
            levels = store.local_graph(Layer.LEVEL, goal).children
            level = rng.choice(levels)
            pose = rng.choice(store.local_graph(Layer.POSE, level).children)
            for terminal in (Terminal(goal), Terminal(goal, level), Terminal(goal, level, pose)):
                place = plan_route(store, start, terminal, batched=False).start
                if place.target == goal:
                    continue
                robot = robot_index(space, place)
                assert robot is not None
                fast = plan_in_space(store, space, place, robot, terminal)
                assert fast is not None
                slow = plan_route(store, start, terminal, batched=False)
                assert_same_route(fast, slow)  # segment by segment (ties aside)
                assert [(seg.nodes[0], seg.nodes[-1]) for seg in fast.segments] == \
                    [(seg.nodes[0], seg.nodes[-1]) for seg in slow.segments]
                # the waypoints: the poses of the view poses walked (level nodes left out),
                # and for a bare target (or its Level-0) the entry pose it ends at, as the
                # per-graph way has it
                walked = [n for seg in fast.segments if seg.layer is Layer.POSE
                          for n in seg.nodes if n != seg.parent]
                want = [store.local_graph(Layer.POSE, str(store.parent_of(n))).pose_of(n)
                        for n in walked]
                if terminal.pose is None and terminal.level in (None, f"{goal}/Level-0"):
                    want.append(slow.waypoints[-1])
                assert np.array_equal(fast.waypoints, np.array(want))
                asked += 1
        assert asked > 80
    finally:
        store.close()


def test_wrong_terminals_fail_as_the_per_graph_way_says(tmp_path: Path) -> None:
    """The fast path checks a terminal itself: a level of another target, a pose of another
    level, a level node given as a pose, the agent or an unknown id as the target: each
    raises what plan_route(batched=False) raises, word for word, whatever the route."""
    store = synthetic_lsg(tmp_path / "grid", 9, levels=2, poses=6, features=0, seed=3,
                          spacing=12.0)
    try:
        start = store.local_graph(Layer.POSE, "car-0/Level-1").poses[2]
        wrong = [Terminal("car-8", "car-4/Level-0"),
                 Terminal("car-8", "car-8/Level-0", "car-8/Level-1/pose-2"),
                 Terminal("car-8", "car-8/Level-1", "car-8/Level-1"),
                 Terminal("car-8", "car-8/Level-0", "car-4/Level-0/pose-1"),
                 Terminal(store.agent),
                 Terminal("car-99")]
        for terminal in wrong:
            errors = []
            for batched in (True, False):
                with pytest.raises(LSGError) as caught:
                    plan_route(store, start, terminal, batched=batched)
                errors.append((type(caught.value), str(caught.value)))
            assert errors[0] == errors[1], terminal
            assert errors[0][0] in (ValidationError, UnknownNodeError)
        assert plan_route(store, start, Terminal("car-8", "car-8/Level-1",
                                                 "car-8/Level-1/pose-2")).landmarks[-1] == \
            "car-8"
    finally:
        store.close()
