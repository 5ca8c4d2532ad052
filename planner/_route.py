"""Routes: what the hierarchical planner returns, printable as the paper's Table I row.

A :class:`Route` ends at a :class:`lsg_db.Terminal` (the one terminal type, which the query
language's resolver returns too) and is what ``path to`` answers in a :class:`dsl.Session`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from lsg_db import Layer, LSGError, Terminal

__all__ = ["Leg", "NoRouteError", "Place", "PlanningError", "Route", "Segment"]


class PlanningError(LSGError, RuntimeError):
    """The planner could not produce a route."""


class NoRouteError(PlanningError):
    """No path joins two nodes of a local graph.

    Attributes
    ----------
    layer
        The layer whose graph has no path.
    source, target
        The two nodes that are not joined (for the Target layer: the targets lacking a
        traversal link).
    """

    def __init__(self, message: str, *, layer: Layer, source: str, target: str) -> None:
        super().__init__(message)
        self.layer = layer
        self.source = source
        self.target = target


@dataclass(frozen=True, slots=True)
class Place:
    """Where the robot is in the LSG: the inspected target, level and view pose it stands at
    (all None when it is not at any view pose: then it plans from the Target graph's agent)."""

    position: tuple[float, float, float]
    target: str | None = None
    level: str | None = None
    pose: str | None = None
    distance: float | None = None  # from the robot to that pose, metres


@dataclass(frozen=True, slots=True)
class Segment:
    """A route through one local graph.

    Attributes
    ----------
    layer
        Layer of the local graph.
    parent
        Its frontier (parent) node id.
    nodes
        The node ids walked, in order; consecutive segments meet at frontier nodes or at a
        hand-over between two targets' view poses.
    length
        Metres along the graph's edges.
    time_ms
        Planning time of this segment (fetching the local graph and searching it).
    edges, order
        |E| and |N| of the local graph planned over.
    """

    layer: Layer
    parent: str
    nodes: tuple[str, ...]
    length: float
    time_ms: float
    edges: int
    order: int

    def to_json(self) -> dict[str, Any]:
        return {"layer": self.layer.value, "parent": self.parent, "nodes": list(self.nodes),
                "length": self.length, "time_ms": self.time_ms, "edges": self.edges,
                "order": self.order}


@dataclass(frozen=True, slots=True)
class Leg:
    """A straight leg off the graph that no planner searched: the robot drives it directly.

    Attributes
    ----------
    start, end
        Where it starts and ends (x, y, z, metres).
    node
        The view pose it ends at, when known.
    length
        Metres, straight.
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    node: str | None
    length: float

    def to_json(self) -> dict[str, Any]:
        return {"from": list(self.start), "to": list(self.end), "node": self.node,
                "length": self.length, "planned": False}


@dataclass(frozen=True)
class Route:
    """A hierarchical route: per-layer segments and the waypoint poses to drive through.

    ``approach`` is the straight, unplanned leg from the robot to the first view pose of the
    route (the robot is rarely exactly at a pose; far from every pose it is all of the way
    there); ``handover`` names the node reached off the graph at the end (a detected target
    or the base), with ``handover_length`` the straight distance to it from the last view
    pose (from the robot, when the route has no view pose). ``length`` counts graph edges
    only; ``total_length`` adds both straight legs.
    """

    start: Place
    terminal: Terminal
    segments: tuple[Segment, ...]
    waypoints: npt.NDArray[np.float64]
    handover: str | None = None
    handover_length: float = 0.0
    landmarks: tuple[str, ...] = field(default=())
    #: The view pose the approach leg ends at, when the planner names it (else it is read
    #: from the start place or the first pose segment).
    approach_node: str | None = None

    @property
    def length(self) -> float:
        """Metres along graph edges (all segments; the Target layer's landmark route counts
        its own traversal edges)."""
        return float(sum(s.length for s in self.segments))

    @property
    def approach(self) -> Leg | None:
        """The straight leg from the robot to the route's first view pose; None when the
        robot stands on it, when there is nothing to drive, or when the first leg is the
        hand-over itself (a detected target or the base, straight from the robot)."""
        if len(self.waypoints) == 0 or (self.start.pose is None and self.handover is not None):
            return None
        here = np.asarray(self.start.position, dtype=np.float64)
        end = np.asarray(self.waypoints[0, :3], dtype=np.float64)
        length = float(np.linalg.norm(end - here))
        if length == 0.0:
            return None
        node = self.approach_node or self.start.pose
        if node is None and self.segments and self.segments[0].layer is Layer.POSE:
            node = self.segments[0].nodes[0]
        return Leg((float(here[0]), float(here[1]), float(here[2])),
                   (float(end[0]), float(end[1]), float(end[2])), node, length)

    @property
    def total_length(self) -> float:
        """Metres driven: the approach leg, the graph edges and the hand-over leg."""
        approach = self.approach
        return (approach.length if approach is not None else 0.0) + self.length + \
            self.handover_length

    @property
    def time_ms(self) -> float:
        return float(sum(s.time_ms for s in self.segments))

    def by_layer(self) -> dict[Layer, dict[str, float]]:
        """Per layer: time (ms), length (m), |E| and |N| summed over the graphs planned over
        (the paper's Table I; "Nil" layers are absent)."""
        out: dict[Layer, dict[str, float]] = {}
        for s in self.segments:
            row = out.setdefault(s.layer, {"time_ms": 0.0, "length": 0.0, "edges": 0,
                                           "order": 0, "graphs": 0})
            row["time_ms"] += s.time_ms
            row["length"] += s.length
            row["edges"] += s.edges
            row["order"] += s.order
            row["graphs"] += 1
        return out

    def table_row(self, query: str = "") -> str:
        """One row of Table I: time, length, |E|/|N| for the Target, Level and Pose layers
        (``*`` marks values summed over several graphs)."""
        cells = []
        per = self.by_layer()
        for layer in (Layer.TARGET, Layer.LEVEL, Layer.POSE):
            row = per.get(layer)
            if row is None:
                cells.append(f"{'Nil':>8} {'Nil':>8} {'-':>7}")
                continue
            star = "*" if row["graphs"] > 1 else ""
            cells.append(f"{row['time_ms']:8.4f} {row['length']:8.3f} "
                         f"{int(row['edges']):>3}/{int(row['order'])}{star:<1}")
        return f"{query:<48} " + " | ".join(cells)

    def to_json(self) -> dict[str, Any]:
        approach = self.approach
        return {
            "length": self.length,
            "total_length": self.total_length,
            "approach": approach.to_json() if approach is not None else None,
            "segments": [s.to_json() for s in self.segments],
            "waypoints": self.waypoints.tolist(),
            "handover": self.handover,
            "handover_length": self.handover_length,
        }
