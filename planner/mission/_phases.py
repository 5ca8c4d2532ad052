"""The phases of the FLIE mission loop and the loop's own state (what a resume restores)."""

from __future__ import annotations

import copy
import json
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any

__all__ = ["LoopState", "Phase"]


class Phase(StrEnum):
    """The seven phases of a mission, plus ``done``."""

    EXPLORE_360 = "explore_360"
    PRUNE_AND_RANK = "prune_and_rank"
    TRAVEL = "travel"
    INSPECT = "inspect"
    EXPLORE_LOCAL = "explore_local"
    RETURN_TO_BASE = "return_to_base"
    OPERATOR = "operator"
    DONE = "done"


@dataclass
class LoopState:
    """Where the loop is: everything besides the store that the next step depends on.

    ``pending`` holds the mission events of steps that wrote nothing (a phase change, a
    travel's planning calls); they are written with the next commit.

    Each step of the loop is a deterministic function of this state, the store's committed
    graph and the scenario; a checkpoint of it is written before every commit.
    """

    phase: Phase = Phase.EXPLORE_360
    sub: str = ""
    steps: int = 0
    frames: int = 0
    scans: int = 0
    scan0: int = 0
    pose: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    clock: float = 0.0
    idle: float = 0.0
    t_last: float = 0.0
    camera_z: float = 0.0
    heading: int = 0
    start_yaw: float = 0.0
    target: str | None = None
    centre: list[float] | None = None
    top: float = 0.0
    heights: list[float] = field(default_factory=list)
    level: int = 0
    level_poses: int = 0
    first_xy: list[float] | None = None
    swept: float = 0.0
    stations: list[list[float]] = field(default_factory=list)
    station: int = 0
    operator_index: int = 0
    given_up: list[dict[str, Any]] = field(default_factory=list)
    travels: list[dict[str, Any]] = field(default_factory=list)
    queries: list[dict[str, Any]] = field(default_factory=list)
    notes: list[dict[str, Any]] = field(default_factory=list)
    pending: list[dict[str, Any]] = field(default_factory=list)

    def copy(self) -> LoopState:
        """A deep copy."""
        return copy.deepcopy(self)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON values."""
        out = asdict(self)
        out["phase"] = self.phase.value
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> LoopState:
        """Read back :meth:`to_json`."""
        values = dict(data)
        values["phase"] = Phase(values["phase"])
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in values.items() if k in known})

    def dumps(self) -> str:
        return json.dumps(self.to_json(), sort_keys=True)
