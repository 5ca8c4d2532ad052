"""The read view of a mission's graph: live or as of a mission time, served from the mirror."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from ._errors import UnknownNodeError, ValidationError
from ._events import Phase
from ._local_graph import LocalGraphs
from ._mirror import LocalGraph, Mirror
from ._model import AGENT_TABLE, Layer, Status
from ._stats import LayerStats, layer_stats

__all__ = ["LSGView", "LabelsUnder", "LayerNodes"]

T = TypeVar("T")
_LAYER_NODES = "lsg_db/layer-nodes/"
_NODES = "lsg_db/nodes/"


@dataclass(frozen=True, eq=False)
class LayerNodes:
    """Every node of one layer's own table alive at a view's time, as arrays.

    Node ``i`` (in creation order) has position ``positions[i]``, orientation
    ``orientations[i]`` (qx, qy, qz, qw; NaN for nodes without one), creation time
    ``t_created[i]`` and parent ``parent_index[i]``: its index in
    ``view.layer_nodes(<the layer above>)`` of the same view (-1 for Target nodes, whose parent
    is the agent). Ids, labels and parents as strings are built on first access only, so a
    query that needs positions (a KD-tree over all poses) makes no Python object per node.
    ``statuses`` holds the status of each Target node (empty for the other layers).

    Examples
    --------
    >>> poses = store.layer_nodes(Layer.POSE)
    >>> levels = store.layer_nodes(Layer.LEVEL)
    >>> poses.positions.shape, levels.ids[poses.parent_index[0]]
    ((45, 3), 'car-1/Level-0')
    """

    layer: Layer
    t: float | None
    positions: npt.NDArray[np.float64]
    t_created: npt.NDArray[np.float64]
    parent_index: npt.NDArray[np.int64]
    statuses: tuple[Status, ...]
    _mirror: Mirror = field(repr=False)
    _rows: npt.NDArray[np.int64] = field(repr=False)

    def __len__(self) -> int:
        return len(self._rows)

    @functools.cached_property
    def orientations(self) -> npt.NDArray[np.float64]:
        """n×4 quaternions, read on first use (a KD-tree over positions never needs them)."""
        return _readonly(self._mirror.nodes[self.layer.table].orientations(self._rows))

    def id_of(self, i: int) -> str:
        """Id of node ``i`` (without building :attr:`ids`)."""
        return self._mirror.nodes[self.layer.table].ids[int(self._rows[i])]

    @functools.cached_property
    def ids(self) -> tuple[str, ...]:
        ids = self._mirror.nodes[self.layer.table].ids
        return tuple(ids[r] for r in self._rows.tolist())

    @functools.cached_property
    def labels(self) -> tuple[str, ...]:
        return tuple(self._mirror.nodes[self.layer.table].labels.take(self._rows))

    @functools.cached_property
    def parents(self) -> tuple[str | None, ...]:
        return tuple(self._mirror.nodes[self.layer.table].parents.take(self._rows))

    def table(self) -> pa.Table:
        """The nodes as an Arrow table: ``id``, ``label`` (dictionary-encoded), ``parent``
        and ``parent_index``, made without a Python object per node."""
        cols = self._mirror.nodes[self.layer.table]
        rows = pa.array(self._rows)
        labels = pa.DictionaryArray.from_arrays(
            pa.array(cols.labels.codes.values[self._rows]), pa.array(cols.labels.values,
                                                                     pa.string()))
        parent_rows = cols.parents.rows.values[self._rows]
        parents = pa.array(cols.parents.take(self._rows), pa.string()) if (
            cols.parents.pending or cols.parents.parent is None) else (
            cols.parents.parent.arrow_ids().take(pa.array(parent_rows, mask=parent_rows < 0)))
        return pa.table({"id": cols.arrow_ids().take(rows), "label": labels,
                         "parent": parents, "parent_index": pa.array(self.parent_index)})

    @functools.cached_property
    def index(self) -> Mapping[str, int]:
        """Node id -> index in these arrays."""
        return {node_id: i for i, node_id in enumerate(self.ids)}


class LabelsUnder:
    """The nodes of one layer nested in one node (a level's poses, or its features) alive at a
    view's time, found by label: :meth:`LSGView.labels_under`.

    Node ``i`` is the ``i``-th in the order of their local graphs (see
    :meth:`LSGView.local_graphs`); labels are compared as integer codes, and ids are made only
    for the nodes asked for, so a lookup in a level of 240 features builds no Python object per
    feature. :meth:`below` and :meth:`under` step one layer down without looking an id up.
    Read only (a handle on the mirror's arrays, made per question: a plain slotted class, as a
    frozen dataclass costs several times as much to make).

    Examples
    --------
    >>> features = store.labels_under(Layer.FEATURE, "car-1/Level-0")
    >>> [features.id_of(i) for i in features.find("front-bumper-1")]
    ['car-1/Level-0/pose-10/front-bumper-1']
    """

    __slots__ = ("_ascending", "_codes", "_cols", "_index", "_labels", "_layer", "_mirror",
                 "_rows", "_scope", "_t")

    def __init__(self, mirror: Mirror, layer: Layer, scope: str, t: float | None,
                 rows: npt.NDArray[np.int64], *, ascending: bool) -> None:
        """``rows``: rows of ``layer``'s own table (never written: possibly a view of the
        mirror's children grouping); ``ascending``: they ascend strictly (one parent's children
        do; see :meth:`Mirror.rows_below`)."""
        cols = mirror.layer_cols[layer]
        self._layer = layer
        self._scope = scope
        self._t = t
        self._mirror = mirror
        self._rows = rows
        self._cols = cols  # the layer's own node table
        self._codes: npt.NDArray[np.int32] | None = None  # each node's label code, on use
        self._ascending = ascending
        self._labels: tuple[str, ...] | None = None
        self._index: dict[str, int] | None = None

    @property
    def layer(self) -> Layer:
        return self._layer

    @property
    def scope(self) -> str:
        """Id of the node these nodes are nested in."""
        return self._scope

    @property
    def t(self) -> float | None:
        return self._t

    def __repr__(self) -> str:
        return f"LabelsUnder(layer={self._layer!r}, scope={self._scope!r}, t={self._t!r}, " \
            f"n={len(self._rows)})"

    def __len__(self) -> int:
        return len(self._rows)

    def _label_codes(self) -> npt.NDArray[np.int32]:
        codes = self._codes
        if codes is None:
            codes = self._codes = self._cols.labels.codes.values[self._rows]
        return codes

    def find(self, label: str) -> npt.NDArray[np.int64]:
        """Positions (ascending) of the nodes labelled exactly ``label``."""
        code = self._cols.labels.find(label)
        if code is None or not len(self._rows):
            return np.empty(0, dtype=np.int64)
        found: npt.NDArray[np.int64] = (self._label_codes() == code).nonzero()[0]
        return found

    def case_twins(self, label: str) -> tuple[str, ...]:
        """The distinct labels of these nodes equal to ``label`` ignoring case
        (``str.casefold``; ``label`` itself included if some node has it), in order of first
        appearance."""
        column = self._cols.labels
        codes = column.find_folded(label)
        if not codes or not len(self._rows):
            return ()
        own = self._label_codes()
        hits = np.flatnonzero(np.isin(own, codes))
        if not len(hits):
            return ()
        _, first = np.unique(own[hits], return_index=True)
        return tuple(column.take(self._rows[hits[np.sort(first)]]))

    @property
    def labels(self) -> tuple[str, ...]:
        """The distinct labels, in order of first appearance."""
        if self._labels is None:
            codes = self._label_codes()
            if not len(codes):
                self._labels = ()
            else:
                _, first = np.unique(codes, return_index=True)
                self._labels = tuple(self._cols.labels.take(self._rows[np.sort(first)]))
        return self._labels

    def id_of(self, i: int) -> str:
        return self._cols.ids[int(self._rows[i])]

    @property
    def index(self) -> Mapping[str, int]:
        """Node id -> position among these nodes."""
        if self._index is None:
            ids = self._cols.ids
            self._index = {ids[r]: i for i, r in enumerate(self._rows.tolist())}
        return self._index

    def below(self) -> LabelsUnder:
        """The nodes of the layer below nested in these nodes (a level's features from its
        poses): :meth:`LSGView.labels_under` one layer down, without walking down again."""
        layer = _BELOW[self._layer]
        if layer is None:
            raise ValidationError(f"nothing nests in {self._layer.table} nodes")
        rows = self._mirror.rows_below(layer, self._rows, self._t, ascending=self._ascending)
        return LabelsUnder(self._mirror, layer, self._scope, self._t, rows,
                           ascending=len(self._rows) <= 1)

    def under(self, i: int) -> LabelsUnder:
        """The nodes of the layer below nested in node ``i`` (a level's poses, from the
        target's levels): ``view.labels_under(<layer below>, self.id_of(i))``, without looking
        the id up."""
        layer = _BELOW[self._layer]
        if layer is None:
            raise ValidationError(f"nothing nests in {self._layer.table} nodes")
        n = len(self._rows)
        if not -n <= i < n:
            raise IndexError(f"no node {i} among {n}")
        i %= n
        rows = self._mirror.rows_below(layer, self._rows[i : i + 1], self._t)
        return LabelsUnder(self._mirror, layer, self.id_of(i), self._t, rows, ascending=True)

    def parent_of(self, i: int) -> str:
        """Id of node ``i``'s parent (the pose a feature was seen from)."""
        parents = self._cols.parents  # a node found through its parent's children has one
        assert parents.parent is not None
        return parents.parent.ids[int(parents.rows.values[self._rows[i]])]


_BELOW: dict[Layer, Layer | None] = {layer: layer.below for layer in Layer}


def _readonly(array: npt.NDArray[T]) -> npt.NDArray[T]:  # type: ignore[type-var]
    array.flags.writeable = False
    return array


class LSGView:
    """Read access to a mission's graph, live or as of a mission time ``t``.

    :class:`MissionStore` is the live view; :meth:`MissionStore.at` gives a past one.
    """

    def __init__(self, mirror: Mirror, t: float | None) -> None:
        self._mirror = mirror
        self._t = t

    @property
    def t(self) -> float | None:
        """The mission time this view shows; None for the live graph."""
        return self._t

    @property
    def agent(self) -> str:
        """Id of the mission's agent (parent of the Target graph)."""
        agent = self._mirror.agent_id()
        if agent is None:
            raise UnknownNodeError("this mission has no agent")
        return agent

    def local_graph(self, layer: Layer, parent: str | None = None) -> LocalGraph:
        """The local graph of ``layer`` nested in ``parent`` (default for Target: the agent).

        Served from the in-memory mirror: the live graph is cached until a commit changes it.
        """
        if parent is None:
            if layer is not Layer.TARGET:
                raise ValidationError(f"a {layer.name.title()} graph needs its parent node's id")
            parent = self.agent
        return self._mirror.local_graph(layer, parent, self._t)

    def local_graphs(self, layer: Layer, parents: Sequence[str]) -> LocalGraphs:
        """The local graphs of ``layer`` nested in each of ``parents`` (distinct ids) as one
        :class:`LocalGraphs` batch of arrays: what :meth:`local_graph` gives for each, without
        a :class:`LocalGraph` or a Python object per node (for questions that touch many
        graphs once). Not cached: a batch costs about what one :class:`LocalGraph` does."""
        return self._mirror.local_graphs(layer, parents, self._t)

    def labels_under(self, layer: Layer, scope: str) -> LabelsUnder:
        """The nodes of ``layer`` nested in node ``scope`` (at any depth: a level's features
        are the children of its poses) alive at this view's time, to be found by label (see
        :class:`LabelsUnder`). Not cached: it costs a few tens of microseconds.

        Raises
        ------
        ValidationError
            ``scope`` is not a node of a layer above ``layer``.
        UnknownNodeError
            No node ``scope``, or it is not alive at this view's time.
        """
        rows, ascending = self._mirror.rows_under(layer, scope, self._t)
        return LabelsUnder(self._mirror, layer, scope, self._t, rows, ascending=ascending)

    @property
    def version(self) -> int:
        """Grows with every committed change: a cache key for data derived from the graph."""
        return self._mirror.version

    @property
    def cache_key(self) -> tuple[int, int, float | None]:
        """(mirror token, version, t): equal only for views of one graph at one version and
        time. The token is never reused in the process (unlike ``id()``), so a reopened or
        another mission never shares a key with this one."""
        return (self._mirror.token, self._mirror.version, self._t)

    def derived(self, name: str, build: Callable[[LSGView], T]) -> T:
        """A value derived from this view's graph, built once per (name, version, t).

        ``build(view)`` runs on first use; later calls with the same ``name`` on a view of the
        same graph version and time return the same object. The value is kept on the mission's
        mirror: the first read after a commit drops every derived value, closing the store
        drops them all, and values for past times are kept for a bounded number of
        (name, t) pairs. Use one ``name`` per kind of value (``"planner/pose-index"``); the
        value must depend only on the view's graph.

        Examples
        --------
        >>> store.derived("example/targets", lambda view: len(view.targets()))
        2
        """
        if not isinstance(name, str) or not name:
            raise ValidationError(f"a derived value needs a non-empty name, got {name!r}")
        return self._mirror.derived.get(name, self._mirror.version, self._t,
                                        lambda: build(self))

    def nodes(self, layer: Layer) -> tuple[list[str], list[str], list[str | None]]:
        """(ids, labels, parents) of every node of a layer's own table alive at this view's
        time, in creation order: a bulk read for indexes over the whole mission."""
        ids, labels, parents = self._mirror.derived.get(
            _NODES + layer.value, self._mirror.version, self._t,
            lambda: self._mirror.columns(layer.table, self._t))
        return list(ids), list(labels), list(parents)  # copies: the caller may change them

    def layer_nodes(self, layer: Layer) -> LayerNodes:
        """The nodes of ``layer``'s own table alive at this view's time, as arrays (see
        :class:`LayerNodes`); built once per graph version and time, like :meth:`derived`."""
        return self._mirror.derived.get(_LAYER_NODES + layer.value, self._mirror.version, self._t,
                                        lambda: self._build_layer_nodes(layer))

    def _build_layer_nodes(self, layer: Layer) -> LayerNodes:
        mirror = self._mirror
        cols = mirror.nodes[layer.table]
        rows = mirror.alive_rows(layer.table, self._t)
        parent_rows = cols.parents.rows.values[rows]
        if layer.parent_table == AGENT_TABLE:
            parent_index = np.full(len(rows), -1, dtype=np.int64)
        else:  # parent row -> index among the parent table's alive rows
            alive_parents = mirror.alive_rows(layer.parent_table, self._t)
            at = np.minimum(np.searchsorted(alive_parents, parent_rows),
                            max(len(alive_parents) - 1, 0))
            found = (parent_rows >= 0) & (alive_parents[at] == parent_rows if len(alive_parents)
                                          else np.zeros(len(rows), dtype=bool))
            parent_index = np.where(found, at, -1).astype(np.int64)
        statuses: tuple[Status, ...] = ()
        if layer is Layer.TARGET:
            every = mirror.statuses(layer.table, self._t)
            statuses = tuple(every[r] or Status.DETECTED for r in rows.tolist())
        return LayerNodes(
            layer=layer, t=self._t, positions=_readonly(cols.position.values[rows]),
            t_created=_readonly(cols.times.values[rows, 0]),
            parent_index=_readonly(parent_index), statuses=statuses, _mirror=mirror,
            _rows=_readonly(rows),
        )

    def alive(self, node_id: str) -> bool:
        """Whether the node exists and is not pruned (at this view's time)."""
        try:
            return self._mirror.alive(node_id, self._t)
        except UnknownNodeError:
            return False

    def status(self, target_id: str) -> Status:
        """A target's status at this view's time."""
        status = self._mirror.status(target_id, self._t)
        if status is None:
            raise UnknownNodeError(f"{target_id!r} is not a target of this mission (at this time)")
        return status

    def parent_of(self, node_id: str) -> str | None:
        return self._mirror.parent_of(node_id)

    def table_of(self, node_id: str) -> str:
        return self._mirror.locate(node_id)[0]

    def targets(self, status: Status | None = None) -> list[str]:
        """Ids of the targets alive at this view's time (or with ``status``, pruned included)."""
        table = Layer.TARGET.table
        ids = self._mirror.nodes[table].ids
        every = self._mirror.statuses(table, self._t)
        if status is None:
            return [i for i, s in zip(ids, every, strict=True)
                    if s is not None and s is not Status.PRUNED]
        return [i for i, s in zip(ids, every, strict=True) if s is status]

    def stats(self) -> dict[Layer, LayerStats]:
        """Order (cumulative and union) and size of each layer at this view's time."""
        return layer_stats(self._mirror, self._t)

    def events(self, *, phase: Phase | None = None, kind: str | None = None) -> pa.Table:
        """The mission's events up to this view's time (of one ``phase`` and/or ``kind``), as
        an Arrow table ordered by (t, id): columns id, t, phase, kind, target, detail (JSON)."""
        return self._mirror.events.table(t=self._t, phase=phase, kind=kind)
