"""The volumetric baseline (VP): D*+'s cost field on an occupancy map, searched on a 26-grid.

The paper compared its hierarchical planner against D*+ (LTU-RAI/Dsp) on an OctoMap with
0.8 m voxels and risk factor 2. This module rebuilds that baseline fairly:

- **map**: voxels are free, unknown or occupied, from the mission's own range scans (rays carve
  free space up to each return; the return's voxel is occupied). Two builders make the same
  map: :func:`occupancy_from_scans` (numpy ray sampling) and :func:`occupancy_from_octomap`
  (``octomap-python``'s ``insertPointCloud``, then one vectorised label query per voxel centre);
  ``bench/planning.py`` times both.
- **cost field** (read from D*+): free 1, unknown 10000, occupied 2·10⁹; a cell within ±risk
  voxels of an obstacle costs at least 10000/(i²+j²+k²+2), (i, j, k) its offsets.
- **edges**: 26-connected neighbours a, b cost (1 + (c_a + c_b)/2)·|a − b|; occupied cells are
  left out of the graph (their cost would dominate any path anyway).
- **search**: the graph is built vectorised as a sparse matrix and searched with scipy's C
  Dijkstra from the start, goal-directed: the search stops at a cost limit that starts at a
  lower bound of the goal's cost (every metre costs at least 2) and doubles until the goal is
  reached, so a query explores the cells around the start–goal line, not the whole map (its
  distances are exact: a limited Dijkstra settles every cell under the limit).
- **map once, search per query**: :func:`volumetric_map` builds the cost field and the graph
  once (as D*+ keeps its map); :func:`plan_volumetric` takes that map, or a bare grid and then
  builds them inside the call. The times of map, cost field, graph and search are reported
  apart.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from lsg_db import MissingExtraError

from ._route import PlanningError

__all__ = ["CostField", "OccupancyGrid", "VolumetricMap", "VolumetricPath", "cost_field",
           "occupancy_from_octomap", "occupancy_from_scans", "plan_volumetric", "volumetric_map"]

FloatArray = npt.NDArray[np.float64]
UNKNOWN, FREE, OCCUPIED = 0, 1, 2
FREE_COST, UNKNOWN_COST, OCCUPIED_COST = 1.0, 10_000.0, 2e9
_MIN_COST_PER_METRE = 1.0 + FREE_COST  # (1 + (c_a + c_b)/2) with both cells free


@dataclass(frozen=True)
class OccupancyGrid:
    """A voxel grid: ``state[i, j, k]`` is UNKNOWN (0), FREE (1) or OCCUPIED (2); voxel
    ``(i, j, k)`` spans ``origin + voxel·(i, j, k)`` to ``+ voxel``."""

    origin: FloatArray
    voxel: float
    state: npt.NDArray[np.uint8]
    build_s: float = 0.0

    @property
    def shape(self) -> tuple[int, int, int]:
        s = self.state.shape
        return (int(s[0]), int(s[1]), int(s[2]))

    def index_of(self, point: FloatArray) -> tuple[int, int, int]:
        ijk = np.floor((np.asarray(point, dtype=np.float64) - self.origin) / self.voxel)
        i, j, k = (int(v) for v in ijk)
        if not all(0 <= v < n for v, n in zip((i, j, k), self.shape, strict=True)):
            raise PlanningError(f"point {np.asarray(point).tolist()} lies outside the map")
        return i, j, k

    def centre_of(self, flat: npt.NDArray[np.int64]) -> FloatArray:
        ijk = np.column_stack(np.unravel_index(flat, self.shape))
        centres: FloatArray = self.origin + (ijk + 0.5) * self.voxel
        return centres


def _grid_for(points: FloatArray, origins: FloatArray, voxel: float,
              margin: float) -> tuple[FloatArray, tuple[int, int, int]]:
    lo = np.minimum(points.min(axis=0), origins.min(axis=0)) - margin
    hi = np.maximum(points.max(axis=0), origins.max(axis=0)) + margin
    lo = np.floor(lo / voxel) * voxel
    shape = np.ceil((hi - lo) / voxel).astype(int)
    return lo, (int(shape[0]), int(shape[1]), int(shape[2]))


def occupancy_from_scans(
    scans: list[tuple[FloatArray, FloatArray]],
    *,
    voxel: float = 0.8,
    margin: float = 2.0,
    max_range: float = 100.0,
) -> OccupancyGrid:
    """Build the map from range scans: ``[(origin (3,), points (N, 3)), ...]`` in the world frame.

    Each ray marks the voxels it crosses free (sampled every half voxel) and its end voxel
    occupied; returns beyond ``max_range`` only carve.
    """
    start = time.perf_counter()
    origins = np.array([o for o, _ in scans], dtype=np.float64).reshape(-1, 3)
    points = np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, 3) for _, p in scans])
    lo, shape = _grid_for(points, origins, voxel, margin)
    state = np.zeros(shape, dtype=np.uint8)
    flat_state = state.reshape(-1)
    step = voxel / 2
    hits = []
    for origin, pts in scans:
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
        d = pts - origin
        r = np.linalg.norm(d, axis=1)
        keep = r > 1e-6
        d, r, pts = d[keep], r[keep], pts[keep]
        n_steps = int(np.ceil(min(r.max(initial=0.0), max_range) / step))
        if n_steps == 0:
            continue
        s = np.arange(n_steps) * step  # distances along each ray
        along = s[None, :] < np.minimum(r, max_range)[:, None] - step  # stop short of the hit
        samples = origin + (d / r[:, None])[:, None, :] * s[None, :, None]
        ijk = np.floor((samples[along] - lo) / voxel).astype(np.int64)
        flat_state[np.ravel_multi_index(ijk.T, shape, mode="clip")] = FREE
        hits.append(pts[r <= max_range])
    if hits:
        ijk = np.floor((np.concatenate(hits) - lo) / voxel).astype(np.int64)
        flat_state[np.ravel_multi_index(ijk.T, shape, mode="clip")] = OCCUPIED
    return OccupancyGrid(lo, voxel, state, time.perf_counter() - start)


def occupancy_from_octomap(
    scans: list[tuple[FloatArray, FloatArray]],
    *,
    voxel: float = 0.8,
    margin: float = 2.0,
    max_range: float = 100.0,
) -> OccupancyGrid:
    """The same map through OctoMap (``pip install octomap-python``), as the paper built it."""
    try:
        import octomap
    except ImportError as exc:
        raise MissingExtraError(
            "the OctoMap map builder needs octomap-python: pip install octomap-python"
        ) from exc
    start = time.perf_counter()
    tree = octomap.OcTree(voxel)
    for origin, pts in scans:
        tree.insertPointCloud(np.asarray(pts, dtype=np.float64).reshape(-1, 3),
                              np.asarray(origin, dtype=np.float64), maxrange=max_range)
    origins = np.array([o for o, _ in scans], dtype=np.float64).reshape(-1, 3)
    points = np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, 3) for _, p in scans])
    lo, shape = _grid_for(points, origins, voxel, margin)
    ijk = np.indices(shape).reshape(3, -1).T
    labels = np.asarray(tree.getLabels(lo + (ijk + 0.5) * voxel))  # -1 unknown, 0 free, 1 occ.
    state = np.choose(labels + 1, [UNKNOWN, FREE, OCCUPIED]).astype(np.uint8).reshape(shape)
    return OccupancyGrid(lo, voxel, state, time.perf_counter() - start)


@dataclass(frozen=True)
class CostField:
    grid: OccupancyGrid
    cost: FloatArray
    build_s: float


def cost_field(grid: OccupancyGrid, *, risk: int = 2) -> CostField:
    """D*+'s cell costs: free 1, unknown 10000, occupied 2e9, and the risk zone around
    obstacles: at least 10000/(i²+j²+k²+2) within ±``risk`` voxels."""
    start = time.perf_counter()
    base = np.where(grid.state == FREE, FREE_COST, UNKNOWN_COST)
    base[grid.state == OCCUPIED] = OCCUPIED_COST
    r = np.arange(-risk, risk + 1)
    i, j, k = np.meshgrid(r, r, r, indexing="ij")
    weights = UNKNOWN_COST / (i * i + j * j + k * k + 2.0)
    occupied = np.where(grid.state == OCCUPIED, 0.0, -np.inf)
    # grey dilation adds the structure: max over neighbours of (0 + weight) where occupied
    zone = ndimage.grey_dilation(occupied, structure=weights, mode="constant", cval=-np.inf)
    cost = np.maximum(base, np.where(np.isfinite(zone), zone, 0.0))
    return CostField(grid, cost, time.perf_counter() - start)


_OFFSETS = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                     if (a, b, c) > (0, 0, 0)])


def _graph(field: CostField) -> sparse.csr_matrix:
    shape = field.grid.shape
    cost = field.cost
    passable = field.grid.state != OCCUPIED
    rows, cols, vals = [], [], []
    ids = np.arange(cost.size).reshape(shape)
    for off in _OFFSETS:
        a = tuple(slice(max(0, -o), n - max(0, o)) for o, n in zip(off, shape, strict=True))
        b = tuple(slice(max(0, o), n - max(0, -o)) for o, n in zip(off, shape, strict=True))
        ok = passable[a] & passable[b]
        length = float(np.linalg.norm(off)) * field.grid.voxel
        w = (1.0 + (cost[a][ok] + cost[b][ok]) / 2.0) * length
        rows.append(ids[a][ok])
        cols.append(ids[b][ok])
        vals.append(w)
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    v = np.concatenate(vals)
    n = cost.size
    return sparse.csr_matrix((np.concatenate([v, v]), (np.concatenate([r, c]),
                                                       np.concatenate([c, r]))), shape=(n, n))


@dataclass(frozen=True)
class VolumetricMap:
    """A grid with its cost field and 26-connected search graph, built once and searched by
    every query (:func:`volumetric_map`)."""

    grid: OccupancyGrid
    field: CostField
    graph: sparse.csr_matrix
    graph_s: float
    component: npt.NDArray[np.int32]  # connected component of each cell

    @property
    def build_s(self) -> float:
        """Map, cost field and graph building, seconds."""
        return self.grid.build_s + self.field.build_s + self.graph_s


def volumetric_map(grid: OccupancyGrid, *, risk: int = 2) -> VolumetricMap:
    """The cost field and search graph of ``grid`` (D*+'s costs, ``risk`` voxels of risk
    zone), for many :func:`plan_volumetric` queries."""
    field = cost_field(grid, risk=risk)
    t0 = time.perf_counter()
    graph = _graph(field)
    _, component = csgraph.connected_components(graph, directed=False)
    return VolumetricMap(grid, field, graph, time.perf_counter() - t0, component)


@dataclass(frozen=True)
class VolumetricPath:
    """A VP path: voxel centres from start to goal, its length and cost, and the time spent
    building the map, the cost field, the graph, and searching (the building times are 0 when
    the query was given a prebuilt :class:`VolumetricMap`)."""

    points: FloatArray
    length: float
    cost: float
    map_s: float
    field_s: float
    graph_s: float
    search_s: float

    @property
    def total_s(self) -> float:
        return self.map_s + self.field_s + self.graph_s + self.search_s


def _bounded_dijkstra(graph: sparse.csr_matrix, s: int, g: int, bound: float
                      ) -> tuple[FloatArray, npt.NDArray[np.int32]]:
    """Dijkstra from ``s`` stopped at a cost limit that starts at ``bound`` (a lower bound of
    the goal's cost) and doubles until ``g`` is settled (``g`` must be reachable)."""
    limit = max(bound * 1.25, 1e-9)
    while True:
        dist, pred = csgraph.dijkstra(graph, indices=s, return_predecessors=True, limit=limit)
        if np.isfinite(dist[g]):
            return dist, pred
        limit *= 2.0


def plan_volumetric(
    grid: OccupancyGrid | VolumetricMap, start: FloatArray, goal: FloatArray, *, risk: int = 2
) -> VolumetricPath:
    """Shortest path under D*+'s costs from ``start`` to ``goal`` (world points).

    ``grid`` is a prebuilt :class:`VolumetricMap` (searched only; ``risk`` is the map's), or an
    :class:`OccupancyGrid` whose cost field and graph are then built inside the call and timed.
    """
    if isinstance(grid, VolumetricMap):
        vmap, built = grid, False
    else:
        vmap, built = volumetric_map(grid, risk=risk), True
    occupancy = vmap.grid
    s = int(np.ravel_multi_index(occupancy.index_of(start), occupancy.shape))
    g = int(np.ravel_multi_index(occupancy.index_of(goal), occupancy.shape))
    for name, cell in (("start", s), ("goal", g)):
        if occupancy.state.reshape(-1)[cell] == OCCUPIED:
            raise PlanningError(f"the {name} lies in an occupied voxel")
    t0 = time.perf_counter()
    if vmap.component[s] != vmap.component[g]:
        raise PlanningError("no volumetric path: the goal is cut off by obstacles")
    ends = occupancy.centre_of(np.array([s, g], dtype=np.int64))
    bound = _MIN_COST_PER_METRE * float(np.linalg.norm(ends[1] - ends[0]))
    dist, pred = _bounded_dijkstra(vmap.graph, s, g, bound)
    search_s = time.perf_counter() - t0
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    path.reverse()
    points = occupancy.centre_of(np.asarray(path, dtype=np.int64))
    length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    if built:
        return VolumetricPath(points, length, float(dist[g]), occupancy.build_s,
                              vmap.field.build_s, vmap.graph_s, search_s)
    return VolumetricPath(points, length, float(dist[g]), 0.0, 0.0, 0.0, search_s)
