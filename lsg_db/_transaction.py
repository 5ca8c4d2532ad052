"""One perception frame's writes: validated as they are added, committed all or nothing.

The transaction checks every record against the mission (known and living parent, unique label,
edges inside one local graph with the layer's allowed kinds, status changes the LSG rules allow),
builds its rows from the catalogue (``lsg_db._rows``) and, at the end of the block, writes them in
one database transaction, then applies the same changes to the mirror.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from . import _images
from ._catalogue import EdgeShape, catalogue_of
from ._engine import Engine
from ._errors import (
    DuplicateLabelError,
    LSGError,
    SchemaVersionError,
    StatusTransitionError,
    TransactionError,
    UnknownNodeError,
    ValidationError,
    close_matches,
)
from ._events import EVENT_TABLE, MissionEvent, event_id
from ._mirror import Mirror
from ._model import (
    AGENT_TABLE,
    ALLOWED_TRANSITIONS,
    Agent,
    Edge,
    EdgeKind,
    Feature,
    Layer,
    Level,
    NodeRecord,
    Pose,
    Status,
    Target,
    check_mesh_path,
)
from ._rows import create_edges_statement, create_rows_statement, record_row
from ._schema import Schema
from ._validate import as_polygon

__all__ = ["Transaction"]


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

    def __init__(self, *, t: float, mirror: Mirror, engine: Engine, schema: Schema,
                 root: Path) -> None:
        if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)) or (
            not math.isfinite(float(t)) or float(t) < 0
        ):
            raise TransactionError(f"t must be finite, non-negative mission seconds, got {t!r}")
        t = float(t)
        if t < mirror.t_last:
            raise TransactionError(
                f"t={t:g} is earlier than the mission's last change (t={mirror.t_last:g}); "
                f"mission time never goes backwards"
            )
        self.t = t
        self._mirror = mirror
        self._engine = engine
        self._schema = schema
        self._root = root
        self._pending: dict[str, _Pending] = {}
        self._edge_keys: set[tuple[str, str]] = set()
        # creations are batched per table (one UNWIND statement each: a statement costs far
        # more to compile than to run); other changes run in order after them
        self._catalogue = catalogue_of(schema)
        self._node_rows: dict[tuple[str, tuple[str, ...]], list[dict[str, Any]]] = {}
        self._edge_rows: dict[tuple[Layer, str, str, tuple[str, ...]], list[dict[str, Any]]] = {}
        self._statements: list[tuple[str, dict[str, Any], str]] = []
        self._images: list[tuple[Path, Any]] = []
        self._mirror_ops: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []
        self._events = 0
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

    def _agent(self) -> str:
        agent = self._mirror.agent_id()
        if agent is None:
            raise UnknownNodeError("this mission has no agent")
        return agent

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

    def add_all(self, records: Iterable[NodeRecord | Edge | MissionEvent]) -> list[str]:
        """Add several records in order; see :meth:`add`."""
        return [self.add(r) for r in records]

    def _add_node(self, record: Target | Level | Pose | Feature) -> str:
        table = record.table
        name = type(record).__name__
        layer = Layer.of_table(table)
        parent = record.parent
        if isinstance(record, Target) and parent is None:
            parent = self._agent()
        assert parent is not None
        if not self._exists(parent):
            raise ValidationError(
                f"parent {parent!r} does not exist", record=name, field="parent",
                suggestions=close_matches(parent, self._mirror.where),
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
        node_id = f"{parent}/{label}" if layer is not Layer.TARGET else label
        if self._exists(node_id):
            raise DuplicateLabelError(
                f"label {label!r} is already taken in the {layer.name.title()} graph of "
                f"{parent!r} (by node {node_id!r})", record=name, field="label",
            )
        image_rel = None
        if isinstance(record, (Target, Pose)) and record.image is not None:
            image_rel = f"images/{node_id}.png"
            self._images.append((self._root / image_rel, record.image))
        status = Status.DETECTED if isinstance(record, Target) else None
        position = record.position
        self._pending[node_id] = _Pending(table, parent, label, position, status)
        computed: dict[str, Any] = {"id": node_id, "label": label, "parent": parent,
                                    "t_created": self.t, "image": image_rel}
        if status is not None:
            computed["status"] = status
        self._queue_row(table, record, computed)
        cls = record.cls if isinstance(record, (Target, Feature)) else None
        orientation = record.pose[3:] if isinstance(record, Pose) else None
        self._mirror_ops.append(("add_node", (table, node_id), {
            "label": label, "parent": parent, "position": position, "t": self.t,
            "cls": cls, "status": status.value if status else None,
            "orientation": orientation}))
        return node_id

    def _add_event(self, event: MissionEvent) -> str:
        if self._catalogue.events is None:
            raise SchemaVersionError(
                f"schema version {self._schema.version} has no {EVENT_TABLE} table: "
                f"migrate the mission (lsg migrate {self._root})"
            )
        if event.target is not None and not self._exists(event.target):
            raise ValidationError(
                f"target {event.target!r} is not a node of this mission", record=EVENT_TABLE,
                field="target", suggestions=close_matches(event.target, self._mirror.where),
            )
        node_id = event_id(self._mirror.events.next_number + self._events)
        self._events += 1
        self._queue_row(EVENT_TABLE, event, {"id": node_id, "t": self.t})
        self._mirror_ops.append(("add_event", (node_id, self.t, event), {}))
        return node_id

    def _queue_row(self, table: str, record: object, computed: Mapping[str, Any]) -> None:
        row = record_row(self._catalogue.node(table), record, computed)
        self._node_rows.setdefault((table, tuple(row)), []).append(row)

    # ------------------------------------------------------------- edges
    def _add_edge(self, edge: Edge) -> str:
        name = type(edge).__name__
        layer = edge.layer
        for end in (edge.u, edge.v):
            if not self._exists(end):
                raise ValidationError(f"node {end!r} does not exist", record=name,
                                      suggestions=close_matches(end, self._mirror.where))
        u, v = edge.u, edge.v
        iu, iv = self._info(u), self._info(v)
        rule = self._catalogue.edge_rule(layer, iu.table, iv.table)
        if rule is None:
            rule = self._catalogue.edge_rule(layer, iv.table, iu.table)
            if rule is not None:
                u, v, iu, iv = v, u, iv, iu
        if rule is None:
            raise ValidationError(
                f"a {layer.name.title()} edge cannot join a {iu.table} and a {iv.table} "
                f"({edge.u!r}, {edge.v!r})", record=name,
            )
        kinds = rule.kinds
        if edge.kind not in kinds:
            raise ValidationError(
                f"a {iu.table}–{iv.table} edge is {' or '.join(k.value for k in kinds)}, "
                f"not {edge.kind.value}", record=name, field="kind",
            )
        for end, info in ((u, iu), (v, iv)):
            if not info.alive:
                raise ValidationError(f"node {end!r} has been pruned", record=name)
        if rule.shape is EdgeShape.PARENT:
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
        row = record_row(self._catalogue.edges(layer), edge,
                         {"kind": edge.kind, "weight": weight, "t_created": self.t})
        self._edge_rows.setdefault((layer, iu.table, iv.table, tuple(row)), []).append(
            {"u": u, "v": v, **row})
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
        if info is None or info.table != Layer.TARGET.table:
            raise UnknownNodeError(f"no target {target_id!r} in this mission",
                                   suggestions=close_matches(target_id, self._mirror.where))
        assert info.status is not None
        if status not in ALLOWED_TRANSITIONS[info.status]:
            raise StatusTransitionError(
                f"target {target_id!r} is {info.status.value}; it cannot become {status.value}",
                record=Target.__name__, field="status",
            )
        if status is Status.PRUNED:
            self.prune(target_id, reason=reason or "pruned")
            return
        ring = as_polygon(polygon, record=Target.__name__)
        if ring is None:
            raise ValidationError("an inspected target needs its level-0 view-pose polygon",
                                  record=Target.__name__, field="polygon")
        self._replace(target_id, info, status=status)
        self._statements.append((
            f"MATCH (n:{Layer.TARGET.table} {{id: $id}}) SET n.status = $status, "
            "n.t_inspected = $t, "
            "n.polygon_x = $xs, n.polygon_y = $ys",
            {"id": target_id, "status": status.value, "t": self.t,
             "xs": [p[0] for p in ring], "ys": [p[1] for p in ring]},
            f"marking target {target_id!r} inspected",
        ))
        self._mirror_ops.append(("set_inspected", (target_id, self.t), {}))

    def set_mesh(self, target_id: str, mesh: str | None) -> None:
        """Name the mesh file of a target (``meshes/<name>.ply`` in the mission), or clear it.

        The file should exist before the frame that names it commits: ``lsg verify`` reports
        a node naming a missing file.
        """
        self._check_open()
        info = self._info(target_id) if self._exists(target_id) else None
        if info is None or info.table != Layer.TARGET.table:
            raise UnknownNodeError(f"no target {target_id!r} in this mission",
                                   suggestions=close_matches(target_id, self._mirror.where))
        rel = None if mesh is None else check_mesh_path(mesh, record=target_id)
        self._statements.append((f"MATCH (n:{Layer.TARGET.table} {{id: $id}}) SET n.mesh = $m",
                                 {"id": target_id, "m": rel},
                                 f"naming the mesh of {target_id!r}"))

    def set_utility(self, target_id: str, utility: float) -> None:
        """Record a target's latest utility (the candidate ranking of the construction rules)."""
        self._check_open()
        info = self._info(target_id) if self._exists(target_id) else None
        if info is None or info.table != Layer.TARGET.table:
            raise UnknownNodeError(f"no target {target_id!r} in this mission")
        if not isinstance(utility, (int, float)) or not math.isfinite(utility):
            raise ValidationError(f"must be finite, got {utility!r}", record=Target.__name__,
                                  field="utility")
        self._statements.append((f"MATCH (n:{Layer.TARGET.table} {{id: $id}}) SET n.utility = $u",
                                 {"id": target_id, "u": float(utility)},
                                 f"setting the utility of {target_id!r}"))

    def prune(self, node_id: str, *, reason: str) -> list[str]:
        """Tombstone a node and everything nested in it (``t_removed`` = this frame's time).

        Returns the ids removed. An inspected target cannot be pruned.
        """
        self._check_open()
        if not self._exists(node_id):
            raise UnknownNodeError(f"no node {node_id!r} in this mission",
                                   suggestions=close_matches(node_id, self._mirror.where))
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
                record=Target.__name__, field="status",
            )
        removed = [node_id, *self._descendants(node_id)]
        for rid in removed:
            rinfo = self._info(rid)
            if not rinfo.alive:
                continue
            self._replace(rid, rinfo, alive=False,
                          status=Status.PRUNED if rinfo.status else None)
            status_set = f", n.status = '{Status.PRUNED.value}'" if rinfo.status else ""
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
    def commit(self) -> None:
        """Write everything added, all or nothing, then update the mirror. Called by
        :meth:`MissionStore.transaction` when its block ends without an exception."""
        self._check_open()
        self._done = True
        order = {name: i for i, name in enumerate(self._catalogue.node_tables)}
        statements = [
            (create_rows_statement(self._catalogue.node(table), keys), {"rows": rows},
             f"adding {len(rows)} {table} row(s)")
            for (table, keys), rows in sorted(self._node_rows.items(),
                                              key=lambda item: order[item[0][0]])
        ]
        statements += [
            (create_edges_statement(self._catalogue.edges(layer), src, dst, keys),
             {"rows": rows}, f"adding {len(rows)} {layer.edge_table} edge(s)")
            for (layer, src, dst, keys), rows in self._edge_rows.items()
        ]
        statements += self._statements
        if not statements:
            return
        eng = self._engine
        written: list[tuple[Path, Path]] = []  # (pending file, final path)
        try:  # images go to pending files first: a kill before the commit leaves no PNG
            for path, image in self._images:
                written.append((_images.write_image(path, image, pending=True), path))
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
            for pending, _ in written:
                pending.unlink(missing_ok=True)
            raise
        mirror = self._mirror
        for op, args, kwargs in self._mirror_ops:
            getattr(mirror, op)(*args, **kwargs)
        mirror.t_last = max(mirror.t_last, self.t)
        for pending, path in written:  # a kill here: the next writable open renames the rest
            os.replace(pending, path)
