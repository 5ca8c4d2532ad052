"""The first-views duplicate rule's geometry against brute force: point in polygon by ray
casting, a footprint's share inside another by counting grid samples."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from lsg_db import ValidationError
from planner.mission import MissionConfig
from planner.mission._duplicates import Footprint, InspectedArea, duplicate_of


def _in_rect(x: np.ndarray, y: np.ndarray, fp: Footprint) -> np.ndarray:
    c, s = math.cos(fp.yaw), math.sin(fp.yaw)
    dx, dy = x - fp.centre[0], y - fp.centre[1]
    along, across = dx * c + dy * s, -dx * s + dy * c
    return (np.abs(along) <= fp.size[0] / 2) & (np.abs(across) <= fp.size[1] / 2)


def _share(fp: Footprint, other: Footprint, n: int = 400) -> float:
    """The share of ``fp`` inside ``other``: ``n`` x ``n`` samples over ``fp``'s own frame."""
    u = (np.arange(n) + 0.5) / n - 0.5
    a, b = np.meshgrid(u * fp.size[0], u * fp.size[1])
    c, s = math.cos(fp.yaw), math.sin(fp.yaw)
    x = fp.centre[0] + a * c - b * s
    y = fp.centre[1] + a * s + b * c
    return float(np.mean(_in_rect(x, y, other)))


def _ray_cast(point: tuple[float, float], ring: tuple[tuple[float, float], ...]) -> bool:
    inside = False
    x, y = point
    for (x1, y1), (x2, y2) in zip(ring, ring[1:] + ring[:1], strict=True):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def _ring(rng: random.Random, cx: float, cy: float) -> tuple[tuple[float, float], ...]:
    """A convex polygon: points on an ellipse, counter-clockwise."""
    a, b = rng.uniform(2, 6), rng.uniform(2, 6)
    angles = sorted(rng.uniform(0, 2 * math.pi) for _ in range(rng.randint(5, 12)))
    return tuple((cx + a * math.cos(t), cy + b * math.sin(t)) for t in angles)


def _fp(rng: random.Random, spread: float = 8.0) -> Footprint:
    return Footprint((rng.uniform(-spread, spread), rng.uniform(-spread, spread)),
                     (rng.uniform(0.5, 5.0), rng.uniform(0.5, 3.0)),
                     rng.uniform(-math.pi, math.pi))


def test_the_polygon_rule_is_point_in_polygon() -> None:
    rng = random.Random(0)
    hits = 0
    for _ in range(300):
        ring = _ring(rng, rng.uniform(-3, 3), rng.uniform(-3, 3))
        fp = _fp(rng)
        area = InspectedArea("car-0", ring[0], ring, None)
        got = duplicate_of(fp, [area], overlap=1.0)
        expected = _ray_cast(fp.centre, ring)
        assert (got is not None) == expected, (fp, ring)
        if got is not None:
            hits += 1
            assert got.rule == "polygon" and got.target == "car-0"
    assert 30 < hits < 270  # both outcomes were exercised


def test_the_footprint_rule_is_the_share_inside() -> None:
    rng = random.Random(1)
    seen = {True: 0, False: 0}
    for _ in range(200):
        other = _fp(rng, 1.0)
        fp = Footprint((other.centre[0] + rng.uniform(-3, 3), other.centre[1] + rng.uniform(-3, 3)),
                       (rng.uniform(0.3, 3.0), rng.uniform(0.3, 2.0)), rng.uniform(-3, 3))
        area = InspectedArea("truck-1", (50.0, 50.0), (), other)  # no polygon: footprint only
        expected = _share(fp, other)
        if abs(expected - 0.5) < 0.02:
            continue  # too near the threshold for the grid's resolution
        got = duplicate_of(fp, [area], overlap=0.5)
        seen[expected >= 0.5] += 1
        assert (got is not None) == (expected >= 0.5), (fp, other, expected)
        if got is not None:
            assert got.rule == "footprint" and got.fraction == pytest.approx(expected, abs=0.02)
    assert seen[True] > 10 and seen[False] > 10


def test_inside_several_polygons_the_nearest_target_wins() -> None:
    square = ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0))
    fp = Footprint((3.0, 0.0), (1.0, 1.0), 0.0)
    areas = [InspectedArea("car-0", (0.0, 0.0), square, None),
             InspectedArea("car-1", (4.0, 0.0), square, None),
             InspectedArea("car-2", (-4.0, 0.0), square, None)]
    hit = duplicate_of(fp, areas, overlap=0.5)
    assert hit is not None and hit.target == "car-1"


def test_a_footprint_beside_every_inspected_target_is_no_duplicate() -> None:
    ring = ((-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0))
    area = InspectedArea("car-0", (0.0, 0.0), ring, Footprint((0.0, 0.0), (2.0, 1.0), 0.0))
    assert duplicate_of(Footprint((2.5, 0.0), (2.0, 1.0), 0.0), [area], overlap=0.5) is None
    assert duplicate_of(Footprint((0.0, 0.0), (1.0, 1.0), 0.0), [], overlap=0.5) is None


@pytest.mark.parametrize(("field", "value"), [
    ("duplicate_views", -1), ("duplicate_views", 1.5), ("duplicate_views", True),
    ("duplicate_overlap", 0.0), ("duplicate_overlap", 1.5), ("duplicate_overlap", "half"),
    ("duplicate_overlap", float("nan")),
])
def test_bad_duplicate_settings_are_refused(field: str, value: object) -> None:
    with pytest.raises(ValidationError, match=f"MissionConfig.{field}"):
        MissionConfig(**{field: value})  # type: ignore[arg-type]
