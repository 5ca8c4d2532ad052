"""Questions planned from several threads at once on one live store: the kept search space,
its memos and the C kernel's scratch arrays are shared, and every route must be the route the
same question gets alone. The thread switch interval is made tiny so that threads interleave
between (and, were the kernel to release the GIL, inside) every step."""

from __future__ import annotations

import random
import sys
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from lsg_db import Layer, MissionStore, Status, Terminal, synthetic_lsg
from planner import Route, plan_route


@pytest.fixture
def tiny_switches() -> Iterator[None]:
    before = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    yield
    sys.setswitchinterval(before)


def signature(route: Route) -> tuple[object, ...]:
    return (route.landmarks, tuple((s.layer, s.parent, s.nodes, s.length) for s in route.segments),
            route.waypoints.tobytes())


def test_threads_get_the_routes_a_question_gets_alone(tmp_path: Path, kernel: str,
                                                     tiny_switches: None) -> None:
    store: MissionStore = synthetic_lsg(tmp_path / "m", 60, levels=3, poses=10, features=0,
                                        seed=4, spacing=12.0)
    try:
        rng = random.Random(4)
        poses = store.layer_nodes(Layer.POSE)
        targets = [t for t in store.targets() if store.status(t) is Status.INSPECTED]
        questions = []
        for _ in range(120):
            k = rng.randrange(len(poses))
            start = np.concatenate([poses.positions[k], poses.orientations[k]])
            goal = rng.choice(targets)
            level = rng.choice(store.local_graph(Layer.LEVEL, goal).children)
            pose = rng.choice(store.local_graph(Layer.POSE, level).children)
            terminal = rng.choice([Terminal(goal), Terminal(goal, level),
                                   Terminal(goal, level, pose), Terminal.base()])
            questions.append((start, terminal))
        # alone, each on a store reopened fresh (nothing kept from the threads' run)
        path = store.path
        store.close()
        alone = MissionStore.open(path, read_only=True)
        try:
            want = [signature(plan_route(alone, s, t)) for s, t in questions]
        finally:
            alone.close()
        store = MissionStore.open(path, read_only=True)
        with ThreadPoolExecutor(max_workers=4) as pool:
            # every thread asks every question, in its own order: the first asks of each
            # graph's memos race with the others'
            orders = [rng.sample(range(len(questions)), len(questions)) for _ in range(4)]
            runs = list(pool.map(lambda order: [(k, signature(plan_route(store, *questions[k])))
                                                for k in order], orders))
        for run in runs:
            for k, got in run:
                assert got == want[k], k
    finally:
        store.close()
