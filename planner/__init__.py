"""Planning for LSG inspection missions; for now the ports to robots and perception."""

from __future__ import annotations

from .ports import Frame, Instance, Intrinsics, MoveResult, Robot, Segmenter, as_pose

__all__ = ["Frame", "Instance", "Intrinsics", "MoveResult", "Robot", "Segmenter", "as_pose"]
