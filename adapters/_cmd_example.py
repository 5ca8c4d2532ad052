"""``lsg example two-car MISSION [--force] [--no-images]``: write the paper's two-car mission."""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path

from lsg_db import build_two_car_example, remove_mission

from ._cmd_info import format_lsg

__all__ = ["register"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg example``."""
    p = commands.add_parser("example", help="write an example mission",
                            description="Write an example mission and print its LSG.")
    p.add_argument("name", choices=("two-car",),
                   help="which example: two-car, the paper's field run around two cars")
    p.add_argument("dir", metavar="MISSION", help="mission directory to create")
    p.add_argument("--force", action="store_true",
                   help="replace a mission already there (never a directory that is not one, "
                        "nor a mission a writer holds)")
    p.add_argument("--no-images", action="store_true", help="skip the image files")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``lsg example``."""
    out = Path(args.dir)
    if args.force and out.exists():
        remove_mission(out)  # refuses a directory that is not a mission, or a held one
    with build_two_car_example(out, engine=args.engine, images=not args.no_images) as store:
        print(format_lsg(store))
        print(f"wrote {out}")
    return 0
