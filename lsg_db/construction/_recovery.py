"""Rebuilding the construction state from the store: everything a constructor reads back.

A constructor keeps no file of its own: label counters, the inspection under way (its levels,
its latest level and whether that level is closed, its latest view pose), the target inspected
last, target attributes, polygons and feature counters are all read from the mission, so a
constructor opened on an existing mission continues where the last one stopped (and one opened
after a crash continues from the last committed frame).

Reads go through the store's read API (:meth:`~lsg_db.MissionStore.targets`,
:meth:`~lsg_db.MissionStore.nodes`, :meth:`~lsg_db.MissionStore.node`,
:meth:`~lsg_db.MissionStore.local_graph`). Three reads need a query, each says why: tombstoned
levels and poses (their indices are never reused; the read API shows live nodes only),
tombstoned features (likewise their labels), and target attributes in bulk (the in-memory
mirror holds no confidence, mask area or image size).

Nothing here writes; the classes at the top are the mutable working state the exploration and
inspection modules keep in step with their own commits.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from .._errors import ValidationError
from .._model import Layer, Status
from .._store import MissionStore
from ._geometry import Ring

__all__ = [
    "InspectionProgress",
    "LevelState",
    "Recovered",
    "TargetInfo",
    "feature_counter",
    "inspection_under_way",
    "label_counters",
    "last_inspected",
    "load_inspection",
    "node_table",
    "read_polygon",
    "read_target_infos",
    "recover",
]

#: ``<prefix>-<k>``: a label with an index (targets ``car-3``, features ``hood-0``).
INDEXED = re.compile(r"^(.*)-(\d+)$")

#: The Target columns the rules read (:class:`TargetInfo`), by their names in the schema.
RULE_COLUMNS = ("id", "class", "position", "confidence", "mask_area", "image_width",
                "image_height", "t_created")


def node_table(store: MissionStore, layer: Layer, *columns: str) -> str:
    """The name of ``layer``'s node table in the mission's schema catalogue, checked to have
    ``columns`` (a schema without one raises :class:`~lsg_db.ValidationError` naming it)."""
    table = store.catalogue.table(layer)
    for name in columns:
        table.column(name)
    return table.name


# ----------------------------------------------------------------------------- working state
class TargetInfo:
    """The immutable attributes of a target the rules need (cached per constructor), and its
    view-pose polygon once it is inspected and read (None until then)."""

    __slots__ = ("area", "cls", "confidence", "id", "polygon", "position", "t_created")

    def __init__(self, row: Mapping[str, Any]) -> None:
        """From a row of :data:`RULE_COLUMNS`."""
        self.id: str = row["id"]
        self.cls: str = row["class"]
        self.position: npt.NDArray[np.float64] = np.asarray(row["position"], dtype=np.float64)
        self.confidence = float(row["confidence"])
        self.area = float(row["mask_area"]) / (float(row["image_width"])
                                               * float(row["image_height"]))
        self.t_created = float(row["t_created"])
        self.polygon: shapely.Polygon | None = None


class LevelState:
    """The latest level of the target under inspection and its view poses."""

    __slots__ = ("first_pose", "id", "index", "last_pose", "next_pose_index", "open", "poses")

    def __init__(self, level_id: str, index: int, *, open_: bool, poses: int = 0,
                 first_pose: str | None = None, last_pose: str | None = None,
                 next_pose_index: int = 0) -> None:
        self.id = level_id
        self.index = index
        self.open = open_
        self.poses = poses
        self.first_pose = first_pose
        self.last_pose = last_pose
        self.next_pose_index = next_pose_index


class InspectionProgress:
    """An inspection under way: the target, its live levels by index, the next level index
    (tombstoned levels count: indices are never reused) and its latest level (None before the
    first :meth:`~lsg_db.LSGConstructor.open_level`)."""

    __slots__ = ("level", "levels", "next_level_index", "target")

    def __init__(self, target: str, levels: dict[int, str], next_level_index: int,
                 level: LevelState | None) -> None:
        self.target = target
        self.levels = levels
        self.next_level_index = next_level_index
        self.level = level


@dataclass(frozen=True, slots=True)
class Recovered:
    """What :func:`recover` read back: the next label index per class, the target inspected
    last, and the inspection under way."""

    next_index: Mapping[str, int]
    current_inspected: str | None
    inspection: InspectionProgress | None


# ----------------------------------------------------------------------------- on open
def recover(store: MissionStore) -> Recovered:
    """The construction state of a mission as its store holds it (see
    :class:`~lsg_db.ConstructionState`)."""
    target = inspection_under_way(store)
    return Recovered(
        next_index=label_counters(store),
        current_inspected=last_inspected(store),
        inspection=load_inspection(store, target) if target is not None else None,
    )


def label_counters(store: MissionStore) -> dict[str, int]:
    """Per class, one past the highest index of a ``<class>-<k>`` target, pruned ones included
    (a target's id is its label)."""
    counters: dict[str, int] = {}
    for target in (*store.targets(), *store.targets(Status.PRUNED)):
        m = INDEXED.match(target)
        if m:
            prefix, k = m.group(1), int(m.group(2))
            counters[prefix] = max(counters.get(prefix, 0), k + 1)
    return counters


def last_inspected(store: MissionStore) -> str | None:
    """The inspected target with the latest ``t_inspected`` (then ``t_created``, then id)."""
    best: tuple[float, float, str] | None = None
    for target in store.targets(Status.INSPECTED):
        node = store.node(target)
        t_inspected = node.properties.get("t_inspected")
        key = (-math.inf if t_inspected is None else float(t_inspected), node.t_created, target)
        best = key if best is None or key > best else best
    return best[2] if best is not None else None


def inspection_under_way(store: MissionStore) -> str | None:
    """The detected target with live levels (the latest started when several have), or None.

    An inspection shows in the store with its first level: one started with no level opened
    yet is not recovered (it wrote nothing).
    """
    detected = set(store.targets(Status.DETECTED))
    ids, _, parents = store.nodes(Layer.LEVEL)
    started = [(store.node(level).t_created, parent)
               for level, parent in zip(ids, parents, strict=True) if parent in detected]
    return max(started)[1] if started else None


def load_inspection(store: MissionStore, target: str) -> InspectionProgress:
    """The progress of the inspection of ``target``: its levels, its latest level's poses, and
    whether that level is closed (its last pose has the edge back to the level node).

    A one-pose level cannot be told closed (closing it writes nothing): it comes back open.
    """
    # A query, not the read API: tombstoned levels keep their index (never reused) and the
    # read API shows live nodes only.
    level_table = node_table(store, Layer.LEVEL, "level_index")
    levels = store.query(
        f"MATCH (l:{level_table}) WHERE l.parent = $p RETURN l.id AS id, l.level_index AS i, "
        "l.t_removed AS removed", {"p": target}).to_pylist()
    alive = sorted((r["i"], r["id"]) for r in levels if r["removed"] is None)
    progress = InspectionProgress(target, dict(alive),
                                  1 + max((r["i"] for r in levels), default=-1), None)
    if not alive:
        return progress
    index, level_id = alive[-1]
    # A query for the same reason: tombstoned poses keep their index.
    pose_table = node_table(store, Layer.POSE, "pose_index")
    poses = store.query(
        f"MATCH (p:{pose_table}) WHERE p.parent = $l RETURN p.id AS id, p.pose_index AS i, "
        "p.t_removed AS removed", {"l": level_id}).to_pylist()
    live = [pid for _, pid in sorted((r["i"], r["id"]) for r in poses if r["removed"] is None)]
    first, last = (live[0], live[-1]) if live else (None, None)
    closed = False
    if first is not None and last != first:
        closed = any({u, v} == {level_id, last} for u, v, _, _ in
                     store.local_graph(Layer.POSE, level_id).edges())
    progress.level = LevelState(
        level_id, index, open_=not closed, poses=len(live), first_pose=first, last_pose=last,
        next_pose_index=1 + max((r["i"] for r in poses), default=-1),
    )
    return progress


# ----------------------------------------------------------------------------- on demand
def read_target_infos(store: MissionStore, ids: Sequence[str]) -> list[TargetInfo]:
    """The rules' attributes of targets ``ids`` (in that order)."""
    if not ids:
        return []
    # A query, not MissionStore.node: the mirror holds no confidence, mask area or image size,
    # and node() is one database read per target where a prune reads hundreds at once.
    table = node_table(store, Layer.TARGET, *RULE_COLUMNS)
    columns = ", ".join(f"n.{name} AS {name}" for name in RULE_COLUMNS)
    rows = store.query(f"MATCH (n:{table}) WHERE n.id IN $ids RETURN {columns}",
                       {"ids": list(ids)}).to_pylist()
    by_id = {row["id"]: TargetInfo(row) for row in rows}
    return [by_id[i] for i in ids]


def read_polygon(store: MissionStore, target: str) -> Ring:
    """An inspected target's stored view-pose polygon (its ``polygon_x`` / ``polygon_y``)."""
    node_table(store, Layer.TARGET, "polygon_x", "polygon_y")
    props = store.node(target).properties
    xs, ys = props.get("polygon_x"), props.get("polygon_y")
    if not xs or not ys or len(xs) != len(ys) or len(xs) < 3:
        raise ValidationError(f"inspected target {target!r} has no readable polygon "
                              f"(polygon_x={xs!r}, polygon_y={ys!r})", record="Target",
                              field="polygon")
    return tuple((float(x), float(y)) for x, y in zip(xs, ys, strict=True))


def feature_counter(store: MissionStore, level: str) -> dict[str, int]:
    """Per part class, one past the highest ``<part>-<k>`` feature label in ``level``."""
    # A query, not the read API: tombstoned features keep their labels (never reused), and the
    # read API shows live nodes only and no feature class.
    table = node_table(store, Layer.FEATURE, "class")
    rows = store.query(
        f"MATCH (f:{table}) WHERE f.parent STARTS WITH $prefix "
        "RETURN f.class AS cls, f.label AS label", {"prefix": f"{level}/"}).to_pylist()
    counter: dict[str, int] = {}
    for row in rows:
        m = INDEXED.match(row["label"])
        if m and m.group(1) == row["cls"]:
            counter[row["cls"]] = max(counter.get(row["cls"], 0), int(m.group(2)) + 1)
    return counter
