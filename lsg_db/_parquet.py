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
        meshes/mission_id=<id>/...                     the mesh file every target's mesh names

Each file's Arrow metadata carries ``lsg_db.schema_version`` and ``lsg_db.engine``. Image paths
in ``image`` stay relative to the mission directory (``images/car-0.png`` lives at
``OUT/images/mission_id=<id>/car-0.png``); ``embed_images=True`` adds an ``image_png`` binary
column instead of copying files. Mesh paths in a target's ``mesh`` work the same way
(``meshes/car-0.ply`` lives at ``OUT/meshes/mission_id=<id>/car-0.ply``); a mesh is always a
file, and a dataset's ``meshes/`` holds exactly the files its targets name. DuckDB
(``read_parquet('OUT/target/*/*.parquet', hive_partitioning=true)``), polars and pandas read it
as it is.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ._bulk import conform_edges, conform_nodes, edge_columns, validate_bulk
from ._catalogue import Catalogue, NodeTable, catalogue_of
from ._errors import MissionExistsError, MissionNotFoundError, ValidationError
from ._events import validate_events
from ._images import (
    IMAGES_DIR,
    check_image_path,
    image_file,
    mesh_file,
    write_image_bytes,
    write_mesh_bytes,
)
from ._mission import MissionPaths, check_mission_id, writer_holds
from ._model import AGENT_TABLE, MESHES_DIR, Agent, Layer, check_mesh_path
from ._schema import Schema, default_schema
from ._store import MissionStore
from ._validate import as_label, as_node_id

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
    mission = _agreed_mission_id(store)
    meta = {
        b"lsg_db.schema_version": str(store.schema.version).encode(),
        b"lsg_db.engine": store.engine.encode(),
        b"lsg_db.mission_id": mission.encode(),
    }
    nodes, edges = read_mission_tables(store)
    partition = f"mission_id={mission}"
    edge_folders = [layer.edge_table.lower() for layer in Layer]
    folders = [*map(_folder, nodes), *edge_folders, "images", MESHES_DIR]
    if (out / "missions" / partition).exists():
        raise MissionExistsError(f"{out / 'missions' / partition} exists: mission {mission} is "
                                 "already exported")
    manifest = pa.table({"manifest": [json.dumps(asdict(store.manifest), sort_keys=True)],
                         "schema_version": [store.schema.version]})
    # read and check everything (image paths stay inside the mission, no links) before writing
    for table, data in nodes.items():
        if "image" in data.column_names:
            _check_rows(table, data.select(["id", "image"]))
            if embed_images:
                nodes[table] = data.append_column("image_png", pa.array(
                    [_read_image(store.path, p, record=f"{table} {_short(i)}") if p else None
                     for i, p in zip(data.column("id").to_pylist(),
                                     data.column("image").to_pylist(), strict=True)],
                    pa.binary()))
    images = store.path / IMAGES_DIR
    files = []
    if not embed_images:
        _no_link(images)
        if images.is_dir():
            files = _image_files(images)
    meshes = _mission_meshes(store.path, nodes.get(Layer.TARGET.table))
    _no_link(out)
    out.mkdir(parents=True, exist_ok=True)
    _sweep_export_leftovers(out, mission, folders)
    # everything is written into a hidden folder beside the dataset's tables and renamed into
    # place, the manifest (what an import looks for) last: a killed export leaves no mission
    # that reads as exported, and the next export of the mission sweeps what it left
    stage = out / f"{_EXPORTING}{mission}-{uuid.uuid4().hex[:8]}"
    moved: list[Path] = []
    try:
        for table, data in nodes.items():
            _write(data, stage / _folder(table) / partition, meta)
        for layer, data in edges.items():
            _write(data, stage / layer.edge_table.lower() / partition, meta)
        for source_file, rel in files:
            dest = stage / "images" / partition / rel.removeprefix(IMAGES_DIR + "/")
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source_file, dest)
        for source_file, rel in meshes:
            dest = stage / MESHES_DIR / partition / rel.removeprefix(MESHES_DIR + "/")
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source_file, dest, follow_symlinks=False)
        _write(manifest, stage / "missions" / partition, meta)
        for folder in [*folders, "missions"]:
            if (stage / folder / partition).is_dir():
                (out / folder).mkdir(exist_ok=True)
                _no_link(out / folder)
                os.rename(stage / folder / partition, out / folder / partition)
                moved.append(out / folder / partition)
    except BaseException:
        for done in moved:
            shutil.rmtree(done, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return out


_EXPORTING = ".lsg-export-"


def _sweep_export_leftovers(out: Path, mission: str, folders: list[str]) -> None:
    """Remove what a killed export of ``mission`` left in ``out``: its hidden staging folder
    and table partitions renamed into place before the manifest was (never another mission's,
    never anything once the manifest is there)."""
    for stage in out.glob(f"{_EXPORTING}{mission}-*"):
        if stage.is_dir() and not stage.is_symlink():
            shutil.rmtree(stage)
    for folder in folders:
        part = out / folder / f"mission_id={mission}"
        if part.is_symlink():
            raise ValidationError(f"{part} is a symbolic link; not writing through it")
        if part.is_dir():
            shutil.rmtree(part)


def _agreed_mission_id(store: MissionStore) -> str:
    """The mission's id, when its manifest and its database agree on it (and it follows the one
    rule for mission ids: it names the dataset's partitions)."""
    mission = check_mission_id(store.mission_id)
    stored = store.query("MATCH (m:LSGMeta {key: 'mission_id'}) RETURN m.value AS v"
                         ).column("v").to_pylist()
    if stored != [mission]:
        raise ValidationError(
            f"mission {store.path}: its mission.json says mission id {mission!r}, its database "
            f"{_short(stored[0]) if stored else 'none'}; the manifest was edited or the mission "
            "is damaged", field="mission_id")
    return mission


def _named_meshes(targets: pa.Table | None) -> dict[str, str]:
    """Mesh path -> the target naming it, for the targets of a mission or dataset (checked
    paths; two targets naming one file are refused)."""
    if targets is None or "mesh" not in targets.column_names:
        return {}
    named: dict[str, str] = {}
    for tid, rel in zip(targets.column("id").to_pylist(), targets.column("mesh").to_pylist(),
                        strict=True):
        if rel is None:
            continue
        record = f"{Layer.TARGET.table} {_short(tid)}"
        rel = check_mesh_path(rel, record=record)
        if rel in named:
            raise ValidationError(f"mesh path {rel!r} belongs to more than one target "
                                  f"({_short(named[rel])} too)", record=record, field="mesh")
        named[rel] = str(tid)
    return named


def _mission_meshes(root: Path, targets: pa.Table | None) -> list[tuple[Path, str]]:
    """(file, mesh path) of every mesh the mission's targets name: each a regular file of the
    mission's ``meshes/``, reached without following a link. Files no target names (what a
    crash between writing a mesh and naming it leaves) are not exported."""
    found = []
    for rel, tid in sorted(_named_meshes(targets).items()):
        record = f"{Layer.TARGET.table} {_short(tid)}"
        path = mesh_file(root, rel, record=record)
        if not path.is_file():
            raise ValidationError(f"names mesh {rel}, which is missing from the mission at "
                                  f"{root} (run lsg verify {root})", record=record, field="mesh")
        found.append((path, rel))
    return found


def _dataset_meshes(dataset: Path, partition: str,
                    targets: pa.Table | None) -> list[tuple[Path, str]]:
    """(file, mesh path) of every mesh a dataset's targets name: each must be a regular file of
    ``meshes/<partition>/`` (no links on the way), and that folder must hold nothing else."""
    named = _named_meshes(targets)
    root = dataset / MESHES_DIR / partition
    _no_link(dataset / MESHES_DIR)
    _no_link(root)
    present: dict[str, Path] = {}
    if os.path.lexists(root):
        if not root.is_dir():
            raise ValidationError(f"{root} is not a directory", record=MESHES_DIR)
        for here, dirs, files in os.walk(root, followlinks=False):
            for name in [*dirs, *files]:
                full = Path(here) / name
                if full.is_symlink():
                    raise ValidationError(f"{full} is a symbolic link; a dataset's meshes must "
                                          "be plain files", record=MESHES_DIR)
                if name in files and not full.is_file():
                    raise ValidationError(f"{full} is not a regular file", record=MESHES_DIR)
            for name in files:
                full = Path(here) / name
                rel = MESHES_DIR + "/" + full.relative_to(root).as_posix()
                present[check_mesh_path(rel, record=MESHES_DIR, field="file")] = full
    extra = sorted(set(present) - set(named))
    if extra:
        raise ValidationError(f"{present[extra[0]]} is a file no target names (a dataset's "
                              "meshes/ holds only the targets' meshes)", record=MESHES_DIR)
    found = []
    for rel, tid in sorted(named.items()):
        if rel not in present:
            where = f"{MESHES_DIR}/{partition}/{rel.removeprefix(MESHES_DIR + '/')}"
            why = "is not a regular file" if os.path.lexists(dataset / where) else "is missing"
            raise ValidationError(f"names mesh {rel}, which the dataset lacks ({where} {why})",
                                  record=f"{Layer.TARGET.table} {_short(tid)}", field="mesh")
        found.append((present[rel], rel))
    return found


def _read_image(root: Path, rel: str, *, record: str) -> bytes:
    path = image_file(root, rel, record=record)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise ValidationError(f"cannot read image file {path}: {exc.strerror}", record=record,
                              field="image") from exc


def _write(data: pa.Table, folder: Path, meta: dict[bytes, bytes]) -> None:
    folder.mkdir(parents=True)
    data = data.replace_schema_metadata({**(data.schema.metadata or {}), **meta})
    pq.write_table(data, folder / "part-0.parquet")


def _missions_in(dataset: Path) -> list[str]:
    root = dataset / "missions"
    if not root.is_dir():
        raise MissionNotFoundError(f"{dataset} is not an lsg-db Parquet dataset (no missions/)")
    return sorted(p.name.removeprefix("mission_id=") for p in root.glob("mission_id=*"))


@dataclass(frozen=True)
class _Plan:
    """A dataset's mission, read and checked in full; nothing written yet."""

    agent: Agent
    scenario: str | None
    params: dict[str, Any]
    nodes: dict[str, pa.Table]
    events: pa.Table | None
    edges: dict[Layer, dict[tuple[str, str], pa.Table]]
    embedded: list[tuple[str, bytes, str]]  # (image path, bytes, record)
    files: list[tuple[Path, str]]  # (source file, image path)
    meshes: list[tuple[Path, str]]  # (source file, mesh path)


def _no_link(path: Path) -> None:
    if path.is_symlink():
        raise ValidationError(f"{path} is a symbolic link; a dataset is read without following "
                              "links")


def _read_table(dataset: Path, folder: str, partition: str, *, version: int | None = None,
                known: frozenset[str] | None = None) -> pa.Table:
    """One table of a dataset's mission. ``version``: the schema version every file must
    record (when it records one); ``known``: the only columns it may have."""
    where = dataset / folder / partition
    _no_link(dataset / folder)
    _no_link(where)
    if not where.is_dir():
        raise ValidationError(f"{dataset} lacks the {folder} table of this mission "
                              f"({where.relative_to(dataset)} is missing)", record=folder)
    for f in where.iterdir():
        _no_link(f)
    try:
        table: pa.Table = pq.read_table(where)
    except (pa.ArrowException, OSError) as exc:
        lines = str(exc).strip().splitlines() or [type(exc).__name__]
        why = lines[0] if len(lines[0]) <= 160 else lines[0][:157] + "..."
        raise ValidationError(f"{where.relative_to(dataset)} in {dataset} is not a readable "
                              f"Parquet table: {why}") from exc
    recorded = (table.schema.metadata or {}).get(b"lsg_db.schema_version")
    if version is not None and recorded is not None and recorded != str(version).encode():
        shown = _short(recorded.decode(errors="replace"))
        raise ValidationError(f"its files record schema version {shown}, its manifest "
                              f"{version}", record=folder, field="schema_version")
    if known is not None:
        extra = sorted(set(table.column_names) - known)
        if extra:
            raise ValidationError(f"column {_short(extra[0])} is not a column of this schema "
                                  "version (an import never drops data)", record=folder)
    return table


def _image_files(root: Path) -> list[tuple[Path, str]]:
    """The regular files under a dataset's ``images/mission_id=<id>/``, refusing links."""
    found = []
    for here, dirs, files in os.walk(root, followlinks=False):
        for name in [*dirs, *files]:
            full = Path(here) / name
            if full.is_symlink():
                raise ValidationError(f"{full} is a symbolic link; a dataset's images must be "
                                      "plain files", record="images")
            if name in files and not full.is_file():
                raise ValidationError(f"{full} is not a regular file", record="images")
        for name in files:
            full = Path(here) / name
            rel = IMAGES_DIR + "/" + full.relative_to(root).as_posix()
            found.append((full, check_image_path(rel, record="images", field="file")))
    return sorted(found)


#: The longest text a dataset's cell may hold: labels, ids, classes and other short strings,
#: and an event's JSON detail.
MAX_TEXT = 1024
MAX_DETAIL = 1 << 20
_CONTROL = r"[\x{00}-\x{1f}\x{7f}-\x{9f}]"


def _check_text(table: str, data: pa.Table) -> None:
    """Every string cell of a dataset's table: no control characters (C0, DEL, C1: terminal
    escapes among them), and not longer than :data:`MAX_TEXT` (:data:`MAX_DETAIL` for JSON
    detail). Vectorised; the error names the first offending row."""
    ids = data.column("id") if "id" in data.column_names else None
    for name, column in zip(data.column_names, data.columns, strict=True):
        if not (pa.types.is_string(column.type) or pa.types.is_large_string(column.type)):
            continue
        limit = MAX_DETAIL if name == "detail" else MAX_TEXT
        bad = pc.fill_null(pc.greater(pc.utf8_length(column), limit), False)
        why = f"is longer than {limit} characters"
        if not pc.any(bad).as_py() and name != "detail":
            bad = pc.fill_null(pc.match_substring_regex(column, _CONTROL), False)
            why = "contains a control character (terminal escapes among them)"
        if pc.any(bad).as_py():
            row = int(pc.index(bad, True).as_py())
            nid = ids[row].as_py() if ids is not None else None
            where = f"{table} {_short(nid)}" if isinstance(nid, str) and len(nid) <= MAX_TEXT \
                else f"{table} row {row}"
            raise ValidationError(f"{why}: {_short(column[row].as_py())}", record=where,
                                  field=name)


def _check_rows(table: str, data: pa.Table) -> None:
    """The API's rules for what a node's label, class, id, parent and image may be, row by
    row (after :func:`_check_text`)."""
    _check_text(table, data)
    names = data.column_names
    if "class" in names:
        for row, value in enumerate(data.column("class").to_pylist()):
            if value is not None:
                as_label(value, record=f"{table} row {row}", field="class")
    cols = {c: data.column(c).to_pylist() for c in ("id", "label", "parent", "image", "mesh")
            if c in names}
    ids = cols.get("id", [None] * data.num_rows)
    for row in range(data.num_rows):
        nid = ids[row]
        record = f"{table} row {row}"
        if "id" in cols:
            as_node_id(nid, record=record, field="id")
            record = f"{table} {_short(nid)}"
        if "label" in cols:
            label = as_label(cols["label"][row], record=record)
            if "id" in cols and str(nid).rsplit("/", 1)[-1] != label:
                raise ValidationError(f"id {_short(nid)} does not end in its label "
                                      f"{_short(label)}", record=record, field="id")
        parent = cols.get("parent", [None] * data.num_rows)[row]
        if parent is not None:
            as_node_id(parent, record=record, field="parent")
            if "id" in cols and "/" in str(nid) and str(nid).rsplit("/", 1)[0] != parent:
                raise ValidationError(f"id {_short(nid)} does not start with its parent "
                                      f"{_short(parent)}", record=record, field="id")
        image = cols.get("image", [None] * data.num_rows)[row]
        if image is not None:
            check_image_path(image, record=record)
        mesh = cols.get("mesh", [None] * data.num_rows)[row]
        if mesh is not None:
            check_mesh_path(mesh, record=record)


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _read_plan(dataset: Path, mission_id: str, catalogue: Catalogue) -> _Plan:
    partition = f"mission_id={mission_id}"
    missions = _read_table(dataset, "missions", partition,
                           known=frozenset({"manifest", "schema_version"}))
    try:
        if missions.num_rows != 1:
            raise ValueError(f"it has {missions.num_rows} rows, not 1")
        source = json.loads(missions.column("manifest")[0].as_py())
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise ValidationError(f"the manifest of mission {mission_id!r} in {dataset} is not "
                              f"valid: {exc}", record="missions") from exc
    if not isinstance(source, dict) or not isinstance(source.get("params", {}), dict):
        raise ValidationError(f"the manifest of mission {mission_id!r} in {dataset} is not a "
                              "JSON object with a params object", record="missions")
    source_id = check_mission_id(source.get("mission_id"), where="missions.mission_id")
    if source_id != mission_id:
        raise ValidationError(f"the manifest in partition mission_id={mission_id} names mission "
                              f"{source_id!r}", record="missions", field="mission_id")
    version = source.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int) or not (
            1 <= version <= catalogue.version):
        raise ValidationError(
            f"the dataset's mission has schema version {_short(version)}; this lsg-db imports "
            f"versions 1 to {catalogue.version}"
            + (" (upgrade lsg-db)" if isinstance(version, int) and not isinstance(version, bool)
               and version > catalogue.version else ""),
            record="missions", field="schema_version")
    recorded = [missions.schema.metadata.get(b"lsg_db.schema_version")
                if missions.schema.metadata else None]
    if "schema_version" in missions.column_names:
        recorded.append(str(missions.column("schema_version")[0].as_py()).encode())
    if any(r is not None and r != str(version).encode() for r in recorded):
        shown = ", ".join(_short(r.decode(errors="replace")) for r in recorded if r)
        raise ValidationError(f"the missions table records schema version {shown}, its "
                              f"manifest {version}", record="missions", field="schema_version")
    for name in ("scenario", "created", "engine", "engine_version"):
        value = source.get(name)
        if value is not None:
            _check_text("missions", pa.table({name: [value if isinstance(value, str)
                                                     else json.dumps(value)]}))
    agent_table = catalogue.node(AGENT_TABLE)
    agent_data = _read_table(dataset, "agent", partition, version=version,
                             known=frozenset(agent_table.names))
    _check_rows(AGENT_TABLE, agent_data)
    agent_rows = conform_nodes(agent_table, agent_data).to_pylist()
    if len(agent_rows) != 1:
        raise ValidationError(f"the dataset's mission has {len(agent_rows)} agents, not 1",
                              record="Agent")
    agent = Agent(pose=agent_rows[0]["pose"], label=agent_rows[0]["label"])
    scenario = source.get("scenario")
    if scenario is not None and not isinstance(scenario, str):
        raise ValidationError(f"scenario must be a string, got {_short(scenario)}",
                              record="missions", field="scenario")
    params = {**source.get("params", {}), "imported_from": source_id}
    nodes: dict[str, pa.Table] = {}
    events = None
    embedded: list[tuple[str, bytes, str]] = []
    for table in _exported(catalogue):
        if table.name == AGENT_TABLE:
            continue
        if not (dataset / _folder(table.name) / partition).is_dir():
            if table is catalogue.events:  # a dataset of a mission from before events
                continue
            raise ValidationError(f"{dataset} lacks the {table.name} table of mission "
                                  f"{mission_id}", record=table.name)
        data = _read_table(dataset, _folder(table.name), partition, version=version,
                           known=frozenset({*table.names, "image_png"}))
        if table is catalogue.events:
            _check_text(table.name, data)
        else:
            _check_rows(table.name, data)
        if "image_png" in data.column_names:
            if "image" not in data.column_names:
                raise ValidationError("has image_png but no image column", record=table.name)
            ids = data.column("id").to_pylist() if "id" in data.column_names else []
            for i, (rel, blob) in enumerate(zip(data.column("image").to_pylist(),
                                                data.column("image_png").to_pylist(),
                                                strict=True)):
                record = f"{table.name} {_short(ids[i]) if ids else i}"
                if blob is not None and rel is None:
                    raise ValidationError("has image bytes but no image path", record=record,
                                          field="image_png")
                if rel is not None and blob is not None:
                    if not isinstance(blob, bytes):
                        raise ValidationError("must be binary", record=record, field="image_png")
                    embedded.append((check_image_path(rel, record=record), blob, record))
            data = data.drop_columns(["image_png"])
        if table is catalogue.events:
            events = conform_nodes(table, data)
        else:
            nodes[table.name] = conform_nodes(table, data)
    paths = [rel for rel, _, _ in embedded]
    if len(set(paths)) != len(paths):
        dup = next(p for p in paths if paths.count(p) > 1)
        raise ValidationError(f"image path {dup!r} belongs to more than one node",
                              record="image")
    edges: dict[Layer, dict[tuple[str, str], pa.Table]] = {}
    for layer in Layer:
        rel = catalogue.edges(layer)
        data = _read_table(dataset, layer.edge_table.lower(), partition, version=version,
                           known=frozenset({"from_table", "to_table", *edge_columns(rel)}))
        _check_text(rel.name, data)
        for column in ("from_table", "to_table"):
            if column not in data.column_names:
                raise ValidationError(f"column {column!r} is missing", record=rel.name)
        src_col = data.column("from_table").to_pylist()
        dst_col = data.column("to_table").to_pylist()
        groups: dict[tuple[str, str], pa.Table] = {}
        for src, dst in sorted(set(zip(src_col, dst_col, strict=True)), key=repr):
            if not isinstance(src, str) or not isinstance(dst, str):
                raise ValidationError(f"edge end tables must be named, got {src!r}, {dst!r}",
                                      record=rel.name)
            mask = [a == src and b == dst for a, b in zip(src_col, dst_col, strict=True)]
            groups[(src, dst)] = conform_edges(
                rel, data.filter(pa.array(mask)).select(list(edge_columns(rel))))
        edges[layer] = groups
    files: list[tuple[Path, str]] = []
    images = dataset / "images" / partition
    _no_link(dataset / "images")
    _no_link(images)
    if images.is_dir():
        files = _image_files(images)
    meshes = _dataset_meshes(dataset, partition, nodes.get(Layer.TARGET.table))
    agent_id = agent.node_id()
    validate_bulk(catalogue, nodes, edges, existing={agent_id: (AGENT_TABLE, 0)},
                  existing_parent={agent_id: None})
    if events is not None and events.num_rows:
        validate_events(events)
        known = {agent_id, *(i for data in nodes.values() for i in data.column("id").to_pylist())}
        for eid, target in zip(events.column("id").to_pylist(),
                               events.column("target").to_pylist(), strict=True):
            if target is not None and target not in known:
                raise ValidationError(f"event {_short(eid)} names target {_short(target)}, "
                                      "which is not a node of the mission",
                                      record="MissionEvent", field="target")
    return _Plan(agent, scenario, params, nodes, events, edges, embedded, files, meshes)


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

    The dataset is untrusted: the whole of it is read and checked (the API's rules for ids and
    labels, image paths confined to the mission's ``images/``, no symbolic links, the graph's
    rules) before anything is written, and a failed import leaves ``path`` as it was (absent, or
    the directory without what the import added).

    Raises
    ------
    ValidationError
        The dataset breaks a rule; the message names the table, row and field.
    MissionExistsError
        ``path`` already holds a mission.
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
    plan = _read_plan(dataset, mission_id, catalogue_of(schema or default_schema()))
    target = Path(path)
    if (target / "mission.json").exists() or (target / "lsg.db").exists():
        raise MissionExistsError(f"{target} already holds a mission")
    # built beside the target and renamed into place when complete (onto nothing or an empty
    # directory), so a killed import never leaves a mission at ``path`` that reads as valid
    staged = not os.path.lexists(target) or (
        target.is_dir() and not target.is_symlink() and not any(target.iterdir()))
    if staged:
        target.parent.mkdir(parents=True, exist_ok=True)
        _sweep_import_leftovers(target)
        build = target.parent / f".{target.name}{_IMPORTING}{uuid.uuid4().hex[:8]}"
    else:
        build = target
    created_dir = not os.path.lexists(build)
    before = set() if created_dir or not build.is_dir() else set(os.listdir(build))
    store = MissionStore.create(build, agent=plan.agent, scenario=plan.scenario,
                                params=plan.params, engine=engine, schema=schema)
    try:
        store.bulk_load(plan.nodes, plan.edges, events=plan.events)
        for rel, blob, record in plan.embedded:
            write_image_bytes(store.path, rel, blob, record=record)
        for source_file, rel in plan.files:
            write_image_bytes(store.path, rel, source_file.read_bytes(), record="images")
        for source_file, rel in plan.meshes:
            write_mesh_bytes(store.path, rel, _read_plain(source_file), record=MESHES_DIR)
        if staged:
            store.close()
            os.rename(build, target)
            store = MissionStore.open(target, engine=engine, schema=schema)
    except BaseException:
        store.close()
        _undo(build, created_dir=created_dir, before=before)
        raise
    return store


_IMPORTING = ".importing-"


def _read_plain(path: Path) -> bytes:
    """A dataset file's bytes, refusing a link put in its place after the dataset was checked."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    with os.fdopen(fd, "rb") as f:
        return f.read()


def _sweep_import_leftovers(target: Path) -> None:
    """Remove the half-built missions that killed imports into ``target`` left beside it
    (``.NAME.importing-*``), never one whose import is still running (its writer lock is
    held) nor one younger than a minute that has no lock yet."""
    for build in target.parent.glob(f".{target.name}{_IMPORTING}*"):
        if build.is_symlink() or not build.is_dir():
            continue
        paths = MissionPaths(build)
        if writer_holds(paths):
            continue
        if not paths.lock.exists() and time.time() - build.stat().st_mtime < 60:
            continue
        shutil.rmtree(build, ignore_errors=True)


def _undo(target: Path, *, created_dir: bool, before: set[str]) -> None:
    """Remove what a failed import made: the directory it created, or the entries it added."""
    if created_dir:
        shutil.rmtree(target, ignore_errors=True)
        return
    for name in set(os.listdir(target)) - before:
        entry = target / name
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
