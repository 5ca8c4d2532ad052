"""Schema version 3: a target's ``mesh`` column, from the record to Parquet, and ``lsg migrate``
taking a real version-2 mission (made with the version-2 DDL as it shipped) to version 3."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from adapters._cli import main
from lsg_db import (
    EdgeKind,
    MissionStore,
    Schema,
    SchemaVersionError,
    Target,
    TargetEdge,
    ValidationError,
    check_mesh_path,
    default_schema,
    export_parquet,
    import_parquet,
)

V2_SCHEMA = Path(__file__).parent / "data" / "schema-v2"

#: A small valid PLY (one triangle): an export carries the mesh files its targets name.
PLY = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
       b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
       b"end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")


def _write_mesh(mission: Path, name: str) -> None:
    (mission / "meshes").mkdir(exist_ok=True)
    (mission / "meshes" / name).write_bytes(PLY)


def _car(label: str, x: float, mesh: str | None = None) -> Target:
    return Target(label, "car", (x, 2.0, 0.8), 0.9, 500, (640, 480), mesh=mesh)


def test_the_schema_is_version_3_with_a_mesh_column() -> None:
    schema = default_schema()
    assert schema.version == 3
    assert dict(schema.node_tables()["Target"])["mesh"] == "STRING"
    v2 = Schema.load(V2_SCHEMA)
    assert v2.version == 2 and "mesh" not in dict(v2.node_tables()["Target"])


def test_a_mesh_is_written_read_exported_and_imported(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as store:
        _write_mesh(tmp_path / "m", "car-0.ply")
        with store.transaction(t=1.0) as tx:
            tx.add(_car("car-0", 3.0, mesh="meshes/car-0.ply"))
            tx.add(_car("car-1", 9.0))
            for car in ("car-0", "car-1"):
                tx.add(TargetEdge(store.agent, car, EdgeKind.SYMBOLIC))
        assert store.node("car-0").properties["mesh"] == "meshes/car-0.ply"
        assert store.node("car-1").properties["mesh"] is None
        export_parquet(store, tmp_path / "ds")
    rows = pq.read_table(tmp_path / "ds" / "target").to_pylist()
    assert {r["id"]: r["mesh"] for r in rows} == {"car-0": "meshes/car-0.ply", "car-1": None}
    with import_parquet(tmp_path / "ds", tmp_path / "copy") as copy:
        assert copy.node("car-0").properties["mesh"] == "meshes/car-0.ply"
    assert (tmp_path / "copy" / "meshes" / "car-0.ply").read_bytes() == PLY


def test_lsg_migrate_takes_a_v2_mission_to_v3(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    v2 = Schema.load(V2_SCHEMA)
    with MissionStore.create(tmp_path / "m", schema=v2) as store, \
            store.transaction(t=1.0) as tx:
        tx.add(Target("car-0", "car", (3.0, 2.0, 0.8), 0.9, 500, (640, 480)))
        tx.add(TargetEdge(store.agent, "car-0", EdgeKind.SYMBOLIC))
    with pytest.raises(SchemaVersionError, match="lsg migrate"):
        MissionStore.open(tmp_path / "m")
    assert main(["migrate", str(tmp_path / "m")]) == 0
    capsys.readouterr()
    assert json.loads((tmp_path / "m" / "mission.json").read_text())["schema_version"] == 3
    with MissionStore.open(tmp_path / "m") as store:
        assert store.node("car-0").properties["mesh"] is None
        with store.transaction(t=2.0) as tx:
            tx.add(_car("car-1", 9.0, mesh="meshes/car-1.ply"))
        assert store.node("car-1").properties["mesh"] == "meshes/car-1.ply"


@pytest.mark.parametrize("bad", [
    "/etc/passwd.ply", "meshes/../../etc/passwd.ply", "../meshes/car-0.ply", "images/car-0.ply",
    "meshes/car-0.png", "meshes\\car-0.ply", "meshes/./car-0.ply", "meshes//car-0.ply",
    "meshes/car-0\n.ply", "meshes/.ply", "meshes", "x" * 2000 + ".ply", 7,
])
def test_a_hostile_mesh_path_is_refused(bad: object) -> None:
    with pytest.raises(ValidationError, match=r"car-0\.mesh"):
        check_mesh_path(bad, record="car-0")
    with pytest.raises(ValidationError, match="mesh"):
        _car("car-0", 1.0, mesh=bad)  # type: ignore[arg-type]


def test_good_mesh_paths_pass() -> None:
    for good in ("meshes/car-0.ply", "meshes/target-a-car-0.ply", "meshes/sub/car-0.ply"):
        assert check_mesh_path(good) == good


def _hostile_dataset(tmp_path: Path, mesh: str) -> Path:
    with MissionStore.create(tmp_path / "m") as store:
        _write_mesh(tmp_path / "m", "car-0.ply")
        with store.transaction(t=1.0) as tx:
            tx.add(_car("car-0", 3.0, mesh="meshes/car-0.ply"))
            tx.add(TargetEdge(store.agent, "car-0", EdgeKind.SYMBOLIC))
        export_parquet(store, tmp_path / "ds")
    part = next((tmp_path / "ds" / "target").glob("*/part-0.parquet"))
    table = pq.read_table(part)
    meta = table.schema.metadata
    i = table.column_names.index("mesh")
    table = table.set_column(i, "mesh", pa.array([mesh], pa.string()))
    pq.write_table(table.replace_schema_metadata(meta), part)
    return tmp_path / "ds"


def test_import_refuses_a_mesh_path_outside_the_mission(tmp_path: Path) -> None:
    ds = _hostile_dataset(tmp_path, "meshes/../../../etc/passwd.ply")
    with pytest.raises(ValidationError, match="mesh"):
        import_parquet(ds, tmp_path / "copy").close()
