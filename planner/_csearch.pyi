# The C search kernel (planner/_csearch.c), built at install time; see planner/_native.py.
from collections.abc import Sequence
from typing import Any

def paths(
    indptr: Any, indices: Any, weights: Any, dist: Any, pred: Any, done: Any,
    sources: Sequence[int], targets: Sequence[int], blocked: int = -1, anchors: Any = None,
    shifts: Sequence[int] | None = None,
) -> list[tuple[list[int], float] | None]: ...
def nearest(positions: Any, lo: Sequence[int], counts: Sequence[int],
            points: Any) -> list[int]: ...
def nearest_pose(positions: Any, lo: Any, hi: Any, boxes: Sequence[int], x: float, y: float,
                 z: float) -> tuple[float, int]: ...
def handovers(positions: Any, exit_lo: Sequence[int], exit_counts: Sequence[int], points: Any,
              entry_lo: Sequence[int], entry_counts: Sequence[int]) -> list[tuple[int, int]]: ...
