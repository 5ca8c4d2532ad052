"""``lsg query MISSION "STATEMENT"... [--json]``: run operator statements on a mission.

The statements are the arguments, or one a line from stdin (blank lines and ``#`` comments
skipped; an error names the line of stdin it is on). With ``--json`` each statement prints one
JSON object: ``{"terminal": {...}}`` for navigation, ``{"route": {...}}`` for ``path to``,
``{"rows": [...]}`` for questions and ``{"error": {"type", "message", "kind", "line",
"column"}}`` for a statement that failed. A failed statement does not stop the others; the exit
status is 1 when any failed. A mission that cannot be opened is the command's own error (one
line, exit 1). Ctrl-C cancels the running statement's engine query and exits 130.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping

from ._cmd_console import add_mission_arguments

__all__ = ["register"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg query``."""
    p = commands.add_parser(
        "query", help="run query-language statements on a mission",
        description="Run statements (arguments, or one a line from stdin) on a mission.")
    add_mission_arguments(p)
    p.add_argument("statements", nargs="*", metavar="STATEMENT",
                   help="statements to run; none (or '-') reads them from stdin")
    p.add_argument("--json", action="store_true", help="print one JSON object per statement")
    p.set_defaults(handler=run, more_positionals="statements")  # statements after --json too


def run(args: argparse.Namespace) -> int:
    """Handler of ``lsg query``."""
    from ._console import numbered_statements, open_handle, run_statement

    # (lines before the statement in its script, the statement): stdin keeps its line numbers
    statements: list[tuple[int, str]] = [(0, text) for text in args.statements]
    if not statements or args.statements == ["-"]:
        statements = [(number - 1, text) for number, text in numbered_statements(sys.stdin)]
    handle = open_handle(args)
    ok = True
    try:
        for offset, text in statements:
            ok = run_statement(handle, text, out=sys.stdout, err=sys.stderr,
                               as_json=args.json, prefix="lsg: error: ",
                               line_offset=offset) and ok
    finally:
        handle.close()
    return 0 if ok else 1
