"""One pose rule for every record and port: lsg_db.as_pose."""

from __future__ import annotations

import numpy as np
import pytest

from lsg_db import Agent, LSGError, Pose, ValidationError, as_pose


def test_as_pose_is_read_only_float64_and_normalised() -> None:
    q = np.array([0.1, -0.2, 0.3, 0.9])
    q = q / np.linalg.norm(q) * 1.0004  # drift within the tolerance
    pose = as_pose([1, 2, 3, *q])
    assert pose.dtype == np.float64 and pose.shape == (7,)
    assert not pose.flags.writeable
    np.testing.assert_allclose(pose[3:], q / np.linalg.norm(q), rtol=0, atol=1e-15)
    assert abs(np.linalg.norm(pose[3:]) - 1) < 1e-15
    with pytest.raises(ValueError, match="read-only"):
        pose[0] = 5.0


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ([0, 0, 0, 0, 0, 0, 2], "unit quaternion"),
        ([0, 0, 0, 0, 0, 0, 0], "unit quaternion"),
        ([0, 0, 0, 0, 0, 1], r"shape \(7,\)"),
        ([0, 0, float("nan"), 0, 0, 0, 1], "finite"),
        ("pose", "7 numbers"),
    ],
)
def test_as_pose_rejects(value: object, message: str) -> None:
    with pytest.raises(ValidationError, match=message) as info:
        as_pose(value, what="camera_pose")
    assert isinstance(info.value, LSGError) and isinstance(info.value, ValueError)
    assert info.value.field == "camera_pose"


@pytest.mark.parametrize("norm", [0.9995, 1.0, 1.0009, 1.01, 0.98])
def test_records_and_as_pose_share_one_rule(norm: float) -> None:
    value = (1.0, 2.0, 0.5, 0.0, 0.0, 0.6 * norm, 0.8 * norm)
    accepted = abs(norm - 1) <= 1e-3
    for make in (lambda: as_pose(value), lambda: Agent(pose=value),
                 lambda: Pose("car-0/Level-0", 0, value)):
        if accepted:
            make()
        else:
            with pytest.raises(ValidationError, match="unit quaternion"):
                make()
    if accepted:
        assert Pose("car-0/Level-0", 0, value).pose == tuple(as_pose(value).tolist())
