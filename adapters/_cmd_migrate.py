"""``lsg migrate MISSION``: upgrade a mission to this lsg-db's schema version."""

from __future__ import annotations

import argparse
from collections.abc import Mapping

from lsg_db import migrate_mission

__all__ = ["register"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg migrate``."""
    p = commands.add_parser("migrate", help="upgrade a mission to this lsg-db's schema version",
                            description="Apply the schema migrations a mission lacks, in place.")
    p.add_argument("dir", metavar="MISSION", help="mission directory to upgrade")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``lsg migrate``."""
    steps = migrate_mission(args.dir, engine=args.engine)
    print(f"{args.dir}: {'up to date' if not steps else f'{steps} migration step(s) applied'}")
    return 0
