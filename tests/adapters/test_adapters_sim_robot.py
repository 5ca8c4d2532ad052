"""The Robot port on the simulator."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from adapters.sim_robot import SimFrame, SimRobot
from planner import Frame, MoveResult, Robot


def test_sim_robot_is_a_robot(car_robot: SimRobot) -> None:
    assert isinstance(car_robot, Robot)


def test_capture_gives_a_d455_frame(car_robot: SimRobot) -> None:
    t0 = car_robot.clock()
    frame = car_robot.capture()
    assert isinstance(frame, Frame) and isinstance(frame, SimFrame)
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    assert frame.intrinsics.width == 640 and frame.intrinsics.hfov_deg == pytest.approx(87.0)
    assert frame.camera_pose.shape == (7,)
    assert frame.time > t0 and car_robot.clock() == frame.time
    car = car_robot.world.body_id("car-0")
    assert (frame.object_ids == car).sum() > 10_000  # the car fills much of the view
    assert not frame.depth.flags.writeable


def test_scan_returns_world_points(car_robot: SimRobot) -> None:
    pts = car_robot.scan()
    assert pts.ndim == 2 and pts.shape[1] == 3 and len(pts) > 1000
    assert pts[:, 2].min() > -0.01  # nothing below the ground


def test_move_to_reports_reached_and_blocked(car_robot: SimRobot) -> None:
    start = car_robot.pose()
    t0 = car_robot.clock()
    ok = car_robot.move_to((start[0] + 2.0, start[1], 0.0, *start[3:]))
    assert isinstance(ok, MoveResult) and ok.reached and ok.reason is None
    assert car_robot.clock() == pytest.approx(t0 + 2.0 / car_robot.spec.speed)
    blocked = car_robot.move_to((2.0, 0.0, 0.0, *start[3:]))  # into the car
    assert not blocked.reached
    assert blocked.reason is not None and "car-0" in blocked.reason
    assert np.allclose(car_robot.pose(), blocked.pose)
    with pytest.raises(ValueError):
        car_robot.move_to((1.0, 2.0, 3.0))


def test_launch_by_name_with_a_multirotor() -> None:
    with SimRobot.launch("campus-two-cars", kind="multirotor") as drone:
        assert drone.spec.kind is sim.RobotKind.MULTIROTOR
        assert drone.pose()[2] >= drone.spec.min_altitude
        assert drone.move_to((0.0, 0.0, 12.0, 0.0)).reached
    assert drone.world.closed
