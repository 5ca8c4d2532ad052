"""The paper's two-car field LSG, built frame by frame through the :class:`LSGConstructor`.

A Spot-like robot starts at the base and surveys 360°: it detects two cars and misdetects a truck
on the nearer one. The prune at the end of the survey tombstones the truck (within ``d_valid`` of
``car-1``, lower confidence); the utility ranking picks ``car-1``, which is inspected (one level,
22 view poses around it). Local exploration around ``car-1`` sees only ``car-1`` again (inside
its polygon: not registered). ``car-0`` is inspected next (23 view poses). Local exploration
around ``car-0`` sees ``car-1``: the detection lies in ``car-1``'s view-pose polygon, so it is not
registered and the two inspected cars share a traversal edge (9.798 m). Every view pose records
the car parts that face it, so the paper's operator queries name real nodes: ``front-bumper-1``
and ``tailgate-1`` of car-1, ``front-right-door-1`` of car-0.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ._model import Agent, Layer
from ._store import MissionStore
from .construction import Detection, LSGConstructor, PartObservation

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
_TARGET_HEIGHT = 0.75  # position estimates of the cars' centres, metres above ground


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _image(rng: np.random.Generator, shade: float) -> np.ndarray:
    """A small stand-in camera frame (the example has no camera); deterministic per seed."""
    base = np.linspace(0, 255 * shade, 32, dtype=np.float64)
    img = np.stack([np.tile(base, (24, 1))] * 3, axis=-1)
    img += rng.integers(0, 20, size=img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _visible_parts(
    x: float, y: float, centre: tuple[float, float], heading: float, rng: np.random.Generator
) -> list[PartObservation]:
    """The stand-in part segmenter: the parts whose outward normal faces the pose (x, y)."""
    cx, cy = centre
    cos_h, sin_h = math.cos(heading), math.sin(heading)
    seen = []
    for part, ((px, py, pz), (nx, ny)) in CAR_PARTS.items():
        wx = cx + px * cos_h - py * sin_h
        wy = cy + px * sin_h + py * cos_h
        wnx, wny = nx * cos_h - ny * sin_h, nx * sin_h + ny * cos_h
        dx, dy = x - wx, y - wy
        distance = math.hypot(dx, dy)
        if (dx * wnx + dy * wny) / distance < 0.35 or distance > 4.5:
            continue
        seen.append(PartObservation(
            part,
            (wx + rng.normal(0, 0.03), wy + rng.normal(0, 0.03), pz + rng.normal(0, 0.02)),
            confidence=round(float(rng.uniform(0.62, 0.97)), 3),
            mask_area=int(rng.integers(1500, 18000)),
        ))
    return seen


def _inspect(
    lsg: LSGConstructor,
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
    lsg.start_inspection(t, target)
    lsg.open_level(t, CAMERA_HEIGHT)
    for k in range(n_poses):
        t += 7.0
        angle = math.pi + 2 * math.pi * k / n_poses  # start behind the car, go around it
        lx, ly = a * math.cos(angle), b * math.sin(angle)
        x, y = cx + lx * cos_h - ly * sin_h, cy + lx * sin_h + ly * cos_h
        yaw = math.atan2(cy - y, cx - x)
        lsg.add_view_pose(
            t, (x, y, CAMERA_HEIGHT, *_yaw_quaternion(yaw)),
            image=_image(rng, 0.3 + 0.7 * k / n_poses) if images else None,
            observations=_visible_parts(x, y, centre, heading, rng),
        )
    t += 4.0
    lsg.finish_inspection(t)  # closes the level on its last view pose, stores the polygon
    return t


def build_two_car_example(
    path: str | os.PathLike[str], *, engine: str | None = None, images: bool = True, seed: int = 7
) -> MissionStore:
    """Write the two-car field mission to a new mission directory and return the open store.

    Examples
    --------
    >>> mission = build_two_car_example(tmp / "two-car", images=False)
    >>> {layer.value: s.order for layer, s in mission.stats().items()}
    {'target': 3, 'level': 4, 'pose': 47, 'feature': 202}
    >>> mission.targets(), mission.close()
    (['car-0', 'car-1'], None)
    """
    rng = np.random.default_rng(seed)
    store = MissionStore.create(path, agent=Agent(label="spot"), scenario="campus-two-cars",
                                params={"example": "two-car", "seed": seed}, engine=engine)
    try:
        lsg = LSGConstructor(store, d_valid=5.0)
        base = store.local_graph(Layer.TARGET).position_of(store.agent)
        car1 = (6.0, 2.0)
        car0 = (car1[0] + 9.0, car1[1] + 3.873)

        def seen(cls: str, xy: tuple[float, float], conf: float, area: int) -> Detection:
            return Detection(cls, (*xy, _TARGET_HEIGHT), conf, area, IMAGE_SIZE,
                             image=_image(rng, conf) if images else None)

        lsg.register_detections(3.0, [  # 360° survey at the base
            seen("car", car0, 0.62, 6100),
            seen("car", car1, 0.91, 42000),
            seen("truck", (car1[0] + 1.2, car1[1] - 0.4), 0.41, 3100),
        ])
        lsg.prune(8.0)  # end of the survey: truck-0 lies within d_valid of car-1
        first = lsg.rank(base, t=8.0)[0].target  # car-1: nearer, larger mask
        t = _inspect(lsg, first, car1, 0.0, 22, 10.0, rng, images=images)

        # local exploration around car-1: it sees car-1 itself again (inside its polygon)
        t += 4.0
        lsg.register_detections(t, [seen("car", (car1[0] - 0.3, car1[1] + 0.2), 0.88, 51000)])
        lsg.prune(t)
        here = store.local_graph(Layer.POSE, f"{first}/Level-0").positions[-1]
        second = lsg.rank(here, t=t)[0].target  # car-0, the only candidate left
        t = _inspect(lsg, second, car0, math.radians(25), 23, max(t + 8.0, 180.0), rng,
                     images=images)

        # local exploration around car-0 sees car-1: a traversal edge car-0 — car-1
        t += 3.0
        lsg.register_detections(t, [seen("car", (car1[0] + 0.4, car1[1] + 0.3), 0.74, 9800)])
        lsg.prune(t)
    except BaseException:
        store.close()
        raise
    assert store.local_graph(Layer.TARGET).order == 3
    return store
