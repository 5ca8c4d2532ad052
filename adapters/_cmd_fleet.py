"""``lsg fleet DATASET "SQL"``: DuckDB over a Parquet dataset of many missions."""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from typing import Any

__all__ = ["register"]


def _cell(value: Any) -> str:
    if value is None:
        return "NULL"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _fleet(args: argparse.Namespace) -> int:
    from adapters.analysis import fleet_query

    table = fleet_query(args.dataset, args.sql)
    rows = table.to_pylist()
    if args.json:
        print(json.dumps({"columns": table.column_names, "rows": rows}, default=str))
        return 0
    cells = [table.column_names] + [[_cell(r[c]) for c in table.column_names] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(table.column_names))]
    for k, row in enumerate(cells):
        print("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip())
        if k == 0:
            print("  ".join("-" * w for w in widths))
    print(f"({len(rows)} row{'s' if len(rows) != 1 else ''})")
    return 0


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg fleet``."""
    p = commands.add_parser(
        "fleet", help="run DuckDB SQL over a Parquet dataset of many missions",
        description="Every table folder of the dataset is a view of that name (missions, "
                    "agent, target, level, pose, feature, missionevent, target_edge, ...) with "
                    "a mission_id column.")
    p.add_argument("dataset", metavar="DATASET", help="Parquet dataset directory")
    p.add_argument("sql", metavar="SQL",
                   help="the query, e.g. \"SELECT mission_id, count(*) FROM target GROUP BY ALL\"")
    p.add_argument("--json", action="store_true", help="one JSON object: columns and rows")
    p.set_defaults(handler=_fleet)
