"""The learned segmenter: a :class:`SegNet` behind the :class:`planner.ports.Segmenter` port."""

from __future__ import annotations

import time
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch.nn import functional as F

from lsg_db import ValidationError
from planner.ports import Frame, Instance
from sim import UnknownClassError

from ..localise import backproject
from ._checks import check_frame
from ._classes import TARGET_LENGTH_M, UNIQUE_PART_CLASSES
from ._model_file import LoadedModel, load_model
from ._net import to_input
from ._structure import structured_parts, vehicle_majority

__all__ = ["LearnedInstance", "LearnedSegmenter", "Prediction"]


@dataclass(frozen=True, eq=False)
class LearnedInstance(Instance):
    """An instance from a connected component of a predicted class.

    Attributes
    ----------
    bbox
        ``x, y, width, height`` of the component, pixels.
    contour
        Kx2 int32 outer contour (x, y) of the component.
    """

    bbox: tuple[int, int, int, int] = (0, 0, 0, 0)
    contour: NDArray[np.int32] = field(default_factory=lambda: np.zeros((0, 2), np.int32))


@dataclass(frozen=True, eq=False)
class Prediction:
    """Per-pixel output at the frame's resolution.

    Attributes
    ----------
    target, part
        HxW uint8 labels (0: background; parts only on target pixels).
    target_conf, part_conf
        HxW float32 softmax probability of the chosen label.
    seconds
        Wall time of the prediction.
    """

    target: NDArray[np.uint8]
    part: NDArray[np.uint8]
    target_conf: NDArray[np.float32]
    part_conf: NDArray[np.float32]
    seconds: float


class LearnedSegmenter:
    """Instance segmentation by a network trained on the simulator's renders.

    Target classes (``car``, ``truck``, ``house``) give one instance per connected component
    of the class; part classes give one per component inside a target, with
    :attr:`Instance.part` set where the class names a single part (``hood``, a door).

    Parameters
    ----------
    model
        Checkpoint path or a loaded model; ``None`` loads the shipped one
        (``models/segnet-sim-v4.pt``).
    min_area_px
        Part components smaller than this (at the frame's resolution) are dropped.
    min_confidence
        Part components whose mean confidence is below this are dropped.
    min_target_area_px, min_target_confidence
        The same for target components (car, truck, house). Stricter by default: on the
        unseen seed 101 they cut the target instances that are mostly another class or
        background from 22 of 66 to 10 of 49 and miss no true target of 300 pixels or more.
    threads
        torch threads (``None``: torch's default).
    mirror
        Also segment the mirror image and average the two (left and right doors swapped
        back): steadier labels for about twice the network's time.
    structure
        Impose the targets' structure (:mod:`adapters.vision._structure`): every blob of
        vehicle pixels takes its majority vehicle class; each target component takes its
        majority class and only that class's parts; each vehicle's front/back part pairs
        (hood and trunk, bumpers, windshield and rear window, diagonal doors) are decided
        together from the blobs' positions along the vehicle's axis in the frame's depth,
        with the head and tail lights as the strongest evidence. On the unseen seed 101 it
        lifts v2 from mIoU 0.507 to 0.596 (``models/README.md``).

    Raises
    ------
    ValidationError
        If ``mirror`` or ``structure`` is not a bool.
    """

    def __init__(self, model: str | Path | LoadedModel | None = None, *,
                 min_area_px: int = 20, min_confidence: float = 0.3,
                 min_target_area_px: int = 100, min_target_confidence: float = 0.5,
                 threads: int | None = None, mirror: bool = True,
                 structure: bool = True) -> None:
        for name, value in (("mirror", mirror), ("structure", structure)):
            if not isinstance(value, bool):
                raise ValidationError(f"{name} must be True or False, got {value!r}",
                                      field=name)
        self.model = model if isinstance(model, LoadedModel) else load_model(model)
        self.min_area_px = int(min_area_px)
        self.min_confidence = float(min_confidence)
        self.min_target_area_px = int(min_target_area_px)
        self.min_target_confidence = float(min_target_confidence)
        self.mirror = mirror
        self.structure = structure
        self._mirror_lut = torch.tensor(self.model.classes.mirror_lut(), dtype=torch.long)
        if threads is not None:
            torch.set_num_threads(threads)
        self.classes = self.model.classes
        self._vehicle_labels = [self.classes.target_label(c) for c in TARGET_LENGTH_M
                                if c in self.classes.targets]

    # ------------------------------------------------------------------------ pixels
    def predict(self, frame: Frame) -> Prediction:
        """Labels and confidences of every pixel of ``frame``."""
        check_frame(frame)
        t0 = time.perf_counter()
        h, w = frame.rgb.shape[:2]
        iw, ih = self.model.input_size
        rgb = cv2.resize(np.ascontiguousarray(frame.rgb), (iw, ih), interpolation=cv2.INTER_AREA)
        depth = cv2.resize(np.ascontiguousarray(frame.depth), (iw, ih),
                           interpolation=cv2.INTER_NEAREST)
        with torch.inference_mode():
            x = to_input(torch.from_numpy(rgb)[None], torch.from_numpy(depth)[None])
            if self.mirror:
                lt, lp = self.model.net(torch.cat([x, x.flip(3)]))
                lt = (lt[:1] + lt[1:].flip(3)) / 2.0
                lp = (lp[:1] + lp[1:, self._mirror_lut].flip(3)) / 2.0
            else:
                lt, lp = self.model.net(x)
            if (ih, iw) != (h, w):
                lt = F.interpolate(lt, size=(h, w), mode="bilinear", align_corners=False)
                lp = F.interpolate(lp, size=(h, w), mode="bilinear", align_corners=False)
            pt = lt.softmax(1)[0]
            pp = lp[0, 1:].softmax(0)  # parts given that the pixel is on a target
            tconf, tlab = pt.max(0)
            pconf, plab = pp.max(0)
        target = tlab.numpy().astype(np.uint8)
        if self.structure:
            target = vehicle_majority(target, self.classes)
            points = np.full((h, w, 3), np.nan)
            valid = (frame.depth > 0) & np.isin(target, self._vehicle_labels)
            points[valid] = backproject(frame.depth, frame.intrinsics, frame.camera_pose,
                                        valid)
            part, part_conf = structured_parts(pp.numpy(), target, points, self.classes,
                                               argmax=(plab.numpy(), pconf.numpy()))
        else:
            part = np.where(target > 0, plab.numpy() + 1, 0).astype(np.uint8)
            part_conf = pconf.numpy().astype(np.float32)
        return Prediction(target, part, tconf.numpy().astype(np.float32), part_conf,
                          time.perf_counter() - t0)

    # ------------------------------------------------------------------------ port
    def segment(self, frame: Frame, classes: Collection[str]) -> list[LearnedInstance]:
        """Instances of ``classes`` in ``frame``.

        Raises
        ------
        FrameError
            If the frame is malformed (shape, dtype, NaN depth).
        UnknownClassError
            If a class is neither a target nor a part class of the model.
        """
        wanted = {str(c) for c in classes}
        known = set(self.classes.all_classes)
        unknown = sorted(wanted - known)
        if unknown:
            raise UnknownClassError(
                f"unknown class(es) {', '.join(unknown)}; target classes: "
                f"{', '.join(self.classes.targets)}; part classes: {', '.join(self.classes.parts)}"
            )
        pred = self.predict(frame)
        out: list[LearnedInstance] = []
        for cls in self.classes.targets:
            if cls in wanted:
                out += self._components(cls, pred.target == self.classes.target_label(cls),
                                        pred.target_conf, None, self.min_target_area_px,
                                        self.min_target_confidence)
        for cls in self.classes.parts:
            if cls in wanted:
                part = cls if cls in UNIQUE_PART_CLASSES else None
                out += self._components(cls, pred.part == self.classes.part_label(cls),
                                        pred.part_conf, part, self.min_area_px,
                                        self.min_confidence)
        return out

    def _components(self, cls: str, mask: NDArray[np.bool_], conf: NDArray[np.float32],
                    part: str | None, min_area: int,
                    min_conf: float) -> list[LearnedInstance]:
        if not mask.any():
            return []
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            mask.astype(np.uint8), connectivity=8)
        found: list[LearnedInstance] = []
        for i in range(1, n):
            x, y, bw, bh, area = (int(v) for v in stats[i])
            if area < min_area:
                continue
            m = labels == i
            c = float(conf[m].mean())
            if c < min_conf:
                continue
            sub = m[y:y + bh, x:x + bw].astype(np.uint8)
            contours, _ = cv2.findContours(sub, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            big = max(contours, key=cv2.contourArea).reshape(-1, 2) + np.array([x, y])
            found.append(LearnedInstance(cls, min(1.0, max(0.0, c)), m, part,
                                         bbox=(x, y, bw, bh),
                                         contour=big.astype(np.int32)))
        return found
