"""pybullet simulation of urban inspection scenes.

Procedural cars, pickup trucks and houses with one link per inspectable part, buildings and
walls as obstacles, scenarios with ground truth, kinematic robots, an RGB-D camera with part
segmentation and a VLP-16-like LiDAR. The simulator knows nothing of LSG.

Needs the ``sim`` extra (pybullet), which is imported lazily on first use of a world.
"""

from __future__ import annotations

import importlib.util

from ._errors import (
    INSTALL_HINT,
    ConfigError,
    InvalidPoseError,
    ScenarioError,
    SimError,
    SimUnavailableError,
    UnknownClassError,
    UnknownScenarioError,
    WorldClosedError,
)

if importlib.util.find_spec("pybullet") is None:
    raise SimUnavailableError(
        f"the simulator needs pybullet, which is not installed: {INSTALL_HINT}"
    )

from ._assets import (
    ObstacleKind,
    ObstacleSpec,
    PartClass,
    PartSpec,
    Road,
    Solid,
    SolidKind,
    TargetClass,
    TargetSpec,
    make_car,
    make_house,
    make_target,
    make_truck,
)
from ._colour import colourise_depth, colourise_segmentation, part_colour
from ._geometry import (
    as_pose7,
    look_at,
    matrix_to_quat,
    quat_from_euler,
    quat_from_yaw,
    quat_multiply,
    quat_to_matrix,
    yaw_of,
)
from ._robots import KinematicRobot, MoveOutcome, MoveStatus, RobotKind, RobotSpec
from ._scenarios import (
    SCENARIO_NAMES,
    PartTruth,
    Scenario,
    TargetTruth,
    campus_two_cars,
    random_city,
    scenario,
    showroom,
    small_city,
)
from ._sensors import SKY_COLOUR, CameraImage, CameraModel, LidarModel, LidarScan
from ._world import (
    MAX_RAYS_PER_BATCH,
    BodyInfo,
    BodyKind,
    Contact,
    PartRef,
    RayHits,
    World,
)

__all__ = [
    "MAX_RAYS_PER_BATCH",
    "SCENARIO_NAMES",
    "SKY_COLOUR",
    "BodyInfo",
    "BodyKind",
    "CameraImage",
    "CameraModel",
    "ConfigError",
    "Contact",
    "InvalidPoseError",
    "KinematicRobot",
    "LidarModel",
    "LidarScan",
    "MoveOutcome",
    "MoveStatus",
    "ObstacleKind",
    "ObstacleSpec",
    "PartClass",
    "PartRef",
    "PartSpec",
    "PartTruth",
    "RayHits",
    "Road",
    "RobotKind",
    "RobotSpec",
    "Scenario",
    "ScenarioError",
    "SimError",
    "SimUnavailableError",
    "Solid",
    "SolidKind",
    "TargetClass",
    "TargetSpec",
    "TargetTruth",
    "UnknownClassError",
    "UnknownScenarioError",
    "World",
    "WorldClosedError",
    "as_pose7",
    "campus_two_cars",
    "colourise_depth",
    "colourise_segmentation",
    "look_at",
    "make_car",
    "make_house",
    "make_target",
    "make_truck",
    "matrix_to_quat",
    "part_colour",
    "quat_from_euler",
    "quat_from_yaw",
    "quat_multiply",
    "quat_to_matrix",
    "random_city",
    "scenario",
    "showroom",
    "small_city",
    "yaw_of",
]
