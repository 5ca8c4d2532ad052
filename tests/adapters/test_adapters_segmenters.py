"""Ground-truth segmenter and its noise model."""

from __future__ import annotations

import numpy as np
import pytest

import sim
from adapters.segmenters import PART_CLASSES, GroundTruthSegmenter, NoiseModel
from adapters.sim_robot import SimFrame, SimRobot
from planner import Frame, Segmenter


@pytest.fixture(scope="module")
def frame(car_robot: SimRobot) -> SimFrame:
    return car_robot.capture()


def _key(instances: list) -> list[tuple]:
    return [(i.cls, i.part, round(i.confidence, 12), i.mask.tobytes()) for i in instances]


def test_zero_noise_equals_ground_truth(car_robot: SimRobot, frame: SimFrame) -> None:
    seg = GroundTruthSegmenter(car_robot.world, min_area_px=1)
    assert isinstance(seg, Segmenter)
    body = car_robot.world.body_id("car-0")
    (car,) = seg.segment(frame, ["car"])
    assert car.cls == "car" and car.confidence == 1.0 and car.part is None
    assert np.array_equal(car.mask, frame.object_ids == body)
    parts = seg.segment(frame, PART_CLASSES)
    truth = car_robot.world.truth_of("car-0")
    visible = sorted(set(np.unique(frame.link_ids[frame.object_ids == body]).tolist()))
    assert [p.part for p in parts] == [truth.parts[li + 1].name for li in visible]
    for inst, li in zip(parts, visible, strict=True):
        assert inst.cls == truth.parts[li + 1].cls.value
        assert inst.confidence == 1.0
        assert np.array_equal(inst.mask, (frame.object_ids == body) & (frame.link_ids == li))


def test_only_the_classes_asked_for(car_robot: SimRobot, frame: SimFrame) -> None:
    seg = GroundTruthSegmenter(car_robot.world)
    wheels = seg.segment(frame, {"wheel"})
    assert wheels and {w.cls for w in wheels} == {"wheel"}
    assert all(w.part is not None and w.part.endswith("-wheel") for w in wheels)
    assert seg.segment(frame, ["truck", "house"]) == []


def test_fixed_seed_gives_identical_noise(car_robot: SimRobot, frame: SimFrame) -> None:
    noise = NoiseModel(miss_probability=0.3, confidence_spread=0.2, erosion_px=2,
                       shift_sigma_px=2.0)
    runs = []
    for _ in range(2):
        seg = GroundTruthSegmenter(car_robot.world, noise=noise, seed=11)
        runs.append([_key(seg.segment(frame, PART_CLASSES)) for _ in range(3)])
    assert runs[0] == runs[1]
    other = GroundTruthSegmenter(car_robot.world, noise=noise, seed=12)
    assert [_key(other.segment(frame, PART_CLASSES)) for _ in range(3)] != runs[0]


def test_noise_degrades(car_robot: SimRobot, frame: SimFrame) -> None:
    clean = GroundTruthSegmenter(car_robot.world).segment(frame, PART_CLASSES)
    noisy = GroundTruthSegmenter(car_robot.world, noise=NoiseModel(
        confidence_spread=0.2, erosion_px=3), seed=1).segment(frame, PART_CLASSES)
    assert all(0.01 <= i.confidence <= 1.0 for i in noisy)
    assert any(i.confidence < 1.0 for i in noisy)
    assert sum(i.area for i in noisy) < sum(i.area for i in clean)
    blind = GroundTruthSegmenter(car_robot.world, noise=NoiseModel(miss_probability=1.0))
    assert blind.segment(frame, ["car", *PART_CLASSES]) == []
    skip = GroundTruthSegmenter(car_robot.world, always_miss={"car-0"})
    assert skip.segment(frame, ["car"]) == []


def test_bad_requests(car_robot: SimRobot, frame: SimFrame) -> None:
    seg = GroundTruthSegmenter(car_robot.world)
    with pytest.raises(sim.UnknownClassError, match="boat"):
        seg.segment(frame, ["boat"])
    plain = Frame(frame.rgb, frame.depth, frame.intrinsics, frame.camera_pose, frame.time)
    with pytest.raises(TypeError, match="SimFrame"):
        seg.segment(plain, ["car"])
    with pytest.raises(ValueError, match="miss_probability"):
        NoiseModel(miss_probability=1.5)
