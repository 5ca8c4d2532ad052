"""Small rigid-body helpers: quaternions (x, y, z, w), rotations, poses, boxes.

Everything here is plain NumPy so that scenario specs and ground truth can be computed
without a physics client.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._errors import InvalidPoseError

__all__ = [
    "Quat",
    "Vec3",
    "as_pose7",
    "look_at",
    "matrix_to_quat",
    "quat_from_euler",
    "quat_from_yaw",
    "quat_multiply",
    "quat_to_matrix",
    "yaw_of",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

IDENTITY: Quat = (0.0, 0.0, 0.0, 1.0)

QuatLike = Sequence[float] | NDArray[np.float64]
"""A quaternion (x, y, z, w) as a tuple, list or array."""


def quat_from_yaw(yaw: float) -> Quat:
    """Quaternion of a rotation by ``yaw`` radians about +z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quat_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    """Quaternion of the rotation ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (ROS/pybullet order)."""
    cr, sr = math.cos(roll / 2.0), math.sin(roll / 2.0)
    cp, sp = math.cos(pitch / 2.0), math.sin(pitch / 2.0)
    cy, sy = math.cos(yaw / 2.0), math.sin(yaw / 2.0)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def quat_multiply(a: QuatLike, b: QuatLike) -> Quat:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    ax, ay, az, aw = (float(v) for v in a)
    bx, by, bz, bw = (float(v) for v in b)
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def quat_to_matrix(q: QuatLike) -> NDArray[np.float64]:
    """3x3 rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    n = x * x + y * y + z * z + w * w
    if n < 1e-12:
        raise InvalidPoseError("quaternion has zero norm")
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def matrix_to_quat(r: ArrayLike) -> Quat:
    """Unit quaternion (x, y, z, w, with w >= 0) of a 3x3 rotation matrix."""
    m = np.asarray(r, dtype=np.float64)
    tr = float(m[0, 0] + m[1, 1] + m[2, 2])
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    arr = np.asarray(q, dtype=np.float64)
    arr /= np.linalg.norm(arr)
    if arr[3] < 0:
        arr = -arr
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def yaw_of(q: QuatLike) -> float:
    """Heading (rotation about +z) of a quaternion, in radians."""
    x, y, z, w = (float(v) for v in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def as_pose7(pose: ArrayLike, *, what: str = "pose") -> NDArray[np.float64]:
    """Validate and normalise a pose.

    Parameters
    ----------
    pose
        Either a 7-vector ``x, y, z, qx, qy, qz, qw`` or a 4-vector ``x, y, z, yaw``.
    what
        Name used in error messages.

    Returns
    -------
    numpy.ndarray
        A float64 7-vector with a unit quaternion.

    Raises
    ------
    InvalidPoseError
        If the input is not a finite 4- or 7-vector or its quaternion has zero norm.
    """
    try:
        arr = np.asarray(pose, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidPoseError(f"{what} is not numeric: {pose!r}") from exc
    if arr.shape == (4,):
        arr = np.concatenate([arr[:3], np.asarray(quat_from_yaw(float(arr[3])))])
    if arr.shape != (7,):
        raise InvalidPoseError(
            f"{what} must be x,y,z,qx,qy,qz,qw (7 values) or x,y,z,yaw (4), got {arr.size} values"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidPoseError(f"{what} has a non-finite value: {arr.tolist()}")
    norm = float(np.linalg.norm(arr[3:]))
    if norm < 1e-9:
        raise InvalidPoseError(f"{what} has a zero quaternion")
    arr[3:] /= norm
    return arr


def box_corners(
    centre: QuatLike, rotation: NDArray[np.float64], half: Sequence[float]
) -> NDArray[np.float64]:
    """The 8 corners (8x3) of a box with the given centre, rotation and half extents."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    local = signs * np.asarray(half, dtype=np.float64)
    out: NDArray[np.float64] = local @ rotation.T + np.asarray(centre, dtype=np.float64)
    return out


def cylinder_aabb(
    centre: QuatLike, rotation: NDArray[np.float64], radius: float, half_length: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact axis-aligned box of a cylinder whose axis is the local z axis."""
    axis = rotation[:, 2]
    ext = radius * np.sqrt(np.clip(1.0 - axis * axis, 0.0, 1.0)) + half_length * np.abs(axis)
    c = np.asarray(centre, dtype=np.float64)
    return c - ext, c + ext


def look_at(eye: ArrayLike, target: ArrayLike) -> NDArray[np.float64]:
    """Optical-frame pose (x right, y down, z forward) at ``eye`` looking at ``target``.

    The image is kept upright (its x axis horizontal); looking straight down uses +x as right.
    """
    e = np.asarray(eye, dtype=np.float64).reshape(3)
    z = np.asarray(target, dtype=np.float64).reshape(3) - e
    n = float(np.linalg.norm(z))
    if n < 1e-9:
        raise InvalidPoseError("look_at needs a target distinct from the eye")
    z /= n
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    if np.linalg.norm(x) < 1e-9:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    q = matrix_to_quat(np.stack([x, y, z], axis=1))
    return np.array([*e, *q])
