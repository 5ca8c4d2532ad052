"""Lower bounds for landmark routes through the Target graph: distances from a few anchors.

The straight line is a weak bound on a Target graph whose traversal edges run along streets
(on a grid it is the diagonal, the route a staircase): A* then settles most of the rectangle
between the two targets. The triangle inequality gives a sharper one (the "ALT" bound of
Goldberg and Harrelson): with ``d(a, .)`` the graph distances from an anchor target ``a``,
every node ``v`` is at least ``|d(a, t) - d(a, v)|`` from ``t``; the bound is the largest over
a few anchors, taken at the graph's extremes in eight compass directions. It is consistent (an
edge ``u-v`` of length ``w`` has ``|d(a, u) - d(a, v)| <= w``), so A* with it returns the
shortest route, and on a street grid it is the exact distance for most pairs: A* settles little
more than the route itself.

The distances are one C Dijkstra from the anchors over the graph's weighted and traversal
edges (both ways), kept with the view's graph (:meth:`lsg_db.LSGView.derived`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.sparse import csgraph

from lsg_db import EdgeKind, Layer, LocalGraph, LSGView

from ._batch import astar_lists, csr_of_arcs
from ._native import CSRPaths, native_kernel

__all__ = ["TargetBounds", "target_bounds", "target_route"]

_NAME = "planner/target-bounds"
_SMALL = 64  # graphs this small are searched without a bound: it costs more than it saves
_DIRECTIONS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0],
                        [1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0]])


class TargetBounds:
    """Anchor distances of one Target graph.

    Attributes
    ----------
    anchors
        Node indices of the anchors (children of the graph, never its parent).
    distances
        ``len(anchors) x order`` graph distances from each anchor; 0 where a node is not
        reachable from it (the edges run both ways, so such a node and any node the anchor
        reaches can never be joined, and no bound is needed between them).
    """

    def __init__(self, graph: LocalGraph) -> None:
        n = graph.order
        keep = np.array([k is not EdgeKind.SYMBOLIC for k in graph.edge_kind], dtype=bool)
        if keep.any():
            keep &= np.isfinite(graph.edge_weight)
            ij = graph.edge_index.reshape(-1, 2)[keep]
            u, v, w = ij[:, 0], ij[:, 1], graph.edge_weight[keep]
        else:
            u = v = np.empty(0, dtype=np.int64)
            w = np.empty(0)
        # both ways, canonical: the distances do not depend on how the edges were listed
        matrix = csr_of_arcs(np.concatenate([u, v]), np.concatenate([v, u]),
                             np.concatenate([w, w]), n)
        xy = graph.positions[1:, :2]
        anchors = sorted({1 + int(np.argmax(xy @ d)) for d in _DIRECTIONS}) if n > 1 else []
        self.anchors = tuple(anchors)
        if anchors:
            d = csgraph.dijkstra(matrix, directed=True, indices=anchors)
            d[~np.isfinite(d)] = 0.0
        else:
            d = np.zeros((0, n))
        d.flags.writeable = False
        self.distances: npt.NDArray[np.float64] = d
        #: the same search in C over the graph's CSR arrays (None: the kernel is not built)
        self.native = None if native_kernel() is None else CSRPaths(
            matrix.indptr, matrix.indices, matrix.data, blocked=0,
            anchors=None if n <= _SMALL or not len(d) else d)

    def to(self, target: int) -> list[float] | None:
        """The bound on every node's distance to ``target`` (None on a small graph, where
        the search goes without one)."""
        d = self.distances
        if d.shape[1] <= _SMALL or not len(d):
            return None
        bound: list[float] = np.abs(d - d[:, target : target + 1]).max(axis=0).tolist()
        return bound


def target_bounds(view: LSGView) -> TargetBounds:
    """The view's :class:`TargetBounds`, built on first use and kept with its graph."""
    bounds: TargetBounds = view.derived(
        _NAME, lambda v: TargetBounds(v.local_graph(Layer.TARGET)))
    return bounds


def target_route(view: LSGView, neighbours: Sequence[Sequence[tuple[int, float]]],
                 source: int, target: int) -> tuple[list[int], float] | None:
    """The shortest landmark route between two nodes of the view's Target graph over its
    adjacency lists ``neighbours`` (weighted and traversal edges; the agent, node 0, never
    passed through), by A* with :class:`TargetBounds`; None when no route joins them.

    With the C kernel the search runs over the bounds' CSR copy of the same edges (the
    shortest of parallel ones, which is all a search uses) and pops in the same order, so the
    route is the same."""
    bounds = target_bounds(view)
    if bounds.native is not None:
        return bounds.native.paths([source], [target])[0]
    return astar_lists(neighbours, source, target, blocked=0, bound=bounds.to(target))
