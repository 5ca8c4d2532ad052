"""Localisation benchmark: the error of a target's estimated centre against the simulator's
ground truth, Open3D boxes (``adapters.vision.Open3DLocaliser``) against the surface centroid
(``planner.mission.CentroidLocaliser``, the localiser without the vision extra), over every
target of a scenario. Prints JSON, then a table.

Each target is seen from the views a mission takes of it: exploration views (one frame, a ring
of ``--survey`` views at 6, 10 and 15 m from the target's box, camera 0.7 m up like Spot's) and
one inspection ring (``--ring`` views at 2.5 m, fused). Masks are the renderer's own (every
pixel of the target's body that is visible), so the error is the localiser's, not a
segmenter's; views where less than 60 pixels of the target show (occluded) are skipped. The
truth is the centre of the target's box (``TargetTruth.aabb_min/aabb_max``).

    .venv/bin/python bench/localisation.py                      # small-city and campus-two-cars
    .venv/bin/python bench/localisation.py --scenario small-city --survey 4
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np

_DISTANCES = (6.0, 10.0, 15.0)
_MIN_AREA = 60


def _stats(errors: list[float]) -> dict[str, float]:
    if not errors:
        return {"n": 0}
    a = np.asarray(errors)
    return {"n": len(errors), "median_m": float(np.median(a)), "mean_m": float(a.mean()),
            "p90_m": float(np.percentile(a, 90)), "max_m": float(a.max()),
            "within_1m": float((a <= 1.0).mean()), "within_2m": float((a <= 2.0).mean())}


def bench_scenario(name: str, seed: int, survey: int, ring: int) -> dict[str, Any]:
    import sim
    from adapters.vision import Open3DLocaliser, ring_poses
    from planner.mission import CentroidLocaliser
    from planner.ports import Frame, Intrinsics

    cam = sim.CameraModel.d455(320, 240)
    intr = Intrinsics(cam.fx, cam.fy, cam.cx, cam.cy, 320, 240)
    methods = {"centroid": CentroidLocaliser(surface_offset=1.0), "open3d": Open3DLocaliser()}
    errors: dict[str, dict[str, list[float]]] = {
        kind: {m: [] for m in methods} for kind in ("survey", "ring")}
    seconds: dict[str, float] = dict.fromkeys(methods, 0.0)
    calls: dict[str, int] = dict.fromkeys(methods, 0)
    per_target = []
    with sim.World(sim.scenario(name, seed=seed)) as world:
        for truth in world.truth:
            body = world.body_id(truth.label)
            lo, hi = np.asarray(truth.aabb_min), np.asarray(truth.aabb_max)
            centre = (lo + hi) / 2.0

            def views(poses: list[Any], body: int = body) -> list[tuple[Any, Frame]]:
                out = []
                for pose in poses:
                    img = cam.render(world, pose)
                    mask = np.asarray(img.object_ids == body)
                    if int(mask.sum()) >= _MIN_AREA:
                        out.append((mask, Frame(img.rgb, img.depth, intr, img.pose, 0.0)))
                return out

            surveyed = []
            for d in _DISTANCES:
                surveyed += views(ring_poses(lo, hi, n=survey, standoff=d, phase=0.3))
            ringed = views(ring_poses(lo, hi, n=ring, standoff=2.5))
            row: dict[str, Any] = {"target": truth.label, "class": truth.cls.value,
                                   "survey_views": len(surveyed), "ring_views": len(ringed)}
            for m, loc in methods.items():
                errs = []
                for view in surveyed:
                    t0 = time.perf_counter()
                    box = loc.localise([view], cls=truth.cls.value)
                    seconds[m] += time.perf_counter() - t0
                    calls[m] += 1
                    if box is not None:
                        errs.append(float(np.linalg.norm(box.centre[:2] - centre[:2])))
                errors["survey"][m] += errs
                row[f"survey_{m}_median_m"] = statistics.median(errs) if errs else None
                if ringed:
                    box = loc.localise(ringed, cls=truth.cls.value)
                    if box is not None:
                        e = float(np.linalg.norm(box.centre[:2] - centre[:2]))
                        errors["ring"][m].append(e)
                        row[f"ring_{m}_m"] = e
            per_target.append(row)
    return {
        "scenario": name, "seed": seed, "targets": len(per_target),
        "survey": {m: _stats(e) for m, e in errors["survey"].items()},
        "ring": {m: _stats(e) for m, e in errors["ring"].items()},
        "ms_per_view": {m: 1e3 * seconds[m] / max(calls[m], 1) for m in methods},
        "per_target": per_target,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", default=None,
                        help="scenario (repeatable; default small-city and campus-two-cars)")
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    parser.add_argument("--survey", type=int, default=8,
                        help="exploration views per distance and target (default 8)")
    parser.add_argument("--ring", type=int, default=10,
                        help="inspection views per target, fused (default 10)")
    args = parser.parse_args()
    rows = [bench_scenario(s, args.seed, args.survey, args.ring)
            for s in args.scenario or ["small-city", "campus-two-cars"]]
    print(json.dumps({"benchmark": "localisation", "rows": rows}, indent=2))
    head = (f"{'scenario':<16} {'views':<6} {'method':<9} {'n':>4} {'median m':>9} "
            f"{'mean m':>7} {'p90 m':>6} {'max m':>6} {'<=1 m':>6} {'<=2 m':>6}")
    print(head)
    print("-" * len(head))
    for r in rows:
        for kind in ("survey", "ring"):
            for m, st in r[kind].items():
                if not st.get("n"):
                    continue
                print(f"{r['scenario']:<16} {kind:<6} {m:<9} {st['n']:4d} "
                      f"{st['median_m']:9.2f} {st['mean_m']:7.2f} {st['p90_m']:6.2f} "
                      f"{st['max_m']:6.2f} {st['within_1m']:6.0%} {st['within_2m']:6.0%}")
        med = {m: r["survey"][m].get("median_m") for m in r["survey"]}
        if med.get("centroid") and med.get("open3d"):
            print(f"{r['scenario']:<16} survey median error, open3d / centroid: "
                  f"{med['open3d'] / med['centroid']:.2f}; ms per view: "
                  + ", ".join(f"{m} {v:.1f}" for m, v in r["ms_per_view"].items()))


if __name__ == "__main__":
    main()
