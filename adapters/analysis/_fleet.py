"""A fleet of missions in one Parquet dataset, and SQL over it with DuckDB.

:func:`append_mission` adds a mission to a dataset as its own ``mission_id=`` partition in
every table folder (the layout of :func:`lsg_db.export_parquet`): the mission is exported to a
staging folder inside the dataset, then each partition is renamed into place, the
``missions/`` row last, so a reader listing ``missions/`` never sees half a mission. An
existing partition of the same mission is refused unless ``replace=True``; a dataset written by
another schema version is refused outright. One writer at a time per dataset (appends of
different missions from one process in turn, or a lock of the caller's).
:func:`fleet_query` runs DuckDB SQL over views named after the table folders (``missions``,
``target``, ``pose``, ``missionevent``, ``target_edge`` ...), each with a ``mission_id`` column.
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from lsg_db import (
    MissingExtraError,
    MissionExistsError,
    MissionNotFoundError,
    MissionStore,
    SchemaVersionError,
    ValidationError,
    default_schema,
    export_parquet,
)

__all__ = ["append_mission", "check_dataset", "dataset_missions", "fleet_query"]

_META_VERSION = b"lsg_db.schema_version"
_STAGING = ".staging-"


def dataset_missions(dataset: str | os.PathLike[str]) -> list[str]:
    """The mission ids a dataset holds (its ``missions/mission_id=*`` partitions)."""
    root = Path(dataset)
    if not root.is_dir():
        raise MissionNotFoundError(f"no Parquet dataset at {root}: the directory does not exist")
    missions = root / "missions"
    if not missions.is_dir():
        raise MissionNotFoundError(
            f"{root} is not an lsg-db Parquet dataset (no missions/ folder in it); write one "
            "with `lsg export MISSION --parquet DIR`")
    return sorted(p.name.removeprefix("mission_id=") for p in missions.glob("mission_id=*")
                  if p.is_dir())


def check_dataset(dataset: str | os.PathLike[str], *, version: int | None = None) -> list[str]:
    """Check that every mission of the dataset has this lsg-db's schema version; returns the
    mission ids.

    Raises
    ------
    MissionNotFoundError
        ``dataset`` is not an lsg-db Parquet dataset.
    SchemaVersionError
        A mission of the dataset was written with another schema version.
    """
    version = default_schema().version if version is None else version
    ids = dataset_missions(dataset)
    for mission in ids:
        folder = Path(dataset) / "missions" / f"mission_id={mission}"
        files = sorted(folder.glob("*.parquet"))
        if not files:
            raise ValidationError(f"{folder} holds no Parquet file: the dataset is damaged")
        meta = pq.read_schema(files[0]).metadata or {}
        found = meta.get(_META_VERSION)
        if found is None or int(found) != version:
            raise SchemaVersionError(
                f"dataset {dataset} holds mission {mission} of schema version "
                f"{found.decode() if found else 'unknown'}; this lsg-db reads version {version}:"
                f" re-export it with a matching lsg-db (`lsg import` then `lsg migrate`)")
    return ids


def _partitions(root: Path, mission: str) -> list[Path]:
    """The mission's partition folders under ``root``, ``missions/`` last."""
    name = f"mission_id={mission}"
    found = [p for p in sorted(root.glob(f"*/{name}")) if p.parent.name != "missions"]
    if (root / "missions" / name).exists():
        found.append(root / "missions" / name)
    return found


def append_mission(store: MissionStore, dataset: str | os.PathLike[str], *,
                   replace: bool = False, embed_images: bool = False) -> Path:
    """Add a mission to a Parquet dataset (created if missing) as its own partition.

    Raises
    ------
    MissionExistsError
        The dataset already holds this mission and ``replace`` is False.
    SchemaVersionError
        The dataset holds missions of another schema version.
    """
    root = Path(dataset)
    if root.exists() and not root.is_dir():
        raise ValidationError(f"{root} is a file, not a Parquet dataset directory")
    if root.is_dir() and any(p for p in root.iterdir() if not p.name.startswith(_STAGING)):
        check_dataset(root, version=store.schema.version)
    mission = store.mission_id
    existing = _partitions(root, mission) if root.is_dir() else []
    if existing and not replace:
        raise MissionExistsError(
            f"dataset {root} already holds mission {mission} ({len(existing)} partitions); "
            "pass --replace (replace=True) to overwrite it")
    root.mkdir(parents=True, exist_ok=True)
    staging = root / f"{_STAGING}{uuid.uuid4().hex[:8]}"
    old = staging / "old"
    moved_old: list[tuple[Path, Path]] = []
    placed: list[Path] = []
    try:
        export_parquet(store, staging / "new", embed_images=embed_images)
        for part in existing:  # keep the old partitions until the new ones are in place
            keep = old / part.parent.name
            keep.mkdir(parents=True, exist_ok=True)
            os.replace(part, keep / part.name)
            moved_old.append((keep / part.name, part))
        for part in _partitions(staging / "new", mission):
            dest = root / part.parent.name / part.name
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(part, dest)
            placed.append(dest)
    except BaseException:
        for dest in placed:
            shutil.rmtree(dest, ignore_errors=True)
        for kept, original in moved_old:
            os.replace(kept, original)
        raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return root


def _duckdb() -> Any:
    try:
        import duckdb
    except ImportError as exc:
        raise MissingExtraError(
            "fleet queries need DuckDB: pip install 'lsg-db[analysis]'") from exc
    return duckdb


def fleet_query(dataset: str | os.PathLike[str], sql: str) -> pa.Table:
    """Run DuckDB SQL over a dataset; every table folder is a view of that name with a
    ``mission_id`` column (``SELECT mission_id, count(*) FROM target GROUP BY ALL``).

    Raises
    ------
    MissionNotFoundError, SchemaVersionError
        See :func:`check_dataset`.
    ValidationError
        DuckDB rejected the SQL (the message names the problem).
    """
    root = Path(dataset)
    check_dataset(root)
    duckdb = _duckdb()
    con = duckdb.connect(":memory:")
    try:
        con.execute("SET threads TO 2")
        for folder in sorted(p for p in root.iterdir() if p.is_dir() and p.name != "images"
                             and not p.name.startswith(".")):
            if not any(folder.glob("mission_id=*/*.parquet")):
                continue
            pattern = str(folder / "mission_id=*" / "*.parquet").replace("'", "''")
            con.execute(
                f'CREATE VIEW "{folder.name}" AS SELECT * FROM read_parquet(\'{pattern}\', '
                "hive_partitioning = true, hive_types = {'mission_id': VARCHAR}, "
                "union_by_name = true)")
        try:
            relation = con.sql(sql)
            if relation is None:
                raise ValidationError(f"SQL over {root} returned no rows to show: {sql!r}")
            fetch = getattr(relation, "to_arrow_table", None) or relation.arrow
            table: pa.Table = fetch()
        except duckdb.Error as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValidationError(f"SQL over {root} failed: {first}") from exc
        return table
    finally:
        con.close()
