"""Perception benchmark: the learned segmenter, training, Open3D geometry, localisation error.

Measures:
  * inference ms per frame of the shipped (or given) checkpoint at the mission's 320x240 and
    at 640x480 (median of ``--frames`` frames);
  * training seconds per step and per epoch (a few steps on rendered frames, batch 8);
  * Open3D: ``localise_target`` ms per view and TSDF integration ms per frame;
  * localisation error (xy distance to the ground-truth box centre, metres) of every target
    of two scenarios: today's surface centroid (``adapters.localise``), the Open3D box, the
    box completed with the class footprint, and the box of a fused inspection ring;
    masks are the renderer's (isolating geometry) and, with ``--learned``, the model's.

Prints one JSON document, then tables. Usage::

    python bench/perception.py [--model MODEL.pt] [--frames 20] [--learned]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np


def _frame(img: Any, intr: Any) -> Any:
    from planner.ports import Frame

    return Frame(img.rgb, img.depth, intr, img.pose, 0.0)


def _camera(width: int, height: int) -> tuple[Any, Any]:
    from planner.ports import Intrinsics
    from sim import CameraModel

    cam = CameraModel.d455(width, height)
    return cam, Intrinsics(cam.fx, cam.fy, cam.cx, cam.cy, width, height)


def bench_inference(model: str | None, n: int) -> dict[str, Any]:
    from adapters.vision import LearnedSegmenter, scene_frames

    seg = LearnedSegmenter(model, threads=2)
    out: dict[str, Any] = {}
    for w, h in ((320, 240), (640, 480)):
        _, intr = _camera(w, h)
        frames = list(scene_frames("small-city", 900, width=w, height=h))[:n]
        times, seg_times = [], []
        for f in frames:
            fr = _frame(f, intr)
            times.append(seg.predict(fr).seconds * 1000.0)
            t0 = time.perf_counter()
            seg.segment(fr, ("car", "truck", "house", "wheel", "hood", "front-left-door"))
            seg_times.append((time.perf_counter() - t0) * 1000.0)
        out[f"{w}x{h}"] = {"predict_ms": statistics.median(times),
                           "segment_ms": statistics.median(seg_times), "frames": len(frames)}
    return out


def bench_training(steps: int) -> dict[str, Any]:
    from adapters.vision import downsample, scene_frames, train

    frames = [downsample(f, (160, 120)) for f in scene_frames("small-city", 901)]
    data = {"rgb": np.stack([f.rgb for f in frames]),
            "depth": np.stack([f.depth for f in frames]),
            "target": np.stack([f.target for f in frames]),
            "part": np.stack([f.part for f in frames])}
    t0 = time.perf_counter()
    _, res = train(data, epochs=1, max_steps=steps, threads=2)
    per_step = (time.perf_counter() - t0) / len(res.losses)
    return {"step_s": per_step, "batch": 8, "steps": len(res.losses),
            "epoch_s_for_3413_frames": per_step * 3413 / 8, "params": res.params}


def bench_geometry() -> dict[str, Any]:
    from adapters.vision import integrate_tsdf, localise_target, ring_poses
    from sim import World, scenario

    cam, intr = _camera(320, 240)
    with World(scenario("showroom:car", seed=5)) as world:
        t = world.truth[0]
        body = world.body_id(t.label)
        views = []
        for pose in ring_poses(t.aabb_min, t.aabb_max, n=10, standoff=2.5):
            img = cam.render(world, pose)
            views.append((np.asarray(img.object_ids == body), _frame(img, intr)))
    loc = []
    steps: dict[str, float] = {}
    for m, f in views:
        t0 = time.perf_counter()
        localise_target([(m, f)], cls="car", timings=steps)
        loc.append((time.perf_counter() - t0) * 1000.0)
    t0 = time.perf_counter()
    mesh = integrate_tsdf(views)
    tsdf_ms = (time.perf_counter() - t0) * 1000.0 / len(views)
    return {"localise_ms_per_view": statistics.median(loc),
            **{f"localise_{k}_ms": 1000.0 * v / len(views) for k, v in steps.items()},
            "tsdf_ms_per_frame": tsdf_ms,
            "mesh_vertices": len(mesh.vertices), "frames": len(views)}


def localisation_table(model: str | None, learned: bool) -> list[dict[str, Any]]:
    """Per-target errors (metres, xy) over small-city and campus-two-cars, seed 0."""
    from adapters.localise import localise
    from adapters.vision import localise_target, ring_poses
    from sim import World, scenario

    seg = None
    if learned:
        from adapters.vision import LearnedSegmenter

        seg = LearnedSegmenter(model, threads=2)
    cam, intr = _camera(320, 240)
    rows: list[dict[str, Any]] = []
    for name in ("small-city", "campus-two-cars"):
        with World(scenario(name, seed=0)) as world:
            for t in world.truth:
                body = world.body_id(t.label)
                lo, hi = np.asarray(t.aabb_min), np.asarray(t.aabb_max)
                truth = ((lo + hi) / 2.0)[:2]
                errs: dict[str, list[float]] = {"centroid": [], "box": [], "box+footprint": []}
                fused: list[tuple[Any, Any]] = []
                for pose in ring_poses(lo, hi, n=8, standoff=6.0, phase=0.3):
                    img = cam.render(world, pose)
                    fr = _frame(img, intr)
                    if seg is not None:
                        pred = seg.predict(fr)
                        mask = (pred.target == seg.classes.target_label(t.cls.value)) & (
                            img.object_ids == body)
                    else:
                        mask = np.asarray(img.object_ids == body)
                    if int(mask.sum()) < 150:
                        continue  # occluded: a mission would not detect it from here
                    c = localise(mask, fr.depth, fr.intrinsics, fr.camera_pose)
                    b0 = localise_target([(mask, fr)], complete=False)
                    b1 = localise_target([(mask, fr)], cls=t.cls.value)
                    if c is None or b0 is None or b1 is None:
                        continue
                    errs["centroid"].append(float(np.linalg.norm(c.centre[:2] - truth)))
                    errs["box"].append(float(np.linalg.norm(b0.centre[:2] - truth)))
                    errs["box+footprint"].append(float(np.linalg.norm(b1.centre[:2] - truth)))
                    fused.append((mask, fr))
                row: dict[str, Any] = {"scenario": name, "target": t.label, "views": len(fused)}
                for k, v in errs.items():
                    row[k] = float(np.mean(v)) if v else None
                    row[k + "_max"] = float(np.max(v)) if v else None
                ring = localise_target(fused, cls=t.cls.value, complete=False) if fused else None
                row["ring_box"] = (float(np.linalg.norm(ring.centre[:2] - truth))
                                   if ring is not None else None)
                rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped one)")
    ap.add_argument("--frames", type=int, default=20, help="frames timed per resolution")
    ap.add_argument("--train-steps", type=int, default=10, help="training steps timed")
    ap.add_argument("--learned", action="store_true",
                    help="also localise with the learned masks")
    ap.add_argument("--only", default="inference,training,geometry,localisation",
                    help="comma-separated sections to run")
    args = ap.parse_args()
    only = set(args.only.split(","))
    res: dict[str, Any] = {}
    if "inference" in only:
        res["inference"] = bench_inference(args.model, args.frames)
    if "training" in only:
        res["training"] = bench_training(args.train_steps)
    if "geometry" in only:
        res["geometry"] = bench_geometry()
    if "localisation" in only:
        res["localisation"] = localisation_table(args.model, False)
        if args.learned:
            res["localisation_learned"] = localisation_table(args.model, True)
    print(json.dumps(res, indent=1))
    for key in ("inference", "training", "geometry"):
        if key in res:
            print(f"\n{key}")
            for k, v in res[key].items():
                print(f"  {k:<26} {v}")
    for key in ("localisation", "localisation_learned"):
        if key not in res:
            continue
        print(f"\n{key} (xy error to the true box centre, metres; mean over views)")
        print(f"  {'scenario':<16} {'target':<8} {'views':>5} {'centroid':>9} {'box':>7} "
              f"{'box+fp':>7} {'ring':>7}")
        for r in res[key]:
            def f(x: float | None) -> str:
                return "-" if x is None else f"{x:.2f}"
            print(f"  {r['scenario']:<16} {r['target']:<8} {r['views']:>5} "
                  f"{f(r['centroid']):>9} {f(r['box']):>7} {f(r['box+footprint']):>7} "
                  f"{'-' if r['ring_box'] is None else format(r['ring_box'], '.3f'):>7}")
        for k in ("centroid", "box", "box+footprint", "ring_box"):
            vals = [r[k] for r in res[key] if r[k] is not None]
            print(f"  mean {k:<14} {np.mean(vals):.2f} m over {len(vals)} targets")


if __name__ == "__main__":
    main()
