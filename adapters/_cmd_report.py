"""``lsg report MISSION --out FILE.html``: the mission analysis as one self-contained page."""

from __future__ import annotations

import argparse
from collections.abc import Mapping

__all__ = ["register"]


def _report(args: argparse.Namespace) -> int:
    from adapters.analysis import write_report

    report = write_report(args.mission, args.out, timeout=args.timeout,
                          engine=getattr(args, "engine", None))
    print(f"wrote {report.path} ({report.figures} figures, {report.tables} tables, "
          f"{report.bytes / 1e6:.1f} MB)")
    return 0


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg report``."""
    p = commands.add_parser(
        "report", help="run the mission-analysis notebook on a mission and write one HTML file",
        description="Executes notebooks/mission_analysis.py on MISSION (figures, Table I, "
                    "phases) and writes a self-contained HTML file (figures embedded).")
    p.add_argument("mission", metavar="MISSION", help="mission directory")
    p.add_argument("--out", required=True, metavar="FILE.html", help="the HTML file to write")
    p.add_argument("--timeout", type=float, default=300.0, metavar="S",
                   help="seconds a notebook cell may run (default 300)")
    p.set_defaults(handler=_report)
