"""The synthetic LSG generator follows the construction rules at any scale."""

from __future__ import annotations

from pathlib import Path

from lsg_db import Layer, MissionStore, Status, synthetic_lsg


def test_small_synthetic_lsg(tmp_path: Path) -> None:
    with synthetic_lsg(tmp_path / "s", 5, levels=2, poses=6, features=3) as store:
        s = store.stats()
        assert s[Layer.TARGET].order_union == 1 + 5
        assert s[Layer.TARGET].size == 5 + 5  # symbolic to the agent + grid neighbours of 3x2
        assert (s[Layer.LEVEL].order_union, s[Layer.LEVEL].size) == (10, 10 + 5)
        assert (s[Layer.POSE].order_union, s[Layer.POSE].size) == (60, 10 * (5 + 2))
        assert (s[Layer.FEATURE].order_union, s[Layer.FEATURE].size) == (180, 180)
        assert all(store.status(t) is Status.INSPECTED for t in store.targets())
        g = store.local_graph(Layer.POSE, "car-2/Level-1")
        assert g.order == 7 and g.size == 7
    with MissionStore.open(tmp_path / "s", read_only=True) as again:
        assert again.stats() == s
        labels = again.local_graph(Layer.FEATURE, "car-0/Level-0/pose-3").labels
        assert labels[1:] == ("hood-1", "front-left-door-1", "front-right-door-1")
