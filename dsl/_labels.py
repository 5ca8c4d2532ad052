"""Label indexes of a mission's LSG: which nodes carry a label, per scope.

The resolver (:class:`~dsl.Resolver`) looks names up here; nothing here decides what a
reference means. Indexes read the store's in-memory local graphs
(:meth:`lsg_db.LSGView.local_graph`) and bulk node lists (:meth:`lsg_db.LSGView.nodes`),
never Cypher, and are built lazily: per scope (a target's levels, a level's poses and features)
or mission-wide on the first unscoped name. A label is found as spelt, or as the one label
equal to it ignoring case.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

from lsg_db import LabelsUnder, Layer, LSGView, Status, Terminal

__all__ = ["LABEL_INDEX", "LabelIndex", "Labels", "LevelIndex", "RowLabels", "ScopedLabels"]

#: The label index's name among a view's derived values (:meth:`lsg_db.LSGView.derived`).
LABEL_INDEX = "dsl/label-index"


class Labels:
    """label -> values, with a lazily built case-folded twin for the forgiving lookup."""

    __slots__ = ("_folded", "by_label")

    def __init__(self) -> None:
        self.by_label: dict[str, list[Any]] = {}
        self._folded: dict[str, list[str]] | None = None

    def add(self, label: str, value: Any) -> None:
        self.by_label.setdefault(label, []).append(value)

    def get(self, label: str) -> list[Any]:
        key = self.key(label)
        return self.by_label[key] if key is not None else []

    def key(self, label: str) -> str | None:
        """The label as indexed: itself, or the one label equal to it ignoring case."""
        if label in self.by_label:
            return label
        if self._folded is None:
            folded: dict[str, list[str]] = {}
            for key in self.by_label:
                folded.setdefault(key.casefold(), []).append(key)
            self._folded = folded
        keys = self._folded.get(label.casefold(), [])
        return keys[0] if len(keys) == 1 else None

    def twins(self, label: str) -> list[str]:
        """The labels equal to ``label`` only ignoring case, when there are several (else [])."""
        if label in self.by_label or self.key(label) is not None:
            return []
        assert self._folded is not None  # built by key()
        return sorted(self._folded.get(label.casefold(), []))

    def labels(self) -> list[str]:
        return list(self.by_label)

    def every(self) -> list[Any]:
        """Every value, grouped by label (labels in order of first appearance)."""
        return [value for values in self.by_label.values() for value in values]


class ScopedLabels:
    """The labels of the nodes under one node (a target's levels, a level's poses or
    features), looked up in the store's dictionary-coded label column
    (:meth:`lsg_db.LSGView.labels_under`) one label at a time: the exact spelling by its code,
    then the one label of the scope equal to it ignoring case. Values (Terminals) are made by
    ``make(i)`` from the position of each node found, only for the labels looked up."""

    __slots__ = ("_made", "_make", "_scope")

    def __init__(self, scope: LabelsUnder, make: Callable[[int], Any]) -> None:
        self._scope = scope
        self._make = make
        self._made: dict[str, list[Any]] = {}

    def __len__(self) -> int:
        return len(self._scope)

    def get(self, label: str) -> list[Any]:
        made = self._made.get(label)
        if made is None:
            found = self._scope.find(label)
            if not len(found):
                twins = self._scope.case_twins(label)
                if len(twins) == 1:
                    found = self._scope.find(twins[0])
            made = self._made[label] = [self._make(i) for i in found.tolist()]
        return made

    def key(self, label: str) -> str | None:
        """The label as the scope spells it: itself, or the one label equal to it ignoring
        case."""
        if len(self._scope.find(label)):
            return label
        keys = self._scope.case_twins(label)
        return keys[0] if len(keys) == 1 else None

    def twins(self, label: str) -> list[str]:
        """The labels equal to ``label`` only ignoring case, when there are several (else [])."""
        if self.key(label) is not None:
            return []
        return sorted(self._scope.case_twins(label))

    def labels(self) -> list[str]:
        return list(self._scope.labels)

    def every(self) -> list[Any]:
        """Every value, grouped by label (labels in order of first appearance)."""
        return [value for label in self._scope.labels for value in self.get(label)]


class RowLabels(Labels):
    """label -> row numbers, turned into values (Terminals) only for the labels looked up: the
    mission-wide feature index would otherwise build one Terminal per feature up front."""

    __slots__ = ("_made", "_make")

    def __init__(self, make: Any) -> None:
        super().__init__()
        self._make = make
        self._made: dict[str, list[Any]] = {}

    def get(self, label: str) -> list[Any]:
        key = self.key(label)
        if key is None:
            return []
        made = self._made.get(key)
        if made is None:
            rows = self.by_label[key]
            made = self._made[key] = [self._make(i) for i in (
                rows.tolist() if isinstance(rows, np.ndarray) else rows)]
        return made


@dataclass(slots=True)
class LevelIndex:
    """Poses and features of one level (or of the whole mission)."""

    poses: Labels | ScopedLabels = field(default_factory=Labels)
    features: Labels | ScopedLabels = field(default_factory=Labels)


class LabelIndex:
    """The label indexes of one view of a mission, each built on first use.

    ``targets`` (label -> target ids) is built at once; a target's levels, a level's poses and
    features, and the mission-wide level, pose and feature indexes are built the first time a
    reference needs them. An index reads one view: it is valid as long as that view shows the
    same graph.
    """

    def __init__(self, view: LSGView) -> None:
        self.view = view
        graph = view.local_graph(Layer.TARGET)
        self.agent = graph.parent
        self.agent_label = graph.labels[0]
        self.targets = Labels()
        for node_id, label in zip(graph.ids[1:], graph.labels[1:], strict=True):
            self.targets.add(label, node_id)
        self.target_ids: tuple[str, ...] = graph.ids[1:]
        self.positions: dict[str, np.ndarray[Any, Any]] = {}
        self._levels: dict[str, ScopedLabels] = {}
        self._level_parent: dict[str, str] = {}
        self._level_at: dict[str, tuple[LabelsUnder, int]] = {}  # level -> (its target's, i)
        self._targets_under: LabelsUnder | None = None
        self._contents: dict[str, LevelIndex] = {}
        self._all_levels: Labels | None = None
        self._all_contents: LevelIndex | None = None
        self._pruned: set[str] | None = None

    # --- per scope
    def _target_nodes(self) -> LabelsUnder:
        """The view's targets as nodes under the agent: a target's levels are read from its
        position there (no id lookup per question)."""
        if self._targets_under is None:
            self._targets_under = self.view.labels_under(Layer.TARGET, self.agent)
        return self._targets_under

    def levels_of(self, target: str) -> ScopedLabels:
        found = self._levels.get(target)
        if found is None:
            targets = self._target_nodes()
            at = targets.index.get(target)
            levels = (self.view.labels_under(Layer.LEVEL, target) if at is None
                      else targets.under(at))

            def level(i: int) -> str:
                node = levels.id_of(i)
                self._level_parent[node] = target
                self._level_at[node] = (levels, i)
                return node

            found = self._levels[target] = ScopedLabels(levels, level)
        return found

    def target_of_level(self, level: str) -> str:
        target = self._level_parent.get(level)
        if target is None:
            parent = self.view.parent_of(level)
            assert parent is not None
            target = parent
        return target

    def contents(self, level: str) -> LevelIndex:
        """(pose, feature) labels of a level: each label is looked up on its own, by its code
        in the store's label column, and Terminals are made only for the nodes found (a level
        holds hundreds of features; a question names one)."""
        found = self._contents.get(level)
        if found is None:
            target = self.target_of_level(level)
            at = self._level_at.get(level)
            poses = (self.view.labels_under(Layer.POSE, level) if at is None
                     else at[0].under(at[1]))
            features = poses.below()

            def pose_terminal(i: int) -> Terminal:
                return Terminal(target, level, poses.id_of(i))

            def feature_terminal(i: int) -> Terminal:
                return Terminal(target, level, features.parent_of(i), features.id_of(i))

            found = self._contents[level] = LevelIndex(ScopedLabels(poses, pose_terminal),
                                                       ScopedLabels(features, feature_terminal))
        return found

    # --- mission-wide (built once, on the first reference that needs them)
    def all_levels(self) -> Labels:
        if self._all_levels is None:
            merged = Labels()
            targets = set(self.target_ids)
            for level, label, target in zip(*self.view.nodes(Layer.LEVEL), strict=True):
                if target in targets:
                    merged.add(label, Terminal(target, level))
                    self._level_parent[level] = target
            self._all_levels = merged
        return self._all_levels

    def all_contents(self) -> LevelIndex:
        # one bulk read per layer (walking every local graph would build 100k+ of them), its
        # filtering and grouping by label done in Arrow and numpy; Terminals are made only
        # for the labels looked up
        if self._all_contents is None:
            levels: dict[str | None, str] = {
                t.level: t.target for ts in self.all_levels().by_label.values() for t in ts}
            pose_ids, pose_labels, pose_parents = self.view.nodes(Layer.POSE)
            pose_rows = _rows_under(pose_parents, levels)
            pose_level = {pose_ids[i]: pose_parents[i] for i in pose_rows.tolist()}

            def make_pose(i: int) -> Terminal:
                level = pose_parents[i]
                return Terminal(levels[level], level, pose_ids[i])

            ids, labels, parents = self.view.nodes(Layer.FEATURE)

            def make_feature(i: int) -> Terminal:
                level = pose_level[parents[i]]
                return Terminal(levels[level], level, parents[i], ids[i])

            poses = RowLabels(make_pose)
            poses.by_label = _by_label(pose_labels, pose_rows)
            features = RowLabels(make_feature)
            features.by_label = _by_label(labels, _rows_under(parents, pose_level))
            self._all_contents = LevelIndex(poses, features)
        return self._all_contents

    def pruned(self) -> set[str]:
        if self._pruned is None:
            self._pruned = set(self.view.targets(Status.PRUNED))
        return self._pruned

    # --- nodes and positions
    def node_id(self, terminal: Terminal) -> str:
        """Id of the terminal's most specific node (the agent's for the base)."""
        return terminal.node or self.agent

    def position(self, terminal: Terminal) -> list[float]:
        node = self.node_id(terminal)
        cached = self.positions.get(node)
        if cached is None:
            if terminal.feature:
                assert terminal.pose is not None  # a Terminal's feature comes with its pose
                graph = self.view.local_graph(Layer.FEATURE, terminal.pose)
            elif terminal.pose:
                level = terminal.level or self.view.parent_of(terminal.pose)
                assert level is not None
                graph = self.view.local_graph(Layer.POSE, level)
            elif terminal.level:
                assert terminal.target is not None  # a Terminal's level comes with its target
                graph = self.view.local_graph(Layer.LEVEL, terminal.target)
            else:
                graph = self.view.local_graph(Layer.TARGET)
            cached = graph.position_of(node)
            self.positions[node] = cached
        return [float(x) for x in cached]


def _rows_under(parents: list[str | None], keep: Any) -> npt.NDArray[np.int64]:
    """Row numbers whose parent is a key of ``keep``, ascending."""
    if not parents or not keep:
        return np.empty(0, dtype=np.int64)
    inside = pc.fill_null(pc.is_in(pa.array(parents, pa.string()),
                                   value_set=pa.array(list(keep), pa.string())), False)
    return np.flatnonzero(inside.to_numpy(zero_copy_only=False)).astype(np.int64)


def _by_label(labels: list[str], rows: npt.NDArray[np.int64]) -> dict[str, Any]:
    """label -> the ``rows`` carrying it (ascending), labels in order of first appearance."""
    if not len(rows):
        return {}
    encoded = pa.array(labels, pa.string()).take(pa.array(rows)).dictionary_encode()
    codes = encoded.indices.to_numpy(zero_copy_only=False)
    order = np.argsort(codes, kind="stable")
    ends = np.cumsum(np.bincount(codes, minlength=len(encoded.dictionary)))
    grouped = rows[order]
    names = encoded.dictionary.to_pylist()
    return {name: grouped[end - count : end] for name, end, count in
            zip(names, ends.tolist(), np.diff(ends, prepend=0).tolist(), strict=True)}
