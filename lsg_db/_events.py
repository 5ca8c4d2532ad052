"""Mission events: what the mission loop did and why, stored beside the graph change it explains.

An event is a :class:`MissionEvent` record added to a transaction with ``tx.add(event)``: it is
written in the same database transaction as the nodes, edges and status changes of that frame,
so the log and the graph never disagree (a crash keeps both or neither). Its time is the
transaction's ``t``; its id is ``event-<n>`` with ``n`` counting the mission's events from 0
(zero-padded so that id order is creation order), recovered from the database on open.

Read them with ``store.events(phase=..., kind=...)`` (or ``store.at(t).events()`` for the log up
to a time): an Arrow table ordered by (t, id) with columns ``id``, ``t``, ``phase``, ``kind``,
``target`` and ``detail`` (the detail mapping as a JSON string).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import KW_ONLY, dataclass, field
from enum import Enum
from typing import Any, ClassVar

import pyarrow as pa

from ._errors import ValidationError
from ._validate import as_node_id

__all__ = [
    "EVENT_TABLE", "EventLog", "MissionEvent", "Phase", "event_id", "event_number",
    "validate_events",
]

EVENT_TABLE = "MissionEvent"
_ID = re.compile(r"^event-(\d+)$")


class Phase(Enum):
    """Phases of the mission loop (the paper's xFLIE state machine), plus operator queries."""

    EXPLORE_360 = "explore_360"
    PRUNE_AND_RANK = "prune_and_rank"
    TRAVEL = "travel"
    INSPECT = "inspect"
    EXPLORE_LOCAL = "explore_local"
    RETURN_TO_BASE = "return_to_base"
    OPERATOR = "operator"


def event_id(n: int) -> str:
    """The id of a mission's ``n``-th event (from 0): ``event-00000000``."""
    return f"event-{n:08d}"


def event_number(node_id: str) -> int:
    """The ``n`` of an id made by :func:`event_id`; raises ValidationError otherwise."""
    m = _ID.match(node_id)
    if not m:
        raise ValidationError(f"{node_id!r} is not a mission event id (event-<n>)",
                              record=EVENT_TABLE, field="id")
    return int(m.group(1))


@dataclass(frozen=True, slots=True)
class MissionEvent:
    """One thing the mission loop did: a phase change, registration, prune decision, level
    completion, planning call, operator query ...

    Parameters
    ----------
    phase
        The loop's phase when it happened.
    kind
        What happened, a short non-empty name (``"phase"``, ``"register"``, ``"prune"``,
        ``"plan"`` ...).
    target
        Id of the node it concerns, if any (it must exist in the mission or the transaction).
    detail
        JSON-serialisable mapping with the particulars (planner, time, length, reason ...);
        stored as canonical JSON text (:attr:`detail_json`).

    Examples
    --------
    >>> MissionEvent(Phase.TRAVEL, "plan", target="car-1",
    ...              detail={"planner": "hp", "length_m": 12.5}).detail_json
    '{"length_m": 12.5, "planner": "hp"}'
    """

    phase: Phase
    kind: str
    _: KW_ONLY
    target: str | None = None
    detail: Mapping[str, Any] | None = field(default=None, compare=False, hash=False)
    detail_json: str | None = field(init=False, default=None, repr=False)

    table: ClassVar[str] = EVENT_TABLE
    column_fields: ClassVar[Mapping[str, str]] = {"detail": "detail_json"}

    def __post_init__(self) -> None:
        r = EVENT_TABLE
        try:
            phase = Phase(self.phase)
        except ValueError as exc:
            raise ValidationError(
                f"must be one of {[p.value for p in Phase]}, got {self.phase!r}",
                record=r, field="phase",
            ) from exc
        object.__setattr__(self, "phase", phase)
        kind = self.kind
        if not isinstance(kind, str) or not kind.strip() or kind != kind.strip():
            raise ValidationError(
                f"must be a non-empty string without surrounding spaces, got {self.kind!r}",
                record=r, field="kind",
            )
        if self.target is not None:
            as_node_id(self.target, record=r, field="target")
        if self.detail is not None:
            if not isinstance(self.detail, Mapping):
                raise ValidationError(
                    f"must be a mapping or None, got {type(self.detail).__name__}",
                    record=r, field="detail",
                )
            try:
                text = json.dumps(dict(self.detail), sort_keys=True, allow_nan=False,
                                  separators=(", ", ": "))
            except (TypeError, ValueError) as exc:
                raise ValidationError(f"must be JSON-serialisable: {exc}", record=r,
                                      field="detail") from exc
            object.__setattr__(self, "detail_json", text)
            object.__setattr__(self, "detail", json.loads(text))


_ARROW = pa.schema([
    ("id", pa.string()), ("t", pa.float64()), ("phase", pa.string()), ("kind", pa.string()),
    ("target", pa.string()), ("detail", pa.string()),
])


class EventLog:
    """A mission's events in memory, in commit order (which is (t, id) order)."""

    def __init__(self) -> None:
        self.ids: list[str] = []
        self.times: list[float] = []
        self.phases: list[str] = []
        self.kinds: list[str] = []
        self.targets: list[str | None] = []
        self.details: list[str | None] = []

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def next_number(self) -> int:
        """The ``n`` of the next event's id."""
        return event_number(self.ids[-1]) + 1 if self.ids else 0

    def append(self, node_id: str, t: float, event: MissionEvent) -> None:
        self.ids.append(node_id)
        self.times.append(t)
        self.phases.append(event.phase.value)
        self.kinds.append(event.kind)
        self.targets.append(event.target)
        self.details.append(event.detail_json)

    def load(self, data: pa.Table) -> None:
        """Append rows (id, t, phase, kind, target, detail) read from the database or a
        dataset; they are sorted by (t, n) first."""
        rows = sorted(data.select(_ARROW.names).to_pylist(),
                      key=lambda r: (r["t"], event_number(r["id"])))
        if rows and self.ids and (rows[0]["t"], event_number(rows[0]["id"])) < (
            self.times[-1], event_number(self.ids[-1])
        ):
            raise ValidationError("loaded events precede the mission's last event",
                                  record=EVENT_TABLE)
        for r in rows:
            self.ids.append(r["id"])
            self.times.append(float(r["t"]))
            self.phases.append(r["phase"])
            self.kinds.append(r["kind"])
            self.targets.append(r["target"])
            self.details.append(r["detail"])

    def table(self, *, t: float | None = None, phase: Phase | None = None,
              kind: str | None = None) -> pa.Table:
        """The events up to time ``t`` (all if None), of one phase and/or kind, by (t, id)."""
        if phase is not None:
            try:
                phase = Phase(phase)
            except ValueError as exc:
                raise ValidationError(f"unknown phase {phase!r}", record=EVENT_TABLE,
                                      field="phase") from exc
        keep = [
            i for i in range(len(self.ids))
            if (t is None or self.times[i] <= t)
            and (phase is None or self.phases[i] == phase.value)
            and (kind is None or self.kinds[i] == kind)
        ]
        columns: tuple[list[Any], ...] = (self.ids, self.times, self.phases, self.kinds,
                                          self.targets, self.details)
        return pa.Table.from_arrays(
            [pa.array([col[i] for i in keep], f.type) for col, f in zip(columns, _ARROW,
                                                                          strict=True)],
            schema=_ARROW,
        )


def validate_events(data: pa.Table) -> None:
    """Check event rows bound for a bulk load: unique ids of the event-<n> form, known phases,
    non-empty kinds, finite times, detail JSON."""
    ids = data.column("id").to_pylist()
    if len(set(ids)) != len(ids):
        raise ValidationError("event ids must be unique", record=EVENT_TABLE, field="id")
    for i in ids:
        event_number(i)
    phases = {p.value for p in Phase}
    for row in data.select(_ARROW.names).to_pylist():
        if row["phase"] not in phases:
            raise ValidationError(f"unknown phase {row['phase']!r} in {row['id']!r}",
                                  record=EVENT_TABLE, field="phase")
        if not row["kind"]:
            raise ValidationError(f"event {row['id']!r} has no kind", record=EVENT_TABLE,
                                  field="kind")
        if row["t"] is None or not math.isfinite(row["t"]):
            raise ValidationError(f"event {row['id']!r} has no finite time",
                                  record=EVENT_TABLE, field="t")
        if row["detail"] is not None:
            try:
                json.loads(row["detail"])
            except ValueError as exc:
                raise ValidationError(f"detail of {row['id']!r} is not JSON: {exc}",
                                      record=EVENT_TABLE, field="detail") from exc
