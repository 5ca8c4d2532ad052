"""The bulk rebuild on open against the engine's own rows, read back with Cypher.

The rebuild reads each table in one scan (pipelined on a worker thread), puts a parallel scan's
rows back in insertion order, and keeps the ids in a hash index without a dict; ``stats()``
counts from parent rows and edge codes. The
references here read the database with plain ``MATCH ... RETURN`` queries and apply the
definitions in Python sets, sharing no code with the mirror.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from lsg_db import Layer, MissionStore
from lsg_db import _mirror_columns as mirror_columns

NodeRow = tuple[str, str | None, float, float | None]  # table, parent, t_created, t_removed


class Rows:
    """Nodes and edges as the engine returns them, and the definitions of order and size."""

    def __init__(self, store: MissionStore) -> None:
        self.nodes: dict[str, NodeRow] = {}
        self.offsets: dict[str, list[tuple[int, str]]] = {}
        for table in ("Agent", *(layer.table for layer in Layer)):
            parent = "n.parent" if table != "Agent" else "NULL"
            rows = store.query(f"MATCH (n:{table}) RETURN offset(id(n)) AS o, n.id AS id, "
                               f"{parent} AS parent, n.t_created AS tc, n.t_removed AS tr")
            for r in rows.to_pylist():
                self.nodes[r["id"]] = (table, r["parent"], r["tc"], r["tr"])
            self.offsets[table] = sorted(zip(rows.column("o").to_pylist(),
                                             rows.column("id").to_pylist(), strict=True))
        self.edges = {layer: [(r["u"], r["v"], r["tc"]) for r in store.query(
            f"MATCH (a)-[e:{layer.edge_table}]->(b) RETURN a.id AS u, b.id AS v, "
            "e.t_created AS tc").to_pylist()] for layer in Layer}

    def alive(self, node: str, t: float) -> bool:
        _, _, tc, tr = self.nodes[node]
        return tc <= t and (tr is None or t < tr)

    def stats(self, t: float) -> dict[Layer, tuple[int, int, int, int]]:
        """(order, union order, size, local graphs) per layer at ``t``, by brute force."""
        out = {}
        for layer in Layer:
            tables = {layer.table} | ({"Agent"} if layer is Layer.TARGET else set())
            union = sum(1 for n, row in self.nodes.items()
                        if row[0] in tables and self.alive(n, t))
            graphs = {row[1] for n, row in self.nodes.items()
                      if row[0] == layer.table and self.alive(n, t)} - {None}
            copies = 0 if layer is Layer.TARGET else sum(
                1 for p in graphs if self.alive(p, t))  # type: ignore[arg-type]

            def lives(node: str) -> bool:
                removed = self.nodes[node][3]
                return removed is None or t < removed

            size = sum(1 for u, v, tc in self.edges[layer] if tc <= t and lives(u) and lives(v))
            out[layer] = (union + copies, union, size,
                          copies if layer is not Layer.TARGET else int(union > 0))
        return out


@pytest.fixture(scope="module")
def reopened(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[MissionStore, Rows]]:
    """72,000 features (a parallel scan returns them out of order), then a frame that adds a
    target with a level and poses, one that prunes a level, one that prunes the new target
    (both with everything nested in them)."""
    from lsg_db import EdgeKind, Level, LevelEdge, Pose, PoseEdge, Target, TargetEdge, synthetic_lsg

    path = tmp_path_factory.mktemp("reopen") / "m"
    with synthetic_lsg(path, 4, features=150) as store:
        t = store.t_last
        with store.transaction(t=t + 1.0) as tx:
            tx.add(Target("extra", "car", (90, 0, 0.7), 0.9, 500, (64, 48)))
            tx.add(TargetEdge(store.agent, "extra", EdgeKind.SYMBOLIC))
            tx.add(Level("extra", 0, (90, 0, 0.7)))
            tx.add(LevelEdge("extra", "extra/Level-0", EdgeKind.SYMBOLIC))
            for i in range(2):
                tx.add(Pose("extra/Level-0", i, (88.0, float(i), 0.7, 0.0, 0.0, 0.0, 1.0)))
            tx.add(PoseEdge("extra/Level-0", "extra/Level-0/pose-0"))
            tx.add(PoseEdge("extra/Level-0/pose-0", "extra/Level-0/pose-1"))
        with store.transaction(t=t + 2.0) as tx:
            tx.prune("car-2/Level-1", reason="test")
        with store.transaction(t=t + 3.0) as tx:
            tx.prune("extra", reason="test")
    with MissionStore.open(path, read_only=True) as store:
        yield store, Rows(store)


@pytest.mark.slow
def test_every_id_is_found_at_its_row_in_insertion_order(
        reopened: tuple[MissionStore, Rows]) -> None:
    store, rows = reopened
    mirror = store._mirror
    assert len(mirror.where) == len(rows.nodes) > 72_000
    for table, by_offset in rows.offsets.items():
        ids = mirror.nodes[table].ids
        assert list(ids) == [i for _, i in by_offset], table  # the engine's insertion order
        for row, (_, node_id) in enumerate(by_offset):
            assert mirror.where[node_id] == (table, row)
    assert sorted(mirror.where) == sorted(rows.nodes)
    for missing in ("car-1/", "car-1/Level-0/pose-0/", "CAR-0", "", "car-0 ", "agent/x"):
        assert missing not in mirror.where
        assert mirror.where.get(missing) is None


@pytest.mark.slow
def test_stats_and_timeline_after_reopening_match_the_rows(
        reopened: tuple[MissionStore, Rows]) -> None:
    store, rows = reopened
    t_last = store.t_last
    built = max(r[2] for r in rows.nodes.values() if r[3] is None)
    instants = [0.0, built / 2, t_last - 2.0, t_last - 1.5, t_last - 1.0, t_last]
    for t in (*instants, None):
        expected = rows.stats(math.inf if t is None else t)
        view = store if t is None else store.at(t)
        got = {layer: (s.order, s.order_union, s.size, s.local_graphs)
               for layer, s in view.stats().items()}
        assert got == expected, t
    timeline = store.timeline().to_pylist()
    for r in timeline:
        if r["t"] in instants[2:]:
            order, union, size, _ = rows.stats(r["t"])[Layer(r["layer"])]
            assert (r["order"], r["order_union"], r["size"]) == (order, union, size), r


def _weak_hash(value: object) -> int:
    """A hash with many collisions: ids of one length share it."""
    return len(str(value)) % 5 - 2


@pytest.mark.parametrize("weak", [False, True])
def test_id_codes_against_a_dict(monkeypatch: pytest.MonkeyPatch, weak: bool) -> None:
    """Bulk extends, single sets (some replacing a code), folds of the tail, lookups of
    present and absent ids, iteration: the same as a dict, also when every id's hash
    collides with many others (the index must check the id, not only its hash)."""
    if weak:
        monkeypatch.setattr(mirror_columns, "hash", _weak_hash, raising=False)
    monkeypatch.setattr(mirror_columns.IdCodes, "TAIL_LIMIT", 40)
    rng = np.random.default_rng(3)
    names: list[str] = []  # the id of each code's row, for ``id_of``
    index = mirror_columns.IdCodes(lambda code: names[code])
    reference: dict[str, int] = {}

    made = iter(range(1 << 30))

    def new_id() -> str:  # unique: a random stem and a serial number
        return "".join(rng.choice(list("ab/-0"), size=int(rng.integers(1, 9)))) + f"#{next(made)}"

    folds = 0
    for step in range(100):
        tail = len(index._tail)
        if step % 4 == 0:
            ids = [new_id() for _ in range(int(rng.integers(1, 8)))]
            codes = np.arange(len(names), len(names) + len(ids), dtype=np.int64)
            names.extend(ids)
            index.extend(ids, codes)
            reference.update(zip(ids, codes.tolist(), strict=True))
        else:
            node_id = new_id()
            names.append(node_id)
            index[node_id] = reference[node_id] = len(names) - 1
            if reference and rng.random() < 0.3:  # a new code for a present id
                again = str(rng.choice(sorted(reference)))
                names.append(again)
                index[again] = reference[again] = len(names) - 1
            folds += len(index._tail) < tail
        probes = [*rng.choice(sorted(reference), size=50).tolist(), "", "zz", "a#", "#1"]
        for probe in probes:
            assert index.get(probe) == reference.get(probe), (step, probe)
            assert (probe in index) == (probe in reference)
        assert len(index) == len(reference)
        assert sorted(index) == sorted(reference)
    assert folds >= 1  # the tail was folded into the arrays (and probed after)
    with pytest.raises(KeyError):
        index["not an id"]


def test_ids_committed_after_a_reopen_are_found(tmp_path: Path) -> None:
    """Ids added one frame at a time after the bulk rebuild (the index's small dict) and
    those of the rebuild are all found at the rows the engine's insertion order gives them."""
    from lsg_db import EdgeKind, Feature, FeatureEdge, Pose, PoseEdge, synthetic_lsg

    synthetic_lsg(tmp_path / "m", 2).close()
    with MissionStore.open(tmp_path / "m") as store:
        level = "car-1/Level-2"
        for i in range(40, 45):
            with store.transaction(t=store.t_last + 1.0) as tx:
                pose = tx.add(Pose(level, i, (float(i), 3.0, 0.7, 0.0, 0.0, 0.0, 1.0)))
                tx.add(PoseEdge(f"{level}/pose-{i - 1}", pose))
                feature = tx.add(Feature(pose, f"bolt-{i}", "bolt", (1.0, 1.0, 0.5), 0.9, 90))
                tx.add(FeatureEdge(pose, feature, EdgeKind.SYMBOLIC))
        rows = Rows(store)
        mirror = store._mirror
        assert len(mirror.where) == len(rows.nodes)
        for table, by_offset in rows.offsets.items():
            for row, (_, node_id) in enumerate(by_offset):
                assert mirror.where[node_id] == (table, row)
        assert store.local_graph(Layer.POSE, level).children[-5:] == tuple(
            f"{level}/pose-{i}" for i in range(40, 45))
