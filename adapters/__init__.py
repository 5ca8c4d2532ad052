"""Driving and driven adapters: the ``lsg`` command line, the simulated robot, segmenters and
3-D localisation of detections (and, as they arrive, Spot and visualisation).

The simulator-backed names need the ``sim`` extra; they are imported on first use, so
``import adapters`` works without pybullet and a missing extra is reported when it matters.
"""

from __future__ import annotations

import importlib
from typing import Any

from ._cli import main
from ._cmd_info import format_lsg
from .localise import Localisation, backproject, localise, localise_instance

__all__ = [
    "PART_CLASSES",
    "TARGET_CLASSES",
    "GroundTruthSegmenter",
    "Localisation",
    "NoiseModel",
    "SimFrame",
    "SimRobot",
    "backproject",
    "format_lsg",
    "localise",
    "localise_instance",
    "main",
]

_LAZY = {
    "SimRobot": "sim_robot",
    "SimFrame": "sim_robot",
    "GroundTruthSegmenter": "segmenters",
    "NoiseModel": "segmenters",
    "TARGET_CLASSES": "segmenters",
    "PART_CLASSES": "segmenters",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'adapters' has no attribute {name!r}")
    return getattr(importlib.import_module(f".{module}", __name__), name)
