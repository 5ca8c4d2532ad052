"""The catalogue read from the DDL agrees with what the engine itself reports about the tables."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pytest

from lsg_db import (
    EDGE_KINDS,
    EdgeKind,
    EdgeShape,
    Layer,
    MissionStore,
    Schema,
    ValidationError,
    catalogue_of,
    default_catalogue,
)


def test_catalogue_matches_the_engines_table_info(store: MissionStore) -> None:
    cat = store.catalogue
    assert cat is default_catalogue()
    shown = {r["name"]: r["type"] for r in store.query("CALL show_tables() RETURN *").to_pylist()}
    assert {n for n, t in shown.items() if t == "NODE"} == set(cat.node_tables)
    assert {n for n, t in shown.items() if t == "REL"} == set(cat.rel_tables)
    for name, table in cat.node_tables.items():
        info = store.query(f"CALL table_info('{name}') RETURN *").to_pylist()
        assert [(r["name"], r["type"], r["primary key"]) for r in info] == [
            (c.name, c.type, c.primary_key) for c in table.columns
        ], name
    for name, rel in cat.rel_tables.items():
        pairs = store.query(f"CALL show_connection('{name}') RETURN *").to_pylist()
        assert sorted((p["source table name"], p["destination table name"]) for p in pairs) == \
            sorted((r.from_table, r.to_table) for r in rel.rules), name
        info = store.query(f"CALL table_info('{name}') RETURN *").to_pylist()
        assert [r["name"] for r in info] == list(rel.names)


def test_layers_arrays_and_rules() -> None:
    cat = default_catalogue()
    assert [t.name for t in cat.lsg_tables] == ["Agent", "Target", "Level", "Pose", "Feature"]
    assert cat.node("Agent").layer is Layer.TARGET and cat.node("LSGMeta").layer is None
    assert cat.events is not None and cat.events.layer is None
    target = cat.table(Layer.TARGET)
    arrays = {c.name: c.width for c in target.columns if c.is_array}
    assert arrays == {"position": 3, "polygon_x": None, "polygon_y": None}
    assert target.column("position").arrow == pa.list_(pa.float64(), 3)
    assert cat.table(Layer.POSE).column("pose").arrow == pa.list_(pa.float64(), 7)
    rule = cat.edge_rule(Layer.TARGET, "Target", "Target")
    assert rule is not None and rule.shape is EdgeShape.SIBLING
    assert rule.kinds == {EdgeKind.TRAVERSAL}
    assert cat.edge_rule(Layer.TARGET, "Target", "Agent") is None  # direction matters
    assert cat.edge_rule(Layer.FEATURE, "Feature", "Feature") is None
    assert all(r.kinds == EDGE_KINDS[(layer, r.shape)]
               for layer in Layer for r in cat.edge_rules(layer))
    with pytest.raises(ValidationError, match="no column 'colour'"):
        target.column("colour")


def _schema_with(tmp_path: Path, old: str, new: str) -> Schema:
    d = tmp_path / "schema"
    d.mkdir()
    text = default_catalogue().schema.directory.joinpath("lsg.cypher").read_text()
    assert old in text
    (d / "lsg.cypher").write_text(text.replace(old, new))
    return Schema.load(d)


def test_a_rel_pair_outside_the_rules_is_refused(tmp_path: Path) -> None:
    bad = _schema_with(tmp_path, "FROM Pose TO Feature,",
                       "FROM Pose TO Feature,\n    FROM Target TO Feature,")
    with pytest.raises(ValidationError, match="joins Target to Feature"):
        catalogue_of(bad)


def test_an_unmapped_type_is_refused(tmp_path: Path) -> None:
    bad = _schema_with(tmp_path, "    mask_area INT64,\n    image_width",
                       "    mask_area BLOB,\n    image_width")
    with pytest.raises(ValidationError, match="BLOB"):
        catalogue_of(bad)
