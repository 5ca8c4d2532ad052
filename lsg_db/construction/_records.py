"""The construction's records: what goes in (perception), what comes out (rule outcomes).

Input records are validated on construction (a bad field raises
:class:`~lsg_db.ValidationError` naming the record and field): :class:`Detection` (a target
segmented in a frame), :class:`PartObservation` (a part segmented in a view pose's image) and
:class:`UtilityWeights`. Result records are what :class:`~lsg_db.LSGConstructor` returns:
:class:`Registration`, :class:`TraversalEdge`, :class:`PruneDecision` (with its
:class:`PruneRule`), :class:`Candidate`, :class:`ViewPose`, :class:`Inspection` and the
:class:`ConstructionState` snapshot. All are frozen; none touches the store.
:data:`EventSource` is what the writing calls' ``events`` option takes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, TypeAlias, TypeVar

from .._errors import ValidationError
from .._events import MissionEvent
from .._model import Vec3
from .._transaction import Transaction
from .._validate import (
    ImageInput,
    as_count,
    as_image,
    as_label,
    as_number,
    as_unit_interval,
    as_vector,
)
from ._geometry import Ring

__all__ = [
    "Candidate",
    "ConstructionState",
    "Detection",
    "EventSource",
    "Inspection",
    "PartObservation",
    "PruneDecision",
    "PruneRule",
    "Registration",
    "TraversalEdge",
    "UtilityWeights",
    "ViewPose",
    "as_records",
    "event_records",
]

R = TypeVar("R")

#: Mission events a writing call adds to its own transaction: the events themselves, or a
#: function of the call's result (known before the commit) that returns them.
EventSource: TypeAlias = Iterable[MissionEvent] | Callable[[R], Iterable[MissionEvent]]


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


def _image_size(record: str, value: Any) -> tuple[int, int]:
    try:
        w, h = value
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"must be (width, height), got {value!r}", record=record,
                              field="image_size") from exc
    return (as_count(w, field="image_size", record=record, positive=True),
            as_count(h, field="image_size", record=record, positive=True))


# ----------------------------------------------------------------------------- input records
@dataclass(frozen=True, slots=True)
class Detection:
    """One instance of a target class segmented in one frame.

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
        _set(self, "cls", as_label(self.cls, record=r, field="cls"))
        _set(self, "position", as_vector(self.position, 3, field="position", record=r))
        _set(self, "confidence", as_unit_interval(self.confidence, field="confidence", record=r))
        _set(self, "mask_area", as_count(self.mask_area, field="mask_area", record=r))
        size = _image_size(r, self.image_size)
        _set(self, "image_size", size)
        if self.mask_area > size[0] * size[1]:
            raise ValidationError(f"{self.mask_area} pixels exceed the {size[0]}x{size[1]} image",
                                  record=r, field="mask_area")
        _set(self, "image", as_image(self.image, record=r))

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
        _set(self, "cls", as_label(self.cls, record=r, field="cls"))
        _set(self, "position", as_vector(self.position, 3, field="position", record=r))
        _set(self, "confidence", as_unit_interval(self.confidence, field="confidence", record=r))
        _set(self, "mask_area", as_count(self.mask_area, field="mask_area", record=r))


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
            w = as_number(getattr(self, name), field=name, record="UtilityWeights")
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
    """What :meth:`~lsg_db.LSGConstructor.register_detections` did with each detection.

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
    """Where a mission's construction stands (what :class:`~lsg_db.LSGConstructor` reads back
    from the store on creation).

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


def as_records(values: Iterable[Any], kind: type[R], where: str) -> list[R]:
    """``values`` as a list, each checked to be a ``kind`` record (``where`` names them in the
    error: ``detections[2] must be a Detection, got tuple``)."""
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ValidationError(f"{where} must be a sequence of {kind.__name__} records, got "
                              f"{type(values).__name__}")
    out = list(values)
    for i, value in enumerate(out):
        if not isinstance(value, kind):
            raise ValidationError(f"{where}[{i}] must be a {kind.__name__}, got "
                                  f"{type(value).__name__}")
    return out


def event_records(events: EventSource[R], result: R) -> list[MissionEvent]:
    """The events of ``events`` for a call that returns ``result``, checked to be
    :class:`~lsg_db.MissionEvent` records."""
    values = events(result) if callable(events) else events
    return as_records(values, MissionEvent, "events")


def add_events(tx: Transaction, events: EventSource[R], result: R) -> None:
    """Add the events of ``events`` for ``result`` to the call's transaction ``tx``."""
    for event in event_records(events, result):
        tx.add(event)
