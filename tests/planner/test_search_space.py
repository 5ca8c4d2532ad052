"""The kept search space of a live view (``planner._search``) against independent references.

- Its searches (one scipy call over the blocks of many walks, or a Python Dijkstra over one
  block for a few) against networkx on the same local graph read with
  ``LSGView.local_graph``, the parent left out unless it is an end of the walk.
- Its nearest view pose (bounding boxes of whole pose graphs) against brute force over
  every view pose of the inspected targets, read back with Cypher.
- The batches it is built from (``local_graphs`` of many parents, read in one pass over the
  layer's columns) against ``local_graph`` per parent, live and at every event instant, and
  against the per-parent way of reading a batch.
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Iterator
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from lsg_db import EdgeKind, Layer, LocalGraph, LSGView, MissionStore, Status
from lsg_db._mirror import Mirror
from planner._search import SearchSpace

from .test_batched_planning import alive_parents, assert_same_graphs, build, views


@pytest.fixture(scope="module")
def missions(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[tuple[MissionStore,
                                                                               list[float]]]]:
    root = tmp_path_factory.mktemp("space")
    out = [build(root / f"m{seed}", seed) for seed in (0, 3, 100)]
    yield out
    for store, _ in out:
        store.close()


def reference_walk(g: LocalGraph, a: int, b: int) -> float | None:
    """Length of the shortest a-b path by networkx over the weighted and traversal edges,
    not through the parent (index 0) unless it is an end; None when none."""
    nxg = nx.MultiGraph()
    nxg.add_nodes_from(range(g.order))
    for (i, j), kind, w in zip(g.edge_index.tolist(), g.edge_kind, g.edge_weight.tolist(),
                               strict=True):
        if kind is not EdgeKind.SYMBOLIC and i != j:
            nxg.add_edge(i, j, weight=w)
    if 0 not in (a, b):
        nxg.remove_node(0)
    if a == b:
        return 0.0
    try:
        return float(nx.dijkstra_path_length(nxg, a, b, weight="weight"))
    except nx.NetworkXNoPath:
        return None


def check_path(g: LocalGraph, path: list[int], length: float, a: int, b: int) -> None:
    assert path[0] == a and path[-1] == b
    assert 0 not in path[1:-1], "a parent is not a shortcut"
    lengths: dict[frozenset[int], float] = {}
    for (i, j), kind, w in zip(g.edge_index.tolist(), g.edge_kind, g.edge_weight.tolist(),
                               strict=True):
        if kind is not EdgeKind.SYMBOLIC:
            key = frozenset((i, j))
            lengths[key] = min(w, lengths.get(key, np.inf))
    total = sum(lengths[frozenset((u, v))] for u, v in itertools.pairwise(path))
    assert total == pytest.approx(length, rel=1e-12, abs=1e-12)


def test_searches_are_the_shortest_walks_of_each_local_graph(
        missions: list[tuple[MissionStore, list[float]]], kernel: str) -> None:
    rng = random.Random(5)
    checked = 0
    for store, _ in missions:
        space = SearchSpace(store)
        walks: list[tuple[int, int, int, int]] = []
        graphs: list[LocalGraph] = []
        for b, (layer, batch) in enumerate(((Layer.POSE, space.poses),
                                            (Layer.LEVEL, space.levels))):
            for p, parent in enumerate(batch.parent_ids):
                g = store.local_graph(layer, parent)
                lo = int(batch.start[p])
                assert batch.order(p) == g.order
                for _ in range(4):
                    a, c = rng.randrange(g.order), rng.randrange(g.order)
                    walks.append((b, p, lo + a, lo + c))
                    graphs.append(g)
        rng.shuffle(order := list(range(len(walks))))
        walks = [walks[k] for k in order]
        graphs = [graphs[k] for k in order]
        # many walks at once (scipy over their blocks), then a few at a time (Python)
        for chunk in (len(walks), 3):
            for start in range(0, len(walks), chunk):
                part = walks[start : start + chunk]
                for (b, p, s, t), g, hit in zip(part, graphs[start : start + chunk],
                                                space.search(part), strict=True):
                    lo = int(space.batches[b].start[p])
                    want = reference_walk(g, s - lo, t - lo)
                    if want is None:
                        assert hit is None
                        continue
                    assert hit is not None
                    path, length = hit
                    assert length == pytest.approx(want, rel=1e-12, abs=1e-12)
                    check_path(g, [i - lo for i in path], length, s - lo, t - lo)
                    checked += 1
    assert checked > 500


def test_the_general_ways_batched_walks_are_the_shortest_walks(
        missions: list[tuple[MissionStore, list[float]]], kernel: str) -> None:
    """``planner._batch.search_batches`` (the general way: the base, detected targets, past
    views) over batches read at every event instant, each way it searches (no cache: each
    call builds its search graph under the kernel choice): networkx on each local graph."""
    from planner._batch import search_batches

    rng = random.Random(8)
    checked = 0
    for store, times in missions:
        for view in views(store, times)[::3]:
            batches = [view.local_graphs(layer, alive_parents(view, layer))
                       for layer in (Layer.POSE, Layer.LEVEL)]
            walks, graphs = [], []
            for b, (layer, batch) in enumerate(zip((Layer.POSE, Layer.LEVEL), batches,
                                                   strict=True)):
                for p, parent in enumerate(batch.parent_ids):
                    g = view.local_graph(layer, parent)
                    lo = int(batch.start[p])
                    for _ in range(3):
                        walks.append((b, lo + rng.randrange(g.order), lo + rng.randrange(g.order)))
                        graphs.append((g, lo))
            for chunk in (len(walks), 2):  # many at once, and a few (Python's way)
                for at in range(0, len(walks), chunk):
                    part = walks[at : at + chunk]
                    for (_, s, t), (g, lo), hit in zip(part, graphs[at : at + chunk],
                                                       search_batches(batches, part),
                                                       strict=True):
                        want = reference_walk(g, s - lo, t - lo)
                        if want is None:
                            assert hit is None
                            continue
                        assert hit is not None
                        check_path(g, [i - lo for i in hit[0]], hit[1], s - lo, t - lo)
                        assert hit[1] == pytest.approx(want, rel=1e-12, abs=1e-12)
                        checked += 1
    assert checked > 300


def test_a_level_without_view_poses_is_named(tmp_path: Path, kernel: str) -> None:
    """Nearest children and hand-overs into a level whose view poses were all pruned raise
    PlanningError naming that level (each way), never a bare kernel error."""
    from planner import PlanningError

    from .conftest import build_random_lsg

    store = build_random_lsg(tmp_path / "empty", 4)
    try:
        levels = list(store.layer_nodes(Layer.LEVEL).ids)
        empty = levels[0]
        with store.transaction(t=1000.0) as tx:
            for pose in store.local_graph(Layer.POSE, empty).children:
                tx.prune(pose, reason="test")
        space = SearchSpace(store)
        g_empty = space.graph_of["P"][empty]
        other = next(q for q in levels if q != empty and
                     store.local_graph(Layer.POSE, q).order > 1)
        g_other = space.graph_of["P"][other]
        with pytest.raises(PlanningError, match=f"level {empty!r} has no view poses"):
            space.nearest_children([g_other, g_empty], np.zeros((2, 3)), [other, empty])
        n = len(space.targets.positions)
        for graphs, names in (([g_other, g_empty], [other, empty]),
                              ([g_empty, g_other], [empty, other])):
            with pytest.raises(PlanningError, match=f"level {empty!r} has no view poses"):
                space.handovers([1, n - 1], graphs, names, np.zeros((2, 3)))
    finally:
        store.close()


def test_a_walk_through_the_parent_only_is_no_walk(tmp_path: Path) -> None:
    """Two poses joined only through their level node: no walk joins them, while each
    reaches the level node itself."""
    from .conftest import build_random_lsg

    store = build_random_lsg(tmp_path / "cut", 3)
    try:
        level = next(lv for lv in store.layer_nodes(Layer.LEVEL).ids
                     if store.local_graph(Layer.POSE, lv).order >= 6)
        kids = store.local_graph(Layer.POSE, level).children
        with store.transaction(t=1000.0) as tx:
            tx.prune(kids[2], reason="cut")
        g = store.local_graph(Layer.POSE, level)
        space = SearchSpace(store)
        p = space.graph_of["P"][level]
        lo = int(space.poses.start[p])
        a, c = g.index[g.children[0]], g.index[g.children[-2]]
        assert reference_walk(g, a, c) is None
        for walks in ([(0, p, lo + a, lo + c)], [(0, p, lo + a, lo + c)] * 6):
            assert space.search(walks) == [None] * len(walks)
        hits = space.search([(0, p, lo + a, lo), (0, p, lo, lo + c)] * 3)
        for hit, (s, t) in zip(hits, [(a, 0), (0, c)] * 3, strict=True):
            assert hit is not None
            want = reference_walk(g, s, t)
            assert want is not None and hit[1] == pytest.approx(want)
    finally:
        store.close()


def brute_force_poses(store: MissionStore) -> tuple[np.ndarray, list[str]]:
    """Positions and ids of every alive view pose of an inspected target, read with Cypher."""
    targets = {r["id"] for r in store.query(
        "MATCH (t:Target) WHERE t.status = 'inspected' AND t.t_removed IS NULL "
        "RETURN t.id AS id").to_pylist()}
    levels = {r["id"] for r in store.query(
        "MATCH (l:Level) WHERE l.t_removed IS NULL RETURN l.id AS id, l.parent AS parent"
        ).to_pylist() if r["parent"] in targets}
    poses = [r for r in store.query(
        "MATCH (p:Pose) WHERE p.t_removed IS NULL RETURN p.id AS id, p.parent AS parent, "
        "p.position AS position").to_pylist() if r["parent"] in levels]
    return np.asarray([r["position"] for r in poses], dtype=np.float64), [r["id"] for r in poses]


def test_the_nearest_view_pose_is_the_brute_force_one(
        missions: list[tuple[MissionStore, list[float]]], kernel: str) -> None:
    rng = np.random.default_rng(3)
    for store, _ in missions:
        xyz, ids = brute_force_poses(store)
        space = SearchSpace(store)
        inspected = np.array([store.status(t) is Status.INSPECTED
                              for t in space.levels.parent_ids])
        index = space.view_poses(inspected)
        assert index is not None
        lo, hi = xyz.min(axis=0) - 10.0, xyz.max(axis=0) + 10.0
        probes = [rng.uniform(lo, hi) for _ in range(300)]
        probes += [x + rng.normal(0, 0.05, 3) for x in xyz[:: max(1, len(xyz) // 200)]]
        for q in probes:
            d = np.linalg.norm(xyz - q, axis=1)
            k = int(np.argmin(d))
            # with no guess, and with guesses of where the nearest lies (a snap radius)
            # too small, about right and far too large
            for within in (0.0, 0.05, 1.0, 4.0, 1000.0):
                distance, i = index.nearest(q, within)
                assert distance == pytest.approx(float(d[k]), rel=1e-12)
                assert space.place(i)[2] == ids[k]


@pytest.mark.parametrize("budget", [SearchSpace.pad_budget, 1, 40])
def test_nearest_children_are_the_brute_force_ones(
        missions: list[tuple[MissionStore, list[float]]], budget: int, kernel: str) -> None:
    """Each graph's child nearest a point, as an argmin over that graph's LocalGraph gives
    (the first of equal distances), in one padded run and cut into runs of every size."""
    rng = np.random.default_rng(5)
    for store, _ in missions:
        space = SearchSpace(store)
        space.pad_budget = budget
        levels = [q for q in space.poses.parent_ids
                  if store.local_graph(Layer.POSE, q).order > 1]
        for _ in range(20):
            picked = [levels[int(k)] for k in rng.integers(0, len(levels), 9)]
            graphs = [space.graph_of["P"][q] for q in picked]
            points = rng.normal(0.0, 30.0, (len(picked), 3))
            points[::3] = [store.local_graph(Layer.POSE, q).positions[1] for q in picked[::3]]
            got = space.poses.ids(space.nearest_children(graphs, points, picked))
            for q, point, node in zip(picked, points, got, strict=True):
                g = store.local_graph(Layer.POSE, q)
                d = np.linalg.norm(g.positions[1:] - point, axis=1)
                assert node == g.ids[1 + int(np.argmin(d))]
    assert len(space.nearest_children([], np.empty((0, 3)), [])) == 0


@pytest.mark.parametrize("many", [1, 10**9])
def test_batches_read_either_way_are_the_local_graphs(
        missions: list[tuple[MissionStore, list[float]]], many: int,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``Mirror.MANY_GRAPHS`` 1: every batch is read in one pass over the layer's columns;
    10**9: graph by graph. Both against ``local_graph``, live and as of each event."""
    monkeypatch.setattr(Mirror, "MANY_GRAPHS", many)
    rng = random.Random(17)
    for store, times in missions[:2]:
        for view in views(store, times[::3]):
            check_view(view, rng)


def check_view(view: LSGView, rng: random.Random) -> None:
    for layer in (Layer.LEVEL, Layer.POSE, Layer.FEATURE):
        parents = alive_parents(view, layer)
        if not parents:
            continue
        rng.shuffle(parents)
        assert_same_graphs(view, layer, parents)
