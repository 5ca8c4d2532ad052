"""``lsg info MISSION [--json]``: a mission's manifest and per-layer counts.

:func:`format_lsg` is the human summary that ``lsg example`` prints too.

>>> print(format_lsg(store).splitlines()[1])
layer      order   union    size  graphs
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from dataclasses import asdict

from lsg_db import EdgeKind, Layer, LSGView, MissionStore, Status

__all__ = ["format_lsg", "register"]


def register(commands: argparse._SubParsersAction[argparse.ArgumentParser],
             groups: Mapping[str, argparse._SubParsersAction[argparse.ArgumentParser]]) -> None:
    """Add ``lsg info``."""
    p = commands.add_parser("info", help="print a mission's manifest and per-layer counts",
                            description="Print a mission's manifest, the order and size of "
                                        "each layer and its Target graph.")
    p.add_argument("dir", metavar="MISSION", help="mission directory")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (manifest and layers) instead of the summary")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``lsg info``."""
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


def format_lsg(store: LSGView) -> str:
    """A human summary of a mission's LSG: per-layer counts and the Target graph.

    Parameters
    ----------
    store
        A mission (its manifest heads the summary) or any view of one (``store.at(t)``).
    """
    lines = []
    if isinstance(store, MissionStore):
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
        if kind is not EdgeKind.SYMBOLIC:
            lines.append(f"  {u} — {v}: {kind.value} edge, {w:.3f} m")
    pruned = store.targets(Status.PRUNED)
    if pruned:
        lines.append(f"  pruned detections: {', '.join(pruned)}")
    return "\n".join(lines)
