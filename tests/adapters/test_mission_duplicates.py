"""A second detection of one object under another class, registered where both prune rules miss
it, is not inspected again: its inspection's first views fuse a box inside the inspected
target's view-pose polygon, and the inspection is abandoned naming that target.

The scene is the simulator's showroom truck (``lsg sim truth showroom:truck`` is the
reference: one object). The segmenter is the renderer's masks; in every exploration frame it
also reports the truck's mask as a ``car`` (a second class for the same pixels), and that
detection's estimate is misplaced to 3 m beyond the truck's far end: farther than ``d_valid``
from the truck's estimate and outside its polygon, yet near enough that an inspection there
finds the truck's surface (what happened to truck-18, a car, in small-city). Everything else
(the inspection's views, their masks and boxes) is the real pipeline's.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from adapters._cmd_mission import _CAMERA, _LIDAR_RANGE, _LIDAR_RES_DEG
from adapters.segmenters import PART_CLASSES, GroundTruthSegmenter
from adapters.sim_robot import SimRobot
from lsg_db import Layer, MissionStore, Status
from planner.mission import CentroidLocaliser, MissionConfig, MissionLoop
from planner.ports import Box, Frame, Instance, View
from sim import CameraModel, LidarModel, RobotKind

SCENE, SEED = "showroom:truck", 2
REAL, SECOND = "truck", "car"
MATCH_M = 3.0  # an inspected target within this of the truth object is an inspection of it


def _truth() -> dict[str, Any]:
    """The one object of the scene, from ``lsg sim truth`` (a separate process)."""
    done = subprocess.run(
        [sys.executable, "-c", "import sys; from adapters._cli import main; "
         "sys.exit(main(sys.argv[1:]))", "sim", "truth", SCENE, "--seed", str(SEED), "--json"],
        capture_output=True, text=True, check=True, timeout=120)
    [target] = json.loads(done.stdout)["targets"]
    return dict(target)


class SecondClass:
    """The renderer's masks, plus in exploration frames (asked for target classes only) each
    ``REAL`` instance again as ``SECOND``; remembers those masks for :class:`Misplaced`."""

    def __init__(self, inner: GroundTruthSegmenter) -> None:
        self.inner = inner
        self.injected: list[np.ndarray] = []  # kept alive: their ids are never reused

    def segment(self, frame: Frame, classes: Collection[str]) -> list[Instance]:
        found = self.inner.segment(frame, classes)
        if set(classes) & set(PART_CLASSES):
            return found  # a view pose's frame: only what the renderer sees
        extra = [Instance(SECOND, 0.6, inst.mask.copy()) for inst in found if inst.cls == REAL]
        self.injected.extend(inst.mask for inst in extra)
        return found + extra


class Misplaced:
    """The centroid localiser, but a view of an injected mask is put at ``where``."""

    def __init__(self, base: CentroidLocaliser, segmenter: SecondClass,
                 where: tuple[float, float]) -> None:
        self.base, self.segmenter, self.where = base, segmenter, where

    def localise(self, views: Sequence[View], *, cls: str | None = None) -> Box | None:
        box = self.base.localise(views, cls=cls)
        if box is None or not any(mask is m for mask, _ in views for m in self.segmenter.injected):
            return box
        centre = np.array([self.where[0], self.where[1], box.centre[2]])
        return Box(centre, box.extent, box.yaw, box.points, box.inliers, box.spread)


def _run(tmp_path: Path, truth: dict[str, Any], *, duplicate_views: int) -> Path:
    x, y = truth["position"][:2]
    yaw = truth["yaw"]
    axis = (math.cos(yaw), math.sin(yaw))
    half = max(abs((q["position"][0] - x) * axis[0] + (q["position"][1] - y) * axis[1])
               for q in truth["parts"])  # the bumpers: its ends
    reach = half + 3.0
    where = (x + reach * math.cos(yaw), y + reach * math.sin(yaw))
    robot = SimRobot.launch(SCENE, kind=RobotKind.GROUND, seed=SEED,
                            camera=CameraModel.d455(*_CAMERA),
                            lidar=LidarModel(horizontal_resolution_deg=_LIDAR_RES_DEG,
                                             max_range=_LIDAR_RANGE))
    config = MissionConfig(part_classes=PART_CLASSES, robot_radius=robot.spec.radius,
                           duplicate_views=duplicate_views)
    segmenter = SecondClass(GroundTruthSegmenter(robot.world))
    localiser = Misplaced(CentroidLocaliser(surface_offset=config.surface_offset), segmenter,
                          where)
    path = tmp_path / f"m-{duplicate_views}"
    try:
        with MissionStore.create(path) as store:
            MissionLoop(store, robot, segmenter, config=config, localiser=localiser).run()
    finally:
        robot.close()
    return path


def _geometry(store: MissionStore) -> dict[str, dict[str, Any]]:
    out = {}
    for event in store.events(kind="geometry").to_pylist():
        detail = event["detail"]
        out[event["target"]] = json.loads(detail) if isinstance(detail, str) else detail
    return out


def _inspections_of(store: MissionStore, truth: dict[str, Any]) -> list[str]:
    """Inspected targets whose fused box (or, without one, estimate) is the truth object."""
    targets = store.local_graph(Layer.TARGET)
    geometry = _geometry(store)
    xy = truth["position"][:2]
    out = []
    for tid in store.targets(Status.INSPECTED):
        centre = geometry.get(tid, {}).get("centre") or targets.position_of(tid).tolist()
        if math.dist(centre[:2], xy) <= MATCH_M:
            out.append(tid)
    return out


@pytest.fixture(scope="module")
def truth() -> dict[str, Any]:
    target = _truth()
    assert target["class"] == REAL
    return target


@pytest.mark.slow
def test_a_second_detection_under_another_class_is_not_inspected_again(
        tmp_path: Path, truth: dict[str, Any]) -> None:
    path = _run(tmp_path, truth, duplicate_views=MissionConfig().duplicate_views)
    with MissionStore.open(path, read_only=True) as store:
        [inspected] = _inspections_of(store, truth)
        assert store.targets(Status.INSPECTED) == [inspected]
        node = store.node(inspected)
        assert node.properties["class"] == REAL
        # the second detection was registered beyond both prune rules' reach ...
        seconds = [t for t in store.targets(Status.PRUNED)
                   if store.node(t).properties["class"] == SECOND]
        ring = Polygon([tuple(p) for p in node.properties["polygon"]])
        here = node.properties["position"][:2]
        escaped = [t for t in seconds
                   if math.dist(store.node(t).properties["position"][:2], here)
                   > MissionConfig().d_valid
                   and not ring.covers(Point(*store.node(t).properties["position"][:2]))]
        assert escaped, "the scene did not reproduce a detection both prune rules miss"
        # ... its inspection was opened, then abandoned as a second inspection of the truck
        gave_up = {e["target"]: json.loads(e["detail"]) if isinstance(e["detail"], str)
                   else e["detail"] for e in store.events(kind="give_up").to_pylist()}
        abandoned = [t for t in escaped if gave_up.get(t, {}).get("duplicate_of") == inspected]
        assert abandoned, gave_up
        detail = gave_up[abandoned[0]]
        assert detail["rule"] in ("polygon", "footprint")
        assert inspected in detail["reason"] and "second detection" in detail["reason"]
        assert math.dist(detail["centre"], truth["position"][:2]) <= MATCH_M
        opened = {e["target"] for e in store.events(kind="level_open").to_pylist()}
        assert any(store.node(level).parent == abandoned[0] for level in opened
                   if level is not None)


@pytest.mark.slow
def test_without_the_rule_the_object_is_inspected_twice(tmp_path: Path,
                                                        truth: dict[str, Any]) -> None:
    """The scene's gap is real: with the check off, both detections are inspected and both
    inspections are of the one object the simulator holds."""
    path = _run(tmp_path, truth, duplicate_views=0)
    with MissionStore.open(path, read_only=True) as store:
        twice = _inspections_of(store, truth)
        assert len(twice) == 2
        assert sorted(store.node(t).properties["class"] for t in twice) == sorted([REAL, SECOND])
        assert not any(e["kind"] == "give_up" and "second detection" in str(e["detail"])
                       for e in store.events().to_pylist())
