"""The LSG constructor: what the robot perceives becomes the layered graph, by the paper's rules.

:class:`LSGConstructor` holds a :class:`~lsg_db.MissionStore` and the construction state of one
mission, takes plain records (:class:`~lsg_db.Detection`, :class:`~lsg_db.PartObservation`, 7-D
view poses) and writes each call as one store transaction (one perception frame, all or
nothing). It is a facade over the package's parts:

- **Target layer** (exploration, :mod:`._exploration`): detections become *detected* targets
  ``<class>-<k>`` with a symbolic edge from the agent (:meth:`~LSGConstructor.register_detections`);
  at the end of an exploration phase :meth:`~LSGConstructor.prune` tombstones duplicates;
  candidates are ranked by utility (:meth:`~LSGConstructor.rank`); traversal edges between
  inspected targets by the paper's point-in-polygon condition
  (:meth:`~LSGConstructor.observe_targets`, also applied by ``register_detections``).
- **Level, Pose, Feature layers** (inspection, :mod:`._inspection`):
  :meth:`~LSGConstructor.start_inspection`, :meth:`~LSGConstructor.open_level`,
  :meth:`~LSGConstructor.add_view_pose`, :meth:`~LSGConstructor.add_observations`,
  :meth:`~LSGConstructor.close_level`, :meth:`~LSGConstructor.finish_inspection`.
- **Recovery** (:mod:`._recovery`): everything the constructor needs to continue is read back
  from the store when it is created, so a constructor opened on an existing mission continues
  where the last one stopped.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy.typing as npt

from .._errors import StatusTransitionError, ValidationError
from .._model import Status
from .._store import MissionStore
from .._validate import ImageInput, as_label, as_number
from ._exploration import Exploration
from ._geometry import Ring
from ._inspection import Inspector
from ._records import (
    Candidate,
    ConstructionState,
    Detection,
    EventSource,
    Inspection,
    PartObservation,
    PruneDecision,
    Registration,
    TraversalEdge,
    UtilityWeights,
    ViewPose,
)
from ._recovery import recover
from ._targets import TargetCache, require_target

__all__ = ["LSGConstructor"]


class LSGConstructor:
    """Builds a mission's LSG by the paper's construction rules, one transaction per call.

    Parameters
    ----------
    store
        The mission, open for writing (open read-only, the constructor reports the state but
        every writing call raises :class:`~lsg_db.ReadOnlyError`).
    d_valid
        Neighbourhood radius of the prune, metres: two detected targets with ``d ≤ d_valid``
        (3-D distance of their position estimates) keep only the better one.
    weights
        Utility weights ``S_p, S_a, S_n``.
    min_distance
        Floor of the distances in ``P`` and ``N``, metres: a robot standing on a position
        estimate gets ``P = 1/min_distance`` instead of a division by zero.

    Notes
    -----
    Choices the paper leaves open, made here:

    - *Better node* (prune): higher confidence wins; on equal confidence the larger mask area
      fraction ``A`` wins; on equal confidence and area the earlier registration (``t_created``,
      then id) wins. Confidence comes first when the two disagree because it is the detector's
      belief that the detection is a real target, while mask area mostly reflects viewing
      distance and occlusion. Neighbourhoods are class-agnostic (a truck misdetected on a car
      is a duplicate of the car); a chain is resolved greedily best first (see
      :func:`~lsg_db.construction.suppress_neighbours`).
    - *Duplicates*: a detection whose position estimate lies in an inspected target's polygon
      (boundary included) is not registered; detected targets registered before that polygon
      existed are pruned by :meth:`prune`, before the neighbourhood rule (so a re-observation
      of an inspected target never suppresses a genuine new one).
    - *Polygon*: the convex hull of level 0's view poses (see
      :func:`~lsg_db.construction.view_pose_polygon`).
    - *Level position*: the target's x, y at the level's height, known when the level opens, so
      the level node and its edges are written at once and level–level weights are the height
      differences (a vertical climb).
    - *Utility*: ``N = 0`` for a single candidate; distances floored at ``min_distance``.
    - *Traversal*: a fresh position estimate, seen while exploring around the current inspected
      target ``c``, inside the polygon of another inspected target ``k`` gives the edge
      ``c``–``k`` (see :meth:`observe_targets`).
    - *Recovery*: labels, feature counts, the target under inspection, its latest level
      (closed when its last pose has the closing edge) and pose, and the last inspected target
      are read back from the store. Not recoverable: a :meth:`start_inspection` with no level
      opened yet (it writes nothing; call it again), and whether a one-pose level was closed
      (closing it writes nothing; it comes back open, which :meth:`open_level` and
      :meth:`finish_inspection` resolve by closing it again).

    *Events*: every writing call takes ``events``, :class:`~lsg_db.MissionEvent` records written
    in the call's own transaction, so the mission log and the graph change it explains commit
    together. Either the events, or a function of the call's result (the
    :class:`~lsg_db.Registration`, the prune decisions, the new level's id ...) that returns
    them: ``prune(t, events=lambda ds: [MissionEvent(Phase.PRUNE_AND_RANK, "prune",
    target=d.target, detail={"by": d.by}) for d in ds])``.

    One constructor writes a mission at a time; it caches what it reads (target attributes,
    polygons, label counters) and keeps them in step with its own commits. Labels another
    writer took meanwhile are skipped.

    Examples
    --------
    A survey sees a car and misdetects a truck on it; the prune keeps the car, which is ranked
    and inspected; a later sighting inside its polygon is a re-observation, not a new target:

    >>> from lsg_db import Detection, MissionStore, PartObservation
    >>> mission = MissionStore.create(tmp / "m")
    >>> c = LSGConstructor(mission, d_valid=5.0)
    >>> c.register_detections(1.0, [Detection("car", (6, 2, .75), .9, 42000, (640, 480)),
    ...                             Detection("truck", (7, 2, .75), .4, 3100, (640, 480))]
    ...                       ).registered
    ('car-0', 'truck-0')
    >>> [(d.target, d.rule.value, d.by) for d in c.prune(2.0)]
    [('truck-0', 'neighbourhood', 'car-0')]
    >>> best = c.rank((0, 0, 0), t=2.0)[0]
    >>> best.target, round(best.utility, 4)  # P = 1/6.369 m, A = 42000/307200, N = 0
    ('car-0', 0.2937)
    >>> c.start_inspection(3.0, "car-0")
    >>> c.open_level(3.0, height=0.7)
    'car-0/Level-0'
    >>> for k, (x, y) in enumerate([(3, 0), (9, 0), (9, 4), (3, 4)]):
    ...     view = c.add_view_pose(4.0 + k, (x, y, 0.7, 0, 0, 0, 1),
    ...                            observations=[PartObservation("hood", (6, 2, .9), .8, 900)])
    >>> view.pose, view.features
    ('car-0/Level-0/pose-3', ('car-0/Level-0/pose-3/hood-3',))
    >>> inspection = c.finish_inspection(8.0)
    >>> inspection.polygon, inspection.poses
    (((3.0, 0.0), (9.0, 0.0), (9.0, 4.0), (3.0, 4.0)), 4)
    >>> c.register_detections(9.0, [Detection("car", (6.5, 2, .75), .8, 30000, (640, 480))]
    ...                       ).duplicate_of
    ('car-0',)
    >>> c.state.current_inspected, c.next_label("car")
    ('car-0', 'car-1')
    >>> mission.close()
    """

    __slots__ = ("_exploration", "_inspector", "_store", "_targets")

    def __init__(
        self,
        store: MissionStore,
        *,
        d_valid: float = 5.0,
        weights: UtilityWeights | None = None,
        min_distance: float = 0.1,
    ) -> None:
        for name, value in (("d_valid", d_valid), ("min_distance", min_distance)):
            x = as_number(value, field=name, record="LSGConstructor")
            if x <= 0:
                raise ValidationError(f"must be positive, got {x}", record="LSGConstructor",
                                      field=name)
        if weights is not None and not isinstance(weights, UtilityWeights):
            raise ValidationError(f"must be UtilityWeights, got {type(weights).__name__}",
                                  record="LSGConstructor", field="weights")
        self._store = store
        recovered = recover(store)
        self._targets = TargetCache(store)
        self._inspector = Inspector(store, self._targets, progress=recovered.inspection,
                                    current_inspected=recovered.current_inspected)
        self._exploration = Exploration(
            store, self._targets, self._inspector, next_index=recovered.next_index,
            d_valid=float(d_valid), weights=weights if weights is not None else UtilityWeights(),
            min_distance=float(min_distance),
        )

    # ------------------------------------------------------------------ state
    @property
    def store(self) -> MissionStore:
        """The mission written to."""
        return self._store

    @property
    def d_valid(self) -> float:
        """Neighbourhood radius of the prune, metres."""
        return self._exploration.d_valid

    @property
    def weights(self) -> UtilityWeights:
        """Utility weights ``S_p, S_a, S_n``."""
        return self._exploration.weights

    @property
    def min_distance(self) -> float:
        """Floor of the distances in the utility's ``P`` and ``N``, metres."""
        return self._exploration.min_distance

    @property
    def inspecting(self) -> str | None:
        """The target under inspection, if any."""
        return self._inspector.inspecting

    @property
    def current_level(self) -> str | None:
        """The latest level of the target under inspection (open or closed), if any."""
        level = self._inspector.level
        return level.id if level is not None else None

    @property
    def level_open(self) -> bool:
        """Whether view poses can be added (a level is open)."""
        return self._inspector.level_open

    @property
    def current_pose(self) -> str | None:
        """The latest view pose of the current level, if any."""
        level = self._inspector.level
        return level.last_pose if level is not None else None

    @property
    def current_inspected(self) -> str | None:
        """The target inspected last: local exploration runs around it (``around`` default)."""
        return self._inspector.current_inspected

    @property
    def state(self) -> ConstructionState:
        """A snapshot of the construction state."""
        return ConstructionState(
            next_index=self._exploration.next_index,
            inspecting=self.inspecting,
            level=self.current_level,
            level_open=self.level_open,
            pose=self.current_pose,
            current_inspected=self.current_inspected,
        )

    def next_label(self, cls: str) -> str:
        """The label the next detection of ``cls`` would get (indices are never reused)."""
        return self._exploration.next_label(as_label(cls, record="Detection", field="cls"))

    def polygon(self, target: str) -> Ring:
        """The view-pose polygon of an inspected target: x, y vertices, counter-clockwise."""
        require_target(self._store, target)
        status = self._store.status(target)
        if status is not Status.INSPECTED:
            raise StatusTransitionError(f"target {target!r} is {status.value}; only an "
                                        f"inspected target has a polygon", record="Target",
                                        field="polygon")
        return self._targets.polygon(target)

    def next_feature_label(self, level: str, part: str) -> str:
        """The label the next observation of ``part`` in ``level`` would get (``<part>-<k>``)."""
        return self._inspector.next_feature_label(level, part)

    # ------------------------------------------------------------------ target layer
    def register_detections(
        self, t: float, detections: Sequence[Detection], *, around: str | None = None,
        events: EventSource[Registration] = (),
    ) -> Registration:
        """Register a frame's detections as detected targets (one transaction at ``t``).

        Each detection becomes a target ``<class>-<k>`` (``k`` the next index of its class) with
        its attributes and a symbolic edge from the agent, unless its position estimate lies in
        an inspected target's view-pose polygon: then it is a re-observation of that target, is
        not registered, and (when that target is not ``around``) adds the traversal edge of
        :meth:`observe_targets`.

        Parameters
        ----------
        t
            Mission time of the frame.
        detections
            The frame's detections.
        around
            The inspected target being explored around; default :attr:`current_inspected`.
            Before any inspection, and while one is in progress (the robot is then around the
            target it inspects, not an inspected one), there is none and no traversal edge is
            added.
        events
            Mission events written in the same transaction (see :class:`LSGConstructor`).
        """
        return self._exploration.register_detections(t, detections, around=around,
                                                     events=events)

    def observe_targets(
        self, t: float, positions: npt.ArrayLike, *, around: str | None = None,
        events: EventSource[tuple[TraversalEdge, ...]] = (),
    ) -> tuple[TraversalEdge, ...]:
        """Add the traversal edges implied by targets seen while exploring around ``around``.

        The paper's traversal condition (the other inspected target was in view, unobstructed,
        during local exploration around the current one) "distils into a point-in-polygon
        check". Its exact form here: a position estimate ``x̂`` of a target seen from around
        the current inspected target ``c`` that lies in the view-pose polygon ``P_k`` of another
        inspected target ``k`` (2-D, boundary included) is a sighting of ``k`` from ``c``, so
        ``c`` and ``k`` share a traversal edge weighted by the Euclidean distance of their
        position estimates. The test is on the *fresh* estimate against the *stored* polygon:
        ``k``'s stored estimate always lies in its own polygon, so testing that would link every
        pair. A point inside several polygons is a sighting of the one whose position estimate
        is nearest in x-y. Edges already present are not added again.

        Parameters
        ----------
        t
            Mission time.
        positions
            ``(n, 3)`` (or ``(n, 2)``) position estimates of the targets seen, metres.
        around
            The inspected target explored around; default :attr:`current_inspected` (required
            while an inspection is in progress).
        events
            Mission events written in the same transaction (see :class:`LSGConstructor`).

        Returns
        -------
        tuple of TraversalEdge
            The edges added (``u`` is ``around``).
        """
        return self._exploration.observe_targets(t, positions, around=around, events=events)

    def prune(self, t: float, *, events: EventSource[tuple[PruneDecision, ...]] = ()
              ) -> tuple[PruneDecision, ...]:
        """Prune the provisional Target graph at the end of an exploration phase (``t``).

        First every live detected target whose position estimate lies in an inspected target's
        polygon (boundary included) is pruned as a duplicate of it; then, best first (higher
        confidence, then larger mask area fraction, then earlier registration), a detected
        target within ``d_valid`` (``d ≤ d_valid``) of a better one that is kept is pruned.
        Pruned targets are tombstoned with the reason (nothing is deleted); inspected targets
        are never touched. Afterwards no two live detected targets are within ``d_valid`` and
        none lies in an inspected polygon.

        Raises
        ------
        ValidationError
            An inspection is in progress (finish it first).
        """
        return self._exploration.prune(t, events=events)

    def rank(self, robot_position: npt.ArrayLike, *, t: float | None = None,
             events: EventSource[tuple[Candidate, ...]] = ()) -> tuple[Candidate, ...]:
        """Rank the live detected targets by utility, best (the argmax, inspected next) first.

        ``U = S_p·P + S_a·A + S_n·N`` with ``P = 1/‖x_robot − x_target‖``,
        ``A = mask_area/(image_w·image_h)`` and ``N = 1/(mean distance to the other detected
        targets)``; distances are floored at ``min_distance`` and a single candidate has
        ``N = 0`` (see :func:`~lsg_db.construction.utility_terms`). Ties rank the earlier
        registration first.

        Parameters
        ----------
        robot_position
            The robot's x, y, z (the paper's ``X_odom[x,y,z]``).
        t
            When given, each candidate's utility is stored on its target in one transaction at
            ``t`` (``Target.utility``); without it nothing is written.
        events
            Mission events written with the utilities (needs ``t``).
        """
        return self._exploration.rank(robot_position, t=t, events=events)

    # ------------------------------------------------------------------ inspection
    def start_inspection(self, t: float, target: str, *, events: EventSource[None] = ()
                         ) -> None:
        """Start inspecting a live detected target; its levels follow with :meth:`open_level`.

        Writes nothing but ``events`` (the inspection shows in the store with its first
        level); ``t`` is checked like a frame's time. Calling it again for the target already
        under inspection (e.g. after reopening the mission) continues that inspection.

        Raises
        ------
        UnknownNodeError
            No target ``target``.
        StatusTransitionError
            The target is pruned or already inspected.
        ValidationError
            Another target is under inspection.
        """
        self._inspector.start(t, target, events=events)

    def open_level(self, t: float, height: float, *, events: EventSource[str] = ()) -> str:
        """Open the next level of the target under inspection (closing the open one first).

        Writes the level node (index ``0, 1, …``, label ``Level-<index>``, position: the
        target's x, y at ``height``), a symbolic edge target–level and a weighted edge from the
        previous level. Returns the level's id.
        """
        return self._inspector.open_level(t, height, events=events)

    def add_view_pose(
        self,
        t: float,
        pose: npt.ArrayLike,
        *,
        image: ImageInput = None,
        observations: Iterable[PartObservation] = (),
        events: EventSource[ViewPose] = (),
    ) -> ViewPose:
        """Add a view pose to the open level, with the parts segmented in its image.

        Writes the pose (index ``0, 1, …`` in the level), a weighted edge from the previous pose
        (from the level node for the level's first pose), and one feature per observation with a
        symbolic pose–feature edge, labelled ``<part>-<k>``.

        Parameters
        ----------
        t
            Mission time of the frame.
        pose
            x, y, z, qx, qy, qz, qw in the world frame.
        image
            The pose's RGB image, or None.
        observations
            Parts segmented in the image.
        events
            Mission events written in the same transaction (see :class:`LSGConstructor`).
        """
        return self._inspector.add_view_pose(t, pose, image=image, observations=observations,
                                             events=events)

    def add_observations(
        self, t: float, pose: str, observations: Iterable[PartObservation], *,
        events: EventSource[tuple[str, ...]] = (),
    ) -> tuple[str, ...]:
        """Add parts observed from an existing view pose to its feature graph.

        Labels continue the ``<part>-<k>`` count of the pose's (target, level). Returns the
        feature ids.

        Raises
        ------
        UnknownNodeError
            There is no pose ``pose``.
        ValidationError
            ``pose`` is not a view pose, or has been pruned; an observation is not a
            :class:`~lsg_db.PartObservation`.
        """
        return self._inspector.add_observations(t, pose, observations, events=events)

    def close_level(self, t: float, *, events: EventSource[str] = ()) -> None:
        """Close the open level: its last view pose gets a weighted edge to the level node.

        A level with one pose is valid: its first pose is its last, whose edge to the level
        exists already, so nothing is written (but ``events``, whose function gets the level's
        id).

        Raises
        ------
        ValidationError
            No level is open, or the open level has no view pose.
        """
        self._inspector.close_level(t, events=events)

    def finish_inspection(self, t: float, *, events: EventSource[Inspection] = ()
                          ) -> Inspection:
        """Finish the inspection: close the open level, store the polygon, mark it inspected.

        The polygon is the 2-D convex hull of level 0's view poses (see
        :func:`~lsg_db.construction.view_pose_polygon`). The target becomes
        :attr:`current_inspected`. A target with no features is fine.

        Raises
        ------
        ValidationError
            The target has no level 0, or level 0's poses bound no area (fewer than three
            non-collinear), or the open level has no view pose.
        """
        return self._inspector.finish(t, events=events)

    def abandon_inspection(self, t: float, *, reason: str, events: EventSource[str] = ()
                           ) -> str:
        """Give up the target being inspected: prune it, with its levels, view poses and
        features, for ``reason`` (for instance a false detection whose inspection found fewer
        than three view poses, which bound no polygon). Returns the target's id; nothing is
        inspected afterwards. ``events``' function gets the target's id.

        Raises
        ------
        ValidationError
            No target is being inspected, or ``reason`` is empty.
        """
        return self._inspector.abandon(t, reason=reason, events=events)
