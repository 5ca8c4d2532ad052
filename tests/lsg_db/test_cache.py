"""Cache identity: keys never shared by two graphs, derived values never outlive their graph."""

from __future__ import annotations

import gc
import weakref
from pathlib import Path

import pytest

from lsg_db import EdgeKind, LSGView, MissionStore, Target, TargetEdge, ValidationError
from lsg_db._derived import DerivedCache


def _grow(store: MissionStore, i: int) -> None:
    with store.transaction(t=float(i + 1)) as tx:
        car = tx.add(Target(f"car-{i}", "car", (3.0 * i, 1.0, 0.8), 0.9, 400, (640, 480)))
        tx.add(TargetEdge(store.agent, car, EdgeKind.SYMBOLIC))


def _fingerprint(view: LSGView) -> tuple[object, ...]:
    """What a derived structure would be computed from: the graph itself."""
    return (tuple(view.targets()), view.t, view.stats()[next(iter(view.stats()))].order)


@pytest.mark.engine_independent  # the token and version are the mirror's, not the engine's
def test_keys_of_100_reopen_cycles_never_collide(tmp_path: Path) -> None:
    seen: dict[tuple[int, int, float | None], tuple[object, ...]] = {}

    def record(view: LSGView) -> None:
        key = view.cache_key
        graph = _fingerprint(view)
        assert seen.setdefault(key, graph) == graph, f"key {key} used by two graphs"

    MissionStore.create(tmp_path / "a").close()
    MissionStore.create(tmp_path / "b").close()
    for i in range(100):
        path = tmp_path / ("a" if i % 2 == 0 else "b")
        store = MissionStore.open(path)
        record(store)
        record(store.at(0.5))
        _grow(store, i)
        record(store)
        record(store.at(float(i + 1)))
        store.close()
        del store
        gc.collect()  # give id() every chance to be reused
    assert len({key[0] for key in seen}) == 100  # one token per opened mirror


def test_derived_values_follow_their_graph(store: MissionStore) -> None:
    calls: list[int] = []

    def count_targets(view: LSGView) -> int:
        calls.append(1)
        return len(view.targets())

    assert store.derived("test/targets", count_targets) == 0
    assert store.derived("test/targets", count_targets) == 0
    assert len(calls) == 1
    _grow(store, 0)
    assert store.derived("test/targets", count_targets) == 1  # the commit dropped the old one
    assert len(calls) == 2
    past = store.at(0.5)
    assert past.derived("test/targets", count_targets) == 0  # per time
    assert store.at(0.5).derived("test/targets", count_targets) == 0
    assert len(calls) == 3
    with pytest.raises(ValidationError, match="name"):
        store.derived("", count_targets)


class _Index:
    def __init__(self, ids: list[str]) -> None:
        self.ids = ids


def test_derived_values_die_with_the_store(tmp_path: Path) -> None:
    store = MissionStore.create(tmp_path / "m")
    _grow(store, 0)
    index = store.derived("test/index", lambda v: _Index(v.targets()))
    ref = weakref.ref(index)
    del index
    store.close()
    gc.collect()
    assert ref() is None
    with MissionStore.open(tmp_path / "m") as again:
        _grow(again, 1)
        assert again.derived("test/index", lambda v: _Index(v.targets())).ids == ["car-0",
                                                                                 "car-1"]


def test_past_entries_are_bounded() -> None:
    cache = DerivedCache(past_limit=3)
    built: list[float] = []

    def build(t: float) -> float:
        built.append(t)
        return 2 * t

    for t in (1.0, 2.0, 3.0):
        assert cache.get("x", 7, t, lambda t=t: build(t)) == 2 * t
    cache.get("x", 7, 1.0, lambda: build(1.0))  # a hit: 1.0 becomes the most recent
    cache.get("x", 7, 4.0, lambda: build(4.0))  # evicts 2.0, the least recently used
    assert len(cache) == 3 and built == [1.0, 2.0, 3.0, 4.0]
    cache.get("x", 7, 2.0, lambda: build(2.0))
    assert built[-1] == 2.0
    cache.get("x", 8, 1.0, lambda: build(1.0))  # a new version drops everything
    assert len(cache) == 1 and built[-1] == 1.0
