"""The mission store: the Python face of a mission's LSG that planner, DSL and notebooks use."""

from __future__ import annotations

import functools
import math
import os
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

import numpy as np
import pyarrow as pa

from . import _images
from ._bulk import validate_bulk
from ._catalogue import Catalogue
from ._engine import Engine, EngineConfig, engine_name
from ._errors import (
    DuplicateLabelError,
    EngineMismatchError,
    LSGError,
    MissionExistsError,
    ReadOnlyError,
    SchemaVersionError,
    StatusTransitionError,
    TransactionError,
    UnknownNodeError,
    ValidationError,
)
from ._events import EVENT_TABLE, MissionEvent, Phase, event_id, validate_events
from ._mirror import LocalGraph, Mirror
from ._mission import Manifest, MissionPaths, WriterLock
from ._model import (
    AGENT_TABLE,
    ALLOWED_TRANSITIONS,
    Agent,
    Edge,
    EdgeKind,
    Feature,
    Layer,
    Level,
    Node,
    NodeRecord,
    Pose,
    Status,
    Target,
)
from ._model import _polygon as validate_polygon
from ._schema import Schema, default_schema
from ._stats import LayerStats, layer_stats, timeline

__all__ = ["LSGView", "MissionStore", "Transaction", "migrate_mission"]

_VERSION = "0.1.0"

T = TypeVar("T")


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
        >>> n = store.derived("example/targets", lambda view: len(view.targets()))  # doctest: +SKIP
        """
        if not isinstance(name, str) or not name:
            raise ValidationError(f"a derived value needs a non-empty name, got {name!r}")
        return self._mirror.derived.get(name, self._mirror.version, self._t,
                                        lambda: build(self))

    def nodes(self, layer: Layer) -> tuple[list[str], list[str], list[str | None]]:
        """(ids, labels, parents) of every node of a layer's own table alive at this view's
        time, in creation order: a bulk read for indexes over the whole mission."""
        return self._mirror.columns(layer.table, self._t)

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
        cols = self._mirror.nodes["Target"]
        out = []
        for node_id in cols.ids:
            s = self._mirror.status(node_id, self._t)
            if s is None:
                continue
            if (status is None and s is not Status.PRUNED) or s is status:
                out.append(node_id)
        return out

    def stats(self) -> dict[Layer, LayerStats]:
        """Order (cumulative and union) and size of each layer at this view's time."""
        return layer_stats(self._mirror, self._t)

    def events(self, *, phase: Phase | None = None, kind: str | None = None) -> pa.Table:
        """The mission's events up to this view's time (of one ``phase`` and/or ``kind``), as
        an Arrow table ordered by (t, id): columns id, t, phase, kind, target, detail (JSON)."""
        return self._mirror.events.table(t=self._t, phase=phase, kind=kind)


class MissionStore(LSGView):
    """A mission directory's LSG: create or open one, write frames, read local graphs.

    Examples
    --------
    >>> from lsg_db import MissionStore, Target, TargetEdge, EdgeKind
    >>> with MissionStore.create(tmp / "m") as store:                  # doctest: +SKIP
    ...     with store.transaction(t=1.5) as tx:
    ...         car = tx.add(Target("car-0", "car", (4, 2, 0.8), 0.9, 5000, (640, 480)))
    ...         tx.add(TargetEdge(store.agent, car, EdgeKind.SYMBOLIC))
    ...     store.local_graph(Layer.TARGET).ids
    ('agent', 'car-0')
    """

    def __init__(
        self,
        paths: MissionPaths,
        manifest: Manifest,
        engine: Engine,
        mirror: Mirror,
        *,
        lock: WriterLock | None,
        schema: Schema,
    ) -> None:
        super().__init__(mirror, None)
        self._paths = paths
        self._manifest = manifest
        self._engine = engine
        self._lock = lock
        self._schema = schema
        self._tx_lock = threading.Lock()
        self._closed = False

    # ------------------------------------------------------------- lifecycle
    @classmethod
    def create(
        cls,
        path: str | os.PathLike[str],
        *,
        agent: Agent | None = None,
        scenario: str | None = None,
        params: Mapping[str, Any] | None = None,
        engine: str | None = None,
        config: EngineConfig | None = None,
        schema: Schema | None = None,
    ) -> MissionStore:
        """Create a new mission directory (it must not hold a mission) and open it for writing.

        The agent (default: at the origin, label ``agent``) is written at t = 0.
        """
        paths = MissionPaths(Path(path))
        if paths.manifest.exists() or paths.database.exists():
            raise MissionExistsError(f"{paths.root} already holds a mission")
        schema = schema or default_schema()
        name = engine_name(engine)
        agent = agent or Agent()
        paths.root.mkdir(parents=True, exist_ok=True)
        paths.images.mkdir(exist_ok=True)
        lock = WriterLock(paths.lock)
        lock.acquire()
        try:
            eng = Engine(paths.database, name=name, read_only=False,
                         config=config or EngineConfig())
            manifest = Manifest(
                mission_id=Manifest.new_id(),
                engine=name,
                engine_version=eng.version,
                schema_version=schema.version,
                created=Manifest.now(),
                scenario=scenario,
                params=dict(params or {}),
                lsg_db_version=_VERSION,
            )
            meta = {
                "schema_version": str(schema.version),
                "engine": name,
                "engine_version": eng.version,
                "mission_id": manifest.mission_id,
            }
            eng.run_script(list(schema.statements), context="creating the schema")
            eng.execute("BEGIN TRANSACTION", context="writing mission metadata")
            for key, value in meta.items():
                eng.execute(
                    "CREATE (:LSGMeta {key: $k, value: $v})", {"k": key, "v": value},
                    context="writing mission metadata",
                )
            eng.execute(_create_statement(AGENT_TABLE), _agent_row(agent), context="adding Agent")
            eng.execute("COMMIT", context="writing mission metadata")
            manifest.write(paths.manifest)
        except BaseException:
            lock.release()
            raise
        mirror = Mirror()
        mirror.add_node(AGENT_TABLE, agent.node_id(), label=agent.label, parent=None,
                        position=agent.position, t=0.0, orientation=agent.pose[3:])
        return cls(paths, manifest, eng, mirror, lock=lock, schema=schema)

    @classmethod
    def open(
        cls,
        path: str | os.PathLike[str],
        *,
        read_only: bool = False,
        engine: str | None = None,
        config: EngineConfig | None = None,
        schema: Schema | None = None,
    ) -> MissionStore:
        """Open an existing mission; rebuilds the in-memory mirror from the database in bulk.

        Raises
        ------
        MissionNotFoundError
            No mission at ``path``.
        EngineMismatchError
            The mission was written by the other engine.
        SchemaVersionError
            The mission has another schema version (see :func:`migrate_mission`).
        MissionLockedError
            ``read_only=False`` and another writer holds the mission.
        """
        paths = MissionPaths(Path(path))
        manifest = Manifest.read(paths.manifest)
        schema = schema or default_schema()
        name = engine_name(engine)
        _check_engine(paths, manifest, name)
        if manifest.schema_version != schema.version:
            hint = (
                f"run `lsg migrate {paths.root}`"
                if manifest.schema_version < schema.version
                else "upgrade lsg-db"
            )
            raise SchemaVersionError(
                f"mission {paths.root} has schema version {manifest.schema_version}; this lsg-db "
                f"reads version {schema.version}: {hint}"
            )
        lock = None if read_only else WriterLock(paths.lock)
        if lock is not None:
            lock.acquire()
        try:
            eng = Engine(paths.database, name=name, read_only=read_only,
                         config=config or EngineConfig())
            try:
                stored = eng.rows(
                    "MATCH (m:LSGMeta {key: 'schema_version'}) RETURN m.value",
                    context="reading the schema version",
                )
                if not stored or int(stored[0][0]) != schema.version:
                    raise SchemaVersionError(
                        f"the database in {paths.root} records schema version "
                        f"{stored[0][0] if stored else 'none'}, its manifest "
                        f"{manifest.schema_version}: the mission is inconsistent"
                    )
                mirror = Mirror.from_engine(eng, events=EVENT_TABLE in schema.node_tables())
            except BaseException:
                eng.close()
                raise
        except BaseException:
            if lock is not None:
                lock.release()
            raise
        return cls(paths, manifest, eng, mirror, lock=lock, schema=schema)

    def close(self) -> None:
        """Close the database and release the writer lock. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._mirror.derived.clear()
        try:
            self._engine.close()
        finally:
            if self._lock is not None:
                self._lock.release()

    def __enter__(self) -> MissionStore:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        mode = "read-only" if self.read_only else "read-write"
        return f"<MissionStore {self._paths.root} {self._manifest.engine} {mode}>"

    # ------------------------------------------------------------- properties
    @property
    def path(self) -> Path:
        return self._paths.root

    @property
    def manifest(self) -> Manifest:
        return self._manifest

    @property
    def engine(self) -> str:
        return self._engine.name

    @property
    def read_only(self) -> bool:
        return self._engine.read_only

    @property
    def mission_id(self) -> str:
        return self._manifest.mission_id

    @property
    def schema(self) -> Schema:
        return self._schema

    @property
    def catalogue(self) -> Catalogue:
        """The tables, columns and edge rules of this mission's schema."""
        return self._schema.catalogue

    @property
    def t_last(self) -> float:
        """Mission time of the latest committed change."""
        return self._mirror.t_last

    # ------------------------------------------------------------- reading
    def at(self, t: float) -> LSGView:
        """The graph as it was at mission time ``t`` (nodes created by then and not yet
        removed, edges between them, target statuses of then)."""
        if not isinstance(t, (int, float)) or not math.isfinite(t):
            raise ValidationError(f"time must be a finite number of mission seconds, got {t!r}")
        return LSGView(self._mirror, float(t))

    def timeline(self) -> pa.Table:
        """Order and size per layer at every change (see :func:`lsg_db.timeline`)."""
        return timeline(self._mirror)

    def node(self, node_id: str) -> Node:
        """A node with all its stored properties (read from the database); a Target also gets
        ``polygon``, its view-pose polygon as [x, y] vertices (or None)."""
        table, _ = self._mirror.locate(node_id)
        rows = self._engine.arrow(
            f"MATCH (n:{table} {{id: $id}}) RETURN n.*", {"id": node_id},
            context=f"reading {table} {node_id!r}",
        ).to_pylist()
        if not rows:
            raise UnknownNodeError(f"no node {node_id!r} in the database")
        props = {k.removeprefix("n."): v for k, v in rows[0].items()}
        if table == "Target":  # the polygon as (x, y) vertices, derived from its two columns
            xs, ys = props.get("polygon_x"), props.get("polygon_y")
            props["polygon"] = [[x, y] for x, y in zip(xs, ys or (), strict=True)] if xs else None
        return Node(
            id=node_id,
            table=table,
            label=props["label"],
            parent=props["parent"],
            t_created=props["t_created"],
            t_removed=props["t_removed"],
            properties=props,
        )

    def image_path(self, node_id: str) -> Path | None:
        """Absolute path of a node's image file, if it has one."""
        rel = self.node(node_id).properties.get("image")
        return self._paths.root / rel if rel else None

    def query(self, cypher: str, params: Mapping[str, Any] | None = None) -> pa.Table:
        """Run Cypher against the mission's database and return the rows as Arrow.

        This is the engine's own query path (use it for questions, not per planning hop).
        """
        return self._engine.arrow(cypher, params, context="running a query")

    # ------------------------------------------------------------- writing
    @contextmanager
    def transaction(self, *, t: float) -> Iterator[Transaction]:
        """Write one perception frame atomically at mission time ``t``.

        Everything added inside the block is validated as it is added and written at the end,
        all or nothing. An exception inside the block writes nothing.
        """
        if self.read_only:
            raise ReadOnlyError(f"mission {self.path} is open read-only")
        if self._closed:
            raise TransactionError("the mission store is closed")
        if not self._tx_lock.acquire(blocking=False):
            raise TransactionError(
                "a transaction is already open on this store; one frame at a time"
            )
        try:
            tx = Transaction(self, t)
            yield tx
            tx._commit()
        finally:
            self._tx_lock.release()

    def _bulk_load(
        self,
        nodes: Mapping[str, pa.Table],
        edges: Mapping[Layer, Mapping[tuple[str, str], pa.Table]],
        *,
        events: pa.Table | None = None,
    ) -> None:
        """Load Arrow tables with COPY inside one transaction, then update the mirror.

        ``nodes`` maps a node table to rows with every column of the schema; ``edges`` maps a
        layer to {(from table, to table): rows with from, to, kind, weight, t_created}.
        ``events`` holds mission events (id, t, phase, kind, target, detail) for a mission that
        has none yet. Everything is checked first (:func:`validate_bulk`); a bad table writes
        nothing.
        """
        if self.read_only:
            raise ReadOnlyError(f"mission {self.path} is open read-only")
        mirror = self._mirror
        if events is not None and events.num_rows:
            if EVENT_TABLE not in self._schema.node_tables():
                raise SchemaVersionError(
                    f"schema version {self._schema.version} has no {EVENT_TABLE} table")
            if len(mirror.events):
                raise ValidationError("events can only be bulk-loaded into a mission without "
                                      "events", record=EVENT_TABLE)
            validate_events(events)
        validate_bulk(
            nodes, edges, existing=mirror.where,
            existing_parent={
                nid: mirror.nodes[t].parents[r] for nid, (t, r) in mirror.where.items()
            },
        )
        with self._tx_lock:
            eng = self._engine
            eng.execute("BEGIN TRANSACTION", context="bulk load")
            try:
                for table, data in nodes.items():
                    if data.num_rows:
                        eng.execute(f"COPY {table} FROM $data", {"data": data},
                                    context=f"bulk loading {table}")
                for layer, groups in edges.items():
                    for (src, dst), data in groups.items():
                        if data.num_rows:
                            eng.execute(
                                f"COPY {layer.edge_table} FROM $data (from='{src}', to='{dst}')",
                                {"data": data}, context=f"bulk loading {layer.edge_table}",
                            )
                if events is not None and events.num_rows:
                    eng.execute(f"COPY {EVENT_TABLE} FROM $data", {"data": events},
                                context=f"bulk loading {EVENT_TABLE}")
            except LSGError:
                eng.rollback_quietly()
                raise
            eng.execute("COMMIT", context="bulk load")
            for table, data in nodes.items():
                self._mirror.load_node_columns(table, _mirror_columns(table, data))
            for layer, groups in edges.items():
                for data in groups.values():
                    self._mirror.load_edge_columns(
                        layer, data.rename_columns(["u", "v", *data.column_names[2:]])
                    )
            if events is not None:
                self._mirror.load_events(events)


def _check_engine(paths: MissionPaths, manifest: Manifest, name: str) -> None:
    if manifest.engine != name:
        raise EngineMismatchError(
            f"mission {paths.root} was written by {manifest.engine} {manifest.engine_version}; "
            f"this process uses {name}. Open it with LSG_ENGINE={manifest.engine}, or convert it: "
            f"LSG_ENGINE={manifest.engine} lsg export {paths.root} --parquet DIR, then "
            f"LSG_ENGINE={name} lsg import DIR NEW_MISSION"
        )


def _mirror_columns(table: str, data: pa.Table) -> pa.Table:
    cols = {
        "id": data.column("id"),
        "label": data.column("label"),
        "parent": data.column("parent"),
        "t_created": data.column("t_created"),
        "t_removed": data.column("t_removed"),
        "position": data.column("position"),
    }
    if "pose" in data.column_names:
        cols["pose"] = data.column("pose")
    if "class" in data.column_names:
        cols["cls"] = data.column("class")
    if "status" in data.column_names:
        cols["status"] = data.column("status")
        cols["t_inspected"] = data.column("t_inspected")
    return pa.table(cols)


# ----------------------------------------------------------------- rows and statements
_COLUMNS: dict[str, tuple[str, ...]] = {
    AGENT_TABLE: ("id", "label", "parent", "t_created", "position", "pose"),
    "Target": ("id", "label", "parent", "t_created", "class", "status", "position", "confidence",
               "mask_area", "image_width", "image_height", "utility", "image"),
    "Level": ("id", "label", "parent", "t_created", "level_index", "position"),
    "Pose": ("id", "label", "parent", "t_created", "pose_index", "position", "pose", "image"),
    "Feature": ("id", "label", "parent", "t_created", "class", "position", "confidence",
                "mask_area"),
}


_NUMERIC = {"t_created": "DOUBLE", "confidence": "DOUBLE", "utility": "DOUBLE",
            "mask_area": "INT64", "image_width": "INT64", "image_height": "INT64",
            "level_index": "INT64", "pose_index": "INT64"}


def _create_statement(table: str) -> str:
    props = ", ".join(f"{c}: ${c}" for c in _COLUMNS[table])
    return f"CREATE (:{table} {{{props}}})"


@functools.cache
def _unwind_create(table: str) -> str:
    """One statement creating every row of ``$rows``. Numbers are cast explicitly: a column
    whose values are all None would otherwise be typed STRING."""
    props = ", ".join(
        f"{c}: CAST(r.{c} AS {_NUMERIC[c]})" if c in _NUMERIC else f"{c}: r.{c}"
        for c in _COLUMNS[table]
    )
    return f"UNWIND $rows AS r CREATE (:{table} {{{props}}})"


_CREATE_EVENTS = (
    f"UNWIND $rows AS r CREATE (:{EVENT_TABLE} {{id: r.id, t: CAST(r.t AS DOUBLE), "
    f"phase: r.phase, kind: r.kind, target: r.target, detail: r.detail}})"
)


@functools.cache
def _unwind_edges(edge_table: str, from_table: str, to_table: str) -> str:
    return (
        f"UNWIND $rows AS r MATCH (a:{from_table} {{id: r.u}}), (b:{to_table} {{id: r.v}}) "
        f"CREATE (a)-[:{edge_table} {{kind: r.kind, weight: CAST(r.weight AS DOUBLE), "
        f"t_created: CAST(r.t AS DOUBLE)}}]->(b)"
    )


def _agent_row(agent: Agent) -> dict[str, Any]:
    return {"id": agent.node_id(), "label": agent.label, "parent": None, "t_created": 0.0,
            "position": list(agent.position), "pose": list(agent.pose)}


def _node_row(record: NodeRecord, node_id: str, parent: str, t: float,
              image: str | None) -> dict[str, Any]:
    base: dict[str, Any] = {"id": node_id, "label": record.label, "parent": parent,
                            "t_created": t}
    if isinstance(record, Target):
        base.update({"class": record.cls, "status": Status.DETECTED.value,
                     "position": list(record.position), "confidence": record.confidence,
                     "mask_area": record.mask_area, "image_width": record.image_size[0],
                     "image_height": record.image_size[1], "utility": record.utility,
                     "image": image})
    elif isinstance(record, Level):
        base.update({"level_index": record.index, "position": list(record.position)})
    elif isinstance(record, Pose):
        base.update({"pose_index": record.index, "position": list(record.position),
                     "pose": list(record.pose), "image": image})
    elif isinstance(record, Feature):
        base.update({"class": record.cls, "position": list(record.position),
                     "confidence": record.confidence, "mask_area": record.mask_area})
    return base


# Which tables an edge of each layer may join, and with which kinds (DESIGN.md §2). "parent":
# the first table holds the local graph's parent, the second its child; "sibling": two children.
_EDGE_RULES: dict[tuple[Layer, str, str], tuple[str, frozenset[EdgeKind]]] = {
    (Layer.TARGET, AGENT_TABLE, "Target"): ("parent", frozenset({EdgeKind.SYMBOLIC})),
    (Layer.TARGET, "Target", "Target"): ("sibling", frozenset({EdgeKind.TRAVERSAL})),
    (Layer.LEVEL, "Target", "Level"): ("parent", frozenset({EdgeKind.SYMBOLIC})),
    (Layer.LEVEL, "Level", "Level"): ("sibling", frozenset({EdgeKind.WEIGHTED})),
    (Layer.POSE, "Level", "Pose"): ("parent", frozenset({EdgeKind.WEIGHTED})),
    (Layer.POSE, "Pose", "Pose"): ("sibling", frozenset({EdgeKind.WEIGHTED})),
    (Layer.FEATURE, "Pose", "Feature"): ("parent", frozenset({EdgeKind.SYMBOLIC})),
}


class _Pending:
    """What a transaction knows of a node it has added or changed."""

    __slots__ = ("alive", "label", "parent", "position", "status", "table")

    def __init__(self, table: str, parent: str | None, label: str,
                 position: tuple[float, float, float], status: Status | None,
                 alive: bool = True) -> None:
        self.table = table
        self.parent = parent
        self.label = label
        self.position = position
        self.status = status
        self.alive = alive


class Transaction:
    """One perception frame's writes, validated as they are added, committed all or nothing.

    Obtain it from :meth:`MissionStore.transaction`; do not construct it directly.
    """

    def __init__(self, store: MissionStore, t: float) -> None:
        if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)) or (
            not math.isfinite(float(t)) or float(t) < 0
        ):
            raise TransactionError(f"t must be finite, non-negative mission seconds, got {t!r}")
        t = float(t)
        if t < store.t_last:
            raise TransactionError(
                f"t={t:g} is earlier than the mission's last change (t={store.t_last:g}); "
                f"mission time never goes backwards"
            )
        self.t = t
        self._store = store
        self._mirror = store._mirror
        self._pending: dict[str, _Pending] = {}
        self._edge_keys: set[tuple[str, str]] = set()
        # creations are batched per table (one UNWIND statement each: a statement costs far
        # more to compile than to run); other changes run in order after them
        self._node_rows: dict[str, list[dict[str, Any]]] = {}
        self._edge_rows: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
        self._statements: list[tuple[str, dict[str, Any], str]] = []
        self._images: list[tuple[Path, Any]] = []
        self._mirror_ops: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []
        self._event_rows: list[dict[str, Any]] = []
        self._done = False

    # ------------------------------------------------------------- lookups
    def _info(self, node_id: str) -> _Pending:
        pending = self._pending.get(node_id)
        if pending is not None:
            return pending
        table, row = self._mirror.locate(node_id)
        cols = self._mirror.nodes[table]
        status = cols.status[row]
        return _Pending(
            table, cols.parents[row], cols.labels[row],
            tuple(float(x) for x in cols.position[row]),  # type: ignore[arg-type]
            Status(status) if status else None,
            alive=bool(math.isnan(cols.times[row, 1])),
        )

    def _exists(self, node_id: str) -> bool:
        return node_id in self._pending or node_id in self._mirror.where

    def _check_open(self) -> None:
        if self._done:
            raise TransactionError("this transaction has already been committed")

    # ------------------------------------------------------------- nodes
    def add(self, record: NodeRecord | Edge | MissionEvent) -> str:
        """Add a node, an edge or a mission event; returns the node's id (the edge's ``u``,
        the event's id). An event gets this transaction's ``t``.

        Raises
        ------
        ValidationError
            The record does not fit the mission (unknown or dead parent, label taken, edge
            across local graphs or of a kind the layer does not have, ...). Nothing of the
            transaction is written.
        """
        self._check_open()
        if isinstance(record, Edge):
            return self._add_edge(record)
        if isinstance(record, MissionEvent):
            return self._add_event(record)
        if isinstance(record, Agent):
            raise ValidationError("the mission's agent is created with the mission",
                                  record="Agent")
        if not isinstance(record, (Target, Level, Pose, Feature)):
            raise ValidationError(f"not an LSG record: {record!r}")
        return self._add_node(record)

    def add_all(self, records: Iterable[NodeRecord | Edge]) -> list[str]:
        """Add several records in order; see :meth:`add`."""
        return [self.add(r) for r in records]

    def _add_node(self, record: Target | Level | Pose | Feature) -> str:
        table = record.table
        name = type(record).__name__
        layer = Layer.of_table(table)
        parent = record.parent
        if isinstance(record, Target) and parent is None:
            parent = self._store.agent
        assert parent is not None
        if not self._exists(parent):
            raise ValidationError(
                f"parent {parent!r} does not exist", record=name, field="parent",
                suggestions=_similar(parent, self._mirror.where),
            )
        pinfo = self._info(parent)
        if pinfo.table != layer.parent_table:
            raise ValidationError(
                f"parent {parent!r} is a {pinfo.table}; a {name} nests in a "
                f"{layer.parent_table}",
                record=name, field="parent",
            )
        if not pinfo.alive:
            raise ValidationError(f"parent {parent!r} has been pruned", record=name,
                                  field="parent")
        label = record.label
        assert label is not None  # records fill their default label on construction
        node_id = f"{parent}/{label}" if table != "Target" else label
        if self._exists(node_id):
            raise DuplicateLabelError(
                f"label {label!r} is already taken in the {layer.name.title()} graph of "
                f"{parent!r} (by node {node_id!r})", record=name, field="label",
            )
        image_rel = None
        if isinstance(record, (Target, Pose)) and record.image is not None:
            image_rel = f"images/{node_id}.png"
            self._images.append((self._store.path / image_rel, record.image))
        status = Status.DETECTED if isinstance(record, Target) else None
        position = record.position
        self._pending[node_id] = _Pending(table, parent, label, position, status)
        self._node_rows.setdefault(table, []).append(
            _node_row(record, node_id, parent, self.t, image_rel))
        cls = record.cls if isinstance(record, (Target, Feature)) else None
        orientation = record.pose[3:] if isinstance(record, Pose) else None
        self._mirror_ops.append(("add_node", (table, node_id), {
            "label": label, "parent": parent, "position": position, "t": self.t,
            "cls": cls, "status": status.value if status else None,
            "orientation": orientation}))
        return node_id

    def _add_event(self, event: MissionEvent) -> str:
        if EVENT_TABLE not in self._store.schema.node_tables():
            raise SchemaVersionError(
                f"schema version {self._store.schema.version} has no {EVENT_TABLE} table: "
                f"migrate the mission (lsg migrate {self._store.path})"
            )
        if event.target is not None and not self._exists(event.target):
            raise ValidationError(
                f"target {event.target!r} is not a node of this mission", record=EVENT_TABLE,
                field="target", suggestions=_similar(event.target, self._mirror.where),
            )
        node_id = event_id(self._mirror.events.next_number + len(self._event_rows))
        self._event_rows.append({"id": node_id, "t": self.t, "phase": event.phase.value,
                                 "kind": event.kind, "target": event.target,
                                 "detail": event.detail_json})
        self._mirror_ops.append(("add_event", (node_id, self.t, event), {}))
        return node_id

    # ------------------------------------------------------------- edges
    def _add_edge(self, edge: Edge) -> str:
        name = type(edge).__name__
        layer = edge.layer
        for end in (edge.u, edge.v):
            if not self._exists(end):
                raise ValidationError(f"node {end!r} does not exist", record=name,
                                      suggestions=_similar(end, self._mirror.where))
        u, v = edge.u, edge.v
        iu, iv = self._info(u), self._info(v)
        rule = _EDGE_RULES.get((layer, iu.table, iv.table))
        if rule is None and (layer, iv.table, iu.table) in _EDGE_RULES:
            u, v, iu, iv = v, u, iv, iu
            rule = _EDGE_RULES[(layer, iu.table, iv.table)]
        if rule is None:
            raise ValidationError(
                f"a {layer.name.title()} edge cannot join a {iu.table} and a {iv.table} "
                f"({edge.u!r}, {edge.v!r})", record=name,
            )
        shape, kinds = rule
        if edge.kind not in kinds:
            raise ValidationError(
                f"a {iu.table}–{iv.table} edge is {' or '.join(k.value for k in kinds)}, "
                f"not {edge.kind.value}", record=name, field="kind",
            )
        for end, info in ((u, iu), (v, iv)):
            if not info.alive:
                raise ValidationError(f"node {end!r} has been pruned", record=name)
        if shape == "parent":
            if iv.parent != u:
                raise ValidationError(
                    f"{v!r} is not in the local graph of {u!r} (its parent is {iv.parent!r})",
                    record=name,
                )
            graph = u
        else:
            if iu.parent != iv.parent:
                raise ValidationError(
                    f"{u!r} and {v!r} are in different local graphs (parents {iu.parent!r} and "
                    f"{iv.parent!r}); edges are intra-layer", record=name,
                )
            assert iu.parent is not None
            graph = iu.parent
        if edge.kind is EdgeKind.TRAVERSAL:
            for end, info in ((u, iu), (v, iv)):
                if info.status is not Status.INSPECTED:
                    raise ValidationError(
                        f"traversal edges join inspected targets; {end!r} is "
                        f"{info.status.value if info.status else 'not a target'}", record=name,
                    )
        key = (u, v) if u < v else (v, u)
        if key in self._edge_keys or self._mirror.has_edge(layer, graph, u, v):
            raise ValidationError(f"the edge {u!r}–{v!r} already exists", record=name)
        weight = edge.weight
        if weight is None and edge.kind is not EdgeKind.SYMBOLIC:
            weight = math.dist(iu.position, iv.position)
        self._edge_keys.add(key)
        self._edge_rows.setdefault((layer.edge_table, iu.table, iv.table), []).append(
            {"u": u, "v": v, "kind": edge.kind.value, "weight": weight, "t": self.t})
        self._mirror_ops.append(("add_edge", (layer, u, v), {
            "kind": edge.kind, "weight": weight, "t": self.t, "graph": graph}))
        return u

    # ------------------------------------------------------------- changes
    def set_status(
        self, target_id: str, status: Status, *,
        polygon: Any = None, reason: str | None = None,
    ) -> None:
        """Change a target's status: detected → inspected (with its level-0 view-pose polygon,
        x-y vertices in order) or detected → pruned (with a reason)."""
        self._check_open()
        status = Status(status)
        info = self._info(target_id) if self._exists(target_id) else None
        if info is None or info.table != "Target":
            raise UnknownNodeError(f"no target {target_id!r} in this mission",
                                   suggestions=_similar(target_id, self._mirror.where))
        assert info.status is not None
        if status not in ALLOWED_TRANSITIONS[info.status]:
            raise StatusTransitionError(
                f"target {target_id!r} is {info.status.value}; it cannot become {status.value}",
                record="Target", field="status",
            )
        if status is Status.PRUNED:
            self.prune(target_id, reason=reason or "pruned")
            return
        ring = validate_polygon("Target", polygon)
        if ring is None:
            raise ValidationError("an inspected target needs its level-0 view-pose polygon",
                                  record="Target", field="polygon")
        self._replace(target_id, info, status=status)
        self._statements.append((
            "MATCH (n:Target {id: $id}) SET n.status = $status, n.t_inspected = $t, "
            "n.polygon_x = $xs, n.polygon_y = $ys",
            {"id": target_id, "status": status.value, "t": self.t,
             "xs": [p[0] for p in ring], "ys": [p[1] for p in ring]},
            f"marking target {target_id!r} inspected",
        ))
        self._mirror_ops.append(("set_inspected", (target_id, self.t), {}))

    def set_utility(self, target_id: str, utility: float) -> None:
        """Record a target's latest utility (the ranking of DESIGN.md §3)."""
        self._check_open()
        info = self._info(target_id) if self._exists(target_id) else None
        if info is None or info.table != "Target":
            raise UnknownNodeError(f"no target {target_id!r} in this mission")
        if not isinstance(utility, (int, float)) or not math.isfinite(utility):
            raise ValidationError(f"must be finite, got {utility!r}", record="Target",
                                  field="utility")
        self._statements.append(("MATCH (n:Target {id: $id}) SET n.utility = $u",
                                 {"id": target_id, "u": float(utility)},
                                 f"setting the utility of {target_id!r}"))

    def prune(self, node_id: str, *, reason: str) -> list[str]:
        """Tombstone a node and everything nested in it (``t_removed`` = this frame's time).

        Returns the ids removed. An inspected target cannot be pruned.
        """
        self._check_open()
        if not self._exists(node_id):
            raise UnknownNodeError(f"no node {node_id!r} in this mission",
                                   suggestions=_similar(node_id, self._mirror.where))
        if not isinstance(reason, str) or not reason.strip():
            raise ValidationError("pruning needs a reason", field="reason")
        info = self._info(node_id)
        if info.table == AGENT_TABLE:
            raise ValidationError("the agent cannot be pruned", record="Agent")
        if not info.alive:
            raise ValidationError(f"{node_id!r} has already been pruned")
        if info.status is Status.INSPECTED:
            raise StatusTransitionError(
                f"target {node_id!r} is inspected; pruning never changes inspected targets",
                record="Target", field="status",
            )
        removed = [node_id, *self._descendants(node_id)]
        for rid in removed:
            rinfo = self._info(rid)
            if not rinfo.alive:
                continue
            self._replace(rid, rinfo, alive=False,
                          status=Status.PRUNED if rinfo.status else None)
            status_set = ", n.status = 'pruned'" if rinfo.table == "Target" else ""
            self._statements.append((
                f"MATCH (n:{rinfo.table} {{id: $id}}) SET n.t_removed = $t, "
                f"n.removed_reason = $reason{status_set}",
                {"id": rid, "t": self.t,
                 "reason": reason if rid == node_id else f"parent {node_id!r}: {reason}"},
                f"pruning {rid!r}",
            ))
            self._mirror_ops.append(("set_removed", (rid, self.t), {}))
        return removed

    def _descendants(self, node_id: str) -> list[str]:
        out: list[str] = []
        stack = [node_id]
        while stack:
            current = stack.pop()
            table = self._info(current).table
            below = Layer.TARGET if table == AGENT_TABLE else Layer.of_table(table).below
            if below is None:
                continue
            cols = self._mirror.nodes[below.table]
            kids = [cols.ids[r] for r in self._mirror.children[below].get(current)]
            kids += [k for k, p in self._pending.items() if p.parent == current and k not in kids]
            out.extend(kids)
            stack.extend(kids)
        return out

    def _replace(self, node_id: str, info: _Pending, *, status: Status | None = None,
                 alive: bool | None = None) -> None:
        self._pending[node_id] = _Pending(
            info.table, info.parent, info.label, info.position,
            status if status is not None else info.status,
            info.alive if alive is None else alive,
        )

    # ------------------------------------------------------------- commit
    def _commit(self) -> None:
        self._check_open()
        self._done = True
        statements = [
            (_unwind_create(table), {"rows": self._node_rows[table]},
             f"adding {len(self._node_rows[table])} {table} node(s)")
            for table in _COLUMNS if table in self._node_rows
        ]
        statements += [
            (_unwind_edges(*key), {"rows": rows}, f"adding {len(rows)} {key[0]} edge(s)")
            for key, rows in self._edge_rows.items()
        ]
        statements += self._statements
        if self._event_rows:
            statements.append((_CREATE_EVENTS, {"rows": self._event_rows},
                               f"adding {len(self._event_rows)} mission event(s)"))
        if not statements:
            return
        store = self._store
        eng = store._engine
        written: list[Path] = []
        try:
            for path, image in self._images:
                _images.write_image(path, image)
                written.append(path)
            with eng.lock:
                eng.execute("BEGIN TRANSACTION", context=f"frame t={self.t:g}")
                try:
                    for statement, params, context in statements:
                        eng.execute(statement, params, context=f"frame t={self.t:g}: {context}")
                except LSGError:
                    eng.rollback_quietly()
                    raise
                eng.execute("COMMIT", context=f"committing frame t={self.t:g}")
        except BaseException:
            for path in written:
                path.unlink(missing_ok=True)
            raise
        mirror = self._mirror
        for op, args, kwargs in self._mirror_ops:
            getattr(mirror, op)(*args, **kwargs)
        mirror.t_last = max(mirror.t_last, self.t)


def _similar(name: str, known: Iterable[str], n: int = 3) -> list[str]:
    import difflib

    return difflib.get_close_matches(name, list(known), n=n, cutoff=0.75)


def migrate_mission(
    path: str | os.PathLike[str],
    *,
    engine: str | None = None,
    config: EngineConfig | None = None,
    schema: Schema | None = None,
) -> int:
    """Upgrade a mission to ``schema``'s version with ``schema/migrations/v<N>_to_v<N+1>.cypher``.

    Each step runs in its own transaction together with the version bump in ``LSGMeta``; the
    manifest is rewritten after each step. Returns the number of steps run (0 if current).
    """
    paths = MissionPaths(Path(path))
    manifest = Manifest.read(paths.manifest)
    schema = schema or default_schema()
    name = engine_name(engine)
    _check_engine(paths, manifest, name)
    steps = schema.migration_steps(manifest.schema_version)
    if not steps:
        return 0
    lock = WriterLock(paths.lock)
    lock.acquire()
    try:
        eng = Engine(paths.database, name=name, read_only=False, config=config or EngineConfig())
        try:
            for version, statements in steps:
                eng.run_script(
                    [*statements,
                     f"MATCH (m:LSGMeta {{key: 'schema_version'}}) SET m.value = '{version}'"],
                    context=f"migrating {paths.root} to schema version {version}",
                )
                manifest = manifest.with_schema_version(version)
                manifest.write(paths.manifest)
        finally:
            eng.close()
    finally:
        lock.release()
    return len(steps)
