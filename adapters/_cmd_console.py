"""``lsg console MISSION``: the interactive operator query console.

:func:`add_mission_arguments` gives ``lsg query`` the same mission arguments.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping

__all__ = ["add_mission_arguments", "register", "robot_position", "timeout_seconds"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg console``."""
    p = commands.add_parser(
        "console", help="the interactive query console on a mission",
        description="The operator query console: history, completion (Tab), highlighting, "
                    "tables. Type .help inside.")
    add_mission_arguments(p)
    p.set_defaults(handler=run)


def robot_position(text: str) -> tuple[float, float, float]:
    """``--robot X,Y,Z`` as three floats (an argparse ``type``).

    >>> robot_position("12.4,3.1,0.7")
    (12.4, 3.1, 0.7)
    """
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--robot takes X,Y,Z in metres, got {text!r}") from None
    return x, y, z


#: The longest ``--timeout``: a week.
MAX_TIMEOUT_S = 604_800


def timeout_seconds(text: str) -> float:
    """``--timeout SECONDS``: a positive, finite number (an argparse ``type``).

    >>> timeout_seconds("2.5")
    2.5
    """
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0 < value <= MAX_TIMEOUT_S):
        raise argparse.ArgumentTypeError(f"--timeout takes a number of seconds above 0 and at "
                                         f"most {MAX_TIMEOUT_S} (a week), got {text[:40]!r}")
    return value


def add_mission_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments ``lsg console`` and ``lsg query`` share: the mission and how to open it."""
    parser.add_argument("mission", metavar="MISSION", help="mission directory")
    parser.add_argument("--writable", action="store_true",
                        help="open the mission read-write and let 'cypher' statements write")
    parser.add_argument("--robot", type=robot_position, default=None, metavar="X,Y,Z",
                        help="the robot's position for 'to robot', distances and 'path to' "
                             "(default: the base)")
    parser.add_argument("--timeout", type=timeout_seconds, default=None, metavar="SECONDS",
                        help="interrupt a statement's engine query after this many seconds "
                             "(default: the engine configuration's, 60)")


def run(args: argparse.Namespace) -> int:
    """Handler of ``lsg console``."""
    from ._console import open_handle, run_console

    handle = open_handle(args)
    try:
        return run_console(handle)
    finally:
        handle.close()
