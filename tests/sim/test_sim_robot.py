"""Kinematic robots: straight moves, refusals with reasons, sensor mounts."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sim


@pytest.fixture
def spot(car_world: sim.World) -> sim.KinematicRobot:
    return sim.KinematicRobot(car_world, sim.RobotSpec.spot())


def test_start_pose_is_the_scenarios_on_the_ground(spot: sim.KinematicRobot) -> None:
    p = spot.pose()
    assert p[2] == 0.0
    assert np.allclose(p[:2], spot.world.scenario.start[:2])
    assert spot.collision_at(p[:3]) is None


def test_camera_is_07m_up_and_looks_forward(spot: sim.KinematicRobot) -> None:
    cam = spot.camera_pose()
    assert cam[2] == pytest.approx(0.7)
    forward = sim.quat_to_matrix(cam[3:])[:, 2]  # optical z
    heading = sim.yaw_of(spot.pose()[3:])
    assert np.allclose(forward, [math.cos(heading), math.sin(heading), 0.0], atol=1e-9)


def test_free_move_is_reached(spot: sim.KinematicRobot) -> None:
    out = spot.move_to((4.0, -6.0, 0.0, 0.0))
    assert out.reached and out.reason is None
    assert np.allclose(out.pose[:2], [4.0, -6.0])
    assert out.travelled == pytest.approx(math.hypot(4.0, 6.0 - 4.9), abs=0.2)
    assert out.duration > 0


def test_move_into_a_wall_is_refused_with_a_reason(spot: sim.KinematicRobot) -> None:
    start = spot.pose()
    out = spot.move_to((start[0], -20.0, 0.0, 0.0))  # straight through the wall at y = -12
    assert not out.reached
    assert out.status is sim.MoveStatus.BLOCKED
    assert out.blocked_by == "wall-0"
    assert out.reason is not None and "wall-0" in out.reason
    # stopped short of the wall face (y = -11.85) by at least the robot's radius
    assert -11.85 + 0.55 <= out.pose[1] < start[1]
    assert np.allclose(spot.pose(), out.pose)
    assert spot.collision_at(out.pose[:3]) is None


def test_move_into_a_car_names_the_part(spot: sim.KinematicRobot) -> None:
    out = spot.move_to((0.0, 0.0, 0.0, 0.0))
    assert not out.reached
    assert out.blocked_by is not None and out.blocked_by.startswith("car-0 ")


def test_goal_outside_the_world_is_refused(spot: sim.KinematicRobot) -> None:
    before = spot.pose()
    out = spot.move_to((100.0, 0.0, 0.0, 0.0))
    assert not out.reached and "outside the world" in (out.reason or "")
    assert np.allclose(spot.pose(), before)


def test_ground_robot_stays_on_the_ground(spot: sim.KinematicRobot) -> None:
    q = sim.quat_from_euler(0.3, 0.2, 1.0)
    out = spot.move_to((3.0, -6.0, 2.5, *q))
    assert out.reached
    assert out.pose[2] == 0.0
    assert sim.yaw_of(out.pose[3:]) == pytest.approx(1.0)
    assert np.allclose(out.pose[3:5], 0.0)


def test_invalid_goal_raises(spot: sim.KinematicRobot) -> None:
    with pytest.raises(sim.InvalidPoseError):
        spot.move_to((1.0, 2.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="7 values"):
        spot.move_to((1.0, 2.0))


def test_multirotor_flies_over_the_wall_but_respects_altitude(car_world: sim.World) -> None:
    drone = sim.KinematicRobot(car_world, sim.RobotSpec.multirotor())
    assert drone.pose()[2] >= drone.spec.min_altitude
    up = drone.move_to((0.0, -6.0, 5.0, 0.0))
    assert up.reached
    over = drone.move_to((0.0, -16.0, 5.0, 0.0))  # the wall is 3 m tall
    assert over.reached
    low = drone.move_to((0.0, -16.0, 0.1, 0.0))
    assert not low.reached and "altitude" in (low.reason or "")
    assert drone.move_to((0.0, -16.0, 1.5, 0.0)).reached
    through = drone.move_to((0.0, -6.0, 1.5, 0.0))  # back through the wall at 1.5 m
    assert not through.reached and through.blocked_by == "wall-0"


def test_level_heights() -> None:
    assert sim.RobotSpec.spot().level_heights(1.5) == (0.0,)
    levels = sim.RobotSpec.multirotor().level_heights(4.0, spacing=1.5)
    assert levels == (1.0, 2.5, 4.0)
