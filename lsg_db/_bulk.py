"""Bulk loading: Arrow tables checked as a whole, then COPied into a mission in one transaction.

Used by the Parquet import and the synthetic LSG generator. The checks mirror the per-record
validation of transactions, vectorised: a bad table raises before anything is written.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ._catalogue import Catalogue, NodeTable, RelTable
from ._errors import ValidationError
from ._model import AGENT_TABLE, EdgeKind, Layer
from ._validate import QUATERNION_TOLERANCE

__all__ = ["conform_edges", "conform_nodes", "edge_columns", "validate_bulk"]

#: Columns a bulk-loaded LSG node table must carry (the rest may be left out: NULL).
_REQUIRED = ("id", "label", "t_created", "position")


def edge_columns(rel: RelTable) -> tuple[str, ...]:
    """The columns of a bulk-loaded edge table: ``from``, ``to`` and the rel's properties."""
    return ("from", "to", *rel.names)


def conform_nodes(table: NodeTable, data: pa.Table) -> pa.Table:
    """Cast ``data`` to the node table's columns and types (missing optional columns null)."""
    target = table.arrow_schema
    required = set(_REQUIRED) if table.layer is not None else set()
    if table.layer is not None and table.name != AGENT_TABLE:
        required.add("parent")
    required |= {c.name for c in table.columns if c.primary_key}
    arrays = []
    for f in target:
        if f.name in data.column_names:
            try:
                arrays.append(data.column(f.name).cast(f.type))
            except pa.ArrowException as exc:
                raise ValidationError(
                    f"column {f.name!r} cannot be read as {f.type}: {_first_line(exc)}",
                    record=table.name) from exc
        elif f.name in required:
            raise ValidationError(f"column {f.name!r} is missing", record=table.name)
        else:
            arrays.append(pa.nulls(data.num_rows, f.type))
    return pa.Table.from_arrays(arrays, schema=target)


def conform_edges(rel: RelTable, data: pa.Table) -> pa.Table:
    """Cast edge rows to (from, to, *the rel's properties)."""
    types = (pa.string(), pa.string(), *(c.arrow for c in rel.columns))
    names = edge_columns(rel)
    arrays = []
    for name, typ in zip(names, types, strict=True):
        if name not in data.column_names:
            raise ValidationError(f"column {name!r} is missing", record=rel.name)
        try:
            arrays.append(data.column(name).cast(typ))
        except pa.ArrowException as exc:
            raise ValidationError(f"column {name!r} cannot be read as {typ}: "
                                  f"{_first_line(exc)}", record=rel.name) from exc
    return pa.Table.from_arrays(arrays, names=list(names))


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    line = text[0] if text else type(exc).__name__
    return line if len(line) <= 160 else line[:157] + "..."


def _finite(values: np.ndarray, *, record: str, field: str, ids: list[str]) -> None:
    bad = ~np.isfinite(values)
    if values.ndim > 1:
        bad = bad.any(axis=tuple(range(1, values.ndim)))
    if bad.any():
        raise ValidationError(
            f"must be finite; {int(bad.sum())} rows are not, first {ids[int(np.argmax(bad))]!r}",
            record=record, field=field,
        )


def _unit_poses(data: pa.Table, *, record: str, ids: list[str]) -> None:
    """Every ``pose`` is 7 finite numbers with a unit quaternion (the API's rule)."""
    pose = data.column("pose")
    if pose.null_count:
        raise ValidationError("poses must not be null", record=record, field="pose")
    flat = pose.combine_chunks().flatten().to_numpy(zero_copy_only=False).astype(float)
    if flat.size != 7 * data.num_rows:
        raise ValidationError("every pose must be 7 numbers", record=record, field="pose")
    poses = flat.reshape(-1, 7)
    _finite(poses, record=record, field="pose", ids=ids)
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    bad = np.abs(norms - 1.0) > QUATERNION_TOLERANCE
    if bad.any():
        i = int(np.argmax(bad))
        raise ValidationError(f"the quaternion of {ids[i]!r} has norm {norms[i]:.6g}, not 1",
                              record=record, field="pose")


def validate_bulk(
    catalogue: Catalogue,
    nodes: Mapping[str, pa.Table],
    edges: Mapping[Layer, Mapping[tuple[str, str], pa.Table]],
    *,
    existing: Mapping[str, tuple[str, int]],
    existing_parent: Mapping[str, str | None],
) -> None:
    """Check conformed tables against each other and the mission's existing nodes.

    ``existing`` maps the mission's ids to (table, row); ``existing_parent`` gives their parents.
    """
    table_of: dict[str, str] = {nid: table for nid, (table, _) in existing.items()}
    parent_of: dict[str, str | None] = dict(existing_parent)
    for table, data in nodes.items():
        ids = data.column("id").to_pylist()
        if any(i is None for i in ids):
            raise ValidationError("ids must not be null", record=table, field="id")
        if len(set(ids)) != len(ids):
            counts = pc.value_counts(data.column("id")).to_pylist()
            dup = next(c["values"] for c in counts if c["counts"] > 1)
            raise ValidationError(f"id {dup!r} appears more than once", record=table, field="id")
        taken = [i for i in ids if i in table_of]
        if taken:
            raise ValidationError(f"id {taken[0]!r} is already in the mission", record=table,
                                  field="id")
        for i, p in zip(ids, data.column("parent").to_pylist(), strict=True):
            table_of[i] = table
            parent_of[i] = p
        if data.num_rows:
            pos = data.column("position")
            if pos.null_count:
                raise ValidationError("positions must not be null", record=table,
                                      field="position")
            flat = pos.combine_chunks().flatten().to_numpy(zero_copy_only=False)
            _finite(flat.reshape(-1, 3), record=table, field="position", ids=ids)
            created = data.column("t_created").to_numpy(zero_copy_only=False).astype(float)
            _finite(created, record=table, field="t_created", ids=ids)
            if "pose" in data.column_names:
                _unit_poses(data, record=table, ids=ids)
            removed = data.column("t_removed").to_numpy(zero_copy_only=False).astype(float)
            early = ~np.isnan(removed) & (removed < created)
            if early.any():
                raise ValidationError(
                    f"t_removed before t_created for {ids[int(np.argmax(early))]!r}",
                    record=table, field="t_removed",
                )
        if "status" in data.column_names:
            allowed = {s.value for s in catalogue.statuses}
            bad = set(data.column("status").to_pylist()) - allowed
            if bad:
                raise ValidationError(f"unknown status {sorted(map(str, bad))}", record=table,
                                      field="status")
        if "confidence" in data.column_names:
            conf = data.column("confidence").to_numpy(zero_copy_only=False).astype(float)
            if ((conf < 0) | (conf > 1)).any():
                raise ValidationError("confidence must lie in [0, 1]", record=table,
                                      field="confidence")
    for table, data in nodes.items():
        if table == AGENT_TABLE:
            continue
        want = catalogue.node(table).layer
        if want is None:
            raise ValidationError(f"{table} is not a table of the LSG's layers", record=table)
        want_table = want.parent_table
        for i, p in zip(data.column("id").to_pylist(), data.column("parent").to_pylist(),
                        strict=True):
            if table_of.get(p) != want_table:
                raise ValidationError(
                    f"parent {p!r} of {i!r} is not a {want_table} of this mission", record=table,
                    field="parent",
                )
    for layer, groups in edges.items():
        seen: set[tuple[object, object]] = set()
        for (src, dst), data in groups.items():
            name = layer.edge_table
            rule = catalogue.edge_rule(layer, src, dst)
            if rule is None:
                raise ValidationError(f"{name} cannot join {src} to {dst}", record=name)
            kinds = set(pc.unique(data.column("kind")).to_pylist())
            allowed = {k.value for k in rule.kinds}
            if kinds - allowed:
                raise ValidationError(
                    f"{src}–{dst} edges must be {' or '.join(sorted(allowed))}, got "
                    f"{sorted(map(str, kinds - allowed))}", record=name, field="kind")
            weights = data.column("weight").to_numpy(zero_copy_only=False).astype(float)
            symbolic = pc.fill_null(pc.equal(data.column("kind"), EdgeKind.SYMBOLIC.value),
                                    False).to_numpy(zero_copy_only=False)
            if not np.isnan(weights[symbolic]).all():
                raise ValidationError("symbolic edges carry no weight", record=name,
                                      field="weight")
            rest = weights[~symbolic]
            if not (np.isfinite(rest) & (rest >= 0)).all():
                raise ValidationError("weights must be finite and non-negative", record=name,
                                      field="weight")
            for u, v in zip(data.column("from").to_pylist(), data.column("to").to_pylist(),
                            strict=True):
                pair = (u, v) if str(u) < str(v) else (v, u)
                if pair in seen:
                    raise ValidationError(f"edge {_short(u)}–{_short(v)} appears more than once",
                                          record=name)
                seen.add(pair)
                for end in (u, v):
                    if end not in table_of:
                        raise ValidationError(
                            f"edge {_short(u)}–{_short(v)}: node {_short(end)} does not exist "
                            "(neither in the data nor in the mission)", record=name)
                if table_of.get(u) != src or table_of.get(v) != dst:
                    raise ValidationError(
                        f"edge {_short(u)}–{_short(v)}: its ends are a {table_of[u]} and a "
                        f"{table_of[v]}; the rows say {src} and {dst}", record=name)
                same_graph = parent_of.get(v) == u if src != dst else (
                    parent_of.get(u) == parent_of.get(v)
                )
                if not same_graph:
                    raise ValidationError(f"edge {u!r}–{v!r} crosses local graphs", record=name)
            created = data.column("t_created").to_numpy(zero_copy_only=False).astype(float)
            if not np.isfinite(created).all() or math.isnan(float(np.sum(created))):
                raise ValidationError("t_created must be finite", record=name, field="t_created")


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
