"""``lsg export MISSION --parquet OUT [--embed-images]``: a mission as a Parquet dataset."""

from __future__ import annotations

import argparse
from collections.abc import Mapping

from lsg_db import MissionStore, export_parquet

__all__ = ["register"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg export``."""
    p = commands.add_parser(
        "export", help="export a mission to a Parquet dataset",
        description="Export a mission to a Parquet dataset, Hive-partitioned by mission id "
                    "(readable by DuckDB, polars, pandas and 'lsg import').")
    p.add_argument("dir", metavar="MISSION", help="mission directory to export")
    p.add_argument("--parquet", required=True, metavar="OUT", help="dataset directory to write")
    p.add_argument("--embed-images", action="store_true",
                   help="put image bytes in the tables instead of copying the files")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``lsg export``."""
    with MissionStore.open(args.dir, read_only=True, engine=args.engine) as store:
        out = export_parquet(store, args.parquet, embed_images=args.embed_images)
        print(f"exported mission {store.mission_id} to {out}")
    return 0
