"""The mission store: create, open, migrate and close a mission; read it through the engine.

:class:`MissionStore` is the live :class:`~lsg_db.LSGView` of a mission directory plus what needs
the database: node properties, Cypher queries, frames (:class:`~lsg_db.Transaction`) and bulk
loads. :func:`migrate_mission` upgrades a mission's schema.
"""

from __future__ import annotations

import functools
import math
import os
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any

import pyarrow as pa

from ._bulk import validate_bulk
from ._catalogue import Catalogue, catalogue_of
from ._engine import Engine, EngineConfig, engine_name
from ._errors import (
    CypherError,
    EngineMismatchError,
    LSGError,
    MissionExistsError,
    ReadOnlyError,
    SchemaVersionError,
    TransactionError,
    UnknownNodeError,
    ValidationError,
)
from ._events import validate_events
from ._images import sweep_pending_images
from ._mirror import Mirror, mirror_columns
from ._mission import Manifest, MissionPaths, WriterLock, check_database_file
from ._model import AGENT_TABLE, Agent, Layer, Node
from ._rows import create_rows_statement, record_row
from ._schema import Schema, default_schema
from ._stats import timeline
from ._transaction import Transaction
from ._view import LSGView

__all__ = ["MissionStore", "migrate_mission", "referenced_images"]

_VERSION = "0.1.0"



class MissionStore(LSGView):
    """A mission directory's LSG: create or open one, write frames, read local graphs.

    Examples
    --------
    >>> from lsg_db import EdgeKind, Layer, MissionEvent, MissionStore, Phase, Target, TargetEdge
    >>> with MissionStore.create(tmp / "m") as mission:
    ...     with mission.transaction(t=1.5) as tx:
    ...         car = tx.add(Target("car-0", "car", (4, 2, 0.8), 0.9, 5000, (640, 480)))
    ...         _ = tx.add(TargetEdge(mission.agent, car, EdgeKind.SYMBOLIC))
    ...         _ = tx.add(MissionEvent(Phase.EXPLORE_360, "register", target=car))
    ...     print(mission.local_graph(Layer.TARGET).ids, mission.events().num_rows)
    ('agent', 'car-0') 1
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
                         config=config or EngineConfig.from_env())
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
            agent_table = catalogue_of(schema).node(AGENT_TABLE)
            row = record_row(agent_table, agent,
                             {"id": agent.node_id(), "parent": None, "t_created": 0.0})
            eng.execute(create_rows_statement(agent_table, tuple(row)), {"rows": [row]},
                        context="adding Agent")
            eng.execute("COMMIT", context="writing mission metadata")
            manifest.write(paths.manifest)
        except BaseException:
            lock.release()
            raise
        mirror = Mirror(catalogue_of(schema))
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
        check_database_file(paths)
        lock = None if read_only else WriterLock(paths.lock)
        if lock is not None:
            lock.acquire()
        try:
            eng = Engine(paths.database, name=name, read_only=read_only,
                         config=config or EngineConfig.from_env())
            try:
                try:
                    stored = eng.rows(
                        "MATCH (m:LSGMeta {key: 'schema_version'}) RETURN m.value",
                        context="reading the schema version",
                    )
                except CypherError as exc:  # an empty or foreign database: no LSGMeta table
                    raise ValidationError(
                        f"the database of mission {paths.root} is damaged or not a mission's "
                        f"({exc.engine_message.splitlines()[0] if exc.engine_message else exc})"
                        "; restore it from a copy or an export") from exc
                if not stored or int(stored[0][0]) != schema.version:
                    raise SchemaVersionError(
                        f"the database in {paths.root} records schema version "
                        f"{stored[0][0] if stored else 'none'}, its manifest "
                        f"{manifest.schema_version}: the mission is inconsistent"
                    )
                recorded = eng.rows(
                    "MATCH (m:LSGMeta {key: 'mission_id'}) RETURN m.value",
                    context="reading the mission id",
                )
                if [r[0] for r in recorded] != [manifest.mission_id]:
                    in_db = repr(str(recorded[0][0])[:80]) if recorded else "none"
                    raise ValidationError(
                        f"mission {paths.root}: its mission.json says mission id "
                        f"{manifest.mission_id!r}, its database {in_db}; the manifest was "
                        "edited or the mission is damaged", field="mission_id")
                mirror = Mirror.from_engine(eng, catalogue_of(schema))
                if lock is not None:  # a frame killed before its commit left its images
                    sweep_pending_images(paths.root, functools.partial(
                        referenced_images, eng, catalogue_of(schema)))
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
        return catalogue_of(self._schema)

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
        if table == Layer.TARGET.table:  # the polygon as (x, y) vertices, from its two columns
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

    def interrupt(self) -> None:
        """Interrupt the query this store is running (from another thread, e.g. on Ctrl-C):
        that query raises :class:`QueryTimeoutError`; the store stays usable. No-op when no
        query runs."""
        if not self._closed:
            self._engine.interrupt()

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
            tx = Transaction(t=t, mirror=self._mirror, engine=self._engine, schema=self._schema,
                             root=self._paths.root)
            yield tx
            tx.commit()
        finally:
            self._tx_lock.release()

    def bulk_load(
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
        event_table = self.catalogue.events
        if events is not None and events.num_rows:
            if event_table is None:
                raise SchemaVersionError(
                    f"schema version {self._schema.version} has no mission event table")
            if len(mirror.events):
                raise ValidationError("events can only be bulk-loaded into a mission without "
                                      "events", record="MissionEvent")
            validate_events(events)
        validate_bulk(
            self.catalogue, nodes, edges, existing=mirror.where,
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
                if event_table is not None and events is not None and events.num_rows:
                    eng.execute(f"COPY {event_table.name} FROM $data", {"data": events},
                                context="bulk loading mission events")
            except LSGError:
                eng.rollback_quietly()
                raise
            eng.execute("COMMIT", context="bulk load")
            for table, data in nodes.items():
                self._mirror.load_node_columns(table, mirror_columns(data))
            for layer, groups in edges.items():
                for data in groups.values():
                    self._mirror.load_edge_columns(
                        layer, data.rename_columns(["u", "v", *data.column_names[2:]])
                    )
            if events is not None:
                self._mirror.load_events(events)


def referenced_images(engine: Engine, catalogue: Catalogue, paths: list[str] | None = None
                      ) -> set[str]:
    """The image paths the database's nodes hold (of ``paths`` only, when given)."""
    found: set[str] = set()
    for table in catalogue.node_tables.values():
        if not table.has("image"):
            continue
        where = "n.image IN $paths" if paths is not None else "n.image IS NOT NULL"
        rows = engine.rows(f"MATCH (n:{table.name}) WHERE {where} RETURN n.image",
                           {"paths": paths} if paths is not None else None,
                           context=f"reading the image paths of {table.name}")
        found.update(str(r[0]) for r in rows)
    return found


def _check_engine(paths: MissionPaths, manifest: Manifest, name: str) -> None:
    if manifest.engine != name:
        raise EngineMismatchError(
            f"mission {paths.root} was written by {manifest.engine} {manifest.engine_version}; "
            f"this process uses {name}. Open it with LSG_ENGINE={manifest.engine}, or convert it: "
            f"LSG_ENGINE={manifest.engine} lsg export {paths.root} --parquet DIR, then "
            f"LSG_ENGINE={name} lsg import DIR NEW_MISSION"
        )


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
        eng = Engine(paths.database, name=name, read_only=False,
                     config=config or EngineConfig.from_env())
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
