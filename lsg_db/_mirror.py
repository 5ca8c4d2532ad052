"""The in-memory mirror of a mission's graph, and the local graphs served from it.

Planning over the engine with Cypher per hop costs milliseconds; over this mirror it costs
microseconds. The mirror holds, per node table, the columns planning and time travel need (id,
label, parent, position, lifetime, class, status) in contiguous numpy buffers (see
``_mirror_columns``: integer codes, parent rows, no Python object per cell but the id), and per
layer the edges of each local graph as node codes grouped by their graph's parent row. It is
rebuilt in bulk on open (one Arrow scan per node table and per edge pair, joined on the engine's
internal node offsets, not on id strings) and updated by every commit. :class:`LocalGraph`
objects are built on demand and cached until their graph changes.
"""

from __future__ import annotations

import ctypes
import functools
import math
import sys
import threading
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

from ._catalogue import Catalogue, NodeTable
from ._derived import DerivedCache, new_token
from ._engine import Engine
from ._errors import UnknownNodeError, ValidationError, engine_error
from ._events import EventLog, MissionEvent
from ._local_graph import LocalGraph, LocalGraphs
from ._mirror_columns import (
    ROW_BITS,
    ROW_MASK,
    Counts,
    EdgeCols,
    Groups,
    IdCodes,
    IdIndex,
    NodeCols,
    kinds_to_codes,
)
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


def _alive(times: FloatArray, t: float | None) -> npt.NDArray[np.bool_]:
    removed = times[:, 1]
    if t is None:
        return np.isnan(removed)
    return (times[:, 0] <= t) & (np.isnan(removed) | (t < removed))


def mirror_columns(data: pa.Table) -> pa.Table:
    """The columns of node rows (named as in the schema) that the mirror keeps, by field."""
    return pa.table({field: data.column(column) for column, field in MIRROR_COLUMNS.items()
                     if column in data.column_names})


def _floats(data: pa.Table, name: str, n: int) -> FloatArray:
    if name not in data.column_names:
        return np.full(n, np.nan)
    return np.asarray(data.column(name).to_numpy(zero_copy_only=False), dtype=np.float64)


def _flat(data: pa.Table, name: str, width: int) -> FloatArray:
    column = data.column(name).combine_chunks()
    flat = np.asarray(column.flatten().to_numpy(zero_copy_only=False), dtype=np.float64)
    return flat.reshape(len(column), width)


class _Connection(Protocol):
    """What a bulk scan runs on: :class:`Engine` or one of its :class:`Reader` connections."""

    @property
    def lock(self) -> threading.RLock: ...

    def execute(self, query: str, *, context: str) -> Any: ...


def _scan(engine: _Connection, query: str, *, context: str) -> pa.Table:
    """Rows of a read-only bulk scan as Arrow; the engine's result is closed here, on the
    thread that ran it, so no open result is left for the garbage collector to close on
    another thread while the next scan runs (see :meth:`Mirror.from_engine`).

    ladybug's native collector (``Connection.query_as_arrow``) costs about 20% less CPU, but
    ladybug 0.22 loses nulls there (a null comes back as 0.0 or ``''``): not used.
    """
    with engine.lock:
        result = engine.execute(query, context=context)
        try:
            table: pa.Table = result.get_as_arrow()
        except RuntimeError as exc:
            raise engine_error(exc, context=context) from exc
        finally:
            result.close()
    return table


def _returns(var: str, fields: Mapping[str, str]) -> str:
    """``var.column AS field`` for each field."""
    return ", ".join(f"{var}.{column} AS {field}" for column, field in fields.items())


def _sorting_order(offsets: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """The permutation that sorts distinct non-negative ``offsets``: a scatter when they are
    dense (a table's node offsets, without gaps but for deletions), else an argsort."""
    n = len(offsets)
    if not n:
        return np.empty(0, dtype=np.int64)
    top = int(offsets.max()) + 1
    if offsets.min() < 0 or top > 2 * n:
        return np.argsort(offsets, kind="stable")
    at = np.full(top, -1, dtype=np.int64)
    at[offsets] = np.arange(n, dtype=np.int64)
    order = at[at >= 0]
    if len(order) != n:  # repeated offsets: not a table's
        return np.argsort(offsets, kind="stable")
    return order


@functools.cache
def _layers_between(table: str, layer: Layer) -> tuple[Layer, ...] | None:
    """The layers from the one whose graphs nest in ``table``'s nodes down to ``layer``
    (None: ``layer``'s nodes do not nest in ``table``'s)."""
    chain: list[Layer] = []
    step: Layer | None = layer
    while step is not None:
        chain.append(step)
        if step.parent_table == table:
            return tuple(reversed(chain))
        step = None if step is Layer.TARGET else Layer.of_table(step.parent_table)
    return None


def _release_freed_memory() -> None:
    """Hand the memory freed during a rebuild (the engine's Arrow results, temporaries) back
    to the operating system: glibc keeps freed blocks in its heap otherwise, about 200 bytes
    per node after a bulk rebuild. A no-op where the C library has no ``malloc_trim``."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None)
    except OSError:  # pragma: no cover  (a static or exotic C runtime)
        return
    trim = getattr(libc, "malloc_trim", None)
    if trim is not None:  # glibc; musl has none
        trim(0)


class Mirror:
    """The mission's graph in memory. Mutated only by the store's commits."""

    def __init__(self, catalogue: Catalogue) -> None:
        self.catalogue = catalogue
        tables = [table.name for table in catalogue.lsg_tables]
        self.tables = tuple(tables)
        self._codes = IdCodes(self._id_of)  # id -> table number << 32 | row
        self.where = IdIndex(self._codes, self.tables)
        self.nodes: dict[str, NodeCols] = {}
        for number, table in enumerate(catalogue.lsg_tables):
            layer = None if table.name == AGENT_TABLE else Layer.of_table(table.name)
            parent = None if layer is None else self.nodes[layer.parent_table]
            self.nodes[table.name] = NodeCols(table.name, number, parent,
                                              oriented=table.has("pose"))
        #: each layer's own node table (``nodes[layer.table]``, without the name's lookup)
        self.layer_cols = {layer: self.nodes[layer.table] for layer in Layer}
        self.children = {layer: Groups(functools.partial(self._row_in, layer.parent_table))
                         for layer in Layer}
        #: per layer, parent row -> how many of its children were ever removed (a scoped read
        #: tests its rows' liveness only under parents that have some)
        self.removed_children = {layer: Counts() for layer in Layer}
        self._below = {layer: (self.children[layer], self.layer_cols[layer],
                               self.removed_children[layer]) for layer in Layer}  # one lookup
        self.edges = {layer: EdgeCols(self._id_of, self.arrow_ids) for layer in Layer}
        self.graph_edges = {layer: Groups(functools.partial(self._row_in, layer.parent_table))
                            for layer in Layer}
        self._cache: dict[tuple[Layer, str], LocalGraph] = {}  # live graphs, per-graph dropped
        self.token = new_token()  # never reused in this process: the mirror's cache identity
        self.derived = DerivedCache(past_limit=_PAST_GRAPHS)  # incl. local graphs as of a time
        self.events = EventLog()
        self.t_last = 0.0
        self.version = 0  # grows with every change: a key for caches derived from the mirror

    # ----------------------------------------------------------------- lookups
    def locate(self, node_id: str) -> tuple[str, int]:
        try:
            code = self._codes[node_id]
        except KeyError:
            raise UnknownNodeError(f"no node {node_id!r} in this mission") from None
        return self.tables[code >> ROW_BITS], code & ROW_MASK

    def _id_of(self, code: int) -> str:
        return self.nodes[self.tables[code >> ROW_BITS]].ids[code & ROW_MASK]

    def arrow_ids(self, codes: npt.NDArray[np.int64]) -> pa.Array:
        """The ids of nodes given by code, as an Arrow string array."""
        if not len(codes):
            return pa.array([], pa.string())
        numbers = codes >> ROW_BITS
        used = np.unique(numbers).tolist()
        if len(used) == 1:
            return self.nodes[self.tables[used[0]]].arrow_ids().take(pa.array(codes & ROW_MASK))
        arrays = [self.nodes[self.tables[k]].arrow_ids() for k in used]
        bases = np.zeros(len(self.tables), dtype=np.int64)
        bases[used] = np.concatenate([[0], np.cumsum([len(a) for a in arrays])[:-1]])
        return pa.concat_arrays(arrays).take(pa.array(bases[numbers] + (codes & ROW_MASK)))

    def _row_in(self, table: str, node_id: str) -> int | None:
        """Row of ``node_id`` if it is a node of ``table``."""
        code = self._codes.get(node_id)
        if code is None or self.tables[code >> ROW_BITS] != table:
            return None
        return code & ROW_MASK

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
        status = cols.status[row]
        if status is None:
            return None
        if t is None:
            return Status(status)
        created, removed, inspected = cols.times[row].tolist()
        if not math.isnan(removed) and removed <= t:
            return Status.PRUNED
        if not math.isnan(inspected) and inspected <= t:
            return Status.INSPECTED
        return Status.DETECTED if created <= t else None

    def statuses(self, table: str, t: float | None = None) -> list[Status | None]:
        """The status of every node of ``table`` as of ``t`` (None: not a target or not yet
        created), in row order: :meth:`status` for the whole table at once."""
        cols = self.nodes[table]
        if t is None:
            return [None if s is None else Status(s) for s in cols.status.tolist()]
        times = cols.times.values
        created, removed, inspected = times[:, 0], times[:, 1], times[:, 2]
        has = cols.status.codes.values != 0
        pruned = ~np.isnan(removed) & (removed <= t)
        done = ~np.isnan(inspected) & (inspected <= t)
        out: list[Status | None] = []
        for h, p, d, c in zip(has.tolist(), pruned.tolist(), done.tolist(),
                              (created <= t).tolist(), strict=True):
            out.append(None if not h else Status.PRUNED if p else Status.INSPECTED if d
                       else Status.DETECTED if c else None)
        return out

    def alive_rows(self, table: str, t: float | None = None) -> npt.NDArray[np.int64]:
        """Rows of ``table`` alive at ``t`` (now if None), ascending."""
        return np.flatnonzero(_alive(self.nodes[table].times.values, t)).astype(np.int64)

    def columns(self, table: str, t: float | None = None
                ) -> tuple[list[str], list[str], list[str | None]]:
        """Ids, labels and parents of a table's nodes alive at ``t`` (now if None)."""
        cols = self.nodes[table]
        keep = self.alive_rows(table, t)
        if len(keep) == len(cols):
            return list(cols.ids), cols.labels.tolist(), cols.parents.tolist()
        ids = cols.ids
        return [ids[i] for i in keep.tolist()], cols.labels.take(keep), cols.parents.take(keep)

    def agent_id(self) -> str | None:
        agents = self.nodes[AGENT_TABLE].ids
        return agents[0] if agents else None

    @property
    def nbytes(self) -> int:
        """Bytes in the mirror's numpy buffers and pointer lists (not the id strings, the id
        index or the engine)."""
        return (sum(c.nbytes for c in self.nodes.values())
                + sum(e.nbytes for e in self.edges.values())
                + sum(g.nbytes for g in (*self.children.values(), *self.graph_edges.values()))
                + sum(c.nbytes for c in self.removed_children.values()))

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
        row = len(cols)
        self._codes[node_id] = cols.number << ROW_BITS | row
        cols.ids.append(node_id)
        cols.labels.append(label)
        parent_row = -1
        if parent is not None:
            layer = Layer.of_table(table)
            found = self._row_in(layer.parent_table, parent)
            if found is None:
                cols.parents.pending[row] = parent
            else:
                parent_row = found
                self.children[layer].append(found, row)
            self._cache.pop((layer, parent), None)
        cols.parents.rows.append(parent_row)
        cols.cls.append(cls)
        cols.status.append(status)
        cols.position.append(position)
        if cols.orientation is not None:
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
        grow = self._row_in(layer.parent_table, graph)
        if grow is None:
            raise ValidationError(f"{layer.edge_table} edge {u!r} -> {v!r}: its local graph's "
                                  f"parent {graph!r} is no {layer.parent_table} node")
        cols = self.edges[layer]
        self.version += 1
        self.graph_edges[layer].append(grow, len(cols))
        cols.u.codes.append(self._codes[u])
        cols.v.codes.append(self._codes[v])
        cols.kind.append(_KIND_CODES[kind])
        cols.graph.append(grow)
        cols.values.append((math.nan if weight is None else weight, t))
        self._cache.pop((layer, graph), None)

    def set_removed(self, node_id: str, t: float) -> None:
        table, row = self.locate(node_id)
        cols = self.nodes[table]
        if table != AGENT_TABLE and math.isnan(cols.times[row, 1]):
            self.removed_children[Layer.of_table(table)].add_one(int(cols.parents.rows[row]))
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
        cu, cv = self._codes.get(u), self._codes.get(v)
        if cu is None or cv is None:
            return False
        cols = self.edges[layer]
        rows = self.graph_edges[layer].get(graph)
        eu, ev = cols.u.codes.values[rows], cols.v.codes.values[rows]
        return bool(np.any(((eu == cu) & (ev == cv)) | ((eu == cv) & (ev == cu))))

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
        rows = self.children[layer].get(prow)
        if len(rows):
            rows = rows[_alive(cols.times.values[rows], t)]
        all_ids = cols.ids
        ids = (parent, *(all_ids[r] for r in rows.tolist()))
        labels = (pcols.labels[prow], *cols.labels.take(rows))
        positions = np.empty((len(ids), 3))
        positions[0] = pcols.position[prow]
        positions[1:] = cols.position.values[rows]
        positions.flags.writeable = False
        orientations = np.empty((len(ids), 4))
        orientations[0] = pcols.orientations(np.asarray([prow]))[0]
        orientations[1:] = cols.orientations(rows)
        orientations.flags.writeable = False
        # edges: node codes -> indices in this graph (0: the parent, 1..: the children)
        codes = np.empty(len(ids), dtype=np.int64)
        codes[0] = pcols.number << ROW_BITS | prow
        codes[1:] = cols.number << ROW_BITS | rows
        order = np.argsort(codes)
        ordered = codes[order]
        ecols = self.edges[layer]
        erows = self.graph_edges[layer].get(prow)
        eu = ecols.u.codes.values[erows]
        ev = ecols.v.codes.values[erows]
        iu = np.minimum(np.searchsorted(ordered, eu), len(ordered) - 1)
        iv = np.minimum(np.searchsorted(ordered, ev), len(ordered) - 1)
        keep = (ordered[iu] == eu) & (ordered[iv] == ev)
        values = ecols.values.values[erows]
        if t is not None:
            keep &= values[:, 1] <= t
        edge_index = np.column_stack([order[iu[keep]], order[iv[keep]]]).astype(np.int64)
        edge_weight = np.ascontiguousarray(values[keep, 0])
        edge_index.flags.writeable = False
        edge_weight.flags.writeable = False
        return LocalGraph(
            layer=layer,
            parent=parent,
            ids=ids,
            labels=labels,
            positions=positions,
            orientations=orientations,
            edge_index=edge_index,
            edge_kind=tuple(_KINDS[k] for k in ecols.kind.values[erows][keep].tolist()),
            edge_weight=edge_weight,
            t=t,
            index={node_id: i for i, node_id in enumerate(ids)},
        )

    # ----------------------------------------------------------------- bulk
    @classmethod
    def from_engine(cls, engine: Engine, catalogue: Catalogue) -> Mirror:
        """Rebuild the mirror from the database in bulk: one Arrow scan per node table (in
        the engine's insertion order, so rows keep their creation order) and one per edge
        pair, whose ends come back as the engine's node offsets, mapped to rows with numpy.

        The scans run on two worker threads, each on its own connection (the leaf table's,
        the largest, on a side connection; the others in order on the main one), all queued
        at once: the engine converts two results to Arrow at a time (it releases the GIL)
        while this thread loads the results in order, parents before children, nodes before
        edges."""
        mirror = cls(catalogue)
        offsets: dict[str, npt.NDArray[np.int64]] = {}
        steps: list[tuple[bool, Callable[[_Connection], pa.Table], Callable[[pa.Table], None]]] = []
        for table in catalogue.lsg_tables:
            fields = _returns("n", {column: field for column, field in MIRROR_COLUMNS.items()
                                    if table.has(column)})

            def nodes(data: pa.Table, table: NodeTable = table) -> None:
                offsets[table.name] = mirror._load_nodes(table, data)

            query = f"MATCH (n:{table.name}) RETURN offset(id(n)) AS _offset, {fields}"
            steps.append((table.name == Layer.FEATURE.table, functools.partial(
                _scan, query=query, context=f"loading {table.name} nodes"), nodes))
        edge_fields = _returns("e", {"kind": "kind", "weight": "weight",
                                     "t_created": "t_created"})
        for layer in reversed(Layer):  # the largest first: its load overlaps the others' scans
            for rule in catalogue.edge_rules(layer):
                src, dst = rule.from_table, rule.to_table

                def edges(data: pa.Table, layer: Layer = layer, src: str = src,
                          dst: str = dst) -> None:
                    mirror._load_edges(layer, src, dst, data, offsets)

                query = (f"MATCH (a:{src})-[e:{layer.edge_table}]->(b:{dst}) RETURN "
                         f"offset(id(a)) AS u, offset(id(b)) AS v, {edge_fields}")
                steps.append((False, functools.partial(
                    _scan, query=query, context=f"loading {layer.edge_table} edges {src} -> "
                    f"{dst}"), edges))
        events = catalogue.events
        if events is not None:  # through Engine.arrow: few rows, nullable columns
            query = (f"MATCH (e:{events.name}) RETURN "
                     + ", ".join(f"e.{c} AS {c}" for c in events.names))
            def event_rows(_: _Connection, query: str = query) -> pa.Table:
                return engine.arrow(query, context="loading mission events")

            steps.append((False, event_rows, mirror.load_events))
        with engine.reader() as side, \
                ThreadPoolExecutor(max_workers=1, thread_name_prefix="lsg-mirror-scan") as main, \
                ThreadPoolExecutor(max_workers=1, thread_name_prefix="lsg-mirror-side") as other:
            futures = deque(other.submit(scan, side) if beside else main.submit(scan, engine)
                            for beside, scan, _ in steps)
            try:
                for _, _, load in steps:
                    data = futures.popleft().result()  # no reference left to a loaded result
                    load(data)
                    del data
            finally:  # on an error, run no more scans (the with waits for the running ones)
                for future in futures:
                    future.cancel()
                futures.clear()
        _release_freed_memory()
        return mirror

    def _load_nodes(self, table: NodeTable, data: pa.Table) -> npt.NDArray[np.int64]:
        """Load a table's scanned rows; returns the engine's offsets of its rows (ascending)."""
        offsets = np.asarray(data.column("_offset").to_numpy(zero_copy_only=False),
                             dtype=np.int64)
        order = None
        if len(offsets) and np.any(offsets[1:] < offsets[:-1]):  # a parallel scan's order
            starts = np.flatnonzero(np.diff(offsets) != 1) + 1
            if len(starts) < 4096:  # a few runs of consecutive offsets (one per morsel):
                bounds = np.concatenate([[0], starts, [len(offsets)]])  # put them in order,
                runs = np.argsort(offsets[bounds[:-1]])  # a zero-copy slice each
                data = pa.concat_tables([data.slice(bounds[r], bounds[r + 1] - bounds[r])
                                         for r in runs.tolist()])
                offsets = np.concatenate([offsets[bounds[r] : bounds[r + 1]]
                                          for r in runs.tolist()])
            if np.any(offsets[1:] < offsets[:-1]):
                order = _sorting_order(offsets)
                offsets = offsets[order]
        self.load_node_columns(table.name, data.drop_columns(["_offset"]), order=order)
        return offsets

    def load_node_columns(self, table: str, data: pa.Table, *,
                          order: npt.NDArray[np.int64] | None = None) -> None:
        """Append rows given as Arrow columns (id, label, parent, t_created, t_removed,
        position, and cls / status / t_inspected / pose where the table has them), taken in
        ``order`` (row numbers of ``data``) if given."""
        cols = self.nodes[table]
        n = data.num_rows
        if n == 0:
            return
        if order is not None:  # one take in Arrow, then every column is in row order
            data = data.take(pa.array(order))
        start = len(cols)
        names = data.column_names
        # the Arrow ids are kept for the tables whose ids children look up on load (a leaf
        # table's would cost ~40 bytes a node more; it is made again when asked for): only
        # those are combined into one array, a copy
        is_parent = any(layer.parent_table == table for layer in Layer)
        arrow_ids = None
        if start == 0 and is_parent:
            arrow_ids = data.column("id").combine_chunks()
            if isinstance(arrow_ids, pa.ChunkedArray):  # pragma: no cover  (old pyarrow)
                arrow_ids = pa.concat_arrays(arrow_ids.chunks)
            ids = arrow_ids.to_pylist()
        else:
            ids = data.column("id").to_pylist()
        base = cols.number << ROW_BITS
        cols.ids.extend(ids)
        cols.set_arrow_ids(arrow_ids)
        self._codes.extend(ids, np.arange(base + start, base + start + n, dtype=np.int64))
        cols.labels.extend_arrow(data.column("label"), n)
        cols.cls.extend_arrow(data.column("cls") if "cls" in names else None, n)
        cols.status.extend_arrow(data.column("status") if "status" in names else None, n)
        cols.position.extend(_flat(data, "position", 3))
        if cols.orientation is not None:
            cols.orientation.extend(_flat(data, "pose", 7)[:, 3:] if "pose" in names
                                    else np.full((n, 4), np.nan))
        times = np.column_stack([_floats(data, "t_created", n), _floats(data, "t_removed", n),
                                 _floats(data, "t_inspected", n)])
        cols.times.extend(times)
        parents = data.column("parent") if "parent" in names else pa.nulls(n, pa.string())
        if table == AGENT_TABLE:
            cols.parents.rows.extend(np.full(n, -1))
        else:
            layer = Layer.of_table(table)
            pcols = self.nodes[layer.parent_table]
            found = pc.index_in(parents, value_set=pcols.arrow_ids())
            rows = np.asarray(found.fill_null(-1).to_numpy(zero_copy_only=False),
                              dtype=np.int64)
            cols.parents.rows.extend(rows)
            missing = np.flatnonzero(rows < 0)
            if len(missing):
                named = parents.take(pa.array(missing)).to_pylist()
                cols.parents.pending.update(
                    (start + int(i), p) for i, p in zip(missing, named, strict=True)
                    if p is not None)
            self.children[layer].extend(rows, start)
            self.removed_children[layer].add(rows[~np.isnan(times[:, 1])])
        self.t_last = max(self.t_last, float(np.nanmax(times)))
        self.resolve_parents()
        self._cache.clear()
        self.version += 1

    def resolve_parents(self) -> None:
        """Attach children whose parent arrived after them (see :class:`ParentColumn`)."""
        for table, cols in self.nodes.items():
            if table == AGENT_TABLE or not cols.parents.pending:
                continue
            layer = Layer.of_table(table)
            for row, parent in list(cols.parents.pending.items()):
                found = self._row_in(layer.parent_table, parent)
                if found is not None:
                    del cols.parents.pending[row]
                    cols.parents.rows[row] = found
                    self.children[layer].append(found, row)
                    if not math.isnan(cols.times[row, 1]):
                        self.removed_children[layer].add_one(found)

    def _load_edges(self, layer: Layer, src: str, dst: str, data: pa.Table,
                    offsets: Mapping[str, npt.NDArray[np.int64]]) -> None:
        if not data.num_rows:
            return

        def codes(name: str, table: str) -> npt.NDArray[np.int64]:
            known = offsets[table]
            got = np.asarray(data.column(name).to_numpy(zero_copy_only=False), dtype=np.int64)
            if len(known) and known[-1] == len(known) - 1:  # offsets 0..n-1: rows themselves
                rows = got
                bad = bool(np.any((got < 0) | (got >= len(known))))
            else:
                rows = np.minimum(np.searchsorted(known, got), max(len(known) - 1, 0))
                bad = not len(known) or bool(np.any(known[rows] != got))
            if bad:
                raise ValidationError(f"{layer.edge_table} edge {src} -> {dst} ends at a "
                                      f"{table} node the mirror does not hold")
            return self.nodes[table].number << ROW_BITS | rows

        self._add_edges(layer, codes("u", src), codes("v", dst), data)

    def load_edge_columns(self, layer: Layer, data: pa.Table) -> None:
        """Append edges given as Arrow columns u, v (node ids), kind, weight, t_created."""
        if data.num_rows == 0:
            return
        tables = (self.nodes[layer.parent_table], self.nodes[layer.table])
        ids = pa.concat_arrays([t.arrow_ids() for t in tables])
        numbers = np.repeat([t.number << ROW_BITS for t in tables], [len(t) for t in tables])
        rows = np.concatenate([np.arange(len(t), dtype=np.int64) for t in tables])

        def codes(name: str) -> npt.NDArray[np.int64]:
            found = pc.index_in(data.column(name), value_set=ids)
            if found.null_count:
                bad = pc.filter(data.column(name), pc.is_null(found))[0].as_py()
                raise ValidationError(f"{layer.edge_table} edge end {bad!r} is no "
                                      f"{layer.parent_table} or {layer.table} node")
            i = np.asarray(found.to_numpy(zero_copy_only=False), dtype=np.int64)
            out: npt.NDArray[np.int64] = numbers[i] | rows[i]
            return out

        self._add_edges(layer, codes("u"), codes("v"), data)

    def _parent_codes(self, codes: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """Codes of the parents of nodes given by code (-1: none)."""
        out = np.full(len(codes), -1, dtype=np.int64)
        numbers = codes >> ROW_BITS
        for number in np.unique(numbers).tolist():
            table = self.tables[number]
            if table == AGENT_TABLE:
                continue
            pnumber = self.nodes[Layer.of_table(table).parent_table].number
            sel = numbers == number
            prow = self.nodes[table].parents.rows.values[codes[sel] & ROW_MASK]
            out[sel] = np.where(prow >= 0, pnumber << ROW_BITS | prow, -1)
        return out

    def _add_edges(self, layer: Layer, u: npt.NDArray[np.int64], v: npt.NDArray[np.int64],
                   data: pa.Table) -> None:
        # The local graph of an edge: u itself when u is v's parent, else u's parent.
        graph = np.where(self._parent_codes(v) == u, u, self._parent_codes(u))
        pnumber = self.nodes[layer.parent_table].number
        if np.any(graph >> ROW_BITS != pnumber) or np.any(graph < 0):
            bad = int(np.flatnonzero((graph >> ROW_BITS != pnumber) | (graph < 0))[0])
            raise ValidationError(f"{layer.edge_table} edge from {self._id_of(int(u[bad]))!r} "
                                  "is in no local graph")
        cols = self.edges[layer]
        start = len(cols)
        cols.u.codes.extend(u)
        cols.v.codes.extend(v)
        cols.kind.extend(kinds_to_codes(data.column("kind"), [k.value for k in _KINDS],
                                        layer.edge_table))
        grows = graph & ROW_MASK
        cols.graph.extend(grows)
        created = _floats(data, "t_created", data.num_rows)
        cols.values.extend(np.column_stack([_floats(data, "weight", data.num_rows), created]))
        self.graph_edges[layer].extend(grows, start)
        self.t_last = max(self.t_last, float(np.nanmax(created)))
        self._cache.clear()
        self.version += 1

    # =================================================================== batch read accessors
    # Added for cold queries (issue #15): many local graphs of one layer as one set of arrays
    # in a single call, without a LocalGraph or a Python object per node. Read only, built
    # from the same columns as _build_local_graph (children and edges grouped by parent row,
    # alive at t); nothing above this block calls it. The rebuild and commits are unchanged.
    #: From this many graphs on, a batch finds its nodes and edges in one pass over the layer's
    #: columns (see :meth:`local_graphs_of_rows`).
    MANY_GRAPHS = 48

    def local_graphs(self, layer: Layer, parents: Sequence[str], t: float | None = None
                     ) -> LocalGraphs:
        """The local graphs of ``layer`` nested in each of ``parents`` (distinct ids), live
        or as of ``t``, as one :class:`LocalGraphs` batch; the same errors as
        :meth:`local_graph` for a parent of the wrong table or not alive at ``t``."""
        ptable = layer.parent_table
        prows = np.empty(len(parents), dtype=np.int64)
        for k, parent in enumerate(parents):
            table, row = self.locate(parent)
            if table != ptable:
                raise ValidationError(
                    f"{parent!r} is a {table} node; {layer.name.title()} graphs nest in "
                    f"{ptable} nodes"
                )
            prows[k] = row
        return self.local_graphs_of_rows(layer, prows, t)

    def local_graphs_of_rows(self, layer: Layer, prows: npt.NDArray[np.int64],
                             t: float | None = None) -> LocalGraphs:
        """:meth:`local_graphs` for parents given as rows of the layer's parent table (the
        edges are read on first use).

        A batch of many graphs (from :attr:`MANY_GRAPHS` on: every Pose graph of a mission,
        say) finds its children and edges in one vectorised pass over the layer's columns
        (parent row and graph row of every node and edge) instead of one group read per
        graph; both ways give the same batch."""
        prows = np.array(prows, dtype=np.int64)  # a copy: it is made read-only below
        pcols = self.nodes[layer.parent_table]
        cols = self.nodes[layer.table]
        plist = prows.tolist()
        p = len(plist)
        many = p >= self.MANY_GRAPHS
        if many:
            gnum = np.full(len(pcols) + 1, -1, dtype=np.int64)  # parent row -> graph; -1: none
            gnum[prows] = np.arange(p, dtype=np.int64)
            if int(np.count_nonzero(gnum >= 0)) != p:
                raise ValidationError("a batch of local graphs names one parent twice")
        elif len(set(plist)) != p:
            raise ValidationError("a batch of local graphs names one parent twice")
        alive = _alive(pcols.times.values[prows], t)
        if not alive.all():
            dead = pcols.ids[plist[int(np.argmin(alive))]]
            when = "now" if t is None else f"at t={t:g}"
            raise UnknownNodeError(f"node {dead!r} is not alive {when}")
        if many:  # children: rows whose parent row is in the batch, by graph then row
            # (np.take rather than [] on these long arrays: several times faster in numpy 2)
            graph_of_row = np.take(gnum, cols.parents.rows.values)  # row -1 reads the -1
            keep = graph_of_row >= 0
            if len(keep):
                keep &= _alive(cols.times.values, t)
            kids = np.flatnonzero(keep).astype(np.int64, copy=False)
            kid_graph = np.take(graph_of_row, kids)
            if len(kids) and np.any(kid_graph[1:] < kid_graph[:-1]):
                order = np.argsort(kid_graph, kind="stable")  # rows ascend within a graph
                kids, kid_graph = np.take(kids, order), np.take(kid_graph, order)
        else:
            kids_of = self.children[layer]
            kid_parts = [kids_of.get(r) for r in plist]
            lens = [len(x) for x in kid_parts]
            kids = np.concatenate(kid_parts) if p > 1 else kid_parts[0] if p else \
                np.empty(0, dtype=np.int64)
            kid_graph = np.repeat(np.arange(p, dtype=np.int64), lens)
            if len(kids):
                keep = _alive(cols.times.values[kids], t)
                if not keep.all():
                    kids, kid_graph = kids[keep], kid_graph[keep]
        counts = np.bincount(kid_graph, minlength=p) + 1
        start = np.zeros(p + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        n = int(start[-1])
        parent_slots = start[:-1]
        child_rows = np.full(n, -1, dtype=np.int64)
        # child k of the batch (in order) sits at k + (its graph number + 1)
        slots = np.arange(len(kids), dtype=np.int64) + kid_graph + 1
        child_rows[slots] = kids
        at = np.empty(n, dtype=np.int64)  # slot -> row of [children's; parents'] positions
        at[slots] = np.arange(len(kids), dtype=np.int64)
        at[parent_slots] = np.arange(len(kids), len(kids) + p, dtype=np.int64)
        positions = np.take(np.concatenate([np.take(cols.position.values, kids, axis=0),
                                            np.take(pcols.position.values, prows, axis=0)]),
                            at, axis=0)
        for array in (start, positions, child_rows, prows):
            array.flags.writeable = False
        below = None if layer.below is None else functools.partial(
            self.local_graphs_of_rows, layer.below, t=t)

        def edges() -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64],
                             npt.NDArray[np.int8], FloatArray]:
            graph_of = np.repeat(np.arange(p, dtype=np.int64), counts)
            ecols = self.edges[layer]
            if many:  # the layer's edges whose graph is in the batch, by graph then row
                egraph_all = np.take(gnum, ecols.graph.values)
                su, sv = self._slots_of_ends(layer, ecols, prows, kids, slots, parent_slots)
                # graph of each end (-2 for an end outside the batch: np.take reads the last)
                graph_of_end = np.append(graph_of, -2)
                keep = (egraph_all >= 0) & (np.take(graph_of_end, su) == egraph_all) & (
                    np.take(graph_of_end, sv) == egraph_all)
                erows = np.flatnonzero(keep).astype(np.int64, copy=False)
                egraph = np.take(egraph_all, erows)
                su, sv = np.take(su, erows), np.take(sv, erows)
                if len(erows) and np.any(egraph[1:] < egraph[:-1]):
                    order = np.argsort(egraph, kind="stable")
                    erows, egraph = np.take(erows, order), np.take(egraph, order)
                    su, sv = np.take(su, order), np.take(sv, order)
                keep = np.ones(len(erows), dtype=bool)
            else:  # node codes -> batch indices, kept where both ends are in the edge's graph
                codes = np.empty(n, dtype=np.int64)
                codes[parent_slots] = pcols.number << ROW_BITS | prows
                codes[slots] = cols.number << ROW_BITS | kids
                edges_of = self.graph_edges[layer]
                parts = [edges_of.get(r) for r in plist]
                erows = np.concatenate(parts) if p else np.empty(0, dtype=np.int64)
                egraph = np.repeat(np.arange(p, dtype=np.int64), [len(x) for x in parts])
                order = np.argsort(codes, kind="stable")
                ordered = codes[order]
                eu = ecols.u.codes.values[erows]
                ev = ecols.v.codes.values[erows]
                last = max(n - 1, 0)
                iu = np.minimum(np.searchsorted(ordered, eu), last)
                iv = np.minimum(np.searchsorted(ordered, ev), last)
                su, sv = order[iu], order[iv]
                keep = (ordered[iu] == eu) & (ordered[iv] == ev) & (graph_of[su] == egraph) & (
                    graph_of[sv] == egraph) if n else np.zeros(len(erows), dtype=bool)
            values = np.take(ecols.values.values, erows, axis=0)
            if t is not None:
                keep &= values[:, 1] <= t
            edge_start = np.zeros(p + 1, dtype=np.int64)
            np.cumsum(np.bincount(egraph[keep], minlength=p), out=edge_start[1:])
            if not keep.all():
                erows, su, sv, values = erows[keep], su[keep], sv[keep], values[keep]
            edge_index = np.column_stack([su, sv]).astype(np.int64, copy=False)
            kinds = np.take(ecols.kind.values, erows)
            weights = np.ascontiguousarray(values[:, 0])
            for array in (edge_start, edge_index, kinds, weights):
                array.flags.writeable = False
            return edge_start, edge_index, kinds, weights

        return LocalGraphs(
            layer=layer, t=t, start=start, positions=positions, _edges=edges,
            _parent_rows=prows, _child_rows=child_rows, _parents=pcols, _children=cols,
            _labels=cols.labels.take, _label_codes=lambda rows: cols.labels.codes.values[rows],
            _below=below, _row_of=functools.partial(self._row_in, layer.table),
        )

    def _slots_of_ends(self, layer: Layer, ecols: EdgeCols, prows: npt.NDArray[np.int64],
                       kids: npt.NDArray[np.int64], slots: npt.NDArray[np.int64],
                       parent_slots: npt.NDArray[np.int64]
                       ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Batch indices of both ends of every edge of ``layer`` (-1 where an end is not in
        the batch), through one lookup table over the parent and child tables' rows."""
        pcols = self.nodes[layer.parent_table]
        cols = self.nodes[layer.table]
        npar = len(pcols)
        table = np.full(npar + len(cols) + 1, -1, dtype=np.int64)  # the last: other tables
        table[prows] = parent_slots
        table[npar + kids] = slots

        def at(codes: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
            number, row = codes >> ROW_BITS, codes & ROW_MASK
            mine = number == cols.number
            index = row + mine * npar
            other = ~mine & (number != pcols.number)
            if other.any():
                index[other] = len(table) - 1
            found: npt.NDArray[np.int64] = np.take(table, index)
            return found

        return at(ecols.u.codes.values), at(ecols.v.codes.values)

    # =============================================================== end batch read accessors

    # =================================================================== scoped reads
    # Nodes of one layer nested, at any depth, in one node (a level's features): row arrays
    # gathered through the children groupings, for lookups that need a few of them by label
    # (the DSL's resolver) without building the local graphs in between.
    def rows_under(self, layer: Layer, scope: str, t: float | None = None
                   ) -> tuple[npt.NDArray[np.int64], bool]:
        """Rows of ``layer``'s own table nested in node ``scope`` (its children if ``scope``
        is a node of the layer's parent table, else its children's children ...), alive at
        ``t`` with every node between them and ``scope``, and whether they are ``scope``'s
        own children (then they ascend). A row's parent is its parent column
        (``nodes[layer.table].parents.rows``), as the children groupings are keyed by it.

        Rows come in the order of the local graphs they belong to (the parents' order, each
        parent's children ascending), as :meth:`local_graphs` lays them out.

        Raises
        ------
        ValidationError
            ``scope`` is not a node of a table above ``layer``'s.
        UnknownNodeError
            No node ``scope``, or it is not alive at ``t``.
        """
        table, row = self.locate(scope)
        chain = _layers_between(table, layer)
        if chain is None:
            raise ValidationError(f"{scope!r} is a {table} node; {layer.table} nodes do not "
                                  f"nest in {table} nodes")
        if not _alive(self.nodes[table].times[row : row + 1], t)[0]:
            when = "now" if t is None else f"at t={t:g}"
            raise UnknownNodeError(f"node {scope!r} is not alive {when}")
        rows = np.array([row], dtype=np.int64)
        for k, down in enumerate(chain):  # one parent's children ascend: the first two steps
            rows = self.rows_below(down, rows, t, ascending=k < 2)
        return rows, len(chain) == 1

    def rows_below(self, layer: Layer, prows: npt.NDArray[np.int64], t: float | None = None,
                   *, ascending: bool = False) -> npt.NDArray[np.int64]:
        """Rows of ``layer``'s own table alive at ``t`` whose parents are the rows ``prows``
        of the layer's parent table (in that order, each one's children ascending); possibly
        a read-only view of the children grouping. ``ascending`` promises that ``prows``
        ascend strictly (one parent's children do): a run of consecutive rows is then told by
        its ends alone.

        Parents that are a run of consecutive rows are read as one slice of the children
        grouping (:meth:`Groups.run`), and a read of the live graph tests its rows' liveness
        only where one of the parents has a removed child (:attr:`removed_children`)."""
        n = len(prows)
        if not n:
            return np.empty(0, dtype=np.int64)
        first, last = int(prows[0]), int(prows[-1])
        run = first >= 0 and last - first == n - 1 and (
            ascending or n <= 2 or not np.count_nonzero(prows - np.arange(first, last + 1)))
        groups, cols, removed = self._below[layer]
        kids = groups.run(first, last) if run else groups.get_many(prows)[0]
        if not len(kids):
            return kids
        if t is None:
            if not (removed.any_in(first, last) if run else removed.any_of(prows)):
                return kids  # no parent has a removed child: all alive
            alive: npt.NDArray[np.int64] = kids[np.isnan(cols.times.values[:, 1][kids])]
            return alive
        keep = _alive(cols.times.values[kids], t)
        return kids if keep.all() else kids[keep]
    # =============================================================== end scoped reads
