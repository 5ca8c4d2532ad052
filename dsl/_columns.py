"""What questions return: the tables and columns of ``list``, ``nearest`` and ``show``, taken
from the schema's catalogue (:class:`lsg_db.Catalogue`, read from ``schema/lsg.cypher``).

A column added to a node table in the schema shows up here without a change: ``show`` returns
every column of the node's table, ``list`` and ``nearest`` the table's own scalar attributes.
The query language's few names of its own are the rules below, not a second copy of the
tables:

* ``mask_area`` is shown as ``area``, ``level_index`` and ``pose_index`` as ``index`` (the
  names the filters use);
* ``parent`` is shown as the layer above (``target`` of a level, ``level`` of a pose, ``pose``
  of a feature, ``agent`` of a target); the agent has none;
* ``status`` is the target's status at the question's time (an expression, see
  :mod:`dsl._cypher`);
* ``list`` leaves out the bookkeeping (``t_*``, ``removed_reason``), the image columns, arrays
  and a target's parent (always the agent); ``show`` has them all.
"""

from __future__ import annotations

from lsg_db import Catalogue, Column, Layer, LSGView, MissionStore, NodeTable, default_catalogue

__all__ = ["STATUS", "catalogue_for", "list_columns", "show_columns", "table_name"]

#: Placeholder for the status expression in a column's Cypher (``{status}``).
STATUS = "{status}"

_SHOWN_AS = {"mask_area": "area", "level_index": "index", "pose_index": "index"}
_PARENT_AS = {"Target": "agent", "Level": "target", "Pose": "level", "Feature": "pose"}
_BOOKKEEPING = frozenset({"removed_reason"})

#: A column as a question returns it: (name in the answer, Cypher expression).
Returned = tuple[str, str]


def catalogue_for(view: LSGView) -> Catalogue:
    """The catalogue of the mission ``view`` reads (this lsg-db's schema for a past view,
    which does not carry its store's)."""
    if isinstance(view, MissionStore):
        return view.catalogue
    return default_catalogue()


def table_name(catalogue: Catalogue, layer: Layer) -> str:
    """The node table of ``layer``'s nodes."""
    return catalogue.table(layer).name


def _returned(table: NodeTable, column: Column) -> Returned | None:
    name = column.name
    if name == "parent":
        shown = _PARENT_AS.get(table.name)
        return None if shown is None else (shown, "n.parent")
    if name == "status":
        return ("status", STATUS)
    return (_SHOWN_AS.get(name, name), f"n.{name}")


def show_columns(catalogue: Catalogue, table: str) -> tuple[Returned, ...]:
    """Every column of node table ``table``, in the schema's order."""
    node_table = catalogue.node(table)
    out = [_returned(node_table, c) for c in node_table.columns]
    return tuple(r for r in out if r is not None)


def list_columns(catalogue: Catalogue, layer: Layer) -> tuple[Returned, ...]:
    """The columns ``list`` and ``nearest`` return for ``layer``: id, label, the table's own
    scalar attributes (schema order), then the parent (none for targets)."""
    table = catalogue.table(layer)
    own: list[Returned] = []
    parent: list[Returned] = []
    for c in table.columns:
        if c.is_array or c.name.startswith(("t_", "image")) or c.name in _BOOKKEEPING:
            continue
        if c.name == "parent":
            if layer is not Layer.TARGET:
                found = _returned(table, c)
                parent = [found] if found is not None else []
            continue
        found = _returned(table, c)
        if found is not None:
            own.append(found)
    return (*own, *parent)
