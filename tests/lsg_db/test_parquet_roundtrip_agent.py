"""Parquet round trip of a mission whose agent is not at the origin (nor facing +x), through the
API and the command line, then time travel and status on the imported store at each event time.

The imported store must answer like the original at every event instant (and just before and
after): local graph ids, edges, positions and orientations, statuses, stats, the agent's pose,
the events; and both must agree with a brute-force reading of the imported store's own rows
(the time-stamp columns read back with Cypher).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from adapters._cli import main as lsg
from lsg_db import (
    Agent,
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    Level,
    LevelEdge,
    MissionEvent,
    MissionStore,
    Phase,
    Pose,
    PoseEdge,
    Status,
    Target,
    TargetEdge,
    UnknownNodeError,
    export_parquet,
    import_parquet,
)
from planner import Terminal, plan_route

YAW = 2 * math.pi / 3
AGENT_POSE = (7.0, -4.0, 0.5, 0.0, 0.0, math.sin(YAW / 2), math.cos(YAW / 2))
EPS = 1e-3


def _ring(tx: Any, level: str, cx: float, cy: float, z: float, n: int) -> list[str]:
    poses = []
    for k in range(n):
        a = 2 * math.pi * k / n
        yaw = a + math.pi
        poses.append(tx.add(Pose(level, k, (cx + 3 * math.cos(a), cy + 3 * math.sin(a), z,
                                            0, 0, math.sin(yaw / 2), math.cos(yaw / 2)))))
    tx.add(PoseEdge(level, poses[0]))
    tx.add(PoseEdge(level, poses[-1]))
    for a, b in itertools.pairwise(poses):
        tx.add(PoseEdge(a, b))
    return poses


def build(path: Path) -> MissionStore:
    store = MissionStore.create(path, agent=Agent(pose=AGENT_POSE, label="uav"),
                                scenario="roundtrip", params={"seed": 3})
    with store.transaction(t=0.5) as tx:
        for label, x, y, conf in (("car-0", 20, 3, 0.9), ("car-1", 35, -6, 0.85),
                                  ("truck-0", 21, 4, 0.3), ("house-0", 50, 10, 0.7)):
            t = tx.add(Target(label, label.split("-")[0], (x, y, 0.8), conf, 800, (64, 48),
                              image=np.full((12, 16, 3), int(conf * 200), dtype=np.uint8)))
            tx.add(TargetEdge("uav", t, EdgeKind.SYMBOLIC))
            tx.add(MissionEvent(Phase.EXPLORE_360, "register", target=t))
    with store.transaction(t=1.25) as tx:
        tx.prune("truck-0", reason="within d_valid of car-0")
        tx.add(MissionEvent(Phase.PRUNE_AND_RANK, "prune", target="truck-0"))
    with store.transaction(t=2.0) as tx:
        for target, cx, cy in (("car-0", 20, 3), ("car-1", 35, -6)):
            l0 = tx.add(Level(target, 0, (cx, cy, 0.7)))
            l1 = tx.add(Level(target, 1, (cx, cy, 2.2)))
            tx.add(LevelEdge(target, l0, EdgeKind.SYMBOLIC))
            tx.add(LevelEdge(target, l1, EdgeKind.SYMBOLIC))
            tx.add(LevelEdge(l0, l1))
            poses = _ring(tx, l0, cx, cy, 0.7, 5)
            _ring(tx, l1, cx, cy, 2.2, 3)
            f = tx.add(Feature(poses[1], "hood-0", "hood", (cx + 1, cy, 1.0), 0.8, 40))
            tx.add(FeatureEdge(poses[1], f, EdgeKind.SYMBOLIC))
    with store.transaction(t=3.0) as tx:
        tx.set_status("car-0", Status.INSPECTED, polygon=[(17, 0), (23, 0), (23, 6), (17, 6)])
    with store.transaction(t=3.5) as tx:
        tx.prune("car-1/Level-0/pose-1/hood-0", reason="misdetection")
    with store.transaction(t=4.0) as tx:
        tx.set_status("car-1", Status.INSPECTED,
                      polygon=[(32, -9), (38, -9), (38, -3), (32, -3)])
        tx.add(TargetEdge("car-0", "car-1", EdgeKind.TRAVERSAL))
    with store.transaction(t=5.0) as tx:
        tx.prune("house-0", reason="never reached")
    return store


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, MissionStore]]:
    root = tmp_path_factory.mktemp("roundtrip")
    original = build(root / "original")
    export_parquet(original, root / "dataset")
    imported = import_parquet(root / "dataset", root / "imported")
    imported.close()
    original.close()
    # the command line: export and import again, then read everything back read-only
    assert lsg(["export", str(root / "original"), "--parquet", str(root / "dataset-cli")]) == 0
    assert lsg(["import", str(root / "dataset-cli"), str(root / "imported-cli")]) == 0
    opened = {name: MissionStore.open(root / name, read_only=True)
              for name in ("original", "imported", "imported-cli")}
    yield opened
    for s in opened.values():
        s.close()


def rows_of(store: MissionStore) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:
    nodes = {}
    for table in ("Agent", "Target", "Level", "Pose", "Feature"):
        extra = ", n.t_inspected AS i" if table == "Target" else ", NULL AS i"
        for r in store.query(f"MATCH (n:{table}) RETURN n.id AS id, n.parent AS parent, "
                             f"n.t_created AS c, n.t_removed AS r{extra}").to_pylist():
            nodes[r["id"]] = {**r, "table": table}
    edges = []
    for layer in Layer:
        for r in store.query(f"MATCH (a)-[e:{layer.edge_table}]->(b) RETURN a.id AS u, "
                             "b.id AS v, e.kind AS k, e.weight AS w, e.t_created AS c"
                             ).to_pylist():
            edges.append({**r, "layer": layer})
    return nodes, edges


def _alive(row: dict[str, Any], t: float) -> bool:
    return bool(row["c"] <= t and (row["r"] is None or t < row["r"]))


def _status(row: dict[str, Any], t: float) -> Status | None:
    if row["c"] > t:
        return None
    if row["r"] is not None and row["r"] <= t:
        return Status.PRUNED
    if row["i"] is not None and row["i"] <= t:
        return Status.INSPECTED
    return Status.DETECTED


def probes(store: MissionStore) -> list[float]:
    nodes, edges = rows_of(store)
    times = {r["c"] for r in nodes.values()} | {e["c"] for e in edges}
    times |= {r[k] for r in nodes.values() for k in ("r", "i") if r[k] is not None}
    return sorted({x for t in times for x in (t - EPS, t, t + EPS)})


def _plain(values: np.ndarray) -> list[list[float | None]]:
    """Rounded floats, NaN (no orientation) as None so that equal graphs compare equal."""
    return [[None if math.isnan(x) else round(float(x), 9) for x in row] for row in values]


def snapshot(store: MissionStore, t: float) -> dict[str, Any]:
    """Everything time travel answers at ``t``, in plain values."""
    view = store.at(t)
    nodes, _ = rows_of(store)
    out: dict[str, Any] = {}
    for node_id, row in sorted(nodes.items()):
        if row["table"] == "Target":
            try:
                out[f"status {node_id}"] = view.status(node_id).value
            except UnknownNodeError:
                out[f"status {node_id}"] = None
        layer = {"Agent": Layer.TARGET, "Target": Layer.LEVEL, "Level": Layer.POSE,
                 "Pose": Layer.FEATURE}.get(row["table"])
        if layer is None:
            continue
        try:
            g = view.local_graph(layer, node_id)
        except UnknownNodeError:
            out[f"graph {node_id}"] = None
            continue
        out[f"graph {node_id}"] = (
            g.ids[0],  # the parent first; the children in any order (equal t_created)
            dict(zip(g.ids, zip(_plain(g.positions), _plain(g.orientations), strict=True),
                     strict=True)),
            sorted((min(u, v), max(u, v), k.value, None if w is None else round(w, 9))
                   for u, v, k, w in g.edges()))
    out["stats"] = {layer.value: (s.order, s.order_union, s.size, s.local_graphs)
                    for layer, s in view.stats().items()}
    out["events"] = [(r["t"], r["phase"], r["kind"], r["target"])
                     for r in view.events().to_pylist()]
    return out


def test_the_agent_keeps_its_pose(stores: dict[str, MissionStore]) -> None:
    for name, store in stores.items():
        assert store.agent == "uav", name
        np.testing.assert_allclose(store.local_graph(Layer.TARGET).pose_of("uav"), AGENT_POSE,
                                   err_msg=name)
        [row] = store.query("MATCH (a:Agent) RETURN a.position AS p, a.pose AS q, "
                            "a.t_created AS c").to_pylist()
        np.testing.assert_allclose(row["p"], AGENT_POSE[:3], err_msg=name)
        np.testing.assert_allclose(row["q"], AGENT_POSE, err_msg=name)
        assert row["c"] == 0.0


def test_imported_stores_answer_like_the_original_at_each_instant(
        stores: dict[str, MissionStore]) -> None:
    original = stores["original"]
    times = probes(original)
    assert times == probes(stores["imported"]) == probes(stores["imported-cli"])
    assert len(times) >= 18
    for t in times:
        want = snapshot(original, t)
        for name in ("imported", "imported-cli"):
            assert snapshot(stores[name], t) == want, (name, t)


def test_imported_store_agrees_with_its_own_rows(stores: dict[str, MissionStore]) -> None:
    store = stores["imported"]
    nodes, edges = rows_of(store)
    for t in probes(store):
        view = store.at(t)
        for node_id, row in nodes.items():
            assert view.alive(node_id) is _alive(row, t), (node_id, t)
            if row["table"] == "Target":
                expected = _status(row, t)
                if expected is None:
                    with pytest.raises(UnknownNodeError):
                        view.status(node_id)
                else:
                    assert view.status(node_id) is expected, (node_id, t)
        if _alive(nodes["uav"], t):
            graph = view.local_graph(Layer.TARGET)
            ids = {"uav"} | {n for n, r in nodes.items()
                             if r["parent"] == "uav" and _alive(r, t)}
            assert set(graph.ids) == ids, t
            want = {frozenset((e["u"], e["v"])) for e in edges if e["layer"] is Layer.TARGET
                    and e["c"] <= t and e["u"] in ids and e["v"] in ids}
            assert {frozenset((u, v)) for u, v, _, _ in graph.edges()} == want, t


def test_images_and_target_properties_survive(stores: dict[str, MissionStore]) -> None:
    original, imported = stores["original"], stores["imported-cli"]
    for target in ("car-0", "car-1", "truck-0", "house-0"):
        a, b = original.node(target), imported.node(target)
        for key in ("label", "class", "status", "t_created", "t_removed", "t_inspected",
                    "position", "confidence", "mask_area", "removed_reason", "polygon"):
            assert a.properties[key] == b.properties[key], (target, key)
        pa, pb = original.image_path(target), imported.image_path(target)
        assert pa is not None and pb is not None
        assert pa.read_bytes() == pb.read_bytes()


def test_return_to_base_reaches_the_agent_pose_after_import(
        stores: dict[str, MissionStore]) -> None:
    for name, store in stores.items():
        start = store.local_graph(Layer.POSE, "car-1/Level-0").poses[2]
        route = plan_route(store, start, Terminal.base())
        np.testing.assert_allclose(route.waypoints[-1], AGENT_POSE, atol=1e-9, err_msg=name)
        assert route.handover == "uav"
