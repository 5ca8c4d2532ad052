"""The FLIE mission loop: explore 360°, prune and rank, travel, inspect, explore locally, return
to base, then the operator's statements; over the ``Robot`` and ``Segmenter`` ports only.

Every step is a deterministic function of the loop state (:class:`LoopState`), the store's
committed graph and the world. A step ends with at most one store transaction; before it
commits, the state before and after it is written to ``loop.json`` in the mission directory, so
an interrupted mission resumes from its last commit (:meth:`MissionLoop.resume`).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from shapely.geometry import MultiPoint

from lsg_db import (
    Layer,
    MissionEvent,
    MissionStore,
    Status,
    ValidationError,
)
from lsg_db import Phase as EventPhase

from ..ports import Localiser, Mesher, Robot, Segmenter
from ._config import MissionConfig
from ._core import (
    CHECKPOINT_FILE,
    Restorable,
    extent_of,
    last_write,
    plain,
    wrap_angle,
    yaw_of,
)
from ._duplicates import Overlap, duplicate_of, footprint, inspected_areas
from ._inspect import (
    angle_about,
    next_view_pose,
)
from ._moves import MovingPhases
from ._phases import LoopState, Phase


class MissionLoop(MovingPhases):
    """One mission: the state machine over a robot, a segmenter and a mission store.

    Parameters
    ----------
    store
        The mission, open for writing.
    robot, segmenter
        The ports.
    localiser
        Where a detection and an inspected target are, from masked depth
        (:class:`~planner.ports.Localiser`; default: :class:`CentroidLocaliser`).
    mesher
        Fuses each inspected target's views into a mesh named in its node
        (:class:`~planner.ports.Mesher`; default: none).
    config
        Every parameter of the loop.
    statements
        Operator statements run after the return to base (the DSL's navigation forms).
    """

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
        localiser: Localiser | None = None,
        mesher: Mesher | None = None,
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
            return cls(store, robot, segmenter, config=config, statements=statements,
                       localiser=localiser, mesher=mesher)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            t = float(data["t"])
            before = LoopState.from_json(data["before"])
            after = LoopState.from_json(data["after"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ValidationError(f"{path} is not a readable loop checkpoint: {exc}") from exc
        state = after if last_write(store) >= t - 1e-9 else before
        if not isinstance(robot, Restorable):
            raise ValidationError(f"cannot resume with a {type(robot).__name__}: it cannot be "
                                  "put back at the mission's last pose")
        robot.restore(state.pose, clock=state.clock)
        return cls(store, robot, segmenter, config=config, statements=statements, state=state,
                   localiser=localiser, mesher=mesher)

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
        self.views = []
        surface = self._surface(self._scan())
        if surface is None:
            self._give_up(target, "no target surface in the range data near its estimate")
            return
        extent = extent_of(surface)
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
        part_instances, target_instances = self._view_instances(frame)
        parts = self._parts(frame, part_instances)
        self._target_view(frame, target_instances)
        if self._inspects_again():
            return
        pose = [float(v) for v in self.robot.pose()]
        after = st.copy()
        after.sub = "advance"
        after.level_poses += 1
        if after.first_xy is None:
            after.first_xy = [pose[0], pose[1], yaw_of(pose)]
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
            swept = st.swept + wrap_angle(angle_about(c, goal.xy) - angle_about(c, hxy))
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
                        st.swept += wrap_angle(angle_about(c, (float(new[0]), float(new[1])))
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
        target = st.target
        assert target is not None
        if not self._level0_bounds_area(target):
            # A false or degenerate detection: too few view poses to bound a polygon, so it
            # cannot become an inspected target. Prune it with its levels and poses.
            self._abandon(target, f"its inspection found {st.level_poses} view pose(s) on "
                                  "Level-0, too few to bound the target (a polygon needs "
                                  "three non-collinear poses)")
            return
        geometry = plain(self._finish_geometry(target))
        after = st.copy()
        self._phase(Phase.EXPLORE_LOCAL, "start", state=after)
        c = self.constructor
        level = c.current_level
        done = {"poses": st.level_poses, "closed": closed}

        def finished(ins: Any) -> list[MissionEvent]:
            return [MissionEvent(EventPhase.INSPECT, "level_complete", target=level, detail=done),
                    MissionEvent(EventPhase.INSPECT, "inspected", target=target,
                                 detail={"levels": ins.levels, "poses": ins.poses}),
                    MissionEvent(EventPhase.INSPECT, "geometry", target=target,
                                 detail=geometry)]

        self._commit(after, lambda t: self._call(
            c.finish_inspection, t, lambda **kw: c.finish_inspection(t, **kw), finished))


    def _inspects_again(self) -> bool:
        """Whether the inspection's first views fuse a box that is an inspected target again
        (:mod:`._duplicates`); then the inspection is abandoned, naming that target."""
        st = self.state
        cfg = self.config
        target = st.target
        if target is None or st.level != 0 or st.level_poses >= cfg.duplicate_views \
                or not self.views:
            return False
        cls = str(self.store.node(target).properties.get("class") or "") or None
        with self._cost("perception"):
            box = self.localiser.localise(self.views, cls=cls)
        if box is None:
            return False
        with self._cost("planning"):
            areas = inspected_areas(self.store, self.constructor.polygon)
            fp = footprint(box)
            hit = duplicate_of(fp, areas, overlap=cfg.duplicate_overlap)
        if hit is None:
            return False
        where = [round(v, 3) for v in fp.centre]
        self._abandon(target, _duplicate_reason(hit, len(self.views), where),
                      detail={"duplicate_of": hit.target, "rule": hit.rule,
                              "overlap": round(hit.fraction, 3), "centre": where,
                              "views": len(self.views)})
        self.views = []
        return True

    def _level0_bounds_area(self, target: str) -> bool:
        """Whether the target's Level-0 view poses span a polygon (the inspected target's
        footprint the paper's traversal rule tests against)."""
        levels = self.store.local_graph(Layer.LEVEL, target)
        level0 = next((node for node, label in zip(levels.ids, levels.labels, strict=True)
                       if label == "Level-0"), None)
        if level0 is None:
            return False
        xy = self.store.local_graph(Layer.POSE, level0).positions[1:, :2]
        return len(xy) >= 3 and float(MultiPoint(xy.tolist()).convex_hull.area) > 1e-6

    def _abandon(self, target: str, reason: str, *,
                 detail: dict[str, Any] | None = None) -> None:
        after = self._given_up_state(target, reason)
        c = self.constructor
        record = {"reason": reason, **(detail or {})}
        self._commit(after, lambda t: self._call(
            c.abandon_inspection, t,
            lambda **kw: c.abandon_inspection(t, reason=reason, **kw),
            lambda tid: [MissionEvent(EventPhase.INSPECT, "give_up", target=tid,
                                      detail=record)]), decision=True)


def _duplicate_reason(hit: Overlap, views: int, where: list[float]) -> str:
    seen = f"its first {views} view(s) fuse a box at ({where[0]:g}, {where[1]:g})"
    if hit.rule == "polygon":
        return (f"{seen}, inside the view-pose polygon of inspected target {hit.target} (a "
                "second detection of that target)")
    return (f"{seen} with {hit.fraction:.0%} of its footprint inside inspected target "
            f"{hit.target}'s (a second detection of that target)")
