"""The :class:`planner.ports.Robot` port implemented on the pybullet simulator."""

from __future__ import annotations

from dataclasses import dataclass
from types import TracebackType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.ports import Frame, Intrinsics, MoveResult
from sim import (
    CameraModel,
    KinematicRobot,
    LidarModel,
    MoveOutcome,
    RobotKind,
    RobotSpec,
    Scenario,
    World,
    scenario,
)

__all__ = ["SimFrame", "SimRobot"]


@dataclass(frozen=True, eq=False)
class SimFrame(Frame):
    """A frame from the simulator, carrying the renderer's ground-truth segmentation.

    Attributes
    ----------
    object_ids, link_ids
        HxW int32 pybullet body and link of each pixel (-1: background; link -1: base).
    """

    object_ids: NDArray[np.int32]
    link_ids: NDArray[np.int32]


class SimRobot:
    """A kinematic robot in a :class:`sim.World`, seen through the ``Robot`` port.

    The mission clock is simulated: a move takes its length over the robot's speed plus its
    turn over the turn rate; a capture takes ``capture_s`` and a scan ``scan_s``.

    Parameters
    ----------
    world
        The world (not closed by :meth:`close` unless ``owns_world``).
    spec
        Robot spec; defaults to a Spot-sized ground robot.
    camera, lidar
        Sensor models; default a D455-like camera at 640x480 and a VLP-16.
    start
        Start pose; defaults to the scenario's.
    """

    def __init__(
        self,
        world: World,
        *,
        spec: RobotSpec | None = None,
        camera: CameraModel | None = None,
        lidar: LidarModel | None = None,
        start: ArrayLike | None = None,
        capture_s: float = 1.0 / 30.0,
        scan_s: float = 0.1,
        owns_world: bool = False,
    ) -> None:
        self.world = world
        self.spec = spec if spec is not None else RobotSpec.spot()
        self.camera = camera if camera is not None else CameraModel.d455()
        self.lidar = lidar if lidar is not None else LidarModel()
        self.robot = KinematicRobot(world, self.spec, start=start)
        self.intrinsics = Intrinsics(self.camera.fx, self.camera.fy, self.camera.cx,
                                     self.camera.cy, self.camera.width, self.camera.height)
        self._capture_s = capture_s
        self._scan_s = scan_s
        self._owns_world = owns_world
        self._time = 0.0
        self.last_move: MoveOutcome | None = None

    @classmethod
    def launch(
        cls,
        scene: Scenario | str,
        *,
        kind: RobotKind | str = RobotKind.GROUND,
        seed: int | None = None,
        camera: CameraModel | None = None,
        lidar: LidarModel | None = None,
    ) -> SimRobot:
        """Build a world for a scenario (or scenario name) and put a robot in it.

        The robot owns the world: :meth:`close` disconnects it.
        """
        sc = scenario(scene, seed=seed) if isinstance(scene, str) else scene
        spec = RobotSpec.spot() if RobotKind(kind) is RobotKind.GROUND else RobotSpec.multirotor()
        world = World(sc)
        try:
            return cls(world, spec=spec, camera=camera, lidar=lidar, owns_world=True)
        except BaseException:
            world.close()
            raise

    # ------------------------------------------------------------------------ Robot port
    def pose(self) -> NDArray[np.float64]:
        """Base pose, 7-vector."""
        return self.robot.pose()

    def capture(self) -> SimFrame:
        """Render a frame from the robot's camera."""
        img = self.camera.render(self.world, self.robot.camera_pose())
        self._time += self._capture_s
        return SimFrame(img.rgb, img.depth, self.intrinsics, img.pose, self._time,
                        img.object_ids, img.link_ids)

    def scan(self) -> NDArray[np.float64]:
        """One LiDAR sweep, Nx3 world points."""
        s = self.lidar.scan(self.world, self.robot.lidar_pose())
        self._time += self._scan_s
        return s.points

    def move_to(self, pose: ArrayLike) -> MoveResult:
        """Move in a straight line (see :meth:`sim.KinematicRobot.move_to`)."""
        out = self.robot.move_to(pose)
        self.last_move = out
        self._time += out.duration
        return MoveResult(out.reached, out.reason, out.pose)

    def clock(self) -> float:
        """Simulated mission seconds."""
        return self._time

    def restore(self, pose: ArrayLike, *, clock: float) -> None:
        """Put the robot at ``pose`` (no collision check) and set the mission clock.

        For resuming an interrupted mission where its last committed step left the robot.
        """
        self.robot.teleport(pose)
        self._time = float(clock)

    # ------------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Close the world if this robot owns it."""
        if self._owns_world:
            self.world.close()

    def __enter__(self) -> SimRobot:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
