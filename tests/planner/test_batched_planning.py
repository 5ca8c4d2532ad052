"""The array fast path against the per-graph path, live and as of every event instant.

``LSGView.local_graphs`` (many local graphs of one layer as one batch of arrays) must give, for
each graph, what ``LSGView.local_graph`` gives; ``plan_route`` (batched: graphs read as batches,
hand-over poses found in one vectorised step, walks searched together by scipy) must give the
routes of ``plan_route(batched=False)`` (a LocalGraph per graph, each searched in Python), on
random LSGs with pruned poses and features, edges added later, and views at the exact times of
creation, pruning and inspection.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from lsg_db import (
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    LSGError,
    LSGView,
    MissionStore,
    PoseEdge,
    Status,
    Terminal,
    UnknownNodeError,
    ValidationError,
    synthetic_lsg,
)
from planner import plan_route

from .conftest import build_random_lsg

KINDS = tuple(EdgeKind)
PARTS = ("hood", "door", "roof")


def build(path: Path, seed: int) -> tuple[MissionStore, list[float]]:
    """A random LSG (see ``build_random_lsg``; seeds from 100 on: a synthetic grid of 16
    targets, where routes cross several landmarks), then features on every pose, chords
    between poses of a level (loops, so walks have choices), and some poses pruned; returns
    the store and every event instant."""
    if seed >= 100:
        store = synthetic_lsg(path, 16, levels=2, poses=9, features=1, seed=seed,
                              spacing=12.0)
    else:
        store = build_random_lsg(path, seed)
    rng = random.Random(seed)
    t = max(float(x) for x in store.layer_nodes(Layer.TARGET).t_created) + 20.0
    levels = store.layer_nodes(Layer.LEVEL).ids
    with store.transaction(t=t) as tx:
        for level in levels:
            for pose in store.local_graph(Layer.POSE, level).children:
                for k in range(rng.randint(0, 3)):
                    label = f"{rng.choice(PARTS)}-{k + 10}"  # unique within the pose
                    p = store.local_graph(Layer.POSE, level).position_of(pose)
                    fid = tx.add(Feature(pose, label, label.split("-")[0],
                                         (float(p[0]) + 0.1, float(p[1]), float(p[2])), 0.9, 50))
                    tx.add(FeatureEdge(pose, fid, EdgeKind.SYMBOLIC))
    t += 1.0
    with store.transaction(t=t) as tx:
        for level in levels:
            kids = store.local_graph(Layer.POSE, level).children
            if len(kids) >= 4:
                a, b = rng.sample(range(len(kids)), 2)
                if abs(a - b) > 1:
                    tx.add(PoseEdge(kids[a], kids[b]))
    t += 1.0
    with store.transaction(t=t) as tx:
        for level in levels:
            kids = store.local_graph(Layer.POSE, level).children
            if len(kids) >= 5 and rng.random() < 0.5:
                tx.prune(kids[rng.randrange(1, len(kids) - 1)], reason="test")
    times = sorted({float(x) for layer in Layer for x in store.layer_nodes(layer).t_created}
                   | {float(x) for x in store.layer_nodes(Layer.TARGET).t_created + 9.0}
                   | {t - 1.0, t})
    if len(times) > 24:  # a synthetic grid: every pose has its own instant; keep a sample
        keep = random.Random(seed).sample(times[1:-2], 10)
        times = sorted({times[0], *keep, t - 1.0, t})
    else:  # hand-built: events (inspections too) at whole seconds
        times = sorted(set(times) | {float(k) for k in range(1, int(t) + 1)})
    return store, times


@pytest.fixture(scope="module")
def missions(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[tuple[MissionStore,
                                                                               list[float]]]]:
    root = tmp_path_factory.mktemp("batched")
    out = [build(root / f"m{seed}", seed) for seed in (0, 1, 2, 100)]
    yield out
    for store, _ in out:
        store.close()


def views(store: MissionStore, times: list[float]) -> list[LSGView]:
    """The live store and a view at every event instant, and just before each."""
    out: list[LSGView] = [store]
    for t in times:
        out += [store.at(t), store.at(math.nextafter(t, -math.inf))]
    return out


def alive_parents(view: LSGView, layer: Layer) -> list[str]:
    if layer is Layer.TARGET:
        return [view.agent]
    above = {Layer.LEVEL: Layer.TARGET, Layer.POSE: Layer.LEVEL, Layer.FEATURE: Layer.POSE}
    return list(view.layer_nodes(above[layer]).ids)


def assert_same_graphs(view: LSGView, layer: Layer, parents: list[str]) -> None:
    batch = view.local_graphs(layer, parents)
    assert len(batch) == len(parents)
    assert batch.parent_ids == tuple(parents)
    for p, parent in enumerate(parents):
        g = view.local_graph(layer, parent)
        lo, hi = int(batch.start[p]), int(batch.start[p + 1])
        assert batch.order(p) == g.order and batch.size(p) == g.size
        assert batch.ids(range(lo, hi)) == list(g.ids)
        assert batch.labels(range(lo + 1, hi)) == list(g.labels[1:])
        assert np.array_equal(batch.positions[lo:hi], g.positions)
        assert np.array_equal(batch.poses[lo:hi], g.poses, equal_nan=True)
        e0, e1 = int(batch.edge_start[p]), int(batch.edge_start[p + 1])
        assert np.array_equal(batch.edge_index[e0:e1] - lo, g.edge_index)
        assert tuple(KINDS[k] for k in batch.edge_kind[e0:e1]) == g.edge_kind
        assert np.array_equal(batch.edge_weight[e0:e1], g.edge_weight, equal_nan=True)
        for i, node in enumerate(g.ids):
            assert batch.index_of(p, node) == lo + i
        want: dict[str, list[int]] = {}
        for i, label in enumerate(g.labels[1:], start=lo + 1):
            want.setdefault(label, []).append(i)
        got = batch.group_by_label(batch.children(p))
        assert list(got) == list(want)
        assert {k: v.tolist() for k, v in got.items()} == want


@pytest.mark.slow
def test_batches_of_local_graphs_are_the_local_graphs(
        missions: list[tuple[MissionStore, list[float]]]) -> None:
    rng = random.Random(7)
    for store, times in missions:
        for view in views(store, times):
            for layer in Layer:
                parents = alive_parents(view, layer)
                if not parents:
                    continue
                rng.shuffle(parents)
                assert_same_graphs(view, layer, parents)
                assert_same_graphs(view, layer, parents[:1])
            levels = alive_parents(view, Layer.POSE)
            if levels:  # one layer down, nested in the batch's children
                poses = view.local_graphs(Layer.POSE, levels)
                below = poses.below()
                kids = poses.ids(poses.child_indices)
                assert below.parent_ids == tuple(kids)
                for k, pose in enumerate(kids):
                    g = view.local_graph(Layer.FEATURE, pose)
                    assert below.ids(range(below.start[k], below.start[k + 1])) == list(g.ids)


def test_a_batch_refuses_what_local_graph_refuses(
        missions: list[tuple[MissionStore, list[float]]]) -> None:
    store, times = missions[0]
    level = store.layer_nodes(Layer.LEVEL).ids[0]
    early = store.at(min(times) - 0.5)
    with pytest.raises(UnknownNodeError) as one:
        early.local_graph(Layer.POSE, level)
    with pytest.raises(UnknownNodeError) as many:
        early.local_graphs(Layer.POSE, [level])
    assert str(one.value) == str(many.value)
    with pytest.raises(ValidationError) as one_v:
        store.local_graph(Layer.POSE, store.agent)
    with pytest.raises(ValidationError) as many_v:
        store.local_graphs(Layer.POSE, [level, store.agent])
    assert str(one_v.value) == str(many_v.value)
    with pytest.raises(ValidationError, match="twice"):
        store.local_graphs(Layer.POSE, [level, level])
    with pytest.raises(UnknownNodeError):
        store.local_graphs(Layer.POSE, ["no-such-level"])


def plan_both(view: LSGView, start: object, terminal: Terminal, **kw: object
              ) -> tuple[object, object]:
    out = []
    for batched in (True, False):
        try:
            out.append(plan_route(view, start, terminal, batched=batched, **kw))  # type: ignore[arg-type]
        except LSGError as exc:
            out.append((type(exc), str(exc)))
    return out[0], out[1]


def assert_same_route(a: object, b: object) -> None:
    if isinstance(a, tuple) or isinstance(b, tuple):
        assert a == b  # the same error
        return
    sa = [(s.layer, s.parent, s.edges, s.order) for s in a.segments]  # type: ignore[attr-defined]
    sb = [(s.layer, s.parent, s.edges, s.order) for s in b.segments]  # type: ignore[attr-defined]
    assert sa == sb
    assert a.landmarks == b.landmarks  # type: ignore[attr-defined]
    assert a.length == pytest.approx(b.length, abs=1e-9)  # type: ignore[attr-defined]
    for x, y in zip(a.segments, b.segments, strict=True):  # type: ignore[attr-defined]
        assert x.length == pytest.approx(y.length, abs=1e-9)
        if x.nodes == y.nodes:  # no tie between two paths of equal length
            assert x.length == y.length
    if [s.nodes for s in a.segments] == [s.nodes for s in b.segments]:  # type: ignore[attr-defined]
        assert np.array_equal(a.waypoints, b.waypoints)  # type: ignore[attr-defined]
    assert a.total_length == pytest.approx(b.total_length, abs=1e-9)  # type: ignore[attr-defined]


@pytest.mark.slow
def test_batched_routes_are_the_per_graph_routes(
        missions: list[tuple[MissionStore, list[float]]]) -> None:
    rng = random.Random(11)
    checked = 0
    for store, times in missions:
        for view in views(store, times):
            inspected = [t for t in view.targets() if view.status(t) is Status.INSPECTED]
            poses = view.layer_nodes(Layer.POSE)
            if not inspected or not len(poses):
                continue
            for _ in range(3):
                k = rng.randrange(len(poses))
                start = np.concatenate([poses.positions[k], poses.orientations[k]])
                target = rng.choice(inspected)
                levels = [lv for lv in view.local_graph(Layer.LEVEL, target).children]
                level = rng.choice(levels)
                goal_poses = view.local_graph(Layer.POSE, level).children
                terminals = [Terminal(target), Terminal(target, level), Terminal.base()]
                if goal_poses:
                    terminals.append(Terminal(target, level, rng.choice(goal_poses)))
                for terminal in terminals:
                    for kw in ({}, {"expand_landmarks": False}):
                        a, b = plan_both(view, start, terminal, **kw)
                        assert_same_route(a, b)
                        checked += 1
                off = start[:3] + np.array([0.0, 0.0, 5.0])  # at no view pose
                assert_same_route(*plan_both(view, off, terminals[-1]))
    assert checked > 300


def test_batched_routes_on_a_cut_pose_graph_fail_as_per_graph(tmp_path: Path,
                                                              kernel: str) -> None:
    """A level whose pose chain is cut (and whose ends reach each other only through the
    level node) has no walk between the two sides: both ways raise the same NoRouteError."""
    store = build_random_lsg(tmp_path / "cut", 3)
    try:
        level = next(lv for lv in store.layer_nodes(Layer.LEVEL).ids
                     if store.local_graph(Layer.POSE, lv).order >= 6)
        kids = store.local_graph(Layer.POSE, level).children
        with store.transaction(t=1000.0) as tx:
            tx.prune(kids[2], reason="cut")
        target = store.parent_of(level)
        assert target is not None
        g = store.local_graph(Layer.POSE, level)
        start = g.pose_of(g.children[0])
        a, b = plan_both(store, start, Terminal(target, level, g.children[-2]))
        assert isinstance(a, tuple) and a == b and "no path" in a[1]
    finally:
        store.close()
