"""FLIE's map-free inspection geometry: the target's visible surface from one range scan, the
stand-off contour around it, and the next view pose along that contour."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely
import shapely.geometry.polygon
import shapely.ops
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree


def _pack(keys: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """One int64 per voxel key (each axis within +-2**20 voxels)."""
    k = keys + (1 << 20)
    out: npt.NDArray[np.int64] = (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]
    return out


__all__ = ["Surface", "ViewGoal", "level_heights", "next_view_pose", "surface_near",
           "yaw_quaternion"]

FloatArray = npt.NDArray[np.float64]


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` about +z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _voxel_down(points: FloatArray, size: float) -> FloatArray:
    if len(points) == 0:
        return points
    keys = np.floor(points / size).astype(np.int64)
    _, first = np.unique(_pack(keys), return_index=True)
    out: FloatArray = points[np.sort(first)]
    return out


@dataclass(frozen=True, eq=False)
class Surface:
    """The part of one scan that belongs to the target, and the rest (obstacles).

    Attributes
    ----------
    points
        Target surface points (Mx3) in the height band.
    obstacles
        Every other point of the scan in the robot's height band (Kx3).
    hull
        2-D convex hull of the target points (a shapely geometry).
    top
        Highest target point seen, metres.
    """

    points: FloatArray
    obstacles: FloatArray
    hull: shapely.Geometry
    top: float

    @property
    def centre(self) -> tuple[float, float]:
        """Centre of the hull (x, y)."""
        c = self.hull.centroid
        return (float(c.x), float(c.y))


def surface_near(
    scan: FloatArray,
    centre: tuple[float, float],
    *,
    z_band: tuple[float, float],
    obstacle_band: tuple[float, float],
    search_radius: float,
    gap: float,
    seed_radius: float = 3.5,
) -> Surface | None:
    """Split a scan into the target's surface near ``centre`` and the obstacles around it.

    Points in ``z_band`` within ``search_radius`` of ``centre`` (x, y) are clustered by
    single linkage (``gap`` metres); the cluster of at least 5 points nearest to ``centre`` is
    the target, when it comes within ``seed_radius``. Returns None when none does.
    """
    pts = np.asarray(scan, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(centre, dtype=np.float64)
    band = (pts[:, 2] >= z_band[0]) & (pts[:, 2] <= z_band[1])
    near = band & (np.linalg.norm(pts[:, :2] - c, axis=1) <= search_radius)
    cand = _voxel_down(pts[near], 0.25)
    if len(cand) < 5:
        return None
    d = np.linalg.norm(cand[:, :2] - c, axis=1)
    tree = cKDTree(cand[:, :2])
    pairs = tree.query_pairs(gap, output_type="ndarray")
    n = len(cand)
    graph = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = csgraph.connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    # the nearest cluster of at least 5 points (a stray return is no surface)
    ok = (sizes[labels] >= 5) & (d <= seed_radius)
    if not np.any(ok):
        return None
    seed = int(np.flatnonzero(ok)[np.argmin(d[ok])])
    target = cand[labels == labels[seed]]
    obstacle_pts = pts[(pts[:, 2] >= obstacle_band[0]) & (pts[:, 2] <= obstacle_band[1])]
    if len(obstacle_pts):
        # drop the target's own points from the obstacles (anything within gap of its hull)
        hull = shapely.convex_hull(shapely.multipoints(target[:, :2]))
        keep = shapely.distance(hull, shapely.points(obstacle_pts[:, :2])) > gap
        obstacle_pts = obstacle_pts[keep]
    else:
        hull = shapely.convex_hull(shapely.multipoints(target[:, :2]))
    all_target = pts[band & (np.linalg.norm(pts[:, :2] - c, axis=1) <= search_radius)]
    inside = shapely.contains_xy(hull.buffer(0.2), all_target[:, 0], all_target[:, 1])
    top = float(all_target[inside, 2].max()) if np.any(inside) else float(target[:, 2].max())
    return Surface(target, obstacle_pts, hull, top)


@dataclass(frozen=True, eq=False)
class ViewGoal:
    """A view pose to move to: base position (x, y), heading, and the stand-off used."""

    xy: tuple[float, float]
    yaw: float
    standoff: float
    arc: float


def _clear(xy: FloatArray, obstacles: FloatArray, keep: float) -> bool:
    if len(obstacles) == 0:
        return True
    return bool(np.min(np.linalg.norm(obstacles[:, :2] - xy, axis=1)) >= keep)


def next_view_pose(
    surface: Surface,
    here: tuple[float, float],
    *,
    standoff: float,
    min_standoff: float,
    step: float,
    keep: float,
    skip: int = 0,
) -> ViewGoal | None:
    """The next view pose ``step`` metres counter-clockwise along the stand-off contour.

    The contour is the target's visible hull grown by the stand-off; a goal too close to an
    obstacle (``keep`` metres) is retried at smaller stand-offs down to ``min_standoff``.
    ``step = 0`` gives the contour point nearest to ``here`` (the level's first pose).
    ``skip`` adds that many extra steps (to get past a blocked stretch). The heading faces the
    nearest point of the hull. Returns None when every stand-off is blocked.
    """
    p = shapely.Point(here)
    d = standoff
    tries = []
    while d >= min_standoff - 1e-9:
        tries.append(d)
        d -= 0.3
    if not tries or tries[-1] > min_standoff + 1e-9:
        tries.append(min_standoff)
    for d in tries:
        zone = shapely.geometry.polygon.orient(surface.hull.buffer(d, quad_segs=8), 1.0)
        ring = zone.exterior
        length = float(ring.length)
        s = (float(ring.project(p)) + step * (1 + skip) if step > 0 else float(ring.project(p)))
        q = ring.interpolate(s % length)
        xy = np.array([q.x, q.y])
        if not _clear(xy, surface.obstacles, keep):
            continue
        near = shapely.ops.nearest_points(surface.hull, q)[0]
        yaw = math.atan2(near.y - q.y, near.x - q.x)
        return ViewGoal((float(xy[0]), float(xy[1])), yaw, d, step * (1 + skip))
    return None


def level_heights(top: float, *, flying: bool, lowest: float, spacing: float,
                  ground: float) -> tuple[float, ...]:
    """Heights of the inspection levels: one for a ground robot (its own), else from the
    lowest level up to the target's top, ``spacing`` apart."""
    if not flying:
        return (ground,)
    hi = max(lowest, top)
    n = 1 + math.floor((hi - lowest) / spacing + 1e-9)
    return tuple(lowest + i * spacing for i in range(n))


def angle_about(centre: tuple[float, float], xy: tuple[float, float]) -> float:
    """Bearing of ``xy`` seen from ``centre``, radians."""
    return math.atan2(xy[1] - centre[1], xy[0] - centre[0])
