"""Store benchmark: both engines in one run, one subprocess each (they cannot share a process).

Measures, per engine:
  * per-frame commit latency: 1 view pose + 6 features + their 7 edges in one transaction;
  * bulk build of a synthetic LSG (default 1,000 targets x 3 levels x 40 poses x 6 features);
  * reopen time (engine open + mirror rebuild from Arrow), and the mirror rebuild alone;
  * ``local_graph`` latency, live (cached) and as of a past time (built on demand);
  * resident memory after reopen, and bytes on disk per node;
  * image storage: PNG files beside the database vs a BLOB column in it.

Prints one JSON document, then a table. Usage::

    python bench/store.py [--targets 1000] [--frames 300] [--engines ladybug,kuzu]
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


def _bulk(root: Path, engine: str, n_targets: int) -> dict[str, Any]:
    import psutil

    from lsg_db import Layer, MissionStore, synthetic_lsg
    from lsg_db._engine import Engine, EngineConfig
    from lsg_db._mirror import Mirror

    path = root / "synthetic"
    start = time.perf_counter()
    store = synthetic_lsg(path, n_targets, engine=engine)
    build_s = time.perf_counter() - start
    n_nodes = sum(s.order_union for s in store.stats().values())
    store.close()

    start = time.perf_counter()
    store = MissionStore.open(path, engine=engine, read_only=True)
    reopen_s = time.perf_counter() - start
    rss = psutil.Process().memory_info().rss

    eng = Engine(path / "lsg.db", name=engine, read_only=True, config=EngineConfig())
    rebuild = []
    for _ in range(3):
        start = time.perf_counter()
        Mirror.from_engine(eng, store.catalogue)
        rebuild.append(time.perf_counter() - start)
    eng.close()

    import random

    rng = random.Random(0)
    parents = [f"car-{rng.randrange(n_targets)}/Level-{rng.randrange(3)}" for _ in range(2000)]
    live, past = [], []
    for parent in parents:
        store.local_graph(Layer.POSE, parent)  # warm the cache once
    for parent in parents:
        start = time.perf_counter_ns()
        store.local_graph(Layer.POSE, parent)
        live.append((time.perf_counter_ns() - start) / 1e3)
    view = store.at(store.t_last)
    for parent in parents[:500]:
        start = time.perf_counter_ns()
        view.local_graph(Layer.POSE, parent)
        past.append((time.perf_counter_ns() - start) / 1e3)
    start = time.perf_counter()
    store.stats()
    stats_s = time.perf_counter() - start
    store.close()
    disk = _dir_bytes(path)
    return {
        "nodes": n_nodes,
        "bulk_build_s": build_s,
        "bulk_nodes_per_s": n_nodes / build_s,
        "reopen_s": reopen_s,
        "mirror_rebuild_s": statistics.median(rebuild),
        "local_graph_live_us": _percentiles(live),
        "local_graph_as_of_t_us": _percentiles(past),
        "stats_s": stats_s,
        "rss_after_reopen_mb": rss / 2**20,
        "disk_bytes": disk,
        "disk_bytes_per_node": disk / n_nodes,
    }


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


def worker(engine: str, n_targets: int, n_frames: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix=f"lsg-bench-{engine}-") as tmp:
        root = Path(tmp)
        out: dict[str, Any] = {"engine": engine}
        out.update(_frames(root, engine, n_frames))
        out.update(_bulk(root, engine, n_targets))
        out.update(_images(root, engine))
        import importlib

        out["engine_version"] = importlib.import_module(engine).__version__
    return out


def _row(name: str, results: list[dict[str, Any]], fmt: str, get: Any) -> str:
    cells = [format(get(r), fmt) for r in results]
    return f"| {name:<40} | " + " | ".join(f"{c:>14}" for c in cells) + " |"


def table(results: list[dict[str, Any]]) -> str:
    head = "| " + f"{'measure':<40}" + " | " + " | ".join(
        f"{r['engine'] + ' ' + r['engine_version']:>14}" for r in results) + " |"
    rule = "|" + "-" * 42 + "|" + "|".join("-" * 16 for _ in results) + "|"
    rows = [
        ("frame commit p50 (ms)", ".2f", lambda r: r["frame_commit_ms"]["p50"]),
        ("frame commit p99 (ms)", ".2f", lambda r: r["frame_commit_ms"]["p99"]),
        ("synthetic LSG nodes", ",d", lambda r: r["nodes"]),
        ("bulk build (nodes/s)", ",.0f", lambda r: r["bulk_nodes_per_s"]),
        ("bulk build (s)", ".1f", lambda r: r["bulk_build_s"]),
        ("reopen incl. mirror rebuild (s)", ".2f", lambda r: r["reopen_s"]),
        ("mirror rebuild alone, median (s)", ".2f", lambda r: r["mirror_rebuild_s"]),
        ("local_graph live p50 (µs)", ".2f", lambda r: r["local_graph_live_us"]["p50"]),
        ("local_graph live p99 (µs)", ".2f", lambda r: r["local_graph_live_us"]["p99"]),
        ("local_graph as of t p50 (µs)", ".1f", lambda r: r["local_graph_as_of_t_us"]["p50"]),
        ("stats over the whole LSG (s)", ".2f", lambda r: r["stats_s"]),
        ("RSS after reopen (MiB)", ",.0f", lambda r: r["rss_after_reopen_mb"]),
        ("disk bytes per node", ",.0f", lambda r: r["disk_bytes_per_node"]),
        ("image: PNG size (bytes)", ",.0f", lambda r: r["image_png_bytes"]),
        ("image: write as file (ms)", ".2f", lambda r: r["image_file_write_ms"]),
        ("image: write as BLOB (ms)", ".2f", lambda r: r["image_blob_write_ms"]),
        ("image: BLOB db bytes per image", ",.0f", lambda r: r["image_blob_db_bytes_per_image"]),
        ("image: read file (ms)", ".3f", lambda r: r["image_file_read_ms"]),
        ("image: read BLOB (ms)", ".3f", lambda r: r["image_blob_read_ms"]),
    ]
    return "\n".join([head, rule, *(_row(n, results, f, g) for n, f, g in rows)])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=1000)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--engines", default="ladybug,kuzu")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, args.targets, args.frames)))
        return 0
    results = []
    for engine in args.engines.split(","):
        proc = subprocess.run(
            [sys.executable, __file__, "--worker", engine, "--targets", str(args.targets),
             "--frames", str(args.frames)],
            capture_output=True, text=True, env={**os.environ, "LSG_ENGINE": engine},
        )
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return proc.returncode
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    print(json.dumps({"benchmark": "store", "targets": args.targets, "results": results},
                     indent=2))
    print()
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
