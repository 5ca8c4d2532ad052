"""Running statements against a mission: parse, resolve, translate, execute.

:class:`Session` is what the console, ``lsg query`` and Python users run statements through.
Navigation statements resolve to :class:`~dsl.Terminal` nodes; questions run as Cypher
(:func:`~dsl.to_cypher`) through ``store.query``; ``path to`` goes to the attached planner;
``cypher`` passes Cypher through (read-only unless the session is writable).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from lsg_db import Layer, LSGError, LSGView, MissionStore, Terminal

from ._ast import (
    CountNodes,
    Cypher,
    GoTo,
    Inspect,
    ListNodes,
    Nearest,
    PathTo,
    ReturnToBase,
    Show,
    Span,
    Statement,
    Visit,
)
from ._cypher import CypherQuery, to_cypher
from ._errors import (
    CypherRefusedError,
    InvalidQueryError,
    PlanningUnavailableError,
    QueryError,
    WriteRefusedError,
    clip_words,
)
from ._guard import Refusal, check_cypher
from ._parser import parse
from ._resolver import Resolver

__all__ = [
    "PathPlanner",
    "PlannedRoute",
    "Result",
    "RouteResult",
    "RouteSegment",
    "RowsResult",
    "Session",
    "TerminalResult",
    "error_to_json",
    "is_write",
]


class RouteSegment(Protocol):
    """One per-layer segment of a :class:`PlannedRoute` (:class:`planner.Segment`)."""

    @property
    def nodes(self) -> Sequence[str]: ...

    def to_json(self) -> dict[str, Any]: ...


class PlannedRoute(Protocol):
    """The route a :class:`PathPlanner` returns: :class:`planner.Route` is one (the query
    language sits below the planner, so it names the route by what it offers)."""

    @property
    def terminal(self) -> Terminal: ...

    @property
    def segments(self) -> Sequence[RouteSegment]: ...

    @property
    def length(self) -> float: ...

    def to_json(self) -> dict[str, Any]: ...


class PathPlanner(Protocol):
    """What answers ``path to``: plans from the robot (at ``robot``, x y z) to the terminal
    nodes over ``view`` without moving, and returns the route (``route.to_json()`` is
    ``{"length": metres along the graph, "total_length": metres driven, "approach": {"from",
    "to", "node", "length", "planned": false} or null, "segments": [{"layer", "parent",
    "nodes", "length", "time_ms", "edges", "order"}, ...], "waypoints": [[x, y, z, qx, qy,
    qz, qw], ...], "handover", "handover_length"}``; ``approach`` and ``total_length`` may be
    missing from other planners' routes)."""

    def __call__(
        self, view: LSGView, terminal: Terminal, robot: Sequence[float]
    ) -> PlannedRoute: ...


@dataclass(frozen=True, slots=True)
class TerminalResult:
    """The answer to a navigation statement: the terminal nodes to drive to."""

    statement: Statement
    terminal: Terminal
    #: The mission's agent id: how the base is written in JSON.
    agent: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {"terminal": self.terminal.to_json(agent=self.agent)}


@dataclass(frozen=True, slots=True)
class RowsResult:
    """The answer to a question: rows (dicts keyed by ``columns``) and the Cypher that ran."""

    statement: Statement
    columns: tuple[str, ...]
    rows: tuple[dict[str, Any], ...]
    cypher: CypherQuery | None = field(default=None, compare=False)

    def to_json(self) -> dict[str, Any]:
        return {"rows": [{k: _jsonable(v) for k, v in row.items()} for row in self.rows]}


@dataclass(frozen=True, slots=True)
class RouteResult:
    """The answer to ``path to``: the planned route (not driven), one row per leg: the
    straight approach from the robot to the first view pose (unplanned), each per-layer
    segment, the straight hand-over at the end (unplanned)."""

    statement: Statement
    terminal: Terminal
    route: PlannedRoute
    columns: tuple[str, ...] = ("layer", "parent", "nodes", "length", "time_ms", "edges",
                                "order", "planned")

    @property
    def rows(self) -> tuple[dict[str, Any], ...]:
        body = self.route.to_json()
        rows: list[dict[str, Any]] = []
        empty = {"parent": None, "time_ms": None, "edges": None, "order": None,
                 "planned": False}
        approach = body.get("approach")
        if approach:
            end = approach["node"] or _point(approach["to"])
            rows.append({**empty, "layer": "approach", "nodes": f"robot > {end}",
                         "length": approach["length"]})
        rows.extend({**seg.to_json(), "nodes": " > ".join(seg.nodes), "planned": True}
                    for seg in self.route.segments)
        if body.get("handover"):
            segments = self.route.segments
            last = segments[-1].nodes[-1] if segments else \
                (approach["node"] or "robot") if approach else "robot"
            rows.append({**empty, "layer": "handover", "nodes": f"{last} > {body['handover']}",
                         "length": body.get("handover_length", 0.0)})
        return tuple(rows)

    @property
    def total_length(self) -> float:
        """Metres driven, straight legs included (``route.to_json()["total_length"]``)."""
        body = self.route.to_json()
        return float(body.get("total_length", self.route.length))

    def to_json(self) -> dict[str, Any]:
        return {"route": self.route.to_json()}


def _point(xyz: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in xyz) + ")"


Result = TerminalResult | RowsResult | RouteResult


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return str(value)


# ----------------------------------------------------------------------------- cypher writes
def is_write(cypher: str) -> str | None:
    """The first clause of ``cypher`` that writes data (``CREATE``, ``SET``, ``CHECKPOINT``
    ...), or None (:func:`dsl.check_cypher` judges it).

    String literals, quoted names, comments and names such as ``AS set`` are skipped, so
    ``RETURN 'CREATE'`` reads.
    """
    return check_cypher(cypher, writable=True).writes


def _span_in(statement: Cypher, start: int, end: int) -> Span:
    """The span of ``statement.text[start:end]`` in the whole statement."""
    base = statement.text_span
    before = statement.text[:start]
    newlines = before.count("\n")
    column = start - (before.rfind("\n") + 1) + 1 if newlines else base.column + start
    return Span(base.start + start, base.start + max(end, start + 1), base.line + newlines,
                column)


# ----------------------------------------------------------------------------- errors as JSON
def error_to_json(exc: LSGError) -> dict[str, Any]:
    """``{"error": {"kind", "message", "line", "column", ...}}`` for ``--json`` output."""
    body: dict[str, Any] = {
        "kind": type(exc).__name__,
        "message": clip_words(LSGError.__str__(exc)),
        "line": getattr(exc, "line", None),
        "column": getattr(exc, "column", None),
    }
    if exc.suggestions:
        body["suggestions"] = list(exc.suggestions)
    for name in ("expected", "candidates"):
        value = getattr(exc, name, None)
        if value:
            body[name] = list(value)
    return {"error": body}


# ----------------------------------------------------------------------------- the session
class Session:
    """Statements against one mission store.

    Parameters
    ----------
    store
        The mission (usually opened read-only).
    writable
        Let ``cypher`` statements write (the store must be open read-write, too).
    robot
        The robot's position (x, y, z) for ``to robot`` and distances; default the base.
    planner
        Answers ``path to``; without one ``path to`` resolves its terminal nodes and then
        raises :class:`~dsl.PlanningUnavailableError`.

    Examples
    --------
    >>> session = Session(store)  # e.g. MissionStore.open("missions/two-car", read_only=True)
    >>> session.run("visit front-bumper-1 in Level-0 of car-1").terminal.pose
    'car-1/Level-0/pose-10'
    """

    def __init__(
        self,
        store: MissionStore,
        *,
        writable: bool = False,
        robot: Sequence[float] | None = None,
        planner: PathPlanner | None = None,
    ) -> None:
        self.store = store
        self.writable = writable
        self.planner = planner
        self.resolver = Resolver(store, robot=robot)

    # --- entry points
    def run(self, text: str) -> Result:
        """Parse and execute one statement. Only :class:`lsg_db.LSGError` is raised."""
        statement = parse(text)
        try:
            return self.execute(statement)
        except QueryError as exc:
            if not exc.text:
                exc.text = text
            raise

    def explain(self, text: str) -> CypherQuery:
        """The Cypher a question runs (the console's ``.cypher``)."""
        statement = parse(text)
        try:
            if isinstance(statement, Cypher):
                return CypherQuery(statement.text)
            if isinstance(statement, (ListNodes, CountNodes, Show, Nearest)):
                return to_cypher(statement, self.resolver, classes=self.classes)
            raise InvalidQueryError(
                f"{_kind(statement)} runs no Cypher: navigation and 'path to' are resolved "
                "and planned over the in-memory graph", span=statement.span)
        except QueryError as exc:
            if not exc.text:
                exc.text = text
            raise

    def execute(self, statement: Statement) -> Result:
        """Execute a parsed statement."""
        if isinstance(statement, (Visit, GoTo, Inspect, ReturnToBase)):
            return TerminalResult(statement, self.resolver.resolve(statement), self.store.agent)
        if isinstance(statement, PathTo):
            view = self.resolver.view_at(statement.as_of, statement.span)
            terminal = self.resolver.ref(statement.ref, view)
            return self._plan(statement, view, terminal)
        if isinstance(statement, Cypher):
            return self._cypher(statement)
        query = to_cypher(statement, self.resolver, classes=self.classes)
        return self._rows(statement, query)

    # --- for completion
    def classes(self, layer: Layer) -> frozenset[str]:
        """The classes of ``layer``'s nodes (Target, Feature) in the mission."""
        if layer not in (Layer.TARGET, Layer.FEATURE):
            return frozenset()

        def build(view: LSGView) -> frozenset[str]:
            rows = self.store.query(
                f"MATCH (n:{layer.table}) WHERE n.class IS NOT NULL RETURN DISTINCT n.class AS c")
            return frozenset(r["c"] for r in rows.to_pylist())

        # kept with the store's graph: re-read after a commit, gone when the store closes
        found: frozenset[str] = self.store.derived(f"dsl/classes/{layer.value}", build)
        return found

    def labels(self, kind: str, scope: str | None = None) -> list[str]:
        """Labels for completion: ``kind`` ``target``, ``level``, ``node``, or ``child`` with
        ``scope`` a path of labels (``car-1/Level-0``) whose children are wanted."""
        if kind == "child":
            if not scope:
                return []
            node = self.resolver.resolve_scope_path(scope.split("/"))
            return [] if node is None else self.resolver.labels("child", scope=node)
        return self.resolver.labels(kind)

    # --- the one place that plans
    def _plan(self, statement: PathTo, view: LSGView, terminal: Terminal) -> RouteResult:
        if self.planner is None:
            named = terminal.to_json(agent=view.agent).items()
            raise PlanningUnavailableError(
                "planning is not available yet: 'path to' resolved to "
                f"{self.resolver.node_id(terminal, view)!r} "
                f"({', '.join(f'{k} {v}' for k, v in named if v)}), but no planner is "
                "attached to this session")
        route = self.planner(view, terminal, self.resolver.robot_position(view))
        return RouteResult(statement, terminal, route)

    # --- questions
    def _rows(self, statement: Statement, query: CypherQuery) -> RowsResult:
        table = self.store.query(query.text, dict(query.params))
        rows = tuple(table.to_pylist())
        columns = tuple(table.column_names) or query.columns
        return RowsResult(statement, columns, rows, query)

    def _cypher(self, statement: Cypher) -> RowsResult:
        check = check_cypher(statement.text, writable=self.writable)
        if check.refusal is not None:
            span = _span_in(statement, check.start, check.end)
            if check.refusal is Refusal.WRITE:
                raise WriteRefusedError(check.message, span=span)
            if check.refusal is Refusal.SHAPE:
                raise InvalidQueryError(check.message, span=span, suggestions=check.suggestions)
            raise CypherRefusedError(check.message, span=span)
        if check.writes is not None and self.store.read_only:
            raise WriteRefusedError(
                f"cypher: {check.writes} writes, but the mission is open read-only",
                span=statement.span)
        return self._rows(statement, CypherQuery(check.text))


def _kind(statement: Statement) -> str:
    return {Visit: "visit", GoTo: "go to", Inspect: "inspect", ReturnToBase: "return to base",
            PathTo: "path to"}.get(type(statement), type(statement).__name__)
