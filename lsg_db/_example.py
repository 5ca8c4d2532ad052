"""The paper's two-car field LSG, built through the public API frame by frame.

A Spot-like robot starts at the base, surveys 360° and registers two cars (and a misdetection it
prunes), inspects ``car-1`` (one level, 22 view poses around it), explores locally, inspects
``car-0`` (23 view poses), then links the two inspected cars with a traversal edge. Every view
pose records the car parts that face it, so the paper's operator queries name real nodes:
``front-bumper-1`` and ``tailgate-1`` of car-1, ``front-right-door-1`` of car-0.
"""

from __future__ import annotations

import math
import os
from collections import Counter

import numpy as np

from ._model import (
    Agent,
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    Level,
    LevelEdge,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
)
from ._store import MissionStore

__all__ = ["CAR_PARTS", "build_two_car_example"]

CAMERA_HEIGHT = 0.7  # Spot's body camera, metres
IMAGE_SIZE = (640, 480)
SAFETY_DISTANCE = 1.8  # view poses this far from the car's outline, metres

#: Car parts in the car's frame (x forward, y left, z up): centre and outward normal.
CAR_PARTS: dict[str, tuple[tuple[float, float, float], tuple[float, float]]] = {
    "front-bumper": ((2.3, 0.0, 0.45), (1.0, 0.0)),
    "hood": ((1.6, 0.0, 0.95), (1.0, 0.0)),
    "windshield": ((0.8, 0.0, 1.25), (1.0, 0.0)),
    "rear-window": ((-1.4, 0.0, 1.2), (-1.0, 0.0)),
    "tailgate": ((-2.2, 0.0, 0.8), (-1.0, 0.0)),
    "rear-bumper": ((-2.3, 0.0, 0.45), (-1.0, 0.0)),
    "front-left-door": ((0.5, 0.9, 0.8), (0.0, 1.0)),
    "rear-left-door": ((-0.6, 0.9, 0.8), (0.0, 1.0)),
    "front-right-door": ((0.5, -0.9, 0.8), (0.0, -1.0)),
    "rear-right-door": ((-0.6, -0.9, 0.8), (0.0, -1.0)),
    "front-left-wheel": ((1.4, 0.9, 0.35), (0.0, 1.0)),
    "rear-left-wheel": ((-1.4, 0.9, 0.35), (0.0, 1.0)),
    "front-right-wheel": ((1.4, -0.9, 0.35), (0.0, -1.0)),
    "rear-right-wheel": ((-1.4, -0.9, 0.35), (0.0, -1.0)),
}
_CAR_LENGTH, _CAR_WIDTH = 4.6, 1.8


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _image(rng: np.random.Generator, shade: float) -> np.ndarray:
    """A small stand-in camera frame (the example has no camera); deterministic per seed."""
    base = np.linspace(0, 255 * shade, 32, dtype=np.float64)
    img = np.stack([np.tile(base, (24, 1))] * 3, axis=-1)
    img += rng.integers(0, 20, size=img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _inspect(
    store: MissionStore,
    target: str,
    centre: tuple[float, float],
    heading: float,
    n_poses: int,
    t0: float,
    rng: np.random.Generator,
    *,
    images: bool,
) -> float:
    """Inspect one car at one level: a ring of view poses facing it, parts seen per pose."""
    cx, cy = centre
    a = _CAR_LENGTH / 2 + SAFETY_DISTANCE
    b = _CAR_WIDTH / 2 + SAFETY_DISTANCE
    cos_h, sin_h = math.cos(heading), math.sin(heading)
    t = t0
    with store.transaction(t=t) as tx:
        level = tx.add(Level(target, 0, (cx, cy, CAMERA_HEIGHT)))
        tx.add(LevelEdge(target, level, EdgeKind.SYMBOLIC))
    seen: Counter[str] = Counter()
    previous: str | None = None
    ring: list[tuple[float, float]] = []
    for k in range(n_poses):
        t += 7.0
        angle = math.pi + 2 * math.pi * k / n_poses  # start behind the car, go around it
        lx, ly = a * math.cos(angle), b * math.sin(angle)
        x, y = cx + lx * cos_h - ly * sin_h, cy + lx * sin_h + ly * cos_h
        yaw = math.atan2(cy - y, cx - x)
        ring.append((x, y))
        with store.transaction(t=t) as tx:
            pose = tx.add(Pose(level, k, (x, y, CAMERA_HEIGHT, *_yaw_quaternion(yaw)),
                               image=_image(rng, 0.3 + 0.7 * k / n_poses) if images else None))
            tx.add(PoseEdge(previous or level, pose))
            for part, ((px, py, pz), (nx, ny)) in CAR_PARTS.items():
                wx = cx + px * cos_h - py * sin_h
                wy = cy + px * sin_h + py * cos_h
                wnx, wny = nx * cos_h - ny * sin_h, nx * sin_h + ny * cos_h
                dx, dy = x - wx, y - wy
                distance = math.hypot(dx, dy)
                if (dx * wnx + dy * wny) / distance < 0.35 or distance > 4.5:
                    continue
                label = f"{part}-{seen[part]}"
                seen[part] += 1
                feature = tx.add(Feature(
                    pose, label, part,
                    (wx + rng.normal(0, 0.03), wy + rng.normal(0, 0.03), pz + rng.normal(0, 0.02)),
                    confidence=round(float(rng.uniform(0.62, 0.97)), 3),
                    mask_area=int(rng.integers(1500, 18000)),
                ))
                tx.add(FeatureEdge(pose, feature, EdgeKind.SYMBOLIC))
        previous = pose
    t += 4.0
    with store.transaction(t=t) as tx:
        assert previous is not None
        tx.add(PoseEdge(level, previous))  # the level closes on its last view pose
        tx.set_status(target, Status.INSPECTED, polygon=ring)
    return t


def build_two_car_example(
    path: str | os.PathLike[str], *, engine: str | None = None, images: bool = True, seed: int = 7
) -> MissionStore:
    """Write the two-car field mission to a new mission directory and return the open store.

    Examples
    --------
    >>> store = build_two_car_example(tmp / "two-car")                # doctest: +SKIP
    >>> {l.value: s.order for l, s in store.stats().items()}          # doctest: +SKIP
    {'target': 3, 'level': 4, 'pose': 47, 'feature': ...}
    """
    rng = np.random.default_rng(seed)
    store = MissionStore.create(path, agent=Agent(label="spot"), scenario="campus-two-cars",
                                params={"example": "two-car", "seed": seed}, engine=engine)
    try:
        car1 = (6.0, 2.0)
        car0 = (car1[0] + 9.0, car1[1] + 3.873)
        with store.transaction(t=3.0) as tx:  # 360° survey at the base
            for label, (x, y), conf, area in (
                ("car-0", car0, 0.62, 6100),
                ("car-1", car1, 0.91, 42000),
                ("truck-0", (car1[0] + 1.2, car1[1] - 0.4), 0.41, 3100),
            ):
                target = tx.add(Target(label, label.split("-")[0], (x, y, 0.75), conf, area,
                                       IMAGE_SIZE, image=_image(rng, conf) if images else None))
                tx.add(TargetEdge(store.agent, target, EdgeKind.SYMBOLIC))
        with store.transaction(t=8.0) as tx:  # end of the survey: prune, rank
            tx.prune("truck-0", reason="within d_valid=5 m of car-1, lower confidence and "
                                       "smaller mask area")
            tx.set_utility("car-1", 0.52)
            tx.set_utility("car-0", 0.19)
        t = _inspect(store, "car-1", car1, 0.0, 22, 10.0, rng, images=images)
        t = _inspect(store, "car-0", car0, math.radians(25), 23, max(t + 8.0, 180.0), rng,
                     images=images)
        with store.transaction(t=t + 3.0) as tx:  # local exploration around car-0 sees car-1
            tx.add(TargetEdge("car-1", "car-0", EdgeKind.TRAVERSAL))
    except BaseException:
        store.close()
        raise
    assert store.local_graph(Layer.TARGET).order == 3
    return store
