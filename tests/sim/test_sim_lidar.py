"""LiDAR: ranges against known geometry, batching past pybullet's per-call limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sim


def test_vlp16_defaults() -> None:
    lidar = sim.LidarModel()
    assert lidar.channels == 16
    assert lidar.n_rays == 16 * 1800
    el = np.degrees(np.arcsin(lidar.directions()[:, 2]))
    assert el.min() == pytest.approx(-15.0)
    assert el.max() == pytest.approx(15.0)


def test_lidar_hits_a_wall_at_the_right_range(car_world: sim.World) -> None:
    # the showroom wall is 0.3 m thick, centred on y = -12: its face is at y = -11.85
    lidar = sim.LidarModel(horizontal_resolution_deg=1.0)
    origin = np.array([3.0, -5.0, 1.0])
    pose = (*origin, *sim.quat_from_yaw(-math.pi / 2.0))  # facing the wall (-y)
    scan = lidar.scan(car_world, pose)
    on_wall = scan.body == car_world.body_id("wall-0")
    assert on_wall.sum() > 100
    d = (scan.points[on_wall] - origin) / scan.ranges[on_wall, None]
    expected = (-11.85 - origin[1]) / d[:, 1]  # distance along each ray to the wall face
    assert np.allclose(scan.ranges[on_wall], expected, atol=2e-3)
    assert np.allclose(scan.points[on_wall, 1], -11.85, atol=2e-3)
    # the beam closest to straight ahead reads the perpendicular distance (6.85 m) / cos(1°)
    ahead = np.argmax(-d[:, 1])
    assert scan.ranges[on_wall][ahead] == pytest.approx(6.85 / math.cos(math.radians(1.0)),
                                                        abs=2e-3)


def test_ray_batches_keep_every_ray_in_order_across_the_batch_limit(
        car_world: sim.World) -> None:
    # pybullet answers at most 16383 rays a call (16384 silently returns one fewer): two full
    # batches and a few rays, every other ray pointing down at the ground (fraction 3/4), the
    # others up into nothing; a lost or shifted ray breaks the pattern at a batch boundary
    n = 2 * 16383 + 5
    i = np.arange(n)
    xy = np.column_stack([6.0 + (i % 97) * 0.05, -6.0 + (i // 97) * 0.04])
    origins = np.column_stack([xy, np.full(n, 3.0)])
    down = i % 2 == 0
    ends = origins + np.where(down[:, None], [0.0, 0.0, -4.0], [0.0, 0.0, 4.0])
    hits = car_world.ray_test(origins, ends)
    assert len(hits.body) == n
    assert (hits.hit == down).all()
    np.testing.assert_allclose(hits.fraction[down], 0.75, atol=1e-6)
    np.testing.assert_allclose(hits.position[down][:, :2], xy[down], atol=1e-9)
    assert (hits.fraction[~down] == 1.0).all()
    for k in (16381, 16382, 16383, 16384, 32765, 32766, 32767, n - 1):  # one ray alone
        single = car_world.ray_test(origins[k], ends[k:k + 1])
        assert single.body[0] == hits.body[k] and single.fraction[0] == hits.fraction[k]


def test_scan_is_batched_past_16383_rays(car_world: sim.World) -> None:
    lidar = sim.LidarModel()  # 28 800 rays: two batches
    scan = lidar.scan(car_world, (0.0, -5.0, 0.8, 0.0, 0.0, 0.0, 1.0))
    assert scan.n_rays == 28800
    # every downward beam hits the ground within range
    assert len(scan.points) >= 28800 // 2
    ranges = np.linalg.norm(scan.points - scan.origin, axis=1)
    assert np.allclose(ranges, scan.ranges, atol=1e-6)


def test_range_limit_drops_far_hits(car_world: sim.World) -> None:
    short = sim.LidarModel(horizontal_resolution_deg=2.0, max_range=4.0)
    scan = short.scan(car_world, (0.0, -5.0, 0.8, 0.0, 0.0, 0.0, 1.0))
    assert len(scan.points) > 0
    assert scan.ranges.max() <= 4.0 + 1e-9
    assert car_world.body_id("wall-0") not in scan.body.tolist()
