"""The FLIE mission loop over the ``Robot`` and ``Segmenter`` ports.

>>> loop = MissionLoop(store, robot, segmenter, config=MissionConfig())   # doctest: +SKIP
>>> loop.run()                                                            # doctest: +SKIP
True
"""

from __future__ import annotations

from ._config import MissionConfig
from ._core import CHECKPOINT_FILE, COSTS, Restorable
from ._inspect import Surface, ViewGoal, level_heights, next_view_pose, surface_near
from ._localise import CentroidLocaliser, Localisation, backproject, localise, localise_instance
from ._loop import MissionLoop
from ._meshes import missing_meshes, sweep_meshes
from ._phases import LoopState, Phase
from ._scans import ScanLog, VolumetricLeg, plan_leg
from ._summary import MissionSummary, TargetSummary, summarise

__all__ = [
    "CHECKPOINT_FILE",
    "COSTS",
    "CentroidLocaliser",
    "Localisation",
    "LoopState",
    "MissionConfig",
    "MissionLoop",
    "MissionSummary",
    "Phase",
    "Restorable",
    "ScanLog",
    "Surface",
    "TargetSummary",
    "ViewGoal",
    "VolumetricLeg",
    "backproject",
    "level_heights",
    "localise",
    "localise_instance",
    "missing_meshes",
    "next_view_pose",
    "plan_leg",
    "summarise",
    "surface_near",
    "sweep_meshes",
]
