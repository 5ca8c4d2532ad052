"""3-D localisation of instances from masked depth."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from adapters.localise import backproject, localise, localise_instance
from adapters.segmenters import PART_CLASSES, GroundTruthSegmenter, NoiseModel
from adapters.sim_robot import SimRobot
from planner import Intrinsics


def test_backproject_inverts_the_pinhole() -> None:
    k = Intrinsics(100.0, 100.0, 49.5, 39.5, 100, 80)
    depth = np.zeros((80, 100), dtype=np.float32)
    depth[10, 20] = 2.0
    pose = np.array([1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0])
    (p,) = backproject(depth, k, pose)
    assert p == pytest.approx([1.0 + (20 - 49.5) * 0.02, 2.0 + (10 - 39.5) * 0.02, 5.0])


def test_parts_localise_inside_their_boxes(car_robot: SimRobot) -> None:
    truth = car_robot.world.truth_of("car-0")
    door = np.array(truth.part("front-right-door").centre)
    eye = door + np.array([0.0, -5.0, 0.0])
    assert car_robot.move_to((eye[0], eye[1], 0.0, np.pi / 2)).reached
    frame = car_robot.capture()
    parts = GroundTruthSegmenter(car_robot.world, min_area_px=300).segment(frame, PART_CLASSES)
    assert len(parts) >= 5
    for inst in parts:
        loc = localise_instance(inst, frame)
        assert loc is not None and loc.inliers >= 0.9 * loc.points
        assert truth.part(inst.part or "").contains(loc.centre, tol=0.05), inst.part


def test_outliers_are_rejected(car_robot: SimRobot) -> None:
    frame = car_robot.capture()
    seg = GroundTruthSegmenter(car_robot.world, noise=NoiseModel(shift_sigma_px=0.0))
    (car,) = seg.segment(frame, ["car"])
    clean = localise_instance(car, frame)
    assert clean is not None
    # bleed the mask onto the background: a ring of far pixels around the car
    from scipy import ndimage

    bled = ndimage.binary_dilation(car.mask, iterations=6)
    depth = frame.depth
    assert np.count_nonzero((bled & ~car.mask) & (depth > 0)) > 1000
    robust = localise(bled, depth, frame.intrinsics, frame.camera_pose)
    assert robust is not None and robust.inliers < robust.points
    naive = backproject(depth, frame.intrinsics, frame.camera_pose, bled).mean(axis=0)
    err_robust = np.linalg.norm(robust.centre - clean.centre)
    err_naive = np.linalg.norm(naive - clean.centre)
    assert err_robust < 0.5 * err_naive


def test_too_few_points_is_none(car_robot: SimRobot) -> None:
    frame = car_robot.capture()
    mask = np.zeros(frame.depth.shape, dtype=bool)
    mask[0, :3] = True
    assert localise(mask, frame.depth, frame.intrinsics, frame.camera_pose) is None


def test_target_position_estimate_is_near_the_truth(car_robot: SimRobot) -> None:
    frame = car_robot.capture()
    (car,) = GroundTruthSegmenter(car_robot.world).segment(frame, ["car"])
    loc = localise_instance(car, frame)
    truth = car_robot.world.truth_of("car-0")
    assert loc is not None
    # the visible surface is the near side: within the car's footprint half-width of centre
    assert np.linalg.norm(loc.centre[:2] - np.array(truth.position[:2])) < 1.5
    assert sim.TargetClass(car.cls) is truth.cls
