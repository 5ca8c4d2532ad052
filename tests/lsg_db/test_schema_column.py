"""Adding a column is a change to the schema file, its migration and the record, nothing else.

The test builds a version-3 schema in a temporary directory that gives Target an ``occluded``
flag and Pose a ``velocity`` vector, and a record subclass with the two fields. Without touching
lsg-db, the columns are written by transactions, read by ``node()``, exported to Parquet,
imported back, and an older mission gains them by migration.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import pyarrow.parquet as pq

from lsg_db import (
    EdgeKind,
    Layer,
    Level,
    LevelEdge,
    MissionStore,
    Pose,
    PoseEdge,
    Schema,
    Target,
    TargetEdge,
    catalogue_of,
    default_schema,
    export_parquet,
    import_parquet,
    migrate_mission,
)


@dataclass(frozen=True, slots=True)
class OccludedTarget(Target):
    occluded: bool = False


@dataclass(frozen=True, slots=True)
class MovingPose(Pose):
    velocity: tuple[float, float, float] | None = None


NOW = default_schema().version
NEXT = NOW + 1


def v3_schema(tmp_path: Path) -> Schema:
    """The next schema version (``NEXT``) with the two columns."""
    d = tmp_path / f"schema-v{NEXT}"
    shutil.copytree(default_schema().directory, d)
    text = (d / "lsg.cypher").read_text()
    assert f"schema, version {NOW}." in text
    text = text.replace(f"schema, version {NOW}.", f"schema, version {NEXT}.")
    head, tail = text.split("\n);\n\nCREATE NODE TABLE Level", 1)
    text = head + ",\n    occluded BOOLEAN\n);\n\nCREATE NODE TABLE Level" + tail
    text = text.replace("    pose DOUBLE[7],\n    image STRING\n);",
                        "    pose DOUBLE[7],\n    image STRING,\n    velocity DOUBLE[3]\n);")
    (d / "lsg.cypher").write_text(text)
    (d / "migrations" / f"v{NOW}_to_v{NEXT}.cypher").write_text(
        "ALTER TABLE Target ADD occluded BOOLEAN DEFAULT false;\n"
        "ALTER TABLE Pose ADD velocity DOUBLE[3];\n")
    return Schema.load(d)


def _write(store: MissionStore) -> None:
    with store.transaction(t=1.0) as tx:
        tx.add(OccludedTarget("car-0", "car", (4.0, 2.0, 0.8), 0.9, 500, (640, 480),
                              occluded=True))
        tx.add(Target("car-1", "car", (9.0, 2.0, 0.8), 0.8, 400, (640, 480)))
        for car in ("car-0", "car-1"):
            tx.add(TargetEdge(store.agent, car, EdgeKind.SYMBOLIC))
        level = tx.add(Level("car-0", 0, (4.0, 2.0, 0.8)))
        tx.add(LevelEdge("car-0", level, EdgeKind.SYMBOLIC))
        pose = tx.add(MovingPose(level, 0, (3.0, 2.0, 0.8, 0, 0, 0, 1), velocity=(0.5, 0, 0)))
        tx.add(PoseEdge(level, pose))


def _check(store: MissionStore) -> None:
    assert store.node("car-0").properties["occluded"] is True
    assert store.node("car-1").properties["occluded"] is None  # a record without the field
    assert store.node("car-0/Level-0/pose-0").properties["velocity"] == [0.5, 0.0, 0.0]
    # the mirror (which keeps no copy of these columns) serves the graph as before
    graph = store.local_graph(Layer.POSE, "car-0/Level-0")
    assert graph.ids == ("car-0/Level-0", "car-0/Level-0/pose-0")
    assert graph.pose_of("car-0/Level-0/pose-0")[0] == 3.0


def test_a_new_column_is_written_exported_and_imported(tmp_path: Path) -> None:
    v3 = v3_schema(tmp_path)
    assert catalogue_of(v3).node("Target").column("occluded").type == "BOOLEAN"
    with MissionStore.create(tmp_path / "m", schema=v3) as store:
        _write(store)
        _check(store)
        export_parquet(store, tmp_path / "ds")
    with MissionStore.open(tmp_path / "m", schema=v3, read_only=True) as store:
        _check(store)  # the mirror rebuilt from the database
    targets = pq.read_table(tmp_path / "ds" / "target").to_pylist()
    assert {r["id"]: r["occluded"] for r in targets} == {"car-0": True, "car-1": None}
    poses = pq.read_table(tmp_path / "ds" / "pose").column("velocity").to_pylist()
    assert poses == [[0.5, 0.0, 0.0]]
    with import_parquet(tmp_path / "ds", tmp_path / "copy", schema=v3) as copy:
        _check(copy)


def test_an_older_mission_gains_the_column_by_migration(tmp_path: Path) -> None:
    v3 = v3_schema(tmp_path)
    with MissionStore.create(tmp_path / "m") as store, store.transaction(t=1.0) as tx:
        tx.add(Target("car-0", "car", (4.0, 2.0, 0.8), 0.9, 500, (640, 480)))
    assert migrate_mission(tmp_path / "m", schema=v3) == 1
    assert json.loads((tmp_path / "m" / "mission.json").read_text())["schema_version"] == NEXT
    with MissionStore.open(tmp_path / "m", schema=v3) as store:
        assert store.node("car-0").properties["occluded"] is False  # the migration's default
        with store.transaction(t=2.0) as tx:
            tx.add(OccludedTarget("car-1", "car", (9.0, 2.0, 0.8), 0.8, 400, (640, 480),
                                  occluded=True))
        assert store.node("car-1").properties["occluded"] is True
