"""A constructor opened on an existing mission continues where the last one stopped."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from lsg_db import (
    Detection,
    EdgeKind,
    Layer,
    LSGConstructor,
    MissionStore,
    PartObservation,
    Status,
    ValidationError,
)

Q = (0.0, 0.0, 0.0, 1.0)
TABLES = ("Agent", "Target", "Level", "Pose", "Feature")


def det(x: float, y: float = 0.0, *, cls: str = "car", conf: float = 0.8) -> Detection:
    return Detection(cls, (x, y, 0.75), conf, 1000, (64, 48))


def part(cls: str) -> PartObservation:
    return PartObservation(cls, (0.0, 0.0, 0.5), 0.9, 100)


Step = Callable[[LSGConstructor], object]


def start(target: str, t: float, height: float = 0.7) -> Step:
    def step(c: LSGConstructor) -> str:
        c.start_inspection(t, target)
        return c.open_level(t, height)

    return step


#: A mission as a list of calls; it can be interrupted (store closed) between any two.
STEPS: list[tuple[str, Step]] = [
    ("survey", lambda c: c.register_detections(1, [det(0, conf=0.9), det(3, conf=0.5),
                                                   det(30, cls="truck"), det(60)])),
    ("prune", lambda c: c.prune(2)),
    ("rank", lambda c: c.rank((0, 0, 0), t=2)),
    ("start car-0 + Level-0", start("car-0", 3)),
    ("pose 0", lambda c: c.add_view_pose(4, (-2, -2, 0.7, *Q),
                                         observations=[part("hood"), part("door")])),
    ("pose 1", lambda c: c.add_view_pose(5, (2, -2, 0.7, *Q), observations=[part("hood")])),
    ("pose 2", lambda c: c.add_view_pose(6, (0, 2, 0.7, *Q))),
    ("close Level-0", lambda c: c.close_level(7)),
    ("Level-1", lambda c: c.open_level(8, 2.0)),
    ("Level-1 pose 0", lambda c: c.add_view_pose(9, (0, 0, 2.0, *Q),
                                                 observations=[part("roof"), part("hood")])),
    ("finish car-0", lambda c: c.finish_inspection(10)),
    ("explore around car-0", lambda c: c.register_detections(11, [det(1, 1), det(90)])),
    ("prune again", lambda c: c.prune(12)),
    ("start truck-0 + Level-0", start("truck-0", 13)),
    ("truck pose 0", lambda c: c.add_view_pose(14, (28, 0, 0.7, *Q), observations=[part("hood")])),
    ("truck pose 1", lambda c: c.add_view_pose(15, (32, 0, 0.7, *Q))),
    ("truck pose 2", lambda c: c.add_view_pose(16, (30, 3, 0.7, *Q), observations=[part("hood")])),
    ("finish truck-0", lambda c: c.finish_inspection(17)),
    ("explore around truck-0", lambda c: c.register_detections(18, [det(0.5, 0.5), det(120)])),
    ("late features", lambda c: c.add_observations(19, "car-0/Level-0/pose-1",
                                                   [part("hood"), part("door")])),
]


def dump(store: MissionStore) -> tuple[object, ...]:
    """Every node and edge row, and the constructor's polygons."""
    nodes = tuple(repr([dict(row) for row in store.query(
        f"MATCH (n:{t}) RETURN n.* ORDER BY n.id").to_pylist()]) for t in TABLES)
    c = LSGConstructor(store)
    polygons = {t: c.polygon(t) for t in store.targets(Status.INSPECTED)}
    edges = repr(store.query("MATCH (a)-[e]->(b) RETURN a.id, b.id, e.kind, e.weight, "
                             "e.t_created ORDER BY a.id, b.id").to_pylist())
    return nodes, edges, polygons, store.stats()


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, ...]:
    with MissionStore.create(tmp_path_factory.mktemp("full") / "m") as store:
        c = LSGConstructor(store)
        for _, step in STEPS:
            step(c)
        return dump(store)


def test_reopening_after_every_step_ends_identical(tmp_path: Path,
                                                   uninterrupted: tuple[object, ...]) -> None:
    """Close the mission after each step and continue with a new constructor: the recovered
    state equals the state before closing, and the mission ends as the uninterrupted one."""
    MissionStore.create(tmp_path / "m").close()
    for name, step in STEPS:
        with MissionStore.open(tmp_path / "m") as store:
            c = LSGConstructor(store)
            step(c)
            state = c.state
        with MissionStore.open(tmp_path / "m", read_only=True) as store:
            assert LSGConstructor(store).state == state, name
    with MissionStore.open(tmp_path / "m", read_only=True) as store:
        assert dump(store) == uninterrupted


def test_recovered_counters(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as store:
        c = LSGConstructor(store)
        for _, step in STEPS[:7]:  # car-0's Level-0 has three poses and is still open
            step(c)
    with MissionStore.open(tmp_path / "m") as store:
        c = LSGConstructor(store)
        assert (c.inspecting, c.current_level, c.level_open, c.current_pose) == (
            "car-0", "car-0/Level-0", True, "car-0/Level-0/pose-2")
        assert c.next_label("car") == "car-3" and c.next_label("truck") == "truck-1"
        assert c.next_label("house") == "house-0"
        assert c.next_feature_label("car-0/Level-0", "hood") == "hood-2"
        assert c.next_feature_label("car-0/Level-0", "door") == "door-1"
        assert c.next_feature_label("car-0/Level-0", "roof") == "roof-0"
        assert c.current_inspected is None
        view = c.add_view_pose(6.5, (-2, 2, 0.7, *Q), observations=[part("hood")])
        assert view.pose == "car-0/Level-0/pose-3" and view.features == (
            "car-0/Level-0/pose-3/hood-2",)
        assert ("car-0/Level-0/pose-2", "car-0/Level-0/pose-3", EdgeKind.WEIGHTED,
                2.0) in list(store.local_graph(Layer.POSE, "car-0/Level-0").edges())


def test_a_closed_level_is_recovered_closed(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as store:
        c = LSGConstructor(store)
        for _, step in STEPS[:8]:
            step(c)
        assert not c.level_open
    with MissionStore.open(tmp_path / "m") as store:
        c = LSGConstructor(store)
        assert (c.current_level, c.level_open) == ("car-0/Level-0", False)
        with pytest.raises(ValidationError, match="no level is open"):
            c.add_view_pose(8, (0, 0, 0.7, *Q))


def test_an_inspection_shows_in_the_store_with_its_first_level(tmp_path: Path) -> None:
    """``start_inspection`` writes nothing: reopened before the first level, the planner
    starts the inspection again."""
    with MissionStore.create(tmp_path / "m") as store:
        c = LSGConstructor(store)
        c.register_detections(1, [det(0)])
        c.start_inspection(2, "car-0")
    with MissionStore.open(tmp_path / "m") as store:
        c = LSGConstructor(store)
        assert c.inspecting is None
        c.start_inspection(2, "car-0")
        assert c.open_level(2, 0.7) == "car-0/Level-0"


def test_labels_written_by_others_are_not_reused(store: MissionStore) -> None:
    from lsg_db import Target

    c = LSGConstructor(store)
    c.register_detections(1, [det(0)])
    with store.transaction(t=2) as tx:  # another writer takes car-1 behind the constructor
        tx.add(Target("car-1", "car", (50, 0, 0), 0.5, 10, (64, 48)))
    assert c.register_detections(3, [det(100)]).registered == ("car-2",)


def test_polygons_survive_a_reopen(tmp_path: Path) -> None:
    """Both engines lose a nested DOUBLE[][] value SET on a checkpointed NULL row; the schema
    keeps polygons as two flat columns, which survive."""
    with MissionStore.create(tmp_path / "m") as store:
        c = LSGConstructor(store)
        c.register_detections(1, [det(0)])
    with MissionStore.open(tmp_path / "m") as store:
        c = LSGConstructor(store)
        c.start_inspection(2, "car-0")
        c.open_level(2, 0.7)
        for k, (x, y) in enumerate([(-2, -2), (2, -2), (0, 2)]):
            c.add_view_pose(3 + k, (x, y, 0.7, *Q))
        ring = c.finish_inspection(6).polygon
    with MissionStore.open(tmp_path / "m", read_only=True) as store:
        assert LSGConstructor(store).polygon("car-0") == ring
        assert [tuple(p) for p in store.node("car-0").properties["polygon"]] == list(ring)
