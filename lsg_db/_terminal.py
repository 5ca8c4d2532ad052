"""Terminal nodes: where a route ends, as the query language resolves it and the planner
takes it.

One type for the whole system: :func:`dsl.Resolver.resolve` returns it, :func:`planner.plan_route`
takes it, :class:`planner.Route` carries it (``dsl.Terminal``, ``planner.Terminal`` and
``lsg_db.Terminal`` are this one class).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ._errors import ValidationError
from ._model import Layer

__all__ = ["Terminal"]


@dataclass(frozen=True, slots=True)
class Terminal:
    """Where to go: a target, optionally one of its levels, one of that level's view poses, and
    the feature that named the pose.

    Attributes
    ----------
    target
        A target's id, or None for the base: the mission's start, the pose of its agent node
        (:attr:`lsg_db.LSGView.agent`). :meth:`base` makes one.
    level, pose
        Ids of a level of ``target`` and a view pose (of ``level`` when given), or None where the
        terminal stops above them. A pose without its level is allowed; the planner reads the
        level from the graph.
    feature
        The feature a semantic query named (``visit front-bumper-1 …``); its pose, the pose it
        was observed from, is the terminal pose, so a feature needs its pose.

    Raises
    ------
    ValidationError
        An id is not a non-empty string, the base has a level, pose or feature, or a feature
        comes without its pose.

    Examples
    --------
    >>> Terminal("car-1", "car-1/Level-0", "car-1/Level-0/pose-10").layer
    <Layer.POSE: 'pose'>
    >>> Terminal.base().is_base, Terminal.base().node
    (True, None)
    """

    target: str | None
    level: str | None = None
    pose: str | None = None
    feature: str | None = None

    def __post_init__(self) -> None:
        for name in ("target", "level", "pose", "feature"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value):
                raise ValidationError(
                    f"a terminal's {name} is a node id (a non-empty string) or None, "
                    f"got {value!r}")
        if self.target is None and (self.level or self.pose or self.feature):
            raise ValidationError(
                "the base has no levels, poses or features, got "
                f"level={self.level!r}, pose={self.pose!r}, feature={self.feature!r}")
        if self.feature is not None and self.pose is None:
            raise ValidationError(
                f"feature {self.feature!r} needs its pose (the pose it was observed from)")

    @classmethod
    def base(cls) -> Terminal:
        """The mission's base (the agent's pose)."""
        return cls(None)

    @property
    def is_base(self) -> bool:
        return self.target is None

    @property
    def node(self) -> str | None:
        """Id of the most specific node named; None for the base (whose node is the agent)."""
        return self.feature or self.pose or self.level or self.target

    @property
    def layer(self) -> Layer:
        """Layer of :attr:`node` (the base counts to the Target layer, as the agent does)."""
        if self.feature:
            return Layer.FEATURE
        if self.pose:
            return Layer.POSE
        if self.level:
            return Layer.LEVEL
        return Layer.TARGET

    def to_json(self, *, agent: str | None = None) -> dict[str, Any]:
        """``{"target", "level", "pose", "feature"}``; the base's target is written as
        ``agent`` (the mission's agent id) when given, else as null."""
        return {"target": agent if self.target is None else self.target, "level": self.level,
                "pose": self.pose, "feature": self.feature}
