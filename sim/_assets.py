"""Procedural assets: cars, pickup trucks and houses built from primitive parts.

A target is a list of :class:`PartSpec`; the first part is the multibody's base (link -1),
part ``i`` (``i >= 1``) becomes link ``i - 1``. Geometry is given in the target frame:
x forward (a vehicle's nose, a house's front wall), y left, z up, origin on the ground at the
centre of the footprint. Nothing here touches pybullet.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from ._geometry import IDENTITY, Quat, Vec3, quat_from_euler

__all__ = [
    "ObstacleKind",
    "ObstacleSpec",
    "PartClass",
    "PartSpec",
    "Road",
    "Solid",
    "SolidKind",
    "TargetClass",
    "TargetSpec",
    "make_car",
    "make_house",
    "make_target",
    "make_truck",
]

RGBA = tuple[float, float, float, float]


class TargetClass(StrEnum):
    """The classes of inspection targets."""

    CAR = "car"
    TRUCK = "truck"
    HOUSE = "house"


class PartClass(StrEnum):
    """Classes of inspectable parts (what a part segmenter reports)."""

    BODY = "body"
    HOOD = "hood"
    FRONT_BUMPER = "front-bumper"
    REAR_BUMPER = "rear-bumper"
    TRUNK = "trunk"
    TAILGATE = "tailgate"
    BED = "bed"
    FRONT_LEFT_DOOR = "front-left-door"
    FRONT_RIGHT_DOOR = "front-right-door"
    REAR_LEFT_DOOR = "rear-left-door"
    REAR_RIGHT_DOOR = "rear-right-door"
    WINDSHIELD = "windshield"
    REAR_WINDOW = "rear-window"
    SIDE_WINDOW = "side-window"
    ROOF = "roof"
    WHEEL = "wheel"
    HEADLIGHT = "headlight"
    TAIL_LIGHT = "tail-light"
    FOUNDATION = "foundation"
    WALL = "wall"
    WINDOW = "window"
    DOOR = "door"


class SolidKind(StrEnum):
    """Primitive shapes a part is made of."""

    BOX = "box"
    CYLINDER = "cylinder"
    PRISM = "prism"


@dataclass(frozen=True)
class Solid:
    """One primitive of a part, placed in the target frame.

    Attributes
    ----------
    kind
        Box, cylinder (axis = local z) or convex prism.
    position, orientation
        Frame of the solid in the target frame.
    half_extents
        Half sizes of the solid's local bounding box; a cylinder has ``(r, r, length / 2)``.
    vertices
        Convex-hull vertices in the solid frame (prisms only).
    """

    kind: SolidKind
    position: Vec3
    orientation: Quat = IDENTITY
    half_extents: Vec3 = (0.0, 0.0, 0.0)
    vertices: tuple[Vec3, ...] = ()


@dataclass(frozen=True)
class PartSpec:
    """An inspectable part: one link of the target's multibody."""

    name: str
    cls: PartClass
    solids: tuple[Solid, ...]
    colour: RGBA


@dataclass(frozen=True)
class TargetSpec:
    """A target as placed in a scenario.

    Attributes
    ----------
    label
        Class plus index per class, e.g. ``car-0``.
    cls
        Target class.
    position
        Ground point of the target frame (z = 0 on flat ground).
    yaw
        Heading of the target's x axis, radians.
    parts
        Parts; ``parts[0]`` is the base (link -1), ``parts[i]`` is link ``i - 1``.
    length, width, height
        Overall size in the target frame (x, y, z).
    """

    label: str
    cls: TargetClass
    position: Vec3
    yaw: float
    parts: tuple[PartSpec, ...]
    length: float
    width: float
    height: float

    @property
    def part_names(self) -> tuple[str, ...]:
        """Part names in link order (base first)."""
        return tuple(p.name for p in self.parts)

    def link_of(self, part: str) -> int:
        """Link index of a part (-1 for the base)."""
        for i, p in enumerate(self.parts):
            if p.name == part:
                return i - 1
        raise KeyError(f"{self.label} has no part {part!r}; parts: {', '.join(self.part_names)}")


class ObstacleKind(StrEnum):
    """Kinds of non-target obstacles."""

    BUILDING = "building"
    WALL = "wall"


@dataclass(frozen=True)
class ObstacleSpec:
    """A box-shaped obstacle standing on the ground."""

    name: str
    kind: ObstacleKind
    position: Vec3
    yaw: float
    half_extents: Vec3
    colour: RGBA


@dataclass(frozen=True)
class Road:
    """A visual-only strip of road surface (no collision shape)."""

    centre: tuple[float, float]
    half_extents: tuple[float, float]
    yaw: float = 0.0


# --------------------------------------------------------------------------------------------
# palettes

CAR_PAINTS: tuple[RGBA, ...] = (
    (0.72, 0.08, 0.08, 1.0),
    (0.10, 0.22, 0.62, 1.0),
    (0.90, 0.90, 0.88, 1.0),
    (0.62, 0.64, 0.66, 1.0),
    (0.12, 0.12, 0.13, 1.0),
    (0.10, 0.38, 0.20, 1.0),
    (0.92, 0.72, 0.10, 1.0),
    (0.40, 0.20, 0.45, 1.0),
    (0.85, 0.40, 0.10, 1.0),
)
GLASS: RGBA = (0.16, 0.22, 0.30, 1.0)
TYRE: RGBA = (0.07, 0.07, 0.07, 1.0)
TRIM: RGBA = (0.20, 0.20, 0.22, 1.0)
HEADLAMP: RGBA = (0.96, 0.95, 0.82, 1.0)
TAIL_LAMP: RGBA = (0.80, 0.05, 0.05, 1.0)
WALL_PAINTS: tuple[RGBA, ...] = (
    (0.86, 0.80, 0.66, 1.0),
    (0.93, 0.92, 0.88, 1.0),
    (0.92, 0.86, 0.55, 1.0),
    (0.66, 0.32, 0.24, 1.0),
    (0.70, 0.78, 0.82, 1.0),
)
ROOF_PAINTS: tuple[RGBA, ...] = (
    (0.45, 0.14, 0.10, 1.0),
    (0.26, 0.26, 0.28, 1.0),
    (0.35, 0.25, 0.18, 1.0),
)
DOOR_WOOD: RGBA = (0.40, 0.24, 0.12, 1.0)
FOUNDATION_GREY: RGBA = (0.50, 0.50, 0.48, 1.0)


def _shade(colour: RGBA, factor: float) -> RGBA:
    r, g, b, a = colour
    return (min(1.0, r * factor), min(1.0, g * factor), min(1.0, b * factor), a)


# --------------------------------------------------------------------------------------------
# solid builders


def _box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> Solid:
    """Axis-aligned box between two corners."""
    return Solid(
        SolidKind.BOX,
        ((x0 + x1) / 2.0, (y0 + y1) / 2.0, (z0 + z1) / 2.0),
        IDENTITY,
        (abs(x1 - x0) / 2.0, abs(y1 - y0) / 2.0, abs(z1 - z0) / 2.0),
    )


def _slab_xz(
    p0: tuple[float, float],
    p1: tuple[float, float],
    half_width: float,
    thickness: float,
    *,
    y: float = 0.0,
    lift: float = 0.0,
) -> Solid:
    """A plate from ``p0`` to ``p1`` in the xz plane, ``2 * half_width`` wide along y.

    ``lift`` moves the plate along its normal (the side of +z) so that one face can rest on
    the line ``p0``-``p1``.
    """
    dx, dz = p1[0] - p0[0], p1[1] - p0[1]
    length = math.hypot(dx, dz)
    pitch = math.atan2(-dz, dx)  # Ry(pitch) maps +x onto the direction p0 -> p1
    nx, nz = -dz / length, dx / length  # normal, rotated +90° from the direction
    if nz < 0:
        nx, nz = -nx, -nz
    cx = (p0[0] + p1[0]) / 2.0 + nx * lift
    cz = (p0[1] + p1[1]) / 2.0 + nz * lift
    return Solid(
        SolidKind.BOX,
        (cx, y, cz),
        quat_from_euler(0.0, pitch, 0.0),
        (length / 2.0, half_width, thickness / 2.0),
    )


def _prism_xz(polygon: Sequence[tuple[float, float]], y: float, thickness: float) -> Solid:
    """A convex polygon of the xz plane extruded along y, centred on ``y``."""
    t = thickness / 2.0
    verts = tuple((float(x), sy, float(z)) for sy in (-t, t) for x, z in polygon)
    xs = [v[0] for v in verts]
    zs = [v[2] for v in verts]
    cx, cz = (min(xs) + max(xs)) / 2.0, (min(zs) + max(zs)) / 2.0
    local = tuple((vx - cx, vy, vz - cz) for vx, vy, vz in verts)
    half = ((max(xs) - min(xs)) / 2.0, t, (max(zs) - min(zs)) / 2.0)
    return Solid(SolidKind.PRISM, (cx, y, cz), IDENTITY, half, local)


def _wheel(x: float, y: float, radius: float, half_width: float) -> Solid:
    return Solid(
        SolidKind.CYLINDER,
        (x, y, radius),
        quat_from_euler(math.pi / 2.0, 0.0, 0.0),
        (radius, radius, half_width),
    )


def _part(name: str, cls: PartClass, colour: RGBA, *solids: Solid) -> PartSpec:
    return PartSpec(name, cls, tuple(solids), colour)


# --------------------------------------------------------------------------------------------
# vehicles


@dataclass(frozen=True)
class _Greenhouse:
    """Cabin glass: windshield, roof, rear window and four side windows."""

    x_ws_bottom: float
    x_ws_top: float
    x_rw_bottom: float
    x_rw_top: float
    z_bottom: float
    z_roof: float
    half_width: float
    paint: RGBA
    rear_vertical: bool = False

    def parts(self) -> list[PartSpec]:
        hw = self.half_width
        zt = self.z_roof - 0.05
        roof_x0 = self.x_rw_top
        parts = [
            _part(
                "windshield",
                PartClass.WINDSHIELD,
                GLASS,
                _slab_xz((self.x_ws_bottom, self.z_bottom), (self.x_ws_top, zt), hw, 0.03),
            ),
        ]
        if self.rear_vertical:
            parts.append(
                _part(
                    "rear-window",
                    PartClass.REAR_WINDOW,
                    GLASS,
                    _box(self.x_rw_top, self.x_rw_top + 0.03, -hw, hw, self.z_bottom, zt),
                )
            )
        else:
            parts.append(
                _part(
                    "rear-window",
                    PartClass.REAR_WINDOW,
                    GLASS,
                    _slab_xz((self.x_rw_bottom, self.z_bottom), (self.x_rw_top, zt), hw, 0.03),
                )
            )
        parts.append(
            _part(
                "roof",
                PartClass.ROOF,
                _shade(self.paint, 1.04),
                _box(roof_x0, self.x_ws_top, -hw, hw, zt, self.z_roof),
            )
        )
        x_mid = (self.x_ws_top + roof_x0) / 2.0
        rear_bottom = self.x_rw_top + 0.03 if self.rear_vertical else self.x_rw_bottom
        rear_top = self.x_rw_top + 0.03 if self.rear_vertical else self.x_rw_top
        front = [(self.x_ws_bottom, self.z_bottom), (x_mid, self.z_bottom), (x_mid, zt),
                 (self.x_ws_top, zt)]
        rear = [(x_mid, self.z_bottom), (rear_bottom, self.z_bottom), (rear_top, zt), (x_mid, zt)]
        yw = hw - 0.015
        for side, sign in (("left", 1.0), ("right", -1.0)):
            parts.append(
                _part(f"front-{side}-window", PartClass.SIDE_WINDOW, GLASS,
                      _prism_xz(front, sign * yw, 0.03))
            )
            parts.append(
                _part(f"rear-{side}-window", PartClass.SIDE_WINDOW, GLASS,
                      _prism_xz(rear, sign * yw, 0.03))
            )
        return parts


def _doors(
    x0: float, x1: float, z0: float, z1: float, y_side: float, paint: RGBA
) -> list[PartSpec]:
    x_mid = (x0 + x1) / 2.0
    out = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        ya, yb = sorted((sign * y_side, sign * (y_side + 0.04)))
        out.append(
            _part(f"front-{side}-door", PartClass(f"front-{side}-door"), _shade(paint, 0.97),
                  _box(x_mid + 0.005, x1, ya, yb, z0, z1))
        )
        out.append(
            _part(f"rear-{side}-door", PartClass(f"rear-{side}-door"), _shade(paint, 0.95),
                  _box(x0, x_mid - 0.005, ya, yb, z0, z1))
        )
    return out


def _wheels(x_front: float, x_rear: float, hw: float, radius: float) -> list[PartSpec]:
    half = 0.11
    out = []
    for end, x in (("front", x_front), ("rear", x_rear)):
        for side, sign in (("left", 1.0), ("right", -1.0)):
            out.append(
                _part(f"{end}-{side}-wheel", PartClass.WHEEL, TYRE,
                      _wheel(x, sign * (hw - half), radius, half))
            )
    return out


def _lights(x_face: float, outward: float, z0: float, z1: float, hw: float,
            cls: PartClass, prefix: str, colour: RGBA) -> list[PartSpec]:
    out = []
    xa, xb = sorted((x_face, x_face + outward))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        yc = sign * (hw - 0.25)
        out.append(
            _part(f"{prefix}-{side}-light", cls, colour, _box(xa, xb, yc - 0.17, yc + 0.17, z0, z1))
        )
    return out


def make_car(label: str, rng: np.random.Generator, position: Vec3, yaw: float) -> TargetSpec:
    """A saloon car (24 parts), its size and paint drawn from ``rng``."""
    length = float(rng.uniform(4.0, 4.8))
    width = float(rng.uniform(1.70, 1.90))
    height = float(rng.uniform(1.38, 1.55))
    radius = float(rng.uniform(0.30, 0.34))
    paint = CAR_PAINTS[int(rng.integers(len(CAR_PAINTS)))]
    hw = width / 2.0
    t_b = 0.12
    clear = 0.28
    x_front, x_rear = length / 2.0 - t_b, -length / 2.0 + t_b
    z_belt = 0.30 + 0.42 * height
    z_glass = z_belt + 0.05
    dz = height - z_glass
    x_wsb = x_front - 0.27 * length
    x_wst = x_wsb - 1.3 * dz
    x_rwb = x_rear + 0.20 * length
    x_rwt = x_rwb + 1.0 * dz
    x_fa, x_ra = 0.28 * length, -0.30 * length
    y_side = hw - 0.05
    parts: list[PartSpec] = [
        _part("body", PartClass.BODY, paint, _box(x_rear, x_front, -y_side, y_side, clear, z_belt)),
        _part("hood", PartClass.HOOD, _shade(paint, 1.06),
              _box(x_wsb, x_front, -y_side, y_side, z_belt, z_glass)),
        _part("front-bumper", PartClass.FRONT_BUMPER, TRIM,
              _box(x_front, length / 2.0, -(hw - 0.03), hw - 0.03, 0.22, 0.58)),
        _part("rear-bumper", PartClass.REAR_BUMPER, TRIM,
              _box(-length / 2.0, x_rear, -(hw - 0.03), hw - 0.03, 0.22, 0.58)),
        _part("trunk", PartClass.TRUNK, _shade(paint, 1.06),
              _box(x_rear, x_rwb, -y_side, y_side, z_belt, z_glass)),
    ]
    parts += _doors(x_ra + radius + 0.08, x_fa - radius - 0.08, clear + 0.07, z_belt, y_side, paint)
    parts += _Greenhouse(x_wsb, x_wst, x_rwb, x_rwt, z_glass, height, hw - 0.09, paint).parts()
    parts += _wheels(x_fa, x_ra, hw, radius)
    parts += _lights(x_front, 0.03, 0.62, 0.74, hw, PartClass.HEADLIGHT, "front", HEADLAMP)
    parts += _lights(x_rear, -0.03, 0.62, 0.74, hw, PartClass.TAIL_LIGHT, "rear", TAIL_LAMP)
    return TargetSpec(label, TargetClass.CAR, position, yaw, tuple(parts), length, width, height)


def make_truck(label: str, rng: np.random.Generator, position: Vec3, yaw: float) -> TargetSpec:
    """A crew-cab pickup truck (25 parts), its size and paint drawn from ``rng``."""
    length = float(rng.uniform(5.2, 5.9))
    width = float(rng.uniform(1.90, 2.05))
    height = float(rng.uniform(1.80, 1.95))
    radius = float(rng.uniform(0.38, 0.42))
    paint = CAR_PAINTS[int(rng.integers(len(CAR_PAINTS)))]
    hw = width / 2.0
    t_b = 0.14
    clear = 0.45
    x_front, x_rear = length / 2.0 - t_b, -length / 2.0 + t_b
    z_bed = 0.95
    z_belt = 1.2 + 0.3 * (height - 1.85)
    z_glass = z_belt + 0.05
    dz = height - z_glass
    x_wsb = x_front - 0.20 * length
    x_wst = x_wsb - 0.9 * dz
    x_cab = x_wst - 1.35
    x_fa, x_ra = length / 2.0 - 0.95, -length / 2.0 + 1.2
    y_side = hw - 0.05
    body = (
        _box(x_rear, x_front, -y_side, y_side, clear, z_bed - 0.05),
        _box(x_cab, x_front, -y_side, y_side, z_bed - 0.05, z_belt),
        _box(x_rear + 0.06, x_cab, y_side - 0.07, y_side, z_bed - 0.05, z_belt),
        _box(x_rear + 0.06, x_cab, -y_side, -y_side + 0.07, z_bed - 0.05, z_belt),
    )
    parts: list[PartSpec] = [
        PartSpec("body", PartClass.BODY, body, paint),
        _part("hood", PartClass.HOOD, _shade(paint, 1.06),
              _box(x_wsb, x_front, -y_side, y_side, z_belt, z_glass)),
        _part("front-bumper", PartClass.FRONT_BUMPER, TRIM,
              _box(x_front, length / 2.0, -(hw - 0.03), hw - 0.03, 0.35, 0.75)),
        _part("rear-bumper", PartClass.REAR_BUMPER, TRIM,
              _box(-length / 2.0, x_rear, -(hw - 0.03), hw - 0.03, 0.35, 0.75)),
        _part("tailgate", PartClass.TAILGATE, _shade(paint, 0.93),
              _box(x_rear, x_rear + 0.06, -y_side, y_side, z_bed - 0.05, z_belt)),
        _part("bed", PartClass.BED, TRIM,
              _box(x_rear + 0.06, x_cab, -(y_side - 0.07), y_side - 0.07, z_bed - 0.05, z_bed)),
    ]
    parts += _doors(x_cab + 0.05, min(x_fa - radius - 0.08, x_wsb), clear + 0.05, z_belt,
                    y_side, paint)
    parts += _Greenhouse(x_wsb, x_wst, x_cab, x_cab, z_glass, height, hw - 0.09, paint,
                         rear_vertical=True).parts()
    parts += _wheels(x_fa, x_ra, hw, radius)
    parts += _lights(x_front, 0.03, 0.80, 0.95, hw, PartClass.HEADLIGHT, "front", HEADLAMP)
    parts += _lights(x_rear, -0.03, z_bed, z_belt - 0.05, hw, PartClass.TAIL_LIGHT, "rear",
                     TAIL_LAMP)
    return TargetSpec(label, TargetClass.TRUCK, position, yaw, tuple(parts), length, width, height)


# --------------------------------------------------------------------------------------------
# houses


def make_house(label: str, rng: np.random.Generator, position: Vec3, yaw: float) -> TargetSpec:
    """A gabled house: walls, gables, two roof planes, a front door and windows."""
    depth = float(rng.uniform(6.0, 9.0))  # along x (front wall faces +x)
    span = float(rng.uniform(7.0, 11.0))  # along y (the ridge runs along y)
    storeys = int(rng.integers(1, 3))
    storey_h = float(rng.uniform(2.7, 3.0))
    rise = float(rng.uniform(1.5, 2.5))
    wall_paint = WALL_PAINTS[int(rng.integers(len(WALL_PAINTS)))]
    roof_paint = ROOF_PAINTS[int(rng.integers(len(ROOF_PAINTS)))]
    t = 0.2
    z0 = 0.2
    z_eave = z0 + storeys * storey_h
    hx, hy = depth / 2.0, span / 2.0
    parts: list[PartSpec] = [
        _part("foundation", PartClass.FOUNDATION, FOUNDATION_GREY,
              _box(-hx - 0.1, hx + 0.1, -hy - 0.1, hy + 0.1, 0.0, z0)),
        _part("front-wall", PartClass.WALL, wall_paint, _box(hx - t, hx, -hy, hy, z0, z_eave)),
        _part("back-wall", PartClass.WALL, _shade(wall_paint, 0.97),
              _box(-hx, -hx + t, -hy, hy, z0, z_eave)),
        _part("left-wall", PartClass.WALL, _shade(wall_paint, 0.98),
              _box(-hx + t, hx - t, hy - t, hy, z0, z_eave)),
        _part("right-wall", PartClass.WALL, _shade(wall_paint, 0.99),
              _box(-hx + t, hx - t, -hy, -hy + t, z0, z_eave)),
    ]
    gable = [(-hx, z_eave), (hx, z_eave), (0.0, z_eave + rise)]
    parts.append(_part("left-gable", PartClass.WALL, wall_paint,
                       _prism_xz(gable, hy - t / 2.0, t)))
    parts.append(_part("right-gable", PartClass.WALL, wall_paint,
                       _prism_xz(gable, -hy + t / 2.0, t)))
    over = 0.4
    slope = rise / hx
    eave_lo = (hx + over, z_eave - over * slope)
    ridge = (0.0, z_eave + rise)
    parts.append(_part("roof-front", PartClass.ROOF, roof_paint,
                       _slab_xz(eave_lo, ridge, hy + over, 0.12, lift=0.06)))
    parts.append(_part("roof-back", PartClass.ROOF, _shade(roof_paint, 0.9),
                       _slab_xz((-eave_lo[0], eave_lo[1]), ridge, hy + over, 0.12, lift=0.06)))
    door_y = float(rng.uniform(-(hy - 1.6), hy - 1.6))
    parts.append(_part("door-0", PartClass.DOOR, DOOR_WOOD,
                       _box(hx, hx + 0.05, door_y - 0.5, door_y + 0.5, z0, z0 + 2.1)))
    windows: list[Solid] = []
    for k in range(storeys):
        zw0 = z0 + k * storey_h + 0.9
        zw1 = zw0 + 1.3
        for wall in ("front", "back", "left", "right"):
            along = span if wall in ("front", "back") else depth
            n = max(1, int((along - 1.0) // 2.6))
            centres = [-along / 2.0 + along * (i + 0.5) / n for i in range(n)]
            for c in centres:
                if wall == "front" and k == 0 and abs(c - door_y) < 1.3:
                    continue
                if wall == "front":
                    windows.append(_box(hx, hx + 0.04, c - 0.6, c + 0.6, zw0, zw1))
                elif wall == "back":
                    windows.append(_box(-hx - 0.04, -hx, c - 0.6, c + 0.6, zw0, zw1))
                elif wall == "left":
                    windows.append(_box(c - 0.6, c + 0.6, hy, hy + 0.04, zw0, zw1))
                else:
                    windows.append(_box(c - 0.6, c + 0.6, -hy - 0.04, -hy, zw0, zw1))
    for i, w in enumerate(windows):
        parts.append(PartSpec(f"window-{i}", PartClass.WINDOW, (w,), GLASS))
    return TargetSpec(
        label, TargetClass.HOUSE, position, yaw, tuple(parts),
        depth + 2 * over, span + 2 * over, z_eave + rise + 0.1,
    )


_MAKERS = {TargetClass.CAR: make_car, TargetClass.TRUCK: make_truck, TargetClass.HOUSE: make_house}


def make_target(
    cls: TargetClass, label: str, rng: np.random.Generator, position: Vec3, yaw: float
) -> TargetSpec:
    """Build a target of any class."""
    return _MAKERS[cls](label, rng, position, yaw)
