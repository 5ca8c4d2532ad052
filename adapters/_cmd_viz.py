"""``lsg viz MISSION --rrd FILE.rrd``: the mission as a Rerun recording."""

from __future__ import annotations

import argparse
from collections.abc import Mapping

__all__ = ["register"]


def _viz(args: argparse.Namespace) -> int:
    from adapters.analysis import open_mission
    from adapters.viz import record_mission
    from lsg_db import ValidationError

    if args.layer_gap <= 0:
        raise ValidationError(f"--layer-gap must be positive, got {args.layer_gap}")
    with open_mission(args.mission, engine=getattr(args, "engine", None)) as store:
        rec = record_mission(store, args.rrd, layer_gap=args.layer_gap,
                             images=not args.no_images)
    counts = ", ".join(f"{layer.value} {n}" for layer, n in rec.nodes.items())
    print(f"wrote {rec.path}: {rec.times} times, nodes {counts}, {rec.images} images "
          f"(open it with `rerun {rec.path}`)")
    return 0


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg viz``."""
    p = commands.add_parser(
        "viz", help="write a mission as a Rerun recording (.rrd) on its own timeline",
        description="Each layer's nodes and edges in 3-D (lower layers beneath), the "
                    "trajectory, camera frustums and view-pose images. Needs the viz extra.")
    p.add_argument("mission", metavar="MISSION", help="mission directory")
    p.add_argument("--rrd", required=True, metavar="FILE.rrd", help="the recording to write")
    p.add_argument("--layer-gap", type=float, default=4.0, metavar="M",
                   help="metres between two layers' drawings (default 4)")
    p.add_argument("--no-images", action="store_true", help="leave the RGB images out")
    p.set_defaults(handler=_viz)
