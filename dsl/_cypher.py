"""Translating questions of the query language into Cypher.

Every question (``list``, ``count``, ``show``, ``nearest``) is a parameterised Cypher query over
the schema's public names (tables and columns from the catalogue, :mod:`dsl._columns`): user
input only ever travels as parameters, never inside the text. References in a question are
resolved first (against the in-memory graph, :class:`~dsl.Resolver`) to node ids and positions,
which the query takes as parameters too. The console's ``.cypher`` shows the result;
``store.query(q.text, q.params)`` runs it.

Time travel (``as of t``) is ``t_created <= $t AND (t_removed IS NULL OR t_removed > $t)``; a
target's status as of ``t`` is computed from its ``t_inspected`` and ``t_removed``. Pruned
targets are left out unless the filter asks about ``status``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

from lsg_db import Layer, LSGView

from ._ast import (
    And,
    Comparator,
    Comparison,
    Condition,
    CountNodes,
    Distance,
    Field,
    ListNodes,
    Membership,
    Name,
    Nearest,
    Not,
    Or,
    Origin,
    Question,
    Ref,
    Robot,
    Show,
    Span,
)
from ._columns import STATUS, catalogue_for, list_columns, show_columns, table_name
from ._errors import AmbiguousReferenceError, InvalidQueryError, UnknownNameError
from ._resolver import Resolver
from ._suggest import suggest

__all__ = ["ClassCatalog", "CypherQuery", "to_cypher"]

#: Classes present in the mission per layer (Target, Feature), for checking ``class = …``
#: and for choosing the layer of ``nearest <class>``.
ClassCatalog = Callable[[Layer], frozenset[str]]

#: The schema column each filter field reads (``status`` reads the status at the view's time).
_COLUMN_OF = {Field.CLASS: "class", Field.STATUS: "status", Field.CONFIDENCE: "confidence",
              Field.AREA: "mask_area", Field.LABEL: "label", Field.UTILITY: "utility"}
_NUMERIC = {Field.CONFIDENCE, Field.AREA, Field.UTILITY}
_OP = {Comparator.EQ: "=", Comparator.NE: "<>", Comparator.LT: "<", Comparator.LE: "<=",
       Comparator.GT: ">", Comparator.GE: ">="}


@dataclass(frozen=True, slots=True)
class CypherQuery:
    """A Cypher statement and its parameters; ``columns`` names what it returns."""

    text: str
    params: Mapping[str, Any] = field(default_factory=dict)
    columns: tuple[str, ...] = ()

    def render(self) -> str:
        """The statement, then its parameters (as the console's ``.cypher`` shows them)."""
        if not self.params:
            return self.text
        params = "\n".join(f"  ${k} = {json.dumps(v)}" for k, v in self.params.items())
        return f"{self.text}\n-- parameters:\n{params}"


class _Builder:
    """Collects the parameters of one query."""

    def __init__(self, resolver: Resolver, view: LSGView, classes: ClassCatalog | None) -> None:
        self.resolver = resolver
        self.view = view
        self.classes = classes
        self.catalogue = catalogue_for(view)
        self.params: dict[str, Any] = {}
        self._n = 0

    def param(self, value: Any, stem: str = "v") -> str:
        name = f"{stem}{self._n}"
        self._n += 1
        self.params[name] = value
        return f"${name}"

    # --- time
    def status_expr(self) -> str:
        if self.view.t is None:
            return "n.status"
        return ("CASE WHEN n.t_removed IS NOT NULL AND n.t_removed <= $t THEN 'pruned' "
                "WHEN n.t_inspected IS NOT NULL AND n.t_inspected <= $t THEN 'inspected' "
                "ELSE 'detected' END")

    def exists(self, layer: Layer, var: str = "n", *, keep_pruned: bool = False) -> list[str]:
        """Conditions that node ``var`` of ``layer`` exists at the view's time."""
        t = self.view.t
        if t is not None:
            self.params["t"] = float(t)
        if layer is Layer.TARGET and keep_pruned:
            return [] if t is None else [f"{var}.t_created <= $t"]
        if t is None:
            return [f"{var}.t_removed IS NULL"]
        return [f"{var}.t_created <= $t", f"({var}.t_removed IS NULL OR {var}.t_removed > $t)"]

    # --- origins and distances
    def origin(self, origin: Origin | None) -> str:
        if origin is None or isinstance(origin, Robot):
            position = self.resolver.robot_position(self.view)
        else:
            position = self.resolver.position(self.resolver.ref(origin, self.view), self.view)
        return self.param([float(x) for x in position], "origin")

    # --- filters
    def condition(self, cond: Condition, layer: Layer) -> str:
        if isinstance(cond, And):
            return " AND ".join(f"({self.condition(c, layer)})" for c in cond.terms)
        if isinstance(cond, Or):
            return " OR ".join(f"({self.condition(c, layer)})" for c in cond.terms)
        if isinstance(cond, Not):
            return f"NOT ({self.condition(cond.term, layer)})"
        if isinstance(cond, Distance):
            origin = self.origin(cond.origin)
            return (f"array_distance(n.position, {origin}) {_OP[cond.op]} "
                    f"{self.param(float(cond.value))}")
        if isinstance(cond, Comparison):
            prop = self.prop(cond.field, layer, cond.span)
            value = self.value(cond.field, cond.value, layer, cond.span,
                               ordered=cond.op not in (Comparator.EQ, Comparator.NE))
            return f"{prop} {_OP[cond.op]} {self.param(value)}"
        assert isinstance(cond, Membership)
        prop = self.prop(cond.field, layer, cond.span)
        values = [self.value(cond.field, v, layer, cond.span) for v in cond.values]
        return f"{prop} IN {self.param(values)}"

    def prop(self, f: Field, layer: Layer, span: Span) -> str:
        table = self.catalogue.table(layer)
        if not table.has(_COLUMN_OF[f]):
            have = [g.value for g in Field if table.has(_COLUMN_OF[g])]
            raise InvalidQueryError(
                f"{layer.name.lower()}s have no {f.value}; filter them on "
                f"{', '.join(have)} or distance", span=span)
        return self.status_expr() if f is Field.STATUS else f"n.{_COLUMN_OF[f]}"

    def value(self, f: Field, value: float | Name, layer: Layer, span: Span, *,
              ordered: bool = False) -> Any:
        if f in _NUMERIC:
            if not isinstance(value, float):
                raise InvalidQueryError(f"{f.value} is a number, not {value.text!r}",
                                        span=value.span)
            return int(value) if f is Field.AREA and value == int(value) else value
        if isinstance(value, float):
            raise InvalidQueryError(f"{f.value} is a name, not the number {value:g}", span=span)
        if ordered:
            raise InvalidQueryError(f"{f.value} is compared with = or != (or 'in'), not "
                                    "ordered", span=span)
        text = value.text
        if f is Field.STATUS:
            folded = text.casefold()
            statuses = sorted(s.value for s in self.catalogue.statuses)
            if folded not in statuses:
                raise UnknownNameError(f"no status {text!r} (a target is "
                                       f"{', '.join(statuses[:-1])} or {statuses[-1]})",
                                       span=value.span, suggestions=suggest(folded, statuses))
            return folded
        if f is Field.CLASS and self.classes is not None:
            known = self.classes(layer)
            fit = _fit_class(value, known, layer)
            if fit is not None:
                return fit
            if text not in known:
                raise UnknownNameError(
                    f"no {layer.name.lower()} of class {text!r} in this mission",
                    span=value.span, suggestions=suggest(text, sorted(known)))
        return text

    def scope(self, layer: Layer, ref: Ref) -> list[str]:
        """Conditions that node ``n`` of ``layer`` lies in the node ``ref`` names."""
        terminal = self.resolver.ref(ref, self.view)
        scope_layer = terminal.layer
        node = self.resolver.node_id(terminal, self.view)
        if terminal.is_base and layer is not Layer.TARGET:
            raise InvalidQueryError(
                f"{layer.name.lower()}s belong to targets; 'base' has none", span=ref.span)
        if scope_layer.depth >= layer.depth:
            raise InvalidQueryError(
                f"{layer.name.lower()}s are listed of a node above them; "
                f"{node!r} is a {scope_layer.name.lower()}", span=ref.span)
        if scope_layer.depth == layer.depth - 1:
            return [f"n.parent = {self.param(node, 'scope')}"]
        return [f"starts_with(n.id, {self.param(node + '/', 'scope')})"]


def _where(conds: list[str]) -> str:
    return f" WHERE {' AND '.join(conds)}" if conds else ""


def _mentions_status(cond: Condition | None) -> bool:
    if cond is None:
        return False
    if isinstance(cond, (And, Or)):
        return any(_mentions_status(c) for c in cond.terms)
    if isinstance(cond, Not):
        return _mentions_status(cond.term)
    if isinstance(cond, (Comparison, Membership)):
        return cond.field is Field.STATUS
    return False


def _returns(columns: tuple[tuple[str, str], ...], status: str) -> tuple[str, tuple[str, ...]]:
    parts = [f"{status if expr == STATUS else expr} AS `{name}`" for name, expr in columns]
    return ", ".join(parts), tuple(name for name, _ in columns)


def _nodes(b: _Builder, layer: Layer, scope: Ref | None, where: Condition | None) -> list[str]:
    # a pruned target is one removed: left out by `exists` unless the filter asks for status
    conds = b.exists(layer, keep_pruned=_mentions_status(where))
    if scope is not None:
        conds += b.scope(layer, scope)
    if where is not None:
        conds.append(f"({b.condition(where, layer)})")
    return conds


def to_cypher(
    question: Question,
    resolver: Resolver,
    *,
    view: LSGView | None = None,
    classes: ClassCatalog | None = None,
) -> CypherQuery:
    """The Cypher query that answers ``question``.

    Parameters
    ----------
    question
        A ``list``, ``count``, ``show`` or ``nearest`` statement (``path to`` is planned over
        the in-memory graph, not in Cypher).
    resolver
        Resolves the question's references (scope, origins) to node ids and positions.
    view
        The view the question reads; default: the one its ``as of`` names.
    classes
        The classes present in the mission per layer; with it, ``class = …`` values are
        checked (did-you-mean) and ``nearest <class>`` finds its layer. ``nearest`` needs it.
    """
    view = view or resolver.view_at(question.as_of, question.span)
    b = _Builder(resolver, view, classes)
    if isinstance(question, (ListNodes, CountNodes)):
        layer = question.layer
        conds = _nodes(b, layer, question.scope, question.where)
        match = f"MATCH (n:{table_name(b.catalogue, layer)}){_where(conds)}"
        if isinstance(question, CountNodes):
            return CypherQuery(f"{match} RETURN count(*) AS `count`", b.params, ("count",))
        ret, cols = _returns(list_columns(b.catalogue, layer), b.status_expr())
        text = f"{match} RETURN {ret} ORDER BY `id`"
        if question.limit is not None:
            text += f" LIMIT {b.param(question.limit, 'limit')}"
        return CypherQuery(text, b.params, cols)
    if isinstance(question, Show):
        node = resolver.node_id(resolver.ref(question.ref, view), view)
        table = view.table_of(node)
        ret, cols = _returns(show_columns(b.catalogue, table), b.status_expr())
        if view.t is not None:
            b.params["t"] = float(view.t)
        return CypherQuery(
            f"MATCH (n:{table}) WHERE n.id = {b.param(node, 'id')} RETURN {ret}",
            b.params, cols)
    if isinstance(question, Nearest):
        layer = _class_layer(question.cls, classes)
        conds = _nodes(b, layer, None, question.where)
        conds.append(f"n.class = {b.param(_class_name(question.cls, layer, classes), 'class')}")
        origin = b.origin(question.origin)
        ret, cols = _returns(list_columns(b.catalogue, layer), b.status_expr())
        text = (f"MATCH (n:{table_name(b.catalogue, layer)}){_where(conds)} RETURN {ret}, "
                f"array_distance(n.position, {origin}) AS `distance` "
                f"ORDER BY `distance`, `id` LIMIT 1")
        return CypherQuery(text, b.params, (*cols, "distance"))
    raise InvalidQueryError(
        f"{type(question).__name__} has no Cypher form: 'path to' is planned over the "
        "in-memory graph", span=question.span)


def _class_layer(name: Name, classes: ClassCatalog | None) -> Layer:
    if classes is None:
        raise InvalidQueryError("'nearest' needs the mission's classes", span=name.span)
    fits = [layer for layer in (Layer.TARGET, Layer.FEATURE)
            if name.text.casefold() in {c.casefold() for c in classes(layer)}]
    if not fits:
        known = sorted(classes(Layer.TARGET) | classes(Layer.FEATURE))
        raise UnknownNameError(f"no target or feature of class {name.text!r} in this mission",
                               span=name.span, suggestions=suggest(name.text, known))
    if len(fits) > 1:
        raise AmbiguousReferenceError(
            f"class {name.text!r} is both a target class and a feature class",
            candidates=[f.name.lower() for f in fits], span=name.span)
    return fits[0]


def _class_name(name: Name, layer: Layer, classes: ClassCatalog | None) -> str:
    assert classes is not None
    fit = _fit_class(name, classes(layer), layer)
    return name.text if fit is None else fit


def _fit_class(name: Name, known: Collection[str], layer: Layer) -> str | None:
    """The class ``name`` means: its exact spelling, else the one class equal ignoring case.

    ``None`` when no class fits; a spelling that fits several classes only ignoring case
    (``Car`` for ``car`` and ``CAR``) is ambiguous and names them all.
    """
    if name.text in known:
        return name.text
    folded = name.text.casefold()
    fits = sorted(k for k in known if k.casefold() == folded)
    if len(fits) > 1:
        raise AmbiguousReferenceError(
            f"{layer.name.lower()} class {name.text!r} fits {', '.join(map(repr, fits))} "
            "only ignoring case; spell it exactly", candidates=fits, span=name.span)
    return fits[0] if fits else None
