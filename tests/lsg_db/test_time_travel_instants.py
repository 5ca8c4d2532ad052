"""Time travel at the exact instants of creation, pruning and inspection.

Every answer about the past (``local_graph`` ids and edges, ``status``, ``stats``, the query
language's ``as of``) is checked at each event time ``t`` of a small mission, and just before
and after it, against a brute-force reading of the engine's own rows: the time stamps in the
schema's columns (``t_created``, ``t_removed``, ``t_inspected``) read back with Cypher and
evaluated here with the documented rule — a node lives over ``[t_created, t_removed)``, a
target is inspected from ``t_inspected``, an edge lives from its ``t_created`` while both ends
live.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from dsl import Session, StatusMismatchError, UnknownNameError
from lsg_db import (
    Agent,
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
    UnknownNodeError,
)

EPS = 1e-3
_TABLES = ("Agent", "Target", "Level", "Pose", "Feature")


# ----------------------------------------------------------------------------- the mission
def _poses(tx: Any, level: str, centre: tuple[float, float], n: int) -> list[str]:
    ids = []
    for k in range(n):
        angle = 2 * math.pi * k / n
        x, y = centre[0] + 3 * math.cos(angle), centre[1] + 3 * math.sin(angle)
        yaw = angle + math.pi
        ids.append(tx.add(Pose(level, k, (x, y, 0.7, 0, 0, math.sin(yaw / 2),
                                          math.cos(yaw / 2)))))
    tx.add(PoseEdge(level, ids[0]))
    tx.add(PoseEdge(level, ids[-1]))
    for a, b in itertools.pairwise(ids):
        tx.add(PoseEdge(a, b))
    return ids


def _ring(centre: tuple[float, float]) -> list[tuple[float, float]]:
    x, y = centre
    return [(x - 3, y - 3), (x + 3, y - 3), (x + 3, y + 3), (x - 3, y + 3)]


def build_mission(path: Path) -> MissionStore:
    """A mission with creation, pruning (a target, a lone feature, a cascade) and inspection at
    distinct times; the agent stands away from the origin, turned by 90°."""
    agent = Agent(pose=(3.0, -2.0, 0.0, 0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)),
                  label="spot")
    store = MissionStore.create(path, agent=agent)
    with store.transaction(t=1.0) as tx:
        for label, x, y in (("car-0", 10, 0), ("car-1", 20, 0), ("truck-0", 11, 1)):
            cls = label.split("-")[0]
            tx.add(Target(label, cls, (x, y, 0.75), 0.9 if cls == "car" else 0.4, 900,
                          (64, 48)))
            tx.add(TargetEdge("spot", label, EdgeKind.SYMBOLIC))
    with store.transaction(t=2.0) as tx:
        tx.prune("truck-0", reason="within d_valid of car-0")
    with store.transaction(t=3.0) as tx:
        level = tx.add(Level("car-0", 0, (10, 0, 0.7)))
        tx.add(LevelEdge("car-0", level, EdgeKind.SYMBOLIC))
        poses = _poses(tx, level, (10, 0), 4)
        tx.add(Feature(poses[0], "hood-0", "hood", (10, 0, 1), 0.8, 50))
        tx.add(FeatureEdge(poses[0], f"{poses[0]}/hood-0", EdgeKind.SYMBOLIC))
        tx.add(Feature(poses[1], "front-bumper-0", "front-bumper", (11, 0, 0.4), 0.7, 40))
        tx.add(FeatureEdge(poses[1], f"{poses[1]}/front-bumper-0", EdgeKind.SYMBOLIC))
        tx.add(Feature(poses[1], "hood-1", "hood", (10, 0, 1), 0.6, 30))
        tx.add(FeatureEdge(poses[1], f"{poses[1]}/hood-1", EdgeKind.SYMBOLIC))
    with store.transaction(t=4.0) as tx:
        tx.set_status("car-0", Status.INSPECTED, polygon=_ring((10, 0)))
    with store.transaction(t=4.5) as tx:
        tx.prune("car-0/Level-0/pose-1/front-bumper-0", reason="misdetection")
    with store.transaction(t=5.0) as tx:
        level = tx.add(Level("car-1", 0, (20, 0, 0.7)))
        tx.add(LevelEdge("car-1", level, EdgeKind.SYMBOLIC))
        level1 = tx.add(Level("car-1", 1, (20, 0, 2.0)))
        tx.add(LevelEdge("car-1", level1, EdgeKind.SYMBOLIC))
        tx.add(LevelEdge(level, level1))
        poses = _poses(tx, level, (20, 0), 5)
        _poses(tx, level1, (20, 0), 3)
        tx.add(Feature(poses[2], "tailgate-0", "tailgate", (18, 0, 0.8), 0.9, 60))
        tx.add(FeatureEdge(poses[2], f"{poses[2]}/tailgate-0", EdgeKind.SYMBOLIC))
    with store.transaction(t=6.0) as tx:
        tx.set_status("car-1", Status.INSPECTED, polygon=_ring((20, 0)))
    with store.transaction(t=7.0) as tx:
        tx.add(TargetEdge("car-0", "car-1", EdgeKind.TRAVERSAL))
        tx.add(PoseEdge("car-0/Level-0/pose-0", "car-0/Level-0/pose-2"))  # a late shortcut
        tx.add(Feature("car-0/Level-0/pose-3", "tailgate-0", "tailgate", (9, 0, 0.8), 0.5, 20))
        tx.add(FeatureEdge("car-0/Level-0/pose-3", "car-0/Level-0/pose-3/tailgate-0",
                           EdgeKind.SYMBOLIC))
    with store.transaction(t=8.0) as tx:
        tx.add(Target("truck-1", "truck", (30, 5, 1.0), 0.8, 700, (64, 48)))
        tx.add(TargetEdge("spot", "truck-1", EdgeKind.SYMBOLIC))
        level = tx.add(Level("truck-1", 0, (30, 5, 1.0)))  # nested under a detection
        tx.add(LevelEdge("truck-1", level, EdgeKind.SYMBOLIC))
        _poses(tx, level, (30, 5), 3)
    with store.transaction(t=8.5) as tx:  # an edge whose `from` end goes, its `to` end stays
        tx.prune("car-1/Level-0/pose-1", reason="blurred")
    with store.transaction(t=9.0) as tx:
        tx.prune("truck-1", reason="a shadow")  # cascades through its level and poses
    return store


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Iterator[MissionStore]:
    store = build_mission(tmp_path_factory.mktemp("instants") / "m")
    yield store
    store.close()


# ----------------------------------------------------------------------------- brute force
@dataclass(frozen=True)
class Row:
    id: str
    table: str
    parent: str | None
    created: float
    removed: float | None
    inspected: float | None

    def alive(self, t: float) -> bool:
        return self.created <= t and (self.removed is None or t < self.removed)


@dataclass(frozen=True)
class EdgeRow:
    layer: Layer
    u: str
    v: str
    kind: str
    weight: float | None
    created: float


@dataclass
class Rows:
    nodes: dict[str, Row]
    edges: list[EdgeRow]

    def events(self) -> list[float]:
        times = {r.created for r in self.nodes.values()}
        times |= {r.removed for r in self.nodes.values() if r.removed is not None}
        times |= {r.inspected for r in self.nodes.values() if r.inspected is not None}
        times |= {e.created for e in self.edges}
        return sorted(times)

    def layer_rows(self, layer: Layer) -> list[Row]:
        tables = {layer.table} | ({"Agent"} if layer is Layer.TARGET else set())
        return [r for r in self.nodes.values() if r.table in tables]

    def local_ids(self, layer: Layer, parent: str, t: float) -> set[str] | None:
        """Ids of the local graph (parent included), None if the parent is not alive."""
        if not self.nodes[parent].alive(t):
            return None
        return {parent} | {r.id for r in self.nodes.values()
                           if r.table == layer.table and r.parent == parent and r.alive(t)}

    def edge_alive(self, e: EdgeRow, t: float) -> bool:
        return e.created <= t and self.nodes[e.u].alive(t) and self.nodes[e.v].alive(t)

    def local_edges(self, layer: Layer, ids: set[str], t: float) -> set[tuple[Any, ...]]:
        return {(frozenset((e.u, e.v)), e.kind, None if e.weight is None else round(e.weight, 9))
                for e in self.edges
                if e.layer is layer and e.u in ids and e.v in ids and self.edge_alive(e, t)}

    def status(self, target: str, t: float) -> Status | None:
        r = self.nodes[target]
        if r.created > t:
            return None
        if r.removed is not None and r.removed <= t:
            return Status.PRUNED
        if r.inspected is not None and r.inspected <= t:
            return Status.INSPECTED
        return Status.DETECTED


def read_rows(store: MissionStore) -> Rows:
    """Every node's and edge's time stamps, read through the engine (not the mirror)."""
    nodes: dict[str, Row] = {}
    for table in _TABLES:
        inspected = "n.t_inspected" if table == "Target" else "NULL"
        for r in store.query(
            f"MATCH (n:{table}) RETURN n.id AS id, n.parent AS parent, n.t_created AS c, "
            f"n.t_removed AS r, {inspected} AS i"
        ).to_pylist():
            nodes[r["id"]] = Row(r["id"], table, r["parent"], r["c"], r["r"], r["i"])
    edges = []
    for layer in Layer:
        for r in store.query(
            f"MATCH (a)-[e:{layer.edge_table}]->(b) RETURN a.id AS u, b.id AS v, e.kind AS k, "
            "e.weight AS w, e.t_created AS c"
        ).to_pylist():
            edges.append(EdgeRow(layer, r["u"], r["v"], r["k"], r["w"], r["c"]))
    return Rows(nodes, edges)


@pytest.fixture(scope="module")
def rows(mission: MissionStore) -> Rows:
    return read_rows(mission)


def probes(rows: Rows) -> list[float]:
    return sorted({x for t in rows.events() for x in (t - EPS, t, t + EPS)})


def graph_edges(view: LSGView, layer: Layer, parent: str) -> set[tuple[Any, ...]]:
    return {(frozenset((u, v)), kind.value, None if w is None else round(w, 9))
            for u, v, kind, w in view.local_graph(layer, parent).edges()}


def check_local_graphs(store: MissionStore, rows: Rows, t: float) -> None:
    """Every local graph of the mission at ``t``, as the store serves it and as the rows say."""
    view = store.at(t)
    for layer in Layer:
        parents = [r.id for r in rows.nodes.values() if r.table == layer.parent_table]
        for parent in parents:
            expected = rows.local_ids(layer, parent, t)
            if expected is None:
                with pytest.raises(UnknownNodeError):
                    view.local_graph(layer, parent)
                continue
            graph = view.local_graph(layer, parent)
            assert graph.ids[0] == parent, (layer, parent, t)
            assert set(graph.ids) == expected, (layer, parent, t)
            assert len(graph.ids) == len(expected)
            assert graph_edges(view, layer, parent) == rows.local_edges(layer, expected, t), \
                (layer, parent, t)


# ----------------------------------------------------------------------------- tests
def test_the_mission_has_events_at_distinct_instants(rows: Rows) -> None:
    # the probes below are only as good as the events: creation, pruning and inspection
    assert rows.events() == [0.0, 1.0, 2.0, 3.0, 4.0, 4.5, 5.0, 6.0, 7.0, 8.0, 8.5, 9.0]
    assert {r.id for r in rows.nodes.values() if r.removed is not None} >= {
        "truck-0", "truck-1", "truck-1/Level-0", "car-0/Level-0/pose-1/front-bumper-0"}


def test_local_graphs_at_each_instant(mission: MissionStore, rows: Rows) -> None:
    for t in probes(rows):
        check_local_graphs(mission, rows, t)


def test_local_graphs_at_each_instant_after_reopening(mission: MissionStore, rows: Rows) -> None:
    # the mirror rebuilt from the database in bulk must keep every time stamp
    with MissionStore.open(mission.path, read_only=True) as reopened:
        for t in probes(rows):
            check_local_graphs(reopened, rows, t)


def test_status_and_alive_at_each_instant(mission: MissionStore, rows: Rows) -> None:
    targets = [r.id for r in rows.nodes.values() if r.table == "Target"]
    for t in probes(rows):
        view = mission.at(t)
        for target in targets:
            expected = rows.status(target, t)
            if expected is None:
                with pytest.raises(UnknownNodeError):
                    view.status(target)
            else:
                assert view.status(target) is expected, (target, t)
        for node in rows.nodes.values():
            assert view.alive(node.id) is node.alive(t), (node.id, t)
        alive_targets = sorted(x for x in targets if rows.nodes[x].alive(t))
        assert sorted(view.targets()) == alive_targets, t
        for status in Status:
            assert sorted(view.targets(status)) == sorted(
                x for x in targets if rows.status(x, t) is status), (status, t)


def expected_stats(rows: Rows, t: float) -> dict[Layer, tuple[int, int, int, int]]:
    """(order, order_union, size, local_graphs) per layer: counting rows, by the definitions of
    :class:`lsg_db.LayerStats` (cumulative order counts each non-empty local graph's parent)."""
    out = {}
    for layer in Layer:
        own = [r for r in rows.layer_rows(layer) if r.alive(t)]
        size = sum(1 for e in rows.edges if e.layer is layer and rows.edge_alive(e, t))
        children: dict[str, int] = defaultdict(int)
        for r in rows.nodes.values():
            if r.table == layer.table and r.alive(t) and r.parent is not None:
                children[r.parent] += 1
        graphs = len(children) if layer is not Layer.TARGET else int(bool(own))
        copies = len(children) if layer is not Layer.TARGET else 0
        out[layer] = (len(own) + copies, len(own), size, graphs)
    return out


def test_stats_at_each_instant(mission: MissionStore, rows: Rows) -> None:
    for t in probes(rows):
        got = {layer: (s.order, s.order_union, s.size, s.local_graphs)
               for layer, s in mission.at(t).stats().items()}
        assert got == expected_stats(rows, t), t


def test_timeline_rows_match_the_rows_at_each_change(mission: MissionStore, rows: Rows) -> None:
    table = mission.timeline().to_pylist()
    times = sorted({r["t"] for r in table})
    changes = {r.created for r in rows.nodes.values()} | {e.created for e in rows.edges} | {
        r.removed for r in rows.nodes.values() if r.removed is not None}
    assert times == sorted(changes)  # an inspection changes no count
    for r in table:
        order, union, size, _ = expected_stats(rows, r["t"])[Layer(r["layer"])]
        assert (r["order"], r["order_union"], r["size"]) == (order, union, size), r


def test_live_view_is_the_view_after_the_last_event(mission: MissionStore, rows: Rows) -> None:
    last = rows.events()[-1] + 1.0
    live = {layer: (s.order, s.order_union, s.size) for layer, s in mission.stats().items()}
    assert live == {layer: v[:3] for layer, v in expected_stats(rows, last).items()}
    assert set(mission.local_graph(Layer.TARGET).ids) == rows.local_ids(Layer.TARGET, "spot",
                                                                        last)


def test_query_language_as_of_at_each_instant(mission: MissionStore, rows: Rows) -> None:
    session = Session(mission)
    targets = [r.id for r in rows.nodes.values() if r.table == "Target"]
    for t in probes(rows):
        if t < 0:
            continue
        listed = session.run(f"list targets as of {t!r}").rows
        alive = sorted(x for x in targets if rows.nodes[x].alive(t))
        assert [r["id"] for r in listed] == alive, t
        for r in listed:
            status = rows.status(r["id"], t)
            assert status is not None
            assert r["status"] == status.value, (r, t)
        for layer, word in ((Layer.LEVEL, "levels"), (Layer.POSE, "poses"),
                            (Layer.FEATURE, "features")):
            count = session.run(f"count {word} as of {t!r}").rows[0]["count"]
            assert count == sum(1 for r in rows.layer_rows(layer) if r.alive(t)), (word, t)
        for target in alive:
            [shown] = session.run(f"show {target} as of {t!r}").rows
            assert shown["status"] == rows.status(target, t).value, (target, t)  # type: ignore[union-attr]
        for status in Status:
            got = session.run(
                f"list targets where status = {status.value} as of {t!r}").rows
            assert [r["id"] for r in got] == sorted(
                x for x in targets if rows.status(x, t) is status), (status, t)


def test_query_language_as_of_navigation(mission: MissionStore, rows: Rows) -> None:
    session = Session(mission)
    # a feature pruned at 4.5 is reachable at 4.5 - eps, not at 4.5
    ref = "visit front-bumper-0 in Level-0 of car-0"
    assert session.run(f"{ref} as of {4.5 - EPS!r}").terminal.feature == \
        "car-0/Level-0/pose-1/front-bumper-0"
    with pytest.raises(UnknownNameError, match="front-bumper-0"):
        session.run(f"{ref} as of 4.5")
    # the display label carries the status of the view's time: I from t_inspected on
    assert session.run("visit Target-D-car-0 as of 3.999").terminal.target == "car-0"
    assert session.run("visit Target-I-car-0 as of 4").terminal.target == "car-0"
    with pytest.raises(StatusMismatchError, match="detected"):
        session.run("visit Target-I-car-0 as of 3.999")


def test_stats_while_a_local_graph_is_empty_between_two_children(tmp_path: Path) -> None:
    """A pose's only feature is pruned at 2, another is observed from it at 3: in between the
    pose's Feature graph is empty, so its parent copy does not count (order = 0)."""
    with MissionStore.create(tmp_path / "m") as store:
        with store.transaction(t=1) as tx:
            tx.add(Target("car-0", "car", (5, 0, 0.7), 0.9, 10, (64, 48)))
            tx.add(TargetEdge("agent", "car-0", EdgeKind.SYMBOLIC))
            level = tx.add(Level("car-0", 0, (5, 0, 0.7)))
            tx.add(LevelEdge("car-0", level, EdgeKind.SYMBOLIC))
            pose = tx.add(Pose(level, 0, (2, 0, 0.7, 0, 0, 0, 1)))
            tx.add(PoseEdge(level, pose))
            tx.add(Feature(pose, "hood-0", "hood", (5, 0, 1), 0.8, 5))
        with store.transaction(t=2) as tx:
            tx.prune(f"{pose}/hood-0", reason="misdetection")
        with store.transaction(t=3) as tx:
            tx.add(Feature(pose, "hood-1", "hood", (5, 0, 1), 0.9, 6))
        rows = read_rows(store)
        for t in (1.0, 1.5, 2.0, 2.5, 3.0, 3.5):
            s = store.at(t).stats()[Layer.FEATURE]
            assert (s.order, s.order_union, s.size, s.local_graphs) == \
                expected_stats(rows, t)[Layer.FEATURE], t


def test_stats_while_a_long_lived_child_spans_a_short_one(tmp_path: Path) -> None:
    """hood-0 lives throughout, hood-1 lives over [2, 3), hood-2 appears at 4: the pose's
    Feature graph is never empty, so its parent copy counts once at every instant."""
    with MissionStore.create(tmp_path / "m") as store:
        with store.transaction(t=1) as tx:
            tx.add(Target("car-0", "car", (5, 0, 0.7), 0.9, 10, (64, 48)))
            tx.add(TargetEdge("agent", "car-0", EdgeKind.SYMBOLIC))
            level = tx.add(Level("car-0", 0, (5, 0, 0.7)))
            tx.add(LevelEdge("car-0", level, EdgeKind.SYMBOLIC))
            pose = tx.add(Pose(level, 0, (2, 0, 0.7, 0, 0, 0, 1)))
            tx.add(PoseEdge(level, pose))
            tx.add(Feature(pose, "hood-0", "hood", (5, 0, 1), 0.8, 5))
        with store.transaction(t=2) as tx:
            tx.add(Feature(pose, "hood-1", "hood", (5, 0.5, 1), 0.8, 5))
        with store.transaction(t=3) as tx:
            tx.prune(f"{pose}/hood-1", reason="misdetection")
        with store.transaction(t=4) as tx:
            tx.add(Feature(pose, "hood-2", "hood", (5, -0.5, 1), 0.9, 6))
        rows = read_rows(store)
        for t in (1.0, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0):
            s = store.at(t).stats()[Layer.FEATURE]
            assert (s.order, s.order_union, s.size, s.local_graphs) == \
                expected_stats(rows, t)[Layer.FEATURE], t
