"""Questions become parameterised Cypher; their answers agree with the store's own graph."""

from __future__ import annotations

import math

import pytest

from dsl import CypherQuery, Resolver, RowsResult, Session, parse, to_cypher
from lsg_db import Layer, MissionStore, Status


def rows(session: Session, text: str) -> list[dict[str, object]]:
    result = session.run(text)
    assert isinstance(result, RowsResult)
    return list(result.rows)


def _props(mission: MissionStore, node: str) -> dict[str, object]:
    return dict(mission.node(node).properties)


def test_list_targets_with_a_filter(session: Session, mission: MissionStore) -> None:
    got = rows(session, "list targets where class = car and confidence > 0.8")
    expected = [t for t in mission.targets()
                if _props(mission, t)["class"] == "car" and _props(mission, t)["confidence"] > 0.8]
    assert [r["id"] for r in got] == sorted(expected) == ["car-1"]
    assert got[0]["status"] == "inspected" and got[0]["area"] == 42000


def test_pruned_targets_only_when_asked(session: Session, mission: MissionStore) -> None:
    assert {r["id"] for r in rows(session, "list targets")} == set(mission.targets())
    pruned = rows(session, "list targets where status = pruned")
    assert [r["id"] for r in pruned] == mission.targets(Status.PRUNED) == ["truck-0"]


@pytest.mark.parametrize("t", [2.0, 5.0, 100.0, 170.0, 400.0])
def test_status_as_of_matches_time_travel(session: Session, mission: MissionStore,
                                          t: float) -> None:
    view = mission.at(t)
    got = {r["id"]: r["status"] for r in rows(
        session, f"list targets where status in (detected, inspected, pruned) as of {t}")}
    expected = {n: view.status(n).value for n in [*view.targets(),
                                                  *view.targets(Status.PRUNED)]}
    assert got == expected
    detected = rows(session, f"count targets where status = detected as of {t}")
    assert detected == [{"count": len(view.targets(Status.DETECTED))}]


def test_counts_match_the_local_graphs(session: Session, mission: MissionStore) -> None:
    poses = mission.local_graph(Layer.POSE, "car-1/Level-0").children
    n_features = sum(mission.local_graph(Layer.FEATURE, p).order - 1 for p in poses)
    assert rows(session, "count poses of Level-0 of car-1") == [{"count": len(poses)}]
    assert rows(session, "count poses of car-1") == [{"count": len(poses)}]
    assert rows(session, "count features of car-1") == [{"count": n_features}]
    assert rows(session, "count features of car-1/Level-0") == [{"count": n_features}]
    first = mission.local_graph(Layer.FEATURE, poses[0])
    listed = rows(session, "list features of pose-0 of car-1")
    assert [r["id"] for r in listed] == sorted(first.children)
    assert rows(session, "list levels of car-0")[0]["id"] == "car-0/Level-0"


def test_counts_as_of(session: Session, mission: MissionStore) -> None:
    view = mission.at(100)
    poses = view.local_graph(Layer.POSE, "car-1/Level-0").children
    assert rows(session, "count poses of car-1 as of 100") == [{"count": len(poses)}]
    assert rows(session, "count features of car-0 as of 100") == [{"count": 0}]


def test_distance_and_nearest(session: Session, mission: MissionStore) -> None:
    graph = mission.local_graph(Layer.TARGET)
    dist = {t: math.dist(graph.position_of(t), graph.position_of("spot")) for t in graph.children}
    near = rows(session, "list targets where distance < 10")
    assert [r["id"] for r in near] == sorted(t for t, d in dist.items() if d < 10)
    nearest = rows(session, "nearest car to robot")
    assert nearest[0]["id"] == min(dist, key=dist.__getitem__)
    assert nearest[0]["distance"] == pytest.approx(min(dist.values()))
    from_car0 = rows(session, "nearest car to car-0 where status = inspected and label != car-0")
    assert from_car0[0]["id"] == "car-1"
    assert from_car0[0]["distance"] == pytest.approx(
        math.dist(graph.position_of("car-0"), graph.position_of("car-1")))


def test_nearest_feature_of_a_class(session: Session, mission: MissionStore) -> None:
    best = None
    for target in ("car-0", "car-1"):
        for pose in mission.local_graph(Layer.POSE, f"{target}/Level-0").children:
            graph = mission.local_graph(Layer.FEATURE, pose)
            for node in graph.children:
                if _props(mission, node)["class"] == "tailgate":
                    d = math.dist(graph.position_of(node), (6.0, 2.0, 0.75))
                    best = min(best or (d, node), (d, node))
    got = rows(session, "nearest tailgate to car-1")
    assert best is not None and got[0]["id"] == best[1]


def test_show_reads_the_node(session: Session, mission: MissionStore) -> None:
    got = rows(session, "show car-1")
    props = _props(mission, "car-1")
    assert got[0]["id"] == "car-1" and got[0]["confidence"] == props["confidence"]
    assert rows(session, "show car-1 as of 100")[0]["status"] == "detected"
    assert rows(session, "show base")[0]["id"] == "spot"
    feature = rows(session, "show front-bumper-1 in Level-0 of car-1")[0]
    assert feature["class"] == "front-bumper" and feature["pose"] == mission.parent_of(
        str(feature["id"]))


def test_user_input_travels_as_parameters(resolver: Resolver, session: Session) -> None:
    q = to_cypher(parse("list targets where label = 'x\\' OR 1=1' and class != \"y\" limit 2"),  # type: ignore[arg-type]
                  resolver)
    assert "x' OR" not in q.text and "OR 1=1" not in q.text
    assert "x' OR 1=1" in q.params.values() and 2 in q.params.values()
    assert "$" in q.text and isinstance(q, CypherQuery)
    explained = session.explain("list features of car-1 where confidence > 0.9")
    assert "MATCH (n:Feature)" in explained.text and explained.params["scope0"] == "car-1/"
    assert "-- parameters:" in explained.render()


def test_as_of_uses_the_time_travel_condition(resolver: Resolver) -> None:
    q = to_cypher(parse("list poses of car-1 as of 100"), resolver)  # type: ignore[arg-type]
    assert "n.t_created <= $t AND (n.t_removed IS NULL OR n.t_removed > $t)" in q.text
    assert q.params["t"] == 100.0


def test_cypher_pass_through(session: Session) -> None:
    got = rows(session, "cypher MATCH (t:Target) RETURN t.label AS l ORDER BY l")
    assert got == [{"l": "car-0"}, {"l": "car-1"}, {"l": "truck-0"}]


def test_writable_session_writes(store: MissionStore) -> None:
    writable = Session(store, writable=True)
    result = writable.run("cypher CREATE (:LSGMeta {key: 'note', value: 'hi'})")
    assert isinstance(result, RowsResult)
    assert store.query("MATCH (m:LSGMeta {key: 'note'}) RETURN m.value").to_pylist() == [
        {"m.value": "hi"}]


def test_rows_json(session: Session) -> None:
    body = session.run("list targets limit 1").to_json()
    assert body == {"rows": [rows(session, "list targets")[0]]}
