"""Simulator throughput on ``small-city``: camera frames, LiDAR rays, collision checks.

Run ``python bench/simulator.py [--repeats N]``; prints JSON, then a table. Each figure is the
median over the repeats.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

import sim


def _median_rate(work: Any, units: float, repeats: int) -> tuple[float, list[float]]:
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        work()
        rates.append(units / (time.perf_counter() - t))
    return statistics.median(rates), rates


def run(repeats: int = 5) -> dict[str, Any]:
    """Measure and return the figures."""
    results: dict[str, Any] = {
        "scenario": "small-city",
        "repeats": repeats,
        "pybullet_api": int(sim._bullet.bullet().getAPIVersion()),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    t0 = time.perf_counter()
    world = sim.World(sim.small_city())
    results["build_world_s"] = time.perf_counter() - t0
    try:
        robot = sim.KinematicRobot(world, sim.RobotSpec.spot())
        x, y, _ = world.scenario.start_xy_yaw
        poses = []
        for k in range(8):
            robot.move_to((x, y, 0.0, k * math.pi / 4.0))
            poses.append(robot.camera_pose())
        for w, h in ((320, 240), (640, 480)):
            cam = sim.CameraModel.d455(w, h)
            cam.render(world, poses[0])  # warm up

            def frames(cam: sim.CameraModel = cam) -> None:
                for p in poses:
                    cam.render(world, p)

            fps, _ = _median_rate(frames, len(poses), repeats)
            results[f"camera_fps_{w}x{h}"] = fps
        lidar = sim.LidarModel()
        lpose = robot.lidar_pose()
        rays, _ = _median_rate(lambda: lidar.scan(world, lpose), lidar.n_rays, repeats)
        results["lidar_rays_per_s"] = rays
        results["lidar_rays_per_scan"] = lidar.n_rays
        rng = np.random.default_rng(0)
        half = world.scenario.extent / 2.0 - 2.0
        pts = np.column_stack([rng.uniform(-half, half, 2000), rng.uniform(-half, half, 2000),
                               np.zeros(2000)])

        def checks() -> None:
            for p in pts:
                robot.collision_at(p)

        cps, _ = _median_rate(checks, len(pts), repeats)
        results["collision_checks_per_s"] = cps
        results["collision_free_fraction"] = float(
            np.mean([robot.collision_at(p) is None for p in pts])
        )
        goals = rng.uniform(-half, half, size=(200, 2))

        def moves() -> None:
            for gx, gy in goals:
                robot.move_to((gx, gy, 0.0, 0.0))

        mps, _ = _median_rate(moves, len(goals), repeats)
        results["moves_per_s"] = mps
    finally:
        world.close()
    return results


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5, help="repeats per figure (default 5)")
    args = parser.parse_args(argv)
    res = run(args.repeats)
    print(json.dumps(res, indent=2))
    rows = [
        ("build small-city world", f"{res['build_world_s'] * 1000:.0f} ms"),
        ("camera 320x240 (RGB+depth+seg)", f"{res['camera_fps_320x240']:.1f} frames/s"),
        ("camera 640x480 (RGB+depth+seg)", f"{res['camera_fps_640x480']:.1f} frames/s"),
        (f"LiDAR VLP-16 ({res['lidar_rays_per_scan']} rays/scan)",
         f"{res['lidar_rays_per_s'] / 1e6:.2f} M rays/s"),
        ("collision checks (probe at a point)", f"{res['collision_checks_per_s'] / 1e3:.1f} k/s"),
        ("straight-line moves (swept checks)", f"{res['moves_per_s']:.0f} moves/s"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"\n{'figure (median of ' + str(args.repeats) + ')':<{width}}  value")
    print(f"{'-' * width}  {'-' * 18}")
    for name, value in rows:
        print(f"{name:<{width}}  {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
