"""Planning benchmark: the hierarchical planner (HP) against flat planners and the volumetric
baseline (VP), all in one run, each with three figures:

- **first**: the first query after opening (HP: a fresh process opens the mission and answers
  one question; the query grammar, loaded once per process and not per mission, is loaded
  before the open and reported apart, with the first question that loads it itself; flat
  planners and VP: the first query after their graph or map is built, the build reported
  apart);
- **cold**: a new start/goal pair each time (a user asks a new question each time); caches that
  earlier, different questions filled are kept, as in a session;
- **warm**: the same query again (median of three repeats right after its cold run).

HP's cold set is asked right after its first question (an early session, where most questions
still touch local graphs for the first time); ``cold_settled`` is the same kind of new questions
after ``--settle`` other ones (a session that has seen most local graphs). The flat planners
and VP keep nothing between questions, so their cold figure is their settled one.

1. The paper's field queries on the two-car LSG: HP time, length and |E|/|N| per layer (Table I;
   the paper measured 0.049–0.059 ms on the Target layer, 0.12–0.20 ms on Pose graphs of 24–47
   nodes, on a Jetson Orin).
2. Synthetic LSGs of 10, 100 and 1,000 targets (3 levels × 40 poses × 6 features each): HP
   end to end (parse + resolve the operator statement ``visit <feature> in Level-1 of car-B``,
   then plan from a view pose of car-A), against flat planners solving the same problem on the
   same queries: pose-level routing over the union of the Level and Pose graphs, with each
   level node split so that a pose graph's parent is a place to change levels, never a
   shortcut (as in HP), and HP's hand-overs between targets that share a traversal edge (the
   exit pose nearest the next target, the entry pose nearest that exit) as straight edges.
   Flat planners: scipy's C Dijkstra goal-bounded (a cost limit from the straight-line
   distance, doubled until the goal is settled), networkx ``astar_path`` with the straight-line
   heuristic, and the engine's ``WSHORTEST`` (on the first ``--slow-queries`` of the set).
3. HP against VP on an occupancy map of the same scene (car-sized boxes at the targets,
   LiDAR-like scans from their view poses): the map, cost field and graph built once (reported
   apart), then a goal-directed search per query, as D*+ keeps its map.

Speed-ups are quoted from cold p50s. Prints one JSON document, then tables. ``--sizes 10,100``
for a quicker run; synthetic missions are cached in ``--cache`` (built once, ~30 s at 1,000).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

import dsl
from lsg_db import EdgeKind, Layer, LSGError, MissionStore, build_two_car_example, synthetic_lsg
from planner import (
    Route,
    Terminal,
    occupancy_from_octomap,
    occupancy_from_scans,
    plan_route,
    plan_volumetric,
    volumetric_map,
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


def pct(samples: list[float]) -> dict[str, Any]:
    """p50, p99 and count; None for the percentiles of no samples (a set of one query has a
    first figure and no cold one)."""
    s = sorted(samples)
    if not s:
        return {"p50": None, "p99": None, "n": 0}
    return {"p50": statistics.median(s), "p99": s[min(len(s) - 1, round(0.99 * (len(s) - 1)))],
            "n": len(s)}


def num(x: float | None, spec: str) -> str:
    """``x`` formatted, or "-" padded to the width of ``spec`` when there is none."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-".rjust(int(spec.split(".")[0] or 0))
    return format(x, spec)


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


# ---------------------------------------------------------------------------- 2. synthetic LSGs
Query = dict[str, Any]  # start (pose id), goal (pose id), text (the operator's statement)


def cached_synthetic(cache: Path, n: int, engine: str) -> tuple[Path, float | None]:
    """The synthetic mission of ``n`` targets under ``cache`` (built once; build seconds or
    None when it was cached)."""
    path = cache / f"synthetic-{engine}-{n}"
    marker = path / "bench-complete"
    if marker.exists():
        return path, None
    if path.exists():
        shutil.rmtree(path)
    cache.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    synthetic_lsg(path, n, engine=engine).close()
    marker.write_text("ok")
    return path, time.perf_counter() - t0


def make_queries(store: MissionStore, n: int, count: int, seed: int) -> list[Query]:
    """``count`` distinct (start pose, goal pose) pairs between two different targets: the
    robot at a Level-2 view pose of car-A, the goal a feature in Level-1 of car-B."""
    rng = random.Random(seed)
    seen: set[tuple[str, str]] = set()
    out: list[Query] = []
    while len(out) < count:
        a, b = rng.sample(range(n), 2)
        start = f"car-{a}/Level-2/pose-{rng.randrange(40)}"
        goal = f"car-{b}/Level-1/pose-{rng.randrange(40)}"
        if (start, goal) in seen:
            continue
        seen.add((start, goal))
        feature = store.local_graph(Layer.FEATURE, goal).labels[1]
        out.append({"start": start, "goal": goal, "text": f"visit {feature} in Level-1 of car-{b}"})
    return out


def start_pose(view: Any, pose_id: str) -> list[float]:
    level = pose_id.rsplit("/", 1)[0]
    return [float(x) for x in view.local_graph(Layer.POSE, level).pose_of(pose_id)]


def hp_query(store: MissionStore, query: Query) -> tuple[Route, dict[str, float]]:
    """One HP question end to end, with its stage times (ms)."""
    robot = start_pose(store, query["start"])  # where the robot is: not part of the question
    # wall and CPU time per stage (the CPU clock is a system call here, ~4 us a read: the wall
    # figures include those reads)
    c0, t0 = time.process_time_ns(), time.perf_counter_ns()
    statement = dsl.parse(query["text"])
    c1, t1 = time.process_time_ns(), time.perf_counter_ns()
    goal = dsl.Resolver(store).resolve(statement)  # type: ignore[arg-type]
    c2, t2 = time.process_time_ns(), time.perf_counter_ns()
    route = plan_route(store, robot, goal)
    t3, c3 = time.perf_counter_ns(), time.process_time_ns()
    if goal.pose != query["goal"]:
        raise AssertionError(f"{query['text']!r} resolved to {goal.pose}, not {query['goal']}")
    return route, {"total": (t3 - t0) / 1e6, "parse": (t1 - t0) / 1e6,
                   "resolve": (t2 - t1) / 1e6, "plan": (t3 - t2) / 1e6,
                   "cpu_total": (c3 - c0) / 1e6, "cpu_parse": (c1 - c0) / 1e6,
                   "cpu_resolve": (c2 - c1) / 1e6, "cpu_plan": (c3 - c2) / 1e6}


def first_child(path: Path, query: Query, *, grammar_first: bool) -> dict[str, Any]:
    """Run in a fresh process: open the mission, answer one question (stage times).

    The query grammar is loaded once per process (lark, from its cache file), not per mission:
    with ``grammar_first`` it is loaded before the mission is opened (a warm-up parse of
    another statement, timed as ``grammar_ms``), so the question's figure is what opening the
    mission costs it; without, the question's parse stage pays for it too.
    """
    grammar_ms = None
    if grammar_first:
        t0 = time.perf_counter_ns()
        dsl.parse("visit front-bumper-0 in Level-0 of car-0")
        grammar_ms = (time.perf_counter_ns() - t0) / 1e6
    t0 = time.perf_counter_ns()
    store = MissionStore.open(path, read_only=True)
    open_s = (time.perf_counter_ns() - t0) / 1e9
    try:
        _, times = hp_query(store, query)
        # what the first question spent on the planner's kept search space (every Level
        # and Pose graph of the view, built once per graph version): built again, apart
        from planner._search import SearchSpace

        c0, t0 = time.process_time_ns(), time.perf_counter_ns()
        SearchSpace(store)
        space_ms = (time.perf_counter_ns() - t0) / 1e6
        space_cpu_ms = (time.process_time_ns() - c0) / 1e6
    finally:
        store.close()
    return {"open_s": open_s, "grammar_ms": grammar_ms, "search_space_ms": space_ms,
            "search_space_cpu_ms": space_cpu_ms, **times}


def hp_first(path: Path, queries: list[Query]) -> dict[str, Any]:
    """HP's first question after opening, one fresh process per query and way: with the
    grammar loaded at process start (``p50``: what opening a mission costs the first question)
    and with the grammar loaded by the question itself (``p50_with_grammar_load``)."""
    runs: dict[str, list[dict[str, Any]]] = {"grammar_first": [], "grammar_in_query": []}
    for query in queries:
        for way, flag in (("grammar_first", "1"), ("grammar_in_query", "0")):
            out = subprocess.run([sys.executable, __file__, "--first-child", str(path),
                                  json.dumps(query), flag], capture_output=True, text=True,
                                 check=True)
            runs[way].append(json.loads(out.stdout.strip().splitlines()[-1]))
    main, loading = runs["grammar_first"], runs["grammar_in_query"]
    return {"runs": runs, "p50": statistics.median(r["total"] for r in main),
            "p50_with_grammar_load": statistics.median(r["total"] for r in loading),
            "grammar_ms_p50": statistics.median(r["grammar_ms"] for r in main),
            "open_s": statistics.median(r["open_s"] for r in main),
            "search_space_ms": statistics.median(r["search_space_ms"] for r in main),
            "search_space_cpu_ms": statistics.median(r["search_space_cpu_ms"] for r in main),
            "cpu_p50": statistics.median(r["cpu_total"] for r in main),
            "stages_p50": {k: statistics.median(r[k] for r in main)
                           for k in ("parse", "resolve", "plan")},
            "stages_with_grammar_load_p50": {k: statistics.median(r[k] for r in loading)
                                             for k in ("parse", "resolve", "plan")}}


def three(first: float, cold: list[float], warm: list[float]) -> dict[str, Any]:
    return {"first_ms": first, "cold": pct(cold), "warm": pct(warm)}


@dataclass(frozen=True)
class Timed:
    """An answer with the time of the question alone (ms): for work that first reads what
    is given, not asked (where the robot stands), and times the question itself."""

    answer: Any
    ms: float


def timed_set(work: Callable[[Query], Any], queries: list[Query], repeats: int = 3
              ) -> tuple[float, list[float], list[float], list[Any]]:
    """first (queries[0]), cold (each later query once) and warm (median of ``repeats``
    reruns of each right after its cold run) in ms, and the answers. Work is timed whole,
    unless it returns a :class:`Timed`."""
    def run(query: Query) -> tuple[Any, float]:
        t0 = time.perf_counter_ns()
        out = work(query)
        ms = (time.perf_counter_ns() - t0) / 1e6
        return (out.answer, out.ms) if isinstance(out, Timed) else (out, ms)

    answer, first = run(queries[0])
    answers = [answer]
    cold, warm = [], []
    for query in queries[1:]:
        answer, ms = run(query)
        answers.append(answer)
        cold.append(ms)
        warm.append(statistics.median(run(query)[1] for _ in range(repeats)))
    return first, cold, warm, answers


def hp_graph_length(view: Any, route: Route) -> float:
    """HP's route length on the flat planners' graph: Level and Pose segments plus the
    straight hand-overs between consecutive segments that do not meet at a node."""
    length, last = 0.0, None
    for seg in route.segments:
        if seg.layer is Layer.TARGET:
            continue
        if last is not None and last[0] != seg.nodes[0]:
            here = view.local_graph(seg.layer, seg.parent).position_of(seg.nodes[0])
            length += float(np.linalg.norm(here - last[1]))
        length += seg.length
        last = (seg.nodes[-1], view.local_graph(seg.layer, seg.parent).position_of(seg.nodes[-1]))
    return length


class FairGraph:
    """The flat planners' graph: HP's problem at pose level in one directed graph (see the
    module's docstring)."""

    def __init__(self, store: MissionStore) -> None:
        from scipy import sparse

        t0 = time.perf_counter()
        self.ids: list[str] = []
        self.index: dict[str, int] = {}
        points: list[Any] = []
        u: list[int] = []
        v: list[int] = []
        w: list[float] = []

        def node(key: str, position: Any) -> int:
            i = self.index.get(key)
            if i is None:
                i = self.index[key] = len(self.ids)
                self.ids.append(key)
                points.append(position)
            return i

        def edge(a: int, b: int, weight: float) -> None:
            u.append(a)
            v.append(b)
            w.append(weight)

        targets = store.local_graph(Layer.TARGET)
        level0: dict[str, Any] = {}
        for target in targets.children:
            levels = store.local_graph(Layer.LEVEL, target)
            for level in levels.children:
                p = levels.position_of(level)
                node(f"{level}#up", p)  # reached from its own poses: may go on to other levels
                node(f"{level}#lv", p)  # reached from another level: may go down to its poses
            for (i, j), kind, weight in zip(levels.edge_index.tolist(), levels.edge_kind,
                                            levels.edge_weight.tolist(), strict=True):
                if kind is EdgeKind.SYMBOLIC or 0 in (i, j):
                    continue
                a, b = levels.ids[i], levels.ids[j]
                for x, y in ((a, b), (b, a)):
                    edge(self.index[f"{x}#up"], self.index[f"{y}#lv"], weight)
                    edge(self.index[f"{x}#lv"], self.index[f"{y}#lv"], weight)
            for level, label in zip(levels.children, levels.labels[1:], strict=True):
                poses = store.local_graph(Layer.POSE, level)
                if label == "Level-0":
                    level0[target] = poses
                rows = [node(pid, poses.positions[k]) if k else -1
                        for k, pid in enumerate(poses.ids)]
                for (i, j), kind, weight in zip(poses.edge_index.tolist(), poses.edge_kind,
                                                poses.edge_weight.tolist(), strict=True):
                    if kind is EdgeKind.SYMBOLIC:
                        continue
                    if i == 0 or j == 0:
                        k = rows[j or i]
                        edge(k, self.index[f"{level}#up"], weight)
                        edge(self.index[f"{level}#lv"], k, weight)
                    else:
                        edge(rows[i], rows[j], weight)
                        edge(rows[j], rows[i], weight)
        self.handovers = 0
        for (i, j), kind in zip(targets.edge_index.tolist(), targets.edge_kind, strict=True):
            if kind is not EdgeKind.TRAVERSAL:
                continue
            for a, b in ((targets.ids[i], targets.ids[j]), (targets.ids[j], targets.ids[i])):
                ga, gb = level0[a], level0[b]
                toward = targets.position_of(b)
                x = 1 + int(np.argmin(np.linalg.norm(ga.positions[1:] - toward, axis=1)))
                y = 1 + int(np.argmin(np.linalg.norm(gb.positions[1:] - ga.positions[x], axis=1)))
                edge(self.index[ga.ids[x]], self.index[gb.ids[y]],
                     float(np.linalg.norm(ga.positions[x] - gb.positions[y])))
                self.handovers += 1
        self.xyz = np.asarray(points, dtype=np.float64)
        n = len(self.ids)
        self.u, self.v, self.w = np.asarray(u), np.asarray(v), np.maximum(np.asarray(w), 1e-9)
        self.csr = sparse.csr_matrix((self.w, (self.u, self.v)), shape=(n, n))
        straight = np.linalg.norm(self.xyz[self.u] - self.xyz[self.v], axis=1)
        self.metric = bool(np.all(self.w >= straight - 1e-9))  # straight line is admissible
        self.total = float(self.w.sum())
        self.build_s = time.perf_counter() - t0

    def euclid(self, a: int, b: int) -> float:
        return float(np.linalg.norm(self.xyz[a] - self.xyz[b]))


def scipy_bounded(graph: FairGraph, query: Query) -> float:
    """scipy's Dijkstra with an early exit: a cost limit from the straight-line distance (a
    lower bound where the graph is metric), doubled until the goal is settled."""
    from scipy.sparse import csgraph

    s, g = graph.index[query["start"]], graph.index[query["goal"]]
    limit = max(1.25 * graph.euclid(s, g), 1.0) if graph.metric else math.inf
    while True:
        dist, pred = csgraph.dijkstra(graph.csr, directed=True, indices=s, limit=limit,
                                      return_predecessors=True)
        if np.isfinite(dist[g]):
            path = [g]
            while path[-1] != s:  # the path, as a planner returns
                path.append(int(pred[path[-1]]))
            return float(dist[g])
        if limit > graph.total:  # every path is shorter than the sum of all edges
            raise LSGError(f"no flat path from {query['start']} to {query['goal']}")
        limit *= 2.0


def networkx_astar(nxg: Any, graph: FairGraph, query: Query) -> float:
    import networkx as nx

    s, g = graph.index[query["start"]], graph.index[query["goal"]]
    xyz = graph.xyz
    goal = xyz[g]

    def h(a: int, _b: int) -> float:
        d = xyz[a] - goal
        return math.sqrt(float(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]))

    path = nx.astar_path(nxg, s, g, heuristic=h if graph.metric else None, weight="weight")
    return float(nx.path_weight(nxg, path, weight="weight"))


def wshortest(root: Path, graph: FairGraph, engine: str, queries: list[Query]
              ) -> dict[str, Any]:
    """The engine's own weighted shortest path (Cypher WSHORTEST) over the same graph."""
    import importlib

    import pyarrow as pa

    eng = importlib.import_module(engine)
    folder = root / f"flat-{len(graph.ids)}.db"
    t0 = time.perf_counter()
    db = eng.Database(str(folder), buffer_pool_size=1 << 30, max_db_size=1 << 35,
                      max_num_threads=2)
    conn = eng.Connection(db)
    try:
        conn.set_query_timeout(120_000)
        conn.execute("CREATE NODE TABLE N(id STRING PRIMARY KEY)")
        conn.execute("CREATE REL TABLE E(FROM N TO N, weight DOUBLE)")
        conn.execute("COPY N FROM $t", {"t": pa.table({"id": graph.ids})})
        conn.execute("COPY E FROM $t", {"t": pa.table({
            "from": pa.array([graph.ids[i] for i in graph.u.tolist()]),
            "to": pa.array([graph.ids[i] for i in graph.v.tolist()]),
            "weight": pa.array(graph.w)})})
        conn.execute("CALL var_length_extend_max_depth=100000")
        build_s = time.perf_counter() - t0

        def work(query: Query) -> float:
            rows = conn.execute(
                "MATCH p = (a:N {id: $s})-[e:E* WSHORTEST(weight)]->(b:N {id: $t}) "
                "RETURN cost(e)", {"s": query["start"], "t": query["goal"]}).get_all()
            return float(rows[0][0])

        first, cold, warm, answers = timed_set(work, queries, repeats=1)
    finally:
        conn.close()
        db.close()
    return {**three(first, cold, warm), "build_s": build_s, "lengths": answers}


def synthetic(cache: Path, root: Path, n: int, n_queries: int, slow_queries: int,
              first_runs: int, engine: str, seed: int, settle: int) -> dict[str, Any]:
    path, built = cached_synthetic(cache, n, engine)
    store = MissionStore.open(path, read_only=True)
    try:
        queries = make_queries(store, n, first_runs + n_queries + settle + n_queries, seed)
    finally:
        store.close()
    first_queries = queries[:first_runs]
    later = queries[first_runs + n_queries:]
    queries = queries[first_runs:first_runs + n_queries]
    out: dict[str, Any] = {"targets": n, "build_s": built, "queries": len(queries)}
    out["hp_first"] = hp_first(path, first_queries)  # fresh processes
    store = MissionStore.open(path, read_only=True)
    try:
        # HP in a fresh open in this process: queries[0] is its first, then the cold set
        stages: dict[str, list[float]] = {k: [] for k in (
            "parse", "resolve", "plan", "cpu_parse", "cpu_resolve", "cpu_plan", "cpu_total")}

        def hp(query: Query) -> Timed:  # parse + resolve + plan; the robot's pose is given
            route, times = hp_query(store, query)
            for k in stages:
                stages[k].append(times[k])
            return Timed(route, times["total"])

        first, cold, warm, routes = timed_set(hp, queries)
        out["hp"] = three(out["hp_first"]["p50"], cold, warm)
        out["hp"]["first_in_process_ms"] = first
        # stage times: entry 0 is the first query, then each query runs 4 times (cold, 3 warm)
        out["hp"]["cold_stages_p50"] = {k: statistics.median(v[1::4]) for k, v in
                                        stages.items()}
        out["hp"]["warm_stages_p50"] = {k: statistics.median(v[2::4]) for k, v in
                                        stages.items()}
        hp_lengths = [hp_graph_length(store, r) for r in routes]
        # the same kind of cold questions later in the session, after `settle` other ones:
        # what a question costs once the local graphs it touches were seen before
        for query in later[:settle]:
            hp_query(store, query)
        settled, settled_cpu = [], []
        for query in later[settle:]:
            _, times = hp_query(store, query)
            settled.append(times["total"])
            settled_cpu.append(times["cpu_total"])
        out["hp"]["cold_settled"] = pct(settled)
        out["hp"]["cold_settled_cpu"] = pct(settled_cpu)
        out["hp"]["settle_questions"] = settle
        out["lsg_nodes"] = sum(int(row.order_union) for row in store.stats().values())
        graph = FairGraph(store)  # after HP: it touches every local graph
    finally:
        store.close()
    out["flat_graph"] = {"nodes": len(graph.ids), "edges": len(graph.w),
                         "handovers": graph.handovers, "metric": graph.metric,
                         "build_s": graph.build_s}
    first, cold, warm, flat_lengths = timed_set(lambda q: scipy_bounded(graph, q), queries)
    out["scipy_bounded"] = three(first, cold, warm)
    import networkx as nx

    t0 = time.perf_counter()
    nxg = nx.DiGraph()
    nxg.add_weighted_edges_from(zip(graph.u.tolist(), graph.v.tolist(), graph.w.tolist(),
                                    strict=True))
    nx_build = time.perf_counter() - t0
    first, cold, warm, nx_lengths = timed_set(lambda q: networkx_astar(nxg, graph, q),
                                              queries, repeats=1)
    out["networkx_astar"] = {**three(first, cold, warm), "build_s": nx_build}
    ws = wshortest(root, graph, engine, queries[:slow_queries])
    out["wshortest"] = {k: v for k, v in ws.items() if k != "lengths"}
    out["wshortest"]["queries"] = min(slow_queries, len(queries))
    out["flat_planners_agree"] = bool(
        np.allclose(flat_lengths, nx_lengths) and np.allclose(ws["lengths"],
                                                              flat_lengths[:len(ws["lengths"])]))
    ratios = [h / f for h, f in zip(hp_lengths, flat_lengths, strict=True) if f > 0]
    out["hp_over_flat_length"] = {"p50": statistics.median(ratios), "max": max(ratios),
                                  "min": min(ratios)}
    hp_cold = out["hp"]["cold"]["p50"]
    out["speedup_cold"] = {name: (None if out[name]["cold"]["p50"] is None or not hp_cold
                                  else out[name]["cold"]["p50"] / hp_cold)
                           for name in ("scipy_bounded", "networkx_astar", "wshortest")}
    return out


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


def hp_vs_vp(cache: Path, n: int, engine: str, n_queries: int, seed: int) -> dict[str, Any]:
    path, _ = cached_synthetic(cache, n, engine)
    store = MissionStore.open(path, read_only=True)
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
        numpy_grid = occupancy_from_scans(scans)
        try:  # the paper's map; numpy carving for comparison
            grid, builder = occupancy_from_octomap(scans), "octomap"
        except LSGError:
            grid, builder = numpy_grid, "numpy"
        vmap = volumetric_map(grid)
        rng = random.Random(seed)
        queries = []
        while len(queries) < n_queries + 1:
            a, b = rng.sample(range(n), 2)
            queries.append({"start": f"car-{a}/Level-0/pose-{rng.randrange(40)}",
                            "goal": f"car-{b}/Level-0/pose-{rng.randrange(40)}"})
    finally:
        store.close()
    store = MissionStore.open(path, read_only=True)  # HP's first plan after a fresh open
    try:
        def hp(query: Query) -> Timed:  # the plan alone, as VP's search: both get the poses
            start = np.asarray(start_pose(store, query["start"]))
            goal = query["goal"]
            terminal = Terminal(goal.split("/")[0], goal.rsplit("/", 1)[0], goal)
            t0 = time.perf_counter_ns()
            route = plan_route(store, start, terminal)
            ms = (time.perf_counter_ns() - t0) / 1e6
            pts = np.vstack([start[:3], route.waypoints[:, :3]])
            return Timed((pts[-1], float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())),
                         ms)

        hp_first, hp_cold, hp_warm, hp_answers = timed_set(hp, queries)
        ends = {q["goal"]: a[0] for q, a in zip(queries, hp_answers, strict=True)}
        starts = {q["start"]: np.asarray(start_pose(store, q["start"]))[:3] for q in queries}
    finally:
        store.close()

    def vp(query: Query) -> float:
        return plan_volumetric(vmap, starts[query["start"]], ends[query["goal"]]).length

    vp_first, vp_cold, vp_warm, vp_lengths = timed_set(vp, queries)
    ratios = [v / h[1] for v, h in zip(vp_lengths, hp_answers, strict=True) if h[1] > 0]
    return {
        "targets": n, "scans": len(scans), "voxels": int(np.prod(grid.shape)),
        "map_builder": builder, "map_numpy_s": numpy_grid.build_s, "map_s": grid.build_s,
        "field_s": vmap.field.build_s, "graph_s": vmap.graph_s, "vp_build_s": vmap.build_s,
        "occupied_voxels": {"map": int((grid.state == 2).sum()),
                            "numpy": int((numpy_grid.state == 2).sum())},
        "hp": three(hp_first, hp_cold, hp_warm),
        "vp": three(vp_first, vp_cold, vp_warm),
        "speedup_cold": statistics.median(vp_cold) / statistics.median(hp_cold),
        "vp_over_hp_length": statistics.median(ratios),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10,100,1000")
    parser.add_argument("--queries", type=int, default=100, help="cold queries per size")
    parser.add_argument("--first-runs", type=int, default=3,
                        help="fresh processes timing HP's first query after open")
    parser.add_argument("--slow-queries", type=int, default=10,
                        help="queries of the same set for WSHORTEST (slow at scale)")
    parser.add_argument("--repeats", type=int, default=200, help="Table I repeats")
    parser.add_argument("--settle", type=int, default=1000,
                        help="other HP questions before the settled-session cold figure")
    parser.add_argument("--vp-targets", type=int, default=10)
    parser.add_argument("--vp-queries", type=int, default=20)
    parser.add_argument("--engine", default="ladybug")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache", type=Path,
                        default=Path(tempfile.gettempdir()) / "lsg-bench-planning",
                        help="where synthetic missions are kept between runs")
    parser.add_argument("--first-child", nargs=3,
                        metavar=("MISSION", "QUERY", "GRAMMAR_FIRST"),
                        help=argparse.SUPPRESS)  # internal: one fresh-process first query
    args = parser.parse_args()
    if args.first_child:
        mission, query, grammar_first = args.first_child
        print(json.dumps(first_child(Path(mission), json.loads(query),
                                     grammar_first=grammar_first == "1")))
        return 0
    with tempfile.TemporaryDirectory(prefix="lsg-bench-planning-") as tmp:
        root = Path(tmp)
        result = {
            "benchmark": "planning", "engine": args.engine, "load_average_before": load(),
            "table_one": table_one(root, args.repeats),
            "synthetic": [synthetic(args.cache, root, int(n), args.queries, args.slow_queries,
                                    args.first_runs, args.engine, args.seed, args.settle)
                          for n in args.sizes.split(",")],
            "hp_vs_vp": hp_vs_vp(args.cache, args.vp_targets, args.engine, args.vp_queries,
                                 args.seed),
        }
    result["load_average_after"] = load()
    print(json.dumps(result, indent=2))
    print_tables(result)
    return 0


def load() -> str:
    """The 1/5/15-minute load average: timings on a shared machine are read against it."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except (AttributeError, OSError):
        return "n/a"


TARGETS_1000 = {"first_ms": 50.0, "cold_p50_ms": 1.0}  # issue #15, at 1,000 targets


def print_tables(result: dict[str, Any]) -> None:
    print(f"\nload average before {result['load_average_before']}, after "
          f"{result['load_average_after']} (1/5/15 min)")
    print("Table I on the two-car LSG (HP here; paper on a Jetson Orin in brackets)")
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
    print("\nSynthetic LSGs, same queries for every planner (ms; first = first query after "
          "open / after the graph is built; cold p50 = a new pair each time; warm p50 = a "
          "repeat)")
    print(f"{'targets':>7} {'planner':<34} {'first':>9} {'cold p50':>9} {'cold p99':>9} "
          f"{'warm p50':>9} {'build s':>8} {'x HP cold':>9}")
    names = {"hp": "HP (parse + resolve + plan)", "scipy_bounded": "flat scipy Dijkstra, bounded",
             "networkx_astar": "flat networkx astar_path", "wshortest": "flat engine WSHORTEST*"}
    for r in result["synthetic"]:
        for key, name in names.items():
            row = r[key]
            build = r["flat_graph"]["build_s"] if key == "scipy_bounded" else row.get("build_s")
            speed = r["speedup_cold"].get(key)
            print(f"{r['targets']:>7} {name:<34} {row['first_ms']:9.3f} "
                  f"{num(row['cold']['p50'], '9.3f')} "
                  f"{num(row['cold']['p99'], '9.3f')} {num(row['warm']['p50'], '9.3f')} "
                  f"{'' if build is None else f'{build:8.2f}':>8} "
                  f"{'' if speed is None else f'{speed:9.1f}':>9}")
        hp = r["hp"]
        print(f"{'':>7} HP stages cold p50 (wall): " + ", ".join(
            f"{k} {v:.3f}" for k, v in hp["cold_stages_p50"].items() if not k.startswith("cpu"))
            + "; CPU time (process_time): " + ", ".join(
            f"{k[4:]} {v:.3f}" for k, v in hp["cold_stages_p50"].items() if k.startswith("cpu"))
            + f"; warm p50 CPU {hp['warm_stages_p50']['cpu_total']:.3f}"
            + f"; cold later in the session p50 CPU {hp['cold_settled_cpu']['p50']:.3f}")
        print(f"{'':>7} first in a fresh process (open {r['hp_first']['open_s']:.2f} s, grammar "
            f"loaded at process start in {r['hp_first']['grammar_ms_p50']:.1f} ms): "
            + ", ".join(f"{k} {v:.1f}" for k, v in r["hp_first"]["stages_p50"].items())
            + f" (plan includes building the kept search space: built apart "
            f"{r['hp_first']['search_space_ms']:.1f} ms, CPU "
            f"{r['hp_first']['search_space_cpu_ms']:.1f}); first p50 in CPU time "
            f"{r['hp_first']['cpu_p50']:.1f}"
            + f"; first with the grammar load in the question "
            f"{r['hp_first']['p50_with_grammar_load']:.1f}"
            + f"; cold later in the session (after {hp['settle_questions']} other questions) "
            f"p50 {hp['cold_settled']['p50']:.3f}"
            + f"; HP/flat length p50 {r['hp_over_flat_length']['p50']:.3f} "
            f"(max {r['hp_over_flat_length']['max']:.3f}); flat planners agree: "
            f"{r['flat_planners_agree']}; {r['lsg_nodes']:,} LSG nodes, flat graph "
            f"{r['flat_graph']['nodes']:,} nodes")
        if r["targets"] == 1000:
            ok_first = hp["first_ms"] <= TARGETS_1000["first_ms"]
            ok_cold = hp["cold"]["p50"] <= TARGETS_1000["cold_p50_ms"]
            ok_settled = hp["cold_settled"]["p50"] <= TARGETS_1000["cold_p50_ms"]
            print(f"{'':>7} targets at 1,000: first <= 50 ms "
                  f"{'met' if ok_first else 'NOT met'} ({hp['first_ms']:.1f}), cold p50 <= 1 ms "
                  f"{'met' if ok_cold else 'NOT met'} early in a session ({hp['cold']['p50']:.3f})"
                  f", {'met' if ok_settled else 'NOT met'} later "
                  f"({hp['cold_settled']['p50']:.3f}) [wall]; cold p50 in CPU time "
                  f"{hp['cold_stages_p50']['cpu_total']:.3f} early, "
                  f"{hp['cold_settled_cpu']['p50']:.3f} later")
    print("  * WSHORTEST on the first --slow-queries of the same set")
    v = result["hp_vs_vp"]
    print(f"\nHP vs VP on a {v['targets']}-target scene ({v['voxels']:,} voxels of 0.8 m, "
          f"{v['scans']} scans, {v['map_builder']} map): VP built once in {v['vp_build_s']:.2f} s "
          f"(map {v['map_s']:.2f}, cost field {v['field_s']:.2f}, graph {v['graph_s']:.2f}; "
          f"numpy map {v['map_numpy_s']:.2f})")
    for key, name in (("hp", "HP (plan)"), ("vp", "VP goal-directed search")):
        row = v[key]
        print(f"  {name:<26} first {row['first_ms']:8.3f}  cold p50 {row['cold']['p50']:8.3f}  "
              f"warm p50 {row['warm']['p50']:8.3f} ms")
    print(f"  VP/HP cold x{v['speedup_cold']:.0f}; VP/HP length {v['vp_over_hp_length']:.2f}")


if __name__ == "__main__":
    sys.exit(main())
