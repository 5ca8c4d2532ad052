"""Properties of the construction rules over random missions (hypothesis).

A mission is a few exploration phases: a frame of random detections, the prune, and, sometimes,
the inspection of the best-ranked candidate with a ring of view poses. After every prune: no two
live detected targets are within ``d_valid``, none lies in an inspected polygon, inspected targets
are untouched, and nothing was ever deleted. One store per example (~20 ms to create).
"""

from __future__ import annotations

import itertools
import math
import tempfile
from pathlib import Path

import numpy as np
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lsg_db import Detection, LSGConstructor, MissionStore, Status
from lsg_db.construction import points_in_polygons, polygon_geometry, suppress_neighbours

TABLES = ("Agent", "Target", "Level", "Pose", "Feature")
D_VALID = 5.0

# integer coordinates make exact d_valid distances (5-0, 3-4-5) common
coord = st.one_of(st.integers(0, 24).map(float),
                  st.floats(0, 24, allow_nan=False, allow_infinity=False))
#: offsets of a detection from an earlier one: exactly d_valid, or just inside / outside it
OFFSETS = [(5.0, 0.0, 0.0), (0.0, -5.0, 0.0), (3.0, 4.0, 0.0), (-4.0, 3.0, 0.0), (0.0, 0.0, 5.0),
           (4.999999, 0.0, 0.0), (5.000001, 0.0, 0.0), (1.0, 1.0, 0.0)]


@st.composite
def frames(draw: st.DrawFn) -> list[Detection]:
    dets: list[Detection] = []
    for _ in range(draw(st.integers(0, 8))):
        if len(dets) > 0 and draw(st.booleans()):
            base = np.asarray(draw(st.sampled_from(dets)).position)
            position = tuple(base + np.asarray(draw(st.sampled_from(OFFSETS))))
        else:
            position = (draw(coord), draw(coord), draw(st.sampled_from([0.0, 0.0, 0.75])))
        dets.append(Detection(
            draw(st.sampled_from(["car", "truck"])), position,
            draw(st.one_of(st.sampled_from([0.3, 0.5, 0.9]), st.floats(0, 1))),  # ties common
            draw(st.one_of(st.sampled_from([100, 1000]), st.integers(0, 64 * 48))),
            (64, 48),
        ))
    return dets


phases = st.tuples(
    frames(),
    st.booleans(),  # inspect the best candidate afterwards
    st.floats(0.5, 9.0),  # radius of its ring of view poses (large ones cover other targets)
    st.integers(3, 7),  # view poses
)


def node_rows(store: MissionStore) -> dict[str, dict[str, object]]:
    out: dict[str, dict[str, object]] = {}
    for table in TABLES:
        for row in store.query(f"MATCH (n:{table}) RETURN n.*").to_pylist():
            props = {k.removeprefix("n."): v for k, v in row.items()}
            out[str(props["id"])] = props
    return out


def check_after_prune(store: MissionStore, before: dict[str, dict[str, object]]) -> None:
    after = node_rows(store)
    # nothing is deleted; only t_removed / status / reason of pruned targets change
    assert before.keys() <= after.keys()
    for node_id, old in before.items():
        new = after[node_id]
        if old.get("status") == Status.INSPECTED.value:
            assert new == old  # pruning never changes inspected targets
        elif new["t_removed"] == old["t_removed"]:
            assert new == old
        else:
            assert old["t_removed"] is None and new["removed_reason"]
    live = [r for r in after.values() if r.get("status") == Status.DETECTED.value]
    pts = np.array([r["position"] for r in live], dtype=float).reshape(-1, 3)
    for i, j in itertools.combinations(range(len(pts)), 2):
        assert math.dist(pts[i], pts[j]) > D_VALID, (live[i]["id"], live[j]["id"])
    polygons = [polygon_geometry(list(zip(r["polygon_x"], r["polygon_y"], strict=True)))  # type: ignore[arg-type]
                for r in after.values() if r.get("status") == Status.INSPECTED.value]
    if polygons and len(pts):
        assert not points_in_polygons(polygons, pts).any()
        assert not shapely.intersects_xy(shapely.union_all(polygons), pts[:, 0], pts[:, 1]).any()


def prune_and_check(c: LSGConstructor, t: float) -> None:
    store = c.store
    before = node_rows(store)
    decisions = c.prune(t)
    check_after_prune(store, before)
    assert {d.target for d in decisions} == set(store.targets(Status.PRUNED)) - {
        node_id for node_id, r in before.items() if r.get("status") == "pruned"}


def run_mission(store: MissionStore, mission: list[tuple[list[Detection], bool, float, int]]
                ) -> None:
    c = LSGConstructor(store, d_valid=D_VALID)
    t = 1.0
    counts = {table: 1 if table == "Agent" else 0 for table in TABLES}
    for frame, inspect, radius, n_poses in mission:
        reg = c.register_detections(t, frame)
        assert len(reg.targets) == len(frame)
        t += 1
        prune_and_check(c, t)
        ranked = c.rank((0.0, 0.0, 0.0), t=t)
        assert [r.utility for r in ranked] == sorted((r.utility for r in ranked), reverse=True)
        if inspect and ranked:
            target = ranked[0].target
            x, y, _ = store.node(target).properties["position"]
            t += 1
            c.start_inspection(t, target)
            c.open_level(t, 0.7)
            for k in range(n_poses):
                a = 2 * math.pi * k / n_poses + 0.3
                t += 1
                c.add_view_pose(t, (x + radius * math.cos(a), y + radius * math.sin(a), 0.7,
                                    0.0, 0.0, 0.0, 1.0))
            t += 1
            done = c.finish_inspection(t)
            assert shapely.intersects_xy(shapely.Polygon(done.polygon), x, y)
        t += 1
        now = {table: store.query(f"MATCH (n:{table}) RETURN count(n) AS n").to_pylist()[0]["n"]
               for table in TABLES}
        assert all(now[table] >= counts[table] for table in TABLES)  # counts only grow
        counts = now
    prune_and_check(c, t + 1)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(phases, min_size=1, max_size=4))
def test_prune_invariants_over_random_missions(
        mission: list[tuple[list[Detection], bool, float, int]]) -> None:
    with tempfile.TemporaryDirectory() as tmp, MissionStore.create(Path(tmp) / "m") as store:
        run_mission(store, mission)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(coord, coord, st.sampled_from([0.0, 3.0])), max_size=25),
       st.randoms(use_true_random=False), st.sampled_from([2.5, 5.0]))
def test_suppression_keeps_a_spread_set(points: list[tuple[float, float, float]],
                                        rnd: object, radius: float) -> None:
    order = list(range(len(points)))
    rnd.shuffle(order)  # type: ignore[attr-defined]
    by, dist = suppress_neighbours(points, order, radius)
    rank = {node: r for r, node in enumerate(order)}
    kept = [i for i in range(len(points)) if by[i] < 0]
    for i, j in itertools.combinations(kept, 2):
        assert math.dist(points[i], points[j]) > radius
    for i in range(len(points)):
        if by[i] >= 0:  # suppressed by a better node that is kept, within the radius
            assert by[i] in kept and rank[int(by[i])] < rank[i]
            assert dist[i] == math.dist(points[i], points[int(by[i])]) <= radius
