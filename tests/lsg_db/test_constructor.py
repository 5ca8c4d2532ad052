"""The LSG constructor's rules, each checked against hand-computed expectations."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from lsg_db import (
    Candidate,
    Detection,
    EdgeKind,
    Layer,
    LSGConstructor,
    MissionStore,
    PartObservation,
    PruneRule,
    Status,
    StatusTransitionError,
    TransactionError,
    TraversalEdge,
    UnknownNodeError,
    UtilityWeights,
    ValidationError,
)

TABLES = ("Agent", "Target", "Level", "Pose", "Feature")
EDGES = ("TARGET_EDGE", "LEVEL_EDGE", "POSE_EDGE", "FEATURE_EDGE")
SIZE = (640, 480)  # 307200 pixels
Q = (0.0, 0.0, 0.0, 1.0)


def det(x: float, y: float = 0.0, z: float = 0.0, *, cls: str = "car", conf: float = 0.8,
        area: int = 30720, **kw: object) -> Detection:
    return Detection(cls, (x, y, z), conf, area, SIZE, **kw)  # type: ignore[arg-type]


def rows(store: MissionStore) -> tuple[object, ...]:
    """Every row a write can touch: node ids with lifetime and status, edge rows, stats."""
    nodes = tuple(repr(store.query(
        f"MATCH (n:{t}) RETURN n.id, n.t_removed"
        + (", n.status, n.utility, n.polygon_x, n.polygon_y" if t == "Target" else "")
        + " ORDER BY n.id"
    ).to_pylist()) for t in TABLES)
    edges = tuple(repr(store.query(
        f"MATCH (a)-[e:{e}]->(b) RETURN a.id, b.id, e.kind, e.weight ORDER BY a.id, b.id"
    ).to_pylist()) for e in EDGES)
    images = tuple(sorted(str(p) for p in (store.path / "images").rglob("*")))
    return nodes, edges, images, store.stats()


def inspect_ring(c: LSGConstructor, t: float, target: str,
                 corners: list[tuple[float, float]], height: float = 0.7) -> float:
    """Inspect ``target`` with one level whose view poses stand at ``corners``."""
    c.start_inspection(t, target)
    c.open_level(t, height)
    for x, y in corners:
        t += 1
        c.add_view_pose(t, (x, y, height, *Q))
    t += 1
    c.finish_inspection(t)
    return t


def square(cx: float, cy: float, r: float = 2.0) -> list[tuple[float, float]]:
    return [(cx - r, cy - r), (cx + r, cy - r), (cx + r, cy + r), (cx - r, cy + r)]


@pytest.fixture
def c(store: MissionStore) -> LSGConstructor:
    return LSGConstructor(store)


# ----------------------------------------------------------------------------- registration
def test_labels_count_per_class_and_continue(store: MissionStore, c: LSGConstructor) -> None:
    reg = c.register_detections(1.0, [det(0), det(20, cls="truck"), det(40)])
    assert reg.targets == ("car-0", "truck-0", "car-1") == reg.registered
    assert reg.duplicate_of == (None, None, None) and reg.traversal_edges == ()
    assert c.register_detections(2.0, [det(60), det(80, cls="truck")]).registered == (
        "car-2", "truck-1")
    graph = store.local_graph(Layer.TARGET)
    assert graph.ids == ("agent", "car-0", "truck-0", "car-1", "car-2", "truck-1")
    assert sorted(graph.edges()) == sorted(
        ("agent", t, EdgeKind.SYMBOLIC, None) for t in graph.children)
    assert all(store.status(t) is Status.DETECTED for t in graph.children)


def test_registered_attributes(store: MissionStore, c: LSGConstructor) -> None:
    image = np.full((24, 32, 3), 200, dtype=np.uint8)
    c.register_detections(1.5, [Detection("car", (4.0, 2.0, 0.8), 0.75, 5000, (320, 240),
                                          image=image)])
    props = store.node("car-0").properties
    assert (props["class"], props["confidence"], props["mask_area"], props["image_width"],
            props["image_height"], props["status"], props["t_created"]) == (
        "car", 0.75, 5000, 320, 240, "detected", 1.5)
    assert props["position"] == [4.0, 2.0, 0.8] and props["utility"] is None
    path = store.image_path("car-0")
    assert path is not None and path.is_file()


def test_pruned_labels_are_never_reused(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, conf=0.9), det(1, conf=0.5)])
    assert [d.target for d in c.prune(2.0)] == ["car-1"]
    assert c.next_label("car") == "car-2"
    assert c.register_detections(3.0, [det(50)]).registered == ("car-2",)
    assert LSGConstructor(store).next_label("car") == "car-3"


# ----------------------------------------------------------------------------- prune: d_valid
def test_two_detections_at_exactly_d_valid_share_a_neighbourhood(
        store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, 0, conf=0.9), det(3, 4, conf=0.6)])  # d = 5.0 exactly
    (decision,) = c.prune(2.0)
    assert (decision.target, decision.rule, decision.by, decision.distance) == (
        "car-1", PruneRule.NEIGHBOURHOOD, "car-0", 5.0)
    assert store.targets(Status.DETECTED) == ["car-0"]


def test_just_beyond_d_valid_both_stay(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, 0, conf=0.9), det(3, 4.001, conf=0.6)])
    assert c.prune(2.0) == ()
    assert store.targets(Status.DETECTED) == ["car-0", "car-1"]


def test_d_valid_is_configurable_and_three_dimensional(store: MissionStore) -> None:
    c = LSGConstructor(store, d_valid=2.0)
    c.register_detections(1.0, [det(0, 0, 0, conf=0.9), det(0, 0, 2.5, conf=0.6),
                                det(10, 0, 0, conf=0.9), det(11, 1, 1, conf=0.6)])
    # 2.5 m apart vertically: beyond 2 m; sqrt(3) = 1.73 m: within
    assert [(d.target, d.by) for d in c.prune(2.0)] == [("car-3", "car-2")]


def test_higher_confidence_wins_over_larger_area(store: MissionStore,
                                                 c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, conf=0.6, area=90000), det(2, conf=0.7, area=1000)])
    (decision,) = c.prune(2.0)
    assert (decision.target, decision.by) == ("car-0", "car-1")
    assert "higher confidence" in decision.reason and "smaller mask area" in decision.reason


def test_equal_confidence_larger_area_wins(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, conf=0.7, area=1000), det(2, conf=0.7, area=2000)])
    (decision,) = c.prune(2.0)
    assert (decision.target, decision.by) == ("car-0", "car-1")
    assert "equal confidence" in decision.reason and "larger mask area" in decision.reason


def test_mask_area_compares_as_a_fraction_of_the_image(store: MissionStore,
                                                       c: LSGConstructor) -> None:
    c.register_detections(1.0, [Detection("car", (0, 0, 0), 0.7, 2000, (640, 480)),  # 0.65%
                                Detection("car", (1, 0, 0), 0.7, 1000, (160, 120))])  # 5.2%
    assert [(d.target, d.by) for d in c.prune(2.0)] == [("car-0", "car-1")]


def test_equal_confidence_and_area_keeps_the_earlier(store: MissionStore,
                                                     c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(10)])
    c.register_detections(2.0, [det(0), det(1)])  # same frame: id order breaks the tie
    c.register_detections(3.0, [det(12)])
    decisions = c.prune(4.0)
    assert {d.target: d.by for d in decisions} == {"car-2": "car-1", "car-3": "car-0"}
    assert all(d.reason.endswith("has equal confidence and mask area and was registered "
                                 "earlier") for d in decisions)
    assert store.targets(Status.DETECTED) == ["car-0", "car-1"]


def test_neighbourhoods_are_class_agnostic(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(6, 2, conf=0.91, area=42000),
                                det(7.2, 1.6, cls="truck", conf=0.41, area=3100)])
    (decision,) = c.prune(8.0)
    assert (decision.target, decision.by) == ("truck-0", "car-0")
    assert decision.distance == pytest.approx(math.hypot(1.2, 0.4))


def test_chains_are_resolved_best_first(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, conf=0.9), det(4, conf=0.8), det(8, conf=0.7)])
    assert [(d.target, d.by) for d in c.prune(2.0)] == [("car-1", "car-0")]
    assert store.targets(Status.DETECTED) == ["car-0", "car-2"]  # 8 m apart


def test_pruned_targets_are_tombstoned_with_the_reason(store: MissionStore,
                                                       c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, conf=0.9), det(3, conf=0.5)])
    c.prune(2.5)
    node = store.node("car-1")
    assert node.t_removed == 2.5 and node.properties["status"] == "pruned"
    assert node.properties["removed_reason"] == (
        "within d_valid=5 m of 'car-0' (d=3.000 m), which has higher confidence (0.9 > 0.5)")
    assert store.query("MATCH (n:Target) RETURN count(n) AS n").to_pylist() == [{"n": 2}]
    assert store.at(2.0).local_graph(Layer.TARGET).ids == ("agent", "car-0", "car-1")


def test_prune_with_nothing_to_prune_writes_nothing(store: MissionStore,
                                                    c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0), det(10)])
    before = rows(store)
    assert c.prune(2.0) == ()
    assert rows(store) == before


# ----------------------------------------------------------------------------- prune: polygons
def test_detection_inside_an_inspected_polygon_is_pruned(store: MissionStore,
                                                         c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(20, 0, conf=0.95)])
    c.register_detections(1.5, [det(19, 1, conf=0.4)])  # before car-0's polygon exists
    c.prune(2.0)  # car-1 is within d_valid of car-0
    c.register_detections(2.5, [det(21.5, -1.0, cls="truck", conf=0.99)])
    inspect_ring(c, 3.0, "car-0", square(20, 0))
    (decision,) = c.prune(10.0)
    assert (decision.target, decision.rule, decision.by) == ("truck-0", PruneRule.POLYGON,
                                                             "car-0")
    assert "view-pose polygon of inspected target 'car-0'" in decision.reason
    assert store.status("car-0") is Status.INSPECTED


def test_polygon_rule_runs_before_the_neighbourhood_rule(store: MissionStore,
                                                         c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, 0, conf=0.9)])
    # registered before car-0's polygon exists: car-1 will lie inside it, car-2 outside
    c.register_detections(1.5, [det(1, 0, conf=0.99), det(4.5, 0, conf=0.3)])
    inspect_ring(c, 2.0, "car-0", square(0, 0))  # polygon [-2, 2]²
    decisions = c.prune(10.0)
    # car-1 is a re-observation of car-0, so it does not suppress car-2 (3.5 m from it)
    assert [(d.target, d.rule, d.by) for d in decisions] == [
        ("car-1", PruneRule.POLYGON, "car-0")]
    assert store.targets(Status.DETECTED) == ["car-2"]


def test_inspected_targets_never_change(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, conf=0.5, area=100)])
    inspect_ring(c, 2.0, "car-0", square(0, 0, r=1.0))
    c.register_detections(10.0, [det(3, conf=0.99, area=90000)])  # 3 m: d_valid, outside
    before = store.node("car-0")
    assert c.prune(11.0) == ()  # the neighbourhood rule is between detected targets only
    assert store.node("car-0") == before and store.status("car-0") is Status.INSPECTED


def test_prune_during_an_inspection_is_refused(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0), det(1)])
    c.start_inspection(2.0, "car-0")
    before = rows(store)
    with pytest.raises(ValidationError, match="being inspected"):
        c.prune(3.0)
    assert rows(store) == before


# ----------------------------------------------------------------------------- duplicates
def test_a_detection_inside_an_inspected_polygon_is_not_registered(
        store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(2, 2)])
    inspect_ring(c, 2.0, "car-0", square(2, 2))  # polygon [0, 4] x [0, 4]
    reg = c.register_detections(10.0, [det(1, 3), det(4, 2), det(4.001, 2), det(0, 0)])
    # inside, on an edge, just outside, on a vertex
    assert reg.targets == (None, None, "car-1", None)
    assert reg.duplicate_of == ("car-0", "car-0", None, "car-0")
    assert reg.traversal_edges == ()  # seen around car-0 itself
    assert store.local_graph(Layer.TARGET).ids == ("agent", "car-0", "car-1")


def test_polygon_is_the_convex_hull_of_level_zero(store: MissionStore,
                                                  c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(10, 0, 0.75)])
    c.start_inspection(2.0, "car-0")
    c.open_level(2.0, 0.7)
    # out of order, one pose inside the hull: the ring would self-intersect
    for k, (x, y) in enumerate([(7, 0), (13, 0), (10, 3), (10, 1), (10, -3)]):
        c.add_view_pose(3.0 + k, (x, y, 0.7, *Q))
    c.open_level(9.0, 2.0)  # level 1 does not change the polygon
    c.add_view_pose(10.0, (30, 30, 2.0, *Q))
    done = c.finish_inspection(11.0)
    assert set(done.polygon) == {(7.0, 0.0), (10.0, -3.0), (13.0, 0.0), (10.0, 3.0)}
    assert shapely.Polygon(done.polygon).exterior.is_ccw
    assert (done.target, done.levels, done.poses) == ("car-0", 2, 5)
    stored = store.node("car-0").properties["polygon"]
    assert [tuple(p) for p in stored] == list(done.polygon)


# ----------------------------------------------------------------------------- utility
def three_candidates(c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(3, 4, area=76800),  # A = 0.25
                                det(6, 8, area=153600),  # A = 0.5
                                det(-3, -4, area=30720)])  # A = 0.1


def test_utility_terms_by_hand(store: MissionStore, c: LSGConstructor) -> None:
    three_candidates(c)
    ranked = c.rank((0, 0, 0))
    # d(0,1) = 5, d(0,2) = 10, d(1,2) = 15
    expected = {  # P, A, N, distance, mean distance
        "car-0": (1 / 5, 0.25, 1 / 7.5, 5.0, 7.5),
        "car-1": (1 / 10, 0.5, 1 / 10, 10.0, 10.0),
        "car-2": (1 / 5, 0.1, 1 / 12.5, 5.0, 12.5),
    }
    assert [r.target for r in ranked] == ["car-1", "car-0", "car-2"]  # U: 0.7, 0.5833, 0.38
    for r in ranked:
        p, a, n, d, mean = expected[r.target]
        assert (r.proximity, r.area, r.centrality, r.distance) == pytest.approx((p, a, n, d))
        assert r.mean_distance == pytest.approx(mean)
        assert r.utility == pytest.approx(p + a + n)
        assert sum(r.weighted_terms) == pytest.approx(r.utility)
    assert all(isinstance(r, Candidate) for r in ranked)


def test_weights_change_the_choice(store: MissionStore) -> None:
    c = LSGConstructor(store, weights=UtilityWeights(proximity=3.0, area=1.0, centrality=0.0))
    three_candidates(c)
    ranked = c.rank((0, 0, 0))
    # U = 3P + A: car-0 0.85, car-1 0.8, car-2 0.7
    assert [r.target for r in ranked] == ["car-0", "car-1", "car-2"]
    assert [r.utility for r in ranked] == pytest.approx([0.85, 0.8, 0.7])
    assert ranked[0].weighted_terms == pytest.approx((0.6, 0.25, 0.0))


def test_rank_stores_the_utility_only_when_given_t(store: MissionStore,
                                                   c: LSGConstructor) -> None:
    three_candidates(c)
    before = rows(store)
    c.rank((0, 0, 0))
    assert rows(store) == before
    ranked = c.rank((0, 0, 0), t=2.0)
    for r in ranked:
        assert store.node(r.target).properties["utility"] == pytest.approx(r.utility)


def test_single_candidate_has_no_centrality(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(3, 4, area=76800)])
    (only,) = c.rank((0, 0, 0))
    assert only.centrality == 0.0 and only.mean_distance is None
    assert only.utility == pytest.approx(0.2 + 0.25)


def test_zero_distances_are_floored(store: MissionStore) -> None:
    c = LSGConstructor(store, min_distance=0.5)
    c.register_detections(1.0, [det(3, 4, area=0), det(3, 4, area=0)])  # one spot (pre-prune)
    first, second = c.rank((3, 4, 0))
    assert (first.target, second.target) == ("car-0", "car-1")  # tie: earlier id first
    assert first.distance == 0.0 and first.mean_distance == 0.0
    assert (first.proximity, first.centrality, first.utility) == (2.0, 2.0, 4.0)


def test_rank_ignores_pruned_and_inspected_targets(store: MissionStore,
                                                   c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, conf=0.9), det(1, conf=0.2), det(40)])
    c.prune(2.0)
    inspect_ring(c, 3.0, "car-2", square(40, 0))
    assert [r.target for r in c.rank((0, 0, 0))] == ["car-0"]


def test_bad_weights_and_options() -> None:
    with pytest.raises(ValidationError, match=r"UtilityWeights\.area: must be non-negative"):
        UtilityWeights(area=-1.0)
    with pytest.raises(ValidationError, match=r"UtilityWeights\.proximity: must be finite"):
        UtilityWeights(proximity=math.inf)


def test_bad_constructor_options(store: MissionStore) -> None:
    with pytest.raises(ValidationError, match="d_valid: must be positive"):
        LSGConstructor(store, d_valid=0.0)
    with pytest.raises(ValidationError, match="min_distance"):
        LSGConstructor(store, min_distance=-1.0)


# ----------------------------------------------------------------------------- inspection
def test_levels_poses_and_their_edges(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(10, 0, 0.75)])
    c.start_inspection(2.0, "car-0")
    assert c.inspecting == "car-0" and c.current_level is None
    assert c.open_level(2.0, 0.7) == "car-0/Level-0"
    for k, (x, y) in enumerate([(7, 0), (10, 3), (13, 0)]):
        c.add_view_pose(3.0 + k, (x, y, 0.7, *Q))
    c.close_level(6.0)
    assert not c.level_open and c.current_pose == "car-0/Level-0/pose-2"
    assert c.open_level(7.0, 2.0) == "car-0/Level-1"
    c.add_view_pose(8.0, (10, -3, 2.0, *Q))  # a level with one pose
    c.finish_inspection(9.0)
    assert store.status("car-0") is Status.INSPECTED
    assert c.inspecting is None and c.current_inspected == "car-0"

    levels = store.local_graph(Layer.LEVEL, "car-0")
    assert levels.ids == ("car-0", "car-0/Level-0", "car-0/Level-1")
    assert levels.positions[1:].tolist() == [[10, 0, 0.7], [10, 0, 2.0]]  # target x, y
    assert sorted(levels.edges()) == [
        ("car-0", "car-0/Level-0", EdgeKind.SYMBOLIC, None),
        ("car-0", "car-0/Level-1", EdgeKind.SYMBOLIC, None),
        ("car-0/Level-0", "car-0/Level-1", EdgeKind.WEIGHTED, pytest.approx(1.3)),
    ]
    l0 = store.local_graph(Layer.POSE, "car-0/Level-0")
    lv, p0, p1, p2 = l0.ids
    assert (l0.order, l0.size) == (4, 4)
    assert {(u, v): w for u, v, _, w in l0.edges()} == {
        (lv, p0): 3.0, (p0, p1): pytest.approx(math.sqrt(18)),
        (p1, p2): pytest.approx(math.sqrt(18)), (lv, p2): 3.0}
    l1 = store.local_graph(Layer.POSE, "car-0/Level-1")
    assert (l1.order, l1.size) == (2, 1)  # first = last: one edge, not two
    assert list(l1.edges()) == [("car-0/Level-1", "car-0/Level-1/pose-0", EdgeKind.WEIGHTED,
                                 3.0)]


def test_opening_a_level_closes_the_open_one(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0)])
    c.start_inspection(2.0, "car-0")
    c.open_level(2.0, 0.7)
    c.add_view_pose(3.0, (-2, 0, 0.7, *Q))
    c.add_view_pose(4.0, (2, 0, 0.7, *Q))
    c.open_level(5.0, 1.5)
    edges = {(u, v) for u, v, _, _ in store.local_graph(Layer.POSE, "car-0/Level-0").edges()}
    assert ("car-0/Level-0", "car-0/Level-0/pose-1") in edges and len(edges) == 3


def test_feature_labels_count_per_target_and_level(store: MissionStore,
                                                   c: LSGConstructor) -> None:
    def part(cls: str) -> PartObservation:
        return PartObservation(cls, (0.0, 0.0, 0.5), 0.9, 100)

    c.register_detections(1.0, [det(0), det(30)])
    c.start_inspection(2.0, "car-0")
    c.open_level(2.0, 0.7)
    v0 = c.add_view_pose(3.0, (-2, -2, 0.7, *Q), observations=[part("hood"), part("door"),
                                                                 part("hood")])
    assert v0.features == ("car-0/Level-0/pose-0/hood-0", "car-0/Level-0/pose-0/door-0",
                           "car-0/Level-0/pose-0/hood-1")
    v1 = c.add_view_pose(4.0, (2, -2, 0.7, *Q), observations=[part("hood")])
    assert v1.features == ("car-0/Level-0/pose-1/hood-2",)
    assert c.add_observations(4.5, v0.pose, [part("door")]) == (
        "car-0/Level-0/pose-0/door-1",)
    c.add_view_pose(5.0, (0, 2, 0.7, *Q))
    c.open_level(6.0, 2.0)
    v3 = c.add_view_pose(7.0, (0, 2, 2.0, *Q), observations=[part("hood")])
    assert v3.features == ("car-0/Level-1/pose-0/hood-0",)  # k restarts per level
    c.finish_inspection(8.0)
    inspect_ring(c, 10.0, "car-1", square(30, 0))
    v4 = c.add_observations(20.0, "car-1/Level-0/pose-0", [part("hood")])
    assert v4 == ("car-1/Level-0/pose-0/hood-0",)  # ... and per target
    g = store.local_graph(Layer.FEATURE, v0.pose)
    assert g.labels == ("pose-0", "hood-0", "door-0", "hood-1", "door-1")
    assert all(k is EdgeKind.SYMBOLIC and u == v0.pose for u, _, k, _ in g.edges())
    assert store.node("car-0/Level-0/pose-0/door-0").properties["class"] == "door"


def test_a_target_with_no_features(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0)])
    inspect_ring(c, 2.0, "car-0", square(0, 0))
    assert store.status("car-0") is Status.INSPECTED
    assert store.stats()[Layer.FEATURE].order_union == 0
    assert store.local_graph(Layer.FEATURE, "car-0/Level-0/pose-0").order == 1


def test_inspecting_a_pruned_target_raises_and_writes_nothing(store: MissionStore,
                                                             c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, conf=0.9), det(1, conf=0.3)])
    c.prune(2.0)
    before = rows(store)
    with pytest.raises(StatusTransitionError, match=r"'car-1' is pruned \(within d_valid"):
        c.start_inspection(3.0, "car-1")
    assert rows(store) == before and c.inspecting is None
    with pytest.raises(UnknownNodeError, match="no target 'car-7'"):
        c.start_inspection(3.0, "car-7")
    with pytest.raises(ValidationError, match="'agent' is not a target but a node of table Agent"):
        c.start_inspection(3.0, "agent")


def test_inspecting_an_inspected_target_or_two_at_once_raises(store: MissionStore,
                                                             c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0), det(30), det(60)])
    inspect_ring(c, 2.0, "car-0", square(0, 0))
    with pytest.raises(StatusTransitionError, match="is inspected"):
        c.start_inspection(10.0, "car-0")
    c.start_inspection(10.0, "car-1")
    c.start_inspection(10.0, "car-1")  # the same one again: continues
    with pytest.raises(ValidationError, match="'car-1' is being inspected"):
        c.start_inspection(10.0, "car-2")


def test_inspection_steps_out_of_order_raise(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0)])
    with pytest.raises(ValidationError, match="no target is being inspected"):
        c.open_level(2.0, 0.7)
    c.start_inspection(2.0, "car-0")
    with pytest.raises(ValidationError, match="no level is open"):
        c.add_view_pose(2.0, (1, 1, 0.7, *Q))
    with pytest.raises(ValidationError, match="has no Level-0"):
        c.finish_inspection(2.0)
    c.open_level(2.0, 0.7)
    before = rows(store)
    with pytest.raises(ValidationError, match="has no view pose"):
        c.close_level(3.0)
    with pytest.raises(ValidationError, match="has no view pose"):
        c.finish_inspection(3.0)
    c.add_view_pose(3.0, (-2, 0, 0.7, *Q))
    c.add_view_pose(4.0, (2, 0, 0.7, *Q))
    before = rows(store)
    with pytest.raises(ValidationError, match="bound no area"):  # two poses: a segment
        c.finish_inspection(5.0)
    assert rows(store) == before and c.level_open and c.inspecting == "car-0"
    c.add_view_pose(6.0, (0, 2, 0.7, *Q))
    assert len(c.finish_inspection(7.0).polygon) == 3


# ----------------------------------------------------------------------------- traversal
@pytest.fixture
def two_inspected(store: MissionStore, c: LSGConstructor) -> LSGConstructor:
    """car-0 inspected in [0, 4]², then car-1 at (20, 0) in [18, 22] x [-2, 2]."""
    c.register_detections(1.0, [det(2, 2), det(20, 0)])
    t = inspect_ring(c, 2.0, "car-0", square(2, 2))
    inspect_ring(c, t + 1, "car-1", square(20, 0))
    return c


def test_traversal_edge_by_point_in_polygon(store: MissionStore,
                                            two_inspected: LSGConstructor) -> None:
    c = two_inspected
    assert c.current_inspected == "car-1"
    # around car-1: its own polygon (no edge), outside both, then car-0's boundary
    edges = c.observe_targets(30.0, [(20, 1, 0.5), (10, 0, 0), (4, 3, 0.5)])
    weight = math.dist((2, 2, 0), (20, 0, 0))
    assert edges == (TraversalEdge("car-1", "car-0", pytest.approx(weight)),)  # type: ignore[arg-type]
    traversal = [e for e in store.local_graph(Layer.TARGET).edges()
                 if e[2] is EdgeKind.TRAVERSAL]
    assert traversal == [("car-1", "car-0", EdgeKind.TRAVERSAL, pytest.approx(weight))]  # type: ignore[comparison-overlap]
    before = rows(store)
    assert c.observe_targets(31.0, [(1, 1, 0)], around="car-0") == ()  # own polygon
    assert c.observe_targets(31.0, [(19, 1, 0)], around="car-0") == ()  # edge exists
    assert rows(store) == before


def test_no_traversal_edge_for_a_point_outside(store: MissionStore,
                                               two_inspected: LSGConstructor) -> None:
    assert two_inspected.observe_targets(30.0, [(4.001, 2, 0), (-0.5, -0.5, 0)]) == ()
    assert two_inspected.observe_targets(30.0, [(4.001, 2)]) == ()  # x, y only
    assert store.local_graph(Layer.TARGET).size == 2


def test_registering_a_sighting_adds_the_edge(store: MissionStore,
                                              two_inspected: LSGConstructor) -> None:
    reg = two_inspected.register_detections(30.0, [det(3, 3), det(50, 50)])
    assert reg.targets == (None, "car-2") and reg.duplicate_of == ("car-0", None)
    assert [(e.u, e.v) for e in reg.traversal_edges] == [("car-1", "car-0")]
    assert store.local_graph(Layer.TARGET).size == 3 + 1


def test_no_default_traversal_while_inspecting(store: MissionStore,
                                              two_inspected: LSGConstructor) -> None:
    c = two_inspected
    c.register_detections(30.0, [det(50, 50)])
    c.start_inspection(31.0, "car-2")
    reg = c.register_detections(32.0, [det(3, 3)])  # car-0 seen while inspecting car-2
    assert reg.duplicate_of == ("car-0",) and reg.traversal_edges == ()
    with pytest.raises(ValidationError, match="'car-2' is being inspected: name the"):
        c.observe_targets(32.0, [(3, 3, 0)])
    assert [(e.u, e.v) for e in c.observe_targets(32.0, [(3, 3, 0)], around="car-1")] == [
        ("car-1", "car-0")]


def test_sighting_in_overlapping_polygons_goes_to_the_nearest(
        store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0, 0), det(20, 0), det(6, 0)])
    t = inspect_ring(c, 2.0, "car-0", square(0, 0, r=5))
    t = inspect_ring(c, t + 1, "car-2", square(6, 0, r=3))  # overlaps car-0's on [3, 5]
    t = inspect_ring(c, t + 1, "car-1", square(20, 0))
    edges = c.observe_targets(t + 1, [(4.5, 0, 0)])  # in both; nearer car-2 (1.5 vs 4.5 m)
    assert [(e.u, e.v) for e in edges] == [("car-1", "car-2")]


def test_traversal_needs_an_inspected_target_around(store: MissionStore,
                                                    c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0)])
    with pytest.raises(ValidationError, match="no target has been inspected yet"):
        c.observe_targets(2.0, [(0, 0, 0)])
    with pytest.raises(ValidationError, match="'car-0' is detected; local exploration"):
        c.observe_targets(2.0, [(0, 0, 0)], around="car-0")
    inspect_ring(c, 2.0, "car-0", square(0, 0))
    with pytest.raises(ValidationError, match="positions must be finite"):
        c.observe_targets(10.0, [(math.nan, 0, 0)])


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: det(math.nan), r"Detection\.position: must be finite"),
        (lambda: det(0, area=-5), r"Detection\.mask_area: must be non-negative, got -5"),
        (lambda: det(0, conf=1.2), r"Detection\.confidence: must lie in \[0, 1\], got 1.2"),
        (lambda: det(0, conf=-0.1), r"Detection\.confidence: must lie in \[0, 1\]"),
        (lambda: det(0, area=400000), r"Detection\.mask_area: 400000 pixels exceed the 640x480"),
        (lambda: Detection("car", (0, 0, 0), 0.5, 1, (0, 10)), r"Detection\.image_size"),
        (lambda: Detection("", (0, 0, 0), 0.5, 1, SIZE), r"Detection\.cls"),
        (lambda: PartObservation("hood", (0, math.inf, 0), 0.5, 1),
         r"PartObservation\.position: must be finite"),
        (lambda: PartObservation("hood", (0, 0, 0), 2.0, 1), r"PartObservation\.confidence"),
        (lambda: PartObservation("hood", (0, 0, 0), 0.5, -1), r"PartObservation\.mask_area"),
    ],
)
def test_bad_records_raise_clear_errors(make: object, message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        make()  # type: ignore[operator]


def test_bad_detection_batch_writes_nothing(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0)])
    before, state = rows(store), c.state
    with pytest.raises(ValidationError, match=r"detections\[1\] must be a Detection, got dict"):
        c.register_detections(2.0, [det(10), {"cls": "car"}])  # type: ignore[list-item]
    with pytest.raises(TransactionError, match="never goes backwards"):
        c.register_detections(0.5, [det(10)])
    assert rows(store) == before and c.state == state and c.next_label("car") == "car-1"


def test_feature_for_a_missing_pose_raises_and_writes_nothing(store: MissionStore,
                                                              c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0)])
    inspect_ring(c, 2.0, "car-0", square(0, 0))
    before = rows(store)
    hood = PartObservation("hood", (0, 0, 1), 0.9, 100)
    with pytest.raises(UnknownNodeError, match=r"pose 'car-0/Level-0/pose-9'.*no such node"):
        c.add_observations(10.0, "car-0/Level-0/pose-9", [hood])
    with pytest.raises(ValidationError, match="is a Level, not a view pose"):
        c.add_observations(10.0, "car-0/Level-0", [hood])
    with pytest.raises(ValidationError, match=r"observations\[1\] must be a PartObservation"):
        c.add_observations(10.0, "car-0/Level-0/pose-0", [hood, "door"])  # type: ignore[list-item]
    assert rows(store) == before
    assert c.next_feature_label("car-0/Level-0", "hood") == "hood-0"


def test_bad_view_pose_writes_nothing(store: MissionStore, c: LSGConstructor) -> None:
    c.register_detections(1.0, [det(0)])
    c.start_inspection(2.0, "car-0")
    c.open_level(2.0, 0.7)
    c.add_view_pose(3.0, (1, 0, 0.7, *Q))
    before, state = rows(store), c.state
    hood = PartObservation("hood", (0, 0, 1), 0.9, 100)
    with pytest.raises(ValidationError, match=r"Pose\.pose: quaternion"):
        c.add_view_pose(4.0, (2, 0, 0.7, 0, 0, 0, 0), observations=[hood])
    with pytest.raises(ValidationError, match=r"observations\[0\]"):
        c.add_view_pose(4.0, (2, 0, 0.7, *Q), observations=[None])  # type: ignore[list-item]
    with pytest.raises(ValidationError, match=r"Pose\.image"):
        c.add_view_pose(4.0, (2, 0, 0.7, *Q), image=np.zeros((4, 4), dtype=np.float32))
    with pytest.raises(ValidationError, match=r"Level\.height: must be finite"):
        c.open_level(4.0, math.nan)
    assert rows(store) == before and c.state == state
    assert c.add_view_pose(4.0, (2, 0, 0.7, *Q), observations=[hood]).features == (
        "car-0/Level-0/pose-1/hood-0",)


def test_read_only_store_refuses(two_car_path: Path) -> None:
    from lsg_db import ReadOnlyError

    with MissionStore.open(two_car_path, read_only=True) as ro:
        c = LSGConstructor(ro)
        with pytest.raises(ReadOnlyError):
            c.register_detections(1000.0, [det(0)])


# ----------------------------------------------------------------------------- abandoning
def test_abandoned_inspection_prunes_the_target_and_all_it_holds(store: MissionStore) -> None:
    """A false detection inspected from one view pose bounds no polygon: abandoning it prunes
    the target, its level, pose and features in one frame; nothing is left being inspected,
    also after a reopen; the next target can be inspected."""
    c = LSGConstructor(store)
    reg = c.register_detections(1.0, [det(10.0), det(30.0)])
    fake, real = reg.registered
    c.start_inspection(2.0, fake)
    c.open_level(2.0, 0.7)
    pose = c.add_view_pose(3.0, (12.0, 0.0, 0.7, *Q),
                           observations=[PartObservation("hood", (10.5, 0.0, 0.9), 0.9, 400)]
                           ).pose
    with pytest.raises(ValidationError, match="bound no area"):
        c.finish_inspection(4.0)
    with pytest.raises(ValidationError, match="reason"):
        c.abandon_inspection(4.0, reason=" ")
    assert c.abandon_inspection(4.0, reason="one view pose only") == fake
    assert c.inspecting is None
    assert store.status(fake) is Status.PRUNED
    level = store.parent_of(pose)
    assert level is not None
    for node in (fake, level, pose):
        assert not store.alive(node)
    removed = store.query("MATCH (n) WHERE n.t_removed = 4.0 RETURN n.id").column(0).to_pylist()
    assert len(removed) == 4  # target, level, pose, feature: one frame
    assert store.at(3.5).alive(pose)
    with pytest.raises(ValidationError, match="start_inspection"):
        c.abandon_inspection(5.0, reason="again")
    path = store.path
    store.close()
    with MissionStore.open(path) as again:
        c2 = LSGConstructor(again)
        assert c2.inspecting is None
        inspect_ring(c2, 6.0, real, square(30.0, 0.0))
        assert again.status(real) is Status.INSPECTED
