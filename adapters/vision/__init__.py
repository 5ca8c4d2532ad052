"""Learned perception: a torch segmenter trained on the simulator, OpenCV instances and
Open3D geometry (target boxes from masked depth, TSDF meshes).

Needs the ``vision`` extra (``pip install 'lsg-db[vision]'``). Every name is imported on first
use, so ``import adapters.vision`` imports neither torch, OpenCV nor Open3D.
"""

from __future__ import annotations

import importlib
from typing import Any

from ._errors import (
    INSTALL_HINT,
    FrameError,
    ModelFileError,
    ModelNotFoundError,
    require_vision,
)

__all__ = [
    "INSTALL_HINT",
    "MIN_MESH_VERTICES",
    "SHIPPED_MODEL",
    "SIM_CLASSES",
    "ClassSet",
    "Evaluation",
    "FrameError",
    "LabelledFrame",
    "LearnedInstance",
    "LearnedSegmenter",
    "LoadedModel",
    "ModelFileError",
    "ModelNotFoundError",
    "Open3DLocaliser",
    "Prediction",
    "ProgressBar",
    "SegNet",
    "TargetBox",
    "TargetMesher",
    "TrainResult",
    "check_class_weight",
    "downsample",
    "evaluate",
    "file_sha256",
    "integrate_tsdf",
    "load_dataset",
    "load_model",
    "localise_target",
    "parse_seeds",
    "require_vision",
    "ring_poses",
    "save_model",
    "scene_frames",
    "train",
    "train_dataset",
    "write_dataset",
    "write_mesh",
]

_LAZY = {
    "SIM_CLASSES": "_classes",
    "ClassSet": "_classes",
    "LabelledFrame": "_data",
    "load_dataset": "_data",
    "parse_seeds": "_data",
    "ring_poses": "_data",
    "downsample": "_data",
    "scene_frames": "_data",
    "write_dataset": "_data",
    "SegNet": "_net",
    "SHIPPED_MODEL": "_model_file",
    "LoadedModel": "_model_file",
    "load_model": "_model_file",
    "file_sha256": "_model_file",
    "save_model": "_model_file",
    "ProgressBar": "_train",
    "TrainResult": "_train",
    "check_class_weight": "_train",
    "train": "_train",
    "train_dataset": "_train",
    "LearnedInstance": "_segmenter",
    "LearnedSegmenter": "_segmenter",
    "Prediction": "_segmenter",
    "Evaluation": "_evaluate",
    "evaluate": "_evaluate",
    "TargetBox": "_geometry",
    "Open3DLocaliser": "_geometry",
    "TargetMesher": "_geometry",
    "MIN_MESH_VERTICES": "_geometry",
    "localise_target": "_geometry",
    "integrate_tsdf": "_geometry",
    "write_mesh": "_geometry",
}

_NEEDS = {"_net": ("torch",), "_model_file": ("torch",), "_train": ("torch",),
          "_segmenter": ("torch", "cv2"), "_evaluate": ("torch", "cv2"),
          "_geometry": ("open3d",)}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'adapters.vision' has no attribute {name!r}")
    require_vision(*_NEEDS.get(module, ()))
    return getattr(importlib.import_module(f".{module}", __name__), name)
