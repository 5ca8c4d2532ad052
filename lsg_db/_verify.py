"""Invariant a mission directory against the store's invariants, and repair what can be repaired.

:func:`verify_mission` reads a mission the way an auditor would: it trusts nothing it has not
checked, writes nothing (the database is opened read-only, the writer lock only probed) and
reports every broken rule it finds as a :class:`Violation` instead of stopping at the first.
:func:`repair_mission` does the repairs that lose nothing: it completes an unfinished
checkpoint (``lsg.db.wal`` / ``lsg.db.shadow`` that block every read-only open) and finishes or
removes the image writes of a frame a killed writer left behind.
"""

from __future__ import annotations

import json
import math
import os
import signal
import stat
import struct
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np

from ._catalogue import Catalogue, EdgeShape, NodeTable, catalogue_of
from ._engine import Engine, EngineConfig, engine_name
from ._errors import LSGError, RecoveryPendingError, ValidationError
from ._events import validate_events
from ._images import (
    IMAGES_DIR,
    check_image_path,
    leftover_files,
    pending_path,
    sweep_pending_images,
)
from ._mission import Manifest, MissionPaths, WriterLock, check_database_file, writer_holds
from ._model import AGENT_TABLE, EdgeKind, Layer
from ._schema import Schema, default_schema
from ._store import referenced_images
from ._validate import QUATERNION_TOLERANCE, as_label, as_node_id

__all__ = ["Invariant", "Violation", "repair_mission", "verify_mission"]

#: The engines' page size: a database file is a whole number of pages.
_PAGE = 4096
_PNG = b"\x89PNG\r\n\x1a\n"
#: Violations of one kind listed one by one before the rest are counted in one line.
_MAX_EACH = 20
_RECOVERY = ("an unfinished checkpoint: no read-only open works until a read-write open "
             "completes it (lsg verify --repair does)")


class Invariant(Enum):
    """The invariant a :class:`Violation` breaks."""

    FILES = "files"  # the directory's files: lsg.db, mission.json, leftovers
    RECOVERY = "recovery"  # an unfinished checkpoint blocks read-only opens
    DATABASE = "database"  # the engine cannot open or read the database
    MANIFEST = "manifest"  # mission.json, and its agreement with the database
    SCHEMA = "schema"  # the schema version
    IDS = "ids"  # ids and labels follow the rules; an id is its parent's id + its label
    PARENT = "parent"  # every node's parent exists and is of the layer above
    POSITION = "position"  # positions and times are finite
    QUATERNION = "quaternion"  # pose quaternions have norm 1
    VALUE = "value"  # statuses, confidences, edge kinds and weights the rules allow
    EDGE = "edge"  # every edge lies inside one local graph, at most once
    IMAGE = "image"  # every image path is inside images/ and names a PNG file
    MESH = "mesh"  # every mesh path is inside the mission and names a file
    EVENT = "event"  # mission events


@dataclass(frozen=True, slots=True)
class Violation:
    """One broken invariant: which rule, where (a file, a table and node id), and what.

    ``repairable`` says whether :func:`repair_mission` (``lsg verify --repair``) fixes it.
    """

    invariant: Invariant
    where: str
    message: str
    repairable: bool = False

    def __str__(self) -> str:
        return f"[{self.invariant.value}] {self.where}: {self.message}"


class _Report:
    def __init__(self) -> None:
        self.violations: list[Violation] = []
        self._counts: dict[tuple[Invariant, str], int] = {}

    def add(self, check: Invariant, where: str, message: str, *, key: str = "",
            repairable: bool = False) -> None:
        n = self._counts.get((check, key), 0) + 1
        self._counts[(check, key)] = n
        if n <= _MAX_EACH:
            self.violations.append(Violation(check, _clean(where), _clean(message), repairable))

    def finish(self) -> list[Violation]:
        for (check, key), n in self._counts.items():
            if n > _MAX_EACH:
                self.violations.append(Violation(
                    check, key or check.value, f"and {n - _MAX_EACH} more of this kind"))
        return self.violations


def _clean(text: str) -> str:
    """One line, control characters escaped, at most 300 characters (values are hostile)."""
    text = "".join(c if c.isprintable() else f"\\x{ord(c):02x}" if ord(c) < 256
                   else f"\\u{ord(c):04x}" for c in text)
    return text if len(text) <= 300 else text[:297] + "..."


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


# ----------------------------------------------------------------------------- files
def _check_files(paths: MissionPaths, report: _Report, *, live: bool) -> bool:
    """The database file and the engine's recovery files; False when the database cannot be
    opened at all."""
    try:
        check_database_file(paths)
    except LSGError as exc:
        report.add(Invariant.FILES, paths.database.name, str(exc))
        return False
    size = paths.database.stat().st_size
    if size % _PAGE:
        report.add(Invariant.FILES, paths.database.name,
                   f"is {size} bytes, not a whole number of {_PAGE}-byte pages: "
                   f"{size % _PAGE} bytes were appended to it or it was cut short")
    shadow = paths.database.with_name(paths.database.name + ".shadow")
    if not live and os.path.lexists(shadow):
        report.add(Invariant.RECOVERY, shadow.name, _RECOVERY, repairable=True)
    for file in leftover_files(paths.root):
        report.add(Invariant.FILES, file.relative_to(paths.root).as_posix(),
                   "an image write a killed writer left (lsg verify --repair finishes or "
                   "removes it)", key="leftover", repairable=True)
    return True


# ----------------------------------------------------------------------------- nodes
def _check_nodes(root: Path, eng: Engine, catalogue: Catalogue, report: _Report
                 ) -> dict[str, tuple[str, str | None]]:
    """Every node table's rows; returns id -> (table, parent) of every node."""
    nodes: dict[str, tuple[str, str | None]] = {}
    tables: dict[str, dict[str, list[object]]] = {}
    for table in catalogue.lsg_tables:
        data = eng.arrow(f"MATCH (n:{table.name}) RETURN "
                         + ", ".join(f"n.{c} AS {c}" for c in table.names),
                         context=f"reading {table.name}")
        tables[table.name] = {c: data.column(c).to_pylist() for c in data.column_names}
        for nid, parent in zip(tables[table.name]["id"], tables[table.name]["parent"],
                               strict=True):
            if isinstance(nid, str):
                nodes[nid] = (table.name, parent if isinstance(parent, str) else None)
    for table in catalogue.lsg_tables:
        _check_table(root, table, tables[table.name], nodes, report)
    agents = len(tables.get(AGENT_TABLE, {}).get("id", []))
    if agents != 1:
        report.add(Invariant.PARENT, AGENT_TABLE, f"the mission has {agents} agents, not 1")
    return nodes


def _check_table(root: Path, table: NodeTable, cols: dict[str, list[object]],
                 nodes: dict[str, tuple[str, str | None]], report: _Report) -> None:
    name = table.name
    is_agent = name == AGENT_TABLE
    layer = table.layer
    want_parent = None if is_agent or layer is None else layer.parent_table
    for row, nid in enumerate(cols["id"]):
        where = f"{name} {_short(nid)}" if isinstance(nid, str) else f"{name} row {row}"
        label, parent = cols["label"][row], cols["parent"][row]
        try:
            as_node_id(nid, record=where, field="id")
            as_label(label, record=where)
            expected = label if is_agent or parent is None or layer is Layer.TARGET \
                else f"{parent}/{label}"
            if nid != expected:
                raise ValidationError(f"id {_short(nid)} is not {_short(expected)} (its "
                                      "parent's id and its label)", record=where, field="id")
        except ValidationError as exc:
            report.add(Invariant.IDS, where, str(exc), key=f"{name}.ids")
        if is_agent:
            if parent is not None:
                report.add(Invariant.PARENT, where, f"the agent has a parent {_short(parent)}")
        elif parent is None or not isinstance(parent, str):
            report.add(Invariant.PARENT, where, "has no parent", key=f"{name}.parent")
        elif parent not in nodes:
            report.add(Invariant.PARENT, where, f"parent {_short(parent)} does not exist",
                       key=f"{name}.parent")
        elif nodes[parent][0] != want_parent:
            report.add(Invariant.PARENT, where, f"parent {_short(parent)} is a {nodes[parent][0]}, "
                       f"not a {want_parent}", key=f"{name}.parent")
        _check_numbers(name, cols, row, where, report)
        for column, check in (("image", Invariant.IMAGE), ("mesh", Invariant.MESH)):
            if column in cols and cols[column][row] is not None:
                report_key = f"{name}.{column}"
                _check_file_ref(root, check, column, cols[column][row], where, report,
                                report_key)


def _check_numbers(name: str, cols: dict[str, list[object]], row: int, where: str,
                   report: _Report) -> None:
    position = cols["position"][row]
    if not _finite(position, 3):
        report.add(Invariant.POSITION, where,
                   f"position {_short(position)} is not 3 finite numbers", key=f"{name}.position")
    created, removed = cols["t_created"][row], cols["t_removed"][row]
    if not _finite([created], 1) or float(created) < 0:  # type: ignore[arg-type]
        report.add(Invariant.POSITION, where, f"t_created {_short(created)} is not a finite time "
                   "of at least 0", key=f"{name}.time")
    elif removed is not None and (not _finite([removed], 1)
                                  or float(removed) < float(created)):  # type: ignore[arg-type]
        report.add(Invariant.POSITION, where, f"t_removed {_short(removed)} is not a finite time "
                   f"after t_created {created}", key=f"{name}.time")
    if "pose" in cols:
        pose = cols["pose"][row]
        if not _finite(pose, 7):
            report.add(Invariant.QUATERNION, where, f"pose {_short(pose)} is not 7 finite numbers",
                       key=f"{name}.pose")
        else:
            assert isinstance(pose, list)
            norm = math.sqrt(sum(float(q) ** 2 for q in pose[3:]))
            if abs(norm - 1.0) > QUATERNION_TOLERANCE:
                report.add(Invariant.QUATERNION, where,
                           f"quaternion {tuple(pose[3:])} has norm {norm:.6g}, not 1 (zeroed "
                           "or overwritten bytes read back as such poses)", key=f"{name}.pose")
    if "status" in cols:
        status = cols["status"][row]
        if status not in ("detected", "inspected", "pruned"):
            report.add(Invariant.VALUE, where, f"status {_short(status)} is not detected, "
                       "inspected or pruned", key=f"{name}.status")
    if "confidence" in cols:
        conf = cols["confidence"][row]
        if conf is not None and not (_finite([conf], 1) and 0 <= float(conf) <= 1):  # type: ignore[arg-type]
            report.add(Invariant.VALUE, where, f"confidence {_short(conf)} is not in [0, 1]",
                       key=f"{name}.confidence")


def _finite(value: object, n: int) -> bool:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        return False
    try:
        return bool(np.all(np.isfinite(np.asarray(value, dtype=np.float64))))
    except (TypeError, ValueError):
        return False


# ----------------------------------------------------------------------------- files named
def _check_file_ref(root: Path, check: Invariant, column: str, rel: object, where: str,
                    report: _Report, key: str) -> None:
    if column == "image":
        try:
            check_image_path(rel, record=where)
        except ValidationError as exc:
            report.add(check, where, str(exc), key=key)
            return
    elif (not isinstance(rel, str) or not rel or rel.startswith("/") or "\\" in rel
          or any(p in ("", ".", "..") for p in rel.split("/"))
          or any(not c.isprintable() for c in rel)):
        report.add(check, where, f"{column} {_short(rel)} is not a relative path inside the "
                   "mission", key=key)
        return
    assert isinstance(rel, str)
    path = root
    for part in rel.split("/"):
        path = path / part
        try:
            mode = os.lstat(path).st_mode
        except FileNotFoundError:
            if column == "image" and os.path.lexists(pending_path(root / rel)):
                report.add(check, where, f"image {rel} is still pending: its frame was "
                           "committed when its writer was killed (lsg verify --repair, or any "
                           "writable open, finishes it)", key=key, repairable=True)
            else:
                report.add(check, where, f"{column} file {rel} is missing", key=key)
            return
        except OSError as exc:
            report.add(check, where, f"{column} file {rel}: {exc.strerror}", key=key)
            return
        if stat.S_ISLNK(mode):
            report.add(check, where, f"{path.relative_to(root)} is a symbolic link", key=key)
            return
    if not stat.S_ISREG(mode):
        report.add(check, where, f"{column} {rel} is not a regular file", key=key)
        return
    if column == "image":
        try:
            with open(path, "rb") as f:
                head = f.read(24)
        except OSError as exc:
            report.add(check, where, f"image {rel}: {exc.strerror}", key=key)
            return
        if len(head) < 24 or not head.startswith(_PNG) or head[12:16] != b"IHDR":
            report.add(check, where, f"image {rel} is not a PNG file", key=key)
            return
        width, height = struct.unpack(">II", head[16:24])
        if width == 0 or height == 0:
            report.add(check, where, f"image {rel} is {width}x{height} pixels", key=key)
    elif os.path.getsize(path) == 0:
        report.add(check, where, f"{column} file {rel} is empty", key=key)


def _check_orphans(root: Path, referenced: set[str], report: _Report) -> None:
    """Image files no node names (a frame killed before its commit, under an old lsg-db)."""
    images = root / IMAGES_DIR
    if images.is_symlink():
        report.add(Invariant.IMAGE, IMAGES_DIR, "is a symbolic link")
        return
    for here, _dirs, files in os.walk(images, followlinks=False):
        for name in files:
            rel = (Path(here) / name).relative_to(root).as_posix()
            if name.startswith("."):
                continue  # leftovers: reported by the file check
            if rel not in referenced:
                report.add(Invariant.IMAGE, rel, "no node names this image file (left by a frame "
                           "that was never committed; lsg verify --repair removes it)",
                           key="orphan", repairable=True)


# ----------------------------------------------------------------------------- edges
def _check_edges(eng: Engine, catalogue: Catalogue, nodes: dict[str, tuple[str, str | None]],
                 report: _Report) -> int:
    total = 0
    for layer in Layer:
        rel = catalogue.edges(layer)
        props = ", ".join(f"e.{c} AS {c}" for c in rel.names)
        data = eng.arrow(f"MATCH (a)-[e:{rel.name}]->(b) RETURN a.id AS u, label(a) AS ut, "
                         f"b.id AS v, label(b) AS vt, {props}", context=f"reading {rel.name}")
        cols = {c: data.column(c).to_pylist() for c in data.column_names}
        seen: set[tuple[str, str]] = set()
        total += data.num_rows
        for row in range(data.num_rows):
            u, v, ut, vt = cols["u"][row], cols["v"][row], cols["ut"][row], cols["vt"][row]
            where = f"{rel.name} {_short(u)}-{_short(v)}"
            key = f"{rel.name}"
            rule = catalogue.edge_rule(layer, str(ut), str(vt))
            if rule is None:
                report.add(Invariant.EDGE, where, f"a {layer.name.title()} edge cannot join a {ut} "
                           f"to a {vt}", key=key)
                continue
            if u not in nodes or v not in nodes:
                report.add(Invariant.EDGE, where, "an end has no valid id", key=key)
                continue
            pu, pv = nodes[u][1], nodes[v][1]
            if rule.shape is EdgeShape.PARENT and pv != u:
                report.add(Invariant.EDGE, where, f"{_short(v)} is not in the local graph of "
                           f"{_short(u)} (its parent is {_short(pv)})", key=key)
            elif rule.shape is EdgeShape.SIBLING and pu != pv:
                report.add(Invariant.EDGE, where, "the ends are in different local graphs "
                           f"(parents {_short(pu)} and {_short(pv)}); edges are intra-layer",
                           key=key)
            pair = (min(str(u), str(v)), max(str(u), str(v)))
            if pair in seen:
                report.add(Invariant.EDGE, where, "the edge is stored more than once", key=key)
            seen.add(pair)
            kind = cols["kind"][row]
            allowed = {k.value for k in rule.kinds}
            weight = cols["weight"][row]
            if kind not in allowed:
                report.add(Invariant.VALUE, where, f"kind {_short(kind)} is not "
                           f"{' or '.join(sorted(allowed))}", key=f"{key}.kind")
            elif kind == EdgeKind.SYMBOLIC.value and weight is not None:
                report.add(Invariant.VALUE, where, f"a symbolic edge has weight {weight}",
                           key=f"{key}.weight")
            elif kind != EdgeKind.SYMBOLIC.value and not (
                    _finite([weight], 1) and float(weight) >= 0):
                report.add(Invariant.VALUE, where, f"weight {_short(weight)} is not a finite "
                           "distance", key=f"{key}.weight")
            created = cols["t_created"][row]
            if not _finite([created], 1):
                report.add(Invariant.POSITION, where, f"t_created {_short(created)} is not finite",
                           key=f"{key}.time")
    return total


def _check_events(eng: Engine, catalogue: Catalogue, nodes: dict[str, tuple[str, str | None]],
                  report: _Report) -> None:
    table = catalogue.events
    if table is None:
        return
    data = eng.arrow(f"MATCH (e:{table.name}) RETURN "
                     + ", ".join(f"e.{c} AS {c}" for c in table.names),
                     context="reading mission events")
    try:
        validate_events(data)
    except ValidationError as exc:
        report.add(Invariant.EVENT, table.name, str(exc))
    if "target" in data.column_names:
        for eid, target in zip(data.column("id").to_pylist(), data.column("target").to_pylist(),
                               strict=True):
            if target is not None and target not in nodes:
                report.add(Invariant.EVENT, f"{table.name} {_short(eid)}",
                           f"target {_short(target)} is not a node of the mission",
                           key="event.target")


# ----------------------------------------------------------------------------- entry points
def _check_meta(eng: Engine, manifest: Manifest | None, schema: Schema, name: str,
                report: _Report) -> None:
    try:
        rows = eng.rows("MATCH (m:LSGMeta) RETURN m.key, m.value", context="reading LSGMeta")
    except LSGError as exc:
        report.add(Invariant.DATABASE, "LSGMeta", f"the database has no mission metadata ({exc})")
        return
    meta: dict[str, list[object]] = {}
    for key, value in rows:
        meta.setdefault(str(key), []).append(value)
    expected = {"schema_version": str(schema.version), "engine": name}
    if manifest is not None:
        expected["mission_id"] = manifest.mission_id
    for key in ("schema_version", "engine", "mission_id"):
        values = meta.get(key, [])
        if len(values) != 1:
            report.add(Invariant.MANIFEST, f"LSGMeta {key}",
                       f"the database records {len(values)} values, not 1")
        elif key in expected and values[0] != expected[key]:
            report.add(Invariant.MANIFEST, f"LSGMeta {key}",
                       f"the database records {_short(values[0])}, mission.json and this "
                       f"lsg-db {_short(expected[key])}")


_CHILD = """
import json, sys
from lsg_db import verify_mission
found = verify_mission(sys.argv[1], engine=sys.argv[2])
print(json.dumps([[v.invariant.value, v.where, v.message, v.repairable] for v in found]))
"""


def _verify_isolated(path: Path, engine: str) -> list[Violation]:
    """:func:`verify_mission` in a child process: a damaged page that crashes the engine
    natively (a segmentation fault, not an engine error) becomes one violation."""
    try:
        child = subprocess.run([sys.executable, "-c", _CHILD, str(path), engine],
                               capture_output=True, text=True, timeout=3600, check=False)
    except subprocess.TimeoutExpired:
        return [Violation(Invariant.DATABASE, "lsg.db", "reading the database took over an "
                          "hour; the file is damaged or enormous")]
    if child.returncode < 0:
        try:
            name = signal.Signals(-child.returncode).name
        except ValueError:
            name = f"signal {-child.returncode}"
        return [Violation(Invariant.DATABASE, "lsg.db", f"the {engine} engine crashed ({name}) "
                          "reading the database: the file is damaged; restore the mission from "
                          "a copy or an export")]
    if child.returncode != 0:
        lines = child.stderr.strip().splitlines() or ["no output"]
        return [Violation(Invariant.DATABASE, "lsg.db", _clean(f"verifying failed: {lines[-1]}"))]
    return [Violation(Invariant(i), w, m, bool(r)) for i, w, m, r in json.loads(child.stdout)]


def verify_mission(
    path: str | os.PathLike[str],
    *,
    engine: str | None = None,
    schema: Schema | None = None,
    config: EngineConfig | None = None,
    isolate: bool = False,
) -> list[Violation]:
    """Every broken invariant of the mission at ``path`` (an empty list: it is sound).

    Checked: the files (``lsg.db`` whole pages, no unfinished checkpoint, no leftovers of a
    killed writer); ``mission.json`` (valid, same engine, schema version and mission id as the
    database); every node (id and label rules, an id is its parent's id plus its label, the
    parent exists in the layer above, finite positions and times, unit pose quaternions, known
    statuses, confidences in [0, 1]); every edge (inside one local graph, kinds and weights the
    rules allow, stored once); image and mesh paths (inside the mission, no links, present; an
    image is a PNG file; no image file that no node names); mission events.

    Nothing is written: the database is opened read-only and the writer lock only probed.
    With ``isolate`` the checks run in a child process, so that a damaged page that crashes
    the engine itself is reported as a violation instead of ending this process (``schema`` and
    ``config`` then take their defaults).

    Raises
    ------
    MissionNotFoundError
        ``path`` is not a directory.
    """
    paths = MissionPaths(Path(path))
    name = engine_name(engine)
    if isolate:
        if not paths.root.is_dir():
            Manifest.read(paths.manifest)  # raises MissionNotFoundError naming the path
        return _verify_isolated(paths.root, name)
    report = _Report()
    schema = schema or default_schema()
    manifest: Manifest | None = None
    try:
        manifest = Manifest.read(paths.manifest)
    except ValidationError as exc:
        report.add(Invariant.MANIFEST, paths.manifest.name, str(exc))
    except LSGError as exc:
        if not paths.root.is_dir():
            raise
        report.add(Invariant.MANIFEST, paths.manifest.name, str(exc))
    if manifest is not None:
        if manifest.engine != name:
            report.add(Invariant.MANIFEST, paths.manifest.name,
                       f"the mission was written by {manifest.engine}; verify it with "
                       f"LSG_ENGINE={manifest.engine} (this process uses {name})")
            return report.finish()
        if manifest.schema_version != schema.version:
            report.add(Invariant.SCHEMA, paths.manifest.name,
                       f"schema version {manifest.schema_version}; this lsg-db checks version "
                       f"{schema.version}"
                       + (" (run lsg migrate first)" if manifest.schema_version < schema.version
                          else ""))
            return report.finish()
    live = writer_holds(paths)
    if not _check_files(paths, report, live=live):
        return report.finish()
    try:
        eng = Engine(paths.database, name=name, read_only=True,
                     config=config or EngineConfig.from_env())
    except RecoveryPendingError:
        if not any(v.invariant is Invariant.RECOVERY for v in report.violations):
            report.add(Invariant.RECOVERY, paths.database.name, _RECOVERY, repairable=True)
        return report.finish()
    except LSGError as exc:
        report.add(Invariant.DATABASE, paths.database.name, str(exc))
        return report.finish()
    catalogue = catalogue_of(schema)
    try:
        _check_meta(eng, manifest, schema, name, report)
        nodes = _check_nodes(paths.root, eng, catalogue, report)
        _check_edges(eng, catalogue, nodes, report)
        _check_events(eng, catalogue, nodes, report)
        if not live:  # a live writer's next frame may be writing its images right now
            _check_orphans(paths.root, referenced_images(eng, catalogue), report)
    except LSGError as exc:
        report.add(Invariant.DATABASE, paths.database.name, f"reading the database failed: {exc}")
    finally:
        eng.close()
    return report.finish()


def repair_mission(
    path: str | os.PathLike[str],
    *,
    engine: str | None = None,
    schema: Schema | None = None,
    config: EngineConfig | None = None,
) -> list[str]:
    """Repair what loses nothing, under the mission's writer lock; returns what it did.

    - An unfinished checkpoint (``lsg.db.wal`` / ``lsg.db.shadow``) is completed by opening the
      database read-write once and checkpointing it.
    - Image writes of a frame a killed writer left are finished (the frame was committed) or
      removed (it was not); image files no node names are removed.

    Raises
    ------
    MissionLockedError
        A live writer holds the mission (its files are in use, not damaged).
    MissionNotFoundError, ValidationError
        ``path`` is no mission, or its manifest is broken (that is not repaired).
    """
    paths = MissionPaths(Path(path))
    manifest = Manifest.read(paths.manifest)
    name = engine_name(engine)
    if manifest.engine != name:
        raise ValidationError(f"mission {paths.root} was written by {manifest.engine}; repair "
                              f"it with LSG_ENGINE={manifest.engine}", field="engine")
    check_database_file(paths)
    catalogue = catalogue_of(schema or default_schema())
    done: list[str] = []
    lock = WriterLock(paths.lock)
    lock.acquire(hint="not repairing a mission a live writer holds")
    try:
        pending = [p.name for p in (paths.database.with_name(paths.database.name + s)
                                    for s in (".wal", ".shadow")) if os.path.lexists(p)]
        eng = Engine(paths.database, name=name, read_only=False,
                     config=config or EngineConfig.from_env())
        try:
            if pending:
                eng.execute("CHECKPOINT", context="completing the unfinished checkpoint")
                done.append(f"completed the unfinished checkpoint ({', '.join(pending)})")
            done += sweep_pending_images(
                paths.root, lambda rels: referenced_images(eng, catalogue, rels))
            done += _remove_orphans(paths.root, referenced_images(eng, catalogue))
        finally:
            eng.close()
    finally:
        lock.release()
    return done


def _remove_orphans(root: Path, referenced: Iterable[str]) -> list[str]:
    keep = set(referenced)
    images = root / IMAGES_DIR
    if images.is_symlink() or not images.is_dir():
        return []
    done = []
    for here, _dirs, files in os.walk(images, followlinks=False):
        for name in files:
            file = Path(here) / name
            rel = file.relative_to(root).as_posix()
            if not name.startswith(".") and rel not in keep and name.endswith(".png"):
                file.unlink()
                done.append(f"removed {rel} (no node names it)")
    return done


