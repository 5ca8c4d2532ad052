"""The planner's C search kernel (``planner/_csearch.c``), where the install built it.

:class:`CSRPaths` answers many (source, target) shortest-path pairs on one CSR graph in one
call, with no sub-graph cut out and no Python per relaxed arc: a cold question's two dozen
walks cost tens of microseconds instead of the few hundred scipy's call and Python's heapq
take. The same module finds nearest poses for the hand-overs and for localisation
(:meth:`CSRPaths.nearest`, :meth:`CSRPaths.handovers`, ``nearest_pose``). Without the compiled
module (:func:`native_kernel` is None) the planner uses its scipy, numpy and Python ways, which
give paths of the same lengths and the same poses.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from types import ModuleType

import numpy as np
import numpy.typing as npt

__all__ = ["CSRPaths", "native_kernel"]

_kernel: ModuleType | None
try:
    from . import _csearch as _kernel
except ImportError:  # not compiled (hatch_build.py says why at install time)
    _kernel = None

Found = tuple[list[int], float] | None


def native_kernel() -> ModuleType | None:
    """The compiled kernel, or None where it is missing or ``LSG_NATIVE=0`` turns it off
    (read at each call: a benchmark or a test may compare both ways in one process)."""
    if os.environ.get("LSG_NATIVE") == "0":
        return None
    return _kernel


class CSRPaths:
    """Shortest paths on one directed CSR graph (``indptr``, ``indices``, ``weights``: arcs
    of node ``u`` are ``indptr[u]`` to ``indptr[u + 1] - 1``), many pairs per call.

    ``blocked`` is a node never passed through (it may be a pair's source or target);
    ``anchors`` (k x n distances from k anchor nodes, 0 where unreachable) gives A* its
    bound ``max_a |anchors[a, v] - anchors[a, t]|``; without, the search is Dijkstra. Between
    paths of equal length the heap's order ``(f, -g, node)`` decides, as
    :func:`planner._batch.astar_lists` does.

    Examples
    --------
    >>> import numpy as np
    >>> from planner._native import CSRPaths
    >>> graph = CSRPaths(np.array([0, 2, 3, 3]), np.array([1, 2, 2], dtype=np.int32),
    ...                  np.array([1.0, 5.0, 1.0]))
    >>> graph.paths([0, 2], [2, 0])
    [([0, 1, 2], 2.0), None]
    """

    def __init__(self, indptr: npt.ArrayLike, indices: npt.ArrayLike, weights: npt.ArrayLike,
                 *, blocked: int = -1, anchors: npt.ArrayLike | None = None) -> None:
        kernel = native_kernel()
        if kernel is None:
            raise RuntimeError("the planner's C search kernel is not built: reinstall lsg-db "
                               "with a C compiler (pip install -e .)")
        self._kernel = kernel
        self.indptr = np.ascontiguousarray(indptr, dtype=np.int64)
        self.indices = np.ascontiguousarray(indices, dtype=np.int32)
        self.weights = np.ascontiguousarray(weights, dtype=np.float64)
        self.nodes = len(self.indptr) - 1
        self.blocked = int(blocked)
        self.anchors = None if anchors is None else np.ascontiguousarray(anchors,
                                                                         dtype=np.float64)
        # scratch lent to each call and given back as it was: all +inf, all 0
        self._dist = np.full(self.nodes, np.inf)
        self._pred = np.zeros(self.nodes, dtype=np.int32)
        self._done = np.zeros(self.nodes, dtype=np.uint8)

    def paths(self, sources: Sequence[int], targets: Sequence[int],
              shifts: Sequence[int] | None = None) -> list[Found]:
        """Per pair, the shortest path (node numbers, source first; ``shifts[k]`` added to
        every node of pair k's) and its length, or None where no path joins the two. Raises
        ValueError naming a node number outside the graph."""
        found: list[Found] = self._kernel.paths(
            self.indptr, self.indices, self.weights, self._dist, self._pred, self._done,
            sources, targets, self.blocked, self.anchors, shifts)
        return found

    def nearest(self, positions: npt.NDArray[np.float64], lo: Sequence[int],
                counts: Sequence[int], points: npt.NDArray[np.float64]) -> list[int]:
        """Per k, the row of ``positions`` (n x 3, C-contiguous) nearest ``points[k]`` among
        rows ``lo[k]`` to ``lo[k] + counts[k] - 1`` (the first of equal distances, as
        ``np.argmin`` gives). Raises ValueError naming a run outside ``positions``."""
        rows: list[int] = self._kernel.nearest(positions, lo, counts, points)
        return rows

    def handovers(self, positions: npt.NDArray[np.float64], exit_lo: Sequence[int],
                  exit_counts: Sequence[int], points: npt.NDArray[np.float64],
                  entry_lo: Sequence[int], entry_counts: Sequence[int]
                  ) -> list[tuple[int, int]]:
        """Per k, the exit: the row of run k of ``exit_lo``/``exit_counts`` nearest
        ``points[k]``, and the entry: the row of run k of ``entry_lo``/``entry_counts``
        nearest that exit (the first of equal distances each time)."""
        pairs: list[tuple[int, int]] = self._kernel.handovers(
            positions, exit_lo, exit_counts, points, entry_lo, entry_counts)
        return pairs
