"""What the resolver keeps between questions is dropped by a commit: its label index (with the
targets' positions and each level's place among its target's levels) lives with the view's
graph version, and the mirror's count of removed children per parent (which lets a scoped read
skip the liveness test) grows with every prune.

One writable mission is asked every question of a grid (each feature, pose and level label of
every target) before and after commits that add a target, add labels to levels whose contents
the index holds already, and prune a target, a pose and a feature; every answer is checked
against a brute force over the per-graph reads (``LSGView.local_graph``), and the answers as
of a past time must not change.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from dsl import Resolver, UnknownNameError, parse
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
    Target,
    TargetEdge,
    Terminal,
)

FEATURES = ("hood-0", "hood-1", "door-0", "door-9", "wheel-5", "roof-2")


def _target(tx: object, i: int, features: dict[tuple[int, int], tuple[str, ...]]) -> None:
    add = tx.add  # type: ignore[attr-defined]
    target = add(Target(f"car-{i}", "car", (10.0 * i, 0, 0.7), 0.9, 10, (64, 48)))
    add(TargetEdge("robot", target, EdgeKind.SYMBOLIC))
    for lv in range(2):
        level = add(Level(target, lv, (10.0 * i, 0, 0.7 + lv)))
        add(LevelEdge(target, level, EdgeKind.SYMBOLIC))
        for k in range(3):
            pose = add(Pose(level, k, (10.0 * i + k, 1, 0.7, 0, 0, 0, 1)))
            add(PoseEdge(f"{level}/pose-{k - 1}" if k else level, pose))
            for label in features.get((lv, k), ()):
                f = add(Feature(pose, label, label.split("-")[0], (0.0, 0.0, 1.0), 0.8, 10))
                add(FeatureEdge(pose, f, EdgeKind.SYMBOLIC))


@pytest.fixture
def store(tmp_path: Path) -> Iterator[MissionStore]:
    path = tmp_path / "mission"
    with MissionStore.create(path, agent=Agent(label="robot")) as created, \
            created.transaction(t=1.0) as tx:
        for i in range(3):
            _target(tx, i, {(0, 0): ("hood-0",), (0, 1): ("door-0", "roof-2"),
                            (1, 1): ("hood-1",), (1, 2): (f"wheel-{i}",)})
    opened = MissionStore.open(path)  # the groupings bulk built; commits append after them
    yield opened
    opened.close()


def brute(view: LSGView, target: str, level_label: str, name: str) -> Terminal | None:
    """``name in <level_label> of <target>`` walked graph by graph (labels here are unique
    and without case twins): the pose so labelled, else the one feature; None if none."""
    if target not in view.targets():
        return None
    levels = view.local_graph(Layer.LEVEL, target)
    for level, label in zip(levels.children, levels.labels[1:], strict=True):
        if label != level_label:
            continue
        poses = view.local_graph(Layer.POSE, level)
        hits = [Terminal(target, level, p) for p, lab in
                zip(poses.children, poses.labels[1:], strict=True) if lab == name]
        for p in poses.children:
            graph = view.local_graph(Layer.FEATURE, p)
            hits += [Terminal(target, level, p, f) for f, lab in
                     zip(graph.children, graph.labels[1:], strict=True) if lab == name]
        assert len(hits) <= 1, hits
        return hits[0] if hits else None
    return None


def ask_all(store: MissionStore, t: float | None = None) -> dict[str, Terminal | None]:
    """Every question of the grid, answered by a new resolver each (as the planner's caller
    does), checked against the brute force; the answers by question."""
    view: LSGView = store if t is None else store.at(t)
    suffix = "" if t is None else f" as of {t:g}"
    answers: dict[str, Terminal | None] = {}
    for i in range(5):
        target = f"car-{i}"
        for level in ("Level-0", "Level-1"):
            for name in (*FEATURES, "pose-0", "pose-2", "wheel-0", "wheel-1", "wheel-2"):
                text = f"visit {name} in {level} of {target}{suffix}"
                want = brute(view, target, level, name)
                if want is None:
                    with pytest.raises(UnknownNameError):
                        Resolver(store).resolve(parse(text))
                else:
                    assert Resolver(store).resolve(parse(text)) == want, text
                answers[text] = want
    return answers


def test_answers_follow_commits(store: MissionStore) -> None:
    before = ask_all(store)
    assert sum(a is not None for a in before.values()) == 3 * (5 + 4)  # Level-0, Level-1

    with store.transaction(t=2.0) as tx:  # a new target; new labels in levels already read
        _target(tx, 3, {(0, 2): ("door-9",)})
        for i in range(3):
            f = tx.add(Feature(f"car-{i}/Level-0/pose-2", "wheel-5", "wheel", (0.0, 0.0, 1.0),
                               0.8, 10))
            tx.add(FeatureEdge(f"car-{i}/Level-0/pose-2", f, EdgeKind.SYMBOLIC))
    grown = ask_all(store)
    for i in range(3):
        assert grown[f"visit wheel-5 in Level-0 of car-{i}"] is not None
    assert grown["visit door-9 in Level-0 of car-3"] == Terminal(
        "car-3", "car-3/Level-0", "car-3/Level-0/pose-2", "car-3/Level-0/pose-2/door-9")

    with store.transaction(t=3.0) as tx:  # a target, a pose with its features, a feature
        tx.prune("car-2", reason="test")
        tx.prune("car-0/Level-0/pose-1", reason="test")
        tx.prune("car-1/Level-1/pose-1/hood-1", reason="test")
    pruned = ask_all(store)
    assert pruned["visit door-0 in Level-0 of car-0"] is None
    assert pruned["visit roof-2 in Level-0 of car-0"] is None
    assert pruned["visit hood-0 in Level-0 of car-0"] is not None
    assert pruned["visit hood-1 in Level-1 of car-1"] is None
    assert pruned["visit hood-1 in Level-1 of car-0"] is not None
    assert all(v is None for k, v in pruned.items() if k.endswith("of car-2"))
    with pytest.raises(UnknownNameError, match="pruned"):
        Resolver(store).resolve(parse("visit hood-0 in Level-0 of car-2"))

    # the past is as it was
    assert {k.removesuffix(" as of 2"): v for k, v in ask_all(store, 2.0).items()} == grown
    assert {k.removesuffix(" as of 1"): v for k, v in ask_all(store, 1.0).items()} == before

    # reopened, the removals come from the bulk load alone
    store.close()
    with MissionStore.open(store.path, read_only=True) as reopened:
        assert ask_all(reopened) == pruned


def test_removed_children_counts_follow_commits(store: MissionStore) -> None:
    """The mirror's removed-children counts equal a count over its columns (every row with a
    removal time, by its parent row), after a reopen and after prunes."""
    mirror = store._mirror  # the mirror's own bookkeeping

    def check() -> int:
        total = 0
        for layer in Layer:
            cols = mirror.nodes[layer.table]
            removed = [int(p) for p, r in zip(cols.parents.rows.values.tolist(),
                                              cols.times.values[:, 1].tolist(), strict=True)
                       if r == r and p >= 0]
            for prow in range(len(mirror.nodes[layer.parent_table]) + 2):
                assert mirror.removed_children[layer][prow] == removed.count(prow), \
                    (layer, prow)
            total += len(removed)
        return total

    assert check() == 0
    with store.transaction(t=2.0) as tx:
        tx.prune("car-0/Level-0/pose-1", reason="test")
        tx.prune("car-2", reason="test")
    assert check() == 3 + 1 + 2 + 6 + 5  # the pose and its 2 features; car-2 and all in it
