"""A second inspection of an inspected target, caught at its first views.

The paper's prune rules test a detection's *registered* estimate: inside an inspected target's
view-pose polygon it is a duplicate, within ``d_valid`` of another detection it loses to the
better one. A detection of an inspected object under another class (a car seen once as a
truck) whose estimate landed beyond the polygon and ``d_valid`` escapes both, and its
inspection then finds the inspected object's surface near that estimate and inspects it again.
The inspection's first views give a far better estimate: their fused box. Inside an inspected
target's polygon (the paper's point-in-polygon rule, applied to that estimate), or mostly
overlapping its fused footprint, the inspection is of that target again and is abandoned.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import shapely
from shapely.geometry import Polygon

from lsg_db import Layer, MissionStore, Status

from ..ports import Box

__all__ = ["Footprint", "InspectedArea", "Overlap", "duplicate_of", "footprint",
           "inspected_areas"]


@dataclass(frozen=True)
class Footprint:
    """A fused box's ground rectangle: centre (x, y), sizes along its axes, yaw (radians)."""

    centre: tuple[float, float]
    size: tuple[float, float]
    yaw: float


@dataclass(frozen=True)
class InspectedArea:
    """What an inspected target covers: its view-pose polygon (x, y vertices) and, when its
    inspection fused a box, that box's footprint."""

    target: str
    position: tuple[float, float]
    polygon: tuple[tuple[float, float], ...]
    footprint: Footprint | None


@dataclass(frozen=True)
class Overlap:
    """Why a fused box is an inspected target again.

    Attributes
    ----------
    target
        The inspected target.
    rule
        ``polygon`` (the box's centre lies in its view-pose polygon, boundary included) or
        ``footprint`` (the box's footprint lies mostly inside its fused footprint).
    fraction
        The share of the box's footprint inside the inspected target's footprint (``polygon``:
        1 when the box has no area).
    """

    target: str
    rule: str
    fraction: float


def footprint(box: Box) -> Footprint:
    """The ground rectangle of a fused box."""
    return Footprint((float(box.centre[0]), float(box.centre[1])),
                     (float(box.extent[0]), float(box.extent[1])), float(box.yaw))


def _rectangle(fp: Footprint) -> Polygon:
    c, s = math.cos(fp.yaw), math.sin(fp.yaw)
    hx, hy = fp.size[0] / 2.0, fp.size[1] / 2.0
    corners = [(fp.centre[0] + c * x - s * y, fp.centre[1] + s * x + c * y)
               for x, y in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
    return Polygon(corners)


def _inside_share(fp: Footprint, other: Footprint) -> float:
    mine = _rectangle(fp)
    if mine.area <= 1e-9:
        return 1.0 if _rectangle(other).buffer(1e-9).contains(shapely.Point(fp.centre)) else 0.0
    return float(mine.intersection(_rectangle(other)).area / mine.area)


def duplicate_of(fp: Footprint, inspected: Sequence[InspectedArea], *,
                 overlap: float) -> Overlap | None:
    """The inspected target a fused footprint is a view of, or None.

    The footprint's centre inside a view-pose polygon (boundary included) names that target;
    inside several, the one whose position is nearest. Failing that, the target whose fused
    footprint holds at least ``overlap`` of this footprint's area (the largest share wins).
    """
    point = shapely.Point(fp.centre)
    holders = [area for area in inspected if len(area.polygon) >= 3
               and Polygon(area.polygon).buffer(1e-9).covers(point)]
    if holders:
        best = min(holders, key=lambda a: (math.dist(a.position, fp.centre), a.target))
        share = _inside_share(fp, best.footprint) if best.footprint is not None else 1.0
        return Overlap(best.target, "polygon", share)
    shares = [(_inside_share(fp, area.footprint), area.target) for area in inspected
              if area.footprint is not None]
    shares = [s for s in shares if s[0] >= overlap]
    if not shares:
        return None
    share, target = max(shares, key=lambda s: (s[0], s[1]))
    return Overlap(target, "footprint", share)


def inspected_areas(store: MissionStore,
                    polygon: Callable[[str], Sequence[tuple[float, float]]]
                    ) -> list[InspectedArea]:
    """Every inspected target's area: ``polygon`` gives each one's view-pose polygon (the
    constructor's), the footprints come from the ``geometry`` events of their inspections."""
    boxes: dict[str, Footprint] = {}
    for event in store.events(kind="geometry").to_pylist():
        detail = event["detail"]
        detail = json.loads(detail) if isinstance(detail, str) else detail
        if not isinstance(detail, dict) or event["target"] is None:
            continue
        centre, extent, yaw = detail.get("centre"), detail.get("extent"), detail.get("yaw")
        if isinstance(centre, list) and isinstance(extent, list) and len(centre) >= 2 \
                and len(extent) >= 2 and isinstance(yaw, (int, float)):
            boxes[str(event["target"])] = Footprint(
                (float(centre[0]), float(centre[1])), (float(extent[0]), float(extent[1])),
                float(yaw))
    targets = store.local_graph(Layer.TARGET)
    out = []
    for tid in store.targets(Status.INSPECTED):
        pos = targets.position_of(tid)
        ring = tuple((float(x), float(y)) for x, y in polygon(tid))
        out.append(InspectedArea(tid, (float(pos[0]), float(pos[1])), ring, boxes.get(tid)))
    return out
