"""Segmenters for the simulator: ground truth from the renderer with a seeded noise model."""

from __future__ import annotations

import zlib
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from planner.ports import Frame, Instance
from sim import BodyKind, PartClass, TargetClass, UnknownClassError, World

from .sim_robot import SimFrame

__all__ = ["PART_CLASSES", "TARGET_CLASSES", "GroundTruthSegmenter", "NoiseModel"]

TARGET_CLASSES: tuple[str, ...] = tuple(c.value for c in TargetClass)
"""Classes of whole targets, for exploration."""

PART_CLASSES: tuple[str, ...] = tuple(c.value for c in PartClass)
"""Classes of parts, for inspection."""


@dataclass(frozen=True)
class NoiseModel:
    """How a ground-truth segmenter errs; the default errs not at all.

    Attributes
    ----------
    miss_probability
        Chance that an instance is not reported.
    confidence_spread
        Confidence is ``1 - |N(0, spread)|``, clipped to [0.01, 1].
    erosion_px
        Masks are eroded by a uniformly drawn 0..``erosion_px`` pixels.
    shift_sigma_px
        Masks are shifted by N(0, sigma) pixels along each image axis (position noise).
    """

    miss_probability: float = 0.0
    confidence_spread: float = 0.0
    erosion_px: int = 0
    shift_sigma_px: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.miss_probability <= 1.0:
            raise ValueError(f"miss_probability must be in [0, 1], got {self.miss_probability}")
        if self.confidence_spread < 0 or self.erosion_px < 0 or self.shift_sigma_px < 0:
            raise ValueError("confidence_spread, erosion_px and shift_sigma_px must be >= 0")

    @classmethod
    def typical(cls) -> NoiseModel:
        """A detector that misses 10 % of instances, with YOLO-like confidences."""
        return cls(miss_probability=0.1, confidence_spread=0.15, erosion_px=2, shift_sigma_px=1.5)

    @property
    def is_zero(self) -> bool:
        """Whether the model adds no noise at all."""
        return (self.miss_probability == 0.0 and self.confidence_spread == 0.0
                and self.erosion_px == 0 and self.shift_sigma_px == 0.0)


def _shift(mask: NDArray[np.bool_], dy: int, dx: int) -> NDArray[np.bool_]:
    out = np.zeros_like(mask)
    h, w = mask.shape
    ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
    xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
    out[yd, xd] = mask[ys, xs]
    return out


class GroundTruthSegmenter:
    """Instances read off the simulator's segmentation mask, optionally degraded.

    Target classes (``car``, ``truck``, ``house``) give one instance per visible target;
    part classes (``hood``, ``wheel``, ``window``...) give one per visible part, with
    :attr:`Instance.part` naming it.

    Parameters
    ----------
    world
        The world the frames come from.
    noise
        The noise model.
    seed
        Seed of the noise; the same seed on the same frame (time and camera pose) gives the
        same output, whatever was segmented before it.
    min_area_px
        Instances smaller than this (after noise) are not reported.
    always_miss
        Target labels never detected (e.g. to replay the paper's missed target).
    """

    def __init__(
        self,
        world: World,
        *,
        noise: NoiseModel | None = None,
        seed: int = 0,
        min_area_px: int = 20,
        always_miss: Collection[str] = (),
    ) -> None:
        self.world = world
        self.noise = noise if noise is not None else NoiseModel()
        self.min_area_px = min_area_px
        self.always_miss = frozenset(always_miss)
        self.seed = int(seed)

    def segment(self, frame: Frame, classes: Collection[str]) -> list[Instance]:
        """Instances of ``classes`` in a :class:`SimFrame`.

        Raises
        ------
        TypeError
            If ``frame`` did not come from the simulator.
        UnknownClassError
            If a class is neither a target nor a part class.
        """
        if not isinstance(frame, SimFrame):
            raise TypeError("GroundTruthSegmenter needs a SimFrame (a frame from SimRobot), "
                            f"got {type(frame).__name__}")
        wanted = {str(c) for c in classes}
        unknown = sorted(wanted - set(TARGET_CLASSES) - set(PART_CLASSES))
        if unknown:
            raise UnknownClassError(
                f"unknown class(es) {', '.join(unknown)}; target classes: "
                f"{', '.join(TARGET_CLASSES)}; part classes: {', '.join(PART_CLASSES)}"
            )
        out: list[Instance] = []
        rng = self._frame_rng(frame, wanted)
        for cls, mask, part in self._truth(frame, wanted):
            inst = self._degrade(rng, cls, mask, part)
            if inst is not None:
                out.append(inst)
        return out

    def _truth(
        self, frame: SimFrame, wanted: set[str]
    ) -> list[tuple[str, NDArray[np.bool_], str | None]]:
        """Noise-free (class, mask, part) triples, ordered by body then link."""
        obj, link = frame.object_ids, frame.link_ids
        targets = [b for b in np.unique(obj).tolist()
                   if b >= 0 and self.world.body(b).kind is BodyKind.TARGET]
        found: list[tuple[str, NDArray[np.bool_], str | None]] = []
        for body in targets:
            info = self.world.body(body)
            if info.name in self.always_miss or info.target_cls is None:
                continue
            on_body = obj == body
            if info.target_cls.value in wanted:
                found.append((info.target_cls.value, on_body, None))
            if wanted.isdisjoint(c.value for c in info.part_classes):
                continue
            for li in np.unique(link[on_body]).tolist():
                ref = self.world.part(body, li)
                if ref is not None and ref.cls.value in wanted:
                    found.append((ref.cls.value, on_body & (link == li), ref.part))
        return found

    def _frame_rng(self, frame: Frame, wanted: set[str]) -> np.random.Generator:
        """The noise of one frame: seeded by (seed, frame time, camera pose, classes asked; to
        1e-6), so the same frame segmented again, in any process, errs the same way."""
        pose = np.round(np.asarray(frame.camera_pose, dtype=np.float64), 6)
        key = (pose.tobytes() + np.float64(round(frame.time, 6)).tobytes()
               + ",".join(sorted(wanted)).encode())
        return np.random.default_rng((self.seed, zlib.crc32(key)))

    def _degrade(
        self, rng: np.random.Generator, cls: str, mask: NDArray[np.bool_], part: str | None
    ) -> Instance | None:
        n = self.noise
        if n.miss_probability > 0 and rng.random() < n.miss_probability:
            return None
        conf = 1.0
        if n.confidence_spread > 0:
            conf = float(np.clip(1.0 - abs(rng.normal(0.0, n.confidence_spread)), 0.01, 1.0))
        m = mask
        if n.erosion_px > 0:
            k = int(rng.integers(0, n.erosion_px + 1))
            if k:
                m = ndimage.binary_erosion(m, iterations=k)
        if n.shift_sigma_px > 0:
            dy, dx = (round(float(v)) for v in rng.normal(0.0, n.shift_sigma_px, size=2))
            if dy or dx:
                m = _shift(m, dy, dx)
        if int(np.count_nonzero(m)) < self.min_area_px:
            return None
        return Instance(cls, conf, np.asarray(m, dtype=np.bool_), part)
