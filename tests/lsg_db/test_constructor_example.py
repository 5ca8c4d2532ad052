"""The two-car field example is built by the constructor's rules: Table I's shapes and the
decisions (prune, ranking, duplicates, traversal) that produced them."""

from __future__ import annotations

import math

import pytest
import shapely

from lsg_db import EdgeKind, Layer, LSGConstructor, MissionStore, Status

CAR_1 = (6.0, 2.0, 0.75)
CAR_0 = (15.0, 5.873, 0.75)
IMAGE = 640 * 480


def test_table_one_layer_shapes(two_car: MissionStore) -> None:
    targets = two_car.local_graph(Layer.TARGET)
    assert (targets.order, targets.size) == (3, 3)  # agent + two inspected cars, |E| = 3
    kinds = sorted(k.value for _, _, k, _ in targets.edges())
    assert kinds == ["symbolic", "symbolic", "traversal"]
    for car, poses in (("car-1", 22), ("car-0", 23)):
        levels = two_car.local_graph(Layer.LEVEL, car)
        assert (levels.order, levels.size) == (2, 1)
        assert list(levels.edges()) == [(car, f"{car}/Level-0", EdgeKind.SYMBOLIC, None)]
        pose_graph = two_car.local_graph(Layer.POSE, f"{car}/Level-0")
        # level copy + poses; level–first, adjacent poses, last–level
        assert (pose_graph.order, pose_graph.size) == (poses + 1, poses + 1)
        assert all(k is EdgeKind.WEIGHTED for k in pose_graph.edge_kind)


def test_traversal_edge_is_the_distance_of_the_cars(two_car: MissionStore) -> None:
    (edge,) = [e for e in two_car.local_graph(Layer.TARGET).edges()
               if e[2] is EdgeKind.TRAVERSAL]
    assert edge[:2] == ("car-0", "car-1")  # added around car-0, which saw car-1
    assert edge[3] == pytest.approx(math.dist(CAR_0, CAR_1)) and f"{edge[3]:.3f}" == "9.798"


def test_only_the_survey_registered_targets(two_car: MissionStore) -> None:
    """Local exploration re-observed car-1 twice (inside its polygon): never registered."""
    rows = two_car.query("MATCH (n:Target) RETURN n.id AS id ORDER BY n.id").to_pylist()
    assert [r["id"] for r in rows] == ["car-0", "car-1", "truck-0"]
    truck = two_car.node("truck-0")
    assert truck.t_removed == 8.0 and two_car.targets(Status.PRUNED) == ["truck-0"]
    assert truck.properties["removed_reason"] == (
        "within d_valid=5 m of 'car-1' (d=1.265 m), which has higher confidence (0.91 > 0.41) "
        "and a larger mask area")


def test_utilities_are_the_rankings(two_car: MissionStore) -> None:
    # t=8, robot at the base: car-1 first; N = 1/9.798 for both
    n = 1 / math.dist(CAR_0, CAR_1)
    car1 = 1 / math.dist((0, 0, 0), CAR_1) + 42000 / IMAGE + n
    assert two_car.node("car-1").properties["utility"] == pytest.approx(car1)
    # after car-1, from its last view pose: car-0 alone, N = 0
    here = two_car.local_graph(Layer.POSE, "car-1/Level-0").positions[-1]
    car0 = 1 / math.dist(here, CAR_0) + 6100 / IMAGE
    assert two_car.node("car-0").properties["utility"] == pytest.approx(car0)
    assert 1 / math.dist((0, 0, 0), CAR_0) + 6100 / IMAGE + n < car1  # why car-1 went first


def test_polygons_hold_their_own_car_only(two_car: MissionStore) -> None:
    c = LSGConstructor(two_car)
    for car, own, other in (("car-1", CAR_1, CAR_0), ("car-0", CAR_0, CAR_1)):
        polygon = shapely.Polygon(c.polygon(car))
        assert polygon.exterior.is_ccw and len(c.polygon(car)) >= 3
        assert polygon.contains(shapely.Point(own[:2]))
        assert not polygon.intersects(shapely.Point(other[:2]))
        poses = two_car.local_graph(Layer.POSE, f"{car}/Level-0").positions[1:, :2]
        assert shapely.intersects_xy(polygon, poses[:, 0], poses[:, 1]).all()


def test_the_example_mission_is_finished(two_car: MissionStore) -> None:
    state = LSGConstructor(two_car).state
    assert (state.inspecting, state.level, state.current_inspected) == (None, None, "car-0")
    assert dict(state.next_index) == {"car": 2, "truck": 1}
