"""The mission loop's core: its state, sensing, moving, events and the checkpointed commit."""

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
)
from lsg_db import Phase as EventPhase

from .. import PlanningError, Terminal, localise, plan_route
from ..ports import Frame, Instance, Localiser, Mesher, Robot, Segmenter, View
from ._config import MissionConfig
from ._inspect import (
    Surface,
    surface_near,
    yaw_quaternion,
)
from ._localise import CentroidLocaliser, localise_instance
from ._phases import LoopState, Phase
from ._scans import ScanLog, plan_leg

CHECKPOINT_FILE = "loop.json"
FloatArray = npt.NDArray[np.float64]
COSTS = ("rendering", "ranging", "perception", "store", "planning", "motion")


@runtime_checkable
class Restorable(Protocol):
    """A robot that can be put back where an interrupted mission left it (a simulator)."""

    def restore(self, pose: Sequence[float], *, clock: float) -> None:
        """Teleport to ``pose`` and set the mission clock to ``clock``."""
        ...


def wrap_angle(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


def yaw_of(pose: Sequence[float] | FloatArray) -> float:
    _, _, _, qx, qy, qz, qw = (float(v) for v in pose)
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@dataclass
class Timer:
    phases: dict[str, float]
    costs: dict[str, float]

class LoopCore:
    """What every phase of :class:`~planner.mission.MissionLoop` builds on: the ports, the
    store and constructor, the loop state, sensing and moving with their costs, mission events
    and the checkpointed commit."""

    def __init__(
        self,
        store: MissionStore,
        robot: Robot,
        segmenter: Segmenter,
        *,
        config: MissionConfig | None = None,
        statements: Sequence[str] = (),
        state: LoopState | None = None,
        localiser: Localiser | None = None,
        mesher: Mesher | None = None,
    ) -> None:
        self.store = store
        self.robot = robot
        self.segmenter = segmenter
        self.config = config or MissionConfig()
        self.localiser: Localiser = localiser or CentroidLocaliser(
            surface_offset=self.config.surface_offset)
        self.mesher = mesher
        #: the current inspection's target views (mask, frame), for its box and mesh; frames
        #: are not checkpointed, so a resumed inspection has the views taken since the resume
        self.views: list[View] = []
        self.statements = tuple(statements)
        self.constructor = LSGConstructor(store, d_valid=self.config.d_valid,
                                          weights=self.config.weights)
        self.scans = ScanLog(store.path, max_range=self.config.vp_max_range)
        if state is None:
            pose = [float(v) for v in robot.pose()]
            state = LoopState(pose=pose, clock=float(robot.clock()), start_yaw=yaw_of(pose))
        self.state = state
        self._committed = state.copy()
        self.timer = Timer({p.value: 0.0 for p in Phase}, dict.fromkeys(COSTS, 0.0))
        self._pending_now: list[dict[str, Any]] = []
        self.wall_start = time.perf_counter()

    # ------------------------------------------------------------------ running
    @property
    def done(self) -> bool:
        """Whether the mission has finished."""
        return self.state.phase is Phase.DONE

    @property
    def mission_time(self) -> float:
        """Mission seconds now."""
        return float(self.robot.clock()) + self.state.idle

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
                                   "target": target, "detail": plain(detail)})

    def _phase(self, phase: Phase, sub: str = "", *, state: LoopState | None = None) -> None:
        st = state or self.state
        if st.phase is not phase:
            st.pending.append({"phase": event_phase(phase).value, "kind": "phase",
                               "target": st.target, "detail": {"from": st.phase.value,
                                                               "to": phase.value}})
        st.phase, st.sub = phase, sub

    def _records(self, pending: list[dict[str, Any]]) -> list[MissionEvent]:
        return [MissionEvent(event_phase(Phase(e["phase"])), e["kind"], target=e["target"],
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

        if takes_events(method):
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
                box = self.localiser.localise([(inst.mask, frame)], cls=inst.cls)
                if box is None or np.linalg.norm(box.centre - origin) > cfg.detection_range:
                    continue
                if box.spread > cfg.max_detection_spread:
                    continue  # the mask straddles the target and what lies behind it
                xyz = (float(box.centre[0]), float(box.centre[1]), float(box.centre[2]))
                out.append(Detection(inst.cls, xyz,
                                     float(inst.confidence), inst.area,
                                     (frame.intrinsics.width, frame.intrinsics.height),
                                     image=np.asarray(frame.rgb)))
        return out

    def _view_instances(self, frame: Frame) -> tuple[list[Instance], list[Instance]]:
        """A view pose's frame segmented once into (part instances, target instances)."""
        cfg = self.config
        targets = set(cfg.target_classes)
        with self._cost("perception"):
            found = self.segmenter.segment(frame, (*cfg.part_classes, *cfg.target_classes))
        return ([i for i in found if i.cls not in targets],
                [i for i in found if i.cls in targets])

    def _parts(self, frame: Frame, instances: Sequence[Instance]) -> list[PartObservation]:
        cfg = self.config
        st = self.state
        assert st.centre is not None
        reach = st.top + 2.0  # radius of the target's surface plus a margin, see _set_surface
        with self._cost("perception"):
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

    def _target_view(self, frame: Frame, instances: Sequence[Instance]) -> None:
        """Keep the inspected target's mask in ``frame`` (the union of the target-class
        instances whose centroid lies on the target) for its box and mesh."""
        cfg = self.config
        st = self.state
        if st.centre is None:
            return
        reach = st.centre[2] + 1.0
        with self._cost("perception"):
            mask = None
            for inst in instances:
                if inst.area < cfg.min_part_area:
                    continue
                loc = localise_instance(inst, frame)
                if loc is None or math.dist(loc.centre[:2], st.centre[:2]) > reach:
                    continue
                mask = inst.mask.copy() if mask is None else mask | inst.mask
            if mask is not None:
                self.views.append((mask, frame))

    def _finish_geometry(self, target: str) -> dict[str, Any]:
        """The inspected target's box fused from its views, and its mesh (when a mesher is
        given); the details of the ``geometry`` event."""
        node = self.store.node(target)
        cls = str(node.properties.get("class") or "") or None
        out: dict[str, Any] = {"views": len(self.views), "localiser":
                               type(self.localiser).__name__}
        with self._cost("perception"):
            box = self.localiser.localise(self.views, cls=cls) if self.views else None
        if box is not None:
            out.update(centre=box.centre.tolist(), extent=box.extent.tolist(), yaw=box.yaw,
                       inliers=box.inliers)
        if self.mesher is not None:
            if self.views:
                with self._cost("perception"):
                    mesh = self.mesher.mesh(target, self.views)
                out.update(mesh=mesh.path, vertices=mesh.vertices, mesh_reason=mesh.reason)
            else:
                out.update(mesh=None, vertices=0,
                           mesh_reason="no view of the target was segmented")
        self.views = []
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

    def _register(self, after: LoopState, dets: list[Detection], around: str | None) -> None:
        c = self.constructor
        phase = event_phase(self.state.phase)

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

    # ------------------------------------------------------------------ travel
    def _drive(self, waypoints: FloatArray, record: dict[str, Any] | None = None) -> bool:
        """Drive through waypoints; a blocked leg is re-planned with VP when ``record``."""
        flying = self.config.flying
        for wp in waypoints:
            z = float(wp[2]) if flying else None
            if self._move(wp[:2], yaw_of(wp), z):
                continue
            if record is None:
                return False
            self._scan()
            if not self._vp_to([np.asarray(wp[:3], dtype=np.float64)], record) or \
                    not self._move(wp[:2], yaw_of(wp), z):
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
                        key=lambda a: abs(wrap_angle(a - base)))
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
            self._move(here[:2], yaw_of(here), cfg.lowest_level)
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

    def _given_up_state(self, target: str, reason: str,
                        record: dict[str, Any] | None = None) -> LoopState:
        """The loop state after giving up ``target``: noted with its reason, back to ranking."""
        after = self.state.copy()
        pos = self.store.local_graph(Layer.TARGET).position_of(target)
        after.given_up.append({"target": target, "position": [float(v) for v in pos],
                               "reason": reason})
        if record is not None:
            after.travels.append(record)
        self._phase(Phase.PRUNE_AND_RANK, "rank", state=after)
        after.target = None
        return after

    def _give_up(self, target: str, reason: str, record: dict[str, Any] | None = None) -> None:
        st = self.state
        after = self._given_up_state(target, reason, record)

        phase = event_phase(st.phase)

        def write(t: float) -> None:
            records = self._records(self._pending_now)
            self._pending_now = []
            with self.store.transaction(t=t) as tx:
                tx.prune(target, reason=reason)
                for record in records:
                    tx.add(record)
                tx.add(MissionEvent(phase, "give_up", target=target, detail={"reason": reason}))

        self._commit(after, write, decision=True)


def extent_of(surface: Surface) -> float:
    """Largest distance across the surface's hull, metres."""
    lo, hi = np.min(surface.points[:, :2], axis=0), np.max(surface.points[:, :2], axis=0)
    return float(np.linalg.norm(hi - lo))


def event_phase(phase: Phase) -> EventPhase:
    return EventPhase.OPERATOR if phase is Phase.DONE else EventPhase(phase.value)


def takes_events(method: Callable[..., Any]) -> bool:
    try:
        return "events" in inspect.signature(method).parameters
    except (TypeError, ValueError):
        return False


def plain(value: Any) -> Any:
    """JSON-plain values (numpy scalars and arrays, tuples) for event details."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def last_write(store: MissionStore) -> float:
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
