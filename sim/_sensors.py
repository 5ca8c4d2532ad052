"""Sensors: an RGB-D camera with part segmentation and a spinning multi-beam LiDAR."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._errors import ConfigError
from ._geometry import as_pose7, quat_to_matrix
from ._world import RayHits, World

__all__ = ["SKY_COLOUR", "CameraImage", "CameraModel", "LidarModel", "LidarScan"]

SKY_COLOUR = (186, 212, 235)
"""RGB painted where no geometry was rendered."""

# optical frame (x right, y down, z forward) -> OpenGL camera frame (x right, y up, z back)
_OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True, eq=False)
class CameraImage:
    """One rendered frame.

    Attributes
    ----------
    rgb
        HxWx3 uint8.
    depth
        HxW float32 metric depth along the optical axis; 0 where nothing was hit within range.
    object_ids, link_ids
        HxW int32 decoded segmentation (-1: background; link -1: base).
    pose
        Camera optical frame (x right, y down, z forward) in the world, x,y,z,qx,qy,qz,qw.
    model
        The camera that took it.
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    object_ids: NDArray[np.int32]
    link_ids: NDArray[np.int32]
    pose: NDArray[np.float64]
    model: CameraModel


@dataclass(frozen=True)
class CameraModel:
    """A pinhole RGB-D camera (OpenCV intrinsics: pixel centres at integer coordinates).

    Use :meth:`d455` for an Intel RealSense D455-like camera or :meth:`from_hfov`.

    Attributes
    ----------
    width, height
        Image size, pixels.
    fx, fy, cx, cy
        Intrinsics, pixels.
    near, far
        Clipping planes, metres; depth at or beyond ``max_range`` reads 0 (no return).
    max_range
        Largest depth reported (defaults to ``far``).
    shadow
        Whether TinyRenderer casts shadows (slower).
    """

    width: int = 640
    height: int = 480
    fx: float = 337.2
    fy: float = 337.2
    cx: float = 319.5
    cy: float = 239.5
    near: float = 0.1
    far: float = 60.0
    max_range: float | None = None
    shadow: bool = False

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ConfigError(f"camera size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ConfigError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if not 0 < self.near < self.far:
            raise ConfigError(f"need 0 < near < far, got near={self.near}, far={self.far}")

    @classmethod
    def from_hfov(cls, width: int = 640, height: int = 480, hfov_deg: float = 87.0, *,
                  near: float = 0.1, far: float = 60.0, max_range: float | None = None,
                  shadow: bool = False) -> CameraModel:
        """A camera with square pixels, a centred principal point and the given horizontal FOV."""
        if not 1.0 <= hfov_deg < 179.0:
            raise ConfigError(
                f"horizontal field of view must be in [1, 179) degrees, got {hfov_deg}"
            )
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0, near, far,
                   max_range, shadow)

    @classmethod
    def d455(cls, width: int = 640, height: int = 480, *, near: float = 0.1, far: float = 60.0,
             max_range: float | None = None, shadow: bool = False) -> CameraModel:
        """An Intel RealSense D455-like camera: 87° horizontal field of view."""
        return cls.from_hfov(width, height, 87.0, near=near, far=far, max_range=max_range,
                             shadow=shadow)

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view, degrees."""
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view, degrees."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    @property
    def k(self) -> NDArray[np.float64]:
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def projection_matrix(self) -> list[float]:
        """OpenGL projection matrix matching the intrinsics, column-major (16 floats)."""
        w, h, n, f = self.width, self.height, self.near, self.far
        p = np.array([
            [2.0 * self.fx / w, 0.0, 1.0 - 2.0 * (self.cx + 0.5) / w, 0.0],
            [0.0, 2.0 * self.fy / h, 2.0 * (self.cy + 0.5) / h - 1.0, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0],
        ])
        return [float(v) for v in p.flatten(order="F")]

    @staticmethod
    def view_matrix(pose: ArrayLike) -> list[float]:
        """OpenGL view matrix (column-major) of an optical-frame camera pose."""
        p = as_pose7(pose, what="camera pose")
        r_wg = quat_to_matrix(p[3:]) @ _OPTICAL_TO_GL
        v = np.eye(4)
        v[:3, :3] = r_wg.T
        v[:3, 3] = -r_wg.T @ p[:3]
        return [float(x) for x in v.flatten(order="F")]

    def render(self, world: World, pose: ArrayLike) -> CameraImage:
        """Render RGB, metric depth and part segmentation with TinyRenderer.

        Parameters
        ----------
        world
            The world to look at.
        pose
            Optical frame in the world (x right, y down, z forward), 7-vector.
        """
        pb = world.pb
        p7 = as_pose7(pose, what="camera pose")
        _, _, rgba, dbuf, seg = pb.getCameraImage(
            self.width, self.height,
            viewMatrix=self.view_matrix(p7),
            projectionMatrix=self.projection_matrix(),
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            shadow=1 if self.shadow else 0,
            lightDirection=[0.45, 0.3, 1.0],
            physicsClientId=world.client,
        )
        h, w = self.height, self.width
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
        d = np.asarray(dbuf, dtype=np.float64).reshape(h, w)
        n, f = self.near, self.far
        z = f * n / (f - (f - n) * d)
        obj, link = World.decode_segmentation(np.asarray(seg).reshape(h, w))
        limit = self.max_range if self.max_range is not None else f
        no_return = (obj < 0) | (z >= min(limit, f * 0.999))
        depth = np.where(no_return, 0.0, z).astype(np.float32)
        rgb[obj < 0] = SKY_COLOUR
        for a in (rgb, depth, obj, link, p7):
            a.setflags(write=False)
        return CameraImage(rgb, depth, obj, link, p7, self)


@dataclass(frozen=True, eq=False)
class LidarScan:
    """One LiDAR revolution: the hits, in the world frame.

    Attributes
    ----------
    points
        Nx3 hit points (world frame), misses dropped.
    ranges
        N distances from the sensor.
    body, link
        N ids of what each ray hit.
    origin
        Sensor position.
    n_rays
        Rays cast (hits and misses).
    """

    points: NDArray[np.float64]
    ranges: NDArray[np.float64]
    body: NDArray[np.int32]
    link: NDArray[np.int32]
    origin: NDArray[np.float64]
    n_rays: int


@dataclass(frozen=True)
class LidarModel:
    """A spinning multi-beam LiDAR; the defaults are a Velodyne VLP-16.

    Attributes
    ----------
    channels
        Number of beams, spread evenly over ``[min_elevation_deg, max_elevation_deg]``.
    horizontal_resolution_deg
        Azimuth step (0.2° is a VLP-16 at 10 Hz: 1800 columns, 28 800 rays).
    min_range, max_range
        Range limits, metres; rays start ``min_range`` from the sensor.
    threads
        ``numThreads`` for ``rayTestBatch``.
    """

    channels: int = 16
    min_elevation_deg: float = -15.0
    max_elevation_deg: float = 15.0
    horizontal_resolution_deg: float = 0.2
    min_range: float = 0.3
    max_range: float = 100.0
    threads: int = 1

    def __post_init__(self) -> None:
        if self.channels < 1:
            raise ConfigError(f"a LiDAR needs at least one channel, got {self.channels}")
        if not 0 < self.horizontal_resolution_deg <= 360:
            raise ConfigError(
                f"horizontal resolution must be in (0, 360] degrees, "
                f"got {self.horizontal_resolution_deg}"
            )
        if not 0 <= self.min_range < self.max_range:
            raise ConfigError(f"need 0 <= min_range < max_range, got {self.min_range}, "
                           f"{self.max_range}")

    @property
    def n_rays(self) -> int:
        """Rays per revolution."""
        return self.channels * round(360.0 / self.horizontal_resolution_deg)

    def directions(self) -> NDArray[np.float64]:
        """Unit ray directions in the sensor frame (x forward, z up), channel-major."""
        cols = round(360.0 / self.horizontal_resolution_deg)
        az = np.arange(cols) * (2.0 * math.pi / cols)
        if self.channels == 1:
            el = np.array([math.radians((self.min_elevation_deg + self.max_elevation_deg) / 2)])
        else:
            el = np.radians(np.linspace(self.min_elevation_deg, self.max_elevation_deg,
                                        self.channels))
        e, a = np.meshgrid(el, az, indexing="ij")
        d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)
        out: NDArray[np.float64] = d.reshape(-1, 3)
        return out

    def scan(self, world: World, pose: ArrayLike) -> LidarScan:
        """Cast one revolution from the sensor pose (7-vector, world frame)."""
        p7 = as_pose7(pose, what="lidar pose")
        dirs = self.directions() @ quat_to_matrix(p7[3:]).T
        origin = p7[:3]
        starts = origin + dirs * self.min_range
        ends = origin + dirs * self.max_range
        hits: RayHits = world.ray_test(starts, ends, threads=self.threads)
        m = hits.hit
        ranges = self.min_range + hits.fraction[m] * (self.max_range - self.min_range)
        return LidarScan(hits.position[m], ranges, hits.body[m], hits.link[m], origin.copy(),
                         len(dirs))
