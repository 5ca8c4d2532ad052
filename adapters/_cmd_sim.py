"""``lsg sim snapshot SCENARIO --out DIR``: render a simulated scene to PNG files.

The ``sim`` group itself belongs to :mod:`adapters._cli`; other modules add their own ``lsg sim``
commands to ``groups["sim"]``. The simulator (the ``sim`` extra) is imported when the command
runs, so ``lsg --help`` works without pybullet and a missing extra is one error line.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["camera_pose", "overlook_pose", "register"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg sim snapshot``."""
    snap = groups["sim"].add_parser(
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
    snap.add_argument("--pose", metavar="X,Y,Z,YAW", default=None, type=camera_pose,
                      help="camera position (m) and heading (degrees); "
                           "default: overlooking the scene")
    snap.add_argument("--pitch", type=float, default=20.0, metavar="DEG",
                      help="downward tilt of the camera with --pose (default 20)")
    snap.add_argument("--seed", type=int, default=None, help="scenario seed (default 0)")
    snap.add_argument("--width", type=_positive, default=640, metavar="PX",
                      help="image width in pixels (default 640)")
    snap.add_argument("--height", type=_positive, default=480, metavar="PX",
                      help="image height in pixels (default 480)")
    snap.add_argument("--hfov", type=float, default=87.0, metavar="DEG",
                      help="horizontal field of view (default 87, a RealSense D455)")
    snap.add_argument("--shadow", action="store_true", help="render shadows (slower)")
    snap.set_defaults(handler=snapshot)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def camera_pose(text: str) -> tuple[float, float, float, float]:
    """``--pose X,Y,Z,YAW`` as four finite floats (an argparse ``type``).

    >>> camera_pose("0,-6,1.5,90")
    (0.0, -6.0, 1.5, 90.0)
    """
    parts = text.split(",")
    try:
        if len(parts) != 4:
            raise ValueError
        x, y, z, yaw = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--pose must be X,Y,Z,YAW (4 numbers), got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, z, yaw)):
        raise argparse.ArgumentTypeError(f"--pose must be finite numbers, got {text!r}")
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
    """Handler of ``lsg sim snapshot``; simulator errors (``sim.SimError``) go to ``lsg``."""
    from PIL import Image

    import sim

    sc = sim.scenario(args.scenario, seed=args.seed)
    if args.pose is None:
        pose = overlook_pose(sc.extent)
    else:
        x, y, z, yaw = args.pose
        pose = _heading_pose(x, y, z, yaw, args.pitch)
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
    parts = int(np.unique(img.object_ids.astype(np.int64) * 4096 + img.link_ids + 1).size)
    print(f"wrote {', '.join(str(out / n) for n in files)} "
          f"({args.width}x{args.height}, {parts} segments)")
    return 0
