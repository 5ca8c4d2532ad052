"""``lsg export MISSION --parquet DATASET [--embed-images] [--replace]``: a mission as its own
``mission_id=`` partition of a Parquet dataset, so one dataset holds a fleet of missions."""

from __future__ import annotations

import argparse
from collections.abc import Mapping

from lsg_db import MissionStore

from .analysis import append_mission

__all__ = ["register"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg export``."""
    p = commands.add_parser(
        "export", help="export a mission to a Parquet dataset",
        description="Export a mission to a Parquet dataset, Hive-partitioned by mission id "
                    "(readable by DuckDB, polars, pandas and 'lsg import'). An existing dataset "
                    "gains the mission as one more partition; a mission already in it is kept "
                    "unless --replace.")
    p.add_argument("dir", metavar="MISSION", help="mission directory to export")
    p.add_argument("--parquet", required=True, metavar="DATASET",
                   help="dataset directory to write or add to")
    p.add_argument("--embed-images", action="store_true",
                   help="put image bytes in the tables instead of copying the files")
    p.add_argument("--replace", action="store_true",
                   help="overwrite the mission's partitions if the dataset already holds it")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``lsg export``."""
    with MissionStore.open(args.dir, read_only=True, engine=args.engine) as store:
        out = append_mission(store, args.parquet, replace=args.replace,
                             embed_images=args.embed_images)
        print(f"exported mission {store.mission_id} to {out}")
    return 0
