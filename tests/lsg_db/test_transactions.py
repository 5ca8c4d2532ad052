"""Frames are validated as they are built and written all or nothing."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from lsg_db import (
    DuplicateLabelError,
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    Level,
    LevelEdge,
    LSGError,
    MissionStore,
    Pose,
    PoseEdge,
    ReadOnlyError,
    Status,
    StatusTransitionError,
    Target,
    TargetEdge,
    TransactionError,
    UnknownNodeError,
    ValidationError,
)

TABLES = ("Agent", "Target", "Level", "Pose", "Feature")
EDGES = ("TARGET_EDGE", "LEVEL_EDGE", "POSE_EDGE", "FEATURE_EDGE")


def car(label: str = "car-0", x: float = 5.0, **kw: object) -> Target:
    return Target(label, "car", (x, 0, 0.7), 0.9, 1000, (640, 480), **kw)  # type: ignore[arg-type]


def written(store: MissionStore) -> tuple[object, ...]:
    """Everything a commit can change: database rows, mirror counts, image files."""
    rows = tuple(store.query(f"MATCH (n:{t}) RETURN n.id, n.t_removed, n.status"
                             if t == "Target" else f"MATCH (n:{t}) RETURN n.id, n.t_removed")
                 .to_pylist().__repr__() for t in TABLES)
    edges = tuple(store.query(f"MATCH ()-[e:{e}]->() RETURN count(e)").to_pylist()[0]
                  for e in EDGES)
    stats = tuple((s.order, s.size) for s in store.stats().values())
    images = tuple(sorted(str(p) for p in (store.path / "images").rglob("*")))
    return rows, edges, stats, images, store.local_graph(Layer.TARGET).ids


def inspected_car(store: MissionStore, label: str, x: float, t: float) -> str:
    with store.transaction(t=t) as tx:
        c = tx.add(car(label, x))
        tx.add(TargetEdge(store.agent, c, EdgeKind.SYMBOLIC))
        lv = tx.add(Level(c, 0, (x, 0, 0.7)))
        tx.add(LevelEdge(c, lv, EdgeKind.SYMBOLIC))
        p = tx.add(Pose(lv, 0, (x - 2, 0, 0.7, 0, 0, 0, 1)))
        tx.add(PoseEdge(lv, p))
        tx.set_status(c, Status.INSPECTED, polygon=[(x - 2, -2), (x + 2, -2), (x, 2)])
    return c


def test_frame_builds_local_graphs(store: MissionStore) -> None:
    c = inspected_car(store, "car-0", 5.0, 1.0)
    with store.transaction(t=2.0) as tx:
        p = "car-0/Level-0/pose-0"
        f = tx.add(Feature(p, "hood-0", "hood", (4, 0, 1), 0.8, 300))
        tx.add(FeatureEdge(p, f, EdgeKind.SYMBOLIC))
    assert store.status(c) is Status.INSPECTED
    g = store.local_graph(Layer.FEATURE, p)
    assert g.ids == (p, f) and g.frontier == p and g.size == 1
    assert np.isnan(g.edge_weight[0])
    pg = store.local_graph(Layer.POSE, "car-0/Level-0")
    assert pg.edge_weight[0] == pytest.approx(2.0)  # Euclidean when no weight is given


BAD_FRAMES: dict[str, tuple[type[LSGError], Callable[..., object]]] = {
    "unknown parent": (ValidationError, lambda tx: tx.add(Level("car-9", 0, (0, 0, 0)))),
    "parent of the wrong table": (
        ValidationError, lambda tx: tx.add(Pose("car-0", 0, (0, 0, 0, 0, 0, 0, 1)))),
    "duplicate label": (DuplicateLabelError, lambda tx: tx.add(car("car-0"))),
    "feature of a missing pose": (
        ValidationError,
        lambda tx: tx.add(Feature("car-0/Level-0/pose-7", "hood-0", "hood", (0, 0, 0), 0.5, 1))),
    "edge across local graphs": (
        ValidationError,
        lambda tx: tx.add(PoseEdge("car-0/Level-0/pose-0", "car-1/Level-0/pose-0"))),
    "edge of the wrong kind": (
        ValidationError, lambda tx: tx.add(PoseEdge("car-0/Level-0", "car-0/Level-0/pose-0",
                                                    EdgeKind.SYMBOLIC))),
    "edge of the wrong layer": (
        ValidationError, lambda tx: tx.add(LevelEdge("car-0/Level-0", "car-0/Level-0/pose-0"))),
    "duplicate edge": (
        ValidationError, lambda tx: tx.add(PoseEdge("car-0/Level-0/pose-0", "car-0/Level-0"))),
    "edge to a missing node": (
        ValidationError, lambda tx: tx.add(TargetEdge("agent", "car-5", EdgeKind.SYMBOLIC))),
    "traversal edge to a detected target": (
        ValidationError, lambda tx: tx.add(TargetEdge("car-0", "car-2", EdgeKind.TRAVERSAL))),
    "inspected target pruned": (StatusTransitionError, lambda tx: tx.prune("car-0", reason="x")),
    "inspected target back to detected": (
        StatusTransitionError, lambda tx: tx.set_status("car-0", Status.DETECTED)),
    "inspection without a polygon": (
        ValidationError, lambda tx: tx.set_status("car-2", Status.INSPECTED)),
    "level under a pruned target": (
        ValidationError, lambda tx: tx.add(Level("truck-0", 0, (0, 0, 0)))),
    "agent pruned": (ValidationError, lambda tx: tx.prune("agent", reason="x")),
    "status of a non-target": (
        UnknownNodeError, lambda tx: tx.set_status("car-0/Level-0", Status.INSPECTED)),
    "prune without a reason": (ValidationError, lambda tx: tx.prune("car-2", reason=" ")),
}


@pytest.fixture
def populated(store: MissionStore) -> MissionStore:
    inspected_car(store, "car-0", 5.0, 1.0)
    inspected_car(store, "car-1", 15.0, 2.0)
    with store.transaction(t=3.0) as tx:
        tx.add(car("car-2", 30.0))
        tx.add(Target("truck-0", "truck", (40, 0, 0.7), 0.5, 10, (640, 480)))
    with store.transaction(t=3.5) as tx:
        tx.prune("truck-0", reason="duplicate")
    return store


@pytest.mark.parametrize("case", sorted(BAD_FRAMES))
def test_bad_frame_raises_and_writes_nothing(populated: MissionStore, case: str) -> None:
    error, bad = BAD_FRAMES[case]
    before = written(populated)
    with pytest.raises(error), populated.transaction(t=10.0) as tx:
        tx.add(car("car-3", 50.0, image=np.zeros((8, 8, 3), np.uint8)))  # a good part first
        bad(tx)
    assert written(populated) == before
    with populated.transaction(t=11.0) as tx:  # and the store goes on accepting frames
        tx.add(car("car-3", 50.0))
    assert "car-3" in populated.local_graph(Layer.TARGET).ids


def test_exception_inside_block_writes_nothing(populated: MissionStore) -> None:
    before = written(populated)
    with pytest.raises(RuntimeError, match="robot fell over"), populated.transaction(t=10) as tx:
        tx.add(car("car-3", 50.0, image=np.zeros((8, 8, 3), np.uint8)))
        raise RuntimeError("robot fell over")
    assert written(populated) == before


def test_engine_failure_mid_commit_rolls_back(populated: MissionStore, tmp_path: Path) -> None:
    """A statement the engine rejects at commit time loses the whole frame, images included."""
    before = written(populated)
    with pytest.raises(LSGError), populated.transaction(t=10) as tx:
        tx.add(car("car-3", 50.0, image=np.zeros((8, 8, 3), np.uint8)))
        tx._statements.append(("CREATE (:Target {id: 'car-0'})", {}, "a conflicting row"))
    assert written(populated) == before
    assert not (populated.path / "images" / "car-3.png").exists()


def test_time_never_goes_backwards(populated: MissionStore) -> None:
    with pytest.raises(TransactionError, match="earlier"), populated.transaction(t=1.0):
        pass
    for t in (float("nan"), -1.0, "soon"):
        with pytest.raises(TransactionError), populated.transaction(t=t):  # type: ignore[arg-type]
            pass


def test_one_transaction_at_a_time(populated: MissionStore) -> None:
    with populated.transaction(t=10) as tx:
        with pytest.raises(TransactionError, match="already open"), populated.transaction(t=10):
            pass
        tx.add(car("car-3", 50.0))
    with pytest.raises(TransactionError, match="committed"):
        tx.add(car("car-4", 60.0))


def test_prune_tombstones_and_cascades(store: MissionStore) -> None:
    with store.transaction(t=1) as tx:
        c = tx.add(car("car-0"))
        tx.add(TargetEdge(store.agent, c, EdgeKind.SYMBOLIC))
        lv = tx.add(Level(c, 0, (5, 0, 0.7)))
    with store.transaction(t=2) as tx:
        removed = tx.prune(c, reason="misdetection")
    assert removed == [c, lv]
    assert store.status(c) is Status.PRUNED and not store.alive(lv)
    node = store.node(c)
    assert node.t_removed == 2.0 and node.properties["removed_reason"] == "misdetection"
    assert node.properties["status"] == "pruned"
    assert store.local_graph(Layer.TARGET).ids == ("agent",)
    assert store.at(1.5).local_graph(Layer.TARGET).ids == ("agent", c)
    assert store.query("MATCH (n:Target) RETURN count(n) AS n").to_pylist() == [{"n": 1}]


def test_status_transitions(store: MissionStore) -> None:
    inspected_car(store, "car-0", 5.0, 1.0)
    node = store.node("car-0")
    assert node.status is Status.INSPECTED and node.display_label == "Target-I-car-0"
    assert node.properties["t_inspected"] == 1.0
    assert node.properties["polygon"] == [[3.0, -2.0], [7.0, -2.0], [5.0, 2.0]]
    with store.transaction(t=2) as tx:
        tx.add(car("car-1", 20))
        tx.set_status("car-1", Status.PRUNED, reason="inside car-0's polygon")
    assert store.status("car-1") is Status.PRUNED


def test_read_only_store_refuses_writes(two_car: MissionStore) -> None:
    with pytest.raises(ReadOnlyError), two_car.transaction(t=1000):
        pass


def test_images_are_written_and_referenced(store: MissionStore) -> None:
    image = np.arange(48, dtype=np.uint8).reshape(4, 4, 3)
    with store.transaction(t=1) as tx:
        tx.add(car("car-0", image=image))
    path = store.image_path("car-0")
    assert path is not None and path == store.path / "images" / "car-0.png"
    from PIL import Image

    assert np.array_equal(np.asarray(Image.open(path)), image)
    assert store.image_path("agent") is None
