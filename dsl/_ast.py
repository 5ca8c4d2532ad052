"""The abstract syntax of the operator query language: typed, frozen dataclasses.

Every node keeps its :class:`Span` in the statement's text (for carets and highlighting), but
spans take no part in equality, so ``parse("visit car-1") == Visit(Ref(Name("car-1")))``.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as _field
from enum import Enum
from typing import TypeAlias

from lsg_db import Layer

__all__ = [
    "NO_SPAN",
    "And",
    "Base",
    "Comparator",
    "Comparison",
    "Condition",
    "CountNodes",
    "Cypher",
    "Distance",
    "Field",
    "GoTo",
    "Inspect",
    "ListNodes",
    "Membership",
    "Name",
    "Navigation",
    "Nearest",
    "Node",
    "Not",
    "Or",
    "Origin",
    "Path",
    "PathTo",
    "Question",
    "Ref",
    "ReturnToBase",
    "Robot",
    "Show",
    "Span",
    "Statement",
    "Value",
    "Visit",
]


@dataclass(frozen=True, slots=True)
class Span:
    """Where a piece of syntax is in the statement's text.

    ``start`` and ``end`` are 0-based character offsets (``end`` exclusive); ``line`` and
    ``column`` are 1-based and locate ``start``.
    """

    start: int
    end: int
    line: int = 1
    column: int = 1

    def to(self, other: Span) -> Span:
        """The span from the start of this one to the end of ``other``."""
        return Span(self.start, max(self.end, other.end), self.line, self.column)


#: The span of syntax built in code rather than parsed.
NO_SPAN = Span(0, 0)


# ----------------------------------------------------------------------------- references
@dataclass(frozen=True, slots=True)
class Name:
    """A label as written: ``front-bumper-1``, ``Level-0``, ``car-1``, ``Target-D-car-0``, or a
    quoted label (``"my label"``, quotes removed)."""

    text: str
    quoted: bool = _field(default=False, compare=False)
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Path:
    """A path of labels from a target down: ``car-1/Level-0/front-bumper-1`` (target, level,
    then a pose or a feature) or a node id ``car-1/Level-0/pose-3/front-bumper-1``."""

    parts: tuple[Name, ...]
    span: Span = _field(default=NO_SPAN, compare=False)

    @property
    def text(self) -> str:
        return "/".join(p.text for p in self.parts)


@dataclass(frozen=True, slots=True)
class Base:
    """``base``: the mission's start, the agent node."""

    span: Span = _field(default=NO_SPAN, compare=False)


#: One node reference, before ``in``/``of`` qualify it.
Node: TypeAlias = Name | Path | Base


@dataclass(frozen=True, slots=True)
class Ref:
    """``subject [in <level>] [of <target>]``: a reference to one node of the LSG."""

    subject: Node
    level: Node | None = None
    target: Node | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Robot:
    """``robot``: the robot's current position (the origin of ``to robot``)."""

    span: Span = _field(default=NO_SPAN, compare=False)


#: What a distance is measured from.
Origin: TypeAlias = Ref | Robot


# ----------------------------------------------------------------------------- filters
class Field(Enum):
    """A property a ``where`` filter compares."""

    CLASS = "class"
    STATUS = "status"
    CONFIDENCE = "confidence"
    AREA = "area"
    LABEL = "label"
    UTILITY = "utility"


class Comparator(Enum):
    EQ = "="
    NE = "!="
    LT = "<"
    LE = "<="
    GT = ">"
    GE = ">="


#: A value in a filter: a number or a (class, status, label) name.
Value: TypeAlias = float | Name


@dataclass(frozen=True, slots=True)
class Comparison:
    """``<field> <op> <value>``, e.g. ``confidence > 0.8`` or ``class = door``."""

    field: Field
    op: Comparator
    value: Value
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Membership:
    """``<field> in (<value>, ...)``."""

    field: Field
    values: tuple[Value, ...]
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Distance:
    """``distance [to <ref>|to robot] <op> <metres>``; no origin means the robot."""

    origin: Origin | None
    op: Comparator
    value: float
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class And:
    terms: tuple[Condition, ...]
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Or:
    terms: tuple[Condition, ...]
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Not:
    term: Condition
    span: Span = _field(default=NO_SPAN, compare=False)


Condition: TypeAlias = Comparison | Membership | Distance | And | Or | Not


# ----------------------------------------------------------------------------- statements
@dataclass(frozen=True, slots=True)
class Visit:
    """``visit <ref>``: go to the terminal nodes the reference names (the paper's query)."""

    ref: Ref
    as_of: float | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class GoTo:
    """``go to <ref>``."""

    ref: Ref
    as_of: float | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Inspect:
    """``inspect <target>``."""

    ref: Ref
    as_of: float | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class ReturnToBase:
    """``return to base``."""

    as_of: float | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class ListNodes:
    """``list targets|levels|poses|features [of|in <ref>] [where …] [limit n]``."""

    layer: Layer
    scope: Ref | None = None
    where: Condition | None = None
    limit: int | None = None
    as_of: float | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class CountNodes:
    """``count targets|levels|poses|features [of|in <ref>] [where …]``."""

    layer: Layer
    scope: Ref | None = None
    where: Condition | None = None
    as_of: float | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Show:
    """``show <ref>``: the node's properties."""

    ref: Ref
    as_of: float | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class PathTo:
    """``path to <ref>``: plan the route to the reference's terminal nodes without moving."""

    ref: Ref
    as_of: float | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Nearest:
    """``nearest <class> [to <ref>|to robot] [where …]``: the closest target or feature of a
    class (no origin means the robot)."""

    cls: Name
    origin: Origin | None = None
    where: Condition | None = None
    as_of: float | None = None
    span: Span = _field(default=NO_SPAN, compare=False)


@dataclass(frozen=True, slots=True)
class Cypher:
    """``cypher <text>``: Cypher passed through to the engine (read-only unless writable)."""

    text: str
    span: Span = _field(default=NO_SPAN, compare=False)
    #: Where ``text`` itself starts in the statement (for errors inside the Cypher).
    text_span: Span = _field(default=NO_SPAN, compare=False)


Navigation: TypeAlias = Visit | GoTo | Inspect | ReturnToBase
Question: TypeAlias = ListNodes | CountNodes | Show | PathTo | Nearest
Statement: TypeAlias = Navigation | Question | Cypher
