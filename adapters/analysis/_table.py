"""The paper's Table I for any mission: time, length and |E|/|N| per layer of each query's
hierarchical route, beside the values the paper measured on its field run.

A query's route comes from the mission's own event log when the mission loop recorded it (an
event whose detail holds the route's ``segments``, as :meth:`planner.Route.to_json` writes
them); otherwise the statement is resolved through the DSL and planned here with
:func:`planner.plan_route`, from where the robot ended the mission.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import dsl
from lsg_db import Layer, MissionStore, Phase, Status
from planner import Terminal, plan_route

from ._mission import trajectory

__all__ = [
    "PAPER_QUERIES",
    "PAPER_TABLE_I",
    "LayerCost",
    "QueryPlan",
    "end_position",
    "operator_queries",
    "recorded_plans",
    "table_one",
    "table_rows",
]

#: The paper's Table I (field run, Jetson Orin): per layer (time ms, length m, "|E|/|N|");
#: None where the paper says "Nil". ``*`` marks values summed over several local graphs.
PAPER_TABLE_I: dict[str, dict[Layer, tuple[float | None, float | None, str]]] = {
    "Target-D-car-0": {Layer.TARGET: (None, None, "1/2"), Layer.LEVEL: (None, None, "1/2"),
                       Layer.POSE: (0.178, 12.541, "23/24")},
    "Return to Base": {Layer.TARGET: (0.0486, 9.798, "3/3"), Layer.LEVEL: (None, None, "2/4"),
                       Layer.POSE: (0.120, 12.541, "22/23")},
    "Visit front-bumper-1 in Level-0 of car-1": {
        Layer.TARGET: (0.05302, 9.798, "3/3"), Layer.LEVEL: (None, None, "2/4*"),
        Layer.POSE: (0.2018, 19.499, "45/47*")},
    "Visit front-right-door-1 in Level-0 of car-0": {
        Layer.TARGET: (0.0542, 9.798, "3/3"), Layer.LEVEL: (None, None, "2/4*"),
        Layer.POSE: (0.1602, 13.14, "23/24")},
    "Visit tailgate-1 in Level-0 of car-1": {
        Layer.TARGET: (0.0593, 9.798, "3/3"), Layer.LEVEL: (None, None, "2/4*"),
        Layer.POSE: (0.1754, 12.579, "45/47*")},
}
#: The paper's operator queries, in its order (the robot starts where the mission ended).
PAPER_QUERIES = ("Return to Base", "Visit front-bumper-1 in Level-0 of car-1",
                 "Visit front-right-door-1 in Level-0 of car-0",
                 "Visit tailgate-1 in Level-0 of car-1")


@dataclass(frozen=True, slots=True)
class LayerCost:
    """One layer's part of a route: planning time, length, |E| and |N| summed over the
    ``graphs`` local graphs planned over."""

    time_ms: float
    length: float
    edges: int
    order: int
    graphs: int

    @property
    def edges_nodes(self) -> str:
        return f"{self.edges}/{self.order}" + ("*" if self.graphs > 1 else "")


@dataclass(frozen=True)
class QueryPlan:
    """One row of Table I: the query, where its route came from and its per-layer costs."""

    query: str
    source: str  # "events" (recorded by the mission) or "planned" (here, now)
    layers: dict[Layer, LayerCost]
    length: float
    total_ms: float
    t: float | None = None
    detail: dict[str, Any] = field(default_factory=dict, compare=False)


def _costs(segments: Sequence[dict[str, Any]]) -> dict[Layer, LayerCost]:
    acc: dict[Layer, list[float]] = {}
    for seg in segments:
        row = acc.setdefault(Layer(seg["layer"]), [0.0, 0.0, 0, 0, 0])
        row[0] += float(seg["time_ms"])
        row[1] += float(seg["length"])
        row[2] += int(seg["edges"])
        row[3] += int(seg["order"])
        row[4] += 1
    return {layer: LayerCost(v[0], v[1], int(v[2]), int(v[3]), int(v[4]))
            for layer, v in acc.items()}


def _layer_costs(layers: dict[str, Any]) -> dict[Layer, LayerCost]:
    """Costs from a ``Route.by_layer()``-shaped mapping ({layer: {time_ms, length, edges,
    order, graphs}})."""
    return {Layer(k): LayerCost(float(v.get("time_ms", 0.0)), float(v.get("length", 0.0)),
                                int(v.get("edges", 0)), int(v.get("order", 0)),
                                int(v.get("graphs", 1)))
            for k, v in layers.items()}


def _routes_of(data: dict[str, Any]) -> list[tuple[str, dict[Layer, LayerCost], float,
                                                    float]]:
    """(planner, per-layer costs, length, time_ms) of every route an event's detail holds:
    ``segments`` (``Route.to_json``), ``hp`` / ``layers`` (``Route.by_layer``), ``vp`` (a
    volumetric leg or a list of them), or ``planner`` with ``time_ms``."""
    out = []
    if data.get("segments"):
        layers = _costs(data["segments"])
        out.append((str(data.get("planner", "hp")), layers,
                    float(data.get("length", sum(c.length for c in layers.values()))),
                    float(data.get("time_ms", sum(c.time_ms for c in layers.values())))))
    elif isinstance(data.get("layers"), dict):
        layers = _layer_costs(data["layers"])
        out.append((str(data.get("planner", "hp")), layers,
                    float(data.get("length", sum(c.length for c in layers.values()))),
                    float(data.get("time_ms", sum(c.time_ms for c in layers.values())))))
    elif "planner" in data and "time_ms" in data:
        out.append((str(data["planner"]), {}, float(data.get("length", 0.0)),
                    float(data["time_ms"])))
    hp = data.get("hp")
    if isinstance(hp, dict):
        out.extend(("hp", layers, length, ms) for _, layers, length, ms in
                   _routes_of({**hp, "planner": "hp"}))
    vp = data.get("vp")
    for leg in vp if isinstance(vp, list) else [vp] if isinstance(vp, dict) else []:
        if isinstance(leg, dict) and "time_ms" in leg:
            out.append(("vp", {}, float(leg.get("length", 0.0)), float(leg["time_ms"])))
    return out


def recorded_plans(store: MissionStore, *, phase: Phase | None = Phase.OPERATOR,
                   planner: str | None = "hp") -> list[QueryPlan]:
    """Routes the mission loop recorded in its event log, of one ``phase`` (operator queries
    by default; None for all) and ``planner`` (``hp``, ``vp``; None for both); each
    :class:`QueryPlan` has ``detail["planner"]`` and ``detail["phase"]``."""
    events = store.events(phase=phase)
    out = []
    for t, ph, kind, target, detail in zip(
        events.column("t").to_pylist(), events.column("phase").to_pylist(),
        events.column("kind").to_pylist(), events.column("target").to_pylist(),
        events.column("detail").to_pylist(), strict=True,
    ):
        data = json.loads(detail) if detail else {}
        if not isinstance(data, dict):
            continue
        if isinstance(data.get("route"), dict):
            data = {**data, **data["route"]}
        query = str(data.get("query") or data.get("statement")
                    or f"{kind} {data.get('to') or target or ''}").strip()
        for name, layers, length, ms in _routes_of(data):
            if planner is None or name == planner:
                out.append(QueryPlan(query, "events", layers, length=length, total_ms=ms,
                                     t=float(t), detail={"planner": name, "phase": ph}))
    return out


def operator_queries(store: MissionStore) -> list[str]:
    """The queries to put in Table I: the paper's when the mission holds the paper's parts
    (the two-car field mission), else ``Return to Base`` and one ``Visit <feature> in
    Level-0 of <target>`` per inspected target (the feature seen from its middle view pose)."""
    session = dsl.Session(store)
    try:
        for q in PAPER_QUERIES:
            session.run(q)
        return list(PAPER_QUERIES)
    except dsl.QueryError:
        pass
    queries = ["Return to Base"]
    for target in sorted(store.targets(Status.INSPECTED)):
        levels = store.local_graph(Layer.LEVEL, target).children
        if not levels:
            continue
        poses = store.local_graph(Layer.POSE, levels[0]).children
        for pose in poses[len(poses) // 2:] + poses[: len(poses) // 2]:
            features = store.local_graph(Layer.FEATURE, pose)
            if features.children:
                level_label = store.local_graph(Layer.LEVEL, target).labels[1]
                target_label = store.local_graph(Layer.TARGET).labels[
                    store.local_graph(Layer.TARGET).ids.index(target)]
                queries.append(f"Visit {features.labels[1]} in {level_label} of {target_label}")
                break
    return queries


def end_position(store: MissionStore) -> list[float]:
    """Where the robot ended the mission: the terminal of the last operator query the loop
    logged, else the base if it returned there, else its last recorded pose."""
    base = store.local_graph(Layer.TARGET).pose_of(store.agent)
    events = store.events()
    for phase, kind, detail in reversed(list(zip(
            events.column("phase").to_pylist(), events.column("kind").to_pylist(),
            events.column("detail").to_pylist(), strict=True))):
        data = json.loads(detail) if detail else {}
        terminal = data.get("terminal") if isinstance(data, dict) else None
        if kind == "query" and isinstance(terminal, dict):
            pose = terminal.get("pose")
            if pose and store.alive(pose):
                parent = store.parent_of(pose)
                if parent is not None:
                    return [float(v) for v in store.local_graph(Layer.POSE, parent)
                            .pose_of(pose)]
            if terminal.get("target") in (None, store.agent):
                return [float(v) for v in base]
        if phase == Phase.RETURN_TO_BASE.value:
            return [float(v) for v in base]
    path = trajectory(store)
    return [float(v) for v in (path.poses[-1] if len(path.t) else base)]


def table_one(store: MissionStore, queries: Sequence[str] | None = None, *,
              robot: Sequence[float] | None = None, recorded: bool = True,
              repeats: int = 5) -> list[QueryPlan]:
    """Table I of a mission: the operator routes the mission loop recorded (``recorded``),
    then ``queries`` (default :func:`operator_queries`) resolved through the DSL and planned
    here with the hierarchical planner on the final LSG from ``robot`` (default
    :func:`end_position`), each from where the previous one ended. Planned times are the
    median of ``repeats`` plans."""
    out = recorded_plans(store) if recorded else []
    if queries is None:
        queries = operator_queries(store)
    session = dsl.Session(store)
    position = [float(v) for v in (end_position(store) if robot is None else robot)]
    for query in queries:
        result = session.run(query)
        if not isinstance(result, dsl.TerminalResult):
            raise dsl.InvalidQueryError(f"{query!r} is not a navigation statement")
        term = result.terminal
        goal = (Terminal.base() if term.target == store.agent
                else Terminal(term.target, term.level, term.pose, term.feature))
        runs = []
        for _ in range(max(1, repeats)):
            t0 = time.perf_counter_ns()
            route = plan_route(store, position, goal)
            runs.append(((time.perf_counter_ns() - t0) / 1e6, route))
        runs.sort(key=lambda r: r[0])
        total, route = runs[len(runs) // 2]
        layers = _costs([s.to_json() for s in route.segments])
        out.append(QueryPlan(query, "planned", layers, length=route.length, total_ms=total,
                             detail={"planner": "hp", "waypoints": len(route.waypoints)}))
        if len(route.waypoints):
            position = [float(v) for v in route.waypoints[-1]]
    return out


def table_rows(plans: Sequence[QueryPlan]) -> list[dict[str, Any]]:
    """Flat rows for a DataFrame: per layer ``<layer> ms``, ``<layer> m``, ``<layer> E/N``
    for this mission and ``paper <layer> ...`` where the paper has the same query."""
    rows = []
    for plan in plans:
        row: dict[str, Any] = {"query": plan.query, "source": plan.source}
        paper = PAPER_TABLE_I.get(plan.query, {})
        for layer in (Layer.TARGET, Layer.LEVEL, Layer.POSE):
            cost = plan.layers.get(layer)
            row[f"{layer.value} ms"] = None if cost is None else round(cost.time_ms, 4)
            row[f"{layer.value} m"] = None if cost is None else round(cost.length, 3)
            row[f"{layer.value} E/N"] = None if cost is None else cost.edges_nodes
            p = paper.get(layer)
            row[f"paper {layer.value} ms"] = None if p is None else p[0]
            row[f"paper {layer.value} m"] = None if p is None else p[1]
            row[f"paper {layer.value} E/N"] = None if p is None else p[2]
        rows.append(row)
    return rows
