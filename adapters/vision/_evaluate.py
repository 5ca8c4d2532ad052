"""Evaluation of a learned segmenter on frames rendered from a scene it never saw."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.ports import Frame, Intrinsics

from ._classes import ClassSet
from ._data import LabelledFrame, scene_frames
from ._segmenter import LearnedSegmenter

__all__ = ["Evaluation", "confusion", "evaluate", "iou_from_confusion"]


@dataclass(frozen=True)
class Evaluation:
    """Per-class IoU over a scene's frames.

    Attributes
    ----------
    miou
        Mean IoU over the target and part classes present in the ground truth.
    per_class
        IoU of each such class.
    frames
        Frames evaluated.
    ms_per_frame
        Median inference time, milliseconds (at the frames' resolution).
    """

    miou: float
    per_class: dict[str, float]
    frames: int
    ms_per_frame: float
    scenario: str
    seed: int
    resolution: tuple[int, int]

    def as_json(self) -> dict[str, Any]:
        """The JSON object ``lsg perception eval --json`` prints."""
        return {"miou": round(self.miou, 4),
                "per_class": {k: round(v, 4) for k, v in self.per_class.items()},
                "frames": self.frames, "ms_per_frame": round(self.ms_per_frame, 2),
                "scenario": self.scenario, "seed": self.seed,
                "resolution": list(self.resolution)}


def confusion(truth: NDArray[np.uint8], pred: NDArray[np.uint8], n: int) -> NDArray[np.int64]:
    """``n x n`` confusion counts, rows the truth."""
    idx = truth.astype(np.int64).ravel() * n + pred.astype(np.int64).ravel()
    out: NDArray[np.int64] = np.bincount(idx, minlength=n * n).reshape(n, n)
    return out


def iou_from_confusion(cm: NDArray[np.int64], names: tuple[str, ...]) -> dict[str, float]:
    """IoU of labels 1.. (named ``names``) that occur in the truth."""
    tp = np.diag(cm).astype(np.float64)
    fp = cm.sum(0) - tp
    fn = cm.sum(1) - tp
    out: dict[str, float] = {}
    for i, name in enumerate(names, start=1):
        if cm[i].sum() > 0:
            out[name] = float(tp[i] / (tp[i] + fp[i] + fn[i]))
    return out


def _frame(f: LabelledFrame, intr: Intrinsics) -> Frame:
    return Frame(f.rgb, f.depth, intr, f.pose, 0.0)


def evaluate(segmenter: LearnedSegmenter, scenario: str, seed: int, *,
             frames: int | None = None, width: int = 320, height: int = 240,
             progress: Callable[[int, int, str], None] | None = None) -> Evaluation:
    """Render a scene's mission-like views and compare the predicted labels with the truth.

    Parameters
    ----------
    frames
        Evaluate this many frames spread evenly over the scene's views (``None``: all).
    width, height
        Resolution of the rendered frames (the mission camera's).
    """
    from sim import CameraModel

    cam = CameraModel.d455(width, height)
    intr = Intrinsics(cam.fx, cam.fy, cam.cx, cam.cy, width, height)
    views = list(scene_frames(scenario, seed, width=width, height=height, frames=frames))
    cs: ClassSet = segmenter.classes
    cm_t = np.zeros((cs.n_target_labels,) * 2, dtype=np.int64)
    cm_p = np.zeros((cs.n_part_labels,) * 2, dtype=np.int64)
    times: list[float] = []
    for i, v in enumerate(views):
        pred = segmenter.predict(_frame(v, intr))
        times.append(pred.seconds)
        cm_t += confusion(v.target, pred.target, cs.n_target_labels)
        cm_p += confusion(v.part, pred.part, cs.n_part_labels)
        if progress is not None:
            progress(i + 1, len(views), "frames")
    per = iou_from_confusion(cm_t, cs.targets) | iou_from_confusion(cm_p, cs.parts)
    miou = float(np.mean(list(per.values()))) if per else 0.0
    return Evaluation(miou, per, len(views), 1000.0 * float(np.median(times)), scenario, seed,
                      (width, height))
