"""Constructor benchmark: the construction rules' geometry against plain-Python peers, and the
constructor's calls end to end on a live mission, in one run.

1. Point-in-polygon of ``n`` detections against ``m`` inspected polygons: one broadcast
   ``shapely.intersects_xy`` call (what the constructor uses) against a Python loop over
   ``Polygon.intersects(Point)`` pairs.
2. The prune's ``d_valid`` suppression: ``cKDTree`` candidates + greedy walk (used) against the
   full ``cdist`` matrix + greedy walk.
3. ``register_detections``, ``prune`` and ``rank`` on a mission holding ``n`` detected and ``m``
   inspected targets (engine writes included).

Prints one JSON document, then a table. ``--sizes 100,1000`` picks ``n``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from scipy.spatial.distance import cdist

from lsg_db import Detection, LSGConstructor, MissionStore
from lsg_db.construction import points_in_polygons, polygon_geometry, suppress_neighbours


def best_of(fn: Callable[[], Any], repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times) * 1e3


def loop_pip(polygons: list[shapely.Polygon], pts: np.ndarray) -> np.ndarray:
    return np.array([[p.intersects(shapely.Point(x, y)) for x, y in pts[:, :2]]
                     for p in polygons], dtype=bool)


def dense_suppress(pts: np.ndarray, order: np.ndarray, radius: float) -> np.ndarray:
    d = cdist(pts, pts)
    kept = np.zeros(len(pts), dtype=bool)
    for i in order:
        if not (kept & (d[i] <= radius)).any():
            kept[i] = True
    return kept


def geometry_rows(n: int, m: int, rng: np.random.Generator) -> dict[str, Any]:
    side = 10.0 * np.sqrt(n + m)
    pts = rng.uniform(0, side, size=(n, 3))
    pts[:, 2] = 0.75
    centres = rng.uniform(0, side, size=(m, 2))
    angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    polygons = [polygon_geometry(np.column_stack([cx + 4 * np.cos(angles),
                                                  cy + 3 * np.sin(angles)]))
                for cx, cy in centres]
    order = rng.permutation(n)
    assert (points_in_polygons(polygons, pts) == loop_pip(polygons, pts)).all()
    by, _ = suppress_neighbours(pts, order, 5.0)
    assert ((by < 0) == dense_suppress(pts, order, 5.0)).all()
    return {
        "n": n, "m": m,
        "pip_vectorised_ms": best_of(lambda: points_in_polygons(polygons, pts)),
        "pip_python_loop_ms": best_of(lambda: loop_pip(polygons, pts), repeat=1 if n > 500 else 3),
        "suppress_kdtree_ms": best_of(lambda: suppress_neighbours(pts, order, 5.0)),
        "suppress_dense_ms": best_of(lambda: dense_suppress(pts, order, 5.0)),
    }


def mission_rows(n: int, m: int, rng: np.random.Generator) -> dict[str, Any]:
    side = 10.0 * np.sqrt(n + m)
    with tempfile.TemporaryDirectory() as tmp, MissionStore.create(Path(tmp) / "m") as store:
        c = LSGConstructor(store)
        t = 1.0
        for k in range(m):  # m inspected targets, far apart on a line
            x = 1000.0 + 20.0 * k
            c.register_detections(t, [Detection("car", (x, 0.0, 0.75), 0.9, 1000, (640, 480))])
            c.start_inspection(t, f"car-{k}")
            c.open_level(t, 0.7)
            for a in np.linspace(0, 2 * np.pi, 6, endpoint=False):
                c.add_view_pose(t, (x + 3 * np.cos(a), 3 * np.sin(a), 0.7, 0, 0, 0, 1))
            c.finish_inspection(t)
            t += 1
        dets = [Detection("truck", (float(x), float(y), 0.75), float(conf), int(area), (640, 480))
                for x, y, conf, area in zip(rng.uniform(0, side, n), rng.uniform(0, side, n),
                                            rng.uniform(0.3, 1.0, n),
                                            rng.integers(100, 50000, n), strict=True)]
        t0 = time.perf_counter()
        c.register_detections(t, dets)
        register = (time.perf_counter() - t0) * 1e3
        t0 = time.perf_counter()
        pruned = len(c.prune(t + 1))
        prune = (time.perf_counter() - t0) * 1e3
        t0 = time.perf_counter()
        ranked = len(c.rank((0.0, 0.0, 0.0), t=t + 2))
        rank = (time.perf_counter() - t0) * 1e3
    return {"n": n, "m": m, "register_ms": register, "prune_ms": prune, "pruned": pruned,
            "rank_and_store_ms": rank, "candidates": ranked}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100,1000", help="numbers of detections")
    parser.add_argument("--polygons", type=int, default=20, help="inspected targets")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    sizes = [int(s) for s in args.sizes.split(",")]
    result = {
        "geometry": [geometry_rows(n, args.polygons, rng) for n in sizes],
        "mission": [mission_rows(n, args.polygons, rng) for n in sizes],
    }
    print(json.dumps(result, indent=2))
    print(f"\n{'n':>6} {'m':>4} {'PIP vec':>9} {'PIP loop':>9} {'kd supp':>9} {'dense':>9}"
          f" {'register':>9} {'prune':>9} {'rank':>9}   (ms)")
    for g, r in zip(result["geometry"], result["mission"], strict=True):
        print(f"{g['n']:>6} {g['m']:>4} {g['pip_vectorised_ms']:>9.3f} "
              f"{g['pip_python_loop_ms']:>9.3f} {g['suppress_kdtree_ms']:>9.3f} "
              f"{g['suppress_dense_ms']:>9.3f} {r['register_ms']:>9.1f} {r['prune_ms']:>9.1f} "
              f"{r['rank_and_store_ms']:>9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
