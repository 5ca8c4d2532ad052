"""The hierarchical planner against a brute-force reference built from the engine's rows.

The reference reads the mission back through Cypher (positions, edges and weights of every
layer), builds networkx graphs from those rows and applies the hand-over rule of
``docs/architecture.md`` itself:

- the landmark route is the shortest path over the Target graph's traversal edges;
- leaving a target walks its pose graph back to the level node, the level graph to Level-0, then
  Level-0's pose graph to the view pose nearest (3-D, brute force over all poses) the next
  landmark's position;
- entering a target starts at its Level-0 view pose nearest the pose the robot comes from;
- every walk is a shortest path in its local graph that does not pass through the graph's
  parent (the level node is a place to change layers, not a shortcut).

Nothing of ``planner._hierarchical`` is reused; its public ``shortest_path`` (whose A* branch
switches on above 64 nodes) is checked against networkx on graphs on both sides of that size.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from lsg_db import (
    Agent,
    EdgeKind,
    Layer,
    Level,
    LevelEdge,
    MissionStore,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
    Terminal,
)
from planner import NoRouteError, localise, plan_route, shortest_path

A_STAR_ABOVE = 64  # planner._hierarchical switches to A* on metric graphs above this order


# ----------------------------------------------------------------------------- random LSGs
def build_lsg(path: Path, seed: int, *, n_targets: int = 5, link: float = 0.35) -> MissionStore:
    """Inspected targets with one or two levels of 4–8 view poses in a jittered ring, a random
    connected set of traversal edges; the agent away from the origin."""
    rng = np.random.default_rng(seed)
    store = MissionStore.create(path, agent=Agent(pose=(-5.0, 3.0, 0.0, 0, 0, 0, 1),
                                                  label="robot"))
    centres = rng.uniform(0, 60, size=(n_targets, 2))
    names = [f"car-{i}" for i in range(n_targets)]
    with store.transaction(t=1.0) as tx:
        for name, (x, y) in zip(names, centres, strict=True):
            tx.add(Target(name, "car", (float(x), float(y), 0.75), 0.9, 100, (64, 48)))
            tx.add(TargetEdge("robot", name, EdgeKind.SYMBOLIC))
    with store.transaction(t=2.0) as tx:
        for name, (x, y) in zip(names, centres, strict=True):
            levels = []
            for k in range(int(rng.integers(1, 3))):
                z = 0.7 + 1.5 * k
                level = tx.add(Level(name, k, (float(x), float(y), z)))
                tx.add(LevelEdge(name, level, EdgeKind.SYMBOLIC))
                if levels:
                    tx.add(LevelEdge(levels[-1], level))
                levels.append(level)
                n = int(rng.integers(4, 9))
                angles = np.sort(rng.uniform(0, 2 * math.pi, n))
                poses = []
                for i, a in enumerate(angles):
                    r = 3 + rng.uniform(-0.5, 0.5)
                    yaw = a + math.pi
                    poses.append(tx.add(Pose(level, i, (
                        float(x + r * math.cos(a)), float(y + r * math.sin(a)), z,
                        0, 0, math.sin(yaw / 2), math.cos(yaw / 2)))))
                tx.add(PoseEdge(level, poses[0]))
                tx.add(PoseEdge(level, poses[-1]))
                for a, b in itertools.pairwise(poses):
                    tx.add(PoseEdge(a, b))
    with store.transaction(t=3.0) as tx:
        for name, (x, y) in zip(names, centres, strict=True):
            tx.set_status(name, Status.INSPECTED,
                          polygon=[(x - 3, y - 3), (x + 3, y - 3), (x + 3, y + 3)])
    with store.transaction(t=3.5) as tx:  # detections not yet inspected: no levels, no links
        for k in range(2):
            x, y = rng.uniform(0, 60, size=2)
            tx.add(Target(f"truck-{k}", "truck", (float(x), float(y), 1.0), 0.7, 100, (64, 48)))
            tx.add(TargetEdge("robot", f"truck-{k}", EdgeKind.SYMBOLIC))
    with store.transaction(t=4.0) as tx:
        order = rng.permutation(n_targets)
        pairs = {tuple(sorted((int(a), int(b)))) for a, b in itertools.pairwise(order)}
        pairs |= {(a, b) for a, b in itertools.combinations(range(n_targets), 2)
                  if rng.random() < link}
        for a, b in sorted(pairs):
            tx.add(TargetEdge(names[a], names[b], EdgeKind.TRAVERSAL))
    return store


# ----------------------------------------------------------------------------- the reference
@dataclass
class Reference:
    """The mission as rows: positions, labels, parents and one networkx graph per local graph."""

    position: dict[str, np.ndarray] = field(default_factory=dict)
    label: dict[str, str] = field(default_factory=dict)
    parent: dict[str, str | None] = field(default_factory=dict)
    graphs: dict[tuple[Layer, str], nx.Graph] = field(default_factory=dict)
    status: dict[str, str] = field(default_factory=dict)
    agent: str = ""

    @classmethod
    def read(cls, store: MissionStore) -> Reference:
        ref = cls()
        for table in ("Agent", "Target", "Level", "Pose"):
            for r in store.query(f"MATCH (n:{table}) WHERE n.t_removed IS NULL RETURN n.id AS "
                                 "id, n.label AS label, n.parent AS parent, "
                                 "n.position AS p").to_pylist():
                ref.position[r["id"]] = np.asarray(r["p"], dtype=float)
                ref.label[r["id"]] = r["label"]
                ref.parent[r["id"]] = r["parent"]
                if table == "Agent":
                    ref.agent = r["id"]
        for r in store.query("MATCH (t:Target) RETURN t.id AS id, t.status AS s").to_pylist():
            ref.status[r["id"]] = r["s"]
        for layer in (Layer.TARGET, Layer.LEVEL, Layer.POSE):
            for r in store.query(f"MATCH (a)-[e:{layer.edge_table}]->(b) RETURN a.id AS u, "
                                 "b.id AS v, e.kind AS k, e.weight AS w").to_pylist():
                if r["k"] == "symbolic":
                    continue
                u, v = r["u"], r["v"]
                graph_parent = u if ref.parent[v] == u else ref.parent[u]
                assert graph_parent is not None
                g = ref.graphs.setdefault((layer, graph_parent), nx.Graph())
                g.add_edge(u, v, weight=r["w"])
        return ref

    def children(self, parent: str) -> list[str]:
        return [n for n, p in self.parent.items() if p == parent]

    def level0(self, target: str) -> str:
        return next(n for n in self.children(target) if self.label[n] == "Level-0")

    def nearest_pose(self, level: str, point: np.ndarray) -> str:
        poses = self.children(level)
        return min(poses, key=lambda p: float(np.sum((self.position[p] - point) ** 2)))

    def walk(self, layer: Layer, parent: str, a: str, b: str) -> tuple[list[str], float]:
        """Shortest path in a local graph, not through its parent unless it is an end."""
        g = self.graphs[(layer, parent)]
        if parent not in (a, b) and parent in g:
            g = g.subgraph([n for n in g if n != parent])
        if a == b:
            return [a], 0.0
        length, nodes = nx.single_source_dijkstra(g, a, b)
        return list(nodes), float(length)


@dataclass
class Expected:
    walks: list[tuple[Layer, str, str, str]] = field(default_factory=list)  # layer, parent, a, b
    landmarks: list[str] = field(default_factory=list)
    length: float = 0.0


def expected_route(ref: Reference, start_pose: str, terminal: Terminal) -> Expected:
    """The hand-over rule applied by hand from the robot's view pose to ``terminal``: another
    inspected target (through the landmark route), the robot's own target (another level or
    pose), a detected target (leave toward it, then a straight leg) or the base (through the
    inspected target nearest the base, then a straight leg)."""
    out = Expected()
    level = ref.parent[start_pose]
    assert level is not None
    origin = ref.parent[level]
    assert origin is not None
    here = start_pose

    def walk(layer: Layer, parent: str, a: str, b: str) -> None:
        _, length = ref.walk(layer, parent, a, b)
        out.walks.append((layer, parent, a, b))
        out.length += length

    def leave(toward: np.ndarray) -> str:
        start = start_pose
        level0 = ref.level0(origin)
        if level != level0:
            walk(Layer.POSE, level, start_pose, level)
            walk(Layer.LEVEL, origin, level, level0)
            start = level0
        exit_pose = ref.nearest_pose(level0, toward)
        walk(Layer.POSE, level0, start, exit_pose)
        return exit_pose

    if terminal.is_base:
        base = ref.position[ref.agent]
        inspected = [t for t in ref.children(ref.agent) if ref.status[t] == "inspected"]
        goal = min(inspected, key=lambda t: float(np.linalg.norm(ref.position[t] - base)))
        if goal == origin:
            leave(base)
            return out
    elif terminal.target == origin:
        goal_level = terminal.level or (ref.parent[terminal.pose] if terminal.pose else None)
        if goal_level is None:
            return out
        if goal_level == level:
            if terminal.pose is not None:
                walk(Layer.POSE, level, start_pose, terminal.pose)
            return out
        walk(Layer.POSE, level, start_pose, level)
        walk(Layer.LEVEL, origin, level, goal_level)
        walk(Layer.POSE, goal_level, goal_level,
             terminal.pose or ref.nearest_pose(goal_level, ref.position[start_pose]))
        return out
    elif ref.status[terminal.target or ""] == "detected":  # straight to it from our target
        leave(ref.position[terminal.target or ""])
        return out
    else:
        goal = terminal.target or ""
    targets = ref.graphs[(Layer.TARGET, ref.agent)].subgraph(
        [n for n in ref.graphs[(Layer.TARGET, ref.agent)] if n != ref.agent])
    length, route = nx.single_source_dijkstra(targets, origin, goal)
    out.landmarks = list(route)
    out.length += float(length)
    here = leave(ref.position[route[1]])
    for k in range(1, len(route) - 1):
        lv0 = ref.level0(route[k])
        entry = ref.nearest_pose(lv0, ref.position[here])
        exit_pose = ref.nearest_pose(lv0, ref.position[route[k + 1]])
        walk(Layer.POSE, lv0, entry, exit_pose)
        here = exit_pose
    lv0 = ref.level0(goal)
    entry = ref.nearest_pose(lv0, ref.position[here])
    if terminal.is_base:
        walk(Layer.POSE, lv0, entry, ref.nearest_pose(lv0, ref.position[ref.agent]))
        return out
    goal_level = terminal.level or (ref.parent[terminal.pose] if terminal.pose else None)
    if goal_level is None or goal_level == lv0:
        if terminal.pose is not None:
            walk(Layer.POSE, lv0, entry, terminal.pose)
        return out
    walk(Layer.POSE, lv0, entry, lv0)
    walk(Layer.LEVEL, goal, lv0, goal_level)
    walk(Layer.POSE, goal_level, goal_level,
         terminal.pose or ref.nearest_pose(goal_level, ref.position[entry]))
    return out


# ----------------------------------------------------------------------------- fixtures
SEEDS = [0, 1, 2, 3]


@pytest.fixture(scope="module")
def lsgs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[MissionStore]]:
    root = tmp_path_factory.mktemp("hp-reference")
    stores = [build_lsg(root / f"m{seed}", seed) for seed in SEEDS]
    yield stores
    for s in stores:
        s.close()


def queries(ref: Reference, seed: int, n: int) -> Iterator[tuple[str, Terminal]]:
    """Random (start pose, terminal) pairs: other inspected targets (at a level, a pose, a
    Level-0 pose), the robot's own target (another level or pose), detected targets, the base."""
    rng = np.random.default_rng(1000 + seed)
    poses = sorted(p for p in ref.parent if p.count("/") == 2)
    inspected = sorted(t for t, s in ref.status.items() if s == "inspected")
    detected = sorted(t for t, s in ref.status.items() if s == "detected")
    for _ in range(n):
        start = poses[int(rng.integers(len(poses)))]
        origin = start.split("/")[0]
        kind = int(rng.integers(6))
        if kind == 4:
            yield start, Terminal(str(rng.choice(detected)))
            continue
        if kind == 5:
            yield start, Terminal.base()
            continue
        target = origin if kind == 3 else str(rng.choice([t for t in inspected if t != origin]))
        levels = sorted(ref.children(target))
        level = levels[int(rng.integers(len(levels)))]
        if kind == 3 and rng.random() < 0.5:
            yield start, Terminal(target, level)
        elif kind in (0, 3):
            pose = sorted(ref.children(level))[int(rng.integers(len(ref.children(level))))]
            yield start, Terminal(target, level, pose)
        elif kind == 1:
            yield start, Terminal(target, level)
        else:
            yield start, Terminal(target, ref.level0(target),
                                  sorted(ref.children(ref.level0(target)))[0])


def check_route(store: MissionStore, ref: Reference, start: str, terminal: Terminal) -> None:
    route = plan_route(store, ref.position[start], terminal)
    want = expected_route(ref, start, terminal)
    assert list(route.landmarks) == want.landmarks
    walks = [s for s in route.segments if s.layer is not Layer.TARGET]
    got = [(s.layer, s.parent, s.nodes[0], s.nodes[-1]) for s in walks]
    assert got == want.walks, (start, terminal)  # the hand-over poses, walk by walk
    for s in walks:  # each walk a shortest path of its local graph, along real edges
        _nodes, length = ref.walk(s.layer, s.parent, s.nodes[0], s.nodes[-1])
        assert s.length == pytest.approx(length, rel=1e-9, abs=1e-9)
        g = ref.graphs[(s.layer, s.parent)]
        assert sum(g[u][v]["weight"] for u, v in itertools.pairwise(s.nodes)) == \
            pytest.approx(s.length, rel=1e-9, abs=1e-9)
        assert s.parent not in s.nodes[1:-1]
    target_segments = [list(s.nodes) for s in route.segments if s.layer is Layer.TARGET]
    assert target_segments == ([want.landmarks] if want.landmarks else [])
    assert route.length == pytest.approx(want.length, rel=1e-9)
    if terminal.is_base:  # a straight leg from the last view pose to the agent's pose
        assert route.handover == ref.agent
        base_pose = store.local_graph(Layer.TARGET).pose_of(ref.agent)
        np.testing.assert_allclose(route.waypoints[-1], base_pose, atol=1e-12)
        last_pose = ref.position[want.walks[-1][3]]
        np.testing.assert_allclose(route.waypoints[-2, :3], last_pose)
        assert route.handover_length == pytest.approx(
            float(np.linalg.norm(base_pose[:3] - last_pose)))
        return
    assert terminal.target is not None
    if ref.status[terminal.target] == "detected":  # straight toward it, stopping short, facing it
        assert route.handover == terminal.target
        exit_pose = ref.position[want.walks[-1][3]]
        goal = ref.position[terminal.target]
        stop = route.waypoints[-1]
        np.testing.assert_allclose(route.waypoints[-2, :3], exit_pose)
        ahead, reach = goal[:2] - exit_pose[:2], stop[:2] - exit_pose[:2]
        assert abs(ahead[0] * reach[1] - ahead[1] * reach[0]) < 1e-9  # on the line to it
        assert 0 <= float(reach @ ahead) <= float(ahead @ ahead) + 1e-9  # not past it
        assert stop[2] == pytest.approx(exit_pose[2])
        yaw = 2 * math.atan2(stop[5], stop[6])
        assert math.cos(yaw - math.atan2(ahead[1], ahead[0])) == pytest.approx(1.0)
        assert route.handover_length == pytest.approx(float(np.linalg.norm(reach)))
        return
    assert route.handover is None
    # the robot ends where the terminal is: its pose, or the goal level's nearest pose (a bare
    # Level-0 terminal: see the xfail below)
    if not want.walks:  # already there (the robot's own level): nothing to drive
        assert len(route.waypoints) == 0 and route.segments == ()
        return
    last = route.waypoints[-1, :3]
    if terminal.pose is not None:
        np.testing.assert_allclose(last, ref.position[terminal.pose])
    elif want.walks[-1][0] is Layer.POSE and want.walks[-1][1] == terminal.level:
        np.testing.assert_allclose(last, ref.position[want.walks[-1][3]])


@pytest.mark.parametrize("k", range(len(SEEDS)))
def test_routes_follow_the_hand_over_rule_and_are_shortest(lsgs: list[MissionStore],
                                                           k: int) -> None:
    store = lsgs[k]
    ref = Reference.read(store)
    for start, terminal in queries(ref, SEEDS[k], 25):
        check_route(store, ref, start, terminal)


def test_landmark_route_is_the_shortest_over_traversal_edges(lsgs: list[MissionStore]) -> None:
    for store in lsgs:
        ref = Reference.read(store)
        g = ref.graphs[(Layer.TARGET, ref.agent)]
        for a, b in itertools.permutations(sorted(n for n in g if n != ref.agent), 2):
            start = ref.children(ref.level0(a))[0]
            route = plan_route(store, ref.position[start], Terminal(b, ref.level0(b)))
            length, path = nx.single_source_dijkstra(g, a, b)
            assert list(route.landmarks) == path
            [seg] = [s for s in route.segments if s.layer is Layer.TARGET]
            assert seg.length == pytest.approx(length)


@pytest.mark.parametrize("with_level", [False, True])
def test_a_route_to_a_target_or_its_level0_ends_at_its_entry_pose(
        lsgs: list[MissionStore], with_level: bool) -> None:
    store = lsgs[0]
    ref = Reference.read(store)
    g = ref.graphs[(Layer.TARGET, ref.agent)]
    a, b = next((u, v) for u, v in g.edges if ref.agent not in (u, v))
    start = ref.children(ref.level0(a))[0]
    terminal = Terminal(b, ref.level0(b)) if with_level else Terminal(b)
    route = plan_route(store, ref.position[start], terminal)
    want = expected_route(ref, start, terminal)
    exit_pose = want.walks[-1][3]
    entry = ref.nearest_pose(ref.level0(b), ref.position[exit_pose])
    np.testing.assert_allclose(route.waypoints[-1, :3], ref.position[entry])


def test_cut_target_graph_is_no_route(tmp_path: Path) -> None:
    empty = MissionStore.create(tmp_path / "cut")
    try:
        with empty.transaction(t=1) as tx:
            for name, x in (("car-0", 0.0), ("car-1", 30.0)):
                tx.add(Target(name, "car", (x, 0, 0.7), 0.9, 10, (64, 48)))
                tx.add(TargetEdge("agent", name, EdgeKind.SYMBOLIC))
                lv = tx.add(Level(name, 0, (x, 0, 0.7)))
                tx.add(LevelEdge(name, lv, EdgeKind.SYMBOLIC))
                p = tx.add(Pose(lv, 0, (x + 3, 0, 0.7, 0, 0, 0, 1)))
                tx.add(PoseEdge(lv, p))
        with empty.transaction(t=2) as tx:
            for name, x in (("car-0", 0.0), ("car-1", 30.0)):
                tx.set_status(name, Status.INSPECTED,
                              polygon=[(x - 3, -3), (x + 3, -3), (x + 3, 3)])
        with pytest.raises(NoRouteError):
            plan_route(empty, (3.0, 0.0, 0.7), Terminal("car-1", "car-1/Level-0"))
    finally:
        empty.close()


# ----------------------------------------------------------------------------- A* branch
def grid_level(store: MissionStore, n: int, *, shrink: float = 1.0, seed: int = 0) -> str:
    """One target with a level of n×n view poses on a jittered grid, 8-connected; edge
    weights are the straight line × ``shrink`` (below 1: not metric, A* must not be used)."""
    rng = np.random.default_rng(seed)
    with store.transaction(t=1) as tx:
        tx.add(Target("house-0", "house", (0, 0, 0), 0.9, 10, (64, 48)))
        tx.add(TargetEdge(store.agent, "house-0", EdgeKind.SYMBOLIC))
        level = tx.add(Level("house-0", 0, (n / 2, n / 2, 0.7)))
        tx.add(LevelEdge("house-0", level, EdgeKind.SYMBOLIC))
        ids: dict[tuple[int, int], str] = {}
        pos: dict[str, tuple[float, float]] = {}
        for i, j in itertools.product(range(n), range(n)):
            x, y = i + rng.uniform(-0.3, 0.3), j + rng.uniform(-0.3, 0.3)
            ids[i, j] = tx.add(Pose(level, i * n + j, (x, y, 0.7, 0, 0, 0, 1)))
            pos[ids[i, j]] = (x, y)
        tx.add(PoseEdge(level, ids[0, 0]))
        tx.add(PoseEdge(level, ids[n - 1, n - 1]))
        for (i, j), a in ids.items():
            for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
                b = ids.get((i + di, j + dj))
                if b is None or rng.random() < 0.15:  # holes make detours
                    continue
                straight = math.dist(pos[a], pos[b])
                scale = shrink if rng.random() < 0.5 else 1.0
                tx.add(PoseEdge(a, b, weight=straight * scale * rng.uniform(1.0, 1.3)))
    return level


@pytest.mark.parametrize(("n", "shrink"), [(6, 1.0), (12, 1.0), (12, 0.3)])
def test_shortest_path_against_networkx(tmp_path: Path, n: int, shrink: float) -> None:
    """n=6 (36 poses) runs Dijkstra, n=12 (144 poses) A* when metric and Dijkstra when not."""
    with MissionStore.create(tmp_path / "m") as store:
        level = grid_level(store, n, shrink=shrink, seed=n)
        graph = store.local_graph(Layer.POSE, level)
        assert (graph.order > A_STAR_ABOVE) is (n == 12)
        assert graph.is_metric is (shrink == 1.0)
        ref = Reference.read(store)
        g = ref.graphs[(Layer.POSE, level)]
        no_parent = g.subgraph([v for v in g if v != level])
        rng = np.random.default_rng(n)
        poses = sorted(v for v in g if v != level)
        for _ in range(60):
            a, b = (poses[i] for i in rng.choice(len(poses), 2, replace=False))
            try:
                want = nx.dijkstra_path_length(no_parent, a, b)
            except nx.NetworkXNoPath:
                with pytest.raises(NoRouteError):
                    shortest_path(graph, graph.index[a], graph.index[b])
                continue
            path, length = shortest_path(graph, graph.index[a], graph.index[b])
            assert length == pytest.approx(want, rel=1e-9)
            nodes = [graph.ids[i] for i in path]
            assert nodes[0] == a and nodes[-1] == b and level not in nodes
            assert sum(g[u][v]["weight"] for u, v in itertools.pairwise(nodes)) == \
                pytest.approx(length, rel=1e-9)
            _through, d = shortest_path(graph, graph.index[a], graph.index[b],
                                       through_parent=True)
            assert d == pytest.approx(nx.dijkstra_path_length(g, a, b), rel=1e-9)
        # the parent as an end of the path
        for b in poses[:10]:
            path, d = shortest_path(graph, 0, graph.index[b])
            assert d == pytest.approx(nx.dijkstra_path_length(g, level, b), rel=1e-9)


# ----------------------------------------------------------------------------- past views
def test_routes_over_past_views_use_the_edges_of_then(tmp_path: Path, kernel: str) -> None:
    """A traversal edge added at t=5 shortens a landmark route: views before 5 must not see it,
    views from 5 on (and the live store) must, however the calls interleave (the planner keeps
    indexes and hand-over memos per view)."""
    store = build_lsg(tmp_path / "m", 11, n_targets=6, link=0.0)
    try:
        ref = Reference.read(store)
        before = ref.graphs[(Layer.TARGET, ref.agent)].subgraph(
            [n for n in ref.graphs[(Layer.TARGET, ref.agent)] if n != ref.agent]).copy()
        hops = dict(nx.all_pairs_shortest_path_length(before))
        a, b = max(itertools.combinations(sorted(before), 2), key=lambda p: hops[p[0]][p[1]])
        assert hops[a][b] >= 2
        with store.transaction(t=5.0) as tx:
            tx.add(TargetEdge(a, b, EdgeKind.TRAVERSAL))
        rows = store.query("MATCH (u:Target)-[e:TARGET_EDGE]->(v:Target) RETURN u.id AS u, "
                           "v.id AS v, e.weight AS w, e.t_created AS c").to_pylist()

        def landmarks_at(t: float) -> list[str]:
            g = nx.Graph()
            g.add_weighted_edges_from((r["u"], r["v"], r["w"]) for r in rows if r["c"] <= t)
            return list(nx.dijkstra_path(g, a, b))

        start = ref.position[ref.children(ref.level0(a))[0]]
        terminal = Terminal(b, ref.level0(b), ref.children(ref.level0(b))[0])
        old, new = landmarks_at(4.999), landmarks_at(5.0)
        assert old != new == [a, b]
        for view, want in [(store, new), (store.at(4.999), old), (store.at(5.0), new),
                           (store, new), (store.at(4.999), old), (store.at(100.0), new),
                           (store.at(4.0), old)]:
            assert list(plan_route(view, start, terminal).landmarks) == want, view.t
        with pytest.raises(NoRouteError):  # before any traversal edge existed
            plan_route(store.at(3.5), start, terminal)
        # the robot stands at a view pose of a only once a is inspected (t=3): the pose index
        # the planner keeps per view must be the one of the view's time
        pose = ref.children(ref.level0(a))[0]
        for view, at_pose in [(store, True), (store.at(2.5), False), (store.at(3.0), True),
                              (store.at(1.0), False), (store, True), (store.at(2.999), False)]:
            place = localise(view, start)
            assert (place.pose == pose) is at_pose and (place.target == a) is at_pose, view.t
    finally:
        store.close()


def test_a_robot_at_no_view_pose_enters_at_the_nearest_level0_pose(
        lsgs: list[MissionStore]) -> None:
    for store in lsgs[:2]:
        ref = Reference.read(store)
        here = ref.position[ref.agent] + np.array([0.5, -0.25, 0.0])  # no pose within 1 m
        for target in sorted(t for t, s in ref.status.items() if s == "inspected"):
            lv0 = ref.level0(target)
            entry = ref.nearest_pose(lv0, here)
            for level in sorted(ref.children(target)):
                pose = sorted(ref.children(level))[-1]
                route = plan_route(store, here, Terminal(target, level, pose))
                assert route.start.target is None and route.landmarks == ()
                np.testing.assert_allclose(route.waypoints[0, :3], ref.position[entry])
                np.testing.assert_allclose(route.waypoints[-1, :3], ref.position[pose])
                walks = [(s.layer, s.parent, s.nodes[0], s.nodes[-1]) for s in route.segments]
                if level == lv0:
                    assert walks == [(Layer.POSE, lv0, entry, pose)]
                else:
                    assert walks == [(Layer.POSE, lv0, entry, lv0),
                                     (Layer.LEVEL, target, lv0, level),
                                     (Layer.POSE, level, level, pose)]
                want = sum(ref.walk(*w)[1] for w in walks)
                assert route.length == pytest.approx(want, rel=1e-9)
