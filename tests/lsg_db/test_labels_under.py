"""``LSGView.labels_under``: the nodes of a layer nested in one node, found by label.

Every answer is checked against a brute force over the per-graph reads
(:meth:`lsg_db.LSGView.local_graph`, walked down graph by graph and compared as strings), live
and as of every event instant, on a mission that was reopened (its children groupings bulk
built) and then grown and pruned again (rows appended after the bulk part), with labels shared
between graphs and labels that differ only in case.
"""

from __future__ import annotations

import random
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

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
    UnknownNodeError,
    ValidationError,
)
from lsg_db._mirror_columns import Counts

PARTS = ("hood", "door", "Door", "DOOR", "roof", "wheel")
PROBES = ("hood-0", "door-0", "Door-0", "DOOR-0", "dOOr-0", "ROOF-1", "wheel-2", "pose-1",
          "POSE-1", "Level-1", "level-1", "nothing-9", "")


def _frame(store: MissionStore, rng: random.Random, t: float, poses: list[str],
           used: dict[str, set[str]]) -> None:
    """Features on a few poses: labels shared between poses, some only case apart (``used``:
    the labels each pose has had, pruned ones included: a pruned id is never reused)."""
    with store.transaction(t=t) as tx:
        for pose in rng.sample(poses, min(len(poses), 4)):
            if not store.alive(pose):
                continue
            seen = used.setdefault(pose, set())
            for part in rng.sample(PARTS, rng.randint(1, 3)):
                label = f"{part}-{rng.randrange(3)}"
                if label in seen:
                    continue
                seen.add(label)
                f = tx.add(Feature(pose, label, part.lower(), (0.0, 0.0, 1.0), 0.8, 10))
                tx.add(FeatureEdge(pose, f, EdgeKind.SYMBOLIC))


def _prune(store: MissionStore, rng: random.Random, t: float, layer: Layer,
           candidates: list[str], k: int) -> None:
    with store.transaction(t=t) as tx:
        for node in rng.sample(candidates, k):
            if not store.alive(node):
                continue
            if layer is Layer.POSE:
                tx.prune(node, reason="test")
            else:
                kids = store.local_graph(Layer.FEATURE, node).children
                if kids:
                    tx.prune(kids[-1], reason="test")


def build(path: Path, seed: int) -> tuple[MissionStore, float]:
    rng = random.Random(seed)
    t = 1.0
    poses: list[str] = []
    used: dict[str, set[str]] = {}
    with MissionStore.create(path, agent=Agent(label="robot")) as store:
        with store.transaction(t=t) as tx:
            for i in range(3):
                target = tx.add(Target(f"car-{i}", "car", (10.0 * i, 0, 0.7), 0.9, 10, (64, 48)))
                tx.add(TargetEdge("robot", target, EdgeKind.SYMBOLIC))
                for lv in range(2):
                    # a case twin of Level-1 in car-1
                    label = "level-1" if (i, lv) == (1, 0) else None
                    level = tx.add(Level(target, lv, (10.0 * i, 0, 0.7 + lv), label=label))
                    tx.add(LevelEdge(target, level, EdgeKind.SYMBOLIC))
                    for k in range(4):
                        plabel = "POSE-1" if (i, lv, k) == (0, 0, 3) else None
                        pose = tx.add(Pose(level, k, (10.0 * i + k, 1, 0.7, 0, 0, 0, 1),
                                           label=plabel))
                        tx.add(PoseEdge(f"{level}/pose-{k - 1}" if k else level, pose))
                        poses.append(pose)
        for _ in range(4):
            t += 1.0
            _frame(store, rng, t, poses, used)
        t += 1.0
        _prune(store, rng, t, Layer.POSE, poses, 2)
        t += 1.0
        _prune(store, rng, t, Layer.FEATURE, poses, 4)
    # reopened: the groupings are bulk built; what follows is appended after them
    store = MissionStore.open(path)
    t += 1.0
    with store.transaction(t=t) as tx:
        level = "car-2/Level-1"
        for k in range(4, 6):
            pose = tx.add(Pose(level, k, (20.0 + k, 1, 1.7, 0, 0, 0, 1)))
            tx.add(PoseEdge(f"{level}/pose-{k - 1}", pose))
            poses.append(pose)
    for _ in range(3):
        t += 1.0
        _frame(store, rng, t, poses, used)
    t += 1.0
    _prune(store, rng, t, Layer.FEATURE, poses, 5)
    t += 1.0
    _prune(store, rng, t, Layer.POSE, poses, 2)
    return store, t


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[tuple[MissionStore, float]]]:
    root = tmp_path_factory.mktemp("labels-under")
    out = [build(root / f"m{seed}", seed) for seed in range(2)]
    yield out
    for store, _ in out:
        store.close()


def brute(view: LSGView, layer: Layer, scope: str) -> list[tuple[str, str, str]]:
    """(id, parent id, label) of the nodes of ``layer`` under ``scope``, walking the local
    graphs down from ``scope`` one per node, in graph order."""
    found = [(scope, "", "")]
    step = Layer.of_table(view.table_of(scope)).below if view.table_of(scope) != "Agent" \
        else Layer.TARGET
    while True:
        assert step is not None
        below: list[tuple[str, str, str]] = []
        for node, _, _ in found:
            graph = view.local_graph(step, node)
            below += [(kid, node, label)
                      for kid, label in zip(graph.children, graph.labels[1:], strict=True)]
        found = below
        if step is layer:
            return found
        step = step.below


def _scopes(view: LSGView) -> Iterator[tuple[Layer, str]]:
    for target in view.targets():
        yield Layer.LEVEL, target
        yield Layer.POSE, target
        yield Layer.FEATURE, target
        for level in view.local_graph(Layer.LEVEL, target).children:
            yield Layer.POSE, level
            yield Layer.FEATURE, level
            for pose in view.local_graph(Layer.POSE, level).children:
                yield Layer.FEATURE, pose


def test_labels_under_matches_a_walk_of_the_local_graphs(
        stores: list[tuple[MissionStore, float]]) -> None:
    checked = twins = 0
    for store, last in stores:
        for t in [None, *(float(k) for k in range(1, int(last) + 2))]:
            view: LSGView = store if t is None else store.at(t)
            for layer, scope in _scopes(view):
                want = brute(view, layer, scope)
                got = view.labels_under(layer, scope)
                where = f"{layer.name} under {scope} at t={t}"
                assert len(got) == len(want), where
                labels = [label for _, _, label in want]
                assert got.labels == tuple(dict.fromkeys(labels)), where
                for probe in {*PROBES, *labels}:
                    hits = got.find(probe)
                    assert [(got.id_of(i), got.parent_of(i)) for i in hits.tolist()] == [
                        (node, parent) for node, parent, label in want if label == probe], where
                    folded = tuple(dict.fromkeys(
                        label for label in labels if label.casefold() == probe.casefold()))
                    assert got.case_twins(probe) == folded, (where, probe)
                    twins += len(folded) > 1
                    checked += 1
                assert dict(got.index) == {node: i for i, (node, _, _) in enumerate(want)}
                if layer.below is not None:  # one node's children, stepping down by position
                    for i, (node, _, _) in enumerate(want):
                        sub, want_sub = got.under(i), brute(view, layer.below, node)
                        assert sub.scope == node and sub.layer is layer.below, where
                        assert [(sub.id_of(j), sub.parent_of(j)) for j in range(len(sub))] == [
                            (kid, parent) for kid, parent, _ in want_sub], where
                        assert sub.labels == tuple(dict.fromkeys(lab for *_, lab in want_sub))
                if layer is Layer.POSE:
                    below = got.below()
                    feats = brute(view, Layer.FEATURE, scope)
                    assert [(below.id_of(i), below.parent_of(i)) for i in range(len(below))] \
                        == [(node, parent) for node, parent, _ in feats], where
    assert checked > 5000 and twins > 50


def test_labels_under_refuses_scopes_below_or_beside_the_layer(
        stores: list[tuple[MissionStore, float]]) -> None:
    store, _ = stores[0]
    pose = store.local_graph(Layer.POSE, "car-0/Level-1").children[0]
    with pytest.raises(ValidationError, match="Pose node; Level nodes do not nest"):
        store.labels_under(Layer.LEVEL, pose)
    with pytest.raises(ValidationError, match="Pose node; Pose nodes do not nest"):
        store.labels_under(Layer.POSE, pose)
    with pytest.raises(UnknownNodeError, match="no node 'car-9'"):
        store.labels_under(Layer.FEATURE, "car-9")
    with pytest.raises(ValidationError, match="nothing nests in Feature nodes"):
        store.labels_under(Layer.FEATURE, pose).below()


def test_labels_under_a_node_pruned_or_not_yet_created(
        stores: list[tuple[MissionStore, float]]) -> None:
    for store, last in stores:
        ever = {p for k in range(1, int(last) + 1) for p in store.at(k).layer_nodes(Layer.POSE).ids}
        pruned = sorted(p for p in ever if not store.alive(p))
        assert pruned
        with pytest.raises(UnknownNodeError, match="is not alive now"):
            store.labels_under(Layer.FEATURE, pruned[0])
        late = "car-2/Level-1/pose-5"  # added after the reopen
        with pytest.raises(UnknownNodeError, match="is not alive at t=1"):
            store.at(1.0).labels_under(Layer.FEATURE, late)
        assert last > 10


def test_get_many_equals_a_scan_of_the_parent_column(
        stores: list[tuple[MissionStore, float]]) -> None:
    """The children groupings read for many parents at once: rows whose parent row is each
    key, from the parent column itself (bulk part and appended rows alike)."""
    rng = np.random.default_rng(0)
    for store, _ in stores:
        mirror = store._mirror  # the grouping is the mirror's own structure
        for layer in (Layer.LEVEL, Layer.POSE, Layer.FEATURE):
            parent_rows = mirror.nodes[layer.table].parents.rows.values
            n_parents = len(mirror.nodes[layer.parent_table])
            for _ in range(30):
                keys = rng.integers(-2, n_parents + 3, size=rng.integers(0, 12))
                rows, which = mirror.children[layer].get_many(keys)
                under = [np.flatnonzero(parent_rows == k).tolist() if k >= 0 else []
                         for k in keys.tolist()]
                assert rows.tolist() == [r for part in under for r in part]
                assert which.tolist() == [j for j, part in enumerate(under) for _ in part]


def test_runs_and_rows_below_equal_a_scan_of_the_columns(
        stores: list[tuple[MissionStore, float]]) -> None:
    """A run of consecutive parent rows read as one slice (bulk part and appended rows), and
    the live rows below any parents (in the parents' order), from the parent and time columns
    themselves; runs are asked for with and without the promise that the parents ascend."""
    rng = np.random.default_rng(1)
    runs = 0
    for store, last in stores:
        mirror = store._mirror  # the grouping is the mirror's own structure
        for layer in (Layer.LEVEL, Layer.POSE, Layer.FEATURE):
            parent_rows = mirror.nodes[layer.table].parents.rows.values
            times = mirror.nodes[layer.table].times.values
            n_parents = len(mirror.nodes[layer.parent_table])
            for _ in range(40):
                first = int(rng.integers(0, n_parents))
                top = int(rng.integers(first, n_parents + 2))
                under = [np.flatnonzero(parent_rows == k).tolist() for k in range(first, top + 1)]
                assert mirror.children[layer].run(first, top).tolist() == [
                    r for part in under for r in part]
                shape = rng.integers(0, 3)
                if shape == 0:  # a run
                    keys = np.arange(first, min(top, n_parents - 1) + 1)
                elif shape == 1:  # ascending with gaps
                    keys = np.unique(rng.integers(0, n_parents, size=rng.integers(1, 6)))
                else:  # any order
                    keys = rng.integers(0, n_parents, size=rng.integers(1, 6))
                ascending = bool(len(keys)) and bool(np.all(np.diff(keys) > 0))
                runs += shape == 0
                for t in (None, float(rng.integers(1, int(last) + 2))):
                    alive = np.isnan(times[:, 1]) if t is None else (times[:, 0] <= t) & (
                        np.isnan(times[:, 1]) | (t < times[:, 1]))
                    want = [r for k in keys.tolist() for r in np.flatnonzero(
                        (parent_rows == k) & alive).tolist()]
                    assert mirror.rows_below(layer, keys, t).tolist() == want
                    if ascending:
                        assert mirror.rows_below(layer, keys, t, ascending=True).tolist() == want
    assert runs > 20


def test_counts_equal_a_tally() -> None:
    """The per-parent counts (one key at a time and in batches small and large, keys < 0
    skipped, growing past their end) against a Counter, and their range and set queries
    against the Counter's."""
    rng = random.Random(3)
    counts, tally = Counts(), Counter[int]()
    for _ in range(300):
        if rng.random() < 0.5:
            key = rng.randrange(-2, 5000)
            counts.add_one(key)
            keys = [key]
        else:
            keys = [rng.randrange(-2, 5000) for _ in range(rng.choice([0, 3, 40, 700]))]
            counts.add(np.array(keys, dtype=np.int64))
        tally.update(k for k in keys if k >= 0)
        first = rng.randrange(0, 5100)
        last = first + rng.choice([0, 1, 5, 60])
        assert counts.any_in(first, last) == any(tally[k] for k in range(first, last + 1))
        probe = [rng.randrange(-3, 5100) for _ in range(rng.randrange(0, 8))]
        assert counts.any_of(np.array(probe, dtype=np.int64)) == any(
            tally[k] for k in probe if k >= 0)
    assert [counts[k] for k in range(-3, 5100)] == [tally[k] if k >= 0 else 0
                                                    for k in range(-3, 5100)]
    for size in (1, 300):  # batches alone (as a bulk load counts)
        only = Counts()
        only.add(np.full(size, 7, dtype=np.int64))
        assert only.any_in(7, 7) and only.any_in(0, 9) and only.any_of(np.array([7]))
        assert not only.any_in(8, 20) and not only.any_of(np.array([6, 8]))
        assert only[7] == size
