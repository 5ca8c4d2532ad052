"""Resolving references of the query language to nodes of a mission's LSG.

A reference (``front-bumper-1 in Level-0 of car-1``, ``Target-D-car-0``,
``car-1/Level-0/front-bumper-1``, ``base``) resolves to :class:`Terminal` nodes — target,
level, pose, feature — the hierarchical planner is given. Names are looked up in the label
indexes of :mod:`dsl._labels` (the in-memory graph, never Cypher), one index per view, kept
with the view's graph (:meth:`lsg_db.LSGView.derived`).

Lookup rules:

* ``of <target>`` and ``in <level>`` narrow the search; a missing level or target is inferred
  when only one fits, and reported as ambiguous (listing the candidates) otherwise.
* A bare name is looked up layer by layer from the top (agent and targets, then levels, then
  poses and features); the first layer that holds it decides, and within it the name must
  be unique.
* Labels match as the mission spells them; a name that matches no label exactly but exactly one
  label ignoring case is taken to mean that label.
* A display label ``Target-D-car-0`` names target ``car-0`` and must carry the target's status
  letter at the view's time (D detected, I inspected).
* The terminal pose of a feature is its parent pose (the pose it was observed from).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from lsg_db import Layer, LSGView, Status, Terminal, UnknownNodeError, ValidationError

from ._ast import (
    Base,
    GoTo,
    Inspect,
    Name,
    Navigation,
    Node,
    Path,
    Ref,
    ReturnToBase,
    Span,
    Visit,
)
from ._errors import (
    AmbiguousReferenceError,
    InvalidQueryError,
    StatusMismatchError,
    UnknownNameError,
)
from ._labels import LABEL_INDEX, LabelIndex
from ._suggest import suggest

__all__ = ["Resolver"]

_DISPLAY = re.compile(r"^target-([a-z])-(.+)$", re.IGNORECASE)
_MAX_CANDIDATES = 8


# ----------------------------------------------------------------------------- the resolver
def _describe(t: Terminal) -> str:
    return t.node or "base"


class Resolver:
    """Resolves references against a view of a mission (live, or as of a time).

    Parameters
    ----------
    view
        The graph to resolve against: a :class:`lsg_db.MissionStore` (live, and ``as of``
        works) or any :class:`lsg_db.LSGView` (e.g. ``store.at(100)``).
    robot
        The robot's current position (x, y, z), the origin of ``to robot`` and of distance
        filters without an origin. Default: the agent's position, the mission's base, where
        a finished mission ends.

    Examples
    --------
    >>> from dsl import parse
    >>> terminal = Resolver(store).resolve(parse("Visit front-bumper-1 in Level-0 of car-1"))
    >>> terminal.target, terminal.level, terminal.pose
    ('car-1', 'car-1/Level-0', 'car-1/Level-0/pose-10')
    """

    def __init__(self, view: LSGView, *, robot: Sequence[float] | None = None) -> None:
        self._view = view
        self._robot = None if robot is None else [float(x) for x in robot]
        if self._robot is not None and len(self._robot) != 3:
            raise ValidationError(f"the robot's position is (x, y, z), got {robot!r}")

    @property
    def view(self) -> LSGView:
        return self._view

    # --- views and indexes
    def view_at(self, as_of: float | None, span: Span | None = None) -> LSGView:
        """The view a statement with ``as of <as_of>`` reads (this resolver's view if None)."""
        if as_of is None or as_of == self._view.t:
            return self._view
        at = getattr(self._view, "at", None)
        if at is None:
            raise InvalidQueryError(
                "'as of' needs the mission store; this resolver holds a view of one time "
                f"(t={self._view.t})", span=span)
        view: LSGView = at(as_of)
        return view

    def index(self, view: LSGView | None = None) -> LabelIndex:
        """The label index of ``view``, owned by the view's graph
        (:meth:`lsg_db.LSGView.derived`): rebuilt after a commit, gone with the store."""
        index: LabelIndex = (view or self._view).derived(LABEL_INDEX, LabelIndex)
        return index

    def robot_position(self, view: LSGView | None = None) -> list[float]:
        if self._robot is not None:
            return list(self._robot)
        return self.index(view).position(Terminal.base())

    def position(self, terminal: Terminal, view: LSGView | None = None) -> list[float]:
        """World position of a terminal's most specific node (the agent's for the base),
        metres."""
        return self.index(view).position(terminal)

    def node_id(self, terminal: Terminal, view: LSGView | None = None) -> str:
        """Id of a terminal's most specific node (the agent's for the base)."""
        return self.index(view).node_id(terminal)

    # --- statements
    def resolve(self, statement: Navigation, view: LSGView | None = None) -> Terminal:
        """The terminal nodes of a navigation statement."""
        view = view or self.view_at(statement.as_of, statement.span)
        if isinstance(statement, ReturnToBase):
            return Terminal.base()
        terminal = self.ref(statement.ref, view)
        if isinstance(statement, Inspect) and (terminal.level is not None or terminal.is_base):
            what = "the agent" if terminal.level is None else (
                f"a {terminal.layer.name.lower()} ({terminal.node})")
            raise InvalidQueryError(f"inspect takes a target; {_name_of(statement.ref)!r} is "
                                    f"{what}", span=statement.ref.span)
        assert isinstance(statement, (Visit, GoTo, Inspect))
        return terminal

    # --- references
    def ref(self, ref: Ref, view: LSGView | None = None) -> Terminal:
        """Resolve a reference to its terminal nodes."""
        view = view or self._view
        idx = self.index(view)
        subject = ref.subject
        if isinstance(subject, Base):
            if ref.level is not None or ref.target is not None:
                raise InvalidQueryError("'base' stands alone; it takes no 'in' or 'of'",
                                        span=ref.span)
            return Terminal.base()
        if isinstance(subject, Path):
            if ref.level is not None or ref.target is not None:
                raise InvalidQueryError(
                    "a path names its target and level itself; drop the 'in'/'of'",
                    span=ref.span)
            return self._path(subject, idx)
        target = self._target(ref.target, idx) if ref.target is not None else None
        levels = self._levels(ref.level, target, idx) if ref.level is not None else None
        return self._subject(subject, target, levels, idx, ref)

    def _target(self, node: Node, idx: LabelIndex) -> str:
        if isinstance(node, Base):
            raise InvalidQueryError("'of' takes a target; 'base' is the agent", span=node.span)
        if isinstance(node, Path):
            if len(node.parts) != 1:
                raise InvalidQueryError(f"'of' takes a target; {node.text!r} is a path",
                                        span=node.span)
            node = node.parts[0]
        found = self._target_name(node, idx)
        if found is None:
            raise self._unknown_target(node, idx)
        return found

    def _target_name(self, name: Name, idx: LabelIndex) -> str | None:
        """A target by label or display label (status letter checked); None if no target."""
        ids = idx.targets.get(name.text)
        if ids:
            return str(ids[0])
        m = _DISPLAY.match(name.text)
        if m is None:
            return None
        letter, label = m.group(1).upper(), m.group(2)
        ids = idx.targets.get(label)
        if not ids:
            if label in idx.pruned():
                raise UnknownNameError(f"target {label!r} was pruned; it cannot be visited",
                                       span=name.span)
            return None
        target = str(ids[0])
        status = idx.view.status(target)
        letters = {s.letter: s for s in Status}
        if letter not in letters:
            raise StatusMismatchError(
                f"{name.text!r}: {letter!r} is no status letter (D detected, I inspected)",
                span=name.span, suggestions=[f"Target-{status.letter}-{label}"])
        if letters[letter] is not status:
            when = "now" if idx.view.t is None else f"at t={idx.view.t:g}"
            raise StatusMismatchError(
                f"{name.text!r}: target {target!r} is {status.value} {when}, not "
                f"{letters[letter].value}", span=name.span,
                suggestions=[f"Target-{status.letter}-{label}"])
        return target

    def _unknown_target(self, name: Name, idx: LabelIndex) -> UnknownNameError:
        m = _DISPLAY.match(name.text)
        label = m.group(2) if m else name.text
        if label in idx.pruned():
            return UnknownNameError(f"target {label!r} was pruned; it cannot be visited",
                                    span=name.span)
        known = idx.targets.labels()
        displays = [f"Target-{idx.view.status(t).letter}-{t}" for t in idx.target_ids]
        pool = displays if m else known
        return UnknownNameError(f"no target {name.text!r} in this mission"
                                + ("" if idx.view.t is None else f" at t={idx.view.t:g}"),
                                span=name.span, suggestions=suggest(name.text, pool))

    def _levels(self, node: Node, target: str | None, idx: LabelIndex) -> list[Terminal]:
        if isinstance(node, Base):
            raise InvalidQueryError("'in' takes a level; 'base' is the agent", span=node.span)
        if isinstance(node, Path):
            if len(node.parts) != 2:
                raise InvalidQueryError(f"'in' takes a level; {node.text!r} is no level path",
                                        span=node.span)
            path_target = self._target(node.parts[0], idx)
            if target is not None and target != path_target:
                raise InvalidQueryError(f"{node.text!r} is not a level of {target!r}",
                                        span=node.span)
            target, node = path_target, node.parts[1]
        if target is not None:
            levels = idx.levels_of(target)
            found = [Terminal(target, lv) for lv in levels.get(node.text)]
            if not found:
                _refuse_twins(node, levels.twins(node.text), f"target {target!r}")
                raise UnknownNameError(
                    f"no level {node.text!r} in target {target!r}"
                    + ("" if len(levels) else f" ({target} has no levels: "
                       f"it is {idx.view.status(target).value})"),
                    span=node.span, suggestions=suggest(node.text, levels.labels()))
            return found
        every = idx.all_levels()
        found = list(every.get(node.text))
        if not found:
            _refuse_twins(node, every.twins(node.text), "this mission")
            raise UnknownNameError(f"no level {node.text!r} in this mission", span=node.span,
                                   suggestions=suggest(node.text, every.labels()))
        return found

    def _path(self, path: Path, idx: LabelIndex) -> Terminal:
        parts = path.parts
        if len(parts) > 4:
            raise InvalidQueryError(
                f"{path.text!r} is too deep: a path is target/level[/pose]/feature",
                span=path.span)
        first = parts[0]
        target = self._target_name(first, idx)
        if target is None:
            if first.text == idx.agent_label and len(parts) == 1:
                return Terminal.base()
            raise self._unknown_target(first, idx)
        if len(parts) == 1:
            return Terminal(target)
        levels = self._levels(parts[1], target, idx)
        level = levels[0]
        if len(parts) == 2:
            return level
        assert level.level is not None
        contents = idx.contents(level.level)
        third = parts[2]
        if len(parts) == 4:
            poses = contents.poses.get(third.text)
            if not poses:
                raise UnknownNameError(
                    f"no pose {third.text!r} in {level.level!r}", span=third.span,
                    suggestions=suggest(third.text, contents.poses.labels()))
            pose: Terminal = poses[0]
            fourth = parts[3]
            features = [f for f in contents.features.get(fourth.text) if f.pose == pose.pose]
            if not features:
                assert pose.pose is not None
                seen = idx.view.local_graph(Layer.FEATURE, pose.pose).labels[1:]
                raise UnknownNameError(
                    f"no feature {fourth.text!r} seen from {pose.pose!r}", span=fourth.span,
                    suggestions=suggest(fourth.text, seen))
            return self._one(features, fourth, f"{pose.pose!r}")
        return self._in_level(third, [level], idx, where=f"{level.level!r}")

    def _in_level(self, name: Name, levels: Sequence[Terminal], idx: LabelIndex, *,
                  where: str) -> Terminal:
        """A pose or feature label within some levels (poses first)."""
        pose_hits: list[Terminal] = []
        feature_hits: list[Terminal] = []
        pose_labels: list[str] = []
        feature_labels: list[str] = []
        for lv in levels:
            assert lv.level is not None
            contents = idx.contents(lv.level)
            pose_hits += contents.poses.get(name.text)
            feature_hits += contents.features.get(name.text)
            if not pose_hits and not feature_hits:
                pose_labels += contents.poses.labels()
                feature_labels += contents.features.labels()
        hits = pose_hits or feature_hits
        if not hits:
            twins: set[str] = set()
            for lv in levels:
                assert lv.level is not None
                contents = idx.contents(lv.level)
                twins.update(contents.poses.twins(name.text), contents.features.twins(name.text))
            _refuse_twins(name, sorted(twins), where)
            raise UnknownNameError(
                f"no feature or pose {name.text!r} in {where}", span=name.span,
                suggestions=suggest(name.text, feature_labels + pose_labels))
        return self._one(hits, name, where)

    def _one(self, hits: Sequence[Terminal], name: Name, where: str) -> Terminal:
        if len(hits) == 1:
            return hits[0]
        shown = [_describe(t) for t in hits[:_MAX_CANDIDATES]]
        more = f" and {len(hits) - len(shown)} more" if len(hits) > len(shown) else ""
        hint = _hint(hits)
        raise AmbiguousReferenceError(
            f"{name.text!r} is ambiguous in {where}: {len(hits)} nodes fit "
            f"({', '.join(shown)}{more}){hint}",
            candidates=[_describe(t) for t in hits], span=name.span)

    def _subject(self, name: Node, target: str | None, levels: list[Terminal] | None,
                 idx: LabelIndex, ref: Ref) -> Terminal:
        assert isinstance(name, Name)
        if levels is not None:
            where = (f"{name_level(ref)} of {target}" if target is not None
                     else f"the levels named {name_level(ref)!r}")
            return self._in_level(name, levels, idx, where=where)
        if target is not None:
            level_hits = [Terminal(target, lv) for lv in idx.levels_of(target).get(name.text)]
            if level_hits:
                return level_hits[0]
            all_levels = [Terminal(target, lv) for lv in idx.levels_of(target).every()]
            if not all_levels:
                raise UnknownNameError(
                    f"no node {name.text!r} in target {target!r}: it has no levels (it is "
                    f"{idx.view.status(target).value})", span=name.span)
            try:
                return self._in_level(name, all_levels, idx, where=f"target {target!r}")
            except UnknownNameError as exc:
                exc.suggestions = tuple(suggest(
                    name.text, [*idx.levels_of(target).labels(), *exc.suggestions]))
                raise
        # no scope: agent and targets, then levels, then poses and features
        if name.text == idx.agent_label:
            return Terminal.base()
        found = self._target_name(name, idx)
        if found is not None:
            return Terminal(found)
        if _DISPLAY.match(name.text):
            raise self._unknown_target(name, idx)
        if name.text in idx.pruned():
            raise UnknownNameError(f"target {name.text!r} was pruned; it cannot be visited",
                                   span=name.span)
        level_hits = list(idx.all_levels().get(name.text))
        if level_hits:
            return self._one(level_hits, name, "this mission")
        contents = idx.all_contents()
        hits = list(contents.poses.get(name.text)) or list(contents.features.get(name.text))
        if hits:
            return self._one(hits, name, "this mission")
        pool = [idx.agent_label, *idx.targets.labels(), *idx.all_levels().labels(),
                *contents.features.labels(), *contents.poses.labels()]
        raise UnknownNameError(
            f"no node labelled {name.text!r} in this mission"
            + ("" if idx.view.t is None else f" at t={idx.view.t:g}"),
            span=name.span, suggestions=suggest(name.text, pool))

    # --- for completion and the console
    def labels(self, kind: str, view: LSGView | None = None,
               scope: str | None = None) -> list[str]:
        """Labels for completion: ``kind`` is ``target``, ``level``, ``node`` (anything a
        bare reference may name) or ``child`` (the children of node id ``scope``)."""
        idx = self.index(view)
        if kind == "target":
            return [*idx.targets.labels(),
                    *(f"Target-{idx.view.status(t).letter}-{t}" for t in idx.target_ids)]
        if kind == "level":
            return idx.all_levels().labels()
        if kind == "child" and scope is not None:
            try:
                table = idx.view.table_of(scope)
            except UnknownNodeError:
                return []
            if table == "Target":
                return idx.levels_of(scope).labels()
            if table == "Level":
                c = idx.contents(scope)
                return [*c.poses.labels(), *c.features.labels()]
            if table == "Pose":
                graph = idx.view.local_graph(Layer.FEATURE, scope)
                return list(graph.labels[1:])
            return []
        contents = idx.all_contents()
        return [idx.agent_label, *idx.targets.labels(), *idx.all_levels().labels(),
                *contents.features.labels(), *contents.poses.labels()]

    def resolve_scope_path(self, parts: Sequence[str], view: LSGView | None = None) -> str | None:
        """The node id a (partial) path of labels names, or None (for completion)."""
        try:
            idx = self.index(view)
            return idx.node_id(self._path(Path(tuple(Name(p) for p in parts)), idx))
        except (UnknownNameError, InvalidQueryError, AmbiguousReferenceError,
                StatusMismatchError):
            return None


def name_level(ref: Ref) -> str:
    level = ref.level
    if isinstance(level, Name):
        return level.text
    if isinstance(level, Path):
        return level.text
    return "base"


def _name_of(ref: Ref) -> str:
    subject = ref.subject
    if isinstance(subject, Name):
        return subject.text
    if isinstance(subject, Path):
        return subject.text
    return "base"


def _hint(hits: Sequence[Terminal]) -> str:
    """How to narrow an ambiguous reference down."""
    targets = list(dict.fromkeys(t.target for t in hits))
    levels = list(dict.fromkeys(t.level for t in hits if t.level))
    if len(targets) > 1:
        return "; name the target with 'of <target>'"
    if len(levels) > 1:
        return "; name the level with 'in <level>'"
    return "; use the node's path"


def _refuse_twins(name: Name | Path, twins: Sequence[str], where: str) -> None:
    """A spelling that fits several labels only ignoring case names them all."""
    if len(twins) > 1:
        raise AmbiguousReferenceError(
            f"{name.text!r} fits {', '.join(map(repr, twins))} in {where} only ignoring case; "
            "spell it exactly", candidates=list(twins), span=name.span)
