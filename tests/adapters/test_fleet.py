"""Fleets: missions appended to one Parquet dataset as their own partitions, asked with
DuckDB (``lsg fleet``), and optionally with Spark."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from adapters._cli import main
from adapters.analysis import append_mission, check_dataset, dataset_missions, fleet_query
from lsg_db import (
    MissionExistsError,
    MissionStore,
    SchemaVersionError,
    build_two_car_example,
    default_schema,
    import_parquet,
)

INSPECTED_RATIO = """
    SELECT mission_id,
           count(*) FILTER (WHERE status = 'inspected') AS inspected,
           count(*) FILTER (WHERE status <> 'pruned') AS targets
    FROM target GROUP BY mission_id ORDER BY mission_id"""


@pytest.fixture(scope="module")
def fleet_once(tmp_path_factory: pytest.TempPathFactory,
               two_car_path: Path) -> tuple[Path, list[str]]:
    root = tmp_path_factory.mktemp("fleet")
    dataset = root / "fleet"
    ids = []
    with MissionStore.open(two_car_path, read_only=True) as store:
        append_mission(store, dataset)
        ids.append(store.mission_id)
    with build_two_car_example(root / "second", seed=3, images=False) as store:
        append_mission(store, dataset)
        ids.append(store.mission_id)
    return dataset, sorted(ids)


@pytest.fixture
def fleet(fleet_once: tuple[Path, list[str]], tmp_path: Path) -> tuple[Path, list[str]]:
    """Two missions in one dataset (a fresh copy for each test)."""
    shutil.copytree(fleet_once[0], tmp_path / "fleet")
    return tmp_path / "fleet", fleet_once[1]


def test_two_missions_in_one_dataset(fleet: tuple[Path, list[str]],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    dataset, ids = fleet
    assert dataset_missions(dataset) == ids
    for folder in ("target", "pose", "feature_edge", "missionevent"):
        assert sorted(p.name for p in (dataset / folder).iterdir()) == [
            f"mission_id={i}" for i in ids]
    assert not [p for p in dataset.iterdir() if p.name.startswith(".")]  # no staging left
    assert main(["fleet", str(dataset), "SELECT count(DISTINCT mission_id) AS n FROM pose",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"columns": ["n"], "rows": [{"n": 2}]}
    rows = fleet_query(dataset, INSPECTED_RATIO).to_pylist()
    assert rows == [{"mission_id": i, "inspected": 2, "targets": 2} for i in ids]


def test_fleet_prints_a_table(fleet: tuple[Path, list[str]],
                              capsys: pytest.CaptureFixture[str]) -> None:
    dataset, ids = fleet
    assert main(["fleet", str(dataset), "SELECT mission_id, count(*) AS poses FROM pose "
                 "WHERE t_removed IS NULL GROUP BY ALL ORDER BY 1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["mission_id", "poses"]
    assert [ln.split() for ln in lines[2:4]] == [[i, "45"] for i in ids]
    assert lines[-1] == "(2 rows)"


def test_appending_a_mission_twice_is_refused_unless_replace(
        fleet: tuple[Path, list[str]], two_car_path: Path) -> None:
    dataset, ids = fleet
    before = sorted(str(p.relative_to(dataset)) for p in dataset.rglob("*"))
    with MissionStore.open(two_car_path, read_only=True) as store:
        with pytest.raises(MissionExistsError, match="pass --replace"):
            append_mission(store, dataset)
        assert sorted(str(p.relative_to(dataset)) for p in dataset.rglob("*")) == before
        shutil.rmtree(dataset / "pose" / f"mission_id={store.mission_id}")  # damage it
        append_mission(store, dataset, replace=True)
        assert dataset_missions(dataset) == ids
        assert sorted(str(p.relative_to(dataset)) for p in dataset.rglob("*")) == before
        # the replaced partition is a complete mission again: it imports with the same LSG
        with import_parquet(dataset, dataset.parent / "back",
                            mission_id=store.mission_id) as back:
            assert back.stats() == store.stats()


def test_a_dataset_of_another_schema_version(fleet: tuple[Path, list[str]],
                                             two_car_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    dataset, ids = fleet
    part = dataset / "missions" / f"mission_id={ids[1]}" / "part-0.parquet"
    table = pq.read_table(part)
    meta = {**table.schema.metadata, b"lsg_db.schema_version": b"1"}
    pq.write_table(table.replace_schema_metadata(meta), part)
    assert main(["fleet", str(dataset), "SELECT 1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"lsg: error: dataset {dataset} holds mission {ids[1]} of schema version 1;"
                   f" this lsg-db reads version {default_schema().version}: re-export it with a "
                   "matching lsg-db (`lsg import` then `lsg migrate`)"]
    with MissionStore.open(two_car_path, read_only=True) as store, \
            pytest.raises(SchemaVersionError):
        append_mission(store, dataset, replace=True)
    with pytest.raises(SchemaVersionError):
        check_dataset(dataset)


def test_a_directory_that_is_not_a_dataset(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fleet", str(tmp_path), "SELECT 1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not an lsg-db Parquet dataset" in err[0]


def test_bad_sql_is_one_line(fleet: tuple[Path, list[str]],
                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fleet", str(fleet[0]), "SELECT nope FROM target"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'column "nope" not found' in err[0]


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("pyspark") is None or shutil.which("java") is None,
                    reason="optional: needs the spark extra (pip install 'lsg-db[spark]') and "
                           "Java 17 (scripts/setup-analysis.sh --spark)")
def test_spark_gives_duckdbs_numbers(fleet: tuple[Path, list[str]]) -> None:
    from pyspark.sql import SparkSession

    dataset, _ = fleet
    spark = (SparkSession.builder.master("local[2]").appName("lsg-fleet")
             .config("spark.ui.enabled", "false")
             .config("spark.driver.bindAddress", "127.0.0.1")
             .config("spark.driver.host", "127.0.0.1").getOrCreate())
    try:
        spark.read.option("basePath", str(dataset / "target")).parquet(
            str(dataset / "target" / "mission_id=*")).createOrReplaceTempView("target")
        rows = [r.asDict() for r in spark.sql(INSPECTED_RATIO.replace(
            "count(*) FILTER (WHERE status = 'inspected')",
            "sum(CASE WHEN status = 'inspected' THEN 1 ELSE 0 END)").replace(
            "count(*) FILTER (WHERE status <> 'pruned')",
            "sum(CASE WHEN status <> 'pruned' THEN 1 ELSE 0 END)")).collect()]
    finally:
        spark.stop()
    assert [{k: (str(v) if k == "mission_id" else int(v)) for k, v in r.items()}
            for r in rows] == fleet_query(dataset, INSPECTED_RATIO).to_pylist()


def test_lsg_export_appends_missions_and_refuses_a_second_copy(
        tmp_path: Path, two_car_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`lsg export` is the fleet's writer: each mission becomes its own partition, an export of
    a mission already there is refused (the dataset untouched) unless --replace."""
    dataset = tmp_path / "fleet"
    with build_two_car_example(tmp_path / "second", seed=3, images=False) as store:
        second = store.mission_id
    assert main(["export", str(two_car_path), "--parquet", str(dataset)]) == 0
    assert main(["export", str(tmp_path / "second"), "--parquet", str(dataset)]) == 0
    with MissionStore.open(two_car_path, read_only=True) as store:
        first = store.mission_id
    assert dataset_missions(dataset) == sorted([first, second])
    before = sorted(str(p.relative_to(dataset)) for p in dataset.rglob("*"))
    capsys.readouterr()
    assert main(["export", str(two_car_path), "--parquet", str(dataset)]) == 1
    assert "--replace" in capsys.readouterr().err
    assert sorted(str(p.relative_to(dataset)) for p in dataset.rglob("*")) == before
    assert main(["export", str(two_car_path), "--parquet", str(dataset), "--replace"]) == 0
    assert dataset_missions(dataset) == sorted([first, second])
    counts = fleet_query(dataset, "SELECT count(DISTINCT mission_id) AS n FROM target")
    assert counts.column("n").to_pylist() == [2]
