"""Planner fixtures: random LSGs built through the store's public API, and a route checker."""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from lsg_db import (
    EdgeKind,
    Layer,
    Level,
    LevelEdge,
    LSGView,
    MissionStore,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
)
from planner import Route


def build_random_lsg(path: Path, seed: int) -> MissionStore:
    """3–6 inspected targets at random places, random traversal edges (a random spanning tree
    plus extras), 1–3 levels each, rings of 3–9 view poses with jittered radii."""
    rng = random.Random(seed)
    store = MissionStore.create(path)
    n = rng.randint(3, 6)
    centres = [(rng.uniform(-40, 40), rng.uniform(-40, 40)) for _ in range(n)]
    t = 1.0
    for i, (cx, cy) in enumerate(centres):
        label = f"car-{i}"
        with store.transaction(t=t) as tx:
            tx.add(Target(label, "car", (cx, cy, 0.75), 0.9, 1000, (640, 480)))
            tx.add(TargetEdge(store.agent, label, EdgeKind.SYMBOLIC))
        ring: list[tuple[float, float]] = []
        previous_level = None
        for lv in range(rng.randint(1, 3)):
            t += 1
            z = 0.7 + 2.0 * lv
            level = f"{label}/Level-{lv}"
            with store.transaction(t=t) as tx:
                tx.add(Level(label, lv, (cx, cy, z)))
                tx.add(LevelEdge(label, level, EdgeKind.SYMBOLIC))
                if previous_level:
                    tx.add(LevelEdge(previous_level, level))
                k = rng.randint(3, 9)
                start = rng.uniform(0, 2 * math.pi)
                for j in range(k):
                    a = start + 2 * math.pi * j / k
                    r = rng.uniform(2.5, 4.5)
                    x, y = cx + r * math.cos(a), cy + r * math.sin(a)
                    yaw = math.atan2(cy - y, cx - x)
                    tx.add(Pose(level, j, (x, y, z, 0, 0, math.sin(yaw / 2), math.cos(yaw / 2))))
                    tx.add(PoseEdge(f"{level}/pose-{j - 1}" if j else level, f"{level}/pose-{j}"))
                    if lv == 0:
                        ring.append((x, y))
                if k > 1:
                    tx.add(PoseEdge(level, f"{level}/pose-{k - 1}"))
            previous_level = level
        t += 1
        with store.transaction(t=t) as tx:
            tx.set_status(label, Status.INSPECTED, polygon=ring if len(ring) >= 3 else
                          [(cx - 3, cy - 3), (cx + 3, cy - 3), (cx, cy + 3)])
        t += 1
    order = list(range(n))
    rng.shuffle(order)
    pairs = {tuple(sorted((order[i], order[rng.randrange(i)]))) for i in range(1, n)}
    for _ in range(rng.randint(0, n)):
        a, b = rng.sample(range(n), 2)
        pairs.add(tuple(sorted((a, b))))
    with store.transaction(t=t) as tx:
        for a, b in sorted(pairs):
            tx.add(TargetEdge(f"car-{a}", f"car-{b}", EdgeKind.TRAVERSAL))
    return store


@pytest.fixture(params=["c", "python"])
def kernel(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Each way the planner searches: the C kernel, and the scipy and Python searches it
    replaces where it is not built (``LSG_NATIVE=0``). Only for tests whose search space and
    Target bounds are built in the test (a store or view of its own)."""
    from planner._native import native_kernel

    if request.param == "python":
        monkeypatch.setenv("LSG_NATIVE", "0")
    elif native_kernel() is None:
        pytest.skip("the C search kernel is not built")
    return str(request.param)


@pytest.fixture
def random_lsg(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[MissionStore]:
    """A random LSG; parametrise indirectly with its seed."""
    store = build_random_lsg(tmp_path / "random", request.param)
    yield store
    store.close()


@pytest.fixture
def random_lsg_builder() -> Callable[[Path, int], MissionStore]:
    return build_random_lsg


@pytest.fixture
def feasible() -> Callable[[LSGView, Route], None]:
    """The route checker: call it with a view and a route."""
    return assert_feasible


def assert_feasible(view: LSGView, route: Route) -> None:
    """Every step is an edge of its local graph (the parent only at a segment's ends), and
    consecutive segments meet at frontier nodes or hand over between linked targets."""
    for seg in route.segments:
        g = view.local_graph(seg.layer, seg.parent)
        assert (seg.edges, seg.order) == (g.size, g.order)
        weighted = {frozenset((u, v)): w for u, v, k, w in g.edges() if w is not None}
        total = 0.0
        for u, v in zip(seg.nodes, seg.nodes[1:], strict=False):
            assert frozenset((u, v)) in weighted, (seg.layer, u, v)
            total += weighted[frozenset((u, v))]
        assert total == pytest.approx(seg.length)
        assert seg.parent not in seg.nodes[1:-1], "a parent is not a shortcut"
    landmarks = route.landmarks
    for a, b in zip(route.segments, route.segments[1:], strict=False):
        if b.layer is Layer.TARGET:  # leaving the first landmark's Level-0 pose graph
            assert view.parent_of(a.parent) == b.nodes[0]
            continue
        if a.layer is Layer.TARGET:  # entering the next landmark's Level-0 pose graph
            assert view.parent_of(b.parent) == a.nodes[1]
            continue
        if a.layer is Layer.POSE and b.layer is Layer.LEVEL:
            assert a.nodes[-1] == a.parent == b.nodes[0]
        elif a.layer is Layer.LEVEL and b.layer is Layer.POSE:
            assert a.nodes[-1] == b.parent == b.nodes[0]
        else:  # two pose segments: a hand-over between consecutive landmarks
            ta, tb = view.parent_of(a.parent), view.parent_of(b.parent)
            assert ta != tb and (ta, tb) in set(itertools.pairwise(landmarks))
    if len(route.waypoints):
        q = np.linalg.norm(route.waypoints[:, 3:], axis=1)
        assert np.allclose(q, 1.0)
