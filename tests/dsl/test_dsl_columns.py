"""Questions take their tables and columns from the schema's catalogue: a column added to the
schema is returned by ``show`` (and, when it is a scalar attribute, by ``list``) with no change
to the query language."""

from __future__ import annotations

import dataclasses

from dsl import Session
from dsl._columns import list_columns, show_columns
from lsg_db import Layer, MissionStore, catalogue_of, default_schema


def grown_catalogue():  # type: ignore[no-untyped-def]
    schema = default_schema()
    statements = []
    for s in schema.statements:
        if s.startswith("CREATE NODE TABLE Target("):
            s = s.replace("mesh STRING", "mesh STRING,\n    model STRING,\n    seen INT64[]")
        if s.startswith("CREATE NODE TABLE Feature("):
            s = s.replace("mask_area INT64", "mask_area INT64,\n    colour STRING")
        statements.append(s)
    return catalogue_of(dataclasses.replace(schema, statements=tuple(statements)))


def test_an_added_column_is_shown_and_listed() -> None:
    cat = grown_catalogue()
    target_show = [name for name, _ in show_columns(cat, "Target")]
    assert target_show[-2:] == ["model", "seen"]
    target_list = [name for name, _ in list_columns(cat, Layer.TARGET)]
    assert "model" in target_list and "seen" not in target_list  # arrays only in `show`
    assert dict(list_columns(cat, Layer.FEATURE))["colour"] == "n.colour"


def test_every_schema_column_is_shown(mission: MissionStore) -> None:
    """`show` answers with every column of the node's table (as the engine reports them)."""
    session = Session(mission)
    for node, table in (("car-1", "Target"), ("car-1/Level-0", "Level"), ("spot", "Agent")):
        result = session.run(f"show {node}")
        engine = [r["name"] for r in mission.query(f"CALL table_info('{table}') RETURN *")
                  .to_pylist()]
        renamed = {"mask_area": "area", "level_index": "index", "pose_index": "index",
                   "parent": {"Target": "agent", "Level": "target"}.get(table)}
        expected = [renamed.get(c, c) for c in engine]
        assert list(result.columns) == [c for c in expected if c is not None]
