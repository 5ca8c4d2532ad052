"""Ports: how the mission loop talks to a robot and to perception.

The same loop runs in the simulator and on a Spot; each side implements these protocols in
``adapters``. The records are frozen and hold read-only arrays.

Conventions
-----------
* Poses are 7-vectors ``x, y, z, qx, qy, qz, qw`` in the world frame, metres, checked by the
  store's one validator :func:`lsg_db.as_pose` (re-exported here; a bad pose raises
  :class:`lsg_db.ValidationError`).
* A camera pose is its optical frame: x right, y down, z forward (OpenCV, ROS ``*_optical``).
* Intrinsics follow OpenCV: pixel centres at integer coordinates.
* Depth is metric along the optical axis (z), float32; 0 means no return.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lsg_db import as_pose

__all__ = [
    "Box",
    "Frame",
    "Instance",
    "Intrinsics",
    "Localiser",
    "MeshResult",
    "Mesher",
    "MoveResult",
    "Robot",
    "Segmenter",
    "View",
    "as_pose",
]


def _frozen(a: NDArray[np.generic]) -> NDArray[np.generic]:
    if a.flags.writeable:
        a = a.copy()
        a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (OpenCV convention), pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1 or not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"invalid intrinsics {self}")

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> Intrinsics:
        """Square pixels, centred principal point, given horizontal field of view."""
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)

    @property
    def k(self) -> NDArray[np.float64]:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view, degrees."""
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))


@dataclass(frozen=True, eq=False)
class Frame:
    """One RGB-D capture.

    Attributes
    ----------
    rgb
        HxWx3 uint8.
    depth
        HxW float32 metres along the optical axis; 0 = no return.
    intrinsics
        Camera intrinsics (``width``/``height`` match the images).
    camera_pose
        Optical frame in the world, 7-vector.
    time
        Mission seconds when it was taken.
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    intrinsics: Intrinsics
    camera_pose: NDArray[np.float64]
    time: float

    def __post_init__(self) -> None:
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.rgb.shape != (h, w, 3) or self.rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be {h}x{w}x3 uint8, got {self.rgb.shape} {self.rgb.dtype}")
        if self.depth.shape != (h, w) or self.depth.dtype != np.float32:
            raise ValueError(
                f"depth must be {h}x{w} float32, got {self.depth.shape} {self.depth.dtype}"
            )
        object.__setattr__(self, "rgb", _frozen(self.rgb))
        object.__setattr__(self, "depth", _frozen(self.depth))
        object.__setattr__(self, "camera_pose", as_pose(self.camera_pose, what="camera_pose"))


@dataclass(frozen=True, eq=False)
class Instance:
    """One segmented instance.

    Attributes
    ----------
    cls
        Class, from the ``classes`` the segmenter was asked for (``car``, ``front-bumper``).
    confidence
        Detection confidence in [0, 1].
    mask
        HxW bool.
    part
        Name of the specific part (``front-left-wheel``) when the segmenter knows it.
    """

    cls: str
    confidence: float
    mask: NDArray[np.bool_]
    part: str | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.confidence <= 1.0:
            raise ValueError(f"confidence must be in [0, 1], got {self.confidence}")
        if self.mask.ndim != 2 or self.mask.dtype != np.bool_:
            raise ValueError(f"mask must be a 2-D bool array, got {self.mask.shape} "
                             f"{self.mask.dtype}")
        object.__setattr__(self, "mask", _frozen(self.mask))

    @property
    def area(self) -> int:
        """Mask area in pixels."""
        return int(np.count_nonzero(self.mask))


@dataclass(frozen=True, eq=False)
class MoveResult:
    """Outcome of :meth:`Robot.move_to`.

    Attributes
    ----------
    reached
        Whether the goal was reached.
    reason
        Why not (``None`` when reached).
    pose
        Where the robot is now, 7-vector.
    """

    reached: bool
    reason: str | None
    pose: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "pose", as_pose(self.pose, what="pose"))


@runtime_checkable
class Robot(Protocol):
    """A robot the mission loop can drive."""

    def pose(self) -> NDArray[np.float64]:
        """Base pose, 7-vector, world frame."""
        ...

    def capture(self) -> Frame:
        """Take an RGB-D frame."""
        ...

    def scan(self) -> NDArray[np.float64]:
        """Range points (Nx3, world frame) of one LiDAR sweep."""
        ...

    def move_to(self, pose: ArrayLike) -> MoveResult:
        """Move to a pose in a straight line; a blocked move is reported, not raised."""
        ...

    def clock(self) -> float:
        """Mission seconds."""
        ...


@runtime_checkable
class Segmenter(Protocol):
    """Instance segmentation of a frame into the classes asked for."""

    def segment(self, frame: Frame, classes: Collection[str]) -> list[Instance]:
        """Instances of ``classes`` in ``frame``."""
        ...


View = tuple[NDArray[np.bool_], Frame]
"""A target's mask in a frame: an HxW bool array and the frame it was segmented from."""


@dataclass(frozen=True, eq=False)
class Box:
    """An upright box around a target, from its masked depth.

    Attributes
    ----------
    centre
        Box centre, world frame, metres.
    extent
        Sizes along the box's axes (x', y', z), metres.
    yaw
        Rotation of the box about z, radians.
    points, inliers
        Points back-projected; points kept after outlier removal.
    spread
        RMS distance of the kept points from their mean, metres (a mask straddling the target
        and what lies behind it spreads wide).
    """

    centre: NDArray[np.float64]
    extent: NDArray[np.float64]
    yaw: float
    points: int
    inliers: int
    spread: float

    def __post_init__(self) -> None:
        for name in ("centre", "extent"):
            a = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be 3 finite numbers, got {a.tolist()}")
            object.__setattr__(self, name, _frozen(a))
        if np.any(self.extent < 0) or not math.isfinite(self.yaw):
            raise ValueError(f"invalid box: extent {self.extent.tolist()}, yaw {self.yaw}")


@runtime_checkable
class Localiser(Protocol):
    """Where a target is, from its masks in one or more frames."""

    def localise(self, views: Sequence[View], *, cls: str | None = None) -> Box | None:
        """The target's box from ``views`` (``None`` when too few depth points)."""
        ...


@dataclass(frozen=True)
class MeshResult:
    """A target's mesh, or why it has none.

    Attributes
    ----------
    path
        The mesh file relative to the mission directory (``meshes/<target>.ply``), or
        ``None`` when no mesh was written.
    vertices
        Vertex count of the mesh fused (0 when none).
    reason
        Why no mesh was written (``None`` when one was).
    """

    path: str | None
    vertices: int
    reason: str | None = None


@runtime_checkable
class Mesher(Protocol):
    """Fuses a target's RGB-D views into a mesh file of the mission and names it in the
    target's node."""

    def mesh(self, target: str, views: Sequence[View]) -> MeshResult:
        """Mesh ``target`` from its view poses' frames."""
        ...
