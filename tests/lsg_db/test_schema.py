"""The schema files, the version check and the migrations convention."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from lsg_db import MissionStore, Schema, SchemaVersionError, default_schema, migrate_mission
from lsg_db._schema import SCHEMA_DIR


def test_schema_file_declares_the_public_names() -> None:
    schema = default_schema()
    assert schema.version == 3
    nodes, rels = schema.node_tables(), schema.rel_tables()
    assert {"Agent", "Target", "Level", "Pose", "Feature"} <= nodes.keys()
    assert set(rels) == {"TARGET_EDGE", "LEVEL_EDGE", "POSE_EDGE", "FEATURE_EDGE"}
    for table in ("Agent", "Target", "Level", "Pose", "Feature"):
        cols = dict(nodes[table])
        assert cols["id"] == "STRING" and cols["position"] == "DOUBLE[3]"
        assert {"label", "parent", "t_created", "t_removed"} <= cols.keys()
    assert dict(nodes["Pose"])["pose"] == "DOUBLE[7]"
    assert dict(nodes["Target"])["status"] == "STRING"
    assert dict(nodes["Target"])["mesh"] == "STRING"  # since version 3
    for cols in rels.values():
        assert [c for c, _ in cols] == ["kind", "weight", "t_created"]


NOW = default_schema().version
NEXT = NOW + 1


def v3_schema(tmp_path: Path) -> Schema:
    """The next schema version (``NEXT``): Target gains an ``occluded`` flag."""
    d = tmp_path / f"schema-v{NEXT}"
    shutil.copytree(SCHEMA_DIR, d)
    text = (d / "lsg.cypher").read_text()
    text = text.replace(f"schema, version {NOW}.", f"schema, version {NEXT}.")
    head, tail = text.split("\n);\n\nCREATE NODE TABLE Level", 1)
    text = head + ",\n    occluded BOOLEAN\n);\n\nCREATE NODE TABLE Level" + tail
    (d / "lsg.cypher").write_text(text)
    (d / "migrations" / f"v{NOW}_to_v{NEXT}.cypher").write_text(
        "// add the occlusion flag\nALTER TABLE Target ADD occluded BOOLEAN DEFAULT false;\n")
    return Schema.load(d)


def test_migration_from_v2_to_v3(two_car_path: Path, tmp_path: Path) -> None:
    """The current version to the next one (the names are those of the first such step)."""
    shutil.copytree(two_car_path, tmp_path / "m")
    v3 = v3_schema(tmp_path)
    assert v3.version == NEXT and "occluded" in dict(v3.node_tables()["Target"])
    with pytest.raises(SchemaVersionError, match="lsg migrate"):
        MissionStore.open(tmp_path / "m", schema=v3)
    assert migrate_mission(tmp_path / "m", schema=v3) == 1
    assert json.loads((tmp_path / "m" / "mission.json").read_text())["schema_version"] == NEXT
    with MissionStore.open(tmp_path / "m", schema=v3, read_only=True) as store:
        rows = store.query("MATCH (t:Target) RETURN t.id, t.occluded ORDER BY t.id").to_pylist()
        assert [r["t.occluded"] for r in rows] == [False, False, False]
    assert migrate_mission(tmp_path / "m", schema=v3) == 0
    with pytest.raises(SchemaVersionError, match="upgrade lsg-db"):
        MissionStore.open(tmp_path / "m")  # this lsg-db only knows version NOW


def test_missing_migration_step(two_car_path: Path, tmp_path: Path) -> None:
    shutil.copytree(two_car_path, tmp_path / "m")
    v3 = v3_schema(tmp_path)
    (v3.directory / "migrations" / f"v{NOW}_to_v{NEXT}.cypher").unlink()
    with pytest.raises(SchemaVersionError,
                       match=f"no migration from schema version {NOW} to {NEXT}"):
        migrate_mission(tmp_path / "m", schema=Schema(v3.directory, v3.version, v3.statements))


def test_badly_named_migration_is_rejected(tmp_path: Path) -> None:
    d = tmp_path / "schema-bad"
    shutil.copytree(SCHEMA_DIR, d)
    (d / "migrations" / "upgrade.cypher").write_text("RETURN 1;")
    with pytest.raises(SchemaVersionError, match="v<N>_to_v<N"):
        Schema.load(d)
