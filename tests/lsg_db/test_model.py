"""Records validate themselves: every malformed field raises ValidationError naming it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lsg_db import (
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    Level,
    LevelEdge,
    MissionStore,
    Pose,
    PoseEdge,
    Target,
    TargetEdge,
    ValidationError,
)


def target(**kw: object) -> Target:
    args: dict[str, object] = dict(label="car-0", cls="car", position=(1, 2, 0.5),
                                   confidence=0.9, mask_area=100, image_size=(640, 480))
    args.update(kw)
    return Target(**args)  # type: ignore[arg-type]


def test_valid_target_normalises_types() -> None:
    t = target(position=np.array([1, 2, 3]), mask_area=np.int64(7))
    assert t.position == (1.0, 2.0, 3.0) and isinstance(t.position[0], float)
    assert t.mask_area == 7 and type(t.mask_area) is int


@pytest.mark.parametrize(
    ("kw", "field", "text"),
    [
        ({"position": (1, math.nan, 0)}, "position", "finite"),
        ({"position": (1, math.inf, 0)}, "position", "finite"),
        ({"position": (1, 2)}, "position", "shape"),
        ({"position": "abc"}, "position", "3 numbers"),
        ({"confidence": 1.5}, "confidence", "[0, 1]"),
        ({"confidence": -0.1}, "confidence", "[0, 1]"),
        ({"confidence": math.nan}, "confidence", "finite"),
        ({"mask_area": -1}, "mask_area", "non-negative"),
        ({"mask_area": 2.5}, "mask_area", "integer"),
        ({"mask_area": 640 * 480 + 1}, "mask_area", "exceed"),
        ({"image_size": (0, 480)}, "image_size", "positive"),
        ({"image_size": 640}, "image_size", "(width, height)"),
        ({"label": ""}, "label", "label"),
        ({"label": "car/0"}, "label", "label"),
        ({"label": " car-0"}, "label", "label"),
        ({"cls": None}, "cls", "cls"),
        ({"image": np.zeros((4, 4, 3), dtype=np.float32)}, "image", "uint8"),
        ({"image": "/nonexistent/image.png"}, "image", "no image file"),
        ({"utility": math.inf}, "utility", "finite"),
    ],
)
def test_target_field_errors(kw: dict[str, object], field: str, text: str) -> None:
    with pytest.raises(ValidationError) as info:
        target(**kw)
    assert info.value.field == field
    assert info.value.record == "Target"
    assert text in str(info.value)
    assert f"Target.{field}" in str(info.value)


def test_pose_quaternion_must_be_unit() -> None:
    with pytest.raises(ValidationError, match="unit quaternion"):
        Pose("car-0/Level-0", 0, (0, 0, 0, 0, 0, 0, 2))
    with pytest.raises(ValidationError, match="unit quaternion"):
        Pose("car-0/Level-0", 0, (0, 0, 0, 0, 0, 0, 0))
    p = Pose("car-0/Level-0", 0, (0, 0, 0, 0, 0, 0, 1.0004))  # within tolerance: normalised
    assert p.pose[6] == pytest.approx(1.0) and p.position == (0.0, 0.0, 0.0)


def test_pose_shape_and_index() -> None:
    with pytest.raises(ValidationError, match="shape"):
        Pose("car-0/Level-0", 0, (0, 0, 0, 1))
    with pytest.raises(ValidationError, match="non-negative"):
        Pose("car-0/Level-0", -1, (0, 0, 0, 0, 0, 0, 1))
    assert Pose("car-0/Level-0", 3, (0, 0, 0, 0, 0, 0, 1)).label == "pose-3"


def test_level_and_feature_defaults_and_errors() -> None:
    assert Level("car-0", 2, (0, 0, 1)).label == "Level-2"
    assert Level("car-0", 2, (0, 0, 1)).node_id() == "car-0/Level-2"
    with pytest.raises(ValidationError, match="node id"):
        Level("", 0, (0, 0, 0))
    with pytest.raises(ValidationError, match=r"\[0, 1\]"):
        Feature("car-0/Level-0/pose-0", "hood-0", "hood", (0, 0, 0), 2.0, 10)


def test_edges_validate_kind_and_weight() -> None:
    with pytest.raises(ValidationError, match="no weight"):
        TargetEdge("agent", "car-0", EdgeKind.SYMBOLIC, weight=1.0)
    with pytest.raises(ValidationError, match="two nodes"):
        PoseEdge("a/b", "a/b")
    with pytest.raises(ValidationError, match="non-negative"):
        PoseEdge("a/b", "a/c", weight=-1.0)
    with pytest.raises(ValidationError, match="one of"):
        LevelEdge("car-0", "car-0/Level-0", kind="teleport")  # type: ignore[arg-type]
    assert LevelEdge("car-0", "car-0/Level-0", kind="symbolic").kind is EdgeKind.SYMBOLIC  # type: ignore[arg-type]


def test_each_edge_record_lands_in_its_layer(store: MissionStore) -> None:
    """An edge record's class decides its relationship table and local graph: read back
    through Cypher (the stored rows) and through the local graph of that layer only."""
    with store.transaction(t=1) as tx:
        tx.add(Target("car-0", "car", (5, 0, 0.7), 0.9, 10, (64, 48)))
        level = tx.add(Level("car-0", 0, (5, 0, 0.7)))
        pose = tx.add(Pose(level, 0, (3, 0, 0.7, 0, 0, 0, 1)))
        feature = tx.add(Feature(pose, "hood-0", "hood", (5, 0, 1), 0.9, 10))
        edges = {
            Layer.TARGET: TargetEdge("agent", "car-0", EdgeKind.SYMBOLIC),
            Layer.LEVEL: LevelEdge("car-0", level, EdgeKind.SYMBOLIC),
            Layer.POSE: PoseEdge(level, pose),
            Layer.FEATURE: FeatureEdge(pose, feature, EdgeKind.SYMBOLIC),
        }
        for edge in edges.values():
            tx.add(edge)
    parents = {Layer.TARGET: "agent", Layer.LEVEL: "car-0", Layer.POSE: level,
               Layer.FEATURE: pose}
    for layer, edge in edges.items():
        for other in Layer:
            stored = store.query(f"MATCH (a)-[e:{other.edge_table}]->(b) RETURN a.id AS u, "
                                 "b.id AS v, e.kind AS k").to_pylist()
            want = [{"u": edge.u, "v": edge.v, "k": edge.kind.value}] if other is layer else []
            assert [r for r in stored if (r["u"], r["v"]) == (edge.u, edge.v)] == want
        graph = store.local_graph(layer, parents[layer])
        assert [(u, v) for u, v, _, _ in graph.edges()] == [(edge.u, edge.v)]
    assert store.local_graph(Layer.POSE, level).edge_weight.tolist() == [2.0]  # the distance


def test_errors_are_also_builtin_errors() -> None:
    with pytest.raises(ValueError):
        target(confidence=7)
