"""One local graph ``G_l`` as arrays (the value :meth:`LSGView.local_graph` returns), and a batch
of local graphs of one layer as one set of arrays (:meth:`LSGView.local_graphs`)."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt
from scipy import sparse

from ._errors import ValidationError
from ._model import EdgeKind, Layer

__all__ = ["LocalGraph", "LocalGraphs"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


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


class _NodeSource(Protocol):
    """What a batch reads node ids, labels and orientations from (a mirror table's columns)."""

    @property
    def ids(self) -> Sequence[str]: ...

    def orientations(self, rows: IntArray) -> FloatArray: ...


@dataclass(frozen=True, eq=False)
class LocalGraphs:
    """Several local graphs of one layer as one set of arrays: what
    :meth:`LSGView.local_graphs` returns (no :class:`LocalGraph` and no Python object per node).

    Graph ``p`` (nested in ``parent_ids[p]``) holds the nodes ``start[p]`` to
    ``start[p + 1] - 1`` of the batch, in :class:`LocalGraph` order: its parent first
    (index ``start[p]``), then its children alive at the view's time in creation order. Its
    edges are rows ``edge_start[p]`` to ``edge_start[p + 1] - 1`` of ``edge_index`` (batch node
    indices), ``edge_kind`` (codes into ``tuple(EdgeKind)``: 0 symbolic, 1 weighted,
    2 traversal) and ``edge_weight`` (metres; NaN for symbolic edges), in the order the graph's
    :class:`LocalGraph` lists them. Ids, labels and orientations are read on demand.
    """

    layer: Layer
    t: float | None
    start: IntArray
    positions: FloatArray
    _edges: Callable[[], tuple[IntArray, IntArray, npt.NDArray[np.int8], FloatArray]] = field(
        repr=False)
    _parent_rows: IntArray = field(repr=False)
    _child_rows: IntArray = field(repr=False)  # row in the layer's table; -1 at parent slots
    _parents: _NodeSource = field(repr=False)
    _children: _NodeSource = field(repr=False)
    _labels: Callable[[IntArray], list[str]] = field(repr=False)
    _label_codes: Callable[[IntArray], npt.NDArray[np.int32]] = field(repr=False)
    _below: Callable[[IntArray], LocalGraphs] | None = field(repr=False, default=None)
    _row_of: Callable[[str], int | None] | None = field(repr=False, default=None)

    def __len__(self) -> int:
        """Number of graphs."""
        return len(self.start) - 1

    @functools.cached_property
    def _edge_arrays(self) -> tuple[IntArray, IntArray, npt.NDArray[np.int8], FloatArray]:
        return self._edges()

    @property
    def edge_start(self) -> IntArray:
        return self._edge_arrays[0]

    @property
    def edge_index(self) -> IntArray:
        return self._edge_arrays[1]

    @property
    def edge_kind(self) -> npt.NDArray[np.int8]:
        return self._edge_arrays[2]

    @property
    def edge_weight(self) -> FloatArray:
        return self._edge_arrays[3]

    @functools.cached_property
    def parent_ids(self) -> tuple[str, ...]:
        ids = self._parents.ids
        return tuple(ids[r] for r in self._parent_rows.tolist())

    @functools.cached_property
    def graph_of(self) -> IntArray:
        """Batch node index -> the graph it belongs to."""
        out = np.repeat(np.arange(len(self), dtype=np.int64), np.diff(self.start))
        out.flags.writeable = False
        return out

    def order(self, p: int) -> int:
        """|N| of graph ``p`` (the parent included)."""
        return int(self.start[p + 1] - self.start[p])

    def size(self, p: int) -> int:
        """|E| of graph ``p`` (every kind)."""
        return int(self.edge_start[p + 1] - self.edge_start[p])

    def id_of(self, i: int) -> str:
        """Id of batch node ``i``."""
        row = int(self._child_rows[i])
        if row < 0:
            return self._parents.ids[int(self._parent_rows[self.graph_of[i]])]
        return self._children.ids[row]

    def ids(self, indices: IntArray | Sequence[int]) -> list[str]:
        """Ids of batch nodes (children or parents)."""
        at = np.asarray(indices, dtype=np.int64)
        rows = self._child_rows[at]
        ids = self._children.ids
        parents = np.flatnonzero(rows < 0).tolist()
        if parents and not ids:  # parents alone: no child row to read
            return [self.id_of(i) for i in at.tolist()]
        out = [ids[r] for r in rows.tolist()]  # a parent's slot (-1) is put right below
        for k in parents:
            out[k] = self.id_of(int(at[k]))
        return out

    def labels(self, indices: IntArray | Sequence[int]) -> list[str]:
        """Labels of batch nodes that are children (not parents) of their graph."""
        rows = self._child_rows[np.asarray(indices, dtype=np.int64)]
        if np.any(rows < 0):
            raise ValidationError("labels() reads children; a parent's label is in the layer "
                                  "above")
        return self._labels(rows)

    def children(self, p: int) -> IntArray:
        """Batch indices of graph ``p``'s children."""
        return np.arange(self.start[p] + 1, self.start[p + 1], dtype=np.int64)

    @functools.cached_property
    def child_indices(self) -> IntArray:
        """Batch indices of every graph's children (parents left out), ascending."""
        out = np.flatnonzero(self._child_rows >= 0).astype(np.int64)
        out.flags.writeable = False
        return out

    def group_by_label(self, indices: IntArray) -> dict[str, IntArray]:
        """label -> the ``indices`` (children, ascending) carrying it, labels in order of
        first appearance among ``indices``."""
        indices = np.asarray(indices, dtype=np.int64)
        if not len(indices):
            return {}
        rows = self._child_rows[indices]
        if np.any(rows < 0):
            raise ValidationError("group_by_label() reads children, not parents")
        codes = self._label_codes(rows)
        distinct, first, inverse = np.unique(codes, return_index=True, return_inverse=True)
        rank = np.empty(len(distinct), dtype=np.int64)
        rank[np.argsort(first, kind="stable")] = np.arange(len(distinct))
        by_rank = rank[inverse.reshape(-1)]
        order = np.argsort(by_rank, kind="stable")
        bounds = np.concatenate([[0], np.cumsum(np.bincount(by_rank, minlength=len(distinct)))])
        names = self._labels(rows[first[np.argsort(first, kind="stable")]])
        grouped = indices[order]
        return {name: grouped[bounds[k] : bounds[k + 1]] for k, name in enumerate(names)}

    def index_of(self, p: int, node_id: str) -> int:
        """Batch index of ``node_id`` in graph ``p`` (its parent or a child). Raises KeyError
        if it is not there."""
        lo, hi = int(self.start[p]), int(self.start[p + 1])
        if self.id_of(lo) == node_id:
            return lo
        row = None if self._row_of is None else self._row_of(node_id)
        if row is None:
            for i in range(lo + 1, hi):
                if self._children.ids[int(self._child_rows[i])] == node_id:
                    return i
            raise KeyError(node_id)
        k = lo + 1 + int(np.searchsorted(self._child_rows[lo + 1 : hi], row))
        if k < hi and int(self._child_rows[k]) == row:
            return k
        raise KeyError(node_id)

    @functools.cached_property
    def orientations(self) -> FloatArray:
        """n×4 quaternions (qx, qy, qz, qw; NaN where a node has none)."""
        out = np.full((len(self.positions), 4), np.nan)
        slots = self.start[:-1]
        out[slots] = self._parents.orientations(self._parent_rows)
        kids = self.child_indices
        out[kids] = self._children.orientations(self._child_rows[kids])
        out.flags.writeable = False
        return out

    @functools.cached_property
    def poses(self) -> FloatArray:
        """n×7 positions and orientations, as :attr:`LocalGraph.poses`."""
        out = np.concatenate([self.positions, self.orientations], axis=1)
        out.flags.writeable = False
        return out

    def poses_of(self, indices: IntArray | Sequence[int]) -> FloatArray:
        """k×7 positions and orientations of batch nodes (rows of :attr:`poses`), read for
        these nodes alone: a batch of many graphs never builds :attr:`poses` for this."""
        indices = np.asarray(indices, dtype=np.int64)
        out = np.empty((len(indices), 7))
        out[:, :3] = self.positions[indices]
        rows = self._child_rows[indices]
        kids = rows >= 0
        if kids.all():
            out[:, 3:] = self._children.orientations(rows)
        else:
            out[kids, 3:] = self._children.orientations(rows[kids])
            ups = ~kids
            out[ups, 3:] = self._parents.orientations(
                self._parent_rows[self.graph_of[indices[ups]]])
        return out

    def below(self) -> LocalGraphs:
        """The local graphs one layer down nested in this batch's children, in batch order
        (graph ``k`` of the result is nested in ``child_indices[k]``)."""
        if self._below is None:
            raise ValidationError(f"{self.layer.name.title()} nodes have no layer below")
        return self._below(self._child_rows[self.child_indices])
