"""The mirror's answers against a brute-force reference over the engine's own rows.

Time travel (local graphs, status, layer arrays) is checked at every instant the mission
changed (creations, prunings, inspections, edges), just before and just after it; the reference
reads the database with Cypher and applies the definitions directly, sharing no code with
the mirror.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from lsg_db import Layer, MissionStore, Status, UnknownNodeError, build_two_car_example


class Reference:
    """The graph as rows read from the engine, and the definitions applied to them."""

    def __init__(self, store: MissionStore) -> None:
        self.nodes: dict[str, dict[str, object]] = {}
        for table in ("Agent", *(layer.table for layer in Layer)):
            has_status = table == "Target"
            extra = ", n.status AS status, n.t_inspected AS t_inspected" if has_status else ""
            rows = store.query(
                f"MATCH (n:{table}) RETURN n.id AS id, n.label AS label, n.t_created AS tc, "
                f"n.t_removed AS tr, n.position AS position{extra}"
                + (", n.parent AS parent" if table != "Agent" else "")).to_pylist()
            for row in rows:
                row["table"] = table
                self.nodes[str(row["id"])] = row
        self.edges: dict[Layer, list[tuple[str, str, str, float | None, float]]] = {}
        for layer in Layer:
            rows = store.query(
                f"MATCH (a)-[e:{layer.edge_table}]->(b) RETURN a.id AS u, b.id AS v, "
                "e.kind AS kind, e.weight AS w, e.t_created AS tc").to_pylist()
            self.edges[layer] = [(r["u"], r["v"], r["kind"], r["w"], r["tc"]) for r in rows]

    def alive(self, node_id: str, t: float) -> bool:
        row = self.nodes[node_id]
        removed = row["tr"]
        return float(row["tc"]) <= t and (removed is None or t < float(removed))  # type: ignore[arg-type]

    def local_graph(self, layer: Layer, parent: str, t: float
                    ) -> tuple[set[str], set[tuple[frozenset[str], str]]]:
        nodes = {parent} | {i for i, r in self.nodes.items()
                            if r["table"] == layer.table and r.get("parent") == parent
                            and self.alive(i, t)}
        edges = set()
        for u, v, kind, _w, tc in self.edges[layer]:
            if u in nodes and v in nodes and tc <= t:
                edges.add((frozenset((u, v)), kind))
        return nodes, edges

    def status(self, target: str, t: float) -> Status | None:
        row = self.nodes[target]
        if row["tr"] is not None and float(row["tr"]) <= t:  # type: ignore[arg-type]
            return Status.PRUNED
        if row["t_inspected"] is not None and float(row["t_inspected"]) <= t:  # type: ignore[arg-type]
            return Status.INSPECTED
        return Status.DETECTED if float(row["tc"]) <= t else None  # type: ignore[arg-type]

    def instants(self) -> list[float]:
        times = {float(r[k]) for r in self.nodes.values()  # type: ignore[arg-type]
                 for k in ("tc", "tr", "t_inspected") if r.get(k) is not None}
        times |= {e[4] for edges in self.edges.values() for e in edges}
        return sorted(times)


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[MissionStore, Reference]]:
    path = tmp_path_factory.mktemp("mirror") / "two-car"
    build_two_car_example(path, images=False).close()
    with MissionStore.open(path, read_only=True) as store:
        yield store, Reference(store)


def _sample_times(ref: Reference) -> list[float]:
    instants = ref.instants()
    assert len(instants) > 20  # the example has a real history to travel through
    picked = instants[:: max(1, len(instants) // 40)] + instants[-3:]
    return sorted({x + d for x in picked for d in (-1e-6, 0.0, 1e-6)})


def test_local_graphs_as_of_every_change_match_the_engine_rows(
        mission: tuple[MissionStore, Reference]) -> None:
    store, ref = mission
    parents = {layer: [i for i, r in ref.nodes.items() if r["table"] == layer.parent_table]
               for layer in Layer}
    for t in _sample_times(ref):
        view = store.at(t)
        for layer, candidates in parents.items():
            for parent in candidates:
                if not ref.alive(parent, t):
                    with pytest.raises(UnknownNodeError):
                        view.local_graph(layer, parent)
                    continue
                g = view.local_graph(layer, parent)
                nodes, edges = ref.local_graph(layer, parent, t)
                assert g.ids[0] == parent and set(g.ids) == nodes, (layer, parent, t)
                got = {(frozenset((u, v)), k.value) for u, v, k, _ in g.edges()}
                assert got == edges, (layer, parent, t)
                for i, node_id in enumerate(g.ids):
                    assert np.allclose(g.positions[i], ref.nodes[node_id]["position"])


def test_status_and_targets_as_of_every_change(mission: tuple[MissionStore, Reference]) -> None:
    store, ref = mission
    targets = [i for i, r in ref.nodes.items() if r["table"] == "Target"]
    for t in _sample_times(ref):
        view = store.at(t)
        expected = {tid: ref.status(tid, t) for tid in targets}
        for tid, status in expected.items():
            if status is None:
                with pytest.raises(UnknownNodeError):
                    view.status(tid)
            else:
                assert view.status(tid) is status, (tid, t)
        assert set(view.targets()) == {i for i, s in expected.items()
                                       if s is not None and s is not Status.PRUNED}
        for status in Status:
            assert set(view.targets(status)) == {i for i, s in expected.items() if s is status}


def test_layer_nodes_match_the_engine_rows(mission: tuple[MissionStore, Reference]) -> None:
    store, ref = mission
    for t in [None, *_sample_times(ref)[::7]]:
        view = store if t is None else store.at(t)
        when = math.inf if t is None else t
        for layer in Layer:
            arrays = view.layer_nodes(layer)
            expected = {i for i, r in ref.nodes.items()
                        if r["table"] == layer.table and ref.alive(i, when)}
            assert set(arrays.ids) == expected and len(arrays) == len(expected)
            assert arrays.ids == tuple(view.nodes(layer)[0])  # creation order, as nodes()
            for i, node_id in enumerate(arrays.ids):
                row = ref.nodes[node_id]
                assert np.allclose(arrays.positions[i], row["position"])
                assert arrays.labels[i] == row["label"] and arrays.parents[i] == row["parent"]
                assert arrays.t_created[i] == row["tc"]
                if layer is Layer.TARGET:
                    assert arrays.parent_index[i] == -1
                    assert arrays.statuses[i] is ref.status(node_id, when)
                else:
                    above = view.layer_nodes(list(Layer)[layer.depth - 1])
                    assert above.ids[arrays.parent_index[i]] == row["parent"]
            table = arrays.table()
            assert table.column("id").to_pylist() == list(arrays.ids)
            assert table.column("label").to_pylist() == list(arrays.labels)
            assert table.column("parent").to_pylist() == list(arrays.parents)
            assert not arrays.positions.flags.writeable
            assert view.layer_nodes(layer) is arrays  # kept for the view's version and time


@pytest.mark.slow
def test_reopened_mission_keeps_creation_order(tmp_path: Path) -> None:
    """A table of more than 65,536 rows comes back from the engine's parallel scan out of
    order; the mirror restores the order of insertion (the engine's node offsets)."""
    from lsg_db import synthetic_lsg

    synthetic_lsg(tmp_path / "m", 4, features=150).close()  # 72,000 features
    with MissionStore.open(tmp_path / "m", read_only=True) as store:
        for layer in (Layer.POSE, Layer.FEATURE):
            rows = store.query(f"MATCH (n:{layer.table}) RETURN offset(id(n)) AS o, n.id AS id")
            by_offset = [i for _, i in sorted(zip(rows.column("o").to_pylist(),
                                                  rows.column("id").to_pylist(), strict=True))]
            assert store.nodes(layer)[0] == by_offset
        g = store.local_graph(Layer.POSE, "car-3/Level-2")
        assert g.children == tuple(f"car-3/Level-2/pose-{p}" for p in range(40))
        features = store.local_graph(Layer.FEATURE, "car-3/Level-2/pose-39")
        assert features.order == 151
        assert list(features.children) == [i for i in by_offset
                                           if i.startswith("car-3/Level-2/pose-39/")]


def test_bulk_rows_in_any_table_order_give_the_same_graphs(
        mission: tuple[MissionStore, Reference]) -> None:
    """Rows loaded children first (a bulk load's tables may come in any order) still find
    their parents: the same local graphs as the store's, live and as of a past time."""
    from lsg_db._mirror import MIRROR_COLUMNS, Mirror

    store, ref = mission
    mirror = Mirror(store.catalogue)
    for table in reversed(store.catalogue.lsg_tables):
        fields = ", ".join(f"n.{c} AS {f}" for c, f in MIRROR_COLUMNS.items() if table.has(c))
        mirror.load_node_columns(table.name, store.query(f"MATCH (n:{table.name}) RETURN {fields}"))
    for layer in Layer:
        mirror.load_edge_columns(layer, store.query(
            f"MATCH (a)-[e:{layer.edge_table}]->(b) RETURN a.id AS u, b.id AS v, e.kind AS kind, "
            "e.weight AS weight, e.t_created AS t_created"))
    middle = ref.instants()[len(ref.instants()) // 2]
    for t in (None, middle):
        view = store if t is None else store.at(t)
        for layer in Layer:
            for parent in (i for i, r in ref.nodes.items() if r["table"] == layer.parent_table):
                if not ref.alive(parent, math.inf if t is None else t):
                    continue
                a, b = view.local_graph(layer, parent), mirror.local_graph(layer, parent, t)
                assert a.ids == b.ids and np.array_equal(a.positions, b.positions)
                assert sorted(a.edges()) == sorted(b.edges())


def test_mirror_python_memory_per_node(tmp_path: Path) -> None:
    """The mirror makes no Python object per node but its id: what it allocates on open
    (numpy buffers, the id strings, the id index; tracemalloc, the engine not included)
    stays under 400 bytes per node (the mirror of per-node Python strings took 820)."""
    import gc
    import tracemalloc

    from lsg_db import synthetic_lsg

    synthetic_lsg(tmp_path / "m", 8).close()  # 6,753 nodes
    MissionStore.open(tmp_path / "m", read_only=True).close()  # warm imports and caches
    gc.collect()
    tracemalloc.start()
    try:
        store = MissionStore.open(tmp_path / "m", read_only=True)
        gc.collect()
        allocated, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    with store:
        n = sum(s.order_union for s in store.stats().values())
        assert n == 1 + 8 * (1 + 3 * (1 + 40 * (1 + 6)))
        assert allocated / n < 400, f"{allocated / n:.0f} bytes per node"


def test_row_groups_against_a_dict_of_lists() -> None:
    """Grouped rows (the children of each parent, the edges of each graph) under any mix of
    bulk extends (CSR rebuilt in numpy) and single appends (per-key lists)."""
    from lsg_db._mirror_columns import Groups

    rng = np.random.default_rng(7)
    groups = Groups(lambda _: None)
    reference: dict[int, list[int]] = {}
    n = 0
    for step in range(60):
        if step % 3 == 0:
            size = int(rng.choice([5, 300, 2000]))
            keys = rng.integers(-1, 50, size)
            groups.extend(keys, n)
            for i, key in enumerate(keys.tolist()):
                if key >= 0:
                    reference.setdefault(key, []).append(n + i)
            n += size
        else:
            key = int(rng.integers(0, 60))
            groups.append(key, n)
            reference.setdefault(key, []).append(n)
            n += 1
        for key in range(-2, 62):
            assert groups.get(key).tolist() == reference.get(key, []), (step, key)
