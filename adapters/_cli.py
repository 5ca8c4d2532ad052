"""The ``lsg`` command line.

Every command prints one clear line and exits non-zero on a bad input or a failure; it never
shows a traceback for an error it knows (``LSG_DEBUG=1`` shows them anyway).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

__all__ = ["format_lsg", "main"]

_COMMAND_MODULES = ("_cmd_report", "_cmd_viz", "_cmd_fleet")


def format_lsg(store: object) -> str:
    """A human summary of a mission's LSG: per-layer counts and the Target graph."""
    import lsg_db
    from lsg_db import Layer, Status

    assert isinstance(store, lsg_db.LSGView)
    lines = []
    if isinstance(store, lsg_db.MissionStore):
        m = store.manifest
        lines.append(
            f"mission {m.mission_id}  engine {m.engine} {m.engine_version}  "
            f"schema v{m.schema_version}"
            f"  scenario {m.scenario or '-'}  created {m.created}"
        )
    lines.append(f"{'layer':<8} {'order':>7} {'union':>7} {'size':>7} {'graphs':>7}")
    for layer, s in store.stats().items():
        lines.append(
            f"{layer.value:<8} {s.order:>7} {s.order_union:>7} {s.size:>7} {s.local_graphs:>7}"
        )
    target_graph = store.local_graph(Layer.TARGET)
    lines.append(f"Target graph of {target_graph.parent}: {target_graph.order} nodes, "
                 f"{target_graph.size} edges")
    for target in target_graph.children:
        status = store.status(target)
        x, y, z = target_graph.position_of(target)
        detail = ""
        if status is Status.INSPECTED:
            levels = store.local_graph(Layer.LEVEL, target)
            poses = [store.local_graph(Layer.POSE, lv) for lv in levels.children]
            n_poses = sum(g.order - 1 for g in poses)
            n_features = sum(
                store.local_graph(Layer.FEATURE, p).order - 1 for g in poses for p in g.children
            )
            detail = (f"  {len(levels.children)} level(s), {n_poses} poses, "
                      f"{n_features} features")
        lines.append(f"  Target-{status.letter}-{target:<12} at ({x:7.2f}, {y:7.2f}, {z:5.2f})"
                     f"{detail}")
    for u, v, kind, w in target_graph.edges():
        if kind is not lsg_db.EdgeKind.SYMBOLIC:
            lines.append(f"  {u} — {v}: {kind.value} edge, {w:.3f} m")
    pruned = store.targets(Status.PRUNED)
    if pruned:
        lines.append(f"  pruned detections: {', '.join(pruned)}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- commands
def _cmd_example(args: argparse.Namespace) -> int:
    from lsg_db import build_two_car_example

    out = Path(args.dir)
    if args.force and out.exists():
        if not (out / "mission.json").is_file():
            print(f"lsg: error: {out} exists and is not a mission; not removing it",
                  file=sys.stderr)
            return 1
        shutil.rmtree(out)
    with build_two_car_example(out, engine=args.engine, images=not args.no_images) as store:
        print(format_lsg(store))
        print(f"wrote {out}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from lsg_db import MissionStore

    with MissionStore.open(args.dir, read_only=True, engine=args.engine) as store:
        if args.json:
            print(json.dumps({
                "manifest": asdict(store.manifest),
                "layers": {layer.value: {"order": s.order, "order_union": s.order_union,
                                         "size": s.size, "local_graphs": s.local_graphs}
                           for layer, s in store.stats().items()},
            }, indent=2))
        else:
            print(format_lsg(store))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from lsg_db import MissionStore, export_parquet

    with MissionStore.open(args.dir, read_only=True, engine=args.engine) as store:
        out = export_parquet(store, args.parquet, embed_images=args.embed_images)
        print(f"exported mission {store.mission_id} to {out}")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from lsg_db import import_parquet

    with import_parquet(args.dataset, args.dir, mission_id=args.mission_id,
                        engine=args.engine) as store:
        print(f"imported {store.manifest.params.get('imported_from')} into {store.path} "
              f"as mission {store.mission_id}")
    return 0


def _cmd_migrate(args: argparse.Namespace) -> int:
    from lsg_db import migrate_mission

    steps = migrate_mission(args.dir, engine=args.engine)
    print(f"{args.dir}: {'up to date' if not steps else f'{steps} migration step(s) applied'}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lsg", description="Layered Semantic Graph missions: build, inspect, export.")
    parser.add_argument("--engine", choices=("ladybug", "kuzu"), default=None,
                        help="storage engine (default: $LSG_ENGINE or ladybug)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("example", help="write an example mission")
    p.add_argument("name", choices=("two-car",), help="which example")
    p.add_argument("dir", help="mission directory to create")
    p.add_argument("--force", action="store_true", help="replace an existing mission there")
    p.add_argument("--no-images", action="store_true", help="skip the image files")
    p.set_defaults(func=_cmd_example)

    p = sub.add_parser("info", help="print a mission's manifest and per-layer counts")
    p.add_argument("dir")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("export", help="export a mission to a Parquet dataset")
    p.add_argument("dir")
    p.add_argument("--parquet", required=True, metavar="OUT", help="dataset directory")
    p.add_argument("--embed-images", action="store_true",
                   help="put image bytes in the tables instead of copying the files")
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("import", help="create a mission from a Parquet dataset")
    p.add_argument("dataset")
    p.add_argument("dir", help="new mission directory")
    p.add_argument("--mission-id", default=None, help="which mission of the dataset")
    p.set_defaults(func=_cmd_import)

    p = sub.add_parser("migrate", help="upgrade a mission to this lsg-db's schema version")
    p.add_argument("dir")
    p.set_defaults(func=_cmd_migrate)

    for name in _COMMAND_MODULES:  # modules under the command-line contract
        importlib.import_module(f"adapters.{name}").register(sub, {})
    from adapters._dsl_cli import register as register_dsl

    register_dsl(sub)
    if importlib.util.find_spec("adapters._sim_cli") is not None:
        from adapters._sim_cli import register

        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``lsg``; returns the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    from lsg_db import LSGError

    try:
        handler = getattr(args, "handler", None) or args.func
        code: int = handler(args)
    except LSGError as exc:
        if os.environ.get("LSG_DEBUG"):
            raise
        print(f"lsg: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        if os.environ.get("LSG_DEBUG"):
            raise
        print(f"lsg: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main())
