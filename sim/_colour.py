"""False-colour images: part segmentation and depth."""

from __future__ import annotations

import colorsys

import numpy as np
from numpy.typing import NDArray

from ._world import BodyKind, World

__all__ = ["colourise_depth", "colourise_segmentation", "part_colour"]

_GOLDEN = 0.618033988749895


def part_colour(index: int) -> tuple[int, int, int]:
    """A distinct, saturated colour for the ``index``-th part (golden-ratio hues)."""
    h = (index * _GOLDEN) % 1.0
    s = 0.65 + 0.35 * ((index * 7) % 3) / 2.0
    v = 0.75 + 0.25 * ((index * 5) % 2)
    r, g, b = colorsys.hsv_to_rgb(h, s, v)
    return (int(r * 255), int(g * 255), int(b * 255))


def colourise_segmentation(
    world: World, object_ids: NDArray[np.int32], link_ids: NDArray[np.int32]
) -> NDArray[np.uint8]:
    """HxWx3 image: each target part its own colour, obstacles grey, ground dark, sky black."""
    h, w = object_ids.shape
    out = np.zeros((h, w, 3), dtype=np.uint8)
    key = object_ids.astype(np.int64) * 4096 + (link_ids.astype(np.int64) + 1)
    uniq, inverse = np.unique(key, return_inverse=True)
    inverse = inverse.reshape(h, w)
    palette = np.zeros((len(uniq), 3), dtype=np.uint8)
    part_index = {}
    k = 0
    for body, info in sorted(world.bodies.items()):
        if info.kind is BodyKind.TARGET:
            for link in range(-1, len(info.parts) - 1):
                part_index[(body, link)] = k
                k += 1
    for i, v in enumerate(uniq.tolist()):
        body, link = v // 4096, v % 4096 - 1
        if body < 0:
            continue
        kind = world.body(body).kind
        if kind is BodyKind.TARGET:
            palette[i] = part_colour(part_index.get((body, link), 0))
        elif kind in (BodyKind.GROUND, BodyKind.ROAD):
            palette[i] = (45, 45, 45) if kind is BodyKind.GROUND else (30, 30, 34)
        else:
            g = 95 + (body * 23) % 50
            palette[i] = (g, g, g)
    out[:] = palette[inverse]
    out[object_ids < 0] = 0
    return out


def _turbo(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Polynomial approximation of the Turbo colour map (A. Mikhailov, 2019)."""
    r = 0.13572138 + x * (4.61539260 + x * (-42.66032258 + x * (132.13108234 + x * (
        -152.94239396 + x * 59.28637943))))
    g = 0.09140261 + x * (2.19418839 + x * (4.84296658 + x * (-14.18503333 + x * (
        4.27729857 + x * 2.82956604))))
    b = 0.10667330 + x * (12.64194608 + x * (-60.58204836 + x * (110.36276771 + x * (
        -89.90310912 + x * 27.34824973))))
    out: NDArray[np.float64] = np.clip(np.stack([r, g, b], axis=-1), 0.0, 1.0)
    return out


def colourise_depth(depth: NDArray[np.float32], *, max_depth: float | None = None
                    ) -> NDArray[np.uint8]:
    """HxWx3 Turbo-coloured depth (near blue, far red); no return is black."""
    valid = depth > 0
    top = float(max_depth) if max_depth else (float(depth[valid].max()) if valid.any() else 1.0)
    x = np.clip(depth.astype(np.float64) / max(top, 1e-6), 0.0, 1.0)
    out = (_turbo(x) * 255.0).astype(np.uint8)
    out[~valid] = 0
    return out
