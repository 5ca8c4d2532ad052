"""Checks of what perception is handed: frames and masks."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.ports import Frame

from ._errors import FrameError

__all__ = ["check_frame", "check_mask"]


def check_frame(frame: object) -> Frame:
    """``frame`` if it is a well-formed :class:`Frame`, else a :class:`FrameError`.

    Checks what :class:`Frame` cannot guarantee once built from foreign data: types, shapes,
    dtypes and finite depth (the port's no-return value is 0, never NaN).
    """
    if not isinstance(frame, Frame):
        raise FrameError(f"expected a planner.ports.Frame, got {type(frame).__name__}",
                         record="Frame")
    rgb, depth = frame.rgb, frame.depth
    if not (isinstance(rgb, np.ndarray) and rgb.ndim == 3 and rgb.shape[2] == 3
            and rgb.dtype == np.uint8):
        raise FrameError(f"rgb must be HxWx3 uint8, got {getattr(rgb, 'shape', None)} "
                         f"{getattr(rgb, 'dtype', type(rgb).__name__)}", record="Frame",
                         field="rgb")
    if not (isinstance(depth, np.ndarray) and depth.shape == rgb.shape[:2]
            and depth.dtype == np.float32):
        raise FrameError(f"depth must be {rgb.shape[0]}x{rgb.shape[1]} float32, got "
                         f"{getattr(depth, 'shape', None)} "
                         f"{getattr(depth, 'dtype', type(depth).__name__)}", record="Frame",
                         field="depth")
    bad = int(np.count_nonzero(~np.isfinite(depth)))
    if bad:
        raise FrameError(f"depth has {bad} NaN or infinite pixels; use 0 for no return",
                         record="Frame", field="depth")
    if float(depth.min(initial=0.0)) < 0.0:
        raise FrameError("depth has negative values", record="Frame", field="depth")
    return frame


def check_mask(mask: object, frame: Frame, *, what: str = "mask") -> NDArray[np.bool_]:
    """``mask`` if it is a non-empty HxW bool array matching ``frame``, else a FrameError."""
    h, w = frame.depth.shape
    if not (isinstance(mask, np.ndarray) and mask.shape == (h, w) and mask.dtype == np.bool_):
        raise FrameError(f"{what} must be a {h}x{w} bool array, got "
                         f"{getattr(mask, 'shape', None)} "
                         f"{getattr(mask, 'dtype', type(mask).__name__)}", field=what)
    if not mask.any():
        raise FrameError(f"{what} is empty (no pixel set)", field=what)
    return mask
