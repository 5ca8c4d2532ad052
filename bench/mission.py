"""Mission benchmark: wall time of whole FLIE missions per scenario and robot, split by phase
and by cost (rendering, ranging, perception, store writes, planning, motion), frames, and the
mission-time / wall-time ratio. Prints JSON, then a table.

    .venv/bin/python bench/mission.py                       # small-city and campus, spot + uav
    .venv/bin/python bench/mission.py --scenario campus-two-cars --robot spot --repeat 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any


def one(scenario: str, robot: str, seed: int, noise: str, root: Path) -> dict[str, Any]:
    from adapters._cmd_mission import MissionRun
    from lsg_db import MissionStore, Status

    out = root / f"{scenario.replace(':', '_')}-{robot}-{time.perf_counter_ns()}"
    params = {"scenario": scenario, "seed": seed, "robot": robot, "segmenter": "gt",
              "noise": noise, "then": []}
    start = time.perf_counter()
    store = MissionStore.create(out, scenario=scenario, params={"mission": params})
    run = MissionRun(params, store, resume=False)
    setup = time.perf_counter() - start
    try:
        run.loop.run()
        wall = time.perf_counter() - start
        loop = run.loop
        return {
            "scenario": scenario, "robot": robot, "seed": seed, "noise": noise,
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
    args = parser.parse_args()
    scenarios = args.scenario or ["small-city", "campus-two-cars"]
    robots = args.robot or ["spot", "uav"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="lsg-bench-mission-") as tmp:
        for scenario in scenarios:
            for robot in robots:
                runs = [one(scenario, robot, args.seed, args.noise, Path(tmp))
                        for _ in range(args.repeat)]
                runs.sort(key=lambda r: r["wall_s"])
                median = runs[len(runs) // 2]
                median["wall_s_runs"] = [r["wall_s"] for r in runs]
                median["wall_s_median"] = statistics.median(r["wall_s"] for r in runs)
                rows.append(median)
    print(json.dumps({"benchmark": "mission", "rows": rows}, indent=2))
    costs = list(rows[0]["costs_s"]) if rows else []
    phases = [p for p in (rows[0]["phases_s"] if rows else {}) if p != "done"]
    head = (f"{'scenario':<16} {'robot':<5} {'wall s':>7} {'mission s':>9} {'ratio':>6} "
            f"{'frames':>6} {'insp':>4} | " + " ".join(f"{c[:8]:>8}" for c in costs) + " | "
            + " ".join(f"{p[:10]:>10}" for p in phases))
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['scenario']:<16} {r['robot']:<5} {r['wall_s_median']:7.1f} "
              f"{r['mission_s']:9.1f} {r['ratio']:6.2f} {r['frames']:6d} {r['inspected']:4d} | "
              + " ".join(f"{r['costs_s'][c]:8.2f}" for c in costs) + " | "
              + " ".join(f"{r['phases_s'][p]:10.2f}" for p in phases))


if __name__ == "__main__":
    main()
