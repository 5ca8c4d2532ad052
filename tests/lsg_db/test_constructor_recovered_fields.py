"""Each field recovery rebuilds, checked where a wrong rebuild would show: after a reopen, and
with tombstones and orders that the straightforward reading gets wrong."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from lsg_db import (
    Detection,
    EdgeKind,
    Layer,
    LSGConstructor,
    MissionStore,
    PartObservation,
    PruneRule,
)

Q = (0.0, 0.0, 0.0, 1.0)
W, H = 64, 48


def det(x: float, *, cls: str = "car", conf: float = 0.8, area: int = 1000) -> Detection:
    return Detection(cls, (x, 0.0, 0.75), conf, area, (W, H))


def part(cls: str) -> PartObservation:
    return PartObservation(cls, (0.0, 0.0, 0.5), 0.9, 100)


def inspect_square(c: LSGConstructor, t: float, target: str, x: float) -> float:
    """Inspect ``target`` with three poses around x; returns the time after it."""
    c.start_inspection(t, target)
    c.open_level(t, 0.7)
    for k, (dx, dy) in enumerate([(-2, -2), (2, -2), (0, 2)]):
        c.add_view_pose(t + 1 + k, (x + dx, dy, 0.7, *Q))
    c.finish_inspection(t + 4)
    return t + 5


def test_current_inspected_is_the_latest_inspection_not_the_latest_target(
        tmp_path: Path) -> None:
    """car-1 (registered with car-0, larger id) is inspected first, car-0 last: local
    exploration after a reopen runs around car-0."""
    with MissionStore.create(tmp_path / "m") as store:
        c = LSGConstructor(store)
        c.register_detections(1, [det(0), det(40)])
        t = inspect_square(c, 2, "car-1", 40)
        inspect_square(c, t, "car-0", 0)
        assert c.current_inspected == "car-0"
    with MissionStore.open(tmp_path / "m") as store:
        c = LSGConstructor(store)
        assert c.current_inspected == "car-0"
        # and it is what exploration uses: a sighting of car-1 links car-0 to car-1
        edges = c.observe_targets(20, [(40.2, 0.1, 0.75)])
        assert [(e.u, e.v) for e in edges] == [("car-0", "car-1")]


def test_a_tombstoned_level_keeps_its_index(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as store:
        c = LSGConstructor(store)
        c.register_detections(1, [det(0)])
        c.start_inspection(2, "car-0")
        c.open_level(2, 0.7)
        for k, (x, y) in enumerate([(-2, -2), (2, -2), (0, 2)]):
            c.add_view_pose(3 + k, (x, y, 0.7, *Q))
        assert c.open_level(6, 2.0) == "car-0/Level-1"  # closes Level-0
        c.add_view_pose(7, (0, 0, 2.0, *Q))
        with store.transaction(t=8) as tx:  # another writer drops Level-1
            tx.prune("car-0/Level-1", reason="bad altitude")
    with MissionStore.open(tmp_path / "m") as store:
        c = LSGConstructor(store)
        assert (c.inspecting, c.current_level, c.level_open, c.current_pose) == (
            "car-0", "car-0/Level-0", False, "car-0/Level-0/pose-2")
        assert c.open_level(9, 2.5) == "car-0/Level-2"
        assert ("car-0/Level-0", "car-0/Level-2", EdgeKind.WEIGHTED, pytest.approx(1.8)) in list(
            store.local_graph(Layer.LEVEL, "car-0").edges())
        c.add_view_pose(10, (0, 0, 2.5, *Q))
        assert c.finish_inspection(11).levels == 2


def test_tombstoned_poses_and_features_keep_their_indices(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as store:
        c = LSGConstructor(store)
        c.register_detections(1, [det(0)])
        c.start_inspection(2, "car-0")
        c.open_level(2, 0.7)
        c.add_view_pose(3, (-2, -2, 0.7, *Q), observations=[part("hood")])
        c.add_view_pose(4, (2, -2, 0.7, *Q), observations=[part("hood")])
        c.add_view_pose(5, (0, 2, 0.7, *Q), observations=[part("hood"), part("door")])
        with store.transaction(t=6) as tx:  # another writer drops the last pose
            tx.prune("car-0/Level-0/pose-2", reason="blurred")
    with MissionStore.open(tmp_path / "m") as store:
        c = LSGConstructor(store)
        assert (c.current_level, c.level_open, c.current_pose) == (
            "car-0/Level-0", True, "car-0/Level-0/pose-1")
        assert c.next_feature_label("car-0/Level-0", "hood") == "hood-3"
        assert c.next_feature_label("car-0/Level-0", "door") == "door-1"
        view = c.add_view_pose(7, (-2, 2, 0.7, *Q), observations=[part("hood")])
        assert view.pose == "car-0/Level-0/pose-3"
        assert view.features == ("car-0/Level-0/pose-3/hood-3",)
        assert ("car-0/Level-0/pose-1", "car-0/Level-0/pose-3", EdgeKind.WEIGHTED,
                pytest.approx(math.hypot(4, 4))) in list(
                    store.local_graph(Layer.POSE, "car-0/Level-0").edges())


def test_target_attributes_drive_the_prune_and_rank_after_a_reopen(tmp_path: Path) -> None:
    """Confidence, mask area and image size are read back for the rules: the prune's better
    node and the utility are the ones computed by hand from what was registered."""
    with MissionStore.create(tmp_path / "m") as store:
        c = LSGConstructor(store)
        c.register_detections(1, [det(0, conf=0.6, area=1000), det(2, conf=0.6, area=2000),
                                  det(50, cls="truck", conf=0.9, area=500)])
    with MissionStore.open(tmp_path / "m") as store:
        c = LSGConstructor(store, d_valid=5.0)
        (decision,) = c.prune(2)
        assert (decision.target, decision.rule, decision.by) == (
            "car-0", PruneRule.NEIGHBOURHOOD, "car-1")
        assert decision.distance == 2.0
        assert "equal confidence (0.6) and a larger mask area" in decision.reason
        ranked = c.rank((40.0, 0.0, 0.75))
    # by hand: P = 1/|x - robot|, A = mask/(W*H), N = 1/(mean distance to the others) = 1/48
    expected = {"car-1": 1 / 38 + 2000 / (W * H) + 1 / 48,
                "truck-0": 1 / 10 + 500 / (W * H) + 1 / 48}
    assert [r.target for r in ranked] == sorted(expected, key=lambda k: -expected[k])
    for r in ranked:
        assert math.isclose(r.utility, expected[r.target], rel_tol=1e-12)
