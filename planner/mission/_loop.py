"""The FLIE mission loop: explore 360°, prune and rank, travel, inspect, explore locally, return
to base, then the operator's statements; over the ``Robot`` and ``Segmenter`` ports only.

Every step is a deterministic function of the loop state (:class:`LoopState`), the store's
committed graph and the world. A step ends with at most one store transaction; before it
commits, the state before and after it is written to ``loop.json`` in the mission directory, so
an interrupted mission resumes from its last commit (:meth:`MissionLoop.resume`).
"""

from __future__ import annotations

import inspect
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from lsg_db import (
    Detection,
    Layer,
    LSGConstructor,
    LSGError,
    MissionEvent,
    MissionStore,
    PartObservation,
    Status,
    ValidationError,
)
from lsg_db import Phase as EventPhase

from .. import PlanningError, Terminal, localise, plan_route
from ..ports import Frame, Robot, Segmenter
from ._config import MissionConfig
from ._inspect import (
    Surface,
    angle_about,
    next_view_pose,
    surface_near,
    yaw_quaternion,
)
from ._localise import localise_instance
from ._phases import LoopState, Phase
from ._scans import ScanLog, plan_leg

__all__ = ["CHECKPOINT_FILE", "MissionLoop", "Restorable"]

CHECKPOINT_FILE = "loop.json"
FloatArray = npt.NDArray[np.float64]
COSTS = ("rendering", "ranging", "perception", "store", "planning", "motion")


@runtime_checkable
class Restorable(Protocol):
    """A robot that can be put back where an interrupted mission left it (a simulator)."""

    def restore(self, pose: Sequence[float], *, clock: float) -> None:
        """Teleport to ``pose`` and set the mission clock to ``clock``."""
        ...


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


def _yaw(pose: Sequence[float] | FloatArray) -> float:
    _, _, _, qx, qy, qz, qw = (float(v) for v in pose)
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@dataclass
class _Timer:
    phases: dict[str, float]
    costs: dict[str, float]


class MissionLoop:
    """One mission: the state machine over a robot, a segmenter and a mission store.

    Parameters
    ----------
    store
        The mission, open for writing.
    robot, segmenter
        The ports.
    config
        Every parameter of the loop.
    statements
        Operator statements run after the return to base (the DSL's navigation forms).
    """

    def __init__(
        self,
        store: MissionStore,
        robot: Robot,
        segmenter: Segmenter,
        *,
        config: MissionConfig | None = None,
        statements: Sequence[str] = (),
        state: LoopState | None = None,
    ) -> None:
        self.store = store
        self.robot = robot
        self.segmenter = segmenter
        self.config = config or MissionConfig()
        self.statements = tuple(statements)
        self.constructor = LSGConstructor(store, d_valid=self.config.d_valid,
                                          weights=self.config.weights)
        self.scans = ScanLog(store.path, max_range=self.config.vp_max_range)
        if state is None:
            pose = [float(v) for v in robot.pose()]
            state = LoopState(pose=pose, clock=float(robot.clock()), start_yaw=_yaw(pose))
        self.state = state
        self._committed = state.copy()
        self.timer = _Timer({p.value: 0.0 for p in Phase}, dict.fromkeys(COSTS, 0.0))
        self._pending_now: list[dict[str, Any]] = []
        self.wall_start = time.perf_counter()

    # ------------------------------------------------------------------ resume
    @classmethod
    def resume(
        cls,
        store: MissionStore,
        robot: Robot,
        segmenter: Segmenter,
        *,
        config: MissionConfig | None = None,
        statements: Sequence[str] = (),
    ) -> MissionLoop:
        """Continue an interrupted mission from its last commit.

        Reads ``loop.json``: the state after the last checkpointed step when the store holds
        that step's commit, else the state before it. The robot is put back at that state's
        pose and clock (it must be :class:`Restorable`).

        Raises
        ------
        ValidationError
            The robot cannot be restored, or the checkpoint is unreadable.
        """
        path = store.path / CHECKPOINT_FILE
        if not path.is_file():
            return cls(store, robot, segmenter, config=config, statements=statements)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            t = float(data["t"])
            before = LoopState.from_json(data["before"])
            after = LoopState.from_json(data["after"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ValidationError(f"{path} is not a readable loop checkpoint: {exc}") from exc
        state = after if _last_write(store) >= t - 1e-9 else before
        if not isinstance(robot, Restorable):
            raise ValidationError(f"cannot resume with a {type(robot).__name__}: it cannot be "
                                  "put back at the mission's last pose")
        robot.restore(state.pose, clock=state.clock)
        return cls(store, robot, segmenter, config=config, statements=statements, state=state)

    # ------------------------------------------------------------------ running
    @property
    def done(self) -> bool:
        """Whether the mission has finished."""
        return self.state.phase is Phase.DONE

    @property
    def mission_time(self) -> float:
        """Mission seconds now."""
        return float(self.robot.clock()) + self.state.idle

    def run(self, *, should_stop: Callable[[], bool] | None = None,
            on_step: Callable[[MissionLoop], None] | None = None) -> bool:
        """Step until done (True) or until ``should_stop()`` says so between steps (False)."""
        while not self.done:
            if should_stop is not None and should_stop():
                return False
            self.step()
            if on_step is not None:
                on_step(self)
        return True

    def step(self) -> None:
        """Run one step of the current phase."""
        phase = self.state.phase
        start = time.perf_counter()
        try:
            handler = {
                Phase.EXPLORE_360: self._explore_360,
                Phase.PRUNE_AND_RANK: self._prune_and_rank,
                Phase.TRAVEL: self._travel,
                Phase.INSPECT: self._inspect,
                Phase.EXPLORE_LOCAL: self._explore_local,
                Phase.RETURN_TO_BASE: self._return_to_base,
                Phase.OPERATOR: self._operator,
            }[phase]
            handler()
        finally:
            self.timer.phases[phase.value] += time.perf_counter() - start

    # ------------------------------------------------------------------ plumbing
    @contextmanager
    def _cost(self, name: str) -> Any:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timer.costs[name] += time.perf_counter() - t0

    def _event(self, kind: str, *, target: str | None = None, phase: Phase | None = None,
               **detail: Any) -> None:
        """Queue a mission event; it is written with the next commit."""
        self.state.pending.append({"phase": (phase or self.state.phase).value, "kind": kind,
                                   "target": target, "detail": _plain(detail)})

    def _phase(self, phase: Phase, sub: str = "", *, state: LoopState | None = None) -> None:
        st = state or self.state
        if st.phase is not phase:
            st.pending.append({"phase": _event_phase(phase).value, "kind": "phase",
                               "target": st.target, "detail": {"from": st.phase.value,
                                                               "to": phase.value}})
        st.phase, st.sub = phase, sub

    def _records(self, pending: list[dict[str, Any]]) -> list[MissionEvent]:
        return [MissionEvent(_event_phase(Phase(e["phase"])), e["kind"], target=e["target"],
                             detail=e["detail"]) for e in pending]

    def _call(self, method: Callable[..., Any], t: float, call: Callable[..., Any],
              events: Callable[[Any], list[MissionEvent]] | None = None) -> Any:
        """``call(**kw)`` runs a constructor ``method`` at ``t``; its transaction also writes
        the pending events and ``events(result)`` (when the constructor takes ``events``;
        else they follow in a transaction of their own at the same ``t``)."""
        pending = self._records(self._pending_now)
        self._pending_now = []

        def source(result: Any) -> list[MissionEvent]:
            return pending + (events(result) if events is not None else [])

        if _takes_events(method):
            return call(events=source)
        result = call()
        records = source(result)
        if records:
            with self.store.transaction(t=t) as tx:
                for record in records:
                    tx.add(record)
        return result

    def _write_events(self, t: float, extra: list[MissionEvent] | None = None) -> None:
        records = self._records(self._pending_now) + (extra or [])
        self._pending_now = []
        if records:
            with self.store.transaction(t=t) as tx:
                for record in records:
                    tx.add(record)

    def _commit(self, after: LoopState, write: Callable[[float], Any], *,
                decision: bool = False) -> Any:
        """Checkpoint (before, after) and run ``write(t)``, the step's one transaction.

        The pending events move from the state to ``self._pending_now`` for ``write`` to
        commit (through :meth:`_call` or :meth:`_write_events`)."""
        self._pending_now = list(after.pending)
        after.pending = []
        if decision:
            after.idle += self.config.decision_s
        now = float(self.robot.clock()) + after.idle
        floor = self._committed.t_last + 1e-3
        if now < floor:
            after.idle += floor - now
            now = floor
        after.t_last = now
        after.pose = [float(v) for v in self.robot.pose()]
        after.clock = float(self.robot.clock())
        after.steps += 1
        path = self.store.path / CHECKPOINT_FILE
        tmp = path.with_name(f".{path.name}.tmp")
        payload = {"t": now, "before": self._committed.to_json(), "after": after.to_json()}
        with self._cost("store"):
            tmp.write_text(json.dumps(payload, sort_keys=True), encoding="utf-8")
            os.replace(tmp, path)
            result = write(now)
        self.state = after
        self._committed = after.copy()
        return result

    def _capture(self) -> Frame:
        with self._cost("rendering"):
            frame = self.robot.capture()
        self.state.frames += 1
        self.state.camera_z = float(frame.camera_pose[2])
        return frame

    def _scan(self) -> FloatArray:
        with self._cost("ranging"):
            points = np.asarray(self.robot.scan(), dtype=np.float64).reshape(-1, 3)
            self.scans.write(self.state.scans, self.robot.pose()[:3], points)
        self.state.scans += 1
        return points

    def _move(self, xy: Sequence[float] | FloatArray, yaw: float, z: float | None = None
              ) -> bool:
        here = self.robot.pose()
        zz = float(here[2]) if z is None else z
        with self._cost("motion"):
            out = self.robot.move_to([float(xy[0]), float(xy[1]), zz, *yaw_quaternion(yaw)])
        return bool(out.reached)

    def _note(self, kind: str, **detail: Any) -> None:
        self.state.notes.append({"t": self.mission_time, "phase": self.state.phase.value,
                                 "kind": kind, **detail})

    def _detections(self, frame: Frame) -> list[Detection]:
        cfg = self.config
        with self._cost("perception"):
            instances = self.segmenter.segment(frame, cfg.target_classes)
            out = []
            origin = np.asarray(frame.camera_pose[:3])
            for inst in instances:
                if inst.area < cfg.min_detection_area:
                    continue
                loc = localise_instance(inst, frame)
                if loc is None or np.linalg.norm(loc.centre - origin) > cfg.detection_range:
                    continue
                if loc.spread > cfg.max_detection_spread:
                    continue  # the mask straddles the target and what lies behind it
                # the points seen lie on the near faces: the centre is beyond them
                ray = loc.centre[:2] - origin[:2]
                norm = float(np.linalg.norm(ray))
                centre = loc.centre.copy()
                if norm > 1e-6:
                    centre[:2] += ray / norm * cfg.surface_offset
                xyz = (float(centre[0]), float(centre[1]), float(centre[2]))
                out.append(Detection(inst.cls, xyz,
                                     float(inst.confidence), inst.area,
                                     (frame.intrinsics.width, frame.intrinsics.height),
                                     image=np.asarray(frame.rgb)))
        return out

    def _parts(self, frame: Frame) -> list[PartObservation]:
        cfg = self.config
        st = self.state
        assert st.centre is not None
        reach = st.top + 2.0  # radius of the target's surface plus a margin, see _set_surface
        with self._cost("perception"):
            instances = self.segmenter.segment(frame, cfg.part_classes)
            out = []
            for inst in instances:
                if inst.area < cfg.min_part_area:
                    continue
                loc = localise_instance(inst, frame)
                if loc is None:
                    continue
                if math.dist(loc.centre[:2], st.centre[:2]) > st.centre[2] + 1.0 or \
                        loc.centre[2] > reach:
                    continue
                c3 = loc.centre
                out.append(PartObservation(inst.cls, (float(c3[0]), float(c3[1]), float(c3[2])),
                                           float(inst.confidence), inst.area))
        return out

    def _surface(self, scan: FloatArray) -> Surface | None:
        """The target's surface from every scan of this inspection (FLIE's memory of the
        surface seen so far: the scans are in the mission directory, so a resume sees the
        same), the latest scan ``scan`` included."""
        cfg = self.config
        st = self.state
        assert st.centre is not None
        if st.scans - st.scan0 > 1:
            scans = [self.scans.read(i)[1] for i in range(st.scan0, st.scans - 1)]
            scan = np.concatenate([*scans, scan])
        z = float(self.robot.pose()[2])
        if cfg.flying:
            band = (max(0.15, z - 2.0), z + 2.0)
            obstacle = (z - 0.7, z + 0.7)
        else:
            band = (0.15, 3.5)
            obstacle = (0.1, 1.0)
        with self._cost("planning"):
            return surface_near(scan, (st.centre[0], st.centre[1]), z_band=band,
                                obstacle_band=obstacle, search_radius=cfg.search_radius,
                                gap=cfg.surface_gap)

    def _set_surface(self, surface: Surface) -> None:
        st = self.state
        cx, cy = surface.centre
        verts = np.asarray(surface.hull.convex_hull.exterior.coords
                           if surface.hull.geom_type == "Polygon"
                           else surface.hull.coords)
        radius = float(np.max(np.linalg.norm(verts[:, :2] - np.array([cx, cy]), axis=1)))
        if st.centre is not None and st.phase is Phase.INSPECT:
            radius = max(radius, st.centre[2])
        st.centre = [cx, cy, radius]
        st.top = max(st.top, surface.top)

    # ------------------------------------------------------------------ explore_360
    def _explore_360(self) -> None:
        st = self.state
        cfg = self.config
        if st.heading == 0 and st.scans == 0:
            self._scan()
        yaw = st.start_yaw + 2.0 * math.pi * st.heading / cfg.explore_headings
        here = self.robot.pose()
        self._move(here[:2], yaw)
        frame = self._capture()
        dets = self._detections(frame)
        st.heading += 1
        if st.heading >= cfg.explore_headings:
            self._phase(Phase.PRUNE_AND_RANK, "prune")
            st.heading = 0
        if dets:
            self._register(st.copy(), dets, None)

    def _register(self, after: LoopState, dets: list[Detection], around: str | None) -> None:
        c = self.constructor
        phase = _event_phase(self.state.phase)

        def events(reg: Any) -> list[MissionEvent]:
            out = []
            for det, label, holder in zip(dets, reg.targets, reg.duplicate_of, strict=True):
                where = [round(float(v), 6) for v in det.position]
                if label is not None:
                    out.append(MissionEvent(phase, "register", target=label, detail={
                        "class": det.cls, "confidence": det.confidence, "position": where,
                        "mask_area": det.mask_area}))
                elif holder is not None:
                    out.append(MissionEvent(phase, "reobserved", target=holder,
                                            detail={"position": where}))
            for edge in reg.traversal_edges:
                out.append(MissionEvent(phase, "traversal_edge", target=edge.u,
                                        detail={"to": edge.v, "weight": edge.weight}))
            return out

        self._commit(after, lambda t: self._call(
            c.register_detections, t,
            lambda **kw: c.register_detections(t, dets, around=around, **kw), events))

    # ------------------------------------------------------------------ prune_and_rank
    def _prune_and_rank(self) -> None:
        st = self.state
        if st.sub == "prune":
            after = st.copy()
            after.sub = "rank"
            c = self.constructor

            def pruned(decisions: Any) -> list[MissionEvent]:
                return [MissionEvent(EventPhase.PRUNE_AND_RANK, "prune", target=d.target,
                                     detail={"rule": d.rule.name.lower(), "by": d.by,
                                             "distance": d.distance, "reason": d.reason})
                        for d in decisions]

            with self._cost("planning"):
                self._commit(after, lambda t: self._call(
                    c.prune, t, lambda **kw: c.prune(t, **kw), pruned), decision=True)
            return
        with self._cost("planning"):
            ranked = self.constructor.rank(self.robot.pose()[:3])
        targets = self.store.local_graph(Layer.TARGET)
        inspected = [targets.position_of(t) for t in self.store.targets(Status.INSPECTED)]
        best = None
        for cand in ranked:
            pos = targets.position_of(cand.target)
            if any(math.dist(pos, g["position"]) <= self.config.d_valid for g in st.given_up):
                continue
            near = [p for p in inspected if math.dist(pos, p) <= self.config.d_valid]
            if near:
                # outside every polygon, yet within d_valid of an inspected target's estimate:
                # a re-observation the polygon missed; inspecting it again would loop
                self._give_up(cand.target, f"within d_valid={self.config.d_valid:g} m of an "
                              "inspected target (a re-observation outside its polygon)")
                return
            best = cand.target
            break
        if best is None:
            left = [c.target for c in ranked]
            self._note("no_candidate", left=left)
            self._event("no_candidate", left=left)
            self._phase(Phase.RETURN_TO_BASE)
            st.target = None
            return
        after = st.copy()
        self._phase(Phase.TRAVEL, state=after)
        after.target = best
        pos = targets.position_of(best)
        after.centre = [float(pos[0]), float(pos[1]), 0.0]
        c = self.constructor
        robot = self.robot.pose()[:3]
        top = ranked[[x.target for x in ranked].index(best)]

        def events(_: Any) -> list[MissionEvent]:
            return [MissionEvent(EventPhase.PRUNE_AND_RANK, "select", target=best, detail={
                "utility": top.utility, "proximity": top.proximity, "area": top.area,
                "centrality": top.centrality, "candidates": [x.target for x in ranked]})]

        with self._cost("planning"):
            self._commit(after, lambda t: self._call(
                c.rank, t, lambda **kw: c.rank(robot, t=t, **kw), events), decision=True)

    # ------------------------------------------------------------------ travel
    def _drive(self, waypoints: FloatArray, record: dict[str, Any] | None = None) -> bool:
        """Drive through waypoints; a blocked leg is re-planned with VP when ``record``."""
        flying = self.config.flying
        for wp in waypoints:
            z = float(wp[2]) if flying else None
            if self._move(wp[:2], _yaw(wp), z):
                continue
            if record is None:
                return False
            self._scan()
            if not self._vp_to([np.asarray(wp[:3], dtype=np.float64)], record) or \
                    not self._move(wp[:2], _yaw(wp), z):
                return False
        return True

    def _vp_to(self, goals: list[FloatArray], record: dict[str, Any]) -> bool:
        cfg = self.config
        for _ in range(cfg.max_travel_attempts):
            scans = self.scans.latest(cfg.vp_scans, below=self.state.scans)
            start = self.robot.pose()[:3]
            try:
                with self._cost("planning"):
                    leg = plan_leg(scans, start, goals, flying=cfg.flying, voxel=cfg.vp_voxel,
                                   risk=cfg.vp_risk)
            except PlanningError as exc:
                record.setdefault("vp", []).append({"error": str(exc)})
                return False
            record.setdefault("vp", []).append({"time_ms": leg.time_ms, "length": leg.length})
            pts = leg.points[1:] if len(leg.points) > 1 else leg.points
            keep = [*list(range(1, len(pts), 2)), len(pts) - 1]
            ok = True
            prev = start
            for i in sorted(set(keep)):
                p = pts[i]
                yaw = math.atan2(p[1] - prev[1], p[0] - prev[0])
                if not self._move(p[:2], yaw, float(p[2]) if cfg.flying else None):
                    ok = False
                    break
                prev = p
            if ok:
                return True
            if len(goals) > 1:  # that goal could not be reached: try the others next
                goals = goals[:leg.goal] + goals[leg.goal + 1:]
            self._scan()
        return False

    def _approach_goals(self, centre: Sequence[float], standoff: float) -> list[FloatArray]:
        here = self.robot.pose()
        base = math.atan2(here[1] - centre[1], here[0] - centre[0])
        angles = sorted((base + 2.0 * math.pi * k / 16 for k in range(16)),
                        key=lambda a: abs(_wrap(a - base)))
        z = float(here[2])
        return [np.array([centre[0] + standoff * math.cos(a), centre[1] + standoff * math.sin(a),
                          z]) for a in angles]

    def _travel(self) -> None:
        st = self.state
        cfg = self.config
        target = st.target
        assert target is not None and st.centre is not None
        record: dict[str, Any] = {"to": target, "phase": Phase.TRAVEL.value, "hp": None,
                                  "vp": []}
        ok = True
        place = localise(self.store, self.robot.pose()[:3].tolist())
        if place.target is not None:
            with self._cost("planning"):
                route = plan_route(self.store, place, Terminal(target))
            record["hp"] = {"time_ms": route.time_ms, "length": route.length,
                            "handover_length": route.handover_length,
                            "layers": {k.value: v for k, v in route.by_layer().items()}}
            graph_part = route.waypoints[:-1] if route.handover else route.waypoints
            ok = self._drive(graph_part)
        goals = self._approach_goals(st.centre, cfg.safety_distance + 1.0)
        reached = False
        if ok:
            g = goals[0]
            yaw = math.atan2(st.centre[1] - g[1], st.centre[0] - g[0])
            reached = self._move(g[:2], yaw, float(g[2]) if cfg.flying else None)
            record["straight"] = reached
        if not reached:
            self._scan()
            reached = self._vp_to(goals, record)
        if not reached:
            near = math.dist(self.robot.pose()[:2], st.centre[:2])
            reached = near <= cfg.safety_distance + 2.0
            record["near"] = near
        record["reached"] = reached
        if not reached:
            self._give_up(target, "unreachable: no collision-free way found to it", record)
            return
        if cfg.flying and abs(float(self.robot.pose()[2]) - cfg.lowest_level) > 1e-6:
            here = self.robot.pose()
            self._move(here[:2], _yaw(here), cfg.lowest_level)
        st.travels.append(record)
        self._plan_events(record)
        self._phase(Phase.INSPECT, "open")

    def _plan_events(self, record: dict[str, Any]) -> None:
        """One ``plan`` event per planning call of a travel (planner, time, length)."""
        to = record["to"] if record["to"] != "base" else None
        if record.get("hp"):
            hp = record["hp"]
            self._event("plan", target=to, planner="hp", time_ms=hp["time_ms"],
                        length=hp["length"], handover_length=hp["handover_length"])
        if "straight" in record:
            self._event("plan", target=to, planner="straight", reached=record["straight"])
        for leg in record.get("vp", []):
            self._event("plan", target=to, planner="vp", **leg)

    def _give_up(self, target: str, reason: str, record: dict[str, Any] | None = None) -> None:
        st = self.state
        after = st.copy()
        pos = self.store.local_graph(Layer.TARGET).position_of(target)
        after.given_up.append({"target": target, "position": [float(v) for v in pos],
                               "reason": reason})
        if record is not None:
            after.travels.append(record)
        self._phase(Phase.PRUNE_AND_RANK, "rank", state=after)
        after.target = None

        phase = _event_phase(st.phase)

        def write(t: float) -> None:
            records = self._records(self._pending_now)
            self._pending_now = []
            with self.store.transaction(t=t) as tx:
                tx.prune(target, reason=reason)
                for record in records:
                    tx.add(record)
                tx.add(MissionEvent(phase, "give_up", target=target, detail={"reason": reason}))

        self._commit(after, write, decision=True)

    # ------------------------------------------------------------------ inspect
    def _inspect(self) -> None:
        sub = self.state.sub
        if sub == "open":
            self._open_inspection()
        elif sub == "capture":
            self._capture_view()
        else:
            self._advance()

    def _keep(self) -> float:
        return self.config.robot_radius + self.config.obstacle_margin

    def _open_inspection(self) -> None:
        st = self.state
        cfg = self.config
        target = st.target
        assert target is not None
        st.scan0 = st.scans
        surface = self._surface(self._scan())
        if surface is None:
            self._give_up(target, "no target surface in the range data near its estimate")
            return
        extent = _extent(surface)
        if extent > cfg.max_target_extent:
            self._give_up(target, f"the surface at its estimate is {extent:.1f} m across, "
                          f"more than a target (max_target_extent={cfg.max_target_extent:g} m)")
            return
        self._set_surface(surface)
        here = self.robot.pose()
        with self._cost("planning"):
            goal = next_view_pose(surface, (float(here[0]), float(here[1])),
                                  standoff=cfg.safety_distance,
                                  min_standoff=cfg.min_safety_distance, step=0.0,
                                  keep=self._keep())
        reached = goal is not None and self._move(goal.xy, goal.yaw)
        for skip in range(8):  # the nearest contour point is taken or unreachable: go along
            if reached:
                break
            here = self.robot.pose()
            with self._cost("planning"):
                goal = next_view_pose(surface, (float(here[0]), float(here[1])),
                                      standoff=cfg.safety_distance,
                                      min_standoff=cfg.min_safety_distance, step=cfg.step,
                                      keep=self._keep(), skip=skip)
            reached = goal is not None and self._move(goal.xy, goal.yaw)
        if not reached:
            self._give_up(target, "no collision-free view pose around it")
            return
        z = float(self.robot.pose()[2])
        height = z if cfg.flying else st.camera_z
        after = st.copy()
        after.sub, after.level, after.level_poses = "capture", 0, 0
        after.first_xy, after.swept = None, 0.0
        after.heights = [height]

        c = self.constructor

        def write(t: float) -> str:
            c.start_inspection(t, target)
            return str(self._call(c.open_level, t, lambda **kw: c.open_level(t, height, **kw),
                                  lambda level: [MissionEvent(EventPhase.INSPECT, "level_open",
                                                              target=level,
                                                              detail={"height": height})]))

        self._commit(after, write)

    def _capture_view(self) -> None:
        st = self.state
        frame = self._capture()
        parts = self._parts(frame)
        pose = [float(v) for v in self.robot.pose()]
        after = st.copy()
        after.sub = "advance"
        after.level_poses += 1
        if after.first_xy is None:
            after.first_xy = [pose[0], pose[1], _yaw(pose)]
        c = self.constructor
        image = np.asarray(frame.rgb)
        self._commit(after, lambda t: self._call(c.add_view_pose, t, lambda **kw: c.add_view_pose(
            t, pose, image=image, observations=parts, **kw)))

    def _advance(self) -> None:
        st = self.state
        cfg = self.config
        assert st.first_xy is not None and st.centre is not None
        surface = self._surface(self._scan())
        here = self.robot.pose()
        hxy = (float(here[0]), float(here[1]))
        goal = None
        reason = None
        if surface is None:
            reason = "lost the target's surface in the range data"
        else:
            self._set_surface(surface)
            with self._cost("planning"):
                goal = next_view_pose(surface, hxy, standoff=cfg.safety_distance,
                                      min_standoff=cfg.min_safety_distance, step=cfg.step,
                                      keep=self._keep())
            if goal is None:
                reason = "no collision-free view pose ahead"
        closing = False
        if goal is not None:
            c = surface.centre if surface is not None else (st.centre[0], st.centre[1])
            swept = st.swept + _wrap(angle_about(c, goal.xy) - angle_about(c, hxy))
            back = math.dist(goal.xy, st.first_xy[:2])
            if st.level_poses >= 3 and (swept >= 2.0 * math.pi - 0.25
                                        or (swept >= math.pi and back < 0.75 * cfg.step)):
                closing = True
            elif st.level_poses >= cfg.max_poses_per_level:
                reason = f"{cfg.max_poses_per_level} view poses without coming back"
            else:
                moved = False
                for skip in range(3):
                    g = goal if skip == 0 else None
                    if g is None and surface is not None:
                        with self._cost("planning"):
                            g = next_view_pose(surface, hxy, standoff=cfg.safety_distance,
                                               min_standoff=cfg.min_safety_distance,
                                               step=cfg.step, keep=self._keep(), skip=skip)
                    if g is None:
                        continue
                    if self._move(g.xy, g.yaw):
                        moved = True
                        new = self.robot.pose()
                        st.swept += _wrap(angle_about(c, (float(new[0]), float(new[1])))
                                          - angle_about(c, hxy))
                        break
                    # a blocked move leaves the robot part way: go on from there
                    here = self.robot.pose()
                    hxy = (float(here[0]), float(here[1]))
                if moved:
                    st.sub = "capture"
                    return
                reason = "every move ahead was blocked"
        if closing:
            self._move(st.first_xy[:2], st.first_xy[2])
        else:
            self._note("level_ended", target=st.target, level=st.level, reason=reason)
        self._end_level(closing)

    def _end_level(self, closed: bool) -> None:
        st = self.state
        cfg = self.config
        z = float(self.robot.pose()[2])
        if cfg.flying and closed and st.top >= z + cfg.level_spacing / 2.0 \
                and z + cfg.level_spacing <= 40.0:
            height = z + cfg.level_spacing
            assert st.first_xy is not None
            if self._move(st.first_xy[:2], st.first_xy[2], height):
                after = st.copy()
                after.sub, after.level = "capture", st.level + 1
                after.level_poses, after.first_xy, after.swept = 0, None, 0.0
                after.heights = [*st.heights, height]
                c = self.constructor
                done = {"poses": st.level_poses, "closed": True}
                level = c.current_level

                def opened(new: Any) -> list[MissionEvent]:
                    return [MissionEvent(EventPhase.INSPECT, "level_complete", target=level,
                                         detail=done),
                            MissionEvent(EventPhase.INSPECT, "level_open", target=new,
                                         detail={"height": height})]

                self._commit(after, lambda t: self._call(
                    c.open_level, t, lambda **kw: c.open_level(t, height, **kw), opened))
                return
            self._note("climb_blocked", target=st.target, height=height)
        after = st.copy()
        self._phase(Phase.EXPLORE_LOCAL, "start", state=after)
        c = self.constructor
        level = c.current_level
        target = st.target
        done = {"poses": st.level_poses, "closed": closed}

        def finished(ins: Any) -> list[MissionEvent]:
            return [MissionEvent(EventPhase.INSPECT, "level_complete", target=level, detail=done),
                    MissionEvent(EventPhase.INSPECT, "inspected", target=target,
                                 detail={"levels": ins.levels, "poses": ins.poses})]

        self._commit(after, lambda t: self._call(
            c.finish_inspection, t, lambda **kw: c.finish_inspection(t, **kw), finished))

    # ------------------------------------------------------------------ explore_local
    def _explore_local(self) -> None:
        st = self.state
        cfg = self.config
        assert st.centre is not None
        if st.sub == "start":
            here = self.robot.pose()
            cx, cy, radius = st.centre
            r = radius + cfg.safety_distance + cfg.local_offset
            a0 = math.atan2(here[1] - cy, here[0] - cx)
            n = cfg.local_stations
            st.stations = [[cx + r * math.cos(a0 + 2 * math.pi * k / n),
                            cy + r * math.sin(a0 + 2 * math.pi * k / n)] for k in range(n)]
            st.station, st.sub = 0, "station"
            if cfg.flying:
                self._move(here[:2], _yaw(here), cfg.lowest_level)
            return
        if st.sub == "station":
            if st.station >= len(st.stations):
                st.sub = "back"
                return
            x, y = st.stations[st.station]
            here = self.robot.pose()
            yaw = math.atan2(y - here[1], x - here[0])
            self._move((x, y), yaw)
            now = self.robot.pose()
            if any(math.dist(now[:2], s[2:4]) < 2.0 for s in st.stations[:st.station]
                   if len(s) == 4):
                st.station += 1  # blocked short of the station, where a survey already ran
                return
            st.stations[st.station] = [x, y, float(now[0]), float(now[1])]
            self._scan()
            st.heading, st.sub = 0, "look"
            st.start_yaw = _yaw(now)
            return
        if st.sub == "look":
            n = max(4, cfg.explore_headings * 2 // 3)
            yaw = st.start_yaw + 2.0 * math.pi * st.heading / n
            here = self.robot.pose()
            self._move(here[:2], yaw)
            frame = self._capture()
            dets = self._detections(frame)
            st.heading += 1
            if st.heading >= n:
                st.station += 1
                st.sub = "station"
            if dets:
                self._register(st.copy(), dets, st.target)
            return
        # back: to the nearest Level-0 view pose, so travel can start on the pose graph
        target = st.target
        assert target is not None
        levels = self.store.local_graph(Layer.LEVEL, target)
        level0 = next(lv for lv in levels.children if lv.endswith("/Level-0"))
        poses = self.store.local_graph(Layer.POSE, level0)
        here = self.robot.pose()
        best = min(poses.children, key=lambda p: float(np.linalg.norm(
            poses.pose_of(p)[:2] - here[:2])))
        goal = poses.pose_of(best)
        z = float(goal[2]) if cfg.flying else None
        if not self._move(goal[:2], _yaw(goal), z):
            record: dict[str, Any] = {"to": best, "phase": Phase.EXPLORE_LOCAL.value,
                                      "hp": None, "vp": []}
            self._scan()
            self._vp_to([np.array(goal[:3])], record)
            if math.dist(self.robot.pose()[:2], goal[:2]) < 0.3:
                self._move(goal[:2], _yaw(goal), z)
            st.travels.append(record)
            self._plan_events(record)
        self._phase(Phase.PRUNE_AND_RANK, "prune")

    # ------------------------------------------------------------------ return_to_base
    def _return_to_base(self) -> None:
        st = self.state
        record: dict[str, Any] = {"to": "base", "phase": Phase.RETURN_TO_BASE.value,
                                  "hp": None, "vp": []}
        base = self.store.local_graph(Layer.TARGET).pose_of(self.store.agent)
        ok = True
        if any(self.store.status(t) is Status.INSPECTED for t in self.store.targets()):
            with self._cost("planning"):
                route = plan_route(self.store, self.robot.pose()[:3].tolist(), Terminal.base())
            record["hp"] = {"time_ms": route.time_ms, "length": route.length,
                            "handover_length": route.handover_length,
                            "layers": {k.value: v for k, v in route.by_layer().items()}}
            ok = self._drive(route.waypoints[:-1] if route.handover else route.waypoints)
        reached = ok and self._move(base[:2], _yaw(base),
                                    float(base[2]) if self.config.flying else None)
        if not reached:
            self._scan()
            reached = self._vp_to([np.array(base[:3])], record)
            if reached:
                self._move(base[:2], _yaw(base), float(base[2]) if self.config.flying else None)
        record["reached"] = reached
        st.travels.append(record)
        self._plan_events(record)
        self._event("arrived" if reached else "base_unreached")
        after = st.copy()
        self._phase(Phase.OPERATOR if self.statements else Phase.DONE, state=after)
        after.operator_index = 0
        self._commit(after, self._write_events, decision=True)

    # ------------------------------------------------------------------ operator
    def _operator(self) -> None:
        st = self.state
        if st.operator_index < len(self.statements):
            self.operator(self.statements[st.operator_index], advance=True)
            return
        after = st.copy()
        self._phase(Phase.DONE, state=after)
        self._commit(after, self._write_events, decision=True)

    def operator(self, text: str, *, advance: bool = False) -> dict[str, Any]:
        """Run one operator statement: drive there and record the route (a ``query`` event
        in the store, and :attr:`LoopState.queries`). A statement that names nothing of this
        mission is recorded as not reached, with the error.
        """
        try:
            query = self.drive_statement(text)
        except LSGError as exc:
            query = {"statement": text, "terminal": None, "length": 0.0, "reached": False,
                     "distance": None, "time_ms": 0.0, "table_row": f"{text}: {exc}",
                     "layers": {}, "vp": [], "error": str(exc)}
        after = self.state.copy()
        after.queries.append(query)
        if advance:
            after.operator_index += 1
            if after.operator_index >= len(self.statements):
                self._phase(Phase.DONE, state=after)
        target = query["terminal"]["target"] if query["terminal"] else None
        after.pending.append({"phase": EventPhase.OPERATOR.value, "kind": "query",
                              "target": target, "detail": _plain({k: query.get(k) for k in (
                                  "statement", "terminal", "length", "reached", "time_ms",
                                  "layers", "vp", "error")})})
        self._commit(after, self._write_events, decision=True)
        return query

    def drive_statement(self, text: str) -> dict[str, Any]:
        """Resolve a navigation statement, plan it with HP and drive there; the route record.

        Raises
        ------
        LSGError
            The statement does not parse, names nothing of this mission, or is a question.
        """
        import dsl

        here = self.robot.pose()
        session = dsl.Session(self.store, robot=[float(v) for v in here[:3]])
        result = session.run(text)
        if not isinstance(result, dsl.TerminalResult):
            raise ValidationError(f"{text!r} is not a navigation statement (visit, go to, "
                                  "inspect, return to base)")
        term = result.terminal
        if term.target == self.store.agent or term.target is None:
            goal = Terminal.base()
        else:
            goal = Terminal(term.target, term.level, term.pose, term.feature)
        with self._cost("planning"):
            route = plan_route(self.store, here[:3].tolist(), goal)
        legs: dict[str, Any] = {"vp": []}
        ok = self._drive(route.waypoints, legs)
        if goal.is_base:
            end = self.store.local_graph(Layer.TARGET).pose_of(self.store.agent)
        elif goal.pose is not None:
            end = self.store.local_graph(Layer.POSE, self.store.parent_of(goal.pose) or "") \
                .pose_of(goal.pose)
        else:
            end = route.waypoints[-1] if len(route.waypoints) else here
        now = self.robot.pose()
        dist = float(np.linalg.norm((now[:3] - end[:3])[: 3 if self.config.flying else 2]))
        return {
            "statement": text,
            "terminal": {"target": goal.target, "level": goal.level, "pose": goal.pose,
                         "feature": goal.feature},
            "length": route.length + route.handover_length,
            "reached": bool(ok and dist < 0.3),
            "distance": dist,
            "time_ms": route.time_ms,
            "table_row": route.table_row(text),
            "layers": {k.value: v for k, v in route.by_layer().items()},
            "vp": legs["vp"],
        }


def _extent(surface: Surface) -> float:
    """Largest distance across the surface's hull, metres."""
    lo, hi = np.min(surface.points[:, :2], axis=0), np.max(surface.points[:, :2], axis=0)
    return float(np.linalg.norm(hi - lo))


def _event_phase(phase: Phase) -> EventPhase:
    return EventPhase.OPERATOR if phase is Phase.DONE else EventPhase(phase.value)


def _takes_events(method: Callable[..., Any]) -> bool:
    try:
        return "events" in inspect.signature(method).parameters
    except (TypeError, ValueError):
        return False


def _plain(value: Any) -> Any:
    """JSON-plain values (numpy scalars and arrays, tuples) for event details."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _last_write(store: MissionStore) -> float:
    """Latest time of any committed node or edge change (edges count: a registration may add
    only traversal edges)."""
    t = float(store.t_last)
    try:
        times = store.timeline().column("t").to_pylist()
    except LSGError:
        times = []
    with suppress(LSGError):
        times += store.events().column("t").to_pylist()
    return float(max([t, *times]))


def checkpoint_path(root: Path) -> Path:
    """Where a mission's loop checkpoint lives."""
    return root / CHECKPOINT_FILE
