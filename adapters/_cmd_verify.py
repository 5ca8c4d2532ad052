"""``lsg verify MISSION [--repair] [--json]``: check a mission against the store's invariants.

Exit 0 when the mission is sound, 1 when it breaks any invariant (each one is listed), so a
script can gate on it. ``--repair`` first does the repairs that lose nothing (an unfinished
checkpoint, a killed frame's image files) and then verifies.

>>> from adapters._cli import main
>>> main(["verify", str(tmp / "nowhere")])
1
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping

from lsg_db import repair_mission, verify_mission

__all__ = ["register"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg verify``."""
    p = commands.add_parser(
        "verify", help="check a mission's invariants; exit 1 naming each violation",
        description="Check a mission directory without writing to it: its files, mission.json "
                    "against the database, every node (ids, parents, finite positions, unit "
                    "quaternions), every edge (inside one local graph), images and meshes. "
                    "Exit 0 when sound, 1 listing each violation.")
    p.add_argument("dir", metavar="MISSION", help="mission directory to check")
    p.add_argument("--repair", action="store_true",
                   help="first repair what loses nothing (complete an unfinished checkpoint, "
                        "finish or remove a killed frame's images), then check; takes the "
                        "writer lock")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object {mission, ok, repaired, violations}")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``lsg verify``."""
    repaired = repair_mission(args.dir, engine=args.engine) if args.repair else []
    # in a child process: a damaged page can crash the engine natively
    violations = verify_mission(args.dir, engine=args.engine, isolate=True)
    if args.json:
        print(json.dumps({
            "mission": str(args.dir),
            "ok": not violations,
            "repaired": repaired,
            "violations": [{"invariant": v.invariant.value, "where": v.where,
                            "message": v.message, "repairable": v.repairable}
                           for v in violations],
        }, indent=2))
        return 1 if violations else 0
    for line in repaired:
        print(f"repaired: {line}")
    if not violations:
        print(f"{args.dir}: ok")
        return 0
    print(f"{args.dir}: {len(violations)} violation(s)")
    for v in violations:
        print(f"  {v}")
    if any(v.repairable for v in violations):
        print(f"some can be repaired: lsg verify --repair {args.dir}")
    return 1
