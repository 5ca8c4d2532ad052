"""The volumetric baseline on a real simulated scan (D*+ costs, paths avoid obstacles) and on a
small hand-made map (the goal-directed search on a prebuilt map against networkx)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from planner import (
    OCCUPIED,
    OccupancyGrid,
    PlanningError,
    cost_field,
    occupancy_from_octomap,
    occupancy_from_scans,
    plan_volumetric,
    volumetric_map,
)


@pytest.fixture(scope="module")
def scans() -> list[tuple[np.ndarray, np.ndarray]]:
    """VLP-16 scans from eight places around the showroom car."""
    sim = pytest.importorskip("sim", reason="these volumetric tests scan a pybullet scene")
    world = sim.World(sim.scenario("showroom:car"))
    lidar = sim.LidarModel(horizontal_resolution_deg=0.5, max_range=30.0)
    out = []
    try:
        for k in range(8):
            a = 2 * math.pi * k / 8
            origin = (6.5 * math.cos(a), 6.5 * math.sin(a), 0.7)
            scan = lidar.scan(world, (*origin, 0.0, 0.0, 0.0, 1.0))
            out.append((np.asarray(scan.origin), np.asarray(scan.points)))
    finally:
        world.close()
    return out


def test_map_builders_agree(scans: list[tuple[np.ndarray, np.ndarray]]) -> None:
    ours = occupancy_from_scans(scans)
    pytest.importorskip("octomap")
    octo = occupancy_from_octomap(scans)
    assert ours.shape == octo.shape and np.allclose(ours.origin, octo.origin)
    occupied_ours = ours.state == OCCUPIED
    occupied_octo = octo.state == OCCUPIED
    overlap = (occupied_ours & occupied_octo).sum() / max(occupied_octo.sum(), 1)
    assert overlap > 0.9  # OctoMap's probabilistic updates clear a few grazing hits


def test_cost_field_follows_dstar_plus(scans: list[tuple[np.ndarray, np.ndarray]]) -> None:
    grid = occupancy_from_scans(scans)
    field = cost_field(grid, risk=2)
    state = grid.state
    assert np.all(field.cost[state == OCCUPIED] == 2e9)
    free = state == 1
    assert field.cost[free].min() == 1.0
    checked = 0
    for occ in np.argwhere(state == OCCUPIED)[:200]:
        for offset, expected in (((1, 0, 0), 10000 / 3), ((1, 1, 0), 10000 / 4),
                                 ((2, 2, 2), 10000 / 14)):
            cell = tuple(occ + offset)
            if all(0 <= c < n for c, n in zip(cell, grid.shape, strict=True)) and (
                state[cell] != OCCUPIED
            ):
                assert field.cost[cell] >= expected - 1e-9
                checked += 1
    assert checked > 50


def test_volumetric_path_goes_around_the_car(scans: list[tuple[np.ndarray, np.ndarray]]) -> None:
    grid = occupancy_from_scans(scans)
    start, goal = np.array([-6.0, 0.0, 1.2]), np.array([6.0, 0.0, 1.2])
    path = plan_volumetric(grid, start, goal)
    cells = [grid.index_of(p) for p in path.points]
    assert all(grid.state[c] != OCCUPIED for c in cells)
    assert np.linalg.norm(path.points[0] - start) < grid.voxel
    assert np.linalg.norm(path.points[-1] - goal) < grid.voxel
    assert path.length > 12.0  # the straight line runs through the car
    steps = np.abs(np.diff(np.array(cells), axis=0))
    assert steps.max() <= 1  # 26-connected moves
    assert path.total_s >= path.search_s > 0


def test_blocked_and_outside_goals(scans: list[tuple[np.ndarray, np.ndarray]]) -> None:
    grid = occupancy_from_scans(scans)
    with pytest.raises(PlanningError, match="outside the map"):
        plan_volumetric(grid, np.array([-6.0, 0.0, 1.2]), np.array([500.0, 0.0, 1.2]))
    sealed = OccupancyGrid(grid.origin, grid.voxel, np.full(grid.shape, OCCUPIED, np.uint8))
    with pytest.raises(PlanningError, match="occupied"):
        plan_volumetric(sealed, np.array([-6.0, 0.0, 1.2]), np.array([6.0, 0.0, 1.2]))


def _small_grid() -> OccupancyGrid:
    """A 14×10×3 map without a simulator: free space, a wall of occupied voxels with one gap,
    and a block of unknown voxels."""
    state = np.full((14, 10, 3), 1, np.uint8)
    state[7, :, :] = OCCUPIED
    state[7, 8, 1] = 1  # the gap
    state[2:5, 2:6, :] = 0  # unknown
    return OccupancyGrid(np.zeros(3), 0.8, state)


def _reference_cost(grid: OccupancyGrid, cost: np.ndarray, a: tuple[int, int, int],
                    b: tuple[int, int, int]) -> float:
    """networkx Dijkstra over the 26-grid built here from D*+'s edge rule."""
    import networkx as nx

    g = nx.Graph()
    shape = grid.shape
    for cell in itertools.product(*(range(n) for n in shape)):
        if grid.state[cell] == OCCUPIED:
            continue
        for off in itertools.product((-1, 0, 1), repeat=3):
            other = tuple(c + o for c, o in zip(cell, off, strict=True))
            if off == (0, 0, 0) or not all(0 <= c < n for c, n in zip(other, shape, strict=True)):
                continue
            if grid.state[other] == OCCUPIED:
                continue
            length = math.sqrt(sum(o * o for o in off)) * grid.voxel
            g.add_edge(cell, other, weight=(1 + (cost[cell] + cost[other]) / 2) * length)
    return float(nx.dijkstra_path_length(g, a, b))


def test_goal_directed_search_on_a_prebuilt_map_matches_networkx() -> None:
    grid = _small_grid()
    vmap = volumetric_map(grid)
    field = cost_field(grid)
    for start, goal in (((1.0, 1.0, 1.0), (10.5, 1.0, 1.0)),  # through the gap, round the wall
                        ((0.5, 7.5, 0.5), (5.0, 1.0, 2.0)),
                        ((1.0, 1.0, 1.0), (2.0, 3.0, 1.0))):  # into the unknown block
        s, g = np.array(start), np.array(goal)
        path = plan_volumetric(vmap, s, g)
        expected = _reference_cost(grid, field.cost, grid.index_of(s), grid.index_of(g))
        assert path.cost == pytest.approx(expected)
        assert plan_volumetric(grid, s, g).cost == pytest.approx(expected)  # map built inside
        assert path.map_s == path.field_s == path.graph_s == 0.0 < path.search_s
        cells = [grid.index_of(p) for p in path.points]
        assert cells[0] == grid.index_of(s) and cells[-1] == grid.index_of(g)
        assert all(grid.state[c] != OCCUPIED for c in cells)
    sealed = grid.state.copy()
    sealed[7, 8, 1] = OCCUPIED
    closed = volumetric_map(OccupancyGrid(grid.origin, grid.voxel, sealed))
    with pytest.raises(PlanningError, match="cut off"):
        plan_volumetric(closed, np.array([1.0, 1.0, 1.0]), np.array([10.5, 1.0, 1.0]))
