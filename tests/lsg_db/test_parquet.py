"""Parquet export, readable by DuckDB, polars and pandas, and a lossless import round trip."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

from lsg_db import (
    Layer,
    MissionExistsError,
    MissionStore,
    ValidationError,
    export_parquet,
    import_parquet,
)
from lsg_db._parquet import read_mission_tables


def test_round_trip_is_identical(two_car: MissionStore, tmp_path: Path) -> None:
    export_parquet(two_car, tmp_path / "ds")
    with import_parquet(tmp_path / "ds", tmp_path / "copy") as copy:
        nodes_a, edges_a = read_mission_tables(two_car)
        nodes_b, edges_b = read_mission_tables(copy)
        for table in nodes_a:
            assert nodes_a[table].equals(nodes_b[table]), table
        for layer in Layer:
            assert edges_a[layer].equals(edges_b[layer]), layer
        assert copy.stats() == two_car.stats()
        assert copy.timeline().equals(two_car.timeline())
        assert copy.mission_id != two_car.mission_id
        assert copy.manifest.params["imported_from"] == two_car.mission_id
        pose = "car-1/Level-0/pose-3"
        image_a, image_b = two_car.image_path(pose), copy.image_path(pose)
        assert image_a is not None and image_b is not None
        assert image_a.read_bytes() == image_b.read_bytes()


def test_embedded_images_round_trip(two_car: MissionStore, tmp_path: Path) -> None:
    export_parquet(two_car, tmp_path / "ds", embed_images=True)
    assert not (tmp_path / "ds" / "images").exists()
    table = pq.read_table(tmp_path / "ds" / "pose")
    assert "image_png" in table.column_names
    with import_parquet(tmp_path / "ds", tmp_path / "copy") as copy:
        path = copy.image_path("car-0/Level-0/pose-0")
        assert path is not None and path.read_bytes().startswith(b"\x89PNG")


def test_metadata_and_partitioning(two_car: MissionStore, tmp_path: Path) -> None:
    export_parquet(two_car, tmp_path / "ds")
    files = list((tmp_path / "ds" / "target").glob("mission_id=*/*.parquet"))
    assert len(files) == 1 and files[0].parent.name == f"mission_id={two_car.mission_id}"
    meta = pq.read_schema(files[0]).metadata
    assert meta[b"lsg_db.schema_version"] == str(two_car.schema.version).encode()
    with pytest.raises(MissionExistsError, match="already exported"):
        export_parquet(two_car, tmp_path / "ds")


def test_readable_by_duckdb_polars_pandas(two_car: MissionStore, tmp_path: Path) -> None:
    import duckdb
    import pandas as pd
    import polars as pl

    export_parquet(two_car, tmp_path / "ds")
    glob = str(tmp_path / "ds" / "feature" / "*" / "*.parquet")
    n_features = two_car.stats()[Layer.FEATURE].order_union
    rows = duckdb.sql(
        f"SELECT mission_id, count(*) FROM read_parquet('{glob}', hive_partitioning=true) "
        "GROUP BY mission_id").fetchall()
    assert rows == [(two_car.mission_id, n_features)]
    frame = pl.read_parquet(glob, hive_partitioning=True)
    assert frame.height == n_features and "mission_id" in frame.columns
    targets = pd.read_parquet(tmp_path / "ds" / "target")
    assert sorted(targets["label"]) == ["car-0", "car-1", "truck-0"]
    assert set(targets["mission_id"].astype(str)) == {two_car.mission_id}


def test_two_missions_in_one_dataset(two_car: MissionStore, tmp_path: Path) -> None:
    export_parquet(two_car, tmp_path / "ds")
    with MissionStore.create(tmp_path / "other") as other:
        export_parquet(other, tmp_path / "ds")
        with pytest.raises(ValidationError, match="holds 2 missions"):
            import_parquet(tmp_path / "ds", tmp_path / "copy")
        with import_parquet(tmp_path / "ds", tmp_path / "copy",
                            mission_id=other.mission_id) as copy:
            assert copy.local_graph(Layer.TARGET).order == 1


def test_bad_dataset_writes_nothing(two_car: MissionStore, tmp_path: Path) -> None:
    import pyarrow as pa

    export_parquet(two_car, tmp_path / "ds")
    part = next((tmp_path / "ds" / "feature").glob("*/*.parquet"))
    table = pq.read_table(part)
    bad = table.set_column(table.column_names.index("parent"), "parent",
                           pa.array(["car-9/Level-0/pose-0"] * table.num_rows))
    pq.write_table(bad, part)
    with pytest.raises(ValidationError, match="car-9/Level-0/pose-0"):
        import_parquet(tmp_path / "ds", tmp_path / "copy")
    assert not (tmp_path / "copy").exists()
