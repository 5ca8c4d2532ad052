"""The schema catalogue: every table, column, type and edge rule, read from ``schema/lsg.cypher``.

Why read the DDL rather than generate it: the ``.cypher`` file is what the engine runs, what a
migration is diffed against and what a reader of the repository looks at first; a Python table
that generated it would be a second place to read, and a hand-written DDL beside a Python table
is the duplication this module removes. So the file stays the one place a column is declared,
and this module parses it (one ``CREATE NODE TABLE`` / ``CREATE REL TABLE`` statement at a time)
into typed descriptions that every reader and writer of lsg-db takes its columns from: the
transaction's row builders, the mirror's bulk load, the Parquet exporter and importer, the bulk
validator, the DSL's Cypher compiler and the constructor's recovery queries.

What the DDL cannot say comes from the LSG rules themselves, in one place each: a table's layer
is the :class:`~lsg_db.Layer` whose ``table`` it is (the Agent belongs to the Target layer, the
parent of the Target graph); an edge's *shape* follows from its FROM/TO pair (the layer's parent
table to its own table: parent–child; own table to own table: siblings); the edge kinds each
shape allows are the paper's (:data:`EDGE_KINDS`); the statuses are :class:`~lsg_db.Status`.

Examples
--------
>>> from lsg_db import Layer, default_catalogue
>>> cat = default_catalogue()
>>> cat.table(Layer.POSE).column("pose").type
'DOUBLE[7]'
>>> [(r.from_table, r.to_table, r.shape.value) for r in cat.edge_rules(Layer.TARGET)]
[('Agent', 'Target', 'parent'), ('Target', 'Target', 'sibling')]
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

import pyarrow as pa

from ._errors import ValidationError
from ._events import EVENT_TABLE
from ._model import AGENT_TABLE, EdgeKind, Layer, Status
from ._schema import Schema, default_schema

__all__ = [
    "CORE_COLUMNS",
    "EDGE_KINDS",
    "Catalogue",
    "Column",
    "EdgeRule",
    "EdgeShape",
    "NodeTable",
    "RelTable",
    "catalogue_of",
    "default_catalogue",
]

#: Columns every LSG node table (Agent, Target, Level, Pose, Feature) declares.
CORE_COLUMNS = ("id", "label", "parent", "t_created", "t_removed", "removed_reason", "position")


class EdgeShape(Enum):
    """Where an edge sits in its local graph."""

    PARENT = "parent"  # the local graph's parent (frontier node) to one of its children
    SIBLING = "sibling"  # two children of one local graph


#: The edge kinds each layer allows per shape (the LSG construction rules).
EDGE_KINDS: Mapping[tuple[Layer, EdgeShape], frozenset[EdgeKind]] = {
    (Layer.TARGET, EdgeShape.PARENT): frozenset({EdgeKind.SYMBOLIC}),
    (Layer.TARGET, EdgeShape.SIBLING): frozenset({EdgeKind.TRAVERSAL}),
    (Layer.LEVEL, EdgeShape.PARENT): frozenset({EdgeKind.SYMBOLIC}),
    (Layer.LEVEL, EdgeShape.SIBLING): frozenset({EdgeKind.WEIGHTED}),
    (Layer.POSE, EdgeShape.PARENT): frozenset({EdgeKind.WEIGHTED}),
    (Layer.POSE, EdgeShape.SIBLING): frozenset({EdgeKind.WEIGHTED}),
    (Layer.FEATURE, EdgeShape.PARENT): frozenset({EdgeKind.SYMBOLIC}),
}

_SCALARS: Mapping[str, pa.DataType] = {
    "STRING": pa.string(),
    "DOUBLE": pa.float64(),
    "FLOAT": pa.float32(),
    "INT64": pa.int64(),
    "INT32": pa.int32(),
    "INT16": pa.int16(),
    "INT8": pa.int8(),
    "BOOLEAN": pa.bool_(),
}
_TYPE = re.compile(r"^([A-Z0-9]+)(?:\[(\d*)\])?$")


@dataclass(frozen=True, slots=True)
class Column:
    """One column as the DDL declares it.

    ``type`` is the Cypher type (``DOUBLE[3]``); ``base`` its element type (``DOUBLE``);
    ``is_array`` whether it is a list, ``width`` its fixed length (None for ``DOUBLE[]`` and for
    scalars).
    """

    name: str
    type: str
    base: str
    is_array: bool
    width: int | None
    primary_key: bool = False

    @property
    def arrow(self) -> pa.DataType:
        """The Arrow type of the column (fixed-size lists for ``T[n]``)."""
        element = _SCALARS[self.base]
        if not self.is_array:
            return element
        return pa.list_(element, self.width) if self.width is not None else pa.list_(element)


@dataclass(frozen=True, slots=True)
class NodeTable:
    """A node table: its columns in DDL order and the LSG layer it belongs to (None for the
    metadata and event tables)."""

    name: str
    columns: tuple[Column, ...]
    layer: Layer | None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)

    def has(self, name: str) -> bool:
        return any(c.name == name for c in self.columns)

    def column(self, name: str) -> Column:
        for c in self.columns:
            if c.name == name:
                return c
        raise ValidationError(f"table {self.name} has no column {name!r} (it has "
                              f"{', '.join(self.names)})", record=self.name, field=name)

    @property
    def arrow_schema(self) -> pa.Schema:
        """The Arrow schema of the table's rows, columns in DDL order."""
        return pa.schema([(c.name, c.arrow) for c in self.columns])


@dataclass(frozen=True, slots=True)
class EdgeRule:
    """Which node tables an edge of ``layer`` may join, in which direction, with which kinds."""

    layer: Layer
    from_table: str
    to_table: str
    shape: EdgeShape
    kinds: frozenset[EdgeKind]


@dataclass(frozen=True, slots=True)
class RelTable:
    """A relationship table: its layer, its FROM/TO pairs as edge rules, its property columns."""

    name: str
    layer: Layer
    rules: tuple[EdgeRule, ...]
    columns: tuple[Column, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)


def _column(table: str, name: str, typ: str, primary_key: bool) -> Column:
    m = _TYPE.match(typ)
    if not m or m.group(1) not in _SCALARS:
        raise ValidationError(
            f"column {name!r} has type {typ}, which lsg-db does not map to Arrow (known: "
            f"{', '.join(_SCALARS)} and their arrays)", record=table, field=name,
        )
    is_array = m.group(2) is not None
    width = int(m.group(2)) if m.group(2) else None
    return Column(name, typ, m.group(1), is_array, width, primary_key=primary_key)


def _layer_of(table: str) -> Layer | None:
    if table == AGENT_TABLE:
        return Layer.TARGET
    return next((layer for layer in Layer if layer.table == table), None)


class Catalogue:
    """Everything lsg-db knows about a schema's tables, from its DDL.

    Build it with :func:`default_catalogue` (the schema this lsg-db writes) or
    :func:`catalogue_of` (any :class:`~lsg_db.Schema`, e.g. a test's next version).
    """

    def __init__(self, schema: Schema) -> None:
        self.schema = schema
        nodes: dict[str, NodeTable] = {}
        rels: dict[str, RelTable] = {}
        for decl in schema.declarations():
            name = decl.name
            cols = tuple(_column(name, *c) for c in decl.columns)
            if decl.kind == "NODE":
                nodes[name] = NodeTable(name, cols, _layer_of(name))
                continue
            layer = next((la for la in Layer if la.edge_table == name), None)
            if layer is None:
                raise ValidationError(f"relationship table {name} belongs to no layer "
                                      f"(expected one of {[la.edge_table for la in Layer]})")
            rules: list[EdgeRule] = []
            for src, dst in decl.pairs:
                if (src, dst) == (layer.parent_table, layer.table):
                    shape = EdgeShape.PARENT
                elif (src, dst) == (layer.table, layer.table):
                    shape = EdgeShape.SIBLING
                else:
                    raise ValidationError(
                        f"{name} joins {src} to {dst}; a {layer.name.title()} edge joins "
                        f"{layer.parent_table} to {layer.table} or {layer.table} to "
                        f"{layer.table}", record=name,
                    )
                kinds = EDGE_KINDS.get((layer, shape))
                if kinds is None:
                    raise ValidationError(f"the {layer.name.title()} layer has no "
                                          f"{shape.value} edges ({src} to {dst})", record=name)
                rules.append(EdgeRule(layer, src, dst, shape, kinds))
            rels[name] = RelTable(name, layer, tuple(rules), cols)
        for layer in Layer:
            for table in {layer.table, layer.parent_table}:
                if table not in nodes:
                    raise ValidationError(f"the schema has no {table} node table")
                missing = [c for c in CORE_COLUMNS if not nodes[table].has(c)]
                if missing:
                    raise ValidationError(f"{table} lacks the columns {missing}", record=table)
            if layer.edge_table not in rels:
                raise ValidationError(f"the schema has no {layer.edge_table} table")
        self._nodes = nodes
        self._rels = rels

    @property
    def version(self) -> int:
        return self.schema.version

    @property
    def node_tables(self) -> Mapping[str, NodeTable]:
        """Every node table by name, in DDL order (metadata and events included)."""
        return dict(self._nodes)

    @property
    def rel_tables(self) -> Mapping[str, RelTable]:
        """Every relationship table by name, in DDL order."""
        return dict(self._rels)

    @functools.cached_property
    def lsg_tables(self) -> tuple[NodeTable, ...]:
        """The node tables of the LSG's layers (Agent, Target, Level, Pose, Feature)."""
        return tuple(t for t in self._nodes.values() if t.layer is not None)

    @property
    def events(self) -> NodeTable | None:
        """The mission event table (None in a schema before version 2)."""
        return self._nodes.get(EVENT_TABLE)

    @property
    def statuses(self) -> frozenset[Status]:
        """The statuses a target's ``status`` column may hold."""
        return frozenset(Status)

    def node(self, name: str) -> NodeTable:
        """A node table by name."""
        try:
            return self._nodes[name]
        except KeyError:
            raise ValidationError(f"the schema has no node table {name!r} (it has "
                                  f"{', '.join(self._nodes)})") from None

    def table(self, layer: Layer) -> NodeTable:
        """The node table of ``layer``'s own nodes (``Target`` for :attr:`Layer.TARGET`)."""
        return self._nodes[layer.table]

    def edges(self, layer: Layer) -> RelTable:
        """The relationship table of ``layer``'s edges."""
        return self._rels[layer.edge_table]

    def edge_rules(self, layer: Layer) -> tuple[EdgeRule, ...]:
        """The FROM/TO pairs a ``layer`` edge may join, as rules."""
        return self._rels[layer.edge_table].rules

    def edge_rule(self, layer: Layer, from_table: str, to_table: str) -> EdgeRule | None:
        """The rule for a ``layer`` edge from ``from_table`` to ``to_table`` (None: not allowed
        in that direction)."""
        for rule in self.edge_rules(layer):
            if (rule.from_table, rule.to_table) == (from_table, to_table):
                return rule
        return None


@functools.cache
def catalogue_of(schema: Schema) -> Catalogue:
    """The catalogue of ``schema`` (built once per schema)."""
    return Catalogue(schema)


def default_catalogue() -> Catalogue:
    """The catalogue of the schema this lsg-db writes (``schema/lsg.cypher``)."""
    return catalogue_of(default_schema())
