"""Order and size per layer, now, as of t, and over time, on hand-checked graphs."""

from __future__ import annotations

import pytest

from lsg_db import (
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    LayerStats,
    Level,
    LevelEdge,
    MissionStore,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
)


def counts(stats: dict[Layer, LayerStats]) -> dict[str, tuple[int, int, int]]:
    return {layer.value: (s.order, s.order_union, s.size) for layer, s in stats.items()}


@pytest.fixture
def small(store: MissionStore) -> MissionStore:
    """t=1: car-0 and car-1 detected; t=2: car-1 pruned; t=3: car-0 gets a level with two poses;
    t=4: one feature; t=5: car-0 inspected."""
    with store.transaction(t=1) as tx:
        for label, x in (("car-0", 5.0), ("car-1", 7.0)):
            tx.add(Target(label, "car", (x, 0, 0.7), 0.8, 100, (64, 48)))
            tx.add(TargetEdge("agent", label, EdgeKind.SYMBOLIC))
    with store.transaction(t=2) as tx:
        tx.prune("car-1", reason="within d_valid of car-0")
    with store.transaction(t=3) as tx:
        tx.add(Level("car-0", 0, (5, 0, 0.7)))
        tx.add(LevelEdge("car-0", "car-0/Level-0", EdgeKind.SYMBOLIC))
        for i in range(2):
            tx.add(Pose("car-0/Level-0", i, (3, i, 0.7, 0, 0, 0, 1)))
        tx.add(PoseEdge("car-0/Level-0", "car-0/Level-0/pose-0"))
        tx.add(PoseEdge("car-0/Level-0/pose-0", "car-0/Level-0/pose-1"))
        tx.add(PoseEdge("car-0/Level-0/pose-1", "car-0/Level-0"))
    with store.transaction(t=4) as tx:
        tx.add(Feature("car-0/Level-0/pose-1", "hood-0", "hood", (4, 0, 1), 0.9, 10))
        tx.add(FeatureEdge("car-0/Level-0/pose-1", "car-0/Level-0/pose-1/hood-0",
                           EdgeKind.SYMBOLIC))
    with store.transaction(t=5) as tx:
        tx.set_status("car-0", Status.INSPECTED, polygon=[(3, 0), (3, 1), (7, 0)])
    return store


EXPECTED = {  # (cumulative order, union order, size) per layer, counted by hand
    0.5: {"target": (1, 1, 0), "level": (0, 0, 0), "pose": (0, 0, 0), "feature": (0, 0, 0)},
    1.0: {"target": (3, 3, 2), "level": (0, 0, 0), "pose": (0, 0, 0), "feature": (0, 0, 0)},
    2.0: {"target": (2, 2, 1), "level": (0, 0, 0), "pose": (0, 0, 0), "feature": (0, 0, 0)},
    3.0: {"target": (2, 2, 1), "level": (2, 1, 1), "pose": (3, 2, 3), "feature": (0, 0, 0)},
    4.5: {"target": (2, 2, 1), "level": (2, 1, 1), "pose": (3, 2, 3), "feature": (2, 1, 1)},
}


@pytest.mark.parametrize("t", sorted(EXPECTED))
def test_stats_as_of_t(small: MissionStore, t: float) -> None:
    assert counts(small.at(t).stats()) == EXPECTED[t]


def test_live_stats_equal_the_latest_time(small: MissionStore) -> None:
    assert counts(small.stats()) == EXPECTED[4.5]
    assert small.stats()[Layer.FEATURE].local_graphs == 1


def test_status_and_graphs_as_of_t(small: MissionStore) -> None:
    assert small.at(1.5).status("car-1") is Status.DETECTED
    assert small.at(2.0).status("car-1") is Status.PRUNED
    assert small.at(4.9).status("car-0") is Status.DETECTED
    assert small.at(5.0).status("car-0") is Status.INSPECTED
    assert small.at(1.5).local_graph(Layer.TARGET).ids == ("agent", "car-0", "car-1")
    assert small.at(2.5).local_graph(Layer.TARGET).ids == ("agent", "car-0")
    assert small.at(1.5).targets() == ["car-0", "car-1"]
    assert small.targets(Status.PRUNED) == ["car-1"]


def test_timeline(small: MissionStore) -> None:
    rows = small.timeline().to_pylist()
    times = sorted({r["t"] for r in rows})
    assert times == [0.0, 1.0, 2.0, 3.0, 4.0]  # t=5 changes a status, not a count
    table = {(r["t"], r["layer"]): (r["order"], r["order_union"], r["size"]) for r in rows}
    for t, expected in ((1.0, EXPECTED[1.0]), (2.0, EXPECTED[2.0]), (3.0, EXPECTED[3.0]),
                        (4.0, EXPECTED[4.5])):
        assert {layer: table[(t, layer)] for layer in expected} == expected
    assert table[(0.0, "target")] == (1, 1, 0)


def test_two_car_cumulative_vs_union(two_car: MissionStore) -> None:
    """The paper counts each local graph's parent copy (Table I: Level 2/4, Pose 45/47 ...)."""
    s = two_car.stats()
    assert (s[Layer.TARGET].order, s[Layer.TARGET].size) == (3, 3)
    assert (s[Layer.LEVEL].order, s[Layer.LEVEL].order_union, s[Layer.LEVEL].size) == (4, 2, 2)
    poses = s[Layer.POSE]
    assert poses.order_union == 45 and poses.order == 47 and poses.local_graphs == 2
    # feature graphs counted from the rows: one per pose that has a live feature, each with its
    # pose's copy (order) beside its features (union)
    [row] = two_car.query("MATCH (f:Feature) WHERE f.t_removed IS NULL RETURN count(f) AS n, "
                          "count(DISTINCT f.parent) AS graphs").to_pylist()
    features = s[Layer.FEATURE]
    assert row["graphs"] > 1
    assert (features.order_union, features.local_graphs) == (row["n"], row["graphs"])
    assert features.order == row["n"] + row["graphs"]
    union_total = sum(x.order_union for x in s.values())
    n_nodes = sum(two_car.query(f"MATCH (n:{t}) WHERE n.t_removed IS NULL RETURN count(n) AS c")
                  .to_pylist()[0]["c"] for t in ("Agent", "Target", "Level", "Pose", "Feature"))
    assert union_total == n_nodes
