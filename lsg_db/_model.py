"""Layers, statuses and the typed records a mission is written with.

Records are frozen dataclasses that validate themselves on construction with the rules of
``lsg_db._validate``: a record that exists is well formed (shapes, finite numbers, unit
quaternions, ranges). What needs the mission to check
(known parent, unique label, allowed status change) is checked by the transaction before anything
is written.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, ClassVar, TypeAlias

from ._errors import ValidationError
from ._validate import (
    ImageInput,
    as_count,
    as_image,
    as_label,
    as_mission_path,
    as_node_id,
    as_number,
    as_pose_tuple,
    as_unit_interval,
    as_vector,
)

__all__ = [
    "AGENT_TABLE",
    "MESHES_DIR",
    "Agent",
    "Edge",
    "EdgeKind",
    "Feature",
    "FeatureEdge",
    "ImageInput",
    "Layer",
    "Level",
    "LevelEdge",
    "Node",
    "NodeRecord",
    "Pose",
    "PoseEdge",
    "Status",
    "Target",
    "TargetEdge",
    "check_mesh_path",
]

Vec3: TypeAlias = tuple[float, float, float]
Pose7: TypeAlias = tuple[float, float, float, float, float, float, float]

AGENT_TABLE = "Agent"

#: The folder of a mission that holds its targets' mesh files.
MESHES_DIR = "meshes"
_MAX_MESH_PATH = 1024


def check_mesh_path(value: object, *, record: str | None = None, field: str = "mesh") -> str:
    """A mesh path as a target stores it: ``meshes/<name>.ply``, relative, POSIX separators.

    The rules of image paths (``lsg_db._images.check_image_path``), for the ``meshes/``
    folder: refused are anything not a string, an absolute path, a ``..``, ``.`` or empty
    part, a backslash, a control character, a path not under ``meshes/``, not ending in
    ``.ply`` or longer than 1,024 characters.

    Examples
    --------
    >>> check_mesh_path("meshes/car-0.ply")
    'meshes/car-0.ply'
    >>> check_mesh_path("meshes/../../etc/passwd.ply", record="car-0")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    lsg_db._errors.ValidationError: car-0.mesh: must be a path inside the mission's meshes/ ...
    """
    return as_mission_path(value, folder=MESHES_DIR, suffix=".ply", max_length=_MAX_MESH_PATH,
                           record=record, field=field)


class Layer(Enum):
    """The four layers of an LSG, top to bottom.

    Each layer's local graphs are nested in nodes of the table named by :attr:`parent_table`.
    """

    TARGET = "target"
    LEVEL = "level"
    POSE = "pose"
    FEATURE = "feature"

    @property
    def table(self) -> str:
        """Node table of the layer's own nodes (``"Target"`` ...)."""
        return self.value.capitalize()

    @property
    def edge_table(self) -> str:
        """Relationship table of the layer's edges (``"TARGET_EDGE"`` ...)."""
        return f"{self.value.upper()}_EDGE"

    @property
    def parent_table(self) -> str:
        """Node table of the parents (frontier nodes) of the layer's local graphs."""
        return _PARENT_TABLE[self]

    @property
    def depth(self) -> int:
        """0 for Target ... 3 for Feature."""
        return _LAYERS.index(self)

    @property
    def below(self) -> Layer | None:
        """The layer whose local graphs nest in this layer's nodes."""
        i = self.depth + 1
        return _LAYERS[i] if i < len(_LAYERS) else None

    @classmethod
    def of_table(cls, table: str) -> Layer:
        """The layer whose own nodes live in ``table``; the Agent belongs to the Target layer."""
        if table == AGENT_TABLE:
            return cls.TARGET
        for layer in cls:
            if layer.table == table:
                return layer
        raise ValueError(f"no layer has node table {table!r}")


_LAYERS = (Layer.TARGET, Layer.LEVEL, Layer.POSE, Layer.FEATURE)
_PARENT_TABLE = {
    Layer.TARGET: AGENT_TABLE,
    Layer.LEVEL: "Target",
    Layer.POSE: "Level",
    Layer.FEATURE: "Pose",
}


class Status(Enum):
    """Status of a target: registered, inspected, or pruned (tombstoned)."""

    DETECTED = "detected"
    INSPECTED = "inspected"
    PRUNED = "pruned"

    @property
    def letter(self) -> str:
        """The paper's display letter: ``Target-D-car-0`` / ``Target-I-car-0``."""
        return {"detected": "D", "inspected": "I", "pruned": "P"}[self.value]


#: Status changes the LSG rules allow: a detection is inspected or pruned;
#: an inspected target is final.
ALLOWED_TRANSITIONS: Mapping[Status, frozenset[Status]] = {
    Status.DETECTED: frozenset({Status.INSPECTED, Status.PRUNED}),
    Status.INSPECTED: frozenset(),
    Status.PRUNED: frozenset(),
}


class EdgeKind(Enum):
    """Kind of an intra-layer edge. Symbolic edges carry no weight; the others carry metres."""

    SYMBOLIC = "symbolic"
    WEIGHTED = "weighted"
    TRAVERSAL = "traversal"


# The value rules live in ._validate; these keep the records' calls short.
def _label(record: str, value: object, name: str = "label") -> str:
    return as_label(value, record=record, field=name)


def _vector(record: str, name: str, value: object, n: int) -> tuple[float, ...]:
    return as_vector(value, n, field=name, record=record)


def _pose(record: str, name: str, value: object) -> Pose7:
    return as_pose_tuple(value, what=name, record=record)


def _unit_interval(record: str, name: str, value: object) -> float:
    return as_unit_interval(value, field=name, record=record)


def _number(record: str, name: str, value: object) -> float:
    return as_number(value, field=name, record=record)


def _count(record: str, name: str, value: object, *, positive: bool = False) -> int:
    return as_count(value, field=name, record=record, positive=positive)


def _image(record: str, value: object) -> ImageInput:
    return as_image(value, record=record)


def _path(record: str, value: object) -> str:
    return as_node_id(value, record=record)


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True, slots=True)
class Agent:
    """The mission's robot: parent node of the Target graph.

    Parameters
    ----------
    pose
        Start pose (x, y, z, qx, qy, qz, qw) in the world frame; the base the robot returns to.
    label
        Also the agent's id.
    """

    pose: Pose7 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    label: str = "agent"

    table: ClassVar[str] = AGENT_TABLE

    def __post_init__(self) -> None:
        _set(self, "label", _label("Agent", self.label))
        _set(self, "pose", _pose("Agent", "pose", self.pose))

    @property
    def position(self) -> Vec3:
        return (self.pose[0], self.pose[1], self.pose[2])

    def node_id(self) -> str:
        return self.label


@dataclass(frozen=True, slots=True)
class Target:
    """A semantic target (car, truck, house) registered from a detection.

    Parameters
    ----------
    label
        ``<class>-<index per class>``, e.g. ``car-0``; also the target's id.
    cls
        Semantic class (``car``); stored as the ``class`` property.
    position
        3-D position estimate in the world frame, metres.
    confidence
        Detector confidence in [0, 1].
    mask_area
        Pixels in the detection's segmentation mask.
    image_size
        ``(width, height)`` of the frame the detection came from, pixels.
    image
        RGB image of the detection (uint8 array) or a path to an image file, or None.
    utility
        Utility at registration (the ranking of docs/architecture.md), if computed.
    parent
        Id of the agent; None means the mission's agent.
    mesh
        Path of the target's mesh file relative to the mission (``meshes/<id>.ply``,
        :func:`check_mesh_path`), or None (a target is named its mesh once inspected).
    """

    label: str
    cls: str
    position: Vec3
    confidence: float
    mask_area: int
    image_size: tuple[int, int]
    image: ImageInput = field(default=None, compare=False, repr=False)
    utility: float | None = None
    parent: str | None = None
    mesh: str | None = None

    table: ClassVar[str] = "Target"
    #: Column -> attribute, where the stored column is named otherwise than the field.
    column_fields: ClassVar[Mapping[str, str]] = {"class": "cls"}

    def __post_init__(self) -> None:
        r = "Target"
        _set(self, "label", _label(r, self.label))
        _set(self, "cls", _label(r, self.cls, "cls"))
        _set(self, "position", _vector(r, "position", self.position, 3))
        _set(self, "confidence", _unit_interval(r, "confidence", self.confidence))
        _set(self, "mask_area", _count(r, "mask_area", self.mask_area))
        try:
            w, h = self.image_size
        except (TypeError, ValueError) as exc:
            raise ValidationError(
                f"must be (width, height), got {self.image_size!r}", record=r, field="image_size"
            ) from exc
        size = (_count(r, "image_size", w, positive=True),
                _count(r, "image_size", h, positive=True))
        _set(self, "image_size", size)
        if self.mask_area > size[0] * size[1]:
            raise ValidationError(
                f"{self.mask_area} pixels exceed the {size[0]}x{size[1]} image",
                record=r,
                field="mask_area",
            )
        if self.utility is not None:
            _set(self, "utility", _number(r, "utility", self.utility))
        _set(self, "image", _image(r, self.image))
        if self.parent is not None:
            _set(self, "parent", _label(r, self.parent, "parent"))
        if self.mesh is not None:
            check_mesh_path(self.mesh, record=r)

    @property
    def image_width(self) -> int:
        return self.image_size[0]

    @property
    def image_height(self) -> int:
        return self.image_size[1]

    def node_id(self) -> str:
        return self.label


@dataclass(frozen=True, slots=True)
class Level:
    """A level of inspection of a target (its local graph nests in the target).

    ``position`` is the level's 3-D position; its z is the height the level was inspected at.
    """

    parent: str
    index: int
    position: Vec3
    label: str | None = None

    table: ClassVar[str] = "Level"
    column_fields: ClassVar[Mapping[str, str]] = {"level_index": "index"}

    def __post_init__(self) -> None:
        r = "Level"
        _set(self, "parent", _path(r, self.parent))
        _set(self, "index", _count(r, "index", self.index))
        _set(self, "position", _vector(r, "position", self.position, 3))
        label = self.label if self.label is not None else f"Level-{self.index}"
        _set(self, "label", _label(r, label))

    def node_id(self) -> str:
        return f"{self.parent}/{self.label}"


@dataclass(frozen=True, slots=True)
class Pose:
    """A view pose of a level (its local graph nests in the level).

    ``pose`` is x, y, z, qx, qy, qz, qw in the world frame; ``index`` its order in the level.
    """

    parent: str
    index: int
    pose: Pose7
    image: ImageInput = field(default=None, compare=False, repr=False)
    label: str | None = None

    table: ClassVar[str] = "Pose"
    column_fields: ClassVar[Mapping[str, str]] = {"pose_index": "index"}

    def __post_init__(self) -> None:
        r = "Pose"
        _set(self, "parent", _path(r, self.parent))
        _set(self, "index", _count(r, "index", self.index))
        _set(self, "pose", _pose(r, "pose", self.pose))
        _set(self, "image", _image(r, self.image))
        label = self.label if self.label is not None else f"pose-{self.index}"
        _set(self, "label", _label(r, label))

    @property
    def position(self) -> Vec3:
        return (self.pose[0], self.pose[1], self.pose[2])

    def node_id(self) -> str:
        return f"{self.parent}/{self.label}"


@dataclass(frozen=True, slots=True)
class Feature:
    """A semantic feature (part) observed from a pose (its parent).

    ``label`` is ``<part>-<k>``, k counting that part's observations within (target, level).
    """

    parent: str
    label: str
    cls: str
    position: Vec3
    confidence: float
    mask_area: int

    table: ClassVar[str] = "Feature"
    column_fields: ClassVar[Mapping[str, str]] = {"class": "cls"}

    def __post_init__(self) -> None:
        r = "Feature"
        _set(self, "parent", _path(r, self.parent))
        _set(self, "label", _label(r, self.label))
        _set(self, "cls", _label(r, self.cls, "cls"))
        _set(self, "position", _vector(r, "position", self.position, 3))
        _set(self, "confidence", _unit_interval(r, "confidence", self.confidence))
        _set(self, "mask_area", _count(r, "mask_area", self.mask_area))

    def node_id(self) -> str:
        return f"{self.parent}/{self.label}"


NodeRecord: TypeAlias = Agent | Target | Level | Pose | Feature


@dataclass(frozen=True, slots=True)
class Edge:
    """An intra-layer edge between nodes ``u`` and ``v`` of one local graph.

    ``u`` may be the local graph's parent (frontier node). A symbolic edge has no weight; a
    weighted or traversal edge given ``weight=None`` gets the Euclidean distance of its ends.
    Use the layer's subclass: :class:`TargetEdge`, :class:`LevelEdge`, :class:`PoseEdge`,
    :class:`FeatureEdge`.
    """

    u: str
    v: str
    kind: EdgeKind = EdgeKind.WEIGHTED
    weight: float | None = None

    layer: ClassVar[Layer]

    def __post_init__(self) -> None:
        r = type(self).__name__
        if type(self) is Edge:
            raise ValidationError("use TargetEdge, LevelEdge, PoseEdge or FeatureEdge", record=r)
        _set(self, "u", _path(r, self.u) if "/" in str(self.u) else _label(r, self.u, "u"))
        _set(self, "v", _path(r, self.v) if "/" in str(self.v) else _label(r, self.v, "v"))
        if self.u == self.v:
            raise ValidationError(f"an edge needs two nodes, got {self.u!r} twice", record=r)
        try:
            kind = EdgeKind(self.kind)
        except ValueError as exc:
            raise ValidationError(
                f"must be one of {[k.value for k in EdgeKind]}, got {self.kind!r}",
                record=r,
                field="kind",
            ) from exc
        _set(self, "kind", kind)
        if kind is EdgeKind.SYMBOLIC and self.weight is not None:
            raise ValidationError("a symbolic edge carries no weight", record=r, field="weight")
        if self.weight is not None:
            w = _number(r, "weight", self.weight)
            if w < 0:
                raise ValidationError(f"must be non-negative, got {w}", record=r, field="weight")
            _set(self, "weight", w)


@dataclass(frozen=True, slots=True)
class TargetEdge(Edge):
    """Edge of the Target graph: agent–target (symbolic) or target–target (traversal)."""

    layer: ClassVar[Layer] = Layer.TARGET


@dataclass(frozen=True, slots=True)
class LevelEdge(Edge):
    """Edge of a Level graph: target–level (symbolic) or level–level (weighted)."""

    layer: ClassVar[Layer] = Layer.LEVEL


@dataclass(frozen=True, slots=True)
class PoseEdge(Edge):
    """Edge of a Pose graph: level–first/last pose and pose–pose (weighted)."""

    layer: ClassVar[Layer] = Layer.POSE


@dataclass(frozen=True, slots=True)
class FeatureEdge(Edge):
    """Edge of a Feature graph: pose–feature (symbolic)."""

    layer: ClassVar[Layer] = Layer.FEATURE


EDGE_TYPES: Mapping[Layer, type[Edge]] = {
    Layer.TARGET: TargetEdge,
    Layer.LEVEL: LevelEdge,
    Layer.POSE: PoseEdge,
    Layer.FEATURE: FeatureEdge,
}


@dataclass(frozen=True, slots=True)
class Node:
    """A node as stored: its id, table, place in the LSG, lifetime and properties.

    ``properties`` holds every column of the node's table by its Cypher name.
    """

    id: str
    table: str
    label: str
    parent: str | None
    t_created: float
    t_removed: float | None
    properties: Mapping[str, Any]

    @property
    def layer(self) -> Layer:
        return Layer.of_table(self.table)

    @property
    def alive(self) -> bool:
        return self.t_removed is None

    @property
    def status(self) -> Status | None:
        value = self.properties.get("status")
        return Status(value) if value is not None else None

    @property
    def display_label(self) -> str:
        """The paper's display label: ``Target-I-car-0`` for targets, the label otherwise."""
        status = self.status
        return f"Target-{status.letter}-{self.label}" if status is not None else self.label
