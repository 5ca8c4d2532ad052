"""The state of a Spot that the simulator plays: body, lease, E-Stop, motor power, commands.

Everything here runs under one lock (pybullet is not thread-safe); the gRPC services in
``_server`` turn requests into calls on :class:`SimSpot` and its answers into responses.
The simulated body is the pybullet kinematic robot: a trajectory command checks the whole
straight-line move for collisions at once and then plays it back in wall time (scaled by
``time_scale``), so robot state and feedback show the body walking, stopping where the
simulator blocked it.
"""

from __future__ import annotations

import math
import secrets
import threading
import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from bosdyn.api import estop_pb2, lease_pb2
from bosdyn.client.lease import Lease
from bosdyn.client.math_helpers import Quat, SE3Pose
from numpy.typing import NDArray

from sim import (
    CameraImage,
    CameraModel,
    KinematicRobot,
    LidarModel,
    MoveOutcome,
    RobotSpec,
    World,
    quat_to_matrix,
    scenario,
)

__all__ = ["BODY_HEIGHT_SITTING", "BODY_HEIGHT_STANDING", "Motion", "SimSpot", "Stance"]

BODY_HEIGHT_STANDING = 0.52
"""Height of Spot's ``body`` frame above the ground when standing, metres."""
BODY_HEIGHT_SITTING = 0.22
"""... and when sitting."""

LEASE_RESOURCE = "body"
LEASE_STALE_S = 5.0
"""A lease nobody retained or used for this long may be acquired by another client."""
TOKEN_LIFETIME_S = 12 * 3600.0
TIME_SYNC_SAMPLES = 3
"""Round trips before the time-sync service reports ``STATUS_OK``."""
POWER_S = 0.3
STANCE_S = 0.3


class Stance(Enum):
    """How the simulated body stands."""

    SITTING = "sitting"
    STANDING = "standing"


def se3_of(pose7: NDArray[np.float64]) -> SE3Pose:
    """An SDK ``SE3Pose`` from x, y, z, qx, qy, qz, qw."""
    x, y, z, qx, qy, qz, qw = (float(v) for v in pose7)
    return SE3Pose(x, y, z, Quat(w=qw, x=qx, y=qy, z=qz))


def pose7_of(p: SE3Pose) -> NDArray[np.float64]:
    """x, y, z, qx, qy, qz, qw of an SDK ``SE3Pose``."""
    return np.array([p.x, p.y, p.z, p.rot.x, p.rot.y, p.rot.z, p.rot.w])


def _yaw_pose(x: float, y: float, yaw: float) -> NDArray[np.float64]:
    return np.array([x, y, 0.0, 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)])


def _yaw(pose7: NDArray[np.float64]) -> float:
    x, y, z, w = (float(v) for v in pose7[3:])
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@dataclass
class Motion:
    """A trajectory being played back: from ``start`` to ``outcome.pose`` over ``duration``."""

    command_id: int
    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    outcome: MoveOutcome
    t0: float
    duration: float
    end_time: float
    stopped_at: float | None = None
    overridden: bool = False
    timed_out: bool = False

    def fraction(self, now: float) -> float:
        t = now if self.stopped_at is None else min(now, self.stopped_at)
        return 1.0 if self.duration <= 0 else min(1.0, max(0.0, (t - self.t0) / self.duration))

    def pose_at(self, now: float) -> NDArray[np.float64]:
        f = self.fraction(now)
        end = self.outcome.pose
        xy = self.start[:2] + (end[:2] - self.start[:2]) * f
        y0, y1 = _yaw(self.start), _yaw(end)
        yaw = y0 + math.remainder(y1 - y0, 2.0 * math.pi) * f
        return _yaw_pose(float(xy[0]), float(xy[1]), yaw)

    def settled(self, now: float) -> bool:
        return self.stopped_at is not None or now >= self.t0 + self.duration


@dataclass
class Command:
    """A robot command and what became of it."""

    command_id: int
    kind: str  # "trajectory", "stand", "sit", "stop"
    t0: float
    overridden: bool = False
    motion: Motion | None = None


@dataclass
class EstopEndpoint:
    """A registered E-Stop endpoint."""

    proto: estop_pb2.EstopEndpoint
    challenge: int | None = None
    level: int = estop_pb2.ESTOP_LEVEL_CUT
    last_valid: float = 0.0

    def effective_level(self, now: float) -> int:
        timeout = self.proto.timeout.seconds + self.proto.timeout.nanos * 1e-9
        if self.challenge is None or (timeout > 0 and now - self.last_valid > timeout):
            return int(estop_pb2.ESTOP_LEVEL_CUT)
        return self.level


@dataclass
class LeaseState:
    """The body lease as the lease service sees it."""

    epoch: str
    sequence: int = 0
    owner: lease_pb2.LeaseOwner | None = None
    latest: Lease | None = None
    last_activity: float = 0.0
    returned: bool = False

    def root(self) -> lease_pb2.Lease:
        return lease_pb2.Lease(resource=LEASE_RESOURCE, epoch=self.epoch,
                               sequence=[self.sequence])


@dataclass
class SimSpot:
    """A simulated Spot in a pybullet world.

    Parameters
    ----------
    scenario_name, seed
        The world to build (see :func:`sim.scenario`).
    username, password
        The one account the auth service accepts.
    time_scale
        How many times faster than real time the body walks (1 = Spot's own pace).
    camera
        The body camera (default: the simulator's D455-like camera at 640x480).
    lidar
        The simulated LiDAR payload of the point-cloud service (default: 16 beams, 2°
        azimuth steps, 40 m, the mission runner's direct-simulator LiDAR).
    """

    scenario_name: str
    seed: int | None = None
    username: str = "user"
    password: str = "password"
    time_scale: float = 1.0
    camera: CameraModel | None = None
    lidar: LidarModel | None = None
    lock: threading.RLock = field(default_factory=threading.RLock)

    def __post_init__(self) -> None:
        if not self.time_scale > 0:
            raise ValueError(f"time_scale must be positive, got {self.time_scale}")
        self.world = World(scenario(self.scenario_name, seed=self.seed))
        self.spec = RobotSpec.spot()
        self.camera = self.camera if self.camera is not None else CameraModel.d455()
        if self.lidar is None:
            self.lidar = LidarModel(horizontal_resolution_deg=2.0, max_range=40.0)
        self.robot = KinematicRobot(self.world, self.spec)
        base = se3_of(self.robot.pose())
        cam = se3_of(self.robot.camera_pose())
        #: the camera's optical frame in the ground footprint frame under the body
        self.footprint_tform_camera = base.inverse() * cam
        self.serial = "sim-" + secrets.token_hex(4)
        self.tokens: dict[str, float] = {}
        self.lease = LeaseState(epoch=secrets.token_hex(8))
        self.estop_config_id = secrets.token_hex(4)
        self.estop_config = estop_pb2.EstopConfig(unique_id=self.estop_config_id)
        self.estop_endpoints: dict[str, EstopEndpoint] = {}
        self.motors_on = False
        self.motors_on_at = 0.0
        self.power_commands: dict[int, tuple[float, int]] = {}
        self.stance = Stance.SITTING
        self.stance_t = 0.0
        self.commands: dict[int, Command] = {}
        self.current: Command | None = None
        self.clocks: dict[str, list[tuple[float, float]]] = {}
        self._ids = 0
        self._pose = self.robot.pose()

    # ------------------------------------------------------------------------ helpers
    def next_id(self) -> int:
        self._ids += 1
        return self._ids

    def close(self) -> None:
        with self.lock:
            self.world.close()

    # ------------------------------------------------------------------------ auth
    def login(self, username: str, password: str) -> str | None:
        """A new token for the right credentials, else ``None``."""
        if not (secrets.compare_digest(username.encode(), self.username.encode())
                and secrets.compare_digest(password.encode(), self.password.encode())):
            return None
        return self._issue()

    def refresh(self, token: str) -> str | None:
        return self._issue() if self.token_valid(token) else None

    def _issue(self) -> str:
        token = secrets.token_urlsafe(24)
        self.tokens[token] = time.time() + TOKEN_LIFETIME_S
        return token

    def token_valid(self, token: str) -> bool:
        expiry = self.tokens.get(token)
        return expiry is not None and expiry > time.time()

    # ------------------------------------------------------------------------ time sync
    def new_clock(self) -> str:
        cid = "sim-spot-clock-" + secrets.token_hex(6)
        self.clocks[cid] = []
        return cid

    def clock_synced(self, clock_identifier: str) -> bool:
        return len(self.clocks.get(clock_identifier, ())) >= TIME_SYNC_SAMPLES

    # ------------------------------------------------------------------------ E-Stop
    def stop_level(self, now: float) -> int:
        """The system's E-Stop level: the most severe of the endpoints' (none: released)."""
        if not self.estop_endpoints:
            return int(estop_pb2.ESTOP_LEVEL_NONE)
        return min(e.effective_level(now) for e in self.estop_endpoints.values())

    def estopped(self, now: float) -> bool:
        return self.stop_level(now) != int(estop_pb2.ESTOP_LEVEL_NONE)

    # ------------------------------------------------------------------------ lease
    def lease_stale(self, now: float) -> bool:
        return (self.lease.owner is None or self.lease.returned
                or now - self.lease.last_activity > LEASE_STALE_S)

    def grant_lease(self, owner: lease_pb2.LeaseOwner, now: float) -> lease_pb2.Lease:
        self.lease.sequence += 1
        self.lease.owner = owner
        self.lease.latest = Lease(self.lease.root())
        self.lease.last_activity = now
        self.lease.returned = False
        return self.lease.root()

    def use_lease(self, attempted: lease_pb2.Lease, now: float, *, retain: bool = False
                  ) -> lease_pb2.LeaseUseResult:
        """Check a lease sent with a command; a newer valid one becomes the latest known.

        ``retain``: a keep-alive's RetainLease, which may carry an older sub-lease of the
        current lease (the SDK advances the wallet's lease for every command, so a retain
        read before a command can arrive after it)."""
        result = lease_pb2.LeaseUseResult(attempted_lease=attempted)
        if self.lease.owner is not None:
            result.owner.CopyFrom(self.lease.owner)
        if self.lease.latest is not None:
            result.latest_known_lease.CopyFrom(self.lease.latest.lease_proto)
        if not Lease.is_valid_proto(attempted):
            result.status = lease_pb2.LeaseUseResult.STATUS_INVALID_LEASE
            return result
        if attempted.resource != LEASE_RESOURCE:
            result.status = lease_pb2.LeaseUseResult.STATUS_UNMANAGED
            return result
        if attempted.epoch != self.lease.epoch:
            result.status = lease_pb2.LeaseUseResult.STATUS_WRONG_EPOCH
            return result
        if self.lease.latest is None:
            result.status = lease_pb2.LeaseUseResult.STATUS_REVOKED
            return result
        cmp = Lease(attempted).compare(self.lease.latest)
        status = Lease.compare_result_to_lease_use_result_status(cmp, False)
        if (retain and status == lease_pb2.LeaseUseResult.STATUS_OLDER
                and attempted.sequence[0] == self.lease.sequence):
            status = lease_pb2.LeaseUseResult.STATUS_OK
        if status == lease_pb2.LeaseUseResult.STATUS_OK:
            if attempted.sequence[0] != self.lease.sequence:
                status = lease_pb2.LeaseUseResult.STATUS_OLDER
            elif self.lease.returned:
                # a stale lease stays its owner's until another client acquires it (as on
                # a robot): a busy client that missed a keep-alive beat is not cut off
                status = lease_pb2.LeaseUseResult.STATUS_REVOKED
        if status == lease_pb2.LeaseUseResult.STATUS_OK:
            if cmp in (Lease.CompareResult.NEWER, Lease.CompareResult.SUB_LEASE):
                self.lease.latest = Lease(attempted)
            self.lease.last_activity = now
        result.status = status
        return result

    # ------------------------------------------------------------------------ body
    def tick(self, now: float) -> None:
        """Apply E-Stop: motors cut, the body drops where it is, running commands end."""
        if self.motors_on and self.estopped(now):
            self.motors_on = False
            self.halt(now, overridden=True)
            self.stance = Stance.SITTING
            self.stance_t = now
        m = self.current.motion if self.current is not None else None
        if m is not None and m.stopped_at is None and now > m.end_time and not m.settled(now):
            m.timed_out = True
            self.halt(now, overridden=False)

    def body_pose(self, now: float) -> NDArray[np.float64]:
        """Ground footprint of the body (x, y, 0, yaw) in odom (= the simulator's world)."""
        m = self.current.motion if self.current is not None else None
        if m is not None:
            return m.pose_at(now)
        return self._pose.copy()

    def body_height(self, now: float) -> float:
        return BODY_HEIGHT_STANDING if self.stance is Stance.STANDING else BODY_HEIGHT_SITTING

    def odom_tform_body(self, now: float) -> SE3Pose:
        p = self.body_pose(now)
        p[2] = self.body_height(now)
        return se3_of(p)

    def halt(self, now: float, *, overridden: bool) -> None:
        """Stop the current motion where the body is now."""
        cmd = self.current
        if cmd is None:
            return
        if overridden:
            cmd.overridden = True
        m = cmd.motion
        if m is not None and m.stopped_at is None:
            here = m.pose_at(now)
            m.stopped_at = now
            m.overridden = overridden
            self._place(here)
        self.current = None if overridden else cmd

    def _place(self, pose: NDArray[np.float64]) -> None:
        self.robot = KinematicRobot(self.world, self.spec, start=pose)
        self._pose = self.robot.pose()

    def start_command(self, kind: str, now: float) -> Command:
        if self.current is not None:
            self.halt(now, overridden=True)
        cmd = Command(self.next_id(), kind, now)
        self.commands[cmd.command_id] = cmd
        self.current = cmd
        if kind == "stand" and self.stance is not Stance.STANDING:
            self.stance, self.stance_t = Stance.STANDING, now
        elif kind == "sit" and self.stance is not Stance.SITTING:
            self.stance, self.stance_t = Stance.SITTING, now
        return cmd

    def start_trajectory(self, x: float, y: float, yaw: float, now: float,
                         end_time: float) -> Command:
        cmd = self.start_command("trajectory", now)
        if self.stance is not Stance.STANDING:
            self.stance, self.stance_t = Stance.STANDING, now
        start = self._pose.copy()
        goal = _yaw_pose(x, y, yaw)
        outcome = self.robot.move_to(goal)
        self._pose = self.robot.pose()
        duration = outcome.duration / self.time_scale
        if not outcome.reached:
            # the body walks to where it was stopped and then turns no further
            end = outcome.pose
            duration = float(np.linalg.norm(end[:2] - start[:2])) / self.spec.speed
            duration /= self.time_scale
        cmd.motion = Motion(cmd.command_id, start, goal, outcome, now, duration, end_time)
        return cmd

    def render(self, now: float) -> CameraImage:
        """Render the body camera at the body's current pose and stance."""
        assert self.camera is not None
        return self.camera.render(self.world, pose7_of(self.world_tform_camera(now)))

    def lidar_pose(self, now: float) -> NDArray[np.float64]:
        """The LiDAR frame (x forward, z up) in odom: its mount on the body's footprint."""
        body = self.body_pose(now)
        body[2] = float(self._pose[2])
        mount = body[:3] + quat_to_matrix(body[3:]) @ np.asarray(self.spec.lidar_offset)
        return np.array([*mount, *body[3:]])

    def world_tform_camera(self, now: float) -> SE3Pose:
        """The camera's optical frame in odom; it sinks with the body when Spot sits."""
        body = self.body_pose(now)
        body[2] = self.body_height(now) - BODY_HEIGHT_STANDING
        return se3_of(body) * self.footprint_tform_camera
