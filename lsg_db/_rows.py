"""Rows from records, and the statements that write them, both taken from the catalogue.

A record's column values are found by name: for each column of its table the value is, in order,
what the writer computes (id, parent, time, status, image path), the record's attribute named in
its ``column_fields`` (``class`` is the attribute ``cls``), or its attribute of the column's own
name; columns the record does not have stay NULL. So a column added to the schema file is written
as soon as the record has a field of that name: no list of columns to keep in step here.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from enum import Enum
from typing import Any

import numpy as np

from ._catalogue import NodeTable, RelTable

__all__ = ["create_edges_statement", "create_rows_statement", "record_row"]


_ABSENT = object()


def _db_value(value: Any) -> Any:
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, tuple | list | np.ndarray):
        return [_db_value(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def record_row(table: NodeTable | RelTable, record: object,
               computed: Mapping[str, Any]) -> dict[str, Any]:
    """The row of ``record`` for ``table``: every column it has a value for (``computed``
    first, then the record's fields). Columns the record does not have are left out (they stay
    NULL, and a shorter statement compiles faster), and so is an array column without a value,
    so that the engine types the parameter from the rows that have it."""
    fields: Mapping[str, str] = getattr(record, "column_fields", {})
    row: dict[str, Any] = {}
    for column in table.columns:
        name = column.name
        if name in computed:
            value = computed[name]
        else:
            value = getattr(record, fields.get(name, name), _ABSENT)
            if value is _ABSENT:  # not the record's: left NULL, and out of the statement
                continue
        value = _db_value(value)
        if value is None and column.is_array:
            continue
        row[name] = value
    return row


def _value(table: NodeTable | RelTable, name: str) -> str:
    column = next(c for c in table.columns if c.name == name)
    if column.is_array or column.base == "STRING":
        return f"r.{name}"
    return f"CAST(r.{name} AS {column.type})"  # an all-NULL column would be typed STRING


@functools.cache
def create_rows_statement(table: NodeTable, keys: tuple[str, ...]) -> str:
    """One statement creating a node for every row of ``$rows`` (rows with the columns
    ``keys``)."""
    props = ", ".join(f"{k}: {_value(table, k)}" for k in keys)
    return f"UNWIND $rows AS r CREATE (:{table.name} {{{props}}})"


@functools.cache
def create_edges_statement(rel: RelTable, from_table: str, to_table: str,
                           keys: tuple[str, ...]) -> str:
    """One statement creating an edge for every row of ``$rows`` (ends ``u`` and ``v``, and the
    property columns ``keys``)."""
    props = ", ".join(f"{k}: {_value(rel, k)}" for k in keys)
    return (
        f"UNWIND $rows AS r MATCH (a:{from_table} {{id: r.u}}), (b:{to_table} {{id: r.v}}) "
        f"CREATE (a)-[:{rel.name} {{{props}}}]->(b)"
    )
