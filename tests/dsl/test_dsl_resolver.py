"""Resolution to terminal nodes on the two-car mission, checked against the store's own graph."""

from __future__ import annotations

from pathlib import Path

import pytest

from dsl import AmbiguousReferenceError, Resolver, Session, Terminal, parse
from lsg_db import Layer, MissionStore, Status


def resolve(resolver: Resolver, text: str) -> Terminal:
    stmt = parse(text)
    return resolver.resolve(stmt)  # type: ignore[arg-type]


def _feature(store: MissionStore, target: str, label: str) -> tuple[str, str]:
    """(feature id, pose id) of the feature labelled ``label`` in ``target``'s Level-0,
    found by walking the store's local graphs (independently of the resolver)."""
    level = f"{target}/Level-0"
    for pose in store.local_graph(Layer.POSE, level).children:
        graph = store.local_graph(Layer.FEATURE, pose)
        for node, lab in zip(graph.ids, graph.labels, strict=True):
            if lab == label and node != pose:
                return node, pose
    raise AssertionError(f"no {label} in {level}")


def test_the_papers_query(mission: MissionStore, resolver: Resolver) -> None:
    t = resolve(resolver, "Visit front-bumper-1 in Level-0 of car-1")
    feature, pose = _feature(mission, "car-1", "front-bumper-1")
    assert t == Terminal("car-1", "car-1/Level-0", pose, feature)
    assert mission.parent_of(feature) == t.pose  # the terminal pose is the parent pose
    assert mission.parent_of(pose) == t.level and mission.parent_of(t.level) == "car-1"
    assert t.layer is Layer.FEATURE and t.node == feature


@pytest.mark.parametrize("text", [
    "visit front-bumper-1 of car-1",            # level inferred: car-1 has one
    "visit car-1/Level-0/front-bumper-1",       # the path form
    "VISIT FRONT-BUMPER-1 IN LEVEL-0 OF CAR-1",  # case-forgiving labels
    "go to front-bumper-1 in Level-0 of Target-I-car-1",
])
def test_equivalent_forms(mission: MissionStore, resolver: Resolver, text: str) -> None:
    feature, pose = _feature(mission, "car-1", "front-bumper-1")
    assert resolve(resolver, text) == Terminal("car-1", "car-1/Level-0", pose, feature)


def test_the_node_id_path(mission: MissionStore, resolver: Resolver) -> None:
    feature, pose = _feature(mission, "car-1", "tailgate-1")
    assert resolve(resolver, f"visit {feature}") == Terminal("car-1", "car-1/Level-0", pose,
                                                             feature)
    assert resolve(resolver, f"visit {pose}") == Terminal("car-1", "car-1/Level-0", pose)


def test_other_paper_queries(mission: MissionStore, resolver: Resolver) -> None:
    for target, label in (("car-0", "front-right-door-1"), ("car-1", "tailgate-1")):
        feature, pose = _feature(mission, target, label)
        t = resolve(resolver, f"Visit {label} in Level-0 of {target}")
        assert (t.target, t.level, t.pose, t.feature) == (target, f"{target}/Level-0", pose,
                                                          feature)


def test_target_d_car_0_as_of_100(mission: MissionStore) -> None:
    past = mission.at(100)
    assert past.status("car-0") is Status.DETECTED
    assert Resolver(past).resolve(parse("visit Target-D-car-0")) == Terminal("car-0")  # type: ignore[arg-type]
    assert Resolver(mission).resolve(parse("visit Target-D-car-0 as of 100")) == Terminal("car-0")  # type: ignore[arg-type]
    assert Resolver(mission).resolve(parse("visit Target-I-car-0")) == Terminal("car-0")  # type: ignore[arg-type]


def test_return_to_base_is_the_agent(mission: MissionStore, resolver: Resolver) -> None:
    assert resolve(resolver, "return to base") == Terminal.base()
    assert resolve(resolver, "visit base") == Terminal.base()
    assert resolve(resolver, f"go to {mission.agent}") == Terminal.base()
    assert mission.agent == "spot"


def test_targets_levels_and_poses(mission: MissionStore, resolver: Resolver) -> None:
    assert resolve(resolver, "visit car-0") == Terminal("car-0")
    assert resolve(resolver, "inspect car-0") == Terminal("car-0")
    assert resolve(resolver, "visit Level-0 of car-0") == Terminal("car-0", "car-0/Level-0")
    assert resolve(resolver, "visit car-0/Level-0") == Terminal("car-0", "car-0/Level-0")
    pose = mission.local_graph(Layer.POSE, "car-0/Level-0").children[3]
    assert resolve(resolver, "visit pose-3 of car-0") == Terminal("car-0", "car-0/Level-0", pose)


def test_missing_level_is_inferred_only_when_unique(resolver: Resolver) -> None:
    t = resolve(resolver, "visit front-right-door-1 of car-0")
    assert t.level == "car-0/Level-0"


def test_as_of_sees_the_graph_of_then(mission: MissionStore, resolver: Resolver) -> None:
    # car-1's inspection was under way at t=100: pose-11 existed, pose-12 not yet
    t100 = mission.at(100)
    created = [p for p in mission.local_graph(Layer.POSE, "car-1/Level-0").children
               if t100.alive(p)]
    assert len(created) == 12
    assert resolve(resolver, "visit pose-11 of car-1 as of 100").pose == created[-1]
    from dsl import UnknownNameError

    with pytest.raises(UnknownNameError):
        resolve(resolver, "visit pose-12 of car-1 as of 100")


def test_index_is_cached_per_time_and_rebuilt_after_a_change(store: MissionStore) -> None:
    from lsg_db import EdgeKind, Target, TargetEdge

    resolver = Resolver(store)
    idx = resolver.index()
    assert resolver.index() is idx
    with store.transaction(t=5) as tx:
        tx.add(Target("car-0", "car", (3, 0, 0.7), 0.9, 100, (640, 480)))
        tx.add(TargetEdge(store.agent, "car-0", EdgeKind.SYMBOLIC))
    assert resolver.index() is not idx
    assert resolver.resolve(parse("visit car-0")) == Terminal("car-0")  # type: ignore[arg-type]
    assert resolver.index(store.at(1)) is not resolver.index()


def test_positions_come_from_the_local_graphs(mission: MissionStore, resolver: Resolver) -> None:
    assert resolver.position(Terminal("car-1")) == [6.0, 2.0, 0.75]
    assert resolver.robot_position() == [0.0, 0.0, 0.0]
    assert Resolver(mission, robot=(1, 2, 3)).robot_position() == [1.0, 2.0, 3.0]


def test_session_navigation_result_json(session: Session, mission: MissionStore) -> None:
    feature, pose = _feature(mission, "car-1", "front-bumper-1")
    result = session.run("Visit front-bumper-1 in Level-0 of car-1")
    assert result.to_json() == {"terminal": {"target": "car-1", "level": "car-1/Level-0",
                                             "pose": pose, "feature": feature}}
    assert session.run("return to base").to_json()["terminal"]["target"] == "spot"


def test_bare_pose_and_feature_names_against_every_local_graph(tmp_path: Path) -> None:
    """The mission-wide index (built in bulk) against a walk over every local graph: each
    bare pose or feature label names its one node, or is ambiguous between exactly the nodes
    that carry it (poses before features)."""
    from lsg_db import synthetic_lsg

    store = synthetic_lsg(tmp_path / "grid", 4, levels=2, poses=5, features=3)
    try:
        poses: dict[str, list[str]] = {}
        features: dict[str, list[str]] = {}
        for target in store.local_graph(Layer.TARGET).children:
            for level in store.local_graph(Layer.LEVEL, target).children:
                pg = store.local_graph(Layer.POSE, level)
                for pose, label in zip(pg.ids[1:], pg.labels[1:], strict=True):
                    poses.setdefault(label, []).append(pose)
                    g = store.local_graph(Layer.FEATURE, pose)
                    for feature, flabel in zip(g.ids[1:], g.labels[1:], strict=True):
                        features.setdefault(flabel, []).append(feature)
        resolver = Resolver(store)
        for label in sorted({*poses, *features}):
            want = poses.get(label) or features[label]
            if len(want) == 1:
                assert resolver.resolve(parse(f"visit {label}")).node == want[0]  # type: ignore[arg-type]
            else:
                with pytest.raises(AmbiguousReferenceError) as info:
                    resolve(resolver, f"visit {label}")
                assert sorted(info.value.candidates) == sorted(want)
        named = set(resolver.labels("node"))
        assert {*poses, *features} <= named
    finally:
        store.close()
