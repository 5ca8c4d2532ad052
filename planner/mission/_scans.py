"""Range scans kept in the mission directory (``scans/NNNNNN.npz``), and the volumetric map
the loop builds from them when a straight move is blocked."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .. import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyGrid,
    PlanningError,
    occupancy_from_scans,
    plan_volumetric,
)


def _pack(keys: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """One int64 per voxel key (each axis within +-2**20 voxels)."""
    k = keys + (1 << 20)
    out: npt.NDArray[np.int64] = (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]
    return out


__all__ = ["ScanLog", "VolumetricLeg", "plan_leg"]

FloatArray = npt.NDArray[np.float64]


class ScanLog:
    """Scans numbered from 0, written atomically; only numbers below the loop's committed
    scan count are read (a scan from past an interruption is rewritten when redone)."""

    def __init__(self, root: Path, *, voxel: float = 0.2, max_range: float = 30.0) -> None:
        self.root = root / "scans"
        self.voxel = voxel
        self.max_range = max_range
        self._cache: dict[int, tuple[FloatArray, FloatArray]] = {}

    def write(self, index: int, origin: FloatArray, points: FloatArray) -> None:
        """Keep scan ``index`` (points thinned to one per voxel, within ``max_range``)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        o = np.asarray(origin, dtype=np.float64).reshape(3)
        pts = pts[np.linalg.norm(pts - o, axis=1) <= self.max_range]
        if len(pts):
            keys = np.floor(pts / self.voxel).astype(np.int64)
            _, first = np.unique(_pack(keys), return_index=True)
            pts = pts[np.sort(first)]
        self.root.mkdir(parents=True, exist_ok=True)
        path = self.root / f"{index:06d}.npz"
        tmp = self.root / f".{index:06d}.tmp.npz"
        np.savez(tmp, origin=o, points=pts)
        os.replace(tmp, path)
        self._cache[index] = (o, pts)

    def read(self, index: int) -> tuple[FloatArray, FloatArray]:
        """Scan ``index`` as (origin, points)."""
        hit = self._cache.get(index)
        if hit is None:
            with np.load(self.root / f"{index:06d}.npz") as data:
                hit = (np.asarray(data["origin"]), np.asarray(data["points"]))
            self._cache[index] = hit
        return hit

    def latest(self, count: int, *, below: int) -> list[tuple[FloatArray, FloatArray]]:
        """The ``count`` latest scans with numbers below ``below``."""
        return [self.read(i) for i in range(max(0, below - count), below)]


@dataclass(frozen=True, eq=False)
class VolumetricLeg:
    """A VP leg: waypoints (x, y, z) and its planning time and length."""

    points: FloatArray
    length: float
    time_ms: float
    goal: int = 0


def _band(scans: list[tuple[FloatArray, FloatArray]], lo: float, hi: float
          ) -> list[tuple[FloatArray, FloatArray]]:
    return [(o, p[(p[:, 2] >= lo) & (p[:, 2] <= hi)]) for o, p in scans]


def plan_leg(
    scans: list[tuple[FloatArray, FloatArray]],
    start: FloatArray,
    goals: list[FloatArray],
    *,
    flying: bool,
    voxel: float,
    risk: int,
    ground_band: tuple[float, float] = (0.15, 1.2),
) -> VolumetricLeg:
    """Plan with the volumetric planner from ``start`` to the first reachable of ``goals``.

    A ground robot plans on one layer: a cell is occupied when any range return falls in the
    robot's height band above it (``ground_band``), free when a ray crossed it there. A flying
    robot plans in 3-D. The map building counts in the planning time.

    Raises
    ------
    PlanningError
        No goal is reachable or no scan covers them.
    """
    t0 = time.perf_counter()
    if flying:
        grid = occupancy_from_scans(_band(scans, 0.15, float(start[2]) + 6.0), voxel=voxel)
        z = float(start[2])
    else:
        full = occupancy_from_scans(_band(scans, ground_band[0], 3.0), voxel=voxel)
        ks = [k for k in range(full.shape[2])
              if full.origin[2] + (k + 1) * voxel > ground_band[0]
              and full.origin[2] + k * voxel < ground_band[1]]
        layer = full.state[:, :, ks]
        state = np.full(full.shape[:2], UNKNOWN, dtype=np.uint8)
        state[(layer == FREE).any(axis=2)] = FREE
        state[(layer == OCCUPIED).any(axis=2)] = OCCUPIED
        z0 = float(full.origin[2] + ks[0] * voxel) if ks else float(full.origin[2])
        grid = OccupancyGrid(np.array([full.origin[0], full.origin[1], z0]), voxel,
                             state[:, :, None], full.build_s)
        z = z0 + voxel / 2.0
    s = np.array([start[0], start[1], z])
    try:
        here = grid.index_of(s)
    except PlanningError as exc:
        raise PlanningError(f"the robot is outside the mapped area: {exc}") from None
    if grid.state[here] != FREE:  # the robot stands there: returns in its cell are its own
        state = grid.state.copy()
        state[here] = FREE
        grid = OccupancyGrid(grid.origin, grid.voxel, state, grid.build_s)
    last: Exception | None = None
    for k, g in enumerate(goals):
        goal = np.array([g[0], g[1], z if not flying else float(g[2])])
        try:
            idx = grid.index_of(goal)
            if grid.state[idx] == OCCUPIED:
                continue
            path = plan_volumetric(grid, s, goal, risk=risk)
        except PlanningError as exc:
            last = exc
            continue
        pts = path.points.copy()
        pts[-1] = goal
        return VolumetricLeg(pts, path.length, (time.perf_counter() - t0) * 1e3, k)
    raise PlanningError(f"no volumetric path to any of {len(goals)} goal(s)"
                        + (f": {last}" if last else " (none lies in mapped free space)"))
