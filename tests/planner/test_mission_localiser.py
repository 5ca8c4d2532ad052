"""The Localiser port without the vision extra: the centroid localiser on an analytic depth
image (a wall facing the camera), and the Box record's checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.mission import CentroidLocaliser
from planner.ports import Box, Frame, Intrinsics, Localiser

INTR = Intrinsics.from_hfov(64, 48, 90.0)
# optical frame looking along world +x: optical z -> world x, optical x -> world -y,
# optical y -> world -z (a rotation about the axes; quaternion x, y, z, w)
_Q = (0.5, -0.5, 0.5, -0.5)


def _frame(distance: float) -> Frame:
    """A flat wall ``distance`` metres ahead of a camera at the origin, 1 m up."""
    depth = np.full((48, 64), distance, dtype=np.float32)
    return Frame(np.zeros((48, 64, 3), np.uint8), depth, INTR, np.array([0, 0, 1.0, *_Q]), 0.0)


def test_the_centroid_is_pushed_along_the_viewing_ray() -> None:
    mask = np.zeros((48, 64), bool)
    mask[14:34, 22:42] = True  # a patch around the principal point
    loc = CentroidLocaliser(surface_offset=1.0)
    assert isinstance(loc, Localiser)
    box = loc.localise([(mask, _frame(5.0))])
    assert box is not None
    # the wall's points: x = 5, centred on the optical axis (pixel centres 22..41, 14..33)
    u = (np.arange(22, 42) - INTR.cx) * 5.0 / INTR.fx
    v = (np.arange(14, 34) - INTR.cy) * 5.0 / INTR.fy
    expected = np.array([5.0 + 1.0, -u.mean(), 1.0 - v.mean()])
    np.testing.assert_allclose(box.centre, expected, atol=1e-6)
    assert box.points == box.inliers == mask.sum()
    # two views: the mean of their centres
    two = loc.localise([(mask, _frame(5.0)), (mask, _frame(7.0))])
    assert two is not None and two.centre[0] == pytest.approx(7.0)


def test_no_depth_no_box() -> None:
    empty = _frame(5.0)
    mask = np.zeros((48, 64), bool)
    mask[0, :5] = True  # fewer than min_points pixels
    assert CentroidLocaliser().localise([(mask, empty)]) is None
    assert CentroidLocaliser().localise([]) is None


@pytest.mark.parametrize(("centre", "extent", "yaw"), [
    ((0.0, 0.0, math.nan), (1.0, 1.0, 1.0), 0.0),
    ((0.0, 0.0), (1.0, 1.0, 1.0), 0.0),
    ((0.0, 0.0, 0.0), (1.0, -1.0, 1.0), 0.0),
    ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), math.inf),
])
def test_a_bad_box_is_refused(centre: tuple[float, ...], extent: tuple[float, ...],
                              yaw: float) -> None:
    with pytest.raises(ValueError, match=r"centre|extent|box"):
        Box(np.array(centre), np.array(extent), yaw, 10, 10, 0.0)
