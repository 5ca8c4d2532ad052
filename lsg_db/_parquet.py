"""Parquet export and import of missions.

A dataset holds one folder per table, Hive-partitioned by mission id::

    OUT/
        missions/mission_id=<id>/part-0.parquet        the manifest, one row
        agent/mission_id=<id>/part-0.parquet           node tables: every column of the schema
        target/ level/ pose/ feature/
        target_edge/mission_id=<id>/part-0.parquet     edges: from, from_table, to, to_table,
        level_edge/ pose_edge/ feature_edge/           kind, weight, t_created
        missionevent/mission_id=<id>/part-0.parquet    mission events, ordered by (t, id)
        images/mission_id=<id>/...                     image files (unless embedded)

Each file's Arrow metadata carries ``lsg_db.schema_version`` and ``lsg_db.engine``. Image paths
in ``image`` stay relative to the mission directory (``images/car-0.png`` lives at
``OUT/images/mission_id=<id>/car-0.png``); ``embed_images=True`` adds an ``image_png`` binary
column instead of copying files. DuckDB (``read_parquet('OUT/target/*/*.parquet',
hive_partitioning=true)``), polars and pandas read it as it is.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ._bulk import conform_edges, conform_nodes, edge_columns
from ._catalogue import Catalogue, NodeTable
from ._errors import MissionExistsError, MissionNotFoundError, ValidationError
from ._model import AGENT_TABLE, Agent, Layer
from ._schema import Schema
from ._store import MissionStore

__all__ = ["export_parquet", "import_parquet", "read_mission_tables"]

_META_TABLE = "LSGMeta"  # the database's own metadata: the manifest row carries it instead


def _folder(table: str) -> str:
    return table.lower()


def _exported(catalogue: Catalogue) -> list[NodeTable]:
    """The node tables a dataset holds: the LSG's and the mission events."""
    return [t for t in catalogue.node_tables.values() if t.name != _META_TABLE]


def read_mission_tables(store: MissionStore) -> tuple[dict[str, pa.Table], dict[Layer, pa.Table]]:
    """Every node table (all schema columns, by primary key) and every edge table of a mission,
    as Arrow."""
    nodes = {}
    for table in _exported(store.catalogue):
        key = next(c.name for c in table.columns if c.primary_key)
        nodes[table.name] = store.query(
            f"MATCH (n:{table.name}) RETURN " + ", ".join(f"n.{c} AS {c}" for c in table.names)
            + f" ORDER BY n.{key}"
        )
    edges = {}
    for layer in Layer:
        rel = store.catalogue.edges(layer)
        props = "".join(f", e.{c} AS {c}" for c in rel.names)
        edges[layer] = store.query(
            f"MATCH (a)-[e:{rel.name}]->(b) RETURN a.id AS `from`, label(a) AS from_table, "
            f"b.id AS `to`, label(b) AS to_table{props} ORDER BY `from`, `to`"
        )
    return nodes, edges


def export_parquet(
    store: MissionStore, out: str | os.PathLike[str], *, embed_images: bool = False
) -> Path:
    """Write the mission into a Parquet dataset at ``out`` (other missions may already be
    there). Returns the dataset path."""
    out = Path(out)
    mission = store.mission_id
    meta = {
        b"lsg_db.schema_version": str(store.schema.version).encode(),
        b"lsg_db.engine": store.engine.encode(),
        b"lsg_db.mission_id": mission.encode(),
    }
    nodes, edges = read_mission_tables(store)
    partition = f"mission_id={mission}"
    edge_folders = [layer.edge_table.lower() for layer in Layer]
    for folder in ["missions", *map(_folder, nodes), *edge_folders]:
        target = out / folder / partition
        if target.exists():
            raise MissionExistsError(f"{target} exists: mission {mission} is already exported")
    manifest = pa.table({"manifest": [json.dumps(asdict(store.manifest), sort_keys=True)],
                         "schema_version": [store.schema.version]})
    _write(manifest, out / "missions" / partition, meta)
    for table, data in nodes.items():
        if embed_images and "image" in data.column_names:
            data = data.append_column("image_png", pa.array(
                [(store.path / p).read_bytes() if p else None
                 for p in data.column("image").to_pylist()], pa.binary()))
        _write(data, out / _folder(table) / partition, meta)
    for layer, data in edges.items():
        _write(data, out / layer.edge_table.lower() / partition, meta)
    images = store.path / "images"
    if not embed_images and images.is_dir() and any(images.iterdir()):
        shutil.copytree(images, out / "images" / partition)
    return out


def _write(data: pa.Table, folder: Path, meta: dict[bytes, bytes]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    data = data.replace_schema_metadata({**(data.schema.metadata or {}), **meta})
    pq.write_table(data, folder / "part-0.parquet")


def _missions_in(dataset: Path) -> list[str]:
    root = dataset / "missions"
    if not root.is_dir():
        raise MissionNotFoundError(f"{dataset} is not an lsg-db Parquet dataset (no missions/)")
    return sorted(p.name.removeprefix("mission_id=") for p in root.glob("mission_id=*"))


def import_parquet(
    dataset: str | os.PathLike[str],
    path: str | os.PathLike[str],
    *,
    mission_id: str | None = None,
    engine: str | None = None,
    schema: Schema | None = None,
) -> MissionStore:
    """Create a new mission at ``path`` from one mission of a Parquet dataset.

    The content (every node and edge with its properties, images) is identical to the exported
    mission's; the new mission gets a fresh id and records the source in its parameters.
    ``mission_id`` is needed when the dataset holds several missions; ``schema`` is the schema
    of the new mission (default: this lsg-db's).
    """
    dataset = Path(dataset)
    found = _missions_in(dataset)
    if mission_id is None:
        if len(found) != 1:
            raise ValidationError(
                f"{dataset} holds {len(found)} missions; name one with mission_id= "
                f"({', '.join(found) or 'none'})"
            )
        mission_id = found[0]
    if mission_id not in found:
        raise MissionNotFoundError(f"no mission {mission_id!r} in {dataset}",
                                   suggestions=found[:3])
    partition = f"mission_id={mission_id}"
    source = json.loads(pq.read_table(dataset / "missions" / partition)
                        .column("manifest")[0].as_py())

    def read(folder: str) -> pa.Table:
        table: pa.Table = pq.read_table(dataset / folder / partition)
        return table

    agent_rows = read("agent").to_pylist()
    if len(agent_rows) != 1:
        raise ValidationError(f"the dataset's mission has {len(agent_rows)} agents, not 1",
                              record="Agent")
    agent = Agent(pose=agent_rows[0]["pose"], label=agent_rows[0]["label"])
    params = {**source.get("params", {}), "imported_from": source["mission_id"]}
    created_dir = not Path(path).exists()
    store = MissionStore.create(path, agent=agent, scenario=source.get("scenario"),
                                params=params, engine=engine, schema=schema)
    try:
        catalogue = store.catalogue
        nodes = {}
        events = None
        for table in _exported(catalogue):
            if table.name == AGENT_TABLE:
                continue
            if not (dataset / _folder(table.name) / partition).is_dir():
                if table is catalogue.events:  # a dataset of a mission from before events
                    continue
                raise ValidationError(f"{dataset} lacks the {table.name} table of mission "
                                      f"{mission_id}", record=table.name)
            data = read(_folder(table.name))
            if "image_png" in data.column_names:
                _restore_embedded(store.path, data)
                data = data.drop_columns(["image_png"])
            if table is catalogue.events:
                events = conform_nodes(table, data)
            else:
                nodes[table.name] = conform_nodes(table, data)
        edges: dict[Layer, dict[tuple[str, str], pa.Table]] = {}
        for layer in Layer:
            data = read(layer.edge_table.lower())
            groups: dict[tuple[str, str], pa.Table] = {}
            pairs = set(zip(data.column("from_table").to_pylist(),
                            data.column("to_table").to_pylist(), strict=True))
            for src, dst in sorted(pairs):
                mask = [a == src and b == dst for a, b in zip(
                    data.column("from_table").to_pylist(), data.column("to_table").to_pylist(),
                    strict=True)]
                rel = catalogue.edges(layer)
                groups[(src, dst)] = conform_edges(
                    rel, data.filter(pa.array(mask)).select(list(edge_columns(rel))))
            edges[layer] = groups
        store.bulk_load(nodes, edges, events=events)
        images = dataset / "images" / partition
        if images.is_dir():
            shutil.copytree(images, store.path / "images", dirs_exist_ok=True)
    except BaseException:
        store.close()
        if created_dir:  # nothing of the failed import stays behind
            shutil.rmtree(path, ignore_errors=True)
        raise
    return store


def _restore_embedded(root: Path, data: pa.Table) -> None:
    for rel, blob in zip(data.column("image").to_pylist(), data.column("image_png").to_pylist(),
                         strict=True):
        if rel and blob is not None:
            target = root / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(blob)
