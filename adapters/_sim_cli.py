"""``lsg sim ...``: simulator commands (``snapshot``)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["main", "overlook_pose", "register", "snapshot"]


def register(subparsers: Any) -> None:
    """Add the ``sim`` command and its sub-commands to an argparse sub-parser group."""
    sim_p = subparsers.add_parser("sim", help="pybullet simulator tools",
                                  description="pybullet simulator tools")
    sim_sub = sim_p.add_subparsers(dest="sim_command", metavar="COMMAND", required=True)
    snap = sim_sub.add_parser(
        "snapshot",
        help="render RGB, depth and part segmentation of a scenario to PNG files",
        description="Render RGB, depth and colourised part segmentation of a scenario to "
                    "DIR/rgb.png, DIR/depth.png and DIR/segmentation.png.",
    )
    snap.add_argument("scenario", metavar="SCENARIO",
                      help="small-city, campus-two-cars, random[:SEED[:N_TARGETS[:EXTENT]]] "
                           "or showroom[:car|truck|house]")
    snap.add_argument("--out", required=True, type=Path, metavar="DIR",
                      help="directory to write the PNG files to (created if missing)")
    snap.add_argument("--pose", metavar="X,Y,Z,YAW", default=None,
                      help="camera position (m) and heading (degrees); "
                           "default: overlooking the scene")
    snap.add_argument("--pitch", type=float, default=20.0, metavar="DEG",
                      help="downward tilt of the camera with --pose (default 20)")
    snap.add_argument("--seed", type=int, default=None, help="scenario seed (default 0)")
    snap.add_argument("--width", type=int, default=640, help="image width (default 640)")
    snap.add_argument("--height", type=int, default=480, help="image height (default 480)")
    snap.add_argument("--hfov", type=float, default=87.0, metavar="DEG",
                      help="horizontal field of view (default 87, a RealSense D455)")
    snap.add_argument("--shadow", action="store_true", help="render shadows (slower)")
    snap.set_defaults(func=snapshot)


def _parse_pose(text: str) -> tuple[float, float, float, float]:
    parts = text.split(",")
    if len(parts) != 4:
        raise ValueError(f"--pose must be X,Y,Z,YAW (4 numbers), got {text!r}")
    try:
        x, y, z, yaw = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--pose must be X,Y,Z,YAW (4 numbers), got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, z, yaw)):
        raise ValueError(f"--pose must be finite numbers, got {text!r}")
    return x, y, z, yaw


def overlook_pose(extent: float) -> NDArray[np.float64]:
    """A camera pose high above a corner of the world, looking at its centre."""
    from sim import look_at

    eye = np.array([-0.25 * extent, -0.3 * extent, 0.75 * extent])
    return look_at(eye, np.array([0.0, 0.0, 0.0]))


def _heading_pose(x: float, y: float, z: float, yaw_deg: float, pitch_deg: float
                  ) -> NDArray[np.float64]:
    from sim import look_at

    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    eye = np.array([x, y, z])
    fwd = np.array([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch),
                    -math.sin(pitch)])
    return look_at(eye, eye + fwd)


def snapshot(args: argparse.Namespace) -> int:
    """Handler of ``lsg sim snapshot``; returns the exit code."""
    try:
        from PIL import Image

        import sim
    except ImportError as exc:
        print(f"lsg sim snapshot: error: {exc}", file=sys.stderr)
        return 2
    try:
        sc = sim.scenario(args.scenario, seed=args.seed)
        if args.width < 1 or args.height < 1:
            raise ValueError(f"image size must be positive, got {args.width}x{args.height}")
        if args.pose is None:
            pose = overlook_pose(sc.extent)
        else:
            pose = _heading_pose(*_parse_pose(args.pose), args.pitch)
        camera = sim.CameraModel.from_hfov(args.width, args.height, args.hfov,
                                           far=max(60.0, 3.0 * sc.extent), shadow=args.shadow)
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        with sim.World(sc) as world:
            img = camera.render(world, pose)
            seg = sim.colourise_segmentation(world, img.object_ids, img.link_ids)
        files = {
            "rgb.png": img.rgb,
            "depth.png": sim.colourise_depth(img.depth),
            "segmentation.png": seg,
        }
        for name, arr in files.items():
            Image.fromarray(np.ascontiguousarray(arr)).save(out / name)
    except (ValueError, OSError, sim.SimError) as exc:
        print(f"lsg sim snapshot: error: {exc}", file=sys.stderr)
        return 2
    parts = int(np.unique(img.object_ids.astype(np.int64) * 4096 + img.link_ids + 1).size)
    print(f"wrote {', '.join(str(out / n) for n in files)} "
          f"({args.width}x{args.height}, {parts} segments)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the ``sim`` commands standalone: ``python -m adapters._sim_cli snapshot ...``."""
    parser = argparse.ArgumentParser(prog="python -m adapters._sim_cli")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    register(sub)
    args = parser.parse_args(["sim", *(sys.argv[1:] if argv is None else argv)])
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
