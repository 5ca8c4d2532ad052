"""The Spot link: the simulated Spot over the Spot SDK against the direct simulator robot.

Starts ``lsg sim spot-server campus-two-cars`` on 127.0.0.1 (a subprocess, TLS, the stock SDK
on the client side) and measures: a robot-state round trip, a robot-command round trip
(stop command + one feedback call), an RGB + depth capture (RAW), and a fixed sequence of
moves and captures through ``SpotRobot`` against the same sequence on ``SimRobot``
(wall-time ratio; the server walks ``--time-scale`` times faster than Spot so the figure is
the link's overhead, not Spot's walking time). With ``--missions N`` (default 1) it also
times ``lsg mission run --spot`` (campus-two-cars, seed 0, ``--noise none``, a 320x240 camera
and the server's simulated LiDAR) against ``lsg mission run campus-two-cars`` on the direct
simulator robot: the ``wall_s`` of each mission's report, median of N; the server walks
``--mission-time-scale`` times faster than Spot (default 50).

Run ``python bench/spot.py [--repeats N] [--time-scale X] [--missions N]``; prints JSON, then
a table.
Each figure is the median over the calls or repeats.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

_LINE = re.compile(r"^spot-server listening on 127\.0\.0\.1:(\d+) ca=(.+)$")
SEQUENCE = [(3.0, 1.0, math.pi / 4), (4.0, -2.0, 0.0), (1.0, -3.0, -math.pi / 2),
            (-2.0, -1.0, math.pi), (-1.0, 2.0, math.pi / 2), (0.0, 0.0, 0.0)]


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    return np.array([x, y, 0.0, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def _start_server(certs: Path, time_scale: float, *extra: str
                  ) -> tuple[subprocess.Popen[str], int, Path]:
    cmd = [sys.executable, "-m", "adapters._cmd_spot", "campus-two-cars", "--port", "0",
           "--certs", str(certs), "--time-scale", str(time_scale), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    box: list[str] = []
    t = threading.Thread(target=lambda: box.append(proc.stdout.readline()),  # type: ignore[union-attr]
                         daemon=True)
    t.start()
    t.join(60)
    m = _LINE.match(box[0].strip()) if box else None
    if m is None:
        proc.kill()
        raise RuntimeError(f"spot-server did not start: {box!r}")
    return proc, int(m.group(1)), Path(m.group(2))


def _median_ms(fn: Callable[[], object], n: int) -> float:
    fn()  # warm up
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000.0 * statistics.median(times)


def _sequence(robot: Any) -> float:
    t = time.perf_counter()
    for x, y, yaw in SEQUENCE:
        robot.move_to(_pose(x, y, yaw))
        robot.capture()
    return time.perf_counter() - t


def run(repeats: int = 3, calls: int = 30, time_scale: float = 1000.0) -> dict[str, Any]:
    """Measure and return the figures."""
    from bosdyn.client.image import ImageClient, build_image_request
    from bosdyn.client.robot_command import RobotCommandBuilder, RobotCommandClient
    from bosdyn.client.robot_state import RobotStateClient

    from adapters.sim_robot import SimRobot
    from adapters.spot import DEPTH_SOURCE, RGB_SOURCE, SpotRobot

    res: dict[str, Any] = {"scenario": "campus-two-cars", "repeats": repeats, "calls": calls,
                           "time_scale": time_scale, "python": platform.python_version(),
                           "machine": platform.machine(), "image": "640x480 RGB + depth"}
    os.environ.setdefault("BOSDYN_CLIENT_USERNAME", "user")
    os.environ.setdefault("BOSDYN_CLIENT_PASSWORD", "password")
    with tempfile.TemporaryDirectory(prefix="lsg-bench-spot-") as tmp:
        proc, port, ca = _start_server(Path(tmp), time_scale)
        try:
            t = time.perf_counter()
            robot = SpotRobot("127.0.0.1", port=port, ca=ca)
            res["open_ms"] = 1000.0 * (time.perf_counter() - t)
            with robot:
                sdk = robot.robot  # the SDK's own clients, the ones SpotRobot uses
                state = sdk.ensure_client(RobotStateClient.default_service_name)
                command = sdk.ensure_client(RobotCommandClient.default_service_name)
                images = sdk.ensure_client(ImageClient.default_service_name)
                res["robot_state_rtt_ms"] = _median_ms(
                    lambda: state.get_robot_state(timeout=5), calls)

                def stop_and_feedback() -> None:
                    cid = command.robot_command(RobotCommandBuilder.stop_command(), timeout=5)
                    command.robot_command_feedback(cid, timeout=5)

                res["command_rtt_ms"] = _median_ms(stop_and_feedback, calls)
                reqs = [build_image_request(RGB_SOURCE, image_format=2, pixel_format=3),
                        build_image_request(DEPTH_SOURCE, image_format=2, pixel_format=5)]
                res["get_image_rgb_depth_ms"] = _median_ms(
                    lambda: images.get_image(reqs, timeout=10), max(5, calls // 3))
                res["capture_frame_ms"] = _median_ms(robot.capture, max(5, calls // 3))
                spot_s = [_sequence(robot) for _ in range(repeats)]
            sim_robot = SimRobot.launch("campus-two-cars")
            try:
                sim_robot.capture()
                sim_s = [_sequence(sim_robot) for _ in range(repeats)]
            finally:
                sim_robot.close()
        finally:
            proc.terminate()
            proc.wait(10)
    res["sequence"] = f"{len(SEQUENCE)} moves + {len(SEQUENCE)} captures"
    res["sequence_spot_s"] = statistics.median(spot_s)
    res["sequence_sim_s"] = statistics.median(sim_s)
    res["sequence_ratio_spot_over_sim"] = res["sequence_spot_s"] / res["sequence_sim_s"]
    return res


def _mission_wall_s(args: list[str], out: Path) -> dict[str, Any]:
    cmd = [sys.executable, "-c", "import sys; from adapters._cli import main; "
           "sys.exit(main(sys.argv[1:]))", "mission", "run", *args, "--noise", "none",
           "--out", str(out), "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(args)}: {done.stderr[-2000:]}")
    report: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return report


def missions(n: int, time_scale: float) -> dict[str, Any]:
    """Wall seconds of the FLIE mission over Spot against the direct simulator robot."""
    os.environ.setdefault("BOSDYN_CLIENT_USERNAME", "user")
    os.environ.setdefault("BOSDYN_CLIENT_PASSWORD", "password")
    spot_s, sim_s, frames = [], [], []
    with tempfile.TemporaryDirectory(prefix="lsg-bench-spot-mission-") as tmp:
        root = Path(tmp)
        for k in range(n):
            proc, port, ca = _start_server(root / "certs", time_scale, "--seed", "0",
                                           "--camera", "320x240")
            try:
                rep = _mission_wall_s(["--spot", f"127.0.0.1:{port}", "--spot-ca", str(ca)],
                                      root / f"spot-{k}")
            finally:
                proc.terminate()
                proc.wait(10)
            spot_s.append(rep["wall_s"])
            frames.append(rep["frames"])
            rep = _mission_wall_s(["campus-two-cars", "--seed", "0"], root / f"sim-{k}")
            sim_s.append(rep["wall_s"])
            frames.append(rep["frames"])
    return {"missions": n, "mission_time_scale": time_scale, "mission_frames": frames,
            "mission_spot_wall_s": statistics.median(spot_s),
            "mission_sim_wall_s": statistics.median(sim_s),
            "mission_ratio_spot_over_sim": statistics.median(spot_s) / statistics.median(sim_s)}


def main(argv: list[str] | None = None) -> int:
    """Print the figures as JSON and as a table."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="sequence repeats (default 3)")
    parser.add_argument("--calls", type=int, default=30, help="calls per latency (default 30)")
    parser.add_argument("--time-scale", type=float, default=1000.0,
                        help="how much faster than Spot the simulated body walks (default 1000)")
    parser.add_argument("--missions", type=int, default=1,
                        help="FLIE missions to time over Spot and direct (default 1; 0: none)")
    parser.add_argument("--mission-time-scale", type=float, default=50.0,
                        help="the missions' server --time-scale (default 50)")
    args = parser.parse_args(argv)
    res = run(args.repeats, args.calls, args.time_scale)
    if args.missions > 0:
        res.update(missions(args.missions, args.mission_time_scale))
    print(json.dumps(res, indent=2))
    width = max(len(k) for k in res)
    print(f"\n{'figure (medians)':<{width}}  value")
    print(f"{'-' * width}  {'-' * 18}")
    for k, v in res.items():
        print(f"{k:<{width}}  {v:.3f}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
