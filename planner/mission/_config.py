"""One typed configuration of the FLIE mission loop."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from lsg_db import UtilityWeights, ValidationError

__all__ = ["MissionConfig"]

_TARGET_CLASSES = ("car", "truck", "house")


@dataclass(frozen=True)
class MissionConfig:
    """Every parameter of the mission loop, with the paper's values where it gives them.

    Attributes
    ----------
    d_valid
        Prune neighbourhood, metres (paper: 5 m).
    weights
        Utility weights ``S_p, S_a, S_n`` (paper: unspecified; equal weights).
    target_classes
        Classes detected while exploring (paper: car, truck).
    part_classes
        Classes segmented at view poses; empty means every class the segmenter knows that is
        not a target class (given by the runner).
    safety_distance
        Stand-off of view poses from the target's visible surface, metres (FLIE's safety
        distance; the paper gives none: 2.5 m keeps a D455 frame on a car's side).
    min_safety_distance
        Closest stand-off tried where obstacles leave no room at ``safety_distance``.
    step
        Arc length between consecutive view poses along the stand-off contour, metres; with
        an 87° camera at 2.5 m this keeps ~60 % overlap between frames.
    max_poses_per_level
        A level ends here even if the robot has not come back to its first pose.
    level_spacing, lowest_level
        Height between inspection levels of a flying robot, and its lowest level, metres.
    flying
        Whether the robot can climb levels (a ground robot inspects one level).
    robot_radius, obstacle_margin
        A view pose keeps ``robot_radius + obstacle_margin`` from every non-target range point.
    surface_gap
        Range points closer than this belong to the same surface cluster, metres.
    search_radius
        How far from a target's estimate range points are searched for its surface, metres.
    explore_headings
        Frames of the initial 360° survey (and of each local survey station).
    local_stations, local_offset
        Local exploration: stations on a circle ``local_offset`` beyond the stand-off contour.
    min_detection_area, min_part_area
        Smallest mask (pixels) registered as a target / kept as a feature.
    max_detection_spread
        A detection whose inlier points spread (RMS) more than this is not registered: its mask
        straddles the target and the background, metres.
    max_target_extent
        A surface at a candidate's estimate larger than this across is no target (a building
        behind a misplaced estimate): the candidate is given up, metres.
    surface_offset
        A detection's estimate is the centre of the target's visible surface, which lies on its
        near faces; the estimate is moved this far on along the (horizontal) viewing ray,
        about half a car's width-to-length, metres.
    detection_range
        Detections whose estimate is farther than this from the camera are not registered.
    max_travel_attempts
        Volumetric re-plans of one travel before the target is given up.
    vp_voxel, vp_risk
        Volumetric planner's voxel size and risk factor (paper: 0.8 m, 2).
    vp_max_range, vp_scans
        Range kept from each scan, and how many latest scans build the VP map.
    decision_s
        Mission seconds a decision (prune, rank) takes; keeps commit times strictly increasing.
    duplicate_views, duplicate_overlap
        An inspection's first ``duplicate_views`` (6) Level-0 view poses fuse the target's box;
        when its centre lies in an inspected target's view-pose polygon, or at least
        ``duplicate_overlap`` of its footprint lies in that target's fused footprint, the
        inspection is of that target again (a second detection of it, perhaps under another
        class, registered beyond the prune rules' reach) and is abandoned. 0 views: never.
    """

    d_valid: float = 5.0
    weights: UtilityWeights = field(default_factory=UtilityWeights)
    target_classes: tuple[str, ...] = ("car", "truck")
    part_classes: tuple[str, ...] = ()
    safety_distance: float = 2.5
    min_safety_distance: float = 1.0
    step: float = 1.6
    max_poses_per_level: int = 48
    level_spacing: float = 1.5
    lowest_level: float = 1.0
    flying: bool = False
    robot_radius: float = 0.55
    obstacle_margin: float = 0.2
    surface_gap: float = 0.7
    search_radius: float = 6.0
    explore_headings: int = 12
    local_stations: int = 4
    local_offset: float = 5.0
    min_detection_area: int = 60
    min_part_area: int = 30
    detection_range: float = 40.0
    surface_offset: float = 1.0
    max_detection_spread: float = 2.5
    max_target_extent: float = 12.0
    max_travel_attempts: int = 4
    vp_voxel: float = 0.8
    vp_risk: int = 2
    vp_max_range: float = 30.0
    vp_scans: int = 40
    decision_s: float = 0.01
    duplicate_views: int = 6
    duplicate_overlap: float = 0.5

    def __post_init__(self) -> None:
        positive = ("d_valid", "safety_distance", "min_safety_distance", "step", "level_spacing",
                    "robot_radius", "surface_gap", "search_radius", "local_offset",
                    "detection_range", "max_detection_spread", "max_target_extent",
                    "vp_voxel", "vp_max_range", "decision_s")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValidationError(f"must be a positive number, got {value!r}",
                                      record="MissionConfig", field=name)
        counts = ("max_poses_per_level", "explore_headings", "max_travel_attempts", "vp_scans",
                  "local_stations")
        for name in counts:
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValidationError(f"must be a positive integer, got {value!r}",
                                      record="MissionConfig", field=name)
        if isinstance(self.duplicate_views, bool) or not isinstance(self.duplicate_views, int) \
                or self.duplicate_views < 0:
            raise ValidationError(f"must be a whole number of at least 0, got "
                                  f"{self.duplicate_views!r}", record="MissionConfig",
                                  field="duplicate_views")
        if isinstance(self.duplicate_overlap, bool) or not isinstance(
                self.duplicate_overlap, (int, float)) or not 0 < self.duplicate_overlap <= 1:
            raise ValidationError(f"must be a number in (0, 1], got {self.duplicate_overlap!r}",
                                  record="MissionConfig", field="duplicate_overlap")
        if self.min_safety_distance > self.safety_distance:
            raise ValidationError("must not exceed safety_distance", record="MissionConfig",
                                  field="min_safety_distance")
        if self.min_safety_distance <= self.robot_radius:
            raise ValidationError("must exceed robot_radius", record="MissionConfig",
                                  field="min_safety_distance")
        if not self.target_classes:
            raise ValidationError("needs at least one class", record="MissionConfig",
                                  field="target_classes")
        if not isinstance(self.weights, UtilityWeights):
            raise ValidationError("must be UtilityWeights", record="MissionConfig",
                                  field="weights")

    def to_json(self) -> dict[str, object]:
        """Plain values (for the mission manifest and the report)."""
        out: dict[str, object] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, UtilityWeights):
                value = {"proximity": value.proximity, "area": value.area,
                         "centrality": value.centrality}
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out
