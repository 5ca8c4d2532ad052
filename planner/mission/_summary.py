"""What a mission produced, read from its store and the loop's state."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from lsg_db import Layer, MissionStore, Status

from ._phases import LoopState

__all__ = ["MissionSummary", "TargetSummary", "summarise"]


@dataclass(frozen=True)
class TargetSummary:
    """One target of the Target graph (pruned ones included).

    ``position`` is the node's (the estimate it was registered with, from one view);
    ``centre`` and ``extent`` are the box fused from its inspection's views and ``vertices``
    its mesh's vertex count (the ``geometry`` event; ``None`` for a target not inspected).
    """

    id: str
    label: str
    cls: str
    status: Status
    position: tuple[float, float, float]
    levels: int
    poses: int
    features: int
    reason: str | None = None
    mesh: str | None = None
    centre: tuple[float, float, float] | None = None
    extent: tuple[float, float, float] | None = None
    vertices: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {"id": self.id, "label": self.label, "class": self.cls,
                "status": self.status.value, "position": list(self.position),
                "levels": self.levels, "poses": self.poses, "features": self.features,
                "reason": self.reason, "mesh": self.mesh,
                "centre": None if self.centre is None else list(self.centre),
                "extent": None if self.extent is None else list(self.extent),
                "vertices": self.vertices}


@dataclass(frozen=True)
class MissionSummary:
    """Targets with their levels, poses and features; travels and operator queries."""

    targets: tuple[TargetSummary, ...]
    mission_s: float
    frames: int
    scans: int
    travels: tuple[dict[str, Any], ...]
    queries: tuple[dict[str, Any], ...]
    given_up: tuple[dict[str, Any], ...]
    notes: tuple[dict[str, Any], ...]

    @property
    def inspected(self) -> tuple[TargetSummary, ...]:
        return tuple(t for t in self.targets if t.status is Status.INSPECTED)


def summarise(store: MissionStore, state: LoopState, *, mission_s: float) -> MissionSummary:
    """Read the summary off the store (every target, alive or pruned) and the loop state."""
    ids = store.targets() + store.targets(Status.PRUNED)
    geometry = {}
    for event in store.events(kind="geometry").to_pylist():
        detail = event["detail"]
        geometry[event["target"]] = json.loads(detail) if isinstance(detail, str) else detail
    rows = []
    for tid in sorted(ids, key=lambda i: store.node(i).t_created):
        node = store.node(tid)
        status = store.status(tid)
        levels = poses = features = 0
        if status is Status.INSPECTED:
            lv = store.local_graph(Layer.LEVEL, tid).children
            levels = len(lv)
            for level in lv:
                pg = store.local_graph(Layer.POSE, level)
                poses += len(pg.children)
                features += sum(len(store.local_graph(Layer.FEATURE, p).children)
                                for p in pg.children)
        raw = node.properties.get("position") or (0.0, 0.0, 0.0)
        pos = (float(raw[0]), float(raw[1]), float(raw[2]))
        reason = node.properties.get("removed_reason") if status is Status.PRUNED else None
        mesh = node.properties.get("mesh")
        geo = geometry.get(tid) or {}
        rows.append(TargetSummary(tid, node.label, str(node.properties.get("class", "")),
                                  status, pos, levels, poses, features,
                                  None if reason is None else str(reason),
                                  None if mesh is None else str(mesh),
                                  _vec(geo.get("centre")), _vec(geo.get("extent")),
                                  geo.get("vertices")))
    return MissionSummary(tuple(rows), mission_s, state.frames, state.scans,
                          tuple(state.travels), tuple(state.queries), tuple(state.given_up),
                          tuple(state.notes))


def _vec(value: Any) -> tuple[float, float, float] | None:
    if not isinstance(value, list) or len(value) != 3:
        return None
    return (float(value[0]), float(value[1]), float(value[2]))
