"""Scenarios: where targets, obstacles and the robot start are, plus their ground truth.

A scenario is plain data, built deterministically from its seed; :class:`sim.World` turns it
into a pybullet world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ._assets import (
    ObstacleKind,
    ObstacleSpec,
    PartClass,
    Road,
    SolidKind,
    TargetClass,
    TargetSpec,
    make_target,
)
from ._errors import ScenarioError, UnknownScenarioError
from ._geometry import Vec3, box_corners, cylinder_aabb, quat_from_yaw, quat_to_matrix

__all__ = [
    "SCENARIO_NAMES",
    "PartTruth",
    "Scenario",
    "TargetTruth",
    "campus_two_cars",
    "random_city",
    "scenario",
    "showroom",
    "small_city",
]

SCENARIO_NAMES: tuple[str, ...] = ("small-city", "campus-two-cars", "random", "showroom")
_RANDOM_SYNTAX = "random[:SEED[:N_TARGETS[:EXTENT]]]"

CONCRETE: tuple[tuple[float, float, float, float], ...] = (
    (0.62, 0.60, 0.57, 1.0),
    (0.55, 0.57, 0.60, 1.0),
    (0.70, 0.66, 0.58, 1.0),
    (0.48, 0.47, 0.46, 1.0),
    (0.66, 0.58, 0.52, 1.0),
)
WALL_GREY = (0.58, 0.56, 0.52, 1.0)


@dataclass(frozen=True)
class PartTruth:
    """Ground truth of one part: its link and world-frame axis-aligned box."""

    name: str
    cls: PartClass
    link: int
    aabb_min: Vec3
    aabb_max: Vec3

    @property
    def centre(self) -> Vec3:
        """Centre of the part's box."""
        a, b = self.aabb_min, self.aabb_max
        return ((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0, (a[2] + b[2]) / 2.0)

    def contains(self, point: NDArray[np.float64] | Vec3, *, tol: float = 0.0) -> bool:
        """Whether ``point`` lies in the box grown by ``tol`` metres."""
        p = np.asarray(point, dtype=np.float64)
        lo = np.asarray(self.aabb_min) - tol
        hi = np.asarray(self.aabb_max) + tol
        return bool(np.all(p >= lo) and np.all(p <= hi))


@dataclass(frozen=True)
class TargetTruth:
    """Ground truth of a target: class, label, pose and parts."""

    label: str
    cls: TargetClass
    position: Vec3
    yaw: float
    size: Vec3
    parts: tuple[PartTruth, ...]

    @property
    def pose(self) -> tuple[float, ...]:
        """Pose of the target frame as x, y, z, qx, qy, qz, qw."""
        return (*self.position, *quat_from_yaw(self.yaw))

    @property
    def aabb_min(self) -> Vec3:
        """Lower corner of the whole target's box."""
        m = np.min([p.aabb_min for p in self.parts], axis=0)
        return (float(m[0]), float(m[1]), float(m[2]))

    @property
    def aabb_max(self) -> Vec3:
        """Upper corner of the whole target's box."""
        m = np.max([p.aabb_max for p in self.parts], axis=0)
        return (float(m[0]), float(m[1]), float(m[2]))

    def part(self, name: str) -> PartTruth:
        """A part by name."""
        for p in self.parts:
            if p.name == name:
                return p
        known = ", ".join(p.name for p in self.parts)
        raise KeyError(f"{self.label} has no part {name!r}; parts: {known}")


def target_truth(spec: TargetSpec) -> TargetTruth:
    """Compute the ground truth of a placed target from its geometry."""
    rz = quat_to_matrix(quat_from_yaw(spec.yaw))
    origin = np.asarray(spec.position, dtype=np.float64)
    parts = []
    for link, part in enumerate(spec.parts, start=-1):
        lows, highs = [], []
        for solid in part.solids:
            rot = rz @ quat_to_matrix(solid.orientation)
            centre = rz @ np.asarray(solid.position) + origin
            if solid.kind is SolidKind.CYLINDER:
                lo, hi = cylinder_aabb(centre, rot, solid.half_extents[0], solid.half_extents[2])
            else:
                if solid.kind is SolidKind.BOX:
                    pts = box_corners(centre, rot, solid.half_extents)
                else:
                    pts = np.asarray(solid.vertices) @ rot.T + centre
                lo, hi = pts.min(axis=0), pts.max(axis=0)
            lows.append(lo)
            highs.append(hi)
        lo_all = np.min(lows, axis=0)
        hi_all = np.max(highs, axis=0)
        parts.append(
            PartTruth(
                part.name,
                part.cls,
                link,
                (float(lo_all[0]), float(lo_all[1]), float(lo_all[2])),
                (float(hi_all[0]), float(hi_all[1]), float(hi_all[2])),
            )
        )
    return TargetTruth(
        spec.label, spec.cls, spec.position, spec.yaw, (spec.length, spec.width, spec.height),
        tuple(parts),
    )


@dataclass(frozen=True)
class Scenario:
    """A world to build: ground, roads, obstacles, targets and the robot's start.

    Attributes
    ----------
    name
        Scenario name (``small-city``, ``campus-two-cars``, ``random:SEED:N:EXTENT``).
    seed
        Seed everything random in the scenario was drawn from.
    extent
        Side of the square world in metres, centred on the origin.
    targets, obstacles, roads
        What stands in the world.
    start
        Robot start as x, y, z, qx, qy, qz, qw (z = 0: on the ground).
    """

    name: str
    seed: int
    extent: float
    targets: tuple[TargetSpec, ...]
    obstacles: tuple[ObstacleSpec, ...]
    roads: tuple[Road, ...]
    start: tuple[float, float, float, float, float, float, float]

    def ground_truth(self) -> tuple[TargetTruth, ...]:
        """Ground truth of every target, in the order of :attr:`targets`."""
        return tuple(target_truth(t) for t in self.targets)

    def target(self, label: str) -> TargetSpec:
        """A target by label."""
        for t in self.targets:
            if t.label == label:
                return t
        known = ", ".join(t.label for t in self.targets)
        raise KeyError(f"scenario {self.name} has no target {label!r}; targets: {known}")

    @property
    def start_xy_yaw(self) -> tuple[float, float, float]:
        """Start as (x, y, yaw)."""
        x, y, _, qx, qy, qz, qw = self.start
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return (x, y, yaw)


Pose7 = tuple[float, float, float, float, float, float, float]


def _start(x: float, y: float, yaw: float) -> Pose7:
    q = quat_from_yaw(yaw)
    return (x, y, 0.0, q[0], q[1], q[2], q[3])


class _Labeller:
    def __init__(self) -> None:
        self._count: dict[TargetClass, int] = {}

    def __call__(self, cls: TargetClass) -> str:
        k = self._count.get(cls, 0)
        self._count[cls] = k + 1
        return f"{cls.value}-{k}"


def _building(name: str, x0: float, x1: float, y0: float, y1: float, height: float,
              colour: tuple[float, float, float, float]) -> ObstacleSpec:
    return ObstacleSpec(
        name, ObstacleKind.BUILDING, ((x0 + x1) / 2.0, (y0 + y1) / 2.0, height / 2.0), 0.0,
        ((x1 - x0) / 2.0, (y1 - y0) / 2.0, height / 2.0), colour,
    )


def _wall(name: str, x0: float, y0: float, x1: float, y1: float, height: float,
          thickness: float = 0.3) -> ObstacleSpec:
    length = math.hypot(x1 - x0, y1 - y0)
    yaw = math.atan2(y1 - y0, x1 - x0)
    return ObstacleSpec(
        name, ObstacleKind.WALL, ((x0 + x1) / 2.0, (y0 + y1) / 2.0, height / 2.0), yaw,
        (length / 2.0, thickness / 2.0, height / 2.0), WALL_GREY,
    )


# --------------------------------------------------------------------------------------------
# small-city


def small_city(seed: int = 0) -> Scenario:
    """A 3x3-block town of 80 m with 7 targets (5 cars, 2 trucks) parked along its streets.

    Like the paper's simulation: targets distributed among buildings, the robot starting at a
    crossing. The layout is fixed; the seed varies sizes, paints, building heights and small
    offsets of the parked vehicles.
    """
    rng = np.random.default_rng(seed)
    extent = 80.0
    streets = (-15.0, 15.0)
    roads = tuple(
        [Road((0.0, s), (extent / 2.0, 6.0)) for s in streets]
        + [Road((s, 0.0), (6.0, extent / 2.0)) for s in streets]
    )
    obstacles: list[ObstacleSpec] = []
    k = 0
    for bx in (-30.0, 0.0, 30.0):
        for by in (-30.0, 0.0, 30.0):
            x0, x1, y0, y1 = bx - 8.0, bx + 8.0, by - 8.0, by + 8.0
            if bx == 0.0 and by == 0.0:  # central plaza: a low wall and a small pavilion
                obstacles.append(_wall("wall-0", -6.0, -3.0, 2.0, -3.0, 1.2))
                obstacles.append(_building(f"building-{k}", 1.0, 7.0, 1.0, 7.0,
                                           float(rng.uniform(4.0, 6.0)),
                                           CONCRETE[int(rng.integers(len(CONCRETE)))]))
                k += 1
                continue
            if rng.random() < 0.5:  # split along x
                cut = float(rng.uniform(-2.0, 2.0)) + bx
                parts = [(x0, cut - 1.0, y0, y1), (cut + 1.0, x1, y0, y1)]
            else:
                cut = float(rng.uniform(-2.0, 2.0)) + by
                parts = [(x0, x1, y0, cut - 1.0), (x0, x1, cut + 1.0, y1)]
            for ax0, ax1, ay0, ay1 in parts:
                obstacles.append(_building(f"building-{k}", ax0, ax1, ay0, ay1,
                                           float(rng.uniform(7.0, 20.0)),
                                           CONCRETE[int(rng.integers(len(CONCRETE)))]))
                k += 1
    slots: tuple[tuple[TargetClass, float, float, float], ...] = (
        (TargetClass.CAR, -3.0, -19.0, 0.0),
        (TargetClass.TRUCK, 8.0, -11.0, math.pi),
        (TargetClass.CAR, -11.0, 4.0, math.pi / 2.0),
        (TargetClass.CAR, 19.0, -3.0, -math.pi / 2.0),
        (TargetClass.TRUCK, 3.0, 19.0, 0.0),
        (TargetClass.CAR, -19.0, 26.0, math.pi / 2.0),
        (TargetClass.CAR, 27.0, 11.0, math.pi),
    )
    label = _Labeller()
    targets = []
    for cls, x, y, yaw in slots:
        jitter = rng.uniform(-0.5, 0.5, size=2)
        dyaw = float(rng.uniform(-0.05, 0.05))
        pos = (x + float(jitter[0]) * abs(math.cos(yaw)), y + float(jitter[1]) * abs(math.sin(yaw)),
               0.0)
        targets.append(make_target(cls, label(cls), rng, pos, yaw + dyaw))
    return Scenario("small-city", seed, extent, tuple(targets), tuple(obstacles), roads,
                    _start(-15.0, -15.0, 0.0))


# --------------------------------------------------------------------------------------------
# campus-two-cars


def campus_two_cars(seed: int = 0) -> Scenario:
    """Two cars on a campus, like the paper's field run.

    ``car-0`` stands 10 m ahead of the start; ``car-1`` is parked behind a building, hidden
    from every heading at the start, and comes into view from around ``car-0``.
    """
    rng = np.random.default_rng(seed)
    extent = 60.0
    obstacles = [
        _building("building-0", 2.0, 11.5, 3.0, 10.0, float(rng.uniform(7.0, 10.0)), CONCRETE[0]),
        _building("building-1", -22.0, -10.0, -16.0, -6.0, float(rng.uniform(8.0, 14.0)),
                  CONCRETE[2]),
        _building("building-2", 14.0, 26.0, -20.0, -12.0, float(rng.uniform(6.0, 12.0)),
                  CONCRETE[1]),
        _wall("wall-0", -8.0, 6.0, -8.0, 16.0, 1.5),
        _wall("wall-1", 20.0, 2.0, 26.0, 2.0, 1.0),
    ]
    roads = (Road((5.0, 0.0), (25.0, 3.0)), Road((16.0, 8.0), (4.0, 5.0)))
    label = _Labeller()
    targets = (
        make_target(TargetClass.CAR, label(TargetClass.CAR), rng, (10.0, 0.0, 0.0),
                    float(rng.uniform(-0.05, 0.05))),
        make_target(TargetClass.CAR, label(TargetClass.CAR), rng, (16.0, 6.0, 0.0), 0.0),
    )
    return Scenario("campus-two-cars", seed, extent, targets, tuple(obstacles), roads,
                    _start(0.0, 0.0, 0.0))


# --------------------------------------------------------------------------------------------
# random


def _rect(cx: float, cy: float, yaw: float, hx: float, hy: float) -> tuple[float, ...]:
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    ex, ey = c * hx + s * hy, s * hx + c * hy
    return (cx - ex, cx + ex, cy - ey, cy + ey)


def _overlaps(a: tuple[float, ...], b: tuple[float, ...], gap: float) -> bool:
    return not (a[1] + gap <= b[0] or b[1] + gap <= a[0] or a[3] + gap <= b[2] or
                b[3] + gap <= a[2])


def random_city(seed: int = 0, n_targets: int = 10, extent: float = 100.0) -> Scenario:
    """A random town for scale tests.

    Parameters
    ----------
    seed
        Seed of every random draw.
    n_targets
        Number of targets (about 60 % cars, 25 % trucks, 15 % houses).
    extent
        Side of the square world, metres.

    Raises
    ------
    ScenarioError
        If the parameters are invalid or the targets do not fit.
    """
    if n_targets < 0:
        raise ScenarioError(f"n_targets must be >= 0, got {n_targets}")
    if not extent >= 20.0:
        raise ScenarioError(f"extent must be at least 20 m, got {extent}")
    rng = np.random.default_rng(seed)
    half = extent / 2.0 - 2.0
    taken: list[tuple[float, ...]] = [(-4.0, 4.0, -4.0, 4.0)]  # keep the start clear
    obstacles: list[ObstacleSpec] = []
    n_buildings = int(extent * extent / 1200.0)
    for i in range(n_buildings):
        for _ in range(50):
            hx, hy = rng.uniform(4.0, 10.0, size=2)
            cx, cy = rng.uniform(-half + hx, half - hx), rng.uniform(-half + hy, half - hy)
            r = _rect(float(cx), float(cy), 0.0, float(hx), float(hy))
            if not any(_overlaps(r, t, 6.0) for t in taken):
                taken.append(r)
                obstacles.append(_building(f"building-{i}", r[0], r[1], r[2], r[3],
                                           float(rng.uniform(6.0, 25.0)),
                                           CONCRETE[int(rng.integers(len(CONCRETE)))]))
                break
    classes = rng.choice(
        np.array([TargetClass.CAR, TargetClass.TRUCK, TargetClass.HOUSE], dtype=object),
        size=n_targets, p=[0.6, 0.25, 0.15],
    )
    label = _Labeller()
    targets: list[TargetSpec] = []
    for cls in classes:
        tcls = TargetClass(cls)
        lab = label(tcls)
        for _ in range(200):
            yaw = float(rng.uniform(-math.pi, math.pi))
            cx, cy = (float(v) for v in rng.uniform(-half + 6.0, half - 6.0, size=2))
            spec = make_target(tcls, lab, rng, (cx, cy, 0.0), yaw)
            r = _rect(cx, cy, yaw, spec.length / 2.0, spec.width / 2.0)
            if not any(_overlaps(r, t, 3.0) for t in taken):
                taken.append(r)
                targets.append(spec)
                break
        else:
            raise ScenarioError(
                f"could not place {n_targets} targets in a {extent:g} m world "
                f"(placed {len(targets)}): use a larger extent"
            )
    n_walls = int(extent / 25.0)
    walls = 0
    for _ in range(n_walls * 20):
        if walls >= n_walls:
            break
        length = float(rng.uniform(5.0, 15.0))
        yaw = float(rng.choice([0.0, math.pi / 2.0]))
        cx, cy = (float(v) for v in rng.uniform(-half + 8.0, half - 8.0, size=2))
        r = _rect(cx, cy, yaw, length / 2.0, 0.15)
        if not any(_overlaps(r, t, 3.0) for t in taken):
            taken.append(r)
            dx, dy = math.cos(yaw) * length / 2.0, math.sin(yaw) * length / 2.0
            obstacles.append(_wall(f"wall-{walls}", cx - dx, cy - dy, cx + dx, cy + dy,
                                   float(rng.uniform(1.0, 2.5))))
            walls += 1
    name = f"random:{seed}:{n_targets}:{extent:g}"
    return Scenario(name, seed, extent, tuple(targets), tuple(obstacles), (),
                    _start(0.0, 0.0, float(rng.uniform(-math.pi, math.pi))))


def showroom(cls: TargetClass | str = TargetClass.CAR, seed: int = 0) -> Scenario:
    """One target at the origin (heading +x), a wall 12 m to its right, the start 4 m away.

    Small and fast: for tests, close-up snapshots and rendering training images.
    """
    try:
        tcls = TargetClass(cls)
    except ValueError:
        known = ", ".join(c.value for c in TargetClass)
        raise ScenarioError(f"unknown target class {cls!r}; known: {known}") from None
    rng = np.random.default_rng(seed)
    target = make_target(tcls, f"{tcls.value}-0", rng, (0.0, 0.0, 0.0), 0.0)
    wall = _wall("wall-0", -6.0, -12.0, 6.0, -12.0, 3.0)
    clear = target.width / 2.0 + 4.0
    return Scenario(f"showroom:{tcls.value}", seed, 40.0, (target,), (wall,), (),
                    _start(0.0, -clear, math.pi / 2.0))


def scenario(name: str, *, seed: int | None = None) -> Scenario:
    """Build a scenario by name.

    Parameters
    ----------
    name
        ``small-city``, ``campus-two-cars``, ``random[:SEED[:N_TARGETS[:EXTENT]]]`` or
        ``showroom[:CLASS]`` (one target of a class, default car).
    seed
        Seed override (the seed in a ``random:`` name wins over it).

    Raises
    ------
    UnknownScenarioError
        If the name is none of the known scenarios.
    ScenarioError
        If the parameters of ``random:`` are malformed or do not fit.
    """
    base = seed if seed is not None else 0
    if name == "small-city":
        return small_city(base)
    if name == "campus-two-cars":
        return campus_two_cars(base)
    if name == "showroom" or name.startswith("showroom:"):
        return showroom(name.partition(":")[2] or TargetClass.CAR, base)
    if name == "random" or name.startswith("random:"):
        fields = name.split(":")[1:]
        if len(fields) > 3:
            raise ScenarioError(f"malformed scenario {name!r}: expected {_RANDOM_SYNTAX}")
        try:
            r_seed = int(fields[0]) if fields and fields[0] else base
            n = int(fields[1]) if len(fields) > 1 and fields[1] else 10
            ext = float(fields[2]) if len(fields) > 2 and fields[2] else 100.0
        except ValueError as exc:
            raise ScenarioError(
                f"malformed scenario {name!r}: expected {_RANDOM_SYNTAX} with integers "
                "for SEED and N_TARGETS and a number for EXTENT"
            ) from exc
        return random_city(r_seed, n, ext)
    raise UnknownScenarioError(
        f"unknown scenario {name!r}; known: small-city, campus-two-cars, {_RANDOM_SYNTAX}, "
        "showroom[:car|truck|house]"
    )
