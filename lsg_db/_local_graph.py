"""One local graph ``G_l`` as arrays: the value :meth:`LSGView.local_graph` returns."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import sparse

from ._model import EdgeKind, Layer

__all__ = ["LocalGraph"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class LocalGraph:
    """One local graph ``G_l`` nested in its parent (frontier) node.

    Node 0 is always the parent; ``ids[i]``, ``labels[i]`` and ``positions[i]`` describe node i;
    ``orientations[i]`` is its quaternion (qx, qy, qz, qw) for Agent and Pose nodes, NaN otherwise.
    ``edge_index[j]`` holds the two node indices of edge j, ``edge_kind[j]`` its kind and
    ``edge_weight[j]`` its length in metres (NaN for symbolic edges).

    Examples
    --------
    >>> from lsg_db import Layer
    >>> g = store.local_graph(Layer.POSE, "car-1/Level-0")
    >>> g.parent, g.order, g.size
    ('car-1/Level-0', 23, 23)
    """

    layer: Layer
    parent: str
    ids: tuple[str, ...]
    labels: tuple[str, ...]
    positions: FloatArray
    orientations: FloatArray
    edge_index: npt.NDArray[np.int64]
    edge_kind: tuple[EdgeKind, ...]
    edge_weight: FloatArray
    t: float | None = None
    index: Mapping[str, int] = field(repr=False, default_factory=dict)

    @property
    def frontier(self) -> str:
        """The layer frontier node ``v^H``: the parent, child in the layer above."""
        return self.parent

    @property
    def order(self) -> int:
        """|N|: nodes, the parent copy included (as the paper counts)."""
        return len(self.ids)

    @property
    def size(self) -> int:
        """|E|: edges."""
        return len(self.edge_kind)

    @property
    def children(self) -> tuple[str, ...]:
        return self.ids[1:]

    @functools.cached_property
    def adjacency(self) -> sparse.csr_matrix:
        """Symmetric n×n matrix of the weighted and traversal edges' lengths (symbolic edges
        carry no length and are left out); ready for ``scipy.sparse.csgraph``."""
        n = self.order
        keep = np.array([k is not EdgeKind.SYMBOLIC for k in self.edge_kind], dtype=bool)
        ij = self.edge_index[keep] if len(keep) else self.edge_index
        w = self.edge_weight[keep] if len(keep) else self.edge_weight
        rows = np.concatenate([ij[:, 0], ij[:, 1]])
        cols = np.concatenate([ij[:, 1], ij[:, 0]])
        return sparse.csr_matrix((np.concatenate([w, w]), (rows, cols)), shape=(n, n))

    @functools.cached_property
    def neighbours(self) -> tuple[tuple[tuple[int, float], ...], ...]:
        """For each node, its (neighbour index, length) pairs over weighted and traversal
        edges: the adjacency lists a graph search walks."""
        lists: list[list[tuple[int, float]]] = [[] for _ in self.ids]
        for (i, j), kind, w in zip(self.edge_index.tolist(), self.edge_kind,
                                   self.edge_weight.tolist(), strict=True):
            if kind is not EdgeKind.SYMBOLIC:
                lists[i].append((j, w))
                lists[j].append((i, w))
        return tuple(tuple(pairs) for pairs in lists)

    @functools.cached_property
    def poses(self) -> FloatArray:
        """n×7 array of positions and orientations (NaN orientation where a node has none)."""
        poses = np.concatenate([self.positions, self.orientations], axis=1)
        poses.flags.writeable = False
        return poses

    @functools.cached_property
    def is_metric(self) -> bool:
        """Whether no weighted edge is shorter than the straight line between its ends, so the
        Euclidean distance is an admissible A* heuristic on this graph."""
        keep = np.array([k is not EdgeKind.SYMBOLIC for k in self.edge_kind], dtype=bool)
        if not keep.any():
            return True
        ij = self.edge_index[keep]
        straight = np.linalg.norm(self.positions[ij[:, 0]] - self.positions[ij[:, 1]], axis=1)
        return bool(np.all(self.edge_weight[keep] >= straight - 1e-9))

    def pose_of(self, node_id: str) -> FloatArray:
        """7-D pose (x, y, z, qx, qy, qz, qw) of an Agent or Pose node of this graph."""
        i = self.index[node_id]
        pose: FloatArray = np.concatenate([self.positions[i], self.orientations[i]])
        return pose

    def position_of(self, node_id: str) -> FloatArray:
        """3-D position of a node of this graph."""
        position: FloatArray = self.positions[self.index[node_id]]
        return position

    def edges(self) -> Iterator[tuple[str, str, EdgeKind, float | None]]:
        """Edges as (u, v, kind, weight) with node ids."""
        for (i, j), kind, w in zip(self.edge_index, self.edge_kind, self.edge_weight, strict=True):
            yield self.ids[i], self.ids[j], kind, None if math.isnan(w) else float(w)
