"""The C search kernel (planner/_csearch.c) against networkx and the planner's Python A*.

Random directed graphs with parallel arcs, zero-length arcs, self-loops and parts that cannot
be reached; a blocked node; the ALT bound from anchor distances; bad input, which must raise
and leave the scratch arrays as they were.
"""

from __future__ import annotations

import itertools
import os
import random

import networkx as nx
import numpy as np
import pytest

from planner._batch import astar_lists
from planner._native import CSRPaths, native_kernel

pytestmark = pytest.mark.skipif(native_kernel() is None and os.environ.get(
    "LSG_REQUIRE_NATIVE") != "1", reason="the C search kernel is not built")


def test_the_kernel_was_built_where_the_tests_require_it() -> None:
    """`make test` sets LSG_REQUIRE_NATIVE=1: an install that lost the kernel fails here
    instead of quietly testing the fallback alone."""
    if os.environ.get("LSG_REQUIRE_NATIVE") == "1":
        assert native_kernel() is not None


def random_arcs(seed: int, n: int) -> tuple[list[tuple[int, int, float]], np.ndarray,
                                            np.ndarray, np.ndarray]:
    """Arcs (with parallel ones, zeros, self-loops; the last fifth of the nodes only ever
    receives) and their CSR arrays, the arcs of each node in a random order."""
    rng = random.Random(seed)
    arcs = []
    for _ in range(4 * n):
        u = rng.randrange(n - n // 5)
        v = rng.randrange(n)
        w = rng.choice([0.0, rng.uniform(0.1, 10.0), float(rng.randint(1, 4))])
        arcs.append((u, v, w))
    arcs += [(u, v, w + 1.0) for u, v, w in rng.sample(arcs, n // 2)]  # parallel, longer
    rng.shuffle(arcs)
    arcs.sort(key=lambda a: a[0])  # stable: each node's arcs stay shuffled
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount([u for u, _, _ in arcs], minlength=n), out=indptr[1:])
    indices = np.array([v for _, v, _ in arcs], dtype=np.int32)
    weights = np.array([w for _, _, w in arcs])
    return arcs, indptr, indices, weights


def reference(arcs: list[tuple[int, int, float]], n: int, blocked: int) -> nx.DiGraph:
    """The graph networkx searches: the shortest of parallel arcs, and no arc out of
    ``blocked`` (a path may still start there: see ``reference_length``)."""
    g = nx.DiGraph()
    g.add_nodes_from(range(n))
    for u, v, w in arcs:
        if u == v:
            continue
        if not g.has_edge(u, v) or w < g[u][v]["weight"]:
            g.add_edge(u, v, weight=w)
    return g


def reference_length(g: nx.DiGraph, s: int, t: int, blocked: int) -> float | None:
    if s == t:
        return 0.0
    h = g.copy()
    if blocked >= 0 and blocked != s:
        h.remove_edges_from(list(g.out_edges(blocked)))
    try:
        return float(nx.dijkstra_path_length(h, s, t))
    except nx.NetworkXNoPath:
        return None


def shortest_arc(arcs: list[tuple[int, int, float]]) -> dict[tuple[int, int], float]:
    out: dict[tuple[int, int], float] = {}
    for u, v, w in arcs:
        out[(u, v)] = min(w, out.get((u, v), np.inf))
    return out


@pytest.mark.parametrize(("seed", "n", "blocked"), [(1, 12, -1), (2, 60, -1), (3, 200, -1),
                                                     (4, 60, 0), (5, 200, 7)])
def test_paths_are_networkx_shortest_paths(seed: int, n: int, blocked: int) -> None:
    arcs, indptr, indices, weights = random_arcs(seed, n)
    ref = reference(arcs, n, blocked)
    arc = shortest_arc(arcs)
    kernel = CSRPaths(indptr, indices, weights, blocked=blocked)
    rng = random.Random(seed)
    pairs = [(rng.randrange(n), rng.randrange(n)) for _ in range(300)]
    pairs += [(blocked, rng.randrange(n)) for _ in range(10)] if blocked >= 0 else []
    found = kernel.paths([s for s, _ in pairs], [t for _, t in pairs])
    reached = 0
    for (s, t), hit in zip(pairs, found, strict=True):
        want = reference_length(ref, s, t, blocked)
        if want is None:
            assert hit is None, (s, t)
            continue
        assert hit is not None, (s, t)
        path, length = hit
        assert path[0] == s and path[-1] == t
        assert blocked not in path[1:-1]
        assert length == pytest.approx(want, rel=1e-12, abs=1e-12)
        assert sum(arc[(u, v)] for u, v in itertools.pairwise(path)) == pytest.approx(
            length, rel=1e-12, abs=1e-12)
        reached += s != t
    assert reached > 50
    # the scratch arrays came back as they were lent
    assert np.isinf(kernel._dist).all() and not kernel._done.any()


@pytest.mark.parametrize(("seed", "n"), [(6, 80), (7, 300)])
def test_the_bounded_search_pops_as_the_python_astar(seed: int, n: int) -> None:
    """Both ways with the ALT bound of three anchors (an undirected graph, so the bound is
    consistent): the same path, not only the same length (the heap orders by (f, -g, node)
    in both)."""
    arcs, _, _, _ = random_arcs(seed, n)
    both = arcs + [(v, u, w) for u, v, w in arcs]
    both.sort(key=lambda a: a[0])
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount([u for u, _, _ in both], minlength=n), out=indptr[1:])
    indices = np.array([v for _, v, _ in both], dtype=np.int32)
    weights = np.array([w for _, _, w in both])
    ref = reference(both, n, -1)
    anchors = [0, n // 2, n - 1]
    d = np.zeros((len(anchors), n))
    for row, a in enumerate(anchors):
        for v, x in nx.single_source_dijkstra_path_length(ref, a).items():
            d[row, v] = x
    neighbours: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for u, v, w in both:
        neighbours[u].append((v, w))
    kernel = CSRPaths(indptr, indices, weights, blocked=0, anchors=d)
    rng = random.Random(seed)
    same = 0
    for _ in range(150):
        s, t = rng.randrange(n), rng.randrange(n)
        bound = np.abs(d - d[:, t : t + 1]).max(axis=0).tolist()
        want = astar_lists(neighbours, s, t, blocked=0, bound=bound)
        (hit,) = kernel.paths([s], [t])
        assert hit == want
        same += want is not None and len(want[0]) > 2
    assert same > 20


def test_bad_input_raises_and_leaves_the_scratch_as_it_was() -> None:
    _, indptr, indices, weights = random_arcs(8, 30)
    kernel = CSRPaths(indptr, indices, weights)
    with pytest.raises(ValueError, match=r"targets\[1\] = 30 is not a node"):
        kernel.paths([0, 1], [2, 30])
    with pytest.raises(ValueError, match=r"sources\[0\] = -1"):
        kernel.paths([-1], [2])
    with pytest.raises(ValueError, match="2 sources but 1 targets"):
        kernel.paths([0, 1], [2])
    with pytest.raises(TypeError):
        kernel.paths([0.5], [2])  # type: ignore[list-item]
    assert np.isinf(kernel._dist).all() and not kernel._done.any()
    # a corrupt graph is refused where the search meets it, never read out of bounds
    broken = indices.copy()
    broken[:] = 10_000
    bad = CSRPaths(indptr, broken, weights)
    with pytest.raises(ValueError, match="goes to node 10000 of 30"):
        bad.paths([0], [5])
    assert np.isinf(bad._dist).all() and not bad._done.any()
    negative = CSRPaths(indptr, indices, -np.ones_like(weights))
    with pytest.raises(ValueError, match="negative or NaN length"):
        negative.paths([0], [5])
    with pytest.raises(TypeError, match="indices: expected a contiguous array of int32"):
        native_kernel().paths(indptr, indices.astype(np.int64), weights,  # type: ignore[union-attr]
                              kernel._dist, kernel._pred, kernel._done, [0], [1])
    with pytest.raises(ValueError, match="scratch arrays shorter"):
        native_kernel().paths(indptr, indices, weights, np.full(3, np.inf),  # type: ignore[union-attr]
                              kernel._pred, kernel._done, [0], [1])


def test_nearest_is_the_argmin_of_each_run() -> None:
    """Runs of every length (one row included), points on a row (distance 0), and exact
    ties (a run holding the same position twice: the first wins, as np.argmin has it)."""
    rng = np.random.default_rng(11)
    positions = rng.normal(0.0, 5.0, (400, 3))
    positions[50] = positions[57]  # a tie inside the run 40..69
    kernel = CSRPaths(np.zeros(1, dtype=np.int64), np.empty(0, dtype=np.int32), np.empty(0))
    lo = [int(x) for x in rng.integers(0, 350, 200)] + [40, 0, 399]
    counts = [int(x) for x in rng.integers(1, 50, 200)] + [30, 400, 1]
    points = rng.normal(0.0, 6.0, (len(lo), 3))
    points[::4] = positions[[a for a in lo[::4]]]
    points[-3] = positions[57]
    got = kernel.nearest(np.ascontiguousarray(positions), lo, counts, points)
    for a, c, q, i in zip(lo, counts, points, got, strict=True):
        d = ((positions[a : a + c] - q) ** 2).sum(axis=1)
        assert i == a + int(np.argmin(d))
    assert got[-3] == 50
    with pytest.raises(ValueError, match=r"rows 390 to 409 \(k = 1\) are not rows"):
        kernel.nearest(positions, [0, 390], [1, 20], points[:2])
    with pytest.raises(ValueError, match="of one length"):
        kernel.nearest(positions, [0, 1], [1, 1], points[:3])


def test_shifts_renumber_each_path() -> None:
    _, indptr, indices, weights = random_arcs(9, 40)
    kernel = CSRPaths(indptr, indices, weights)
    pairs = [(s, t) for s in range(0, 30, 3) for t in range(0, 40, 7)]
    sources, targets = [s for s, _ in pairs], [t for _, t in pairs]
    plain = kernel.paths(sources, targets)
    shifts = [1000 * k - 7 for k in range(len(pairs))]
    moved = kernel.paths(sources, targets, shifts)
    assert sum(hit is not None for hit in plain) > 10
    for a, b, shift in zip(plain, moved, shifts, strict=True):
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            assert b == ([j + shift for j in a[0]], a[1])
    with pytest.raises(ValueError, match="2 pairs but 1 shifts"):
        kernel.paths([0, 1], [2, 3], [5])


def test_nearest_pose_is_the_argmin_over_the_boxes_rows() -> None:
    """Over the listed boxes only (in any order), the lowest row among equal distances."""
    rng = np.random.default_rng(12)
    positions = rng.normal(0.0, 4.0, (300, 3))
    positions[120] = positions[40]  # the same pose in two boxes: row 40 wins
    lo = np.arange(0, 300, 20, dtype=np.int64)
    hi = lo + rng.integers(0, 21, len(lo))  # some boxes empty
    hi[2], hi[6] = 60, 140
    kernel = native_kernel()
    assert kernel is not None
    for _ in range(200):
        boxes = [int(k) for k in rng.permutation(len(lo))[: rng.integers(1, len(lo))]]
        q = rng.normal(0.0, 5.0, 3)
        rows = np.concatenate([np.arange(lo[k], hi[k]) for k in boxes])
        d2, row = kernel.nearest_pose(positions, lo, hi, boxes, *map(float, q))
        if not len(rows):
            assert (d2, row) == (np.inf, -1)
            continue
        d = ((positions[rows] - q) ** 2).sum(axis=1)
        want = int(rows[d == d.min()].min())
        assert row == want and d2 == pytest.approx(float(d.min()), rel=1e-12)
    d2, row = kernel.nearest_pose(positions, lo, hi, [6, 2], *map(float, positions[40]))
    assert (d2, row) == (0.0, 40)
    with pytest.raises(ValueError, match=r"boxes\[1\] = 99 is not a box"):
        kernel.nearest_pose(positions, lo, hi, [0, 99], 0.0, 0.0, 0.0)


def test_handovers_are_two_argmins() -> None:
    """The exit: the row of its run nearest the point; the entry: the row of the other run
    nearest that exit (first of equal distances, as np.argmin has it)."""
    rng = np.random.default_rng(13)
    positions = rng.normal(0.0, 5.0, (500, 3))
    kernel = CSRPaths(np.zeros(1, dtype=np.int64), np.empty(0, dtype=np.int32), np.empty(0))
    k = 120
    exit_lo = [int(x) for x in rng.integers(0, 450, k)]
    exit_counts = [int(x) for x in rng.integers(1, 50, k)]
    entry_lo = [int(x) for x in rng.integers(0, 450, k)]
    entry_counts = [int(x) for x in rng.integers(1, 50, k)]
    points = rng.normal(0.0, 6.0, (k, 3))
    got = kernel.handovers(positions, exit_lo, exit_counts, points, entry_lo, entry_counts)
    for i, (e, m) in enumerate(got):
        a, n = exit_lo[i], exit_counts[i]
        want_e = a + int(np.argmin(((positions[a : a + n] - points[i]) ** 2).sum(axis=1)))
        b, c = entry_lo[i], entry_counts[i]
        want_m = b + int(np.argmin(((positions[b : b + c] - positions[want_e]) ** 2).sum(axis=1)))
        assert (e, m) == (want_e, want_m)
    with pytest.raises(ValueError, match=r"entry_lo\[0\]: rows 495 to 504"):
        kernel.handovers(positions, [0], [3], points[:1], [495], [10])
    with pytest.raises(ValueError, match="entry_counts has 2 entries, exit_lo 1"):
        kernel.handovers(positions, [0], [3], points[:1], [5], [1, 1])
