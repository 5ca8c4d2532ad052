"""The value rules every record and port of lsg-db checks its inputs with, in one place.

Each function returns the value in its canonical form or raises :class:`ValidationError` naming
the record and field. One rule per kind of value:

- a **pose** is 7 finite numbers x, y, z, qx, qy, qz, qw whose quaternion has norm 1 to within
  ``QUATERNION_TOLERANCE`` (rounding, not a different rotation); it is returned renormalised;
- a **vector** is ``n`` finite numbers; a **polygon** at least 3 finite (x, y) vertices;
- a **label** a non-empty string (not ``.`` or ``..``) without '/', control characters or
  surrounding spaces, and a
  **node id** labels joined by '/';
- numbers are finite reals (never booleans), counts non-negative integers.
"""

from __future__ import annotations

import math
import re
from pathlib import Path, PurePosixPath
from typing import TypeAlias

import numpy as np
import numpy.typing as npt

from ._errors import ValidationError

__all__ = [
    "MAX_LABEL",
    "QUATERNION_TOLERANCE",
    "ImageInput",
    "as_count",
    "as_image",
    "as_label",
    "as_mission_path",
    "as_node_id",
    "as_number",
    "as_polygon",
    "as_pose",
    "as_pose_tuple",
    "as_unit_interval",
    "as_vector",
]

#: How far from 1 a quaternion's norm may be (floating-point drift, not a wrong rotation).
QUATERNION_TOLERANCE = 1e-3

ImageInput: TypeAlias = "npt.NDArray[np.uint8] | Path | None"
Pose7: TypeAlias = tuple[float, float, float, float, float, float, float]

_LABEL = re.compile(r"^[^\s/][^/]*(?<!\s)$")


def as_pose(pose: object, *, what: str = "pose", record: str | None = None
            ) -> npt.NDArray[np.float64]:
    """A read-only float64 7-vector (x, y, z, qx, qy, qz, qw) with a unit quaternion.

    Raises
    ------
    ValidationError
        ``pose`` is not 7 finite numbers, or its quaternion's norm is not 1 (to within
        :data:`QUATERNION_TOLERANCE`).

    Examples
    --------
    >>> as_pose([1, 2, 0, 0, 0, 0, 1]).tolist()
    [1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    >>> as_pose([1, 2, 0, 0, 0, 0, 2])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    lsg_db._errors.ValidationError: pose: quaternion ... must be a unit quaternion (norm 2)
    """
    arr = np.array(as_vector(pose, 7, field=what, record=record), dtype=np.float64)
    norm = float(np.linalg.norm(arr[3:]))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise ValidationError(
            f"quaternion (qx, qy, qz, qw) = {tuple(arr[3:].tolist())} must be a unit "
            f"quaternion (norm {norm:.6g})", record=record, field=what,
        )
    arr[3:] /= norm
    arr.setflags(write=False)
    return arr


def as_pose_tuple(pose: object, *, what: str = "pose", record: str | None = None) -> Pose7:
    """:func:`as_pose` as a tuple of floats (for frozen, hashable records)."""
    x, y, z, qx, qy, qz, qw = as_pose(pose, what=what, record=record).tolist()
    return (x, y, z, qx, qy, qz, qw)


def as_vector(value: object, n: int, *, field: str, record: str | None = None
              ) -> tuple[float, ...]:
    """``n`` finite numbers as a tuple of floats."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"must be {n} numbers, got {value!r}", record=record,
                              field=field) from exc
    if arr.shape != (n,):
        raise ValidationError(f"must have shape ({n},), got shape {arr.shape}", record=record,
                              field=field)
    if not np.all(np.isfinite(arr)):
        raise ValidationError(f"must be finite, got {arr.tolist()}", record=record, field=field)
    return tuple(float(x) for x in arr)


def as_polygon(value: object, *, record: str | None = None, field: str = "polygon"
               ) -> tuple[tuple[float, float], ...] | None:
    """At least 3 finite (x, y) vertices as tuples, or None."""
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"must be a sequence of (x, y) vertices, got {value!r}",
                              record=record, field=field) from exc
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        raise ValidationError(f"must be at least 3 (x, y) vertices, got shape {arr.shape}",
                              record=record, field=field)
    if not np.all(np.isfinite(arr)):
        raise ValidationError("vertices must be finite", record=record, field=field)
    return tuple((float(x), float(y)) for x, y in arr)


#: The longest label accepted (characters).
MAX_LABEL = 256


def _is_label(value: str) -> bool:
    return (len(value) <= MAX_LABEL and value not in (".", "..") and bool(_LABEL.match(value))
            and not any(c < " " or "\x7f" <= c <= "\x9f" for c in value))


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def as_label(value: object, *, record: str | None = None, field: str = "label") -> str:
    """A label: non-empty, at most :data:`MAX_LABEL` characters, not ``.`` or ``..``, no '/',
    no control characters (C0, DEL, C1: terminal escapes among them), no surrounding spaces.

    Examples
    --------
    >>> as_label("front-bumper-1")
    'front-bumper-1'
    >>> as_label("..")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    lsg_db._errors.ValidationError: label: must be a non-empty string ... got '..'
    """
    if not isinstance(value, str) or not _is_label(value):
        raise ValidationError(
            f"must be a non-empty string of at most {MAX_LABEL} characters, not '.' or '..', "
            f"without '/', control characters or surrounding spaces, got {_shown(value)}",
            record=record, field=field,
        )
    return value


def as_node_id(value: object, *, record: str | None = None, field: str = "parent") -> str:
    """A node id: labels joined by '/' (``car-0/Level-0``)."""
    if not isinstance(value, str) or not value or len(value) > 8 * MAX_LABEL or not all(
            _is_label(part) for part in value.split("/")):
        raise ValidationError(f"must be a node id such as 'car-0/Level-0', got "
                              f"{_shown(value)}", record=record, field=field)
    return value


def as_number(value: object, *, field: str, record: str | None = None) -> float:
    """A finite real number (not a boolean)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValidationError(f"must be a number, got {value!r}", record=record, field=field)
    x = float(value)
    if not math.isfinite(x):
        raise ValidationError(f"must be finite, got {x}", record=record, field=field)
    return x


def as_unit_interval(value: object, *, field: str, record: str | None = None) -> float:
    """A number in [0, 1]."""
    x = as_number(value, field=field, record=record)
    if not 0.0 <= x <= 1.0:
        raise ValidationError(f"must lie in [0, 1], got {x}", record=record, field=field)
    return x


def as_count(value: object, *, field: str, record: str | None = None,
             positive: bool = False) -> int:
    """A non-negative (or, with ``positive``, positive) integer (not a boolean)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValidationError(f"must be an integer, got {value!r}", record=record, field=field)
    n = int(value)
    if n < (1 if positive else 0):
        raise ValidationError(f"must be {'positive' if positive else 'non-negative'}, got {n}",
                              record=record, field=field)
    return n


def as_image(value: object, *, record: str | None = None, field: str = "image") -> ImageInput:
    """A uint8 image array (HxW, HxWx3, HxWx4), a path to an existing image file, or None."""
    if value is None:
        return None
    if isinstance(value, (str, Path)):
        path = Path(value)
        if not path.is_file():
            raise ValidationError(f"no image file at {path}", record=record, field=field)
        return path
    if isinstance(value, np.ndarray):
        if value.dtype != np.uint8 or value.ndim not in (2, 3) or (
            value.ndim == 3 and value.shape[2] not in (3, 4)
        ):
            raise ValidationError(
                f"must be a uint8 array of shape HxW, HxWx3 or HxWx4, got {value.dtype} "
                f"{value.shape}", record=record, field=field,
            )
        if value.shape[0] == 0 or value.shape[1] == 0:
            raise ValidationError("must not be empty", record=record, field=field)
        return value
    raise ValidationError(
        f"must be a uint8 numpy array, a path to an image file or None, got "
        f"{type(value).__name__}", record=record, field=field,
    )


def as_mission_path(value: object, *, folder: str, suffix: str | None = None,
                    max_length: int = 1024, record: str | None = None, field: str) -> str:
    """A file path as a node stores it: ``<folder>/<name>...``, relative, POSIX separators.

    The one rule of every path a mission names (images, meshes). Refused: anything not a
    string, an absolute path, a ``..``, ``.`` or empty part, a backslash, a control character,
    a path not under ``folder/``, longer than ``max_length``, or (with ``suffix``) not naming a
    ``suffix`` file.

    Examples
    --------
    >>> as_mission_path("meshes/car-0.ply", folder="meshes", suffix=".ply", field="mesh")
    'meshes/car-0.ply'
    >>> as_mission_path("images/../x", folder="images", field="image")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    lsg_db._errors.ValidationError: image: must be a path inside the mission's images/ ...
    """
    why = None
    if not isinstance(value, str):
        why = f"must be a string, got {type(value).__name__}"
    elif len(value) > max_length:
        why = f"is {len(value)} characters long (at most {max_length})"
    elif any(c < " " or "\x7f" <= c <= "\x9f" for c in value) or "\\" in value:
        why = "contains a control character or a backslash"
    else:
        parts = value.split("/")
        if (value.startswith("/") or PurePosixPath(value).is_absolute() or len(parts) < 2
                or parts[0] != folder or any(p in ("", ".", "..") for p in parts)):
            why = f"must be a path inside the mission's {folder}/ folder (relative, no '..')"
        elif suffix is not None and (not value.endswith(suffix) or parts[-1] == suffix):
            why = f"must name a {suffix} file"
    if why is not None:
        shown = value if not isinstance(value, str) or len(value) <= 120 else value[:120] + "..."
        raise ValidationError(f"{why}, got {shown!r}", record=record, field=field)
    assert isinstance(value, str)
    return value
