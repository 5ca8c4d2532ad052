"""FLIE inspection geometry and the mission loop's config and state, against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lsg_db import ValidationError
from planner.mission import (
    LoopState,
    MissionConfig,
    Phase,
    level_heights,
    next_view_pose,
    surface_near,
)


def _box_scan(cx: float, cy: float, hx: float, hy: float, *, z: float = 0.8,
              n: int = 400) -> np.ndarray:
    """Points on the faces of an axis-aligned box footprint (a brute-force 'scan')."""
    t = np.linspace(-1, 1, n)
    faces = [np.column_stack([cx + hx * t, np.full(n, cy - hy)]),
             np.column_stack([cx + hx * t, np.full(n, cy + hy)]),
             np.column_stack([np.full(n, cx - hx), cy + hy * t]),
             np.column_stack([np.full(n, cx + hx), cy + hy * t])]
    xy = np.concatenate(faces)
    return np.column_stack([xy, np.full(len(xy), z)])


def _dist_to_box(p: tuple[float, float], cx: float, cy: float, hx: float, hy: float) -> float:
    dx = max(abs(p[0] - cx) - hx, 0.0)
    dy = max(abs(p[1] - cy) - hy, 0.0)
    return math.hypot(dx, dy)


def _surface(points: np.ndarray, centre: tuple[float, float] = (0.0, 0.0)):
    s = surface_near(points, centre, z_band=(0.15, 3.0), obstacle_band=(0.1, 1.0),
                     search_radius=8.0, gap=0.7)
    assert s is not None
    return s


def test_view_pose_lies_at_the_standoff_and_faces_the_target() -> None:
    surface = _surface(_box_scan(0, 0, 2.25, 0.9))
    goal = next_view_pose(surface, (0.0, -3.4), standoff=2.5, min_standoff=1.0, step=1.6,
                          keep=0.75)
    assert goal is not None
    assert _dist_to_box(goal.xy, 0, 0, 2.25, 0.9) == pytest.approx(2.5, abs=0.05)
    # counter-clockwise around the target: from below it, the next pose is to the right
    assert goal.xy[0] > 0.0
    assert math.dist(goal.xy, (0.0, -3.4)) == pytest.approx(1.6, abs=0.1)
    # facing: the ray along the heading hits the box within the stand-off (+ a little)
    ray = np.array([math.cos(goal.yaw), math.sin(goal.yaw)])
    hits = [s for s in np.linspace(0, 4, 401)
            if _dist_to_box(tuple(np.array(goal.xy) + s * ray), 0, 0, 2.25, 0.9) < 1e-3]
    assert hits and hits[0] == pytest.approx(2.5, abs=0.1)


def test_an_obstacle_pulls_the_view_pose_closer() -> None:
    box = _box_scan(0, 0, 2.25, 0.9)
    wall = np.column_stack([np.linspace(-8, 8, 300), np.full(300, -3.0), np.full(300, 0.5)])
    surface = _surface(np.concatenate([box, wall]))
    assert len(surface.obstacles) > 0
    goal = next_view_pose(surface, (0.0, -1.9), standoff=2.5, min_standoff=1.0, step=1.0,
                          keep=0.75)
    assert goal is not None and goal.standoff < 2.5
    assert min(abs(goal.xy[1] - (-3.0)), 99) >= 0.75 - 1e-9
    blocked = next_view_pose(surface, (0.0, -1.9), standoff=2.5, min_standoff=1.0, step=1.0,
                             keep=3.0)
    # with keep 3 m every pose below the box is too close to the wall; above it is free
    assert blocked is None or blocked.xy[1] > 0


def test_surface_separates_the_target_from_a_nearby_building() -> None:
    box = _box_scan(0, 0, 2.25, 0.9)
    building = _box_scan(0, 5.0, 6.0, 2.0)
    surface = _surface(np.concatenate([box, building]), centre=(0.3, -0.2))
    assert np.all(np.abs(surface.points[:, 1]) <= 0.9 + 0.1)
    assert surface.centre[0] == pytest.approx(0.0, abs=0.1)
    assert surface_near(box, (20.0, 20.0), z_band=(0.15, 3.0), obstacle_band=(0.1, 1.0),
                        search_radius=6.0, gap=0.7) is None


def test_level_heights() -> None:
    assert level_heights(2.8, flying=False, lowest=1.0, spacing=1.5, ground=0.7) == (0.7,)
    assert level_heights(2.8, flying=True, lowest=1.0, spacing=1.5, ground=0.7) == (1.0, 2.5)
    assert level_heights(1.4, flying=True, lowest=1.0, spacing=1.5, ground=0.7) == (1.0,)


def test_config_rejects_bad_values() -> None:
    assert MissionConfig().d_valid == 5.0  # the paper's d_valid
    with pytest.raises(ValidationError, match="step"):
        MissionConfig(step=0.0)
    with pytest.raises(ValidationError, match="min_safety_distance"):
        MissionConfig(min_safety_distance=3.0)
    assert MissionConfig().to_json()["weights"] == {"proximity": 1.0, "area": 1.0,
                                                    "centrality": 1.0}


def test_loop_state_round_trips_through_json() -> None:
    st = LoopState(phase=Phase.INSPECT, sub="capture", target="car-1", centre=[1.0, 2.0, 3.0],
                   clock=12.345678901234567, given_up=[{"target": "car-3", "reason": "x"}])
    back = LoopState.from_json(__import__("json").loads(st.dumps()))
    assert back == st and back.phase is Phase.INSPECT
