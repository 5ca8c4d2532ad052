"""Scenarios: determinism, ground truth, visibility of campus-two-cars, errors."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sim

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["small-city", "campus-two-cars", "random:5:12:120",
                                  "showroom:truck"])
def test_scenarios_are_deterministic_from_their_seed(name: str) -> None:
    a, b = sim.scenario(name), sim.scenario(name)
    assert a == b
    assert a.ground_truth() == b.ground_truth()


def test_another_seed_gives_another_scene() -> None:
    a, b = sim.small_city(0), sim.small_city(1)
    assert [t.label for t in a.targets] == [t.label for t in b.targets]
    assert a.targets[0].length != b.targets[0].length
    assert sim.random_city(1, 8, 100.0) != sim.random_city(2, 8, 100.0)


def test_worlds_build_identically(city_world: sim.World) -> None:
    with sim.World(sim.small_city()) as other:
        for label in ("car-0", "truck-1"):
            b1, b2 = city_world.body_id(label), other.body_id(label)
            for link in range(-1, len(city_world.body(b1).parts) - 1):
                assert np.array_equal(np.stack(city_world.aabb(b1, link)),
                                      np.stack(other.aabb(b2, link)))


def test_small_city_has_seven_labelled_targets(city_world: sim.World) -> None:
    truth = city_world.truth
    assert len(truth) == 7
    assert sorted(t.label for t in truth) == ["car-0", "car-1", "car-2", "car-3", "car-4",
                                              "truck-0", "truck-1"]
    car = city_world.truth_of("car-0")
    names = [p.name for p in car.parts]
    for part in ("hood", "front-bumper", "rear-bumper", "trunk", "front-left-door",
                 "front-right-door", "rear-left-door", "rear-right-door", "windshield",
                 "rear-window", "roof", "front-left-wheel"):
        assert part in names
    assert "tailgate" in [p.name for p in city_world.truth_of("truck-0").parts]
    assert any(b.kind is sim.BodyKind.BUILDING for b in city_world.bodies.values())


def test_ground_truth_boxes_match_pybullet(city_world: sim.World) -> None:
    for t in city_world.truth:
        body = city_world.body_id(t.label)
        for part in t.parts:
            lo, hi = city_world.aabb(body, part.link)
            assert np.allclose(lo, part.aabb_min, atol=0.01), (t.label, part.name)
            assert np.allclose(hi, part.aabb_max, atol=0.01), (t.label, part.name)


def test_start_poses_are_free() -> None:
    for name in ("small-city", "campus-two-cars", "random:3:20:150", "showroom:house"):
        with sim.World(sim.scenario(name)) as world:
            robot = sim.KinematicRobot(world, sim.RobotSpec.spot())
            assert robot.collision_at(robot.pose()[:3]) is None, name


def _pixels_of(world: sim.World, label: str, position: tuple[float, float],
               yaws: list[float]) -> int:
    robot = sim.KinematicRobot(world, sim.RobotSpec.spot(),
                               start=(position[0], position[1], 0.0, 0.0))
    cam = sim.CameraModel.d455(width=320, height=240, far=80.0)
    body = world.body_id(label)
    total = 0
    for yaw in yaws:
        assert robot.move_to((position[0], position[1], 0.0, yaw)).reached
        total += int((cam.render(world, robot.camera_pose()).object_ids == body).sum())
    return total


def test_campus_second_car_is_hidden_from_the_start(campus_world: sim.World) -> None:
    x, y, _ = campus_world.scenario.start_xy_yaw
    yaws = [k * math.pi / 6.0 for k in range(12)]  # a 360° survey, 30° steps
    assert _pixels_of(campus_world, "car-0", (x, y), yaws) > 500
    assert _pixels_of(campus_world, "car-1", (x, y), yaws) == 0


def test_campus_second_car_is_seen_from_around_the_first(campus_world: sim.World) -> None:
    car0 = campus_world.truth_of("car-0")
    front = (car0.aabb_max[0] + 2.0, car0.position[1] + 1.0)  # 2 m past car-0's nose
    car1 = campus_world.truth_of("car-1").position
    yaw = math.atan2(car1[1] - front[1], car1[0] - front[0])
    assert _pixels_of(campus_world, "car-1", front, [yaw]) > 500


def test_random_city_scales_and_refuses_what_does_not_fit() -> None:
    big = sim.random_city(7, 60, 300.0)
    assert len(big.targets) == 60
    assert {t.cls for t in big.targets} == set(sim.TargetClass)
    labels = [t.label for t in big.targets]
    assert len(set(labels)) == 60
    with pytest.raises(sim.ScenarioError, match="larger extent"):
        sim.random_city(0, 80, 30.0)


def test_unknown_scenario_names_the_known_ones() -> None:
    with pytest.raises(sim.UnknownScenarioError, match="small-city, campus-two-cars") as e:
        sim.scenario("big-city")
    assert isinstance(e.value, ValueError)
    with pytest.raises(sim.ScenarioError, match="SEED"):
        sim.scenario("random:x")
    with pytest.raises(sim.ScenarioError, match="target class"):
        sim.scenario("showroom:boat")


def test_worlds_coexist_and_close() -> None:
    a = sim.World(sim.showroom("car"))
    b = sim.World(sim.showroom("house"))
    try:
        assert a.client != b.client
        assert a.body(a.body_id("car-0")).target_cls is sim.TargetClass.CAR
        assert b.body(b.body_id("house-0")).target_cls is sim.TargetClass.HOUSE
    finally:
        a.close()
    with pytest.raises(sim.WorldClosedError):
        a.aabb(0)
    roof = b.truth_of("house-0").part("roof-front")
    assert b.aabb(b.body_id("house-0"), roof.link)[1][2] == pytest.approx(roof.aabb_max[2],
                                                                          abs=0.01)
    b.close()


def test_import_without_pybullet_names_the_extra() -> None:
    code = ("import sys; sys.modules['pybullet'] = None\n"
            "try:\n    import sim\nexcept ImportError as e:\n"
            "    print(type(e).__name__, e)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.startswith("SimUnavailableError")
    assert "pip install 'lsg-db[sim]'" in out.stdout
    assert len(out.stdout.strip().splitlines()) == 1


@pytest.mark.parametrize(("package", "forbidden"), [
    ("sim", ("lsg_db", "dsl", "planner", "adapters")),
    ("planner", ("sim", "adapters")),
])
def test_imports_point_down(package: str, forbidden: tuple[str, ...]) -> None:
    code = (f"import sys, {package}\n"
            f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {forbidden!r})\n"
            "print(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == ""
