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

from ._errors import ValidationError
from ._model import AGENT_TABLE, EdgeKind, Layer, Status
from ._schema import Schema

__all__ = ["arrow_schema", "conform_edges", "conform_nodes", "validate_bulk"]

_TYPES = {
    "STRING": pa.string(),
    "DOUBLE": pa.float64(),
    "INT64": pa.int64(),
    "DOUBLE[3]": pa.list_(pa.float64(), 3),
    "DOUBLE[7]": pa.list_(pa.float64(), 7),
    "DOUBLE[]": pa.list_(pa.float64()),
}
EDGE_COLUMNS = ("from", "to", "kind", "weight", "t_created")
_PARENT_EDGE = {
    Layer.TARGET: (AGENT_TABLE, "Target"),
    Layer.LEVEL: ("Target", "Level"),
    Layer.POSE: ("Level", "Pose"),
    Layer.FEATURE: ("Pose", "Feature"),
}
_SIBLING_KIND = {
    Layer.TARGET: EdgeKind.TRAVERSAL,
    Layer.LEVEL: EdgeKind.WEIGHTED,
    Layer.POSE: EdgeKind.WEIGHTED,
}
_PARENT_KIND = {
    Layer.TARGET: EdgeKind.SYMBOLIC,
    Layer.LEVEL: EdgeKind.SYMBOLIC,
    Layer.POSE: EdgeKind.WEIGHTED,
    Layer.FEATURE: EdgeKind.SYMBOLIC,
}


def arrow_schema(schema: Schema, table: str) -> pa.Schema:
    """The Arrow schema of a node table, columns in DDL order."""
    cols = schema.node_tables()[table]
    return pa.schema([(name, _TYPES[typ]) for name, typ in cols])


def conform_nodes(schema: Schema, table: str, data: pa.Table) -> pa.Table:
    """Cast ``data`` to the node table's columns and types (missing optional columns null)."""
    target = arrow_schema(schema, table)
    arrays = []
    for f in target:
        if f.name in data.column_names:
            try:
                arrays.append(data.column(f.name).cast(f.type))
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
                raise ValidationError(
                    f"column {f.name!r} cannot be read as {f.type}: {exc}", record=table
                ) from exc
        elif f.name in ("id", "label", "t_created", "position") or (
            f.name == "parent" and table != AGENT_TABLE
        ):
            raise ValidationError(f"column {f.name!r} is missing", record=table)
        else:
            arrays.append(pa.nulls(data.num_rows, f.type))
    return pa.Table.from_arrays(arrays, schema=target)


def conform_edges(data: pa.Table, *, record: str) -> pa.Table:
    """Cast edge rows to (from, to, kind, weight, t_created)."""
    types = (pa.string(), pa.string(), pa.string(), pa.float64(), pa.float64())
    arrays = []
    for name, typ in zip(EDGE_COLUMNS, types, strict=True):
        if name not in data.column_names:
            raise ValidationError(f"column {name!r} is missing", record=record)
        arrays.append(data.column(name).cast(typ))
    return pa.Table.from_arrays(arrays, names=list(EDGE_COLUMNS))


def _finite(values: np.ndarray, *, record: str, field: str, ids: list[str]) -> None:
    bad = ~np.isfinite(values)
    if values.ndim > 1:
        bad = bad.any(axis=tuple(range(1, values.ndim)))
    if bad.any():
        raise ValidationError(
            f"must be finite; {int(bad.sum())} rows are not, first {ids[int(np.argmax(bad))]!r}",
            record=record, field=field,
        )


def validate_bulk(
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
            removed = data.column("t_removed").to_numpy(zero_copy_only=False).astype(float)
            early = ~np.isnan(removed) & (removed < created)
            if early.any():
                raise ValidationError(
                    f"t_removed before t_created for {ids[int(np.argmax(early))]!r}",
                    record=table, field="t_removed",
                )
        if table == "Target":
            allowed = {s.value for s in Status}
            bad = set(data.column("status").to_pylist()) - allowed
            if bad:
                raise ValidationError(f"unknown status {sorted(map(str, bad))}", record=table,
                                      field="status")
            conf = data.column("confidence").to_numpy(zero_copy_only=False).astype(float)
            if ((conf < 0) | (conf > 1)).any():
                raise ValidationError("confidence must lie in [0, 1]", record=table,
                                      field="confidence")
    for table, data in nodes.items():
        if table == AGENT_TABLE:
            continue
        want = Layer.of_table(table).parent_table
        for i, p in zip(data.column("id").to_pylist(), data.column("parent").to_pylist(),
                        strict=True):
            if table_of.get(p) != want:
                raise ValidationError(
                    f"parent {p!r} of {i!r} is not a {want} of this mission", record=table,
                    field="parent",
                )
    for layer, groups in edges.items():
        for (src, dst), data in groups.items():
            name = layer.edge_table
            if (src, dst) not in (_PARENT_EDGE[layer], (layer.table, layer.table)):
                raise ValidationError(f"{name} cannot join {src} to {dst}", record=name)
            kind = _PARENT_KIND[layer] if src != dst else _SIBLING_KIND.get(layer)
            kinds = set(data.column("kind").to_pylist())
            if kind is None or kinds - {kind.value}:
                raise ValidationError(f"{src}–{dst} edges must be {kind}, got {kinds}",
                                      record=name, field="kind")
            weights = data.column("weight").to_numpy(zero_copy_only=False).astype(float)
            if kind is EdgeKind.SYMBOLIC:
                if not np.isnan(weights).all():
                    raise ValidationError("symbolic edges carry no weight", record=name,
                                          field="weight")
            elif not (np.isfinite(weights) & (weights >= 0)).all():
                raise ValidationError("weights must be finite and non-negative", record=name,
                                      field="weight")
            for u, v in zip(data.column("from").to_pylist(), data.column("to").to_pylist(),
                            strict=True):
                if table_of.get(u) != src or table_of.get(v) != dst:
                    raise ValidationError(f"edge {u!r}–{v!r}: ends must be a {src} and a {dst}",
                                          record=name)
                same_graph = parent_of.get(v) == u if src != dst else (
                    parent_of.get(u) == parent_of.get(v)
                )
                if not same_graph:
                    raise ValidationError(f"edge {u!r}–{v!r} crosses local graphs", record=name)
            created = data.column("t_created").to_numpy(zero_copy_only=False).astype(float)
            if not np.isfinite(created).all() or math.isnan(float(np.sum(created))):
                raise ValidationError("t_created must be finite", record=name, field="t_created")
