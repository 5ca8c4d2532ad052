"""Mission benchmark: wall time of whole FLIE missions per scenario and robot, split by phase
and by cost (rendering, ranging, perception, store writes, planning, motion), frames, and the
mission-time / wall-time ratio. Prints JSON, then a table.

    .venv/bin/python bench/mission.py                       # small-city and campus, spot + uav
    .venv/bin/python bench/mission.py --scenario campus-two-cars --robot spot --repeat 3
    .venv/bin/python bench/mission.py --robot spot --segmenter gt --localiser centroid \
        --localiser open3d        # localisation error of the inspected targets, per localiser

Localisation columns, against the simulator's ground truth, over the targets found: ``reg`` is
the position each was registered with (one exploration view), ``box`` the centre fused from its
inspection's views (Open3D: one box of every view's points; centroid: the mean of the views'
centroids pushed along the viewing ray), median and maximum in metres.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any


def one(scenario: str, robot: str, seed: int, noise: str, root: Path, *,
        segmenter: str = "gt", localiser: str = "centroid") -> dict[str, Any]:
    from adapters._cmd_mission import MissionRun, resolve_localiser, summary_json
    from lsg_db import MissionStore, Status

    out = root / f"{scenario.replace(':', '_')}-{robot}-{time.perf_counter_ns()}"
    params = {"scenario": scenario, "seed": seed, "robot": robot, "segmenter": segmenter,
              "noise": noise, "then": [], "localiser": resolve_localiser(localiser)}
    start = time.perf_counter()
    store = MissionStore.create(out, scenario=scenario, params={"mission": params})
    run = MissionRun(params, store, resume=False)
    setup = time.perf_counter() - start
    try:
        run.loop.run()
        wall = time.perf_counter() - start
        loop = run.loop
        report = summary_json(run, wall_s=wall)
        errors = [r["error_m"] for r in report["score"] if r["inspected"] is not None]
        registered = [r["registered_error_m"] for r in report["score"]
                      if r["inspected"] is not None]
        return {
            "scenario": scenario, "robot": robot, "seed": seed, "noise": noise,
            "segmenter": segmenter, "localiser": params["localiser"],
            "found": sum(r["inspected"] is not None for r in report["score"]),
            "truth": len(report["score"]),
            "error_m": errors, "registered_error_m": registered, "missed": report["missed"],
            "false_positives": len(report["false_positives"]),
            "wall_s": wall, "setup_s": setup, "mission_s": loop.mission_time,
            "ratio": loop.mission_time / wall, "frames": loop.state.frames,
            "scans": loop.state.scans,
            "inspected": len(store.targets(Status.INSPECTED)),
            "phases_s": dict(loop.timer.phases), "costs_s": dict(loop.timer.costs),
        }
    finally:
        run.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", default=None,
                        help="scenario (repeatable; default small-city and campus-two-cars)")
    parser.add_argument("--robot", action="append", default=None, choices=("spot", "uav"),
                        help="robot (repeatable; default both)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", default="default", choices=("default", "none"))
    parser.add_argument("--repeat", type=int, default=1, help="runs per case (median reported)")
    parser.add_argument("--segmenter", default="gt", choices=("gt", "learned"),
                        help="segmenter (default gt)")
    parser.add_argument("--localiser", action="append", default=None,
                        choices=("auto", "open3d", "centroid"),
                        help="localiser (repeatable; default centroid)")
    args = parser.parse_args()
    scenarios = args.scenario or ["small-city", "campus-two-cars"]
    robots = args.robot or ["spot", "uav"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="lsg-bench-mission-") as tmp:
        cases = [(s, r, m) for s in scenarios for r in robots
                 for m in args.localiser or ["centroid"]]
        for scenario, robot, localiser in cases:
            runs = [one(scenario, robot, args.seed, args.noise, Path(tmp),
                        segmenter=args.segmenter, localiser=localiser)
                    for _ in range(args.repeat)]
            runs.sort(key=lambda r: r["wall_s"])
            median = runs[len(runs) // 2]
            median["wall_s_runs"] = [r["wall_s"] for r in runs]
            median["wall_s_median"] = statistics.median(r["wall_s"] for r in runs)
            rows.append(median)
    print(json.dumps({"benchmark": "mission", "rows": rows}, indent=2))
    costs = list(rows[0]["costs_s"]) if rows else []
    phases = [p for p in (rows[0]["phases_s"] if rows else {}) if p != "done"]
    head = (f"{'scenario':<16} {'robot':<5} {'localiser':<9} {'wall s':>7} {'mission s':>9} "
            f"{'ratio':>6} {'frames':>6} {'insp':>4} {'found':>5} {'reg med':>7} {'reg max':>7} "
            f"{'box med':>7} {'box max':>7}"
            " | " + " ".join(f"{c[:8]:>8}" for c in costs) + " | "
            + " ".join(f"{p[:10]:>10}" for p in phases))
    print(head)
    print("-" * len(head))
    for r in rows:
        err = r["error_m"] or [float("nan")]
        reg = r["registered_error_m"] or [float("nan")]
        print(f"{r['scenario']:<16} {r['robot']:<5} {r['localiser']:<9} "
              f"{r['wall_s_median']:7.1f} {r['mission_s']:9.1f} {r['ratio']:6.2f} "
              f"{r['frames']:6d} {r['inspected']:4d} {r['found']:2d}/{r['truth']:<2d} "
              f"{statistics.median(reg):7.2f} {max(reg):7.2f} "
              f"{statistics.median(err):7.2f} {max(err):7.2f} | "
              + " ".join(f"{r['costs_s'][c]:8.2f}" for c in costs) + " | "
              + " ".join(f"{r['phases_s'][p]:10.2f}" for p in phases))


if __name__ == "__main__":
    main()
