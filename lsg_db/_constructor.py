"""The LSG constructor: what the robot perceives becomes the layered graph, by the paper's rules.

:class:`LSGConstructor` holds a :class:`~lsg_db.MissionStore` and the construction state of one
mission, takes plain records (:class:`Detection`, :class:`PartObservation`, 7-D view poses) and
writes each call as one store transaction (one perception frame, all or nothing):

- **Target layer** (exploration): detections become *detected* targets ``<class>-<k>`` with a
  symbolic edge from the agent (:meth:`~LSGConstructor.register_detections`); at the end of an
  exploration phase :meth:`~LSGConstructor.prune` tombstones duplicates; candidates are ranked
  by utility (:meth:`~LSGConstructor.rank`).
- **Level, Pose, Feature layers** (inspection): :meth:`~LSGConstructor.start_inspection`,
  :meth:`~LSGConstructor.open_level`, :meth:`~LSGConstructor.add_view_pose`,
  :meth:`~LSGConstructor.add_observations`, :meth:`~LSGConstructor.close_level`,
  :meth:`~LSGConstructor.finish_inspection`.
- **Traversal edges** between inspected targets by the paper's point-in-polygon condition
  (:meth:`~LSGConstructor.observe_targets`, also applied by ``register_detections``).

Everything the constructor needs to continue is read back from the store when it is created, so
a constructor opened on an existing mission continues where the last one stopped.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from ._errors import StatusTransitionError, UnknownNodeError, ValidationError
from ._geometry import (
    Ring,
    points_in_polygons,
    polygon_geometry,
    suppress_neighbours,
    utility_terms,
    view_pose_polygon,
)
from ._model import (
    EdgeKind,
    Feature,
    FeatureEdge,
    ImageInput,
    Layer,
    Level,
    LevelEdge,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
    Vec3,
    _count,
    _image,
    _label,
    _number,
    _unit_interval,
    _vector,
)
from ._store import MissionStore

__all__ = [
    "Candidate",
    "ConstructionState",
    "Detection",
    "Inspection",
    "LSGConstructor",
    "PartObservation",
    "PruneDecision",
    "PruneRule",
    "Registration",
    "TraversalEdge",
    "UtilityWeights",
    "ViewPose",
]

_INDEXED = re.compile(r"^(.*)-(\d+)$")
_TARGET_COLUMNS = (
    "n.id AS id, n.label AS label, n.class AS cls, n.status AS status, n.position AS position, "
    "n.confidence AS confidence, n.mask_area AS mask_area, n.image_width AS width, "
    "n.image_height AS height, n.t_created AS t_created, n.t_inspected AS t_inspected, "
    "n.polygon_x AS polygon_x, n.polygon_y AS polygon_y"
)


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


def _image_size(record: str, value: Any) -> tuple[int, int]:
    try:
        w, h = value
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"must be (width, height), got {value!r}", record=record,
                              field="image_size") from exc
    return (_count(record, "image_size", w, positive=True),
            _count(record, "image_size", h, positive=True))


# ----------------------------------------------------------------------------- input records
@dataclass(frozen=True, slots=True)
class Detection:
    """One instance of a target class segmented in one frame (DESIGN.md §3 rule 1).

    Validated on construction: a NaN position, a negative mask area or a confidence outside
    [0, 1] raise :class:`~lsg_db.ValidationError` naming the field.

    Parameters
    ----------
    cls
        Semantic class (``car``, ``truck``); the target's label is ``<cls>-<k>``.
    position
        3-D position estimate in the world frame (from depth + mask), metres.
    confidence
        Detector confidence in [0, 1].
    mask_area
        Pixels in the segmentation mask.
    image_size
        ``(width, height)`` of the frame, pixels.
    image
        The frame's RGB image (uint8 array or path to an image file), or None.

    Examples
    --------
    >>> Detection("car", (6.0, 2.0, 0.75), 0.91, 42000, (640, 480)).area_fraction
    0.13671875
    """

    cls: str
    position: Vec3
    confidence: float
    mask_area: int
    image_size: tuple[int, int]
    image: ImageInput = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        r = "Detection"
        _set(self, "cls", _label(r, self.cls, "cls"))
        _set(self, "position", _vector(r, "position", self.position, 3))
        _set(self, "confidence", _unit_interval(r, "confidence", self.confidence))
        _set(self, "mask_area", _count(r, "mask_area", self.mask_area))
        size = _image_size(r, self.image_size)
        _set(self, "image_size", size)
        if self.mask_area > size[0] * size[1]:
            raise ValidationError(f"{self.mask_area} pixels exceed the {size[0]}x{size[1]} image",
                                  record=r, field="mask_area")
        _set(self, "image", _image(r, self.image))

    @property
    def area_fraction(self) -> float:
        """``A = mask_area / (image_w · image_h)``."""
        return self.mask_area / (self.image_size[0] * self.image_size[1])


@dataclass(frozen=True, slots=True)
class PartObservation:
    """A semantic feature (part of the target) segmented in a view pose's image.

    The constructor labels it ``<cls>-<k>``, ``k`` counting this part's observations within
    (target, level) from 0.

    Examples
    --------
    >>> PartObservation("front-bumper", (8.3, 2.0, 0.45), 0.9, 12000).cls
    'front-bumper'
    """

    cls: str
    position: Vec3
    confidence: float
    mask_area: int

    def __post_init__(self) -> None:
        r = "PartObservation"
        _set(self, "cls", _label(r, self.cls, "cls"))
        _set(self, "position", _vector(r, "position", self.position, 3))
        _set(self, "confidence", _unit_interval(r, "confidence", self.confidence))
        _set(self, "mask_area", _count(r, "mask_area", self.mask_area))


@dataclass(frozen=True, slots=True)
class UtilityWeights:
    """Weights of the utility ``U = S_p·P + S_a·A + S_n·N`` (the paper's ``S_p, S_a, S_n``).

    Non-negative and finite; 0 switches a term off.

    Examples
    --------
    >>> UtilityWeights(proximity=2.0).area
    1.0
    """

    proximity: float = 1.0  #: S_p, weight of P = 1/‖x_robot − x_target‖
    area: float = 1.0  #: S_a, weight of A = mask_area/(image_w·image_h)
    centrality: float = 1.0  #: S_n, weight of N = 1/(mean distance to the other candidates)

    def __post_init__(self) -> None:
        for name in ("proximity", "area", "centrality"):
            w = _number("UtilityWeights", name, getattr(self, name))
            if w < 0:
                raise ValidationError(f"must be non-negative, got {w}", record="UtilityWeights",
                                      field=name)
            _set(self, name, w)


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True, slots=True)
class Candidate:
    """A detected target ranked for inspection, with every term of its utility.

    ``utility = weights.proximity·proximity + weights.area·area + weights.centrality·centrality``.
    ``distance`` is ‖x_robot − x_target‖ and ``mean_distance`` the mean distance to the other
    candidates (None when it is the only one: then ``centrality`` is 0).
    """

    target: str
    utility: float
    proximity: float
    area: float
    centrality: float
    distance: float
    mean_distance: float | None
    weights: UtilityWeights

    @property
    def weighted_terms(self) -> tuple[float, float, float]:
        """``(S_p·P, S_a·A, S_n·N)``: how much each term contributed to the utility."""
        w = self.weights
        return (w.proximity * self.proximity, w.area * self.area,
                w.centrality * self.centrality)


class PruneRule(Enum):
    """Why the prune removed a detected target."""

    NEIGHBOURHOOD = "neighbourhood"  #: within d_valid of a better detected target
    POLYGON = "polygon"  #: inside the view-pose polygon of an inspected target


@dataclass(frozen=True, slots=True)
class PruneDecision:
    """One detected target the prune tombstoned: the rule, the target that won (``by``), the
    distance between their position estimates, and the reason stored with the tombstone."""

    target: str
    rule: PruneRule
    by: str
    distance: float
    reason: str


@dataclass(frozen=True, slots=True)
class TraversalEdge:
    """A traversal edge ``u``–``v`` between inspected targets; ``weight`` is the Euclidean
    distance of their position estimates. ``u`` is the target explored around."""

    u: str
    v: str
    weight: float


@dataclass(frozen=True, slots=True)
class Registration:
    """What :meth:`LSGConstructor.register_detections` did with each detection.

    ``targets[i]`` is the new target's id for detection ``i``, or None when the detection lay
    inside an inspected target's polygon (``duplicate_of[i]`` names that target) and was not
    registered. ``traversal_edges`` are the edges the frame added.
    """

    targets: tuple[str | None, ...]
    duplicate_of: tuple[str | None, ...]
    traversal_edges: tuple[TraversalEdge, ...] = ()

    @property
    def registered(self) -> tuple[str, ...]:
        """Ids of the targets registered, in detection order."""
        return tuple(t for t in self.targets if t is not None)


@dataclass(frozen=True, slots=True)
class ViewPose:
    """A view pose added to the current level: its id, index, and the features seen from it."""

    pose: str
    index: int
    features: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Inspection:
    """A finished inspection: the target, its level-0 view-pose polygon (x, y vertices,
    counter-clockwise), and how many levels and level-0 poses it has."""

    target: str
    polygon: Ring
    levels: int
    poses: int


@dataclass(frozen=True, slots=True)
class ConstructionState:
    """Where a mission's construction stands (what :class:`LSGConstructor` reads back from the
    store on creation).

    ``next_index`` maps each class to the next target label index; ``inspecting`` is the target
    under inspection, ``level`` its latest level, ``level_open`` whether poses may be added to
    it, ``pose`` the level's latest view pose; ``current_inspected`` is the target inspected
    last (the one local exploration runs around).
    """

    next_index: tuple[tuple[str, int], ...]
    inspecting: str | None
    level: str | None
    level_open: bool
    pose: str | None
    current_inspected: str | None


# ----------------------------------------------------------------------------- internals
class _TargetInfo:
    """The immutable attributes of a target the rules need, cached per constructor."""

    __slots__ = ("area", "cls", "confidence", "id", "polygon", "position", "t_created")

    def __init__(self, row: dict[str, Any]) -> None:
        self.id: str = row["id"]
        self.cls: str = row["cls"]
        self.position = np.asarray(row["position"], dtype=np.float64)
        self.confidence = float(row["confidence"])
        self.area = float(row["mask_area"]) / (float(row["width"]) * float(row["height"]))
        self.t_created = float(row["t_created"])
        self.polygon: shapely.Polygon | None = None  # resolved when inspected (_inspected)


class _LevelState:
    """The latest level of the target under inspection and its poses."""

    __slots__ = ("first_pose", "id", "index", "last_pose", "next_pose_index", "open", "poses")

    def __init__(self, level_id: str, index: int, *, open_: bool, poses: int = 0,
                 first_pose: str | None = None, last_pose: str | None = None,
                 next_pose_index: int = 0) -> None:
        self.id = level_id
        self.index = index
        self.open = open_
        self.poses = poses
        self.first_pose = first_pose
        self.last_pose = last_pose
        self.next_pose_index = next_pose_index


class LSGConstructor:
    """Builds a mission's LSG by the paper's construction rules, one transaction per call.

    Parameters
    ----------
    store
        The mission, open for writing.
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
      :func:`~lsg_db._geometry.suppress_neighbours`).
    - *Duplicates*: a detection whose position estimate lies in an inspected target's polygon
      (boundary included) is not registered; detected targets registered before that polygon
      existed are pruned by :meth:`prune`, before the neighbourhood rule (so a re-observation
      of an inspected target never suppresses a genuine new one).
    - *Polygon*: the convex hull of level 0's view poses (see
      :func:`~lsg_db._geometry.view_pose_polygon`).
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

    One constructor writes a mission at a time; it caches what it reads (target attributes,
    polygons, label counters) and keeps them in step with its own commits. Labels another
    writer took meanwhile are skipped.

    Examples
    --------
    >>> store = MissionStore.create(tmp / "m")                                 # doctest: +SKIP
    >>> c = LSGConstructor(store, d_valid=5.0)                                 # doctest: +SKIP
    >>> c.register_detections(1.0, [Detection("car", (6, 2, .75), .9, 42000, (640, 480)),
    ...                             Detection("truck", (7, 2, .75), .4, 3100, (640, 480))]
    ...                       ).registered                                     # doctest: +SKIP
    ('car-0', 'truck-0')
    >>> [d.target for d in c.prune(2.0)]                                       # doctest: +SKIP
    ['truck-0']
    >>> best = c.rank((0, 0, 0), t=2.0)[0].target                              # doctest: +SKIP
    >>> c.start_inspection(3.0, best); c.open_level(3.0, height=0.7)          # doctest: +SKIP
    """

    def __init__(
        self,
        store: MissionStore,
        *,
        d_valid: float = 5.0,
        weights: UtilityWeights | None = None,
        min_distance: float = 0.1,
    ) -> None:
        for name, value in (("d_valid", d_valid), ("min_distance", min_distance)):
            x = _number("LSGConstructor", name, value)
            if x <= 0:
                raise ValidationError(f"must be positive, got {x}", record="LSGConstructor",
                                      field=name)
        if weights is not None and not isinstance(weights, UtilityWeights):
            raise ValidationError(f"must be UtilityWeights, got {type(weights).__name__}",
                                  record="LSGConstructor", field="weights")
        self._store = store
        self._d_valid = float(d_valid)
        self._weights = weights if weights is not None else UtilityWeights()
        self._min_distance = float(min_distance)
        self._info: dict[str, _TargetInfo] = {}
        self._next_index: dict[str, int] = {}
        self._feature_next: dict[str, dict[str, int]] = {}
        self._inspecting: str | None = None
        self._levels: dict[int, str] = {}
        self._next_level_index = 0
        self._level: _LevelState | None = None
        self._current_inspected: str | None = None
        self._recover()

    # ------------------------------------------------------------------ state
    @property
    def store(self) -> MissionStore:
        """The mission written to."""
        return self._store

    @property
    def d_valid(self) -> float:
        """Neighbourhood radius of the prune, metres."""
        return self._d_valid

    @property
    def weights(self) -> UtilityWeights:
        """Utility weights ``S_p, S_a, S_n``."""
        return self._weights

    @property
    def min_distance(self) -> float:
        """Floor of the distances in the utility's ``P`` and ``N``, metres."""
        return self._min_distance

    @property
    def inspecting(self) -> str | None:
        """The target under inspection, if any."""
        return self._inspecting

    @property
    def current_level(self) -> str | None:
        """The latest level of the target under inspection (open or closed), if any."""
        return self._level.id if self._level is not None else None

    @property
    def level_open(self) -> bool:
        """Whether view poses can be added (a level is open)."""
        return self._level is not None and self._level.open

    @property
    def current_pose(self) -> str | None:
        """The latest view pose of the current level, if any."""
        return self._level.last_pose if self._level is not None else None

    @property
    def current_inspected(self) -> str | None:
        """The target inspected last: local exploration runs around it (``around`` default)."""
        return self._current_inspected

    @property
    def state(self) -> ConstructionState:
        """A snapshot of the construction state."""
        return ConstructionState(
            next_index=tuple(sorted(self._next_index.items())),
            inspecting=self._inspecting,
            level=self.current_level,
            level_open=self.level_open,
            pose=self.current_pose,
            current_inspected=self._current_inspected,
        )

    def next_label(self, cls: str) -> str:
        """The label the next detection of ``cls`` would get (indices are never reused)."""
        return self._allocate(_label("Detection", cls, "cls"))[0]

    def polygon(self, target: str) -> Ring:
        """The view-pose polygon of an inspected target: x, y vertices, counter-clockwise."""
        self._require_target(target)
        if self._store.status(target) is not Status.INSPECTED:
            raise StatusTransitionError(f"target {target!r} is {self._store.status(target).value}"
                                        f"; only an inspected target has a polygon",
                                        record="Target", field="polygon")
        self._inspected()
        geometry = self._info[target].polygon
        assert geometry is not None
        return tuple((float(x), float(y)) for x, y in geometry.exterior.coords[:-1])

    def next_feature_label(self, level: str, part: str) -> str:
        """The label the next observation of ``part`` in ``level`` would get (``<part>-<k>``)."""
        return f"{part}-{self._feature_counter(level).get(part, 0)}"

    # ------------------------------------------------------------------ target layer
    def register_detections(
        self, t: float, detections: Sequence[Detection], *, around: str | None = None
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

        Examples
        --------
        >>> c.register_detections(3.0, [Detection("car", (6, 2, .75), .9, 40000, (640, 480))]
        ...                       ).targets                                     # doctest: +SKIP
        ('car-0',)
        """
        dets = _records(detections, Detection, "detections")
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
        self._next_index.update(counters)
        for det, label in zip(dets, labels, strict=True):
            if label is not None:
                self._info[label] = _TargetInfo({
                    "id": label, "cls": det.cls, "position": det.position,
                    "confidence": det.confidence, "mask_area": det.mask_area,
                    "width": det.image_size[0], "height": det.image_size[1], "t_created": tx.t,
                })
        return Registration(tuple(labels), tuple(holder), tuple(edges))

    def observe_targets(
        self, t: float, positions: npt.ArrayLike, *, around: str | None = None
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

        Returns
        -------
        tuple of TraversalEdge
            The edges added (``u`` is ``around``).

        Examples
        --------
        >>> c.observe_targets(200.0, [(6.1, 2.0, 0.8)], around="car-0")            # doctest: +SKIP
        (TraversalEdge(u='car-0', v='car-1', weight=9.798...),)
        """
        centre = self._around(around, required=True)
        pts = np.asarray(positions, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or not np.all(np.isfinite(pts)):
            raise ValidationError(f"positions must be finite (n, 2) or (n, 3) metres, got "
                                  f"{np.asarray(positions).tolist()!r}", field="positions")
        _, edges = self._sightings(pts, centre)
        with self._store.transaction(t=t) as tx:
            for edge in edges:
                tx.add(TargetEdge(edge.u, edge.v, EdgeKind.TRAVERSAL))
        return tuple(edges)

    def prune(self, t: float) -> tuple[PruneDecision, ...]:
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

        Examples
        --------
        >>> [(d.target, d.rule.value, d.by) for d in c.prune(8.0)]                # doctest: +SKIP
        [('truck-0', 'neighbourhood', 'car-1')]
        """
        if self._inspecting is not None:
            raise ValidationError(f"target {self._inspecting!r} is being inspected; finish the "
                                  f"inspection before pruning")
        store = self._store
        ids = store.targets(Status.DETECTED)
        infos = self._target_infos(ids)
        pts = np.array([i.position for i in infos], dtype=np.float64).reshape(-1, 3)
        decisions: list[PruneDecision] = []
        polygon_holder = self._holders(pts)
        rest: list[int] = []
        for k, (info, holder) in enumerate(zip(infos, polygon_holder, strict=True)):
            if holder is None:
                rest.append(k)
                continue
            d = math.dist(info.position.tolist(), self._info[holder].position.tolist())
            decisions.append(PruneDecision(
                info.id, PruneRule.POLYGON, holder, d,
                f"inside the view-pose polygon of inspected target {holder!r} (a duplicate "
                f"registration of it)"))
        cand = [infos[k] for k in rest]
        order = sorted(range(len(cand)), key=lambda k: _quality_key(cand[k]))
        by, dist = suppress_neighbours(pts[rest], order, self.d_valid)
        for k in order:
            if by[k] < 0:
                continue
            loser, winner = cand[k], cand[int(by[k])]
            decisions.append(PruneDecision(
                loser.id, PruneRule.NEIGHBOURHOOD, winner.id, float(dist[k]),
                f"within d_valid={self.d_valid:g} m of {winner.id!r} (d={dist[k]:.3f} m), which "
                f"has {_why_better(winner, loser)}"))
        with store.transaction(t=t) as tx:
            for decision in decisions:
                tx.prune(decision.target, reason=decision.reason)
        return tuple(decisions)

    def rank(self, robot_position: npt.ArrayLike, *, t: float | None = None
             ) -> tuple[Candidate, ...]:
        """Rank the live detected targets by utility, best (the argmax, inspected next) first.

        ``U = S_p·P + S_a·A + S_n·N`` with ``P = 1/‖x_robot − x_target‖``,
        ``A = mask_area/(image_w·image_h)`` and ``N = 1/(mean distance to the other detected
        targets)``; distances are floored at ``min_distance`` and a single candidate has
        ``N = 0`` (see :func:`~lsg_db._geometry.utility_terms`). Ties rank the earlier
        registration first.

        Parameters
        ----------
        robot_position
            The robot's x, y, z (the paper's ``X_odom[x,y,z]``).
        t
            When given, each candidate's utility is stored on its target in one transaction at
            ``t`` (``Target.utility``); without it nothing is written.

        Examples
        --------
        >>> best = c.rank((0, 0, 0), t=8.0)[0]                                     # doctest: +SKIP
        >>> best.target, best.weighted_terms                                       # doctest: +SKIP
        ('car-1', (0.157..., 0.136..., 0.102...))
        """
        robot = np.asarray(_vector("rank", "robot_position", robot_position, 3))
        infos = self._target_infos(self._store.targets(Status.DETECTED))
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
        if t is not None:
            with self._store.transaction(t=t) as tx:
                for c in ranked:
                    tx.set_utility(c.target, c.utility)
        return ranked

    # ------------------------------------------------------------------ inspection
    def start_inspection(self, t: float, target: str) -> None:
        """Start inspecting a live detected target; its levels follow with :meth:`open_level`.

        Writes nothing (the inspection shows in the store with its first level); ``t`` is
        checked like a frame's time. Calling it again for the target already under inspection
        (e.g. after reopening the mission) continues that inspection.

        Raises
        ------
        UnknownNodeError
            No target ``target``.
        StatusTransitionError
            The target is pruned or already inspected.
        ValidationError
            Another target is under inspection.
        """
        if self._inspecting is not None:
            if target == self._inspecting:
                return
            raise ValidationError(f"target {self._inspecting!r} is being inspected; finish it "
                                  f"before starting {target!r}")
        self._require_target(target)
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
        with self._store.transaction(t=t):
            pass  # checks t (time never goes backwards) and that the store is writable
        self._load_inspection(target)

    def open_level(self, t: float, height: float) -> str:
        """Open the next level of the target under inspection (closing the open one first).

        Writes the level node (index ``0, 1, …``, label ``Level-<index>``, position: the
        target's x, y at ``height``), a symbolic edge target–level and a weighted edge from the
        previous level. Returns the level's id.

        Examples
        --------
        >>> c.open_level(10.0, height=0.7)                                         # doctest: +SKIP
        'car-1/Level-0'
        """
        target = self._require_inspecting()
        z = _number("Level", "height", height)
        close = self._closing_edge() if self.level_open else None
        x, y, _ = self._target_infos([target])[0].position.tolist()
        level = Level(target, self._next_level_index, (x, y, z))
        level_id = level.node_id()
        previous = self._level.id if self._level is not None else None
        with self._store.transaction(t=t) as tx:
            if close is not None:
                tx.add(close)
            tx.add(level)
            tx.add(LevelEdge(target, level_id, EdgeKind.SYMBOLIC))
            if previous is not None and self._store.alive(previous):
                tx.add(LevelEdge(previous, level_id))
        self._levels[level.index] = level_id
        self._next_level_index = level.index + 1
        self._level = _LevelState(level_id, level.index, open_=True)
        return level_id

    def add_view_pose(
        self,
        t: float,
        pose: npt.ArrayLike,
        *,
        image: ImageInput = None,
        observations: Iterable[PartObservation] = (),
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

        Examples
        --------
        >>> c.add_view_pose(17.0, (1.9, 2.0, 0.7, 0, 0, 0, 1),
        ...                 observations=[PartObservation("tailgate", (3.8, 2, .8), .9, 9000)]
        ...                 ).features                                             # doctest: +SKIP
        ('car-1/Level-0/pose-0/tailgate-0',)
        """
        self._require_inspecting()
        level = self._level
        if level is None or not level.open:
            raise ValidationError("no level is open: call open_level first", record="Pose",
                                  field="parent")
        record = Pose(level.id, level.next_pose_index, pose, image=image)  # type: ignore[arg-type]
        pose_id = record.node_id()
        features, counter = self._features(level.id, pose_id, observations, "observations")
        with self._store.transaction(t=t) as tx:
            tx.add(record)
            tx.add(PoseEdge(level.last_pose or level.id, pose_id))
            for feature in features:
                fid = tx.add(feature)
                tx.add(FeatureEdge(pose_id, fid, EdgeKind.SYMBOLIC))
        self._feature_next[level.id] = counter
        level.poses += 1
        level.first_pose = level.first_pose or pose_id
        level.last_pose = pose_id
        level.next_pose_index = record.index + 1
        return ViewPose(pose_id, record.index, tuple(f.node_id() for f in features))

    def add_observations(
        self, t: float, pose: str, observations: Iterable[PartObservation]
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
            :class:`PartObservation`.
        """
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
        features, counter = self._features(level, pose, observations, "observations")
        with store.transaction(t=t) as tx:
            for feature in features:
                fid = tx.add(feature)
                tx.add(FeatureEdge(pose, fid, EdgeKind.SYMBOLIC))
        self._feature_next[level] = counter
        return tuple(f.node_id() for f in features)

    def close_level(self, t: float) -> None:
        """Close the open level: its last view pose gets a weighted edge to the level node.

        A level with one pose is valid: its first pose is its last, whose edge to the level
        exists already, so nothing is written.

        Raises
        ------
        ValidationError
            No level is open, or the open level has no view pose.
        """
        self._require_inspecting()
        if not self.level_open:
            raise ValidationError("no level is open")
        edge = self._closing_edge()
        with self._store.transaction(t=t) as tx:
            if edge is not None:
                tx.add(edge)
        assert self._level is not None
        self._level.open = False

    def finish_inspection(self, t: float) -> Inspection:
        """Finish the inspection: close the open level, store the polygon, mark it inspected.

        The polygon is the 2-D convex hull of level 0's view poses (see
        :func:`~lsg_db._geometry.view_pose_polygon`). The target becomes
        :attr:`current_inspected`. A target with no features is fine.

        Raises
        ------
        ValidationError
            The target has no level 0, or level 0's poses bound no area (fewer than three
            non-collinear), or the open level has no view pose.
        """
        target = self._require_inspecting()
        close = self._closing_edge() if self.level_open else None
        level0 = self._levels.get(0)
        if level0 is None or not self._store.alive(level0):
            raise ValidationError(f"target {target!r} has no Level-0 (open a level first)",
                                  record="Target", field="polygon")
        poses = self._store.local_graph(Layer.POSE, level0).positions[1:]
        ring = view_pose_polygon(poses, where=level0)
        with self._store.transaction(t=t) as tx:
            if close is not None:
                tx.add(close)
            tx.set_status(target, Status.INSPECTED, polygon=ring)
        self._target_infos([target])[0].polygon = polygon_geometry(ring)
        levels = sum(1 for lv in self._levels.values() if self._store.alive(lv))
        self._current_inspected = target
        self._clear_inspection()
        return Inspection(target, ring, levels, len(poses))

    # ------------------------------------------------------------------ helpers
    def _require_inspecting(self) -> str:
        if self._inspecting is None:
            raise ValidationError("no target is being inspected: call start_inspection first")
        return self._inspecting

    def _require_target(self, target: str) -> None:
        if not isinstance(target, str):
            raise ValidationError(f"a target id is a string, got {target!r}", record="Target")
        try:
            table = self._store.table_of(target)
        except UnknownNodeError:
            raise UnknownNodeError(f"no target {target!r} in this mission") from None
        if table != "Target":
            raise ValidationError(f"{target!r} is not a target but a node of table {table}",
                                  record="Target")

    def _around(self, around: str | None, *, required: bool) -> str | None:
        if around is None:
            if self._inspecting is not None:
                if required:
                    raise ValidationError(
                        f"target {self._inspecting!r} is being inspected: name the inspected "
                        f"target explored around", field="around")
                return None
            if required and self._current_inspected is None:
                raise ValidationError("no target has been inspected yet: nothing to explore "
                                      "around", field="around")
            return self._current_inspected
        self._require_target(around)
        if self._store.status(around) is not Status.INSPECTED:
            raise ValidationError(f"target {around!r} is {self._store.status(around).value}; "
                                  f"local exploration runs around an inspected target",
                                  field="around")
        return around

    def _closing_edge(self) -> PoseEdge | None:
        level = self._level
        assert level is not None
        if level.poses == 0 or level.last_pose is None:
            raise ValidationError(f"level {level.id!r} has no view pose; add one before closing "
                                  f"it", record="Level")
        if level.last_pose == level.first_pose:
            return None  # one pose: first = last, its edge to the level exists already
        return PoseEdge(level.id, level.last_pose)

    def _allocate(self, cls: str, start: int | None = None) -> tuple[str, int]:
        """The next free label ``<cls>-<k>`` from ``start`` (default: the class's counter),
        skipping labels another writer took; returns it and the next index."""
        k = self._next_index.get(cls, 0) if start is None else start
        while self._exists(f"{cls}-{k}"):
            k += 1
        return f"{cls}-{k}", k + 1

    def _exists(self, node_id: str) -> bool:
        try:
            self._store.table_of(node_id)
        except UnknownNodeError:
            return False
        return True

    def _features(
        self, level: str, pose_id: str, observations: Iterable[PartObservation], where: str
    ) -> tuple[list[Feature], dict[str, int]]:
        obs = _records(observations, PartObservation, where)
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
            counter = {}
            rows = self._store.query(
                "MATCH (f:Feature) WHERE f.parent STARTS WITH $prefix "
                "RETURN f.class AS cls, f.label AS label", {"prefix": f"{level}/"}).to_pylist()
            for row in rows:
                m = _INDEXED.match(row["label"])
                if m and m.group(1) == row["cls"]:
                    counter[row["cls"]] = max(counter.get(row["cls"], 0), int(m.group(2)) + 1)
            self._feature_next[level] = counter
        return counter

    def _target_infos(self, ids: Sequence[str]) -> list[_TargetInfo]:
        missing = [i for i in ids if i not in self._info]
        if missing:
            self._remember(self._store.query(
                f"MATCH (n:Target) WHERE n.id IN $ids RETURN {_TARGET_COLUMNS}",
                {"ids": missing}).to_pylist())
        return [self._info[i] for i in ids]

    def _remember(self, rows: Iterable[dict[str, Any]]) -> None:
        for row in rows:
            self._info[row["id"]] = _TargetInfo(row)

    def _inspected(self) -> tuple[list[str], list[shapely.Polygon]]:
        """Inspected targets and their polygons (read from the store when not cached)."""
        ids = self._store.targets(Status.INSPECTED)
        infos = self._target_infos(ids)
        stale = [i.id for i in infos if i.polygon is None]
        if stale:  # reopened, or inspected by another writer
            for row in self._store.query(
                "MATCH (n:Target) WHERE n.id IN $ids RETURN n.id AS id, "
                "n.polygon_x AS xs, n.polygon_y AS ys",
                {"ids": stale},
            ).to_pylist():
                self._info[row["id"]].polygon = polygon_geometry(
                    self._stored_ring(row["id"], row["xs"], row["ys"]))
        return ids, [i.polygon for i in infos]

    def _stored_ring(self, target: str, xs: Any, ys: Any) -> Ring:
        """An inspected target's stored polygon (its ``polygon_x`` / ``polygon_y`` columns)."""
        if not xs or not ys or len(xs) != len(ys) or len(xs) < 3:
            raise ValidationError(f"inspected target {target!r} has no readable polygon "
                                  f"(polygon_x={xs!r}, polygon_y={ys!r})", record="Target",
                                  field="polygon")
        return tuple((float(x), float(y)) for x, y in zip(xs, ys, strict=True))

    def _holders(self, points: npt.NDArray[np.float64]) -> list[str | None]:
        """Per point: the inspected target whose polygon holds it (the nearest in x-y when
        several do), or None."""
        ids, polygons = self._inspected()
        inside = points_in_polygons(polygons, points[:, :2])
        out: list[str | None] = []
        for j in range(len(points)):
            rows = np.flatnonzero(inside[:, j])
            if not len(rows):
                out.append(None)
                continue
            centres = np.array([self._info[ids[r]].position[:2] for r in rows])
            nearest = rows[int(np.argmin(np.linalg.norm(centres - points[j, :2], axis=1)))]
            out.append(ids[int(nearest)])
        return out

    def _sightings(self, points: npt.NDArray[np.float64], around: str | None
                   ) -> tuple[list[str | None], list[TraversalEdge]]:
        holders = self._holders(points)
        if around is None:
            return holders, []
        existing = {frozenset((u, v)) for u, v, kind, _ in
                    self._store.local_graph(Layer.TARGET).edges() if kind is EdgeKind.TRAVERSAL}
        edges: list[TraversalEdge] = []
        centre = self._target_infos([around])[0].position
        for holder in holders:
            if holder is None or holder == around or frozenset((around, holder)) in existing:
                continue
            existing.add(frozenset((around, holder)))
            other = self._info[holder].position
            edges.append(TraversalEdge(around, holder, math.dist(centre.tolist(),
                                                                 other.tolist())))
        return holders, edges

    # ------------------------------------------------------------------ recovery
    def _recover(self) -> None:
        """Read the construction state back from the store (see :class:`ConstructionState`)."""
        store = self._store
        rows = store.query(f"MATCH (n:Target) RETURN {_TARGET_COLUMNS}").to_pylist()
        self._remember(rows)
        for row in rows:
            m = _INDEXED.match(row["label"])
            if m:
                prefix, k = m.group(1), int(m.group(2))
                self._next_index[prefix] = max(self._next_index.get(prefix, 0), k + 1)
        inspected = [r for r in rows if r["status"] == Status.INSPECTED.value]
        if inspected:
            last = max(inspected, key=lambda r: (r["t_inspected"] if r["t_inspected"] is not None
                                                 else -math.inf, r["t_created"], r["id"]))
            self._current_inspected = last["id"]
        detected = {r["id"] for r in rows if r["status"] == Status.DETECTED.value}
        levels = store.query("MATCH (l:Level) WHERE l.t_removed IS NULL "
                             "RETURN l.parent AS parent, l.t_created AS t").to_pylist()
        started = [(r["t"], r["parent"]) for r in levels if r["parent"] in detected]
        if started:
            self._load_inspection(max(started)[1])

    def _load_inspection(self, target: str) -> None:
        store = self._store
        self._clear_inspection()
        self._inspecting = target
        levels = store.query(
            "MATCH (l:Level) WHERE l.parent = $p RETURN l.id AS id, l.level_index AS i, "
            "l.t_removed AS removed", {"p": target}).to_pylist()
        self._next_level_index = 1 + max((r["i"] for r in levels), default=-1)
        alive = sorted((r["i"], r["id"]) for r in levels if r["removed"] is None)
        self._levels = dict(alive)
        if not alive:
            return
        index, level_id = alive[-1]
        poses = store.query(
            "MATCH (p:Pose) WHERE p.parent = $l RETURN p.id AS id, p.pose_index AS i, "
            "p.t_removed AS removed", {"l": level_id}).to_pylist()
        live = [pid for _, pid in sorted((r["i"], r["id"]) for r in poses if r["removed"] is None)]
        first, last = (live[0], live[-1]) if live else (None, None)
        closed = False
        if first is not None and last != first:
            closed = any({u, v} == {level_id, last} for u, v, _, _ in
                         store.local_graph(Layer.POSE, level_id).edges())
        self._level = _LevelState(
            level_id, index, open_=not closed, poses=len(live), first_pose=first, last_pose=last,
            next_pose_index=1 + max((r["i"] for r in poses), default=-1),
        )

    def _clear_inspection(self) -> None:
        self._inspecting = None
        self._levels = {}
        self._next_level_index = 0
        self._level = None


def _records(values: Iterable[Any], kind: type[Any], where: str) -> list[Any]:
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ValidationError(f"{where} must be a sequence of {kind.__name__} records, got "
                              f"{type(values).__name__}")
    out = list(values)
    for i, value in enumerate(out):
        if not isinstance(value, kind):
            raise ValidationError(f"{where}[{i}] must be a {kind.__name__}, got "
                                  f"{type(value).__name__}")
    return out


def _quality_key(info: _TargetInfo) -> tuple[float, float, float, str]:
    """Sort key, best first: higher confidence, larger mask area fraction, earlier."""
    return (-info.confidence, -info.area, info.t_created, info.id)


def _why_better(winner: _TargetInfo, loser: _TargetInfo) -> str:
    if winner.confidence > loser.confidence:
        return (f"higher confidence ({winner.confidence:.3g} > {loser.confidence:.3g})"
                + (" and a larger mask area" if winner.area > loser.area else
                   " though a smaller mask area" if winner.area < loser.area else ""))
    if winner.area > loser.area:
        return f"equal confidence ({winner.confidence:.3g}) and a larger mask area"
    return "equal confidence and mask area and was registered earlier"
