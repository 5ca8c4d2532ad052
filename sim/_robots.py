"""Kinematic robots: a Spot-sized ground robot and a multirotor.

Moves are straight lines checked for collisions by placing the robot's probe shape at samples
along the segment (teleport and check); a blocked move stops at the last free sample and says
why. No dynamics are simulated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._errors import ConfigError
from ._geometry import (
    as_pose7,
    quat_from_euler,
    quat_from_yaw,
    quat_multiply,
    quat_to_matrix,
    yaw_of,
)
from ._world import BodyKind, Contact, World

__all__ = ["KinematicRobot", "MoveOutcome", "MoveStatus", "RobotKind", "RobotSpec"]


class RobotKind(StrEnum):
    """Kinds of robot."""

    GROUND = "ground"
    MULTIROTOR = "multirotor"


class MoveStatus(StrEnum):
    """How a move ended."""

    REACHED = "reached"
    BLOCKED = "blocked"


@dataclass(frozen=True)
class RobotSpec:
    """Size, sensors mounts and speed of a kinematic robot.

    The base frame of a ground robot lies on the ground under its centre (z = 0); that of a
    multirotor is its centre. Sensor offsets are in the base frame (x forward, z up).

    Attributes
    ----------
    kind
        Ground robot (one inspection level) or multirotor (free height).
    radius
        Radius of the collision probe: a vertical cylinder (ground) or a sphere (multirotor).
    probe_bottom, probe_top
        Vertical extent of a ground robot's cylinder above its base frame; the gap under it
        lets it stand on the ground without touching it.
    camera_offset, camera_pitch_deg
        Camera position in the base frame and its downward tilt.
    lidar_offset
        LiDAR position in the base frame.
    speed, yaw_rate
        Travel speed (m/s) and turn rate (rad/s), for the duration of a move.
    min_altitude, max_altitude
        Height limits of a multirotor's base frame.
    clearance
        A move is blocked where the probe comes closer than this to an obstacle, metres.
    step
        Largest distance between collision samples along a move (at most ``radius / 2``).
    """

    kind: RobotKind
    radius: float
    probe_bottom: float = 0.0
    probe_top: float = 0.0
    camera_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_pitch_deg: float = 0.0
    lidar_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    speed: float = 1.0
    yaw_rate: float = 1.0
    min_altitude: float = 0.0
    max_altitude: float = 0.0
    clearance: float = 0.05
    step: float = 0.2

    def __post_init__(self) -> None:
        if self.radius <= 0 or self.speed <= 0 or self.yaw_rate <= 0 or self.step <= 0:
            raise ConfigError("robot radius, speed, yaw_rate and step must be positive")
        if self.kind is RobotKind.GROUND and not self.probe_top > self.probe_bottom:
            raise ConfigError("a ground robot's probe needs probe_top > probe_bottom")
        if self.kind is RobotKind.MULTIROTOR and not self.max_altitude > self.min_altitude:
            raise ConfigError("a multirotor needs max_altitude > min_altitude")

    @classmethod
    def spot(cls, **changes: object) -> RobotSpec:
        """A Boston Dynamics Spot-sized ground robot, camera 0.7 m above the ground."""
        base = cls(
            RobotKind.GROUND, radius=0.55, probe_bottom=0.12, probe_top=0.85,
            camera_offset=(0.35, 0.0, 0.7), lidar_offset=(0.0, 0.0, 0.8),
            speed=1.0, yaw_rate=1.0,
        )
        return replace(base, **changes)  # type: ignore[arg-type]

    @classmethod
    def multirotor(cls, **changes: object) -> RobotSpec:
        """A 0.9 m multirotor with a forward camera and a LiDAR on top."""
        base = cls(
            RobotKind.MULTIROTOR, radius=0.45, camera_offset=(0.2, 0.0, -0.05),
            lidar_offset=(0.0, 0.0, 0.12), speed=2.0, yaw_rate=1.5,
            min_altitude=0.6, max_altitude=40.0,
        )
        return replace(base, **changes)  # type: ignore[arg-type]

    def level_heights(self, target_height: float, *, spacing: float = 1.5) -> tuple[float, ...]:
        """Base-frame heights of the inspection levels around a target ``target_height`` tall.

        A ground robot has one level (its own); a multirotor flies levels ``spacing`` apart from
        its lowest safe height up to the target's top.
        """
        if self.kind is RobotKind.GROUND:
            return (0.0,)
        lo = max(self.min_altitude, 1.0)
        hi = min(self.max_altitude, max(lo, target_height))
        n = 1 + math.floor((hi - lo) / spacing + 1e-9)
        return tuple(lo + i * spacing for i in range(n))


@dataclass(frozen=True, eq=False)
class MoveOutcome:
    """Result of a move: reached, or blocked with why and where the robot stopped.

    Attributes
    ----------
    status
        Reached or blocked.
    pose
        Where the robot is now (7-vector).
    reason
        Why it was blocked, ``None`` when reached.
    blocked_by
        Name of the obstacle (``building-2``, ``car-0 front-bumper``), when one blocked it.
    contact
        Closest point on that obstacle.
    travelled
        Metres moved.
    duration
        Seconds the move took at the robot's speed and turn rate.
    checks
        Collision probes evaluated.
    """

    status: MoveStatus
    pose: NDArray[np.float64]
    reason: str | None = None
    blocked_by: str | None = None
    contact: tuple[float, float, float] | None = None
    travelled: float = 0.0
    duration: float = 0.0
    checks: int = 0

    @property
    def reached(self) -> bool:
        """Whether the goal was reached."""
        return self.status is MoveStatus.REACHED


def _fmt(p: ArrayLike) -> str:
    a = np.asarray(p, dtype=np.float64)
    return "(" + ", ".join(f"{v:.2f}" for v in a[:3]) + ")"


class KinematicRobot:
    """A robot that teleports along collision-checked straight lines.

    Parameters
    ----------
    world
        The world it moves in.
    spec
        Its size, mounts and speeds.
    start
        Start pose (7-vector or x, y, z, yaw); defaults to the scenario's start. A ground
        robot is put on the ground, a multirotor at least at ``min_altitude``.
    """

    def __init__(self, world: World, spec: RobotSpec, *, start: ArrayLike | None = None) -> None:
        self.world = world
        self.spec = spec
        if spec.kind is RobotKind.GROUND:
            self._shape = world.create_shape(
                "cylinder", radius=spec.radius, height=spec.probe_top - spec.probe_bottom
            )
            self._probe_dz = (spec.probe_top + spec.probe_bottom) / 2.0
            self._half_h = (spec.probe_top - spec.probe_bottom) / 2.0
        else:
            self._shape = world.create_shape("sphere", radius=spec.radius)
            self._probe_dz = 0.0
            self._half_h = spec.radius
        raw = as_pose7(world.scenario.start if start is None else start, what="start pose")
        if spec.kind is RobotKind.MULTIROTOR and raw[2] < spec.min_altitude:
            raw[2] = spec.min_altitude + 0.9
        self._pose = self._conform(raw)
        self.checks = 0

    # ---------------------------------------------------------------------------- poses
    def _conform(self, pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """A ground robot stands on the ground, upright: z = 0, yaw only."""
        if self.spec.kind is RobotKind.GROUND:
            q = quat_from_yaw(yaw_of(pose[3:]))
            return np.array([pose[0], pose[1], 0.0, *q])
        return pose.copy()

    def pose(self) -> NDArray[np.float64]:
        """Base-frame pose, x, y, z, qx, qy, qz, qw."""
        return self._pose.copy()

    def _mount(self, offset: tuple[float, float, float]) -> NDArray[np.float64]:
        r = quat_to_matrix(self._pose[3:])
        out: NDArray[np.float64] = self._pose[:3] + r @ np.asarray(offset, dtype=np.float64)
        return out

    def camera_pose(self) -> NDArray[np.float64]:
        """Camera optical frame (x right, y down, z forward) in the world."""
        # base -> optical: z_opt = +x_base, x_opt = -y_base, y_opt = -z_base, then tilt down
        tilt = quat_from_euler(0.0, math.radians(self.spec.camera_pitch_deg), 0.0)
        base_to_opt = quat_from_euler(-math.pi / 2.0, 0.0, -math.pi / 2.0)
        q = quat_multiply(self._pose[3:], quat_multiply(tilt, base_to_opt))
        return np.array([*self._mount(self.spec.camera_offset), *q])

    def lidar_pose(self) -> NDArray[np.float64]:
        """LiDAR frame (x forward, z up), levelled to the base's heading."""
        q = self._pose[3:]
        return np.array([*self._mount(self.spec.lidar_offset), *q])

    # ---------------------------------------------------------------------------- collisions
    def _obstacles_near(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> list[int]:
        pad = self.spec.radius + self.spec.clearance + 0.05
        lo = np.minimum(a, b) - pad
        hi = np.maximum(a, b) + pad
        lo[2] = min(a[2], b[2]) + self._probe_dz - self._half_h - self.spec.clearance - 0.05
        hi[2] = max(a[2], b[2]) + self._probe_dz + self._half_h + self.spec.clearance + 0.05
        ground = self.spec.kind is RobotKind.GROUND
        out = []
        for body in self.world.overlapping(lo.tolist(), hi.tolist()):
            info = self.world.body(body)
            if info.kind is BodyKind.ROAD or (ground and info.kind is BodyKind.GROUND):
                continue
            out.append(body)
        return out

    def collision_at(
        self, position: ArrayLike, *, bodies: list[int] | None = None
    ) -> Contact | None:
        """The obstacle the robot would touch with its base frame at ``position``, if any."""
        p = np.asarray(position, dtype=np.float64).reshape(3)
        if bodies is None:
            bodies = self._obstacles_near(p, p)
        self.checks += 1
        centre = p + np.array([0.0, 0.0, self._probe_dz])
        return self.world.first_contact(self._shape, centre, bodies,
                                        clearance=self.spec.clearance)

    def teleport(self, pose: ArrayLike) -> None:
        """Put the robot at ``pose`` without moving there (no collision check).

        Raises
        ------
        InvalidPoseError
            If ``pose`` is not a finite pose.
        """
        raw = as_pose7(pose, what="pose")
        given = np.asarray(pose, dtype=np.float64).reshape(-1)
        if given.shape == (7,) and abs(float(np.linalg.norm(given[3:])) - 1.0) < 1e-12:
            raw = given.copy()  # a unit pose is kept exactly, not renormalised
        if self.spec.kind is RobotKind.GROUND and (abs(raw[2]) > 1e-9 or abs(raw[3]) > 1e-9
                                                   or abs(raw[4]) > 1e-9):
            raw = self._conform(raw)  # only a pose off the ground is conformed: an exact
        self._pose = raw              # pose given back stays bit for bit what it was

    # ---------------------------------------------------------------------------- moving
    def move_to(self, goal: ArrayLike) -> MoveOutcome:
        """Move in a straight line to ``goal`` (7-vector or x, y, z, yaw).

        A ground robot ignores the goal's z, roll and pitch. A move that would leave the world,
        fly outside the altitude limits or touch an obstacle is refused: the robot stops at the
        last collision-free sample, keeping its heading, and the outcome says why. Never raises
        for a blocked move.

        Raises
        ------
        InvalidPoseError
            If ``goal`` is not a finite pose.
        """
        target = self._conform(as_pose7(goal, what="goal pose"))
        start = self._pose.copy()
        half = self.world.scenario.extent / 2.0
        if abs(target[0]) > half or abs(target[1]) > half:
            return MoveOutcome(
                MoveStatus.BLOCKED, start,
                f"goal {_fmt(target)} is outside the world (|x|, |y| <= {half:g} m)",
            )
        if self.spec.kind is RobotKind.MULTIROTOR and not (
            self.spec.min_altitude <= target[2] <= self.spec.max_altitude
        ):
            return MoveOutcome(
                MoveStatus.BLOCKED, start,
                f"goal altitude {target[2]:.2f} m is outside [{self.spec.min_altitude:g}, "
                f"{self.spec.max_altitude:g}] m",
            )
        a, b = start[:3], target[:3]
        length = float(np.linalg.norm(b - a))
        step = min(self.spec.step, self.spec.radius / 2.0)
        n = max(1, math.ceil(length / step))
        bodies = self._obstacles_near(a, b)
        checks = 0
        last_free = a
        if bodies:
            for i in range(1, n + 1):
                p = a + (b - a) * (i / n)
                checks += 1
                hit = self.collision_at(p, bodies=bodies)
                if hit is not None:
                    stop = np.array([*last_free, *start[3:]])
                    self._pose = stop
                    moved = float(np.linalg.norm(last_free - a))
                    return MoveOutcome(
                        MoveStatus.BLOCKED, stop.copy(),
                        f"blocked by {hit.name} at {_fmt(hit.point)} after {moved:.2f} m "
                        f"of {length:.2f} m",
                        hit.name, hit.point, moved, moved / self.spec.speed, checks,
                    )
                last_free = p
        dyaw = abs(math.remainder(yaw_of(target[3:]) - yaw_of(start[3:]), 2.0 * math.pi))
        self._pose = target
        return MoveOutcome(
            MoveStatus.REACHED, target.copy(), None, None, None, length,
            length / self.spec.speed + dyaw / self.spec.yaw_rate, checks,
        )
