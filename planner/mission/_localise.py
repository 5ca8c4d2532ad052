"""3-D localisation of a segmented instance from its masked depth."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..ports import Box, Frame, Instance, Intrinsics, View

__all__ = ["CentroidLocaliser", "Localisation", "backproject", "localise", "localise_instance"]

_MAD_TO_SIGMA = 1.4826


def _quat_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def backproject(
    depth: NDArray[np.float32],
    intrinsics: Intrinsics,
    camera_pose: ArrayLike,
    mask: NDArray[np.bool_] | None = None,
) -> NDArray[np.float64]:
    """World points (Nx3) of the pixels with a depth return (inside ``mask`` if given).

    The camera pose is the optical frame (x right, y down, z forward) in the world.
    """
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        valid &= mask
    v, u = np.nonzero(valid)
    z = depth[v, u].astype(np.float64)
    x = (u - intrinsics.cx) * z / intrinsics.fx
    y = (v - intrinsics.cy) * z / intrinsics.fy
    pose = np.asarray(camera_pose, dtype=np.float64)
    rot = _quat_matrix(pose[3:7])
    out: NDArray[np.float64] = np.stack([x, y, z], axis=1) @ rot.T + pose[:3]
    return out


@dataclass(frozen=True, eq=False)
class Localisation:
    """A robust 3-D position of an instance.

    Attributes
    ----------
    centre
        Mean of the inlier points (world frame).
    median
        Per-axis median of the inliers.
    spread
        RMS distance of the inliers from ``centre``, metres.
    inliers, points
        Points kept and points back-projected.
    """

    centre: NDArray[np.float64]
    median: NDArray[np.float64]
    spread: float
    inliers: int
    points: int


def _mad_keep(values: NDArray[np.float64], k: float, *, upper_only: bool = False
              ) -> NDArray[np.bool_]:
    """Values within ``k`` robust sigmas of the median (above it only, if ``upper_only``)."""
    med = float(np.median(values))
    dev = values - med if upper_only else np.abs(values - med)
    mad = float(np.median(np.abs(values - med)))
    tol = k * _MAD_TO_SIGMA * mad if mad > 0.0 else 1e-6 + 1e-3 * abs(med)
    out: NDArray[np.bool_] = dev <= tol
    return out


def localise(
    mask: NDArray[np.bool_],
    depth: NDArray[np.float32],
    intrinsics: Intrinsics,
    camera_pose: ArrayLike,
    *,
    mad_k: float = 3.0,
    min_points: int = 10,
) -> Localisation | None:
    """Back-project the masked depth, reject outliers, return a robust centre.

    Outliers are rejected twice by median/MAD: first on range from the camera (pixels that
    bleed onto the background or a nearer occluder), then on distance from the median point.

    Returns
    -------
    Localisation or None
        ``None`` when fewer than ``min_points`` pixels have a depth return.
    """
    pts = backproject(depth, intrinsics, camera_pose, mask)
    n = len(pts)
    if n < min_points:
        return None
    origin = np.asarray(camera_pose, dtype=np.float64)[:3]
    keep = _mad_keep(np.linalg.norm(pts - origin, axis=1), mad_k)
    pts_k = pts[keep]
    med = np.median(pts_k, axis=0)
    keep2 = _mad_keep(np.linalg.norm(pts_k - med, axis=1), mad_k, upper_only=True)
    inl = pts_k[keep2]
    if len(inl) < min_points:
        inl = pts_k
    centre = inl.mean(axis=0)
    spread = float(np.sqrt(np.mean(np.sum((inl - centre) ** 2, axis=1))))
    return Localisation(centre, np.median(inl, axis=0), spread, len(inl), n)


def localise_instance(
    instance: Instance, frame: Frame, *, mad_k: float = 3.0, min_points: int = 10
) -> Localisation | None:
    """:func:`localise` an instance in the frame it was segmented from."""
    return localise(instance.mask, frame.depth, frame.intrinsics, frame.camera_pose,
                    mad_k=mad_k, min_points=min_points)


class CentroidLocaliser:
    """The :class:`~planner.ports.Localiser` without the vision extra: the robust centroid of
    the masked depth (:func:`localise`), pushed ``surface_offset`` metres on along the
    horizontal viewing ray (the points seen lie on the near faces, the centre is beyond).

    The box's extent is a cube of twice the inliers' RMS spread (what was seen, not the
    target's size). Several views: the mean of their centres.
    """

    def __init__(self, *, surface_offset: float = 1.0, mad_k: float = 3.0,
                 min_points: int = 10) -> None:
        self.surface_offset = float(surface_offset)
        self.mad_k = float(mad_k)
        self.min_points = int(min_points)

    def localise(self, views: Sequence[View], *, cls: str | None = None) -> Box | None:
        """The centroid box of ``views`` (``cls`` is not used), ``None`` without depth."""
        centres, lo, hi = [], [], []
        points = inliers = 0
        spread = 0.0
        for mask, frame in views:
            loc = localise(mask, frame.depth, frame.intrinsics, frame.camera_pose,
                           mad_k=self.mad_k, min_points=self.min_points)
            if loc is None:
                continue
            origin = np.asarray(frame.camera_pose[:3], dtype=np.float64)
            centre = loc.centre.copy()
            ray = centre[:2] - origin[:2]
            norm = float(np.linalg.norm(ray))
            if norm > 1e-6:
                centre[:2] += ray / norm * self.surface_offset
            centres.append(centre)
            half = np.full(3, loc.spread)
            lo.append(loc.centre - half)
            hi.append(loc.centre + half)
            points += loc.points
            inliers += loc.inliers
            spread = max(spread, loc.spread)
        if not centres:
            return None
        extent = np.max(hi, axis=0) - np.min(lo, axis=0)
        return Box(np.mean(centres, axis=0), extent, 0.0, points, inliers, spread)
