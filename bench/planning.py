"""Planning benchmark: the hierarchical planner (HP) against flat planners and the volumetric
baseline (VP), all in one run.

1. The paper's field queries on the two-car LSG: HP time, length and |E|/|N| per layer (Table I;
   the paper measured 0.049–0.059 ms on the Target layer, 0.12–0.20 ms on Pose graphs of 24–47
   nodes, on a Jetson Orin).
2. Synthetic LSGs of 10, 100 and 1,000 targets (3 levels × 40 poses × 6 features each): HP
   end-to-end (parse + resolve the operator statement ``visit <feature> in Level-1 of car-B``,
   then plan from a view pose of car-A) on random queries, against
   flat Dijkstra over the whole union graph in scipy and networkx and the engine's own
   ``WSHORTEST`` Cypher, on the same queries.
3. HP against VP on an occupancy map of the same scene (car-sized boxes at the targets, LiDAR-like
   scans from their view poses): time (map building counted) and path length.

Prints one JSON document, then tables. ``--sizes 10,100`` for a quicker run.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import dsl
from lsg_db import Layer, MissionStore, build_two_car_example, synthetic_lsg
from planner import (
    Terminal,
    localise,
    occupancy_from_octomap,
    occupancy_from_scans,
    plan_route,
    plan_volumetric,
)

PAPER_TABLE_I = {  # ms / m / |E|/|N| per layer, from the paper (Jetson Orin, field run)
    "Target-D-car-0": {"target": None, "level": None, "pose": (0.178, 12.541, "23/24")},
    "Return to Base": {"target": (0.0486, 9.798, "3/3"), "pose": (0.120, 12.541, "22/23")},
    "Visit front-bumper-1 in Level-0 of car-1": {"target": (0.05302, 9.798, "3/3"),
                                                 "pose": (0.2018, 19.499, "45/47*")},
    "Visit front-right-door-1 in Level-0 of car-0": {"target": (0.0542, 9.798, "3/3"),
                                                     "pose": (0.1602, 13.14, "23/24")},
    "Visit tailgate-1 in Level-0 of car-1": {"target": (0.0593, 9.798, "3/3"),
                                             "pose": (0.1754, 12.579, "45/47*")},
}


def pct(samples: list[float]) -> dict[str, float]:
    s = sorted(samples)
    return {"p50": statistics.median(s), "p99": s[min(len(s) - 1, round(0.99 * (len(s) - 1)))],
            "n": len(s)}


def feature_pose(store: MissionStore, target: str, label: str) -> str:
    for pose in store.local_graph(Layer.POSE, f"{target}/Level-0").children:
        if label in store.local_graph(Layer.FEATURE, pose).labels:
            return pose
    raise KeyError(label)


def time_route(view: Any, start: Any, terminal: Terminal, repeats: int, **kw: Any) -> tuple[
        Any, dict[str, dict[str, float]]]:
    per_layer: dict[str, list[float]] = {}
    total: list[float] = []
    route = None
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        route = plan_route(view, start, terminal, **kw)
        total.append((time.perf_counter_ns() - t0) / 1e6)
        for layer, row in route.by_layer().items():
            per_layer.setdefault(layer.value, []).append(row["time_ms"])
    assert route is not None
    out = {layer: pct(v) for layer, v in per_layer.items()}
    out["end_to_end"] = pct(total)
    return route, out


# ---------------------------------------------------------------------------- 1. Table I
def table_one(root: Path, repeats: int) -> list[dict[str, Any]]:
    store = build_two_car_example(root / "two-car", images=False)
    rows = []
    try:
        t175 = store.at(175.0)
        g1 = store.local_graph(Layer.POSE, "car-1/Level-0")
        queries = [("Target-D-car-0", t175, g1.pose_of(g1.ids[-1]), Terminal("car-0"))]
        g0 = store.local_graph(Layer.POSE, "car-0/Level-0")
        robot = g0.pose_of(g0.ids[-1])
        for name, target, part in (
            ("Return to Base", None, None),
            ("Visit front-bumper-1 in Level-0 of car-1", "car-1", "front-bumper-1"),
            ("Visit front-right-door-1 in Level-0 of car-0", "car-0", "front-right-door-1"),
            ("Visit tailgate-1 in Level-0 of car-1", "car-1", "tailgate-1"),
        ):
            terminal = Terminal.base() if target is None else Terminal(
                target, f"{target}/Level-0", feature_pose(store, target, part))
            queries.append((name, store, robot, terminal))
            robot = plan_route(store, robot, terminal).waypoints[-1]
        for name, view, start, terminal in queries:
            route, times = time_route(view, start, terminal, repeats)
            layers = {layer.value: {"time_ms": times[layer.value]["p50"],
                                    "length": row["length"],
                                    "edges_nodes": f"{int(row['edges'])}/{int(row['order'])}"
                                    + ("*" if row["graphs"] > 1 else "")}
                      for layer, row in route.by_layer().items()}
            rows.append({"query": name, "layers": layers, "paper": PAPER_TABLE_I[name],
                         "end_to_end_ms": times["end_to_end"]})
    finally:
        store.close()
    return rows


# ---------------------------------------------------------------------------- 2. flat planners
def union_graph(store: MissionStore) -> tuple[list[str], dict[str, int], Any]:
    """Every node and edge of the LSG in one graph; symbolic edges weighted by the straight
    distance of their ends (the flat planners need a length on every edge)."""
    from scipy import sparse

    ids: list[str] = []
    pos = []
    for table in ("Agent", "Target", "Level", "Pose", "Feature"):
        data = store.query(f"MATCH (n:{table}) WHERE n.t_removed IS NULL "
                           f"RETURN n.id AS id, n.position AS p")
        ids += data.column("id").to_pylist()
        pos.append(np.asarray(data.column("p").combine_chunks().flatten()).reshape(-1, 3))
    index = {n: i for i, n in enumerate(ids)}
    xyz = np.concatenate(pos)
    us, vs, ws = [], [], []
    for layer in Layer:
        data = store.query(f"MATCH (a)-[e:{layer.edge_table}]->(b) RETURN a.id AS u, b.id AS v, "
                           f"e.weight AS w")
        u = np.array([index[x] for x in data.column("u").to_pylist()])
        v = np.array([index[x] for x in data.column("v").to_pylist()])
        w = np.array(data.column("w").to_numpy(zero_copy_only=False), dtype=float)
        missing = np.isnan(w)
        w[missing] = np.linalg.norm(xyz[u[missing]] - xyz[v[missing]], axis=1)
        us.append(u)
        vs.append(v)
        ws.append(np.maximum(w, 1e-9))
    u, v, w = np.concatenate(us), np.concatenate(vs), np.concatenate(ws)
    n = len(ids)
    csr = sparse.csr_matrix((np.concatenate([w, w]), (np.concatenate([u, v]),
                                                      np.concatenate([v, u]))), shape=(n, n))
    return ids, index, csr


def flat_planners(store: MissionStore, queries: list[tuple[Any, Terminal, str]], root: Path,
                  engine: str, slow_queries: int) -> dict[str, Any]:
    import networkx as nx
    import pyarrow as pa
    from scipy.sparse import csgraph

    t0 = time.perf_counter()
    ids, index, csr = union_graph(store)
    build_scipy = time.perf_counter() - t0
    out: dict[str, Any] = {"union_nodes": len(ids), "union_edges": csr.nnz // 2,
                           "scipy_build_s": build_scipy}
    scipy_ms, lengths = [], []
    for _start, terminal, start_id in queries:
        s, g = index[start_id], index[terminal.pose]
        t0 = time.perf_counter_ns()
        dist = csgraph.dijkstra(csr, indices=s, min_only=True)
        scipy_ms.append((time.perf_counter_ns() - t0) / 1e6)
        lengths.append(float(dist[g]))
    out["scipy_ms"] = pct(scipy_ms)
    t0 = time.perf_counter()
    coo = csr.tocoo()
    graph = nx.Graph()
    keep = coo.row < coo.col
    graph.add_weighted_edges_from(zip(coo.row[keep].tolist(), coo.col[keep].tolist(),
                                      coo.data[keep].tolist(), strict=True))
    out["networkx_build_s"] = time.perf_counter() - t0
    nx_ms = []
    for _start, terminal, start_id in queries[:slow_queries]:
        t0 = time.perf_counter_ns()
        nx.bidirectional_dijkstra(graph, index[start_id], index[terminal.pose])
        nx_ms.append((time.perf_counter_ns() - t0) / 1e6)
    out["networkx_ms"] = pct(nx_ms)
    del graph
    # the engine's WSHORTEST over the same union graph, loaded as one node and one rel table
    import importlib

    eng = importlib.import_module(engine)
    db = eng.Database(str(root / f"flat-{len(ids)}.db"), buffer_pool_size=1 << 30,
                      max_db_size=1 << 35, max_num_threads=2)
    conn = eng.Connection(db)
    conn.set_query_timeout(120_000)
    conn.execute("CREATE NODE TABLE N(id STRING PRIMARY KEY)")
    conn.execute("CREATE REL TABLE E(FROM N TO N, weight DOUBLE)")
    conn.execute("COPY N FROM $t", {"t": pa.table({"id": ids})})
    conn.execute("COPY E FROM $t", {"t": pa.table({
        "from": pa.array([ids[i] for i in coo.row[keep]]),
        "to": pa.array([ids[i] for i in coo.col[keep]]),
        "weight": pa.array(coo.data[keep])})})
    conn.execute("CALL var_length_extend_max_depth=100000")
    cypher_ms, cypher_len = [], []
    for _start, terminal, start_id in queries[:slow_queries]:
        t0 = time.perf_counter_ns()
        rows = conn.execute(
            "MATCH p = (a:N {id: $s})-[e:E* WSHORTEST(weight)]-(b:N {id: $t}) RETURN cost(e)",
            {"s": start_id, "t": terminal.pose}).get_all()
        cypher_ms.append((time.perf_counter_ns() - t0) / 1e6)
        cypher_len.append(rows[0][0])
    conn.close()
    db.close()
    out["wshortest_ms"] = pct(cypher_ms)
    out["flat_lengths"] = lengths
    out["wshortest_agrees_with_scipy"] = bool(np.allclose(cypher_len, lengths[:len(cypher_len)]))
    return out


def synthetic(root: Path, n: int, n_queries: int, slow_queries: int, engine: str,
              seed: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    store = synthetic_lsg(root / f"synthetic-{n}", n, engine=engine)
    build_s = time.perf_counter() - t0
    try:
        rng = random.Random(seed)
        queries = []
        texts: list[str] = []  # the same goals as operator statements, for end-to-end times
        for _ in range(n_queries):
            a, b = rng.sample(range(n), 2) if n > 1 else (0, 0)
            start_id = f"car-{a}/Level-2/pose-{rng.randrange(40)}"
            start = store.local_graph(Layer.POSE, f"car-{a}/Level-2").pose_of(start_id)
            goal_level = f"car-{b}/Level-1"
            terminal = Terminal(f"car-{b}", goal_level, f"{goal_level}/pose-{rng.randrange(40)}")
            queries.append((start, terminal, start_id))
            feature = store.local_graph(Layer.FEATURE, terminal.pose).labels[1]
            texts.append(f"visit {feature} in Level-1 of car-{b}")
        localise(store, queries[0][0])  # builds the pose index once (reported apart)
        warm = [plan_route(store, s, t) for s, t, _ in queries]  # first touches build graphs
        resolver = dsl.Resolver(store)
        for text, (_, terminal, _) in zip(texts, queries, strict=True):  # warm, and check
            assert resolver.resolve(dsl.parse(text)).pose == terminal.pose  # type: ignore[arg-type]
        hp_ms, hp_plan_ms, hp_lazy_ms, segments, per_segment = [], [], [], [], []
        for text, (start, _, _), route in zip(texts, queries, warm, strict=True):
            t0 = time.perf_counter_ns()
            goal = resolver.resolve(dsl.parse(text))  # type: ignore[arg-type]
            route = plan_route(store, start, goal)  # the resolver's Terminal is the planner's
            hp_ms.append((time.perf_counter_ns() - t0) / 1e6)
            t0 = time.perf_counter_ns()
            plan_route(store, start, goal)
            hp_plan_ms.append((time.perf_counter_ns() - t0) / 1e6)
            t0 = time.perf_counter_ns()
            plan_route(store, start, resolver.resolve(dsl.parse(text)),  # type: ignore[arg-type]
                       expand_landmarks=False)
            hp_lazy_ms.append((time.perf_counter_ns() - t0) / 1e6)
            segments.append(len(route.segments))
            per_segment += [s.time_ms * 1e3 for s in route.segments]
        flat = flat_planners(store, queries, root, engine, slow_queries)
        hp_lengths = [r.length for r in warm]
        best_flat = min(flat["scipy_ms"]["p50"], flat["networkx_ms"]["p50"],
                        flat["wshortest_ms"]["p50"])
        return {
            "targets": n, "nodes": flat["union_nodes"], "build_s": build_s,
            "hp_ms": pct(hp_ms), "hp_plan_only_ms": pct(hp_plan_ms),
            "hp_lazy_ms": pct(hp_lazy_ms),
            "hp_segment_us": pct(per_segment), "segments_per_route": statistics.mean(segments),
            **{k: v for k, v in flat.items() if k != "flat_lengths"},
            "hp_over_flat_length": statistics.median(
                h / f for h, f in zip(hp_lengths, flat["flat_lengths"], strict=True) if f > 0),
            "speedup_vs_best_flat": best_flat / statistics.median(hp_ms),
            "speedup_lazy_vs_best_flat": best_flat / statistics.median(hp_lazy_ms),
        }
    finally:
        store.close()


# ---------------------------------------------------------------------------- 3. HP vs VP
def raycast_boxes(origin: np.ndarray, boxes: np.ndarray, *, channels: int = 16,
                  step_deg: float = 1.0, max_range: float = 30.0) -> np.ndarray:
    """VLP-16-like returns from axis-aligned boxes (rows lo_x, lo_y, lo_z, hi_x, hi_y, hi_z)
    and the ground plane z = 0."""
    az = np.radians(np.arange(0, 360, step_deg))
    el = np.radians(np.linspace(-15, 15, channels))
    a, e = np.meshgrid(az, el)
    d = np.column_stack([(np.cos(e) * np.cos(a)).ravel(), (np.cos(e) * np.sin(a)).ravel(),
                         np.sin(e).ravel()])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (boxes[None, :, :3] - origin) * inv[:, None, :]
        t2 = (boxes[None, :, 3:] - origin) * inv[:, None, :]
        near = np.nanmax(np.minimum(t1, t2), axis=2)
        far = np.nanmin(np.maximum(t1, t2), axis=2)
        hit = (far >= np.maximum(near, 0)) & (near > 0)
        t_box = np.where(hit, near, np.inf).min(axis=1)
        t_ground = np.where(d[:, 2] < 0, -origin[2] / d[:, 2], np.inf)
    t = np.minimum(t_box, t_ground)
    ok = t <= max_range
    return origin + d[ok] * t[ok, None]


def hp_vs_vp(root: Path, n: int, engine: str, n_queries: int, seed: int) -> dict[str, Any]:
    store = synthetic_lsg(root / f"vp-{n}", n, engine=engine)
    try:
        targets = store.local_graph(Layer.TARGET)
        centres = targets.positions[1:]
        half = np.array([2.3, 0.9, 0.75])
        boxes = np.column_stack([centres - half, centres + half])
        boxes[:, 2], boxes[:, 5] = 0.0, 1.5
        scans = []
        for target in targets.children:
            poses = store.local_graph(Layer.POSE, f"{target}/Level-0")
            for k in range(1, poses.order, 5):
                origin = poses.positions[k].copy()
                scans.append((origin, raycast_boxes(origin, boxes)))
        octo = occupancy_from_octomap(scans)  # the paper's map; numpy carving for comparison
        numpy_grid = occupancy_from_scans(scans)
        grid = octo
        rng = random.Random(seed)
        rows = []
        for _ in range(n_queries):
            a, b = rng.sample(range(n), 2)
            start_id = f"car-{a}/Level-0/pose-{rng.randrange(40)}"
            start = store.local_graph(Layer.POSE, f"car-{a}/Level-0").pose_of(start_id)
            goal = f"car-{b}/Level-0/pose-{rng.randrange(40)}"
            terminal = Terminal(f"car-{b}", f"car-{b}/Level-0", goal)
            plan_route(store, start, terminal)  # warm
            t0 = time.perf_counter_ns()
            route = plan_route(store, start, terminal)
            hp_s = (time.perf_counter_ns() - t0) / 1e9
            path = plan_volumetric(grid, start[:3], route.waypoints[-1][:3])
            numpy_path = plan_volumetric(numpy_grid, start[:3], route.waypoints[-1][:3])
            hp_len = float(np.linalg.norm(np.diff(np.vstack([start[:3], route.waypoints[:, :3]]),
                                                  axis=0), axis=1).sum())
            rows.append({"hp_s": hp_s, "vp_total_s": path.total_s, "vp_search_s": path.search_s,
                         "vp_map_s": path.map_s, "hp_length": hp_len, "vp_length": path.length,
                         "vp_numpy_total_s": numpy_path.total_s,
                         "vp_numpy_length": numpy_path.length})
        return {
            "targets": n, "scans": len(scans), "voxels": int(np.prod(grid.shape)),
            "map_numpy_s": numpy_grid.build_s, "map_octomap_s": octo.build_s,
            "occupied_voxels": {"octomap": int((octo.state == 2).sum()),
                                "numpy": int((numpy_grid.state == 2).sum())},
            "free_voxels": {"octomap": int((octo.state == 1).sum()),
                            "numpy": int((numpy_grid.state == 1).sum())},
            "hp_ms": pct([r["hp_s"] * 1e3 for r in rows]),
            "vp_total_ms": pct([r["vp_total_s"] * 1e3 for r in rows]),
            "vp_search_ms": pct([r["vp_search_s"] * 1e3 for r in rows]),
            "speedup_with_map": statistics.median(r["vp_total_s"] / r["hp_s"] for r in rows),
            "speedup_search_only": statistics.median(r["vp_search_s"] / r["hp_s"] for r in rows),
            "vp_over_hp_length": statistics.median(r["vp_length"] / r["hp_length"] for r in rows),
            "vp_numpy_total_ms": pct([r["vp_numpy_total_s"] * 1e3 for r in rows]),
            "vp_numpy_over_hp_length": statistics.median(
                r["vp_numpy_length"] / r["hp_length"] for r in rows),
        }
    finally:
        store.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10,100,1000")
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--slow-queries", type=int, default=10,
                        help="queries for networkx and WSHORTEST (slow at scale)")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--vp-targets", type=int, default=10)
    parser.add_argument("--engine", default="ladybug")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="lsg-bench-planning-") as tmp:
        root = Path(tmp)
        result = {
            "benchmark": "planning", "engine": args.engine,
            "table_one": table_one(root, args.repeats),
            "synthetic": [synthetic(root, int(n), args.queries, args.slow_queries, args.engine,
                                    args.seed) for n in args.sizes.split(",")],
            "hp_vs_vp": hp_vs_vp(root, args.vp_targets, args.engine, 10, args.seed),
        }
    print(json.dumps(result, indent=2))
    print_tables(result)
    return 0


def print_tables(result: dict[str, Any]) -> None:
    print("\nTable I on the two-car LSG (HP here; paper on a Jetson Orin in brackets)")
    print(f"{'query':<46} | {'Target ms':>10} {'m':>7} {'E/N':>6} | {'Pose ms':>8} {'m':>7} "
          f"{'E/N':>7} | {'paper target ms':>15} {'paper pose ms':>13}")
    for row in result["table_one"]:
        t = row["layers"].get("target")
        p = row["layers"].get("pose")
        pt, pp = row["paper"].get("target"), row["paper"].get("pose")

        def cell(x: dict[str, Any] | None) -> str:
            return (f"{x['time_ms']:10.4f} {x['length']:7.3f} {x['edges_nodes']:>6}" if x
                    else f"{'Nil':>10} {'Nil':>7} {'-':>6}")

        print(f"{row['query']:<46} | {cell(t)} | "
              + (f"{p['time_ms']:8.4f} {p['length']:7.3f} {p['edges_nodes']:>7}" if p
                 else f"{'Nil':>8} {'Nil':>7} {'-':>7}")
              + f" | {pt[0] if pt else 'Nil':>15} {pp[0] if pp else 'Nil':>13}")
    print("\nSynthetic LSGs: HP end-to-end (parse + resolve + plan) vs flat planners over the "
          "union graph (ms, p50 / p99)")
    print(f"{'targets':>7} {'nodes':>9} | {'HP':>15} {'HP plan only':>15} {'HP lazy':>15} "
          f"{'HP/segment µs':>13} | "
          f"{'scipy':>15} {'networkx':>15} {'WSHORTEST':>17} | {'x best flat':>11} "
          f"{'x lazy':>8}")
    def pp(r: dict[str, Any], k: str) -> str:
        return f"{r[k]['p50']:7.3f}/{r[k]['p99']:7.3f}"

    for r in result["synthetic"]:
        print(f"{r['targets']:>7} {r['nodes']:>9} | {pp(r, 'hp_ms')} {pp(r, 'hp_plan_only_ms')} "
              f"{pp(r, 'hp_lazy_ms')} "
              f"{r['hp_segment_us']['p50']:13.1f} | {pp(r, 'scipy_ms')} {pp(r, 'networkx_ms')} "
              f"{r['wshortest_ms']['p50']:8.1f}/{r['wshortest_ms']['p99']:8.1f} | "
              f"{r['speedup_vs_best_flat']:11.0f} {r['speedup_lazy_vs_best_flat']:8.0f}")
    v = result["hp_vs_vp"]
    print(f"\nHP vs VP on a {v['targets']}-target scene ({v['voxels']:,} voxels of 0.8 m, "
          f"{v['scans']} scans): map numpy {v['map_numpy_s']:.2f} s, OctoMap "
          f"{v['map_octomap_s']:.2f} s; occupied voxels numpy {v['occupied_voxels']['numpy']:,}, "
          f"OctoMap {v['occupied_voxels']['octomap']:,} (its probabilistic fusion frees "
          f"voxels that grazing rays cross)")
    print(f"  HP {v['hp_ms']['p50']:.3f} ms | VP {v['vp_total_ms']['p50']:.0f} ms with map, "
          f"{v['vp_search_ms']['p50']:.0f} ms search only | x{v['speedup_with_map']:.0f} with map,"
          f" x{v['speedup_search_only']:.0f} search only | VP/HP length "
          f"{v['vp_over_hp_length']:.2f} (numpy map: {v['vp_numpy_over_hp_length']:.2f})")


if __name__ == "__main__":
    sys.exit(main())
