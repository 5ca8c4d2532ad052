"""``lsg console MISSION`` and ``lsg query MISSION "…"``: the operator query language.

``register(subparsers)`` adds both commands to the ``lsg`` parser. The module also runs on its
own (``python -m adapters._dsl_cli console MISSION``) with a small parser of its own.

``lsg query`` runs the statements given as arguments, or one statement a line from stdin (blank
lines and ``#`` comments skipped). With ``--json`` each statement prints one JSON object:
``{"terminal": {...}}`` for navigation, ``{"rows": [...]}`` for questions,
``{"error": {"kind", "message", "line", "column"}}`` for an error. Any error makes the exit
status 1; errors are one line (or the statement with a caret), never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Sequence
from typing import Any

from lsg_db import LSGError

__all__ = ["main", "register"]


def _robot(text: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--robot takes X,Y,Z in metres, got {text!r}") from None
    return x, y, z


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", metavar="MISSION", help="mission directory")
    p.add_argument("--writable", action="store_true",
                   help="open the mission read-write and let 'cypher' statements write")
    p.add_argument("--robot", type=_robot, default=None, metavar="X,Y,Z",
                   help="the robot's position for 'to robot' and distances (default: the base)")


def register(subparsers: Any) -> None:
    """Add the ``console`` and ``query`` commands to an argparse sub-parser group."""
    p = subparsers.add_parser(
        "console", help="the interactive query console on a mission",
        description="The operator query console: history, completion (Tab), highlighting, "
                    "tables. Type .help inside.")
    _common(p)
    p.set_defaults(func=cmd_console)

    q = subparsers.add_parser(
        "query", help="run query-language statements on a mission",
        description="Run statements (arguments, or one a line from stdin) on a mission.")
    _common(q)
    q.add_argument("statements", nargs="*", metavar="STATEMENT",
                   help="statements to run; none (or '-') reads them from stdin")
    q.add_argument("--json", action="store_true", help="one JSON object per statement")
    q.set_defaults(func=cmd_query)


def _handle(args: argparse.Namespace) -> Any:
    from ._console import MissionHandle

    return MissionHandle(args.mission, engine=getattr(args, "engine", None),
                         writable=args.writable, robot=args.robot)


def cmd_query(args: argparse.Namespace) -> int:
    from ._console import iter_statements, print_error, run_statement

    statements: list[str] = list(args.statements)
    if not statements or statements == ["-"]:
        statements = list(iter_statements(sys.stdin))
    handle = _handle(args)
    ok = True
    try:
        for text in statements:
            ok = run_statement(handle, text, out=sys.stdout, err=sys.stderr,
                               as_json=args.json) and ok
    except LSGError as exc:  # opening the mission failed
        print_error(exc, sys.stdout if args.json else sys.stderr, as_json=args.json)
        return 1
    finally:
        with contextlib.suppress(LSGError):
            handle.close()
    return 0 if ok else 1


def cmd_console(args: argparse.Namespace) -> int:
    from ._console import print_error, run_console

    handle = _handle(args)
    try:
        return run_console(handle)
    except LSGError as exc:
        print_error(exc)
        return 1
    finally:
        with contextlib.suppress(LSGError):
            handle.close()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m adapters._dsl_cli console|query …``: the ``lsg`` command line itself."""
    from ._cli import main as lsg_main

    return lsg_main(argv)


if __name__ == "__main__":
    sys.exit(main())
