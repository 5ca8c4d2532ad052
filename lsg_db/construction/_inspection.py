"""Inspection: the Level, Pose and Feature layers of one target, as a small state machine.

:class:`Inspector` walks one target at a time through ``start`` → (``open_level`` →
``add_view_pose``… → ``close_level``)… → ``finish``:

- a level node (index ``0, 1, …``, at the target's x, y and the level's height) with a symbolic
  edge from the target and a weighted edge from the previous level;
- view poses chained by weighted edges (the level's first from the level node), each with the
  features seen from it (``<part>-<k>``, ``k`` counting within (target, level));
- closing a level links its last pose back to the level node;
- finishing stores the level-0 view-pose polygon and marks the target inspected; it becomes
  :attr:`Inspector.current_inspected`, the target local exploration runs around.

Each call is one store transaction. The state it keeps (:class:`~._recovery.InspectionProgress`)
is rebuilt from the store by :mod:`._recovery` when a mission is reopened.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy.typing as npt

from .._errors import StatusTransitionError, UnknownNodeError, ValidationError
from .._model import (
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    Level,
    LevelEdge,
    Pose,
    PoseEdge,
    Status,
)
from .._store import MissionStore
from .._validate import ImageInput, as_number
from ._geometry import view_pose_polygon
from ._records import (
    EventSource,
    Inspection,
    PartObservation,
    ViewPose,
    add_events,
    as_records,
    event_records,
)
from ._recovery import InspectionProgress, LevelState, feature_counter, load_inspection
from ._targets import TargetCache, require_target

__all__ = ["Inspector"]


class Inspector:
    """The inspection under way (if any) and the target inspected last.

    Parameters
    ----------
    store
        The mission.
    targets
        The constructor's target cache (positions for the levels; polygons on finishing).
    progress
        The inspection under way, as recovered; None when there is none.
    current_inspected
        The target inspected last, as recovered.
    """

    __slots__ = ("_current_inspected", "_feature_next", "_progress", "_store", "_targets")

    def __init__(self, store: MissionStore, targets: TargetCache, *,
                 progress: InspectionProgress | None, current_inspected: str | None) -> None:
        self._store = store
        self._targets = targets
        self._progress = progress
        self._current_inspected = current_inspected
        self._feature_next: dict[str, dict[str, int]] = {}

    # ------------------------------------------------------------------ state
    @property
    def inspecting(self) -> str | None:
        """The target under inspection, if any."""
        return self._progress.target if self._progress is not None else None

    @property
    def level(self) -> LevelState | None:
        """The latest level of the target under inspection (open or closed), if any."""
        return self._progress.level if self._progress is not None else None

    @property
    def level_open(self) -> bool:
        level = self.level
        return level is not None and level.open

    @property
    def current_inspected(self) -> str | None:
        """The target inspected last."""
        return self._current_inspected

    def next_feature_label(self, level: str, part: str) -> str:
        return f"{part}-{self._feature_counter(level).get(part, 0)}"

    # ------------------------------------------------------------------ transitions
    def start(self, t: float, target: str, *, events: EventSource[None] = ()) -> None:
        """Start (or, for the target already under inspection, continue) an inspection."""
        if self._progress is not None:
            if target == self._progress.target:
                extra = event_records(events, None)
                if extra:  # the caller's events still go in
                    with self._store.transaction(t=t) as tx:
                        add_events(tx, extra, None)
                return
            raise ValidationError(f"target {self._progress.target!r} is being inspected; "
                                  f"finish it before starting {target!r}")
        require_target(self._store, target)
        status = self._store.status(target)
        if status is Status.PRUNED:
            reason = self._store.node(target).properties.get("removed_reason")
            raise StatusTransitionError(
                f"target {target!r} is pruned ({reason}); only a detected target can be "
                f"inspected", record="Target", field="status")
        if status is not Status.DETECTED:
            raise StatusTransitionError(
                f"target {target!r} is {status.value}; only a detected target can be inspected",
                record="Target", field="status")
        # checks t (time never goes backwards) and that the store is writable
        with self._store.transaction(t=t) as tx:
            add_events(tx, events, None)
        self._progress = load_inspection(self._store, target)

    def open_level(self, t: float, height: float, *, events: EventSource[str] = ()) -> str:
        progress = self._require()
        z = as_number(height, field="height", record="Level")
        close = self._closing_edge() if self.level_open else None
        x, y, _ = self._targets.infos([progress.target])[0].position.tolist()
        level = Level(progress.target, progress.next_level_index, (x, y, z))
        level_id = level.node_id()
        previous = progress.level.id if progress.level is not None else None
        with self._store.transaction(t=t) as tx:
            if close is not None:
                tx.add(close)
            tx.add(level)
            tx.add(LevelEdge(progress.target, level_id, EdgeKind.SYMBOLIC))
            if previous is not None and self._store.alive(previous):
                tx.add(LevelEdge(previous, level_id))
            add_events(tx, events, level_id)
        progress.levels[level.index] = level_id
        progress.next_level_index = level.index + 1
        progress.level = LevelState(level_id, level.index, open_=True)
        return level_id

    def add_view_pose(self, t: float, pose: npt.ArrayLike, *, image: ImageInput,
                      observations: Iterable[PartObservation],
                      events: EventSource[ViewPose] = ()) -> ViewPose:
        self._require()
        level = self.level
        if level is None or not level.open:
            raise ValidationError("no level is open: call open_level first", record="Pose",
                                  field="parent")
        record = Pose(level.id, level.next_pose_index, pose, image=image)  # type: ignore[arg-type]
        pose_id = record.node_id()
        features, counter = self._features(level.id, pose_id, observations)
        result = ViewPose(pose_id, record.index, tuple(f.node_id() for f in features))
        with self._store.transaction(t=t) as tx:
            tx.add(record)
            tx.add(PoseEdge(level.last_pose or level.id, pose_id))
            for feature in features:
                fid = tx.add(feature)
                tx.add(FeatureEdge(pose_id, fid, EdgeKind.SYMBOLIC))
            add_events(tx, events, result)
        self._feature_next[level.id] = counter
        level.poses += 1
        level.first_pose = level.first_pose or pose_id
        level.last_pose = pose_id
        level.next_pose_index = record.index + 1
        return result

    def add_observations(self, t: float, pose: str, observations: Iterable[PartObservation], *,
                         events: EventSource[tuple[str, ...]] = ()) -> tuple[str, ...]:
        store = self._store
        try:
            table = store.table_of(pose)
        except UnknownNodeError:
            raise UnknownNodeError(
                f"cannot add features to pose {pose!r}: the mission has no such node") from None
        if table != "Pose":
            raise ValidationError(f"{pose!r} is a {table}, not a view pose", record="Feature",
                                  field="parent")
        if not store.alive(pose):
            raise ValidationError(f"pose {pose!r} has been pruned", record="Feature",
                                  field="parent")
        level = store.parent_of(pose)
        assert level is not None
        features, counter = self._features(level, pose, observations)
        result = tuple(f.node_id() for f in features)
        with store.transaction(t=t) as tx:
            for feature in features:
                fid = tx.add(feature)
                tx.add(FeatureEdge(pose, fid, EdgeKind.SYMBOLIC))
            add_events(tx, events, result)
        self._feature_next[level] = counter
        return result

    def close_level(self, t: float, *, events: EventSource[str] = ()) -> None:
        self._require()
        if not self.level_open:
            raise ValidationError("no level is open")
        edge = self._closing_edge()
        assert self.level is not None
        with self._store.transaction(t=t) as tx:
            if edge is not None:
                tx.add(edge)
            add_events(tx, events, self.level.id)
        self.level.open = False

    def finish(self, t: float, *, events: EventSource[Inspection] = ()) -> Inspection:
        progress = self._require()
        target = progress.target
        close = self._closing_edge() if self.level_open else None
        level0 = progress.levels.get(0)
        if level0 is None or not self._store.alive(level0):
            raise ValidationError(f"target {target!r} has no Level-0 (open a level first)",
                                  record="Target", field="polygon")
        poses = self._store.local_graph(Layer.POSE, level0).positions[1:]
        ring = view_pose_polygon(poses, where=level0)
        levels = sum(1 for lv in progress.levels.values() if self._store.alive(lv))
        result = Inspection(target, ring, levels, len(poses))
        with self._store.transaction(t=t) as tx:
            if close is not None:
                tx.add(close)
            tx.set_status(target, Status.INSPECTED, polygon=ring)
            add_events(tx, events, result)
        self._targets.set_polygon(target, ring)
        self._current_inspected = target
        self._progress = None
        return result

    def abandon(self, t: float, *, reason: str, events: EventSource[str] = ()) -> str:
        progress = self._require()
        target = progress.target
        with self._store.transaction(t=t) as tx:
            tx.prune(target, reason=reason)  # its levels, poses and features with it
            add_events(tx, events, target)
        self._progress = None
        return target

    # ------------------------------------------------------------------ helpers
    def _require(self) -> InspectionProgress:
        if self._progress is None:
            raise ValidationError("no target is being inspected: call start_inspection first")
        return self._progress

    def _closing_edge(self) -> PoseEdge | None:
        level = self.level
        assert level is not None
        if level.poses == 0 or level.last_pose is None:
            raise ValidationError(f"level {level.id!r} has no view pose; add one before closing "
                                  f"it", record="Level")
        if level.last_pose == level.first_pose:
            return None  # one pose: first = last, its edge to the level exists already
        return PoseEdge(level.id, level.last_pose)

    def _features(self, level: str, pose_id: str, observations: Iterable[PartObservation]
                  ) -> tuple[list[Feature], dict[str, int]]:
        obs = as_records(observations, PartObservation, "observations")
        counter = dict(self._feature_counter(level))
        features = []
        for ob in obs:
            k = counter.get(ob.cls, 0)
            counter[ob.cls] = k + 1
            features.append(Feature(pose_id, f"{ob.cls}-{k}", ob.cls, ob.position,
                                    ob.confidence, ob.mask_area))
        return features, counter

    def _feature_counter(self, level: str) -> dict[str, int]:
        counter = self._feature_next.get(level)
        if counter is None:
            counter = self._feature_next[level] = feature_counter(self._store, level)
        return counter
