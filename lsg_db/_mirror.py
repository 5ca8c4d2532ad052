"""The in-memory mirror of a mission's graph, and the local graphs served from it.

Planning over the engine with Cypher per hop costs milliseconds; over this mirror it costs
microseconds. The mirror holds, per node table, the columns planning and time
travel need (id, label, parent, position, lifetime, class, status) in growable numpy buffers, and
per layer the edges of each local graph. It is rebuilt in bulk from Arrow on open and updated by
every commit. :class:`LocalGraph` objects are built on demand and cached until their graph changes.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
from scipy import sparse

from ._catalogue import Catalogue, NodeTable
from ._derived import DerivedCache, new_token
from ._engine import Engine
from ._errors import UnknownNodeError, ValidationError
from ._events import EventLog, MissionEvent
from ._model import AGENT_TABLE, EdgeKind, Layer, Status

__all__ = ["MIRROR_COLUMNS", "LocalGraph", "Mirror", "mirror_columns"]

FloatArray = npt.NDArray[np.float64]
#: The columns the mirror keeps (schema column -> mirror field), where a table has them.
MIRROR_COLUMNS: Mapping[str, str] = {
    "id": "id", "label": "label", "parent": "parent", "t_created": "t_created",
    "t_removed": "t_removed", "position": "position", "pose": "pose", "class": "cls",
    "status": "status", "t_inspected": "t_inspected",
}
_KIND_CODES = {EdgeKind.SYMBOLIC: 0, EdgeKind.WEIGHTED: 1, EdgeKind.TRAVERSAL: 2}
_KINDS = tuple(_KIND_CODES)
_NO_ORIENTATION = (math.nan, math.nan, math.nan, math.nan)
_PAST_GRAPHS = 4096  # local graphs as of past times kept for repeated time-travel reads


class _Floats:
    """A growable float64 buffer of rows of width ``k`` with amortised O(1) append."""

    __slots__ = ("_buf", "n")

    def __init__(self, k: int, initial: FloatArray | None = None) -> None:
        data = np.empty((0, k)) if initial is None else np.asarray(initial, dtype=np.float64)
        data = data.reshape(-1, k)
        self.n = len(data)
        self._buf = np.empty((max(16, 2 * self.n), k))
        self._buf[: self.n] = data

    def append(self, row: Any) -> None:
        if self.n == len(self._buf):
            grown = np.empty((2 * len(self._buf), self._buf.shape[1]))
            grown[: self.n] = self._buf[: self.n]
            self._buf = grown
        self._buf[self.n] = row
        self.n += 1

    def extend(self, rows: FloatArray) -> None:
        rows = np.asarray(rows, dtype=np.float64).reshape(-1, self._buf.shape[1])
        need = self.n + len(rows)
        if need > len(self._buf):
            grown = np.empty((max(need, 2 * len(self._buf)), self._buf.shape[1]))
            grown[: self.n] = self._buf[: self.n]
            self._buf = grown
        self._buf[self.n : need] = rows
        self.n = need

    @property
    def values(self) -> FloatArray:
        """The filled rows (a view: do not keep it across appends)."""
        return self._buf[: self.n]

    def __getitem__(self, i: Any) -> Any:
        return self._buf[: self.n][i]

    def __setitem__(self, i: Any, value: Any) -> None:
        self._buf[i] = value


class _NodeCols:
    """Columns of one node table."""

    def __init__(self, table: str) -> None:
        self.table = table
        self.ids: list[str] = []
        self.labels: list[str] = []
        self.parents: list[str | None] = []
        self.cls: list[str | None] = []
        self.status: list[str | None] = []
        self.position = _Floats(3)
        self.orientation = _Floats(4)  # qx, qy, qz, qw of Agent and Pose nodes; NaN otherwise
        self.times = _Floats(3)  # t_created, t_removed (nan: alive), t_inspected (nan: never)

    def __len__(self) -> int:
        return len(self.ids)


class _EdgeCols:
    """Edges of one layer; ``u`` is the FROM end (the parent, for parent-child edges)."""

    def __init__(self) -> None:
        self.u: list[str] = []
        self.v: list[str] = []
        self.kind: list[int] = []
        self.graph: list[str] = []  # parent id of the local graph holding the edge
        self.values = _Floats(2)  # weight (nan: symbolic), t_created

    def __len__(self) -> int:
        return len(self.u)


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


def _alive(times: FloatArray, t: float | None) -> npt.NDArray[np.bool_]:
    removed = times[:, 1]
    if t is None:
        return np.isnan(removed)
    return (times[:, 0] <= t) & (np.isnan(removed) | (t < removed))


def mirror_columns(data: pa.Table) -> pa.Table:
    """The columns of node rows (named as in the schema) that the mirror keeps, by field."""
    return pa.table({field: data.column(column) for column, field in MIRROR_COLUMNS.items()
                     if column in data.column_names})


class Mirror:
    """The mission's graph in memory. Mutated only by the store's commits."""

    def __init__(self, catalogue: Catalogue) -> None:
        self.catalogue = catalogue
        self.nodes = {table.name: _NodeCols(table.name) for table in catalogue.lsg_tables}
        self.where: dict[str, tuple[str, int]] = {}
        self.children: dict[Layer, _Groups] = {layer: _Groups() for layer in Layer}
        self.edges = {layer: _EdgeCols() for layer in Layer}
        self.graph_edges: dict[Layer, _Groups] = {layer: _Groups() for layer in Layer}
        self._cache: dict[tuple[Layer, str], LocalGraph] = {}  # live graphs, per-graph dropped
        self.token = new_token()  # never reused in this process: the mirror's cache identity
        self.derived = DerivedCache(past_limit=_PAST_GRAPHS)  # incl. local graphs as of a time
        self.events = EventLog()
        self.t_last = 0.0
        self.version = 0  # grows with every change: a key for caches derived from the mirror

    # ----------------------------------------------------------------- lookups
    def locate(self, node_id: str) -> tuple[str, int]:
        try:
            return self.where[node_id]
        except KeyError:
            raise UnknownNodeError(f"no node {node_id!r} in this mission") from None

    def parent_of(self, node_id: str) -> str | None:
        table, row = self.locate(node_id)
        return self.nodes[table].parents[row]

    def alive(self, node_id: str, t: float | None = None) -> bool:
        table, row = self.locate(node_id)
        return bool(_alive(self.nodes[table].times[row : row + 1], t)[0])

    def status(self, node_id: str, t: float | None = None) -> Status | None:
        """A target's status, as of ``t`` (now if None)."""
        table, row = self.locate(node_id)
        cols = self.nodes[table]
        if cols.status[row] is None:
            return None
        if t is None:
            return Status(cols.status[row])
        created, removed, inspected = cols.times[row]
        if not math.isnan(removed) and removed <= t:
            return Status.PRUNED
        if not math.isnan(inspected) and inspected <= t:
            return Status.INSPECTED
        return Status.DETECTED if created <= t else None

    def columns(self, table: str, t: float | None = None
                ) -> tuple[list[str], list[str], list[str | None]]:
        """Ids, labels and parents of a table's nodes alive at ``t`` (now if None)."""
        cols = self.nodes[table]
        keep = np.flatnonzero(_alive(cols.times.values, t)).tolist()
        if len(keep) == len(cols):
            return list(cols.ids), list(cols.labels), list(cols.parents)
        return ([cols.ids[i] for i in keep], [cols.labels[i] for i in keep],
                [cols.parents[i] for i in keep])

    def agent_id(self) -> str | None:
        agents = self.nodes[AGENT_TABLE].ids
        return agents[0] if agents else None

    # ----------------------------------------------------------------- mutation
    def add_node(
        self,
        table: str,
        node_id: str,
        *,
        label: str,
        parent: str | None,
        position: tuple[float, float, float],
        t: float,
        cls: str | None = None,
        status: str | None = None,
        orientation: tuple[float, float, float, float] | None = None,
    ) -> None:
        cols = self.nodes[table]
        self.version += 1
        self.where[node_id] = (table, len(cols))
        if parent is not None:
            layer = Layer.of_table(table)
            self.children[layer].append(parent, len(cols))
            self._cache.pop((layer, parent), None)
        cols.ids.append(node_id)
        cols.labels.append(label)
        cols.parents.append(parent)
        cols.cls.append(cls)
        cols.status.append(status)
        cols.position.append(position)
        cols.orientation.append(orientation if orientation is not None else _NO_ORIENTATION)
        cols.times.append((t, math.nan, math.nan))

    def add_event(self, node_id: str, t: float, event: MissionEvent) -> None:
        self.events.append(node_id, t, event)
        self.version += 1

    def load_events(self, data: pa.Table) -> None:
        """Append mission events given as Arrow columns (id, t, phase, kind, target, detail)."""
        if data.num_rows:
            self.events.load(data)
            self.t_last = max(self.t_last, float(pc.max(data.column("t")).as_py()))
            self.version += 1

    def add_edge(
        self, layer: Layer, u: str, v: str, *, kind: EdgeKind, weight: float | None, t: float,
        graph: str,
    ) -> None:
        cols = self.edges[layer]
        self.version += 1
        self.graph_edges[layer].append(graph, len(cols))
        cols.u.append(u)
        cols.v.append(v)
        cols.kind.append(_KIND_CODES[kind])
        cols.graph.append(graph)
        cols.values.append((math.nan if weight is None else weight, t))
        self._cache.pop((layer, graph), None)

    def set_removed(self, node_id: str, t: float) -> None:
        table, row = self.locate(node_id)
        cols = self.nodes[table]
        cols.times[row, 1] = t
        if cols.status[row] is not None:
            cols.status[row] = Status.PRUNED.value
        self._invalidate_around(table, row)

    def set_inspected(self, node_id: str, t: float) -> None:
        table, row = self.locate(node_id)
        cols = self.nodes[table]
        cols.times[row, 2] = t
        cols.status[row] = Status.INSPECTED.value
        self._invalidate_around(table, row)

    def _invalidate_around(self, table: str, row: int) -> None:
        self.version += 1
        cols = self.nodes[table]
        layer = Layer.of_table(table)
        parent = cols.parents[row]
        if parent is not None:
            self._cache.pop((layer, parent), None)
        below = layer.below if table != AGENT_TABLE else Layer.TARGET
        if below is not None:
            self._cache.pop((below, cols.ids[row]), None)

    def has_edge(self, layer: Layer, graph: str, u: str, v: str) -> bool:
        """Whether the local graph of ``layer`` nested in ``graph`` joins u and v already."""
        cols = self.edges[layer]
        for e in self.graph_edges[layer].get(graph):
            if (cols.u[e] == u and cols.v[e] == v) or (cols.u[e] == v and cols.v[e] == u):
                return True
        return False

    # ----------------------------------------------------------------- local graphs
    def local_graph(self, layer: Layer, parent: str, t: float | None = None) -> LocalGraph:
        """The local graph of ``layer`` nested in ``parent`` (live, or as of time ``t``)."""
        if t is None:
            cached = self._cache.get((layer, parent))
            if cached is not None:
                return cached
        else:  # past graphs change only when the mission does: keep recent ones
            return self.derived.get(f"local_graph/{layer.value}/{parent}", self.version, t,
                                    lambda: self._build_local_graph(layer, parent, t))
        graph = self._build_local_graph(layer, parent, None)
        self._cache[(layer, parent)] = graph
        return graph

    def _build_local_graph(self, layer: Layer, parent: str, t: float | None) -> LocalGraph:
        ptable, prow = self.locate(parent)
        if ptable != layer.parent_table:
            raise ValidationError(
                f"{parent!r} is a {ptable} node; {layer.name.title()} graphs nest in "
                f"{layer.parent_table} nodes"
            )
        pcols = self.nodes[ptable]
        if not _alive(pcols.times[prow : prow + 1], t)[0]:
            when = "now" if t is None else f"at t={t:g}"
            raise UnknownNodeError(f"node {parent!r} is not alive {when}")
        cols = self.nodes[layer.table]
        rows = np.asarray(self.children[layer].get(parent), dtype=np.int64)
        if len(rows):
            rows = rows[_alive(cols.times[rows], t)]
        ids = (parent, *(cols.ids[r] for r in rows))
        labels = (pcols.labels[prow], *(cols.labels[r] for r in rows))
        positions = np.empty((len(ids), 3))
        positions[0] = pcols.position[prow]
        positions[1:] = cols.position[rows]
        positions.flags.writeable = False
        orientations = np.empty((len(ids), 4))
        orientations[0] = pcols.orientation[prow]
        orientations[1:] = cols.orientation[rows]
        orientations.flags.writeable = False
        index = {node_id: i for i, node_id in enumerate(ids)}
        ecols = self.edges[layer]
        pairs: list[tuple[int, int]] = []
        kinds: list[EdgeKind] = []
        weights: list[float] = []
        for e in self.graph_edges[layer].get(parent):
            i = index.get(ecols.u[e])
            j = index.get(ecols.v[e])
            if i is None or j is None:
                continue
            w, created = ecols.values[e]
            if t is not None and created > t:
                continue
            pairs.append((i, j))
            kinds.append(_KINDS[ecols.kind[e]])
            weights.append(w)
        edge_index = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        edge_weight = np.asarray(weights, dtype=np.float64)
        edge_index.flags.writeable = False
        edge_weight.flags.writeable = False
        graph = LocalGraph(
            layer=layer,
            parent=parent,
            ids=ids,
            labels=labels,
            positions=positions,
            orientations=orientations,
            edge_index=edge_index,
            edge_kind=tuple(kinds),
            edge_weight=edge_weight,
            t=t,
            index=index,
        )
        return graph

    # ----------------------------------------------------------------- bulk
    @classmethod
    def from_engine(cls, engine: Engine, catalogue: Catalogue) -> Mirror:
        """Rebuild the mirror from the database in bulk (one Arrow scan per table)."""
        mirror = cls(catalogue)
        for table in catalogue.lsg_tables:
            mirror._load_nodes(table, engine)
        for layer in Layer:
            mirror._load_edges(layer, engine)
        events = catalogue.events
        if events is not None:
            mirror.load_events(engine.arrow(
                f"MATCH (e:{events.name}) RETURN "
                + ", ".join(f"e.{c} AS {c}" for c in events.names),
                context="loading mission events",
            ))
        return mirror

    def _load_nodes(self, table: NodeTable, engine: Engine) -> None:
        fields = ", ".join(f"n.{column} AS {field}" for column, field in MIRROR_COLUMNS.items()
                           if table.has(column))
        data = engine.arrow(f"MATCH (n:{table.name}) RETURN {fields}",
                            context=f"loading {table.name} nodes")
        self.load_node_columns(table.name, data)

    def load_node_columns(self, table: str, data: pa.Table) -> None:
        """Append rows given as Arrow columns (id, label, parent, t_created, t_removed,
        position, and cls / status / t_inspected where the table has them)."""
        cols = self.nodes[table]
        start = len(cols)
        ids = data.column("id").to_pylist()
        n = len(ids)
        if n == 0:
            return
        cols.ids.extend(ids)
        cols.labels.extend(data.column("label").to_pylist())
        parents = data.column("parent").to_pylist()
        cols.parents.extend(parents)
        names = data.column_names
        for name, target in (("cls", cols.cls), ("status", cols.status)):
            target.extend(data.column(name).to_pylist() if name in names else [None] * n)
        pos = data.column("position").combine_chunks().flatten().to_numpy(zero_copy_only=False)
        cols.position.extend(pos.reshape(n, 3))
        if "pose" in names:
            pose = data.column("pose").combine_chunks().flatten().to_numpy(zero_copy_only=False)
            cols.orientation.extend(pose.reshape(n, 7)[:, 3:])
        else:
            cols.orientation.extend(np.full((n, 4), np.nan))

        def floats(name: str) -> FloatArray:
            if name not in names:
                return np.full(n, np.nan)
            return np.asarray(
                data.column(name).to_numpy(zero_copy_only=False), dtype=np.float64
            )

        times = np.column_stack([floats("t_created"), floats("t_removed"), floats("t_inspected")])
        cols.times.extend(times)
        rows = zip(itertools.repeat(table), range(start, start + n))
        self.where.update(zip(ids, rows, strict=True))
        if table != AGENT_TABLE:
            self.children[Layer.of_table(table)].extend(
                data.column("parent").combine_chunks(), start)
        if n:
            self.t_last = max(self.t_last, float(np.nanmax(times[:, :3])))
        self._cache.clear()
        self.version += 1

    def _load_edges(self, layer: Layer, engine: Engine) -> None:
        data = engine.arrow(
            f"MATCH (a)-[e:{layer.edge_table}]->(b) RETURN a.id AS u, b.id AS v, "
            f"e.kind AS kind, e.weight AS weight, e.t_created AS t_created",
            context=f"loading {layer.edge_table} edges",
        )
        self.load_edge_columns(layer, data)

    def load_edge_columns(self, layer: Layer, data: pa.Table) -> None:
        """Append edges given as Arrow columns u, v, kind, weight, t_created."""
        n = data.num_rows
        if n == 0:
            return
        u = data.column("u").combine_chunks()
        v = data.column("v").combine_chunks()
        # The local graph of an edge: u itself when u is v's parent, else u's parent.
        all_ids, all_parents = self._id_parent_arrays(layer)
        parent_u = all_parents.take(pc.index_in(u, value_set=all_ids))
        parent_v = all_parents.take(pc.index_in(v, value_set=all_ids))
        graph = pc.if_else(pc.fill_null(pc.equal(parent_v, u), False), u, parent_u)
        if graph.null_count:
            bad = pc.filter(u, pc.is_null(graph))[0].as_py()
            raise ValidationError(f"{layer.edge_table} edge from {bad!r} is in no local graph")
        codes = {k.value: c for k, c in _KIND_CODES.items()}
        cols = self.edges[layer]
        start = len(cols)
        cols.u.extend(u.to_pylist())
        cols.v.extend(v.to_pylist())
        cols.kind.extend(codes[k] for k in data.column("kind").to_pylist())
        cols.graph.extend(graph.to_pylist())
        weights = np.asarray(data.column("weight").to_numpy(zero_copy_only=False), dtype=float)
        created = np.asarray(data.column("t_created").to_numpy(zero_copy_only=False), dtype=float)
        cols.values.extend(np.column_stack([weights, created]))
        self.graph_edges[layer].extend(graph, start)
        self.t_last = max(self.t_last, float(np.nanmax(created)))
        self._cache.clear()
        self.version += 1

    def _id_parent_arrays(self, layer: Layer) -> tuple[pa.Array, pa.Array]:
        """Ids and parents of the tables an edge of ``layer`` can touch, as Arrow arrays."""
        ids: list[str] = []
        parents: list[str | None] = []
        for table in (layer.parent_table, layer.table):
            ids += self.nodes[table].ids
            parents += self.nodes[table].parents
        return pa.array(ids, pa.string()), pa.array(parents, pa.string())


class _Groups:
    """Row numbers grouped by key (a parent id): a bulk-built CSR part plus appended rows.

    Bulk loads of hundreds of thousands of rows stay numpy arrays (no per-group Python lists);
    commits append to small per-key lists.
    """

    __slots__ = ("_extra", "_index", "_offsets", "_rows")

    def __init__(self) -> None:
        self._index: dict[str, int] = {}
        self._rows = np.empty(0, dtype=np.int64)
        self._offsets = np.zeros(1, dtype=np.int64)
        self._extra: dict[str, list[int]] = {}

    def get(self, key: str) -> Sequence[int] | npt.NDArray[np.int64]:
        i = self._index.get(key)
        extra = self._extra.get(key)
        if i is None:
            return extra if extra is not None else ()
        base = self._rows[self._offsets[i] : self._offsets[i + 1]]
        return base if extra is None else np.concatenate([base, extra])

    def keys(self) -> set[str]:
        return set(self._index) | set(self._extra)

    def append(self, key: str, row: int) -> None:
        self._extra.setdefault(key, []).append(row)

    def extend(self, keys: pa.Array, start: int) -> None:
        """Add ``start + i`` under ``keys[i]`` for every i."""
        if keys.null_count:
            raise ValidationError("a node or edge without its local graph's parent")
        encoded = pc.dictionary_encode(keys)
        codes = encoded.indices.to_numpy(zero_copy_only=False)
        names = encoded.dictionary.to_pylist()
        order = np.argsort(codes, kind="stable")
        counts = np.bincount(codes, minlength=len(names))
        if not self._index and not self._extra:
            self._index = dict(zip(names, range(len(names)), strict=True))
            self._rows = (order + start).astype(np.int64)
            self._offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
            return
        offsets = np.concatenate([[0], np.cumsum(counts)])
        rows = (order + start).tolist()
        for k, name in enumerate(names):
            self._extra.setdefault(name, []).extend(rows[offsets[k] : offsets[k + 1]])
