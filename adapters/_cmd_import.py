"""``lsg import DATASET MISSION [--mission-id ID]``: a new mission from a Parquet dataset."""

from __future__ import annotations

import argparse
from collections.abc import Mapping

from lsg_db import import_parquet

__all__ = ["register"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg import``."""
    p = commands.add_parser("import", help="create a mission from a Parquet dataset",
                            description="Create a new mission from a dataset that "
                                        "'lsg export' wrote.")
    p.add_argument("dataset", metavar="DATASET", help="dataset directory to read")
    p.add_argument("dir", metavar="MISSION", help="new mission directory to create")
    p.add_argument("--mission-id", default=None,
                   help="which mission of the dataset (needed when it holds several)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``lsg import``."""
    with import_parquet(args.dataset, args.dir, mission_id=args.mission_id,
                        engine=args.engine) as store:
        print(f"imported {store.manifest.params.get('imported_from')} into {store.path} "
              f"as mission {store.mission_id}")
    return 0
