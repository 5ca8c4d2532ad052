"""The moving phases: local exploration, return to base and the operator's statements."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lsg_db import Layer, LSGError, Status, ValidationError
from lsg_db import Phase as EventPhase

from .. import Terminal, plan_route
from ._core import LoopCore, plain, yaw_of
from ._phases import Phase

__all__ = ["MovingPhases"]


class MovingPhases(LoopCore):
    """Local exploration, return to base and operator statements."""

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
                self._move(here[:2], yaw_of(here), cfg.lowest_level)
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
            st.start_yaw = yaw_of(now)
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
        if not self._move(goal[:2], yaw_of(goal), z):
            record: dict[str, Any] = {"to": best, "phase": Phase.EXPLORE_LOCAL.value,
                                      "hp": None, "vp": []}
            self._scan()
            self._vp_to([np.array(goal[:3])], record)
            if math.dist(self.robot.pose()[:2], goal[:2]) < 0.3:
                self._move(goal[:2], yaw_of(goal), z)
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
        reached = ok and self._move(base[:2], yaw_of(base),
                                    float(base[2]) if self.config.flying else None)
        if not reached:
            self._scan()
            reached = self._vp_to([np.array(base[:3])], record)
            if reached:
                self._move(base[:2], yaw_of(base), float(base[2]) if self.config.flying else None)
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
                              "target": target, "detail": plain({k: query.get(k) for k in (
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

