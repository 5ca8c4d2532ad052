"""Planning over the LSG: hierarchical routes through the nested local graphs, and the ports
through which the mission loop talks to robots and perception.

:class:`Terminal` is :class:`lsg_db.Terminal` (and :class:`dsl.Terminal`): one type from the
query language's resolver to the :class:`Route` the planner returns.

>>> from lsg_db import Layer
>>> from planner import Terminal, plan_route
>>> robot_pose = store.local_graph(Layer.POSE, "car-0/Level-0").poses[-1]  # car-0's last pose
>>> route = plan_route(store, robot_pose, Terminal("car-1", "car-1/Level-0",
...                                                 "car-1/Level-0/pose-10"))
>>> [(s.layer.value, s.parent) for s in route.segments]
[('pose', 'car-0/Level-0'), ('target', 'spot'), ('pose', 'car-1/Level-0')]
>>> route.landmarks, round(route.length, 3)
(('car-0', 'car-1'), 32.134)
"""

from __future__ import annotations

from lsg_db import Terminal

from ._hierarchical import localise, plan_route, shortest_path
from ._route import Leg, NoRouteError, Place, PlanningError, Route, Segment
from ._volumetric import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    CostField,
    OccupancyGrid,
    VolumetricMap,
    VolumetricPath,
    cost_field,
    occupancy_from_octomap,
    occupancy_from_scans,
    plan_volumetric,
    volumetric_map,
)
from .ports import Frame, Instance, Intrinsics, MoveResult, Robot, Segmenter, as_pose

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "CostField",
    "Frame",
    "Instance",
    "Intrinsics",
    "Leg",
    "MoveResult",
    "NoRouteError",
    "OccupancyGrid",
    "Place",
    "PlanningError",
    "Robot",
    "Route",
    "Segment",
    "Segmenter",
    "Terminal",
    "VolumetricMap",
    "VolumetricPath",
    "as_pose",
    "cost_field",
    "localise",
    "occupancy_from_octomap",
    "occupancy_from_scans",
    "plan_route",
    "plan_volumetric",
    "shortest_path",
    "volumetric_map",
]
