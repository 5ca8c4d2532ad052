"""The paper's two-car field LSG: the nodes its operator queries name, and Table I's shapes."""

from __future__ import annotations

from lsg_db import EdgeKind, Layer, MissionStore, Status


def features_named(store: MissionStore, target: str, label: str) -> list[str]:
    found = []
    for pose in store.local_graph(Layer.POSE, f"{target}/Level-0").children:
        g = store.local_graph(Layer.FEATURE, pose)
        found += [node for node, lab in zip(g.ids[1:], g.labels[1:], strict=True) if lab == label]
    return found


def test_queried_features_exist(two_car: MissionStore) -> None:
    for target, label in (("car-1", "front-bumper-1"), ("car-1", "tailgate-1"),
                          ("car-0", "front-right-door-1")):
        found = features_named(two_car, target, label)
        assert len(found) == 1, (target, label)
        assert two_car.parent_of(found[0]).startswith(f"{target}/Level-0/pose-")
    for target, part in (("car-1", "front-bumper"), ("car-1", "tailgate"),
                         ("car-0", "front-right-door")):
        assert len(features_named(two_car, target, f"{part}-0")) == 1
        assert len(features_named(two_car, target, f"{part}-1")) == 1


def test_table_one_shapes(two_car: MissionStore) -> None:
    targets = two_car.local_graph(Layer.TARGET)
    assert (targets.order, targets.size) == (3, 3)
    assert all(two_car.status(t) is Status.INSPECTED for t in ("car-0", "car-1"))
    assert two_car.targets(Status.PRUNED) == ["truck-0"]
    for car, poses in (("car-1", 22), ("car-0", 23)):
        levels = two_car.local_graph(Layer.LEVEL, car)
        assert (levels.order, levels.size) == (2, 1)
        pose_graph = two_car.local_graph(Layer.POSE, f"{car}/Level-0")
        assert pose_graph.order == poses + 1
        assert two_car.node(car).properties["polygon"] is not None
    traversal = [e for e in targets.edges() if e[2] is EdgeKind.TRAVERSAL]
    assert len(traversal) == 1 and {traversal[0][0], traversal[0][1]} == {"car-0", "car-1"}


def test_feature_labels_count_per_target_and_level(two_car: MissionStore) -> None:
    import re
    from collections import Counter

    for car in ("car-0", "car-1"):
        seen: Counter[str] = Counter()
        for pose in two_car.local_graph(Layer.POSE, f"{car}/Level-0").children:
            for label in two_car.local_graph(Layer.FEATURE, pose).labels[1:]:
                part, k = re.fullmatch(r"(.+)-(\d+)", label).groups()  # type: ignore[union-attr]
                assert int(k) == seen[part]  # k counts the part's observations from 0
                seen[part] += 1
