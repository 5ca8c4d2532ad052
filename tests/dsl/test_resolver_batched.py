"""The resolver reads a level's poses and features as batches of arrays; its answers must be
those of a brute force over the per-graph reads (``LSGView.local_graph``), live and ``as of``
every event instant: features and poses created, pruned, and labels shared between poses."""

from __future__ import annotations

import random
from collections.abc import Iterator
from pathlib import Path

import pytest

from dsl import AmbiguousReferenceError, Resolver, UnknownNameError, parse
from lsg_db import (
    Agent,
    EdgeKind,
    Feature,
    FeatureEdge,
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
    Terminal,
)

LABELS = ("hood-0", "door-0", "Door-0", "roof-1")


def build(path: Path, seed: int) -> MissionStore:
    """Two inspected targets with two levels of poses; features arrive, one frame per pose,
    with labels shared between poses (and a case twin); some poses and features are pruned."""
    rng = random.Random(seed)
    store = MissionStore.create(path, agent=Agent(label="robot"))
    t = 1.0
    poses: list[str] = []
    for i in range(2):
        target = f"car-{i}"
        with store.transaction(t=t) as tx:
            tx.add(Target(target, "car", (10.0 * i, 0.0, 0.75), 0.9, 100, (64, 48)))
            tx.add(TargetEdge("robot", target, EdgeKind.SYMBOLIC))
            previous = None
            for lv in range(2):
                level = tx.add(Level(target, lv, (10.0 * i, 0.0, 0.7 + 1.5 * lv)))
                tx.add(LevelEdge(target, level, EdgeKind.SYMBOLIC))
                if previous:
                    tx.add(LevelEdge(previous, level))
                previous = level
                for k in range(4):
                    pose = tx.add(Pose(level, k, (10.0 * i + k, 1.0, 0.7 + 1.5 * lv,
                                                  0.0, 0.0, 0.0, 1.0)))
                    tx.add(PoseEdge(f"{level}/pose-{k - 1}" if k else level, pose))
                    poses.append(pose)
        t += 1.0
        with store.transaction(t=t) as tx:
            tx.set_status(target, Status.INSPECTED,
                          polygon=[(10.0 * i - 3, -3), (10.0 * i + 3, -3), (10.0 * i, 3)])
        t += 1.0
    for pose in poses:
        with store.transaction(t=t) as tx:
            for label in rng.sample(LABELS, rng.randint(0, 3)):
                f = tx.add(Feature(pose, label, label.split("-")[0].lower(), (0.0, 0.0, 1.0),
                                   0.8, 10))
                tx.add(FeatureEdge(pose, f, EdgeKind.SYMBOLIC))
        t += 1.0
    with store.transaction(t=t) as tx:
        for pose in rng.sample(poses, 3):
            tx.prune(pose, reason="test")
    t += 1.0
    with store.transaction(t=t) as tx:
        for pose in rng.sample(poses, 6):
            if store.alive(pose):
                kids = store.local_graph(Layer.FEATURE, pose).children
                if kids:
                    tx.prune(kids[0], reason="test")
    return store


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[MissionStore]]:
    root = tmp_path_factory.mktemp("resolver-batched")
    out = [build(root / f"m{seed}", seed) for seed in range(3)]
    yield out
    for s in out:
        s.close()


def brute(view: LSGView, target: str, level: str, label: str) -> list[Terminal]:
    """Poses labelled ``label`` in ``level``, else features so labelled seen from its poses
    (exact spelling first; else the one label equal ignoring case), per-graph reads only."""
    graph = view.local_graph(Layer.POSE, level)
    poses = [Terminal(target, level, p) for p, lab in zip(graph.children, graph.labels[1:],
                                                          strict=True) if lab == label]
    if poses:
        return poses
    features = [(p, f, lab) for p in graph.children
                for f, lab in zip(view.local_graph(Layer.FEATURE, p).children,
                                  view.local_graph(Layer.FEATURE, p).labels[1:], strict=True)]
    exact = [Terminal(target, level, p, f) for p, f, lab in features if lab == label]
    if exact:
        return exact
    folded = {lab for _, _, lab in features if lab.casefold() == label.casefold()}
    if len(folded) == 1:
        (only,) = folded
        return [Terminal(target, level, p, f) for p, f, lab in features if lab == only]
    return []


def test_visit_in_a_level_as_of_every_instant_matches_brute_force(
        stores: list[MissionStore]) -> None:
    checked = ambiguous = 0
    for store in stores:
        # every frame is at a whole second: creation, inspection and pruning instants
        last = max(float(x) for layer in Layer for x in store.layer_nodes(layer).t_created)
        instants = [float(k) for k in range(1, int(last) + 4)]
        for t in [None, *instants]:
            view: LSGView = store if t is None else store.at(t)
            suffix = "" if t is None else f" as of {t!r}"
            for target in view.targets():
                for level in view.local_graph(Layer.LEVEL, target).children:
                    label_of_level = level.rsplit("/", 1)[1]
                    for label in (*LABELS, "DOOR-0", "pose-1", "nothing-9"):
                        text = f"visit {label} in {label_of_level} of {target}{suffix}"
                        want = brute(view, target, level, label)
                        resolver = Resolver(store)
                        if len(want) == 1:
                            assert resolver.resolve(parse(text)) == want[0], text
                        elif want:
                            with pytest.raises(AmbiguousReferenceError) as exc:
                                resolver.resolve(parse(text))
                            assert sorted(exc.value.candidates) == sorted(
                                w.node for w in want if w.node), text
                            ambiguous += 1
                        else:
                            with pytest.raises((UnknownNameError, AmbiguousReferenceError)):
                                resolver.resolve(parse(text))
                        checked += 1
    assert checked > 1000 and ambiguous > 20
