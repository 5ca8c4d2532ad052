"""The volumetric baseline against D*+'s formula, cell by cell, and its path against networkx.

The reference is written out here from the formula in ``docs/architecture.md`` (free 1,
unknown 10000, occupied 2·10⁹; a cell within ±risk voxels of an obstacle costs at least
10000/(i²+j²+k²+2), (i, j, k) the offsets; an edge between 26-connected neighbours costs
``(1 + (c_a + c_b)/2) × length``; occupied cells are not passable), with plain loops, and the
shortest path on that graph comes from networkx: nothing of ``planner._volumetric`` is reused.
"""

from __future__ import annotations

import itertools
import math

import networkx as nx
import numpy as np
import numpy.typing as npt
import pytest

from planner import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyGrid,
    PlanningError,
    cost_field,
    plan_volumetric,
)

VOXEL = 0.8
Cell = tuple[int, int, int]


def random_grid(seed: int, shape: Cell = (7, 6, 4), *, occupied: float = 0.18,
                unknown: float = 0.12) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    u = rng.random(shape)
    state = np.full(shape, FREE, dtype=np.uint8)
    state[u < occupied + unknown] = UNKNOWN
    state[u < occupied] = OCCUPIED
    return OccupancyGrid(np.array([-1.0, 2.0, 0.4]), VOXEL, state)


def reference_costs(state: npt.NDArray[np.uint8], risk: int) -> dict[Cell, float]:
    """D*+'s cell costs by brute force: every cell against every obstacle."""
    base = {FREE: 1.0, UNKNOWN: 10_000.0, OCCUPIED: 2e9}
    cells = list(itertools.product(*(range(n) for n in state.shape)))
    obstacles = [c for c in cells if state[c] == OCCUPIED]
    out = {}
    for c in cells:
        cost = base[int(state[c])]
        for o in obstacles:
            d = [a - b for a, b in zip(c, o, strict=True)]
            if max(abs(x) for x in d) <= risk:
                cost = max(cost, 10_000.0 / (d[0] ** 2 + d[1] ** 2 + d[2] ** 2 + 2))
        out[c] = cost
    return out


def reference_graph(state: npt.NDArray[np.uint8], costs: dict[Cell, float],
                    voxel: float) -> nx.Graph:
    graph = nx.Graph()
    free = [c for c in costs if state[c] != OCCUPIED]
    graph.add_nodes_from(free)
    steps = [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)]
    for a in free:
        for d in steps:
            b = (a[0] + d[0], a[1] + d[1], a[2] + d[2])
            if b in costs and state[b] != OCCUPIED:
                length = math.sqrt(sum(x * x for x in d)) * voxel
                graph.add_edge(a, b, weight=(1 + (costs[a] + costs[b]) / 2) * length)
    return graph


def centre(grid: OccupancyGrid, c: Cell) -> npt.NDArray[np.float64]:
    return grid.origin + (np.asarray(c) + 0.5) * grid.voxel


@pytest.mark.parametrize("risk", [1, 2, 3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cost_field_matches_the_formula_cell_by_cell(seed: int, risk: int) -> None:
    grid = random_grid(seed)
    expected = reference_costs(grid.state, risk)
    got = cost_field(grid, risk=risk).cost
    assert got.shape == grid.shape
    for c, cost in expected.items():
        assert got[c] == pytest.approx(cost, rel=1e-12), (c, int(grid.state[c]))


def test_cost_field_of_a_single_obstacle() -> None:
    # one occupied voxel in free space: the risk zone is a cube of side 2·risk + 1
    state = np.full((9, 9, 9), FREE, dtype=np.uint8)
    state[4, 4, 4] = OCCUPIED
    cost = cost_field(OccupancyGrid(np.zeros(3), 1.0, state), risk=2).cost
    assert cost[4, 4, 4] == 2e9
    assert cost[5, 4, 4] == pytest.approx(10_000 / 3)
    assert cost[6, 6, 6] == pytest.approx(10_000 / 14)
    assert cost[6, 5, 4] == pytest.approx(10_000 / 7)
    assert cost[7, 4, 4] == 1.0 and cost[4, 4, 1] == 1.0  # beyond ±2 voxels
    assert (cost == 1.0).sum() == 9**3 - 5**3


def test_unknown_space_keeps_its_cost_inside_a_risk_zone() -> None:
    state = np.full((5, 1, 1), UNKNOWN, dtype=np.uint8)
    state[0, 0, 0] = OCCUPIED
    state[4, 0, 0] = FREE
    cost = cost_field(OccupancyGrid(np.zeros(3), 1.0, state), risk=4).cost[:, 0, 0]
    assert cost.tolist() == pytest.approx([2e9, 10_000, 10_000, 10_000, 10_000 / 18])


@pytest.mark.parametrize("seed", [0, 3, 5, 8])
def test_path_is_a_shortest_path_of_the_reference_graph(seed: int) -> None:
    grid = random_grid(seed)
    risk = 2
    costs = reference_costs(grid.state, risk)
    graph = reference_graph(grid.state, costs, grid.voxel)
    rng = np.random.default_rng(100 + seed)
    free = [c for c in costs if grid.state[c] == FREE]
    checked = 0
    for _ in range(40):
        a, b = (free[i] for i in rng.choice(len(free), 2, replace=False))
        if not nx.has_path(graph, a, b):
            with pytest.raises(PlanningError):
                plan_volumetric(grid, centre(grid, a), centre(grid, b), risk=risk)
            continue
        best = nx.dijkstra_path_length(graph, a, b)
        path = plan_volumetric(grid, centre(grid, a), centre(grid, b), risk=risk)
        assert path.cost == pytest.approx(best, rel=1e-9)
        cells = [tuple(int(x) for x in np.floor((p - grid.origin) / grid.voxel))
                 for p in path.points]
        assert cells[0] == a and cells[-1] == b
        walked = 0.0
        for u, v in itertools.pairwise(cells):
            assert graph.has_edge(u, v), (u, v)  # 26-neighbours, neither occupied
            walked += graph[u][v]["weight"]
        assert walked == pytest.approx(best, rel=1e-9)  # the path is one of the optimal ones
        steps = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
        assert path.length == pytest.approx(float(steps.sum()))
        checked += 1
        if checked >= 12:
            break
    assert checked >= 5


def test_diagonal_moves_are_used() -> None:
    # in free space the path from corner to corner is the space diagonal: 26-connected
    state = np.full((4, 4, 4), FREE, dtype=np.uint8)
    grid = OccupancyGrid(np.zeros(3), 1.0, state)
    path = plan_volumetric(grid, centre(grid, (0, 0, 0)), centre(grid, (3, 3, 3)), risk=2)
    assert len(path.points) == 4
    assert path.length == pytest.approx(3 * math.sqrt(3))
    assert path.cost == pytest.approx(3 * 2 * math.sqrt(3))  # (1 + (1 + 1)/2)·√3 per step


def test_a_wall_of_obstacles_is_not_crossed_but_unknown_space_is() -> None:
    state = np.full((5, 3, 1), FREE, dtype=np.uint8)
    state[2, :, 0] = OCCUPIED
    grid = OccupancyGrid(np.zeros(3), 1.0, state)
    with pytest.raises(PlanningError):
        plan_volumetric(grid, centre(grid, (0, 1, 0)), centre(grid, (4, 1, 0)), risk=1)
    state2 = state.copy()
    state2[2, 1, 0] = UNKNOWN
    grid2 = OccupancyGrid(np.zeros(3), 1.0, state2)
    path = plan_volumetric(grid2, centre(grid2, (0, 1, 0)), centre(grid2, (4, 1, 0)), risk=1)
    costs = reference_costs(state2, 1)
    graph = reference_graph(state2, costs, 1.0)
    assert path.cost == pytest.approx(nx.dijkstra_path_length(graph, (0, 1, 0), (4, 1, 0)))
    with pytest.raises(PlanningError, match="occupied"):
        plan_volumetric(grid, centre(grid, (2, 1, 0)), centre(grid, (4, 1, 0)), risk=1)
