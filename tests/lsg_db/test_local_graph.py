"""Local graphs served from the mirror: shape, frontier, adjacency, cache invalidation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from lsg_db import (
    EdgeKind,
    Layer,
    MissionStore,
    Pose,
    PoseEdge,
    UnknownNodeError,
    ValidationError,
)


def test_pose_graph_of_the_two_car_fixture(two_car: MissionStore) -> None:
    g = two_car.local_graph(Layer.POSE, "car-1/Level-0")
    assert g.frontier == "car-1/Level-0" and g.ids[0] == g.parent
    assert g.order == 23 and g.size == 23  # level + 22 poses; level–first, chain, last–level
    assert g.positions.shape == (23, 3) and not g.positions.flags.writeable
    a = g.adjacency
    assert (a != a.T).nnz == 0
    dist = dijkstra(a, indices=0)
    assert np.isfinite(dist).all()
    first, last = g.index["car-1/Level-0/pose-0"], g.index["car-1/Level-0/pose-21"]
    assert a[0, first] > 0 and a[0, last] > 0


def test_target_graph_and_symbolic_edges(two_car: MissionStore) -> None:
    g = two_car.local_graph(Layer.TARGET)
    kinds = sorted(k.value for k in g.edge_kind)
    assert kinds == ["symbolic", "symbolic", "traversal"]
    assert g.adjacency.nnz == 2  # only the traversal edge carries a length
    assert g.adjacency[g.index["car-0"], g.index["car-1"]] == pytest.approx(9.798, abs=1e-3)


def test_wrong_parent_is_a_clear_error(two_car: MissionStore) -> None:
    with pytest.raises(ValidationError, match="nest in Level nodes"):
        two_car.local_graph(Layer.POSE, "car-1")
    with pytest.raises(UnknownNodeError, match="no node"):
        two_car.local_graph(Layer.POSE, "car-7/Level-0")
    with pytest.raises(ValidationError, match="needs its parent"):
        two_car.local_graph(Layer.POSE)
    with pytest.raises(UnknownNodeError, match="not alive"):
        two_car.local_graph(Layer.LEVEL, "truck-0")


def test_commit_invalidates_only_the_changed_graph(store: MissionStore) -> None:
    from lsg_db import Level, LevelEdge, Target, TargetEdge

    with store.transaction(t=1) as tx:
        tx.add(Target("car-0", "car", (5, 0, 0.7), 0.9, 10, (64, 48)))
        tx.add(TargetEdge("agent", "car-0", EdgeKind.SYMBOLIC))
        tx.add(Level("car-0", 0, (5, 0, 0.7)))
        tx.add(LevelEdge("car-0", "car-0/Level-0", EdgeKind.SYMBOLIC))
        tx.add(Pose("car-0/Level-0", 0, (3, 0, 0.7, 0, 0, 0, 1)))
    target_graph = store.local_graph(Layer.TARGET)
    poses = store.local_graph(Layer.POSE, "car-0/Level-0")
    assert store.local_graph(Layer.TARGET) is target_graph  # cached
    with store.transaction(t=2) as tx:
        tx.add(Pose("car-0/Level-0", 1, (3, 1, 0.7, 0, 0, 0, 1)))
        tx.add(PoseEdge("car-0/Level-0/pose-0", "car-0/Level-0/pose-1"))
    assert store.local_graph(Layer.TARGET) is target_graph
    updated = store.local_graph(Layer.POSE, "car-0/Level-0")
    assert updated is not poses and updated.order == 3 and updated.size == 1
    assert poses.order == 2  # a graph handed out earlier does not change under its holder
    assert store.at(1.5).local_graph(Layer.POSE, "car-0/Level-0").order == 2


def test_past_graphs_are_reused_until_the_mission_changes(store: MissionStore) -> None:
    from lsg_db import Target

    with store.transaction(t=1) as tx:
        tx.add(Target("car-0", "car", (5, 0, 0.7), 0.9, 10, (64, 48)))
    past = store.at(1.0).local_graph(Layer.TARGET)
    assert store.at(1.0).local_graph(Layer.TARGET) is past
    with store.transaction(t=2) as tx:
        tx.add(Target("car-1", "car", (9, 0, 0.7), 0.9, 10, (64, 48)))
    again = store.at(1.0).local_graph(Layer.TARGET)
    assert again is not past and again.ids == past.ids == ("agent", "car-0")
    assert store.at(2.0).local_graph(Layer.TARGET).ids == ("agent", "car-0", "car-1")
