"""Exploration: the paper's Target-layer rules.

:class:`Exploration` turns what the robot sees while exploring into the Target graph:

- *registration*: a detection becomes a detected target ``<class>-<k>`` (indices never reused)
  with a symbolic edge from the agent, unless it lies in an inspected target's view-pose polygon
  (a re-observation of that target);
- *traversal edges*: a target seen while exploring around the inspected target ``c`` that lies
  in the polygon of another inspected target ``k`` links ``c`` and ``k``;
- *prune*: duplicates of inspected targets, then the ``d_valid`` neighbourhood rule, best first;
- *rank*: the utility ``U = S_p·P + S_a·A + S_n·N`` of every live detected target.

The geometry is in :mod:`._geometry`; the rules' choices are listed on
:class:`~lsg_db.LSGConstructor`. Each writing call is one store transaction.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from .._errors import ValidationError
from .._model import EdgeKind, Layer, Status, Target, TargetEdge
from .._store import MissionStore
from .._validate import as_vector
from ._geometry import suppress_neighbours, utility_terms
from ._inspection import Inspector
from ._records import (
    Candidate,
    Detection,
    EventSource,
    PruneDecision,
    PruneRule,
    Registration,
    TraversalEdge,
    UtilityWeights,
    add_events,
    as_records,
    event_records,
)
from ._recovery import TargetInfo
from ._targets import TargetCache, node_exists, require_target

__all__ = ["Exploration", "quality_key", "why_better"]


class Exploration:
    """The Target-layer rules of one mission.

    Parameters
    ----------
    store
        The mission.
    targets
        The constructor's target cache.
    inspector
        The inspection state: whether an inspection is under way, and the target explored
        around by default (the one inspected last).
    next_index
        The next label index per class, as recovered.
    d_valid, weights, min_distance
        The prune's neighbourhood radius and the utility's weights and distance floor.
    """

    __slots__ = ("_inspector", "_next_index", "_store", "_targets", "d_valid", "min_distance",
                 "weights")

    def __init__(self, store: MissionStore, targets: TargetCache, inspector: Inspector, *,
                 next_index: Mapping[str, int], d_valid: float, weights: UtilityWeights,
                 min_distance: float) -> None:
        self._store = store
        self._targets = targets
        self._inspector = inspector
        self._next_index = dict(next_index)
        self.d_valid = d_valid
        self.weights = weights
        self.min_distance = min_distance

    @property
    def next_index(self) -> tuple[tuple[str, int], ...]:
        """The next label index per class, sorted by class."""
        return tuple(sorted(self._next_index.items()))

    def next_label(self, cls: str) -> str:
        return self._allocate(cls)[0]

    # ------------------------------------------------------------------ rules
    def register_detections(self, t: float, detections: Sequence[Detection], *,
                            around: str | None, events: EventSource[Registration] = ()
                            ) -> Registration:
        dets = as_records(detections, Detection, "detections")
        centre = self._around(around, required=False)
        points = np.array([d.position for d in dets], dtype=np.float64).reshape(-1, 3)
        holder, edges = self._sightings(points, centre)
        labels: list[str | None] = []
        counters: dict[str, int] = {}
        for det, inside in zip(dets, holder, strict=True):
            if inside is not None:
                labels.append(None)
                continue
            new, counters[det.cls] = self._allocate(det.cls, counters.get(det.cls))
            labels.append(new)
        result = Registration(tuple(labels), tuple(holder), tuple(edges))
        store = self._store
        with store.transaction(t=t) as tx:
            for det, label in zip(dets, labels, strict=True):
                if label is None:
                    continue
                tx.add(Target(label, det.cls, det.position, det.confidence, det.mask_area,
                              det.image_size, image=det.image))
                tx.add(TargetEdge(store.agent, label, EdgeKind.SYMBOLIC))
            for edge in edges:
                tx.add(TargetEdge(edge.u, edge.v, EdgeKind.TRAVERSAL))
            add_events(tx, events, result)
        self._next_index.update(counters)
        for det, label in zip(dets, labels, strict=True):
            if label is not None:
                self._targets.remember(TargetInfo({
                    "id": label, "class": det.cls, "position": det.position,
                    "confidence": det.confidence, "mask_area": det.mask_area,
                    "image_width": det.image_size[0], "image_height": det.image_size[1],
                    "t_created": tx.t,
                }))
        return result

    def observe_targets(self, t: float, positions: npt.ArrayLike, *, around: str | None,
                        events: EventSource[tuple[TraversalEdge, ...]] = ()
                        ) -> tuple[TraversalEdge, ...]:
        centre = self._around(around, required=True)
        pts = np.asarray(positions, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or not np.all(np.isfinite(pts)):
            raise ValidationError(f"positions must be finite (n, 2) or (n, 3) metres, got "
                                  f"{np.asarray(positions).tolist()!r}", field="positions")
        _, edges = self._sightings(pts, centre)
        result = tuple(edges)
        with self._store.transaction(t=t) as tx:
            for edge in result:
                tx.add(TargetEdge(edge.u, edge.v, EdgeKind.TRAVERSAL))
            add_events(tx, events, result)
        return result

    def prune(self, t: float, *, events: EventSource[tuple[PruneDecision, ...]] = ()
              ) -> tuple[PruneDecision, ...]:
        inspecting = self._inspector.inspecting
        if inspecting is not None:
            raise ValidationError(f"target {inspecting!r} is being inspected; finish the "
                                  f"inspection before pruning")
        store = self._store
        infos = self._targets.infos(store.targets(Status.DETECTED))
        pts = np.array([i.position for i in infos], dtype=np.float64).reshape(-1, 3)
        decisions: list[PruneDecision] = []
        rest: list[int] = []
        for k, (info, holder) in enumerate(zip(infos, self._targets.holders(pts), strict=True)):
            if holder is None:
                rest.append(k)
                continue
            d = math.dist(info.position.tolist(), self._targets[holder].position.tolist())
            decisions.append(PruneDecision(
                info.id, PruneRule.POLYGON, holder, d,
                f"inside the view-pose polygon of inspected target {holder!r} (a duplicate "
                f"registration of it)"))
        cand = [infos[k] for k in rest]
        order = sorted(range(len(cand)), key=lambda k: quality_key(cand[k]))
        by, dist = suppress_neighbours(pts[rest], order, self.d_valid)
        for k in order:
            if by[k] < 0:
                continue
            loser, winner = cand[k], cand[int(by[k])]
            decisions.append(PruneDecision(
                loser.id, PruneRule.NEIGHBOURHOOD, winner.id, float(dist[k]),
                f"within d_valid={self.d_valid:g} m of {winner.id!r} (d={dist[k]:.3f} m), which "
                f"has {why_better(winner, loser)}"))
        result = tuple(decisions)
        with store.transaction(t=t) as tx:
            for decision in result:
                tx.prune(decision.target, reason=decision.reason)
            add_events(tx, events, result)
        return result

    def rank(self, robot_position: npt.ArrayLike, *, t: float | None,
             events: EventSource[tuple[Candidate, ...]] = ()) -> tuple[Candidate, ...]:
        robot = np.asarray(as_vector(robot_position, 3, field="robot_position", record="rank"))
        infos = self._targets.infos(self._store.targets(Status.DETECTED))
        w = self.weights
        terms = utility_terms(
            np.array([i.position for i in infos], dtype=np.float64).reshape(-1, 3),
            np.array([i.area for i in infos], dtype=np.float64), robot,
            s_p=w.proximity, s_a=w.area, s_n=w.centrality, min_distance=self.min_distance,
        )
        order = sorted(range(len(infos)), key=lambda k: (-terms.utility[k], infos[k].t_created,
                                                         infos[k].id))
        ranked = tuple(
            Candidate(
                target=infos[k].id, utility=float(terms.utility[k]),
                proximity=float(terms.proximity[k]), area=float(terms.area[k]),
                centrality=float(terms.centrality[k]), distance=float(terms.distance[k]),
                mean_distance=None if math.isnan(terms.mean_distance[k])
                else float(terms.mean_distance[k]),
                weights=w,
            )
            for k in order
        )
        if t is None:
            if callable(events) or event_records(events, ranked):
                raise ValidationError("events are written with the utilities: pass t",
                                      field="events")
            return ranked
        with self._store.transaction(t=t) as tx:
            for c in ranked:
                tx.set_utility(c.target, c.utility)
            add_events(tx, events, ranked)
        return ranked

    # ------------------------------------------------------------------ helpers
    def _around(self, around: str | None, *, required: bool) -> str | None:
        """The inspected target explored around: ``around``, or by default the one inspected
        last (none while an inspection is under way)."""
        inspecting = self._inspector.inspecting
        if around is None:
            if inspecting is not None:
                if required:
                    raise ValidationError(
                        f"target {inspecting!r} is being inspected: name the inspected target "
                        f"explored around", field="around")
                return None
            current = self._inspector.current_inspected
            if required and current is None:
                raise ValidationError("no target has been inspected yet: nothing to explore "
                                      "around", field="around")
            return current
        require_target(self._store, around)
        status = self._store.status(around)
        if status is not Status.INSPECTED:
            raise ValidationError(f"target {around!r} is {status.value}; local exploration runs "
                                  f"around an inspected target", field="around")
        return around

    def _sightings(self, points: npt.NDArray[np.float64], around: str | None
                   ) -> tuple[list[str | None], list[TraversalEdge]]:
        """Per point the inspected target whose polygon holds it, and the traversal edges from
        ``around`` to those targets that are new."""
        holders = self._targets.holders(points)
        if around is None:
            return holders, []
        existing = {frozenset((u, v)) for u, v, kind, _ in
                    self._store.local_graph(Layer.TARGET).edges() if kind is EdgeKind.TRAVERSAL}
        edges: list[TraversalEdge] = []
        centre = self._targets.infos([around])[0].position
        for holder in holders:
            if holder is None or holder == around or frozenset((around, holder)) in existing:
                continue
            existing.add(frozenset((around, holder)))
            other = self._targets[holder].position
            edges.append(TraversalEdge(around, holder, math.dist(centre.tolist(),
                                                                 other.tolist())))
        return holders, edges

    def _allocate(self, cls: str, start: int | None = None) -> tuple[str, int]:
        """The next free label ``<cls>-<k>`` from ``start`` (default: the class's counter),
        skipping labels another writer took; returns it and the next index."""
        k = self._next_index.get(cls, 0) if start is None else start
        while node_exists(self._store, f"{cls}-{k}"):
            k += 1
        return f"{cls}-{k}", k + 1


def quality_key(info: TargetInfo) -> tuple[float, float, float, str]:
    """Sort key of the prune, best first: higher confidence, larger mask area fraction,
    earlier registration, then id."""
    return (-info.confidence, -info.area, info.t_created, info.id)


def why_better(winner: TargetInfo, loser: TargetInfo) -> str:
    """Why ``winner`` beat ``loser`` in the prune, in words (stored with the tombstone)."""
    if winner.confidence > loser.confidence:
        return (f"higher confidence ({winner.confidence:.3g} > {loser.confidence:.3g})"
                + (" and a larger mask area" if winner.area > loser.area else
                   " though a smaller mask area" if winner.area < loser.area else ""))
    if winner.area > loser.area:
        return f"equal confidence ({winner.confidence:.3g}) and a larger mask area"
    return "equal confidence and mask area and was registered earlier"
