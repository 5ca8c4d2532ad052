"""The pybullet world built from a scenario, with its body registry."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._assets import ObstacleKind, PartClass, PartSpec, Solid, SolidKind, TargetClass, TargetSpec
from ._bullet import bullet
from ._errors import WorldClosedError
from ._geometry import quat_from_yaw
from ._scenarios import Scenario, TargetTruth

__all__ = ["MAX_RAYS_PER_BATCH", "BodyInfo", "BodyKind", "Contact", "PartRef", "RayHits", "World"]

MAX_RAYS_PER_BATCH = 16383
"""pybullet's limit on rays per ``rayTestBatch`` call (16384 silently returns one fewer)."""

GROUND_COLOUR = (0.40, 0.45, 0.34, 1.0)
ROAD_COLOUR = (0.24, 0.24, 0.26, 1.0)


class BodyKind(StrEnum):
    """What a body in the world is."""

    GROUND = "ground"
    ROAD = "road"
    BUILDING = "building"
    WALL = "wall"
    TARGET = "target"


@dataclass(frozen=True)
class BodyInfo:
    """Registry entry of one pybullet body."""

    body: int
    name: str
    kind: BodyKind
    target_cls: TargetClass | None = None
    parts: tuple[str, ...] = ()
    part_classes: tuple[PartClass, ...] = ()

    @property
    def is_obstacle(self) -> bool:
        """Whether a ground robot must keep clear of it (everything but ground and road)."""
        return self.kind not in (BodyKind.GROUND, BodyKind.ROAD)


@dataclass(frozen=True)
class PartRef:
    """A (body, link) resolved to its target and part."""

    target: str
    target_cls: TargetClass
    part: str
    cls: PartClass
    body: int
    link: int


@dataclass(frozen=True, eq=False)
class RayHits:
    """Result of a batch of rays; misses have body -1 and fraction 1."""

    body: NDArray[np.int32]
    link: NDArray[np.int32]
    fraction: NDArray[np.float64]
    position: NDArray[np.float64]

    @property
    def hit(self) -> NDArray[np.bool_]:
        """Which rays hit something."""
        out: NDArray[np.bool_] = self.body >= 0
        return out


@dataclass(frozen=True)
class Contact:
    """The first obstacle found closer than the clearance."""

    body: int
    link: int
    name: str
    distance: float
    point: tuple[float, float, float]


def _triangles_outward(verts: NDArray[np.float64], tris: list[tuple[int, int, int]]) -> list[int]:
    centre = verts.mean(axis=0)
    out: list[int] = []
    for a, b, c in tris:
        n = np.cross(verts[b] - verts[a], verts[c] - verts[a])
        if float(np.dot(n, verts[a] + verts[b] + verts[c] - 3 * centre)) < 0:
            b, c = c, b
        out += [a, b, c]
    return out


def _prism_mesh(solid: Solid) -> tuple[list[list[float]], list[int]]:
    verts = np.asarray(solid.vertices, dtype=np.float64)
    n = len(verts) // 2
    tris: list[tuple[int, int, int]] = []
    for i in range(1, n - 1):
        tris.append((0, i, i + 1))
        tris.append((n, n + i, n + i + 1))
    for i in range(n):
        j = (i + 1) % n
        tris.append((i, j, n + j))
        tris.append((i, n + j, n + i))
    return verts.tolist(), _triangles_outward(verts, tris)


class World:
    """A pybullet physics client (DIRECT mode) holding one scenario.

    Several worlds can coexist: every call passes this world's client id. Use it as a context
    manager or call :meth:`close`.

    Parameters
    ----------
    scenario
        What to build.
    """

    def __init__(self, scenario: Scenario) -> None:
        self._pb: Any = bullet()
        self._cid: int = int(self._pb.connect(self._pb.DIRECT))
        self._closed = False
        self.scenario = scenario
        self._bodies: dict[int, BodyInfo] = {}
        self._by_name: dict[str, int] = {}
        self._truth = scenario.ground_truth()
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    # ---------------------------------------------------------------------------- lifecycle
    @property
    def client(self) -> int:
        """The pybullet physics client id."""
        self._check_open()
        return self._cid

    @property
    def pb(self) -> Any:
        """The pybullet module (pass :attr:`client` as ``physicsClientId``)."""
        return self._pb

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def close(self) -> None:
        """Disconnect the physics client; idempotent."""
        if not self._closed:
            self._closed = True
            self._pb.disconnect(physicsClientId=self._cid)

    def __enter__(self) -> World:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise WorldClosedError(f"world of scenario {self.scenario.name} is closed")

    # ---------------------------------------------------------------------------- building
    def _register(self, info: BodyInfo) -> None:
        self._bodies[info.body] = info
        self._by_name[info.name] = info.body

    def _build(self) -> None:
        pb, cid = self._pb, self._cid
        half = self.scenario.extent / 2.0 + 30.0
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[half, half, 0.05],
                                      physicsClientId=cid)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[half, half, 0.05],
                                   rgbaColor=GROUND_COLOUR, physicsClientId=cid)
        ground = pb.createMultiBody(0, col, vis, basePosition=[0, 0, -0.05], physicsClientId=cid)
        self._register(BodyInfo(int(ground), "ground", BodyKind.GROUND))
        for i, road in enumerate(self.scenario.roads):
            vis = pb.createVisualShape(
                pb.GEOM_BOX, halfExtents=[road.half_extents[0], road.half_extents[1], 0.005],
                rgbaColor=ROAD_COLOUR, physicsClientId=cid,
            )
            body = pb.createMultiBody(
                0, -1, vis, basePosition=[road.centre[0], road.centre[1], 0.005],
                baseOrientation=quat_from_yaw(road.yaw), physicsClientId=cid,
            )
            self._register(BodyInfo(int(body), f"road-{i}", BodyKind.ROAD))
        for ob in self.scenario.obstacles:
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=ob.half_extents,
                                          physicsClientId=cid)
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=ob.half_extents,
                                       rgbaColor=ob.colour, physicsClientId=cid)
            body = pb.createMultiBody(0, col, vis, basePosition=ob.position,
                                      baseOrientation=quat_from_yaw(ob.yaw), physicsClientId=cid)
            kind = BodyKind.BUILDING if ob.kind is ObstacleKind.BUILDING else BodyKind.WALL
            self._register(BodyInfo(int(body), ob.name, kind))
        for target in self.scenario.targets:
            self._build_target(target)

    def _shapes(self, part: PartSpec, *, framed: bool) -> tuple[int, int]:
        """Collision and visual shape of a part.

        ``framed``: place the solid by a shape frame offset (the base) instead of by the link
        frame (links, whose frame is the solid's own).
        """
        pb, cid = self._pb, self._cid
        if len(part.solids) > 1:
            if any(s.kind is not SolidKind.BOX for s in part.solids):
                raise ValueError(f"part {part.name}: only boxes can be combined")
            kw: dict[str, Any] = {
                "shapeTypes": [pb.GEOM_BOX] * len(part.solids),
                "halfExtents": [list(s.half_extents) for s in part.solids],
            }
            col = pb.createCollisionShapeArray(
                collisionFramePositions=[list(s.position) for s in part.solids],
                collisionFrameOrientations=[list(s.orientation) for s in part.solids],
                physicsClientId=cid, **kw,
            )
            vis = pb.createVisualShapeArray(
                rgbaColors=[list(part.colour)] * len(part.solids),
                visualFramePositions=[list(s.position) for s in part.solids],
                visualFrameOrientations=[list(s.orientation) for s in part.solids],
                physicsClientId=cid, **kw,
            )
            return int(col), int(vis)
        s = part.solids[0]
        frame_c: dict[str, Any] = {}
        frame_v: dict[str, Any] = {}
        if framed:
            frame_c = {"collisionFramePosition": s.position,
                       "collisionFrameOrientation": s.orientation}
            frame_v = {"visualFramePosition": s.position,
                       "visualFrameOrientation": s.orientation}
        if s.kind is SolidKind.BOX:
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=s.half_extents,
                                          physicsClientId=cid, **frame_c)
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=s.half_extents,
                                       rgbaColor=part.colour, physicsClientId=cid, **frame_v)
        elif s.kind is SolidKind.CYLINDER:
            r, h = s.half_extents[0], 2.0 * s.half_extents[2]
            col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=h,
                                          physicsClientId=cid, **frame_c)
            vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=r, length=h,
                                       rgbaColor=part.colour, physicsClientId=cid, **frame_v)
        else:
            verts, idx = _prism_mesh(s)
            col = pb.createCollisionShape(pb.GEOM_MESH, vertices=verts, physicsClientId=cid,
                                          **frame_c)
            vis = pb.createVisualShape(pb.GEOM_MESH, vertices=verts, indices=idx,
                                       rgbaColor=part.colour, physicsClientId=cid, **frame_v)
        return int(col), int(vis)

    def _build_target(self, target: TargetSpec) -> None:
        pb, cid = self._pb, self._cid
        base_col, base_vis = self._shapes(target.parts[0], framed=True)
        links = target.parts[1:]
        cols, viss, poss, orns = [], [], [], []
        for part in links:
            if len(part.solids) != 1:
                raise ValueError(f"{target.label} {part.name}: a link part has one solid")
            c, v = self._shapes(part, framed=False)
            cols.append(c)
            viss.append(v)
            poss.append(list(part.solids[0].position))
            orns.append(list(part.solids[0].orientation))
        n = len(links)
        body = pb.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=base_col,
            baseVisualShapeIndex=base_vis,
            basePosition=target.position,
            baseOrientation=quat_from_yaw(target.yaw),
            linkMasses=[0.0] * n,
            linkCollisionShapeIndices=cols,
            linkVisualShapeIndices=viss,
            linkPositions=poss,
            linkOrientations=orns,
            linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
            linkParentIndices=[0] * n,
            linkJointTypes=[pb.JOINT_FIXED] * n,
            linkJointAxis=[[0.0, 0.0, 1.0]] * n,
            physicsClientId=cid,
        )
        got = pb.getNumJoints(body, physicsClientId=cid)
        if got != n:  # pragma: no cover - pybullet would have merged links
            raise RuntimeError(f"{target.label}: expected {n} links, pybullet made {got}")
        self._register(BodyInfo(int(body), target.label, BodyKind.TARGET, target.cls,
                                target.part_names, tuple(p.cls for p in target.parts)))

    # ---------------------------------------------------------------------------- registry
    @property
    def bodies(self) -> dict[int, BodyInfo]:
        """Every body by pybullet id."""
        return dict(self._bodies)

    @property
    def truth(self) -> tuple[TargetTruth, ...]:
        """Ground truth of the scenario's targets."""
        return self._truth

    def truth_of(self, label: str) -> TargetTruth:
        """Ground truth of one target."""
        for t in self._truth:
            if t.label == label:
                return t
        known = ", ".join(t.label for t in self._truth)
        raise KeyError(f"no target {label!r}; targets: {known}")

    def body_id(self, name: str) -> int:
        """Pybullet id of a body by name (``car-0``, ``building-3``, ``ground``)."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"no body named {name!r} in {self.scenario.name}") from None

    def body(self, body: int) -> BodyInfo:
        """Registry entry of a body id."""
        return self._bodies[body]

    def target_bodies(self) -> list[int]:
        """Ids of all target bodies."""
        return [b for b, i in self._bodies.items() if i.kind is BodyKind.TARGET]

    def part(self, body: int, link: int) -> PartRef | None:
        """Resolve a (body, link) to a target part, or ``None`` for non-targets."""
        info = self._bodies.get(body)
        if info is None or info.kind is not BodyKind.TARGET or info.target_cls is None:
            return None
        i = link + 1
        if not 0 <= i < len(info.parts):
            return None
        return PartRef(info.name, info.target_cls, info.parts[i], info.part_classes[i], body, link)

    def describe(self, body: int, link: int = -1) -> str:
        """Human-readable name of a (body, link): ``car-0 front-bumper``, ``building-2``."""
        ref = self.part(body, link)
        if ref is not None:
            return f"{ref.target} {ref.part}"
        info = self._bodies.get(body)
        return info.name if info is not None else f"body {body}"

    # ---------------------------------------------------------------------------- queries
    def aabb(self, body: int, link: int = -1) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Axis-aligned box of a body's link as pybullet sees it."""
        lo, hi = self._pb.getAABB(body, link, physicsClientId=self.client)
        return np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)

    @staticmethod
    def decode_segmentation(seg: ArrayLike) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Split a mask of ``ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX`` values.

        Returns
        -------
        (object_ids, link_ids)
            Object id ``v & 0xFFFFFF`` and link ``(v >> 24) - 1`` (base -1); background pixels
            are -1 in both.
        """
        v = np.asarray(seg, dtype=np.int64)
        bg = v < 0
        obj = np.where(bg, -1, v & 0xFFFFFF).astype(np.int32)
        link = np.where(bg, -1, (v >> 24) - 1).astype(np.int32)
        return obj, link

    def ray_test(
        self, origins: ArrayLike, ends: ArrayLike, *, threads: int = 1
    ) -> RayHits:
        """Cast rays in batches of at most :data:`MAX_RAYS_PER_BATCH`.

        Parameters
        ----------
        origins, ends
            Nx3 start and end points (world frame); one origin may be given for all rays.
        threads
            ``numThreads`` of ``rayTestBatch`` (0: all cores).
        """
        ends_a = np.asarray(ends, dtype=np.float64).reshape(-1, 3)
        orig_a = np.broadcast_to(np.asarray(origins, dtype=np.float64).reshape(-1, 3),
                                 ends_a.shape)
        n = len(ends_a)
        body = np.full(n, -1, dtype=np.int32)
        link = np.full(n, -1, dtype=np.int32)
        frac = np.ones(n, dtype=np.float64)
        pos = np.zeros((n, 3), dtype=np.float64)
        cid = self.client
        for start in range(0, n, MAX_RAYS_PER_BATCH):
            stop = min(n, start + MAX_RAYS_PER_BATCH)
            res = self._pb.rayTestBatch(
                orig_a[start:stop].tolist(), ends_a[start:stop].tolist(),
                numThreads=threads, physicsClientId=cid,
            )
            if len(res) != stop - start:  # pragma: no cover - guards pybullet's batch limit
                raise RuntimeError(f"rayTestBatch returned {len(res)} of {stop - start} rays")
            body[start:stop] = [r[0] for r in res]
            link[start:stop] = [r[1] for r in res]
            frac[start:stop] = [r[2] for r in res]
            pos[start:stop] = [r[3] for r in res]
        return RayHits(body, link, frac, pos)

    def overlapping(self, lo: Sequence[float], hi: Sequence[float]) -> list[int]:
        """Bodies whose broad-phase box overlaps ``[lo, hi]``, in id order."""
        res = self._pb.getOverlappingObjects(list(lo), list(hi), physicsClientId=self.client)
        return sorted({int(b) for b, _ in res}) if res else []

    def create_shape(self, kind: str, *, radius: float, height: float = 0.0) -> int:
        """A collision shape for probing (``sphere`` or ``cylinder`` along z)."""
        pb, cid = self._pb, self.client
        if kind == "sphere":
            return int(pb.createCollisionShape(pb.GEOM_SPHERE, radius=radius,
                                               physicsClientId=cid))
        if kind == "cylinder":
            return int(pb.createCollisionShape(pb.GEOM_CYLINDER, radius=radius, height=height,
                                               physicsClientId=cid))
        raise ValueError(f"unknown probe shape {kind!r}; known: sphere, cylinder")

    def first_contact(
        self, shape: int, position: Sequence[float], bodies: Iterable[int], *, clearance: float
    ) -> Contact | None:
        """The first of ``bodies`` closer than ``clearance`` to ``shape`` placed at ``position``.

        This is the teleport-and-check test of a kinematic robot: no body is moved, the shape
        is placed for the query only.
        """
        pb, cid = self._pb, self.client
        pos = [float(v) for v in position]
        for b in bodies:
            pts = pb.getClosestPoints(bodyA=-1, bodyB=b, distance=clearance,
                                      collisionShapeA=shape, collisionShapePositionA=pos,
                                      physicsClientId=cid)
            if pts:
                best = min(pts, key=lambda q: q[8])
                if best[8] < clearance:
                    link = int(best[4])
                    point = (float(best[6][0]), float(best[6][1]), float(best[6][2]))
                    return Contact(int(b), link, self.describe(int(b), link), float(best[8]),
                                   point)
        return None
