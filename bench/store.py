"""Store benchmark: both engines in one run, one subprocess each (they cannot share a process).

Measures, per engine:
  * per-frame commit latency: 1 view pose + 6 features + their 7 edges in one transaction;
  * per synthetic LSG size (default 10, 100 and 1,000 targets x 3 levels x 40 poses x 6
    features; 1,000 targets = 844k nodes), each in fresh processes (medians over ``--repeats``):
    reopen time with the mirror rebuild (wall, and CPU of all threads: on a shared machine the
    wall time is mostly the share of the cores the process gets), resident memory per node
    above the imported libraries (RSS after importing numpy, pyarrow, scipy, the engine,
    lsg_db and pandas, which pyarrow imports on its first conversion, then after opening;
    the pandas import is timed and its RSS reported apart), and
    for each read path (``local_graph`` live and as of a time ``t``; ``status``, ``targets``,
    ``layer_nodes``, ``nodes`` and ``stats``
    as of ``t``) three figures: the first read after opening, cold reads (distinct parents and
    times, never read before: no cache hits) and warm reads (the same reads again);
  * bytes on disk per node; image storage: PNG files beside the database vs a BLOB column.

The synthetic missions are generated once and cached under ``--cache DIR`` (default
``$LSG_BENCH_CACHE``, else ``/tmp/lsg-bench-store``); generating 1,000 targets takes about a
minute. Each open also times ``stats()`` right after opening (cold: nothing derived yet) and
again (warm). Prints one JSON document, then a table. Usage::

    python bench/store.py [--targets 10,100,1000] [--repeats 3] [--engines ladybug,kuzu]
                          [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _percentiles(samples: list[float]) -> dict[str, float]:
    ordered = sorted(samples)
    return {
        "p50": statistics.median(ordered),
        "p99": ordered[min(len(ordered) - 1, round(0.99 * (len(ordered) - 1)))],
        "n": len(ordered),
    }


def _dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _frames(root: Path, engine: str, n_frames: int) -> dict[str, Any]:
    from lsg_db import (
        EdgeKind,
        Feature,
        FeatureEdge,
        Level,
        LevelEdge,
        MissionStore,
        Pose,
        PoseEdge,
        Target,
        TargetEdge,
    )

    with MissionStore.create(root / "frames", engine=engine) as store:
        with store.transaction(t=1.0) as tx:
            tx.add(Target("car-0", "car", (0, 0, 0.7), 0.9, 5000, (640, 480)))
            tx.add(TargetEdge(store.agent, "car-0", EdgeKind.SYMBOLIC))
            tx.add(Level("car-0", 0, (0, 0, 0.7)))
            tx.add(LevelEdge("car-0", "car-0/Level-0", EdgeKind.SYMBOLIC))
        level = "car-0/Level-0"
        samples = []
        for i in range(n_frames):
            start = time.perf_counter()
            with store.transaction(t=2.0 + i) as tx:
                pose = tx.add(Pose(level, i, (float(i), 3.0, 0.7, 0.0, 0.0, 0.0, 1.0)))
                tx.add(PoseEdge(f"{level}/pose-{i - 1}" if i else level, pose))
                for k in range(6):
                    f = tx.add(Feature(pose, f"part{k}-{i}", f"part{k}", (float(i), 1.0, 0.5),
                                       0.9, 900))
                    tx.add(FeatureEdge(pose, f, EdgeKind.SYMBOLIC))
            samples.append((time.perf_counter() - start) * 1e3)
    return {"frame_commit_ms": _percentiles(samples)}


def _cached_mission(engine: str, n_targets: int) -> tuple[Path, float | None]:
    """The synthetic mission of ``n_targets`` for ``engine``, generated once and kept under
    ``$LSG_BENCH_CACHE`` (default ``/tmp/lsg-bench-store``) between runs. The cache key holds
    the engine version and a hash of the generator's source, so a changed generator or engine
    regenerates. Returns the path and the generation time (None when it came from the cache)."""
    import hashlib
    import importlib
    import shutil

    import lsg_db._synthetic as synthetic
    from lsg_db import synthetic_lsg

    source = Path(synthetic.__file__).read_bytes()
    key = hashlib.sha256(source).hexdigest()[:12]
    version = importlib.import_module(engine).__version__
    root = Path(os.environ.get("LSG_BENCH_CACHE", "/tmp/lsg-bench-store"))
    path = root / f"synthetic-{n_targets}-{engine}-{version}-{key}"
    if (path / ".complete").exists():
        return path, None
    if path.exists():
        shutil.rmtree(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    synthetic_lsg(path, n_targets, engine=engine).close()
    build_s = time.perf_counter() - start
    (path / ".complete").write_text("ok\n")
    return path, build_s


def _timed_us(fn: Any) -> float:
    start = time.perf_counter_ns()
    fn()
    return (time.perf_counter_ns() - start) / 1e3


def _open_worker(path: Path, engine: str, n_targets: int, n_queries: int) -> dict[str, Any]:
    """One fresh process: RSS after the imports, open (mirror rebuild), RSS again, then the
    first-after-open, cold (distinct parents, never read before) and warm (the same again)
    timings of each read path."""
    import gc
    import importlib
    import random

    import numpy  # noqa: F401  (the libraries the mirror needs, imported before measuring)
    import psutil
    import pyarrow  # noqa: F401
    import scipy.sparse  # noqa: F401

    from lsg_db import Layer, MissionStore

    importlib.import_module(engine)
    proc = psutil.Process()
    gc.collect()
    # pyarrow imports pandas on its first conversion (pa.array, to_numpy), whoever calls it:
    # a library import paid once per process (~0.3 s, ~28 MiB here), timed and counted apart
    rss_before_pandas = proc.memory_info().rss
    start = time.perf_counter()
    import pandas  # noqa: F401
    pandas_import_s = time.perf_counter() - start
    gc.collect()
    rss_libraries = proc.memory_info().rss
    start = time.perf_counter()
    cpu = os.times()
    store = MissionStore.open(path, engine=engine, read_only=True)
    reopen_s = time.perf_counter() - start
    done = os.times()
    reopen_cpu_s = (done.user - cpu.user) + (done.system - cpu.system)  # every thread's
    gc.collect()
    rss_open = proc.memory_info().rss
    start = time.perf_counter()
    stats = store.stats()
    stats_first_s = time.perf_counter() - start
    start = time.perf_counter()
    store.stats()
    stats_again_s = time.perf_counter() - start
    n_nodes = sum(s.order_union for s in stats.values())

    rng = random.Random(0)
    levels = [f"car-{i}/Level-{lv}" for i in range(n_targets) for lv in range(3)]
    rng.shuffle(levels)
    poses = [f"{lv}/pose-{rng.randrange(40)}" for lv in levels]
    t_last = store.t_last
    # distinct parents, distinct times: as of a time after the graph was built, so the past
    # graph equals the live one in shape (the cost is the build, not an empty graph)
    times = [t_last - 1e-3 * (i + 1) for i in range(len(levels))]
    n = min(n_queries, len(levels) - 1)
    out: dict[str, Any] = {"nodes": n_nodes, "reopen_s": reopen_s, "reopen_cpu_s": reopen_cpu_s,
                           "pandas_import_s": pandas_import_s,
                           "rss_pandas_mb": (rss_libraries - rss_before_pandas) / 2**20,
                           "stats_first_ms": stats_first_s * 1e3,
                           "stats_again_ms": stats_again_s * 1e3,
                           "rss_libraries_mb": rss_libraries / 2**20,
                           "rss_open_mb": rss_open / 2**20,
                           "rss_bytes_per_node": (rss_open - rss_libraries) / n_nodes}

    def figures(name: str, read: Any) -> None:
        """first (query 0), cold (queries 1..n on new arguments), warm (the same again)."""
        first = _timed_us(lambda: read(0))
        cold = [_timed_us(lambda i=i: read(i)) for i in range(1, n + 1)]
        warm = [_timed_us(lambda i=i: read(i)) for i in range(1, n + 1)]
        out[name] = {"first_us": first, "cold_us": _percentiles(cold),
                     "warm_us": _percentiles(warm)}

    figures("local_graph_live", lambda i: store.local_graph(Layer.POSE, levels[i]))
    figures("local_graph_as_of_t",
            lambda i: store.at(times[i]).local_graph(Layer.POSE, levels[i]))
    figures("local_graph_feature_live", lambda i: store.local_graph(Layer.FEATURE, poses[i]))
    figures("status_as_of_t",
            lambda i: store.at(times[i]).status(levels[i].split("/")[0]))
    figures("targets_as_of_t", lambda i: store.at(times[i]).targets())

    def few(name: str, read: Any, k: int = 10) -> None:  # whole-mission reads: fewer samples
        first = _timed_us(lambda: read(0))
        cold = [_timed_us(lambda i=i: read(i)) for i in range(1, min(n, k) + 1)]
        warm = [_timed_us(lambda i=i: read(i)) for i in range(1, min(n, k) + 1)]
        out[name] = {"first_us": first, "cold_us": _percentiles(cold),
                     "warm_us": _percentiles(warm)}

    if hasattr(store, "layer_nodes"):  # the arrays API (absent from older lsg-db)
        few("layer_nodes_pose_as_of_t",
            lambda i: store.at(times[i]).layer_nodes(Layer.POSE).positions)
    few("nodes_feature_as_of_t", lambda i: store.at(times[i]).nodes(Layer.FEATURE))
    few("stats_as_of_t", lambda i: store.at(times[i]).stats())
    store.close()
    return out


def _median_of(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Field-wise median over runs (nested dicts of numbers)."""
    out: dict[str, Any] = {}
    for key, value in runs[0].items():
        if isinstance(value, dict):
            out[key] = _median_of([r[key] for r in runs])
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[key] = statistics.median(r[key] for r in runs)
        else:
            out[key] = value
    return out


def _sizes(root: Path, engine: str, sizes: list[int], n_queries: int, repeats: int
           ) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for n_targets in sizes:
        path, build_s = _cached_mission(engine, n_targets)
        runs = []
        for _ in range(repeats):  # each open in a fresh process: honest first-after-open, RSS
            proc = subprocess.run(
                [sys.executable, __file__, "--open-worker", engine, "--path", str(path),
                 "--targets", str(n_targets), "--queries", str(n_queries)],
                capture_output=True, text=True, env={**os.environ, "LSG_ENGINE": engine},
            )
            if proc.returncode != 0:
                raise RuntimeError(f"open worker failed:\n{proc.stderr}")
            runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        result = _median_of(runs)
        result["reopen_first_s"] = runs[0]["reopen_s"]  # the first open (OS file cache cold-ish)
        result["reopen_all_s"] = [r["reopen_s"] for r in runs]
        result["repeats"] = repeats
        result["bulk_build_s"] = build_s
        result["disk_bytes_per_node"] = _dir_bytes(path) / result["nodes"]
        out[str(n_targets)] = result
    return out


def _images(root: Path, engine: str, n_images: int = 40) -> dict[str, Any]:
    """PNG files beside the database vs the same PNG bytes in a BLOB column."""
    import importlib
    import io

    import numpy as np
    import pyarrow as pa
    from PIL import Image

    rng = np.random.default_rng(0)
    # a camera-like frame: smooth shading, a few objects, sensor noise
    yy, xx = np.mgrid[0:480, 0:640]
    base = np.stack([xx * 0.3 + 40, yy * 0.4 + 30, (xx + yy) * 0.15 + 60], axis=-1)
    base[200:330, 180:460] = (30, 40, 140)
    images = [np.clip(np.roll(base, 7 * i, axis=1) + rng.normal(0, 4, base.shape), 0, 255)
              .astype(np.uint8) for i in range(n_images)]
    folder = root / "png"
    folder.mkdir()
    start = time.perf_counter()
    blobs = []
    for i, img in enumerate(images):
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="PNG", compress_level=1)
        blobs.append(buf.getvalue())
        (folder / f"{i}.png").write_bytes(blobs[-1])
    file_s = (time.perf_counter() - start) / n_images

    eng = importlib.import_module(engine)
    db = eng.Database(str(root / "blob.db"), buffer_pool_size=256 << 20, max_db_size=1 << 33)
    conn = eng.Connection(db)
    conn.execute("CREATE NODE TABLE Img(id STRING PRIMARY KEY, png BLOB)")
    start = time.perf_counter()
    for i, blob in enumerate(blobs):  # one frame, one COPY: kuzu rejects bytes parameters
        conn.execute("COPY Img FROM $t", {"t": pa.table({"id": [str(i)],
                                                          "png": pa.array([blob], pa.binary())})})
    blob_s = (time.perf_counter() - start) / n_images
    start = time.perf_counter()
    back = conn.execute("MATCH (i:Img {id: '7'}) RETURN i.png").get_all()[0][0]
    read_blob_ms = (time.perf_counter() - start) * 1e3
    conn.close()
    db.close()
    start = time.perf_counter()
    (folder / "7.png").read_bytes()
    read_file_ms = (time.perf_counter() - start) * 1e3
    return {
        "image_png_bytes": statistics.mean(len(b) for b in blobs),
        "image_file_write_ms": file_s * 1e3,
        "image_blob_write_ms": blob_s * 1e3,
        "image_blob_db_bytes_per_image": _dir_bytes(root) and sum(
            p.stat().st_size for p in root.glob("blob.db*")) / n_images,
        "image_file_read_ms": read_file_ms,
        "image_blob_read_ms": read_blob_ms,
        "image_blob_roundtrip_ok": bytes(back) == blobs[7],
    }


def worker(engine: str, sizes: list[int], n_frames: int, n_queries: int, repeats: int
           ) -> dict[str, Any]:
    import importlib

    with tempfile.TemporaryDirectory(prefix=f"lsg-bench-{engine}-") as tmp:
        root = Path(tmp)
        out: dict[str, Any] = {"engine": engine,
                               "engine_version": importlib.import_module(engine).__version__}
        out.update(_frames(root, engine, n_frames))
        out["sizes"] = _sizes(root, engine, sizes, n_queries, repeats)
        out.update(_images(root, engine))
    return out


_FIGURES = (
    ("local_graph_live", "Pose graph, live"),
    ("local_graph_as_of_t", "Pose graph as of t"),
    ("local_graph_feature_live", "Feature graph, live"),
    ("status_as_of_t", "status as of t"),
    ("targets_as_of_t", "targets() as of t"),
    ("layer_nodes_pose_as_of_t", "layer_nodes(POSE) as of t"),
    ("nodes_feature_as_of_t", "nodes(FEATURE) as of t"),
    ("stats_as_of_t", "stats() as of t"),
)


def table(results: list[dict[str, Any]]) -> str:
    columns = [(r, n) for r in results for n in r["sizes"]]
    head = "| " + f"{'measure':<44}" + " | " + " | ".join(
        f"{r['engine'] + ' ' + n + ' tg':>16}" for r, n in columns) + " |"
    rule = "|" + "-" * 46 + "|" + "|".join("-" * 18 for _ in columns) + "|"

    def row(name: str, fmt: str, get: Any) -> str:
        cells = []
        for r, n in columns:
            try:
                value = get(r, r["sizes"][n])
                cells.append("-" if value is None else format(value, fmt))
            except KeyError:
                cells.append("-")
        return f"| {name:<44} | " + " | ".join(f"{c:>16}" for c in cells) + " |"

    rows = [
        row("frame commit p50 (ms)", ".2f", lambda r, s: r["frame_commit_ms"]["p50"]),
        row("frame commit p99 (ms)", ".2f", lambda r, s: r["frame_commit_ms"]["p99"]),
        row("synthetic LSG nodes", ",d", lambda r, s: int(s["nodes"])),
        row("bulk build, when not cached (s)", ".1f", lambda r, s: s["bulk_build_s"]),
        row("reopen incl. mirror rebuild, first (s)", ".2f", lambda r, s: s["reopen_first_s"]),
        row("reopen incl. mirror rebuild, median (s)", ".2f", lambda r, s: s["reopen_s"]),
        row("reopen CPU, all threads, median (s)", ".2f", lambda r, s: s["reopen_cpu_s"]),
        row("pandas import before the open (s)", ".2f", lambda r, s: s["pandas_import_s"]),
        row("stats() first after open (ms)", ",.1f", lambda r, s: s["stats_first_ms"]),
        row("stats() again (ms)", ",.1f", lambda r, s: s["stats_again_ms"]),
        row("RSS after the libraries (MiB)", ",.0f", lambda r, s: s["rss_libraries_mb"]),
        row("  of which pandas, imported by pyarrow (MiB)", ",.0f",
            lambda r, s: s["rss_pandas_mb"]),
        row("RSS after open (MiB)", ",.0f", lambda r, s: s["rss_open_mb"]),
        row("RSS per node above the libraries (B)", ",.0f",
            lambda r, s: s["rss_bytes_per_node"]),
        row("disk bytes per node", ",.0f", lambda r, s: s["disk_bytes_per_node"]),
    ]
    for key, name in _FIGURES:
        if not any(key in r["sizes"][n] for r, n in columns):
            continue
        rows += [
            row(f"{name}: first after open (µs)", ",.1f", lambda r, s, k=key: s[k]["first_us"]),
            row(f"{name}: cold p50 (µs)", ",.1f", lambda r, s, k=key: s[k]["cold_us"]["p50"]),
            row(f"{name}: warm p50 (µs)", ",.1f", lambda r, s, k=key: s[k]["warm_us"]["p50"]),
        ]
    image_rows = [
        ("image: PNG size (bytes)", ",.0f", "image_png_bytes"),
        ("image: write as file (ms)", ".2f", "image_file_write_ms"),
        ("image: write as BLOB (ms)", ".2f", "image_blob_write_ms"),
        ("image: BLOB db bytes per image", ",.0f", "image_blob_db_bytes_per_image"),
        ("image: read file (ms)", ".3f", "image_file_read_ms"),
        ("image: read BLOB (ms)", ".3f", "image_blob_read_ms"),
    ]
    rows += [row(name, fmt, lambda r, s, k=key: r[k]) for name, fmt, key in image_rows]
    return "\n".join([head, rule, *rows])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", default="10,100,1000",
                        help="synthetic LSG sizes in targets, comma-separated "
                             "(1,000 targets = 844k nodes)")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--queries", type=int, default=300,
                        help="distinct parents per cold figure (capped by the LSG's size)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="fresh processes per size; figures are medians over them")
    parser.add_argument("--engines", default="ladybug,kuzu")
    parser.add_argument("--cache", help="folder of the generated synthetic missions, kept "
                                        "between runs (default $LSG_BENCH_CACHE, else "
                                        "/tmp/lsg-bench-store)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--open-worker", help=argparse.SUPPRESS)
    parser.add_argument("--path", help=argparse.SUPPRESS)
    args = parser.parse_args()
    sizes = [int(x) for x in args.targets.split(",")]
    if args.cache:  # the workers read it from the environment
        os.environ["LSG_BENCH_CACHE"] = str(Path(args.cache).resolve())
    if args.open_worker:
        print(json.dumps(_open_worker(Path(args.path), args.open_worker, sizes[0],
                                      args.queries)))
        return 0
    if args.worker:
        print(json.dumps(worker(args.worker, sizes, args.frames, args.queries, args.repeats)))
        return 0
    results = []
    for engine in args.engines.split(","):
        proc = subprocess.run(
            [sys.executable, __file__, "--worker", engine, "--targets", args.targets,
             "--frames", str(args.frames), "--queries", str(args.queries),
             "--repeats", str(args.repeats)],
            capture_output=True, text=True, env={**os.environ, "LSG_ENGINE": engine},
        )
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return proc.returncode
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    print(json.dumps({"benchmark": "store", "targets": sizes, "results": results}, indent=2))
    print()
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
