"""A Spot as the FLIE mission's ground robot: footprint poses, a mission clock that
continues across a resume, and a resume that walks back instead of teleporting."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.ports import Frame, MoveResult, as_pose

from ._errors import SpotCommandError
from ._robot import SpotRobot

__all__ = ["BODY_HEIGHT", "MissionSpot", "parse_nickname"]

BODY_HEIGHT = 0.52
"""Spot's ``body`` frame above the ground when standing (the mission's poses are footprints)."""

_NICK = re.compile(r"^lsg-sim-spot \((?P<name>[^,()]+)(?:, seed (?P<seed>-?\d+))?\)$")


def parse_nickname(nickname: str) -> tuple[str, int | None] | None:
    """A simulated Spot's scenario and seed from its ``RobotId`` nickname (``None``: not one)."""
    m = _NICK.match(nickname)
    if m is None:
        return None
    return m.group("name"), (int(m.group("seed")) if m.group("seed") is not None else None)


class MissionSpot:
    """The ``Robot`` port of :class:`SpotRobot` in the mission's conventions.

    * Poses are the body's ground footprint in odom (Spot reports the body, ``BODY_HEIGHT``
      above it), as the simulator's ground robot reports its base.
    * :meth:`clock` is mission seconds: the seconds since the adapter opened plus an offset,
      so that a resumed mission's clock continues from its store's last time.
    * :meth:`restore` (the resume of :class:`planner.mission.MissionLoop`) cannot teleport
      a real or restarted Spot (odom starts where the robot stands): it walks back to the
      committed pose, straight if it can, else along a volumetric path planned over the
      mission's own range scans (``scans``).

    Parameters
    ----------
    robot
        The open Spot (closed by :meth:`close`).
    scans
        The mission's :class:`planner.mission.ScanLog`, to plan a walk back around obstacles.
    voxel, risk
        The volumetric planner's settings for that walk.
    """

    def __init__(self, robot: SpotRobot, *, scans: Any = None, voxel: float = 0.8,
                 risk: int = 2, body_height: float = BODY_HEIGHT) -> None:
        self.spot = robot
        self.scans = scans
        self.voxel, self.risk = voxel, risk
        self.body_height = body_height
        self.clock_offset = 0.0
        self.walked_back: list[list[float]] = []

    def _foot(self, pose: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.array(pose, dtype=np.float64)
        out[2] -= self.body_height
        return out

    def pose(self) -> NDArray[np.float64]:
        return self._foot(self.spot.pose())

    def capture(self) -> Frame:
        frame = self.spot.capture()
        return dataclasses.replace(frame, time=frame.time + self.clock_offset)

    def scan(self) -> NDArray[np.float64]:
        return self.spot.scan()

    def move_to(self, pose: ArrayLike) -> MoveResult:
        out = self.spot.move_to(pose)
        return MoveResult(out.reached, out.reason, self._foot(out.pose))

    def clock(self) -> float:
        return self.spot.clock() + self.clock_offset

    def restore(self, pose: ArrayLike, *, clock: float) -> None:
        """Walk back to ``pose`` and continue the mission clock from ``clock``.

        Raises
        ------
        SpotCommandError
            If Spot cannot get there (blocked and no path over the mission's scans).
        """
        goal = as_pose(pose, what="resume pose")
        self.clock_offset = float(clock) - self.spot.clock()
        here = self.pose()
        if float(np.linalg.norm(here[:2] - goal[:2])) < 0.05 and _yaw_gap(here, goal) < 0.02:
            return
        out = self.move_to(goal)
        if out.reached:
            self.walked_back = [[float(here[0]), float(here[1])], [float(goal[0]),
                                                                   float(goal[1])]]
            return
        leg = self._plan(out.pose, goal)
        pts = [*leg[1:], goal[:3]]
        for k, p in enumerate(pts):
            last = k == len(pts) - 1
            yaw = _yaw(goal) if last else math.atan2(float(p[1] - self.pose()[1]),
                                                     float(p[0] - self.pose()[0]))
            out = self.move_to([float(p[0]), float(p[1]), 0.0, 0.0, 0.0,
                                math.sin(yaw / 2.0), math.cos(yaw / 2.0)])
            if not out.reached:
                raise SpotCommandError(
                    f"Spot at {self.spot.where} cannot walk back to the mission's last pose "
                    f"({goal[0]:.2f}, {goal[1]:.2f}): {out.reason}; drive it there and resume "
                    "again")
        self.walked_back = [[float(p[0]), float(p[1])] for p in [here, *pts]]

    def _plan(self, start: NDArray[np.float64], goal: NDArray[np.float64]) -> list[Any]:
        from planner import PlanningError
        from planner.mission import plan_leg

        scans = self._scan_files()
        if not scans:
            raise SpotCommandError(f"Spot at {self.spot.where} is blocked walking back to "
                                   f"({goal[0]:.2f}, {goal[1]:.2f}) and the mission has no "
                                   "scans to plan around the obstacle")
        try:
            leg = plan_leg(scans, start, [goal], flying=False, voxel=self.voxel,
                           risk=self.risk)
        except PlanningError as exc:
            raise SpotCommandError(f"Spot at {self.spot.where} cannot plan a walk back to "
                                   f"({goal[0]:.2f}, {goal[1]:.2f}): {exc}") from exc
        return list(leg.points)

    def _scan_files(self) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
        if self.scans is None:
            return []
        root = Path(self.scans.root)
        ids = sorted(int(p.stem) for p in root.glob("[0-9]*.npz")) if root.is_dir() else []
        return [self.scans.read(i) for i in ids]

    def close(self) -> None:
        self.spot.close()


def _yaw(pose: NDArray[np.float64]) -> float:
    _, _, _, qx, qy, qz, qw = (float(v) for v in pose)
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _yaw_gap(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return abs(math.remainder(_yaw(a) - _yaw(b), 2.0 * math.pi))
