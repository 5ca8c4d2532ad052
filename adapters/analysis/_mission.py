"""What the analysis notebooks, ``lsg report`` and ``lsg viz`` read from a mission.

Everything comes from the store's public surface: ``store.timeline()``, ``store.stats()``,
``store.events()``, ``local_graph`` and Cypher through ``store.query``. The functions here
return plain records (frozen dataclasses, Arrow tables); plotting stays in the notebooks.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from lsg_db import Layer, MissionNotFoundError, MissionStore, Phase, Status

__all__ = [
    "DEFAULT_MISSION",
    "MISSION_ENV",
    "MapLayers",
    "PhaseSpan",
    "Trajectory",
    "layer_counts",
    "map_layers",
    "mission_path",
    "open_mission",
    "phase_at",
    "phase_spans",
    "scenario_of",
    "trajectory",
]

MISSION_ENV = "LSG_MISSION"
#: The README's mission (what ``make mission`` writes).
DEFAULT_MISSION = "missions/small-city"

FloatArray = npt.NDArray[np.float64]


def _check_mission_dir(path: Path) -> None:
    if not path.exists():
        raise MissionNotFoundError(f"no mission at {path}: the directory does not exist")
    if not path.is_dir():
        raise MissionNotFoundError(f"{path} is not a mission directory (it is a file)")
    if not (path / "mission.json").is_file():
        raise MissionNotFoundError(
            f"{path} is not a mission directory (no mission.json in it); write one with "
            "`lsg mission run` or `lsg example two-car DIR`")


def mission_path(path: str | os.PathLike[str] | None = None) -> Path:
    """The mission to analyse: ``path``, else ``$LSG_MISSION``, else the README's mission.

    Raises
    ------
    MissionNotFoundError
        The directory does not exist or holds no ``mission.json``.
    """
    chosen = Path(path if path is not None else os.environ.get(MISSION_ENV) or DEFAULT_MISSION)
    if path is None and not os.environ.get(MISSION_ENV) and not chosen.exists():
        raise MissionNotFoundError(
            f"no mission to analyse: ${MISSION_ENV} is not set and the default {chosen} does "
            f"not exist (run `make mission`, or set {MISSION_ENV}=DIR)")
    _check_mission_dir(chosen)
    return chosen


def open_mission(path: str | os.PathLike[str] | None = None, *,
                 engine: str | None = None) -> MissionStore:
    """Open the mission read-only (see :func:`mission_path` for which one)."""
    return MissionStore.open(mission_path(path), read_only=True, engine=engine)


# ----------------------------------------------------------------------------- phases
@dataclass(frozen=True, slots=True)
class PhaseSpan:
    """One stretch of mission time spent in one phase of the loop, ``[start, end)``."""

    phase: Phase
    start: float
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


def phase_spans(store: MissionStore) -> list[PhaseSpan]:
    """The mission's phases in time order, from its event log.

    Where the loop logs its phase changes (events of kind ``phase``, whose phase is the one
    entered), a span runs from one change to the next, the first from mission time 0 in the
    phase of the first event; otherwise each run of events of one phase starts a span. The
    last span ends at the mission's last change. Empty for a mission without events.
    """
    events = store.events()
    times = events.column("t").to_pylist()
    phases = [Phase(p) for p in events.column("phase").to_pylist()]
    kinds = events.column("kind").to_pylist()
    if not times:
        return []
    end = max(store.t_last, *times)
    if "phase" in kinds:
        marks = [(min(0.0, times[0]), phases[0])] + [
            (t, ph) for t, ph, k in zip(times, phases, kinds, strict=True) if k == "phase"]
    else:
        marks = list(zip(times, phases, strict=True))
    spans: list[PhaseSpan] = []
    for t, phase in marks:
        if spans and phase is spans[-1].phase:
            continue
        if spans and t <= spans[-1].start:  # two changes at one instant: the later one wins
            spans.pop()
            if spans and phase is spans[-1].phase:
                continue
        if spans:
            spans[-1] = PhaseSpan(spans[-1].phase, spans[-1].start, t)
        spans.append(PhaseSpan(phase, t, end))
    return spans


def phase_at(spans: list[PhaseSpan], t: FloatArray) -> list[Phase | None]:
    """The phase of each time in ``t`` (None before the first event or without events)."""
    starts = np.asarray([s.start for s in spans])
    out: list[Phase | None] = []
    for value in np.asarray(t, dtype=np.float64):
        i = int(np.searchsorted(starts, value, side="right")) - 1
        out.append(spans[i].phase if i >= 0 else None)
    return out


# ----------------------------------------------------------------------------- trajectory
@dataclass(frozen=True)
class Trajectory:
    """Where the robot was: mission times, 3-D positions and the poses (x y z qx qy qz qw)
    it was known at, in time order; ``view_pose[i]`` names the view pose of row i, if any."""

    t: FloatArray
    poses: FloatArray
    view_pose: tuple[str | None, ...]

    @property
    def positions(self) -> FloatArray:
        return self.poses[:, :3]

    @property
    def length(self) -> float:
        """Metres along the polyline."""
        if len(self.t) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())


def _pose7(value: Any) -> list[float] | None:
    if not isinstance(value, (list, tuple)) or len(value) not in (3, 7):
        return None
    try:
        floats = [float(v) for v in value]
    except (TypeError, ValueError):
        return None
    if not all(math.isfinite(v) for v in floats):
        return None
    return floats if len(floats) == 7 else [*floats, 0.0, 0.0, 0.0, 1.0]


def trajectory(store: MissionStore) -> Trajectory:
    """The robot's trajectory as the mission recorded it.

    The agent's pose at time 0, every view pose (at its creation time), and every mission
    event whose detail carries the robot's pose (``"robot"`` or ``"pose"``: 3 or 7 numbers).
    """
    rows: list[tuple[float, int, list[float], str | None]] = []
    agent = store.query("MATCH (a:Agent) RETURN a.pose AS pose").to_pylist()
    if agent:
        start = _pose7(agent[0]["pose"])
        if start is not None:
            rows.append((0.0, 0, start, None))
    poses = store.query(
        "MATCH (p:Pose) WHERE p.t_removed IS NULL RETURN p.id AS id, p.t_created AS t, "
        "p.pose AS pose ORDER BY p.t_created, p.id").to_pylist()
    for r in poses:
        pose = _pose7(r["pose"])
        if pose is not None:
            rows.append((float(r["t"]), 1, pose, r["id"]))
    events = store.events()
    for t, detail in zip(events.column("t").to_pylist(), events.column("detail").to_pylist(),
                         strict=True):
        if not detail:
            continue
        data = json.loads(detail)
        pose = _pose7(data.get("robot", data.get("pose"))) if isinstance(data, dict) else None
        if pose is not None:
            rows.append((float(t), 2, pose, None))
    rows.sort(key=lambda r: (r[0], r[1]))
    if not rows:
        return Trajectory(np.empty(0), np.empty((0, 7)), ())
    return Trajectory(
        t=np.asarray([r[0] for r in rows], dtype=np.float64),
        poses=np.asarray([r[2] for r in rows], dtype=np.float64),
        view_pose=tuple(r[3] for r in rows),
    )


# ----------------------------------------------------------------------------- map
@dataclass(frozen=True)
class MapLayers:
    """What the top-down map draws, read in bulk from the database.

    ``targets`` rows: id, label, class, status, position, polygon ([x, y] vertices or None),
    ``features`` rows: id, class, position; ``poses``: the view poses' positions.
    """

    targets: tuple[dict[str, Any], ...]
    poses: FloatArray
    features: tuple[dict[str, Any], ...]

    def status_counts(self) -> dict[Status, int]:
        out = {s: 0 for s in Status}
        for t in self.targets:
            out[Status(t["status"])] += 1
        return out


def map_layers(store: MissionStore) -> MapLayers:
    """Targets (pruned ones included, with their status), view poses and features."""
    targets = []
    for r in store.query(
        "MATCH (t:Target) RETURN t.id AS id, t.label AS label, t.class AS class, "
        "t.status AS status, t.position AS position, t.polygon_x AS px, t.polygon_y AS py "
        "ORDER BY t.id").to_pylist():
        px, py = r.pop("px"), r.pop("py")
        r["polygon"] = [[x, y] for x, y in zip(px, py, strict=True)] if px else None
        targets.append(r)
    pose_rows = store.query(
        "MATCH (p:Pose) WHERE p.t_removed IS NULL RETURN p.position AS position "
        "ORDER BY p.id").to_pylist()
    poses = np.asarray([r["position"] for r in pose_rows], dtype=np.float64).reshape(-1, 3)
    features = tuple(store.query(
        "MATCH (f:Feature) WHERE f.t_removed IS NULL RETURN f.id AS id, f.class AS class, "
        "f.position AS position ORDER BY f.id").to_pylist())
    return MapLayers(tuple(targets), poses, features)


def scenario_of(store: MissionStore) -> Any | None:
    """The simulated scenario the mission ran in (a ``sim.Scenario``), or None when the
    mission was not simulated (no scenario, an example, a real robot) or ``sim`` is absent."""
    m = store.manifest
    params = m.params or {}
    if not m.scenario or "example" in params or params.get("robot_backend") == "spot":
        return None
    try:
        import sim
    except ImportError:
        return None
    mission = params.get("mission")
    nested: dict[str, Any] = mission if isinstance(mission, dict) else {}
    seed = params.get("scenario_seed", params.get("seed", nested.get("seed")))
    try:
        return sim.scenario(m.scenario, seed=int(seed) if seed is not None else None)
    except sim.SimError:
        return None


def layer_counts(store: MissionStore) -> dict[Layer, dict[str, int]]:
    """``store.stats()`` as plain numbers per layer (what ``lsg info --json`` prints)."""
    return {layer: {"order": s.order, "order_union": s.order_union, "size": s.size,
                    "local_graphs": s.local_graphs} for layer, s in store.stats().items()}
