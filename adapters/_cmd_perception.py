"""``lsg perception``: render labelled frames, train the segmenter, evaluate it.

torch, OpenCV and Open3D are imported by the handlers only, so building the parser needs
none of them.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

__all__ = ["register"]


def _progress(args: argparse.Namespace) -> Callable[[int, int, str], None] | None:
    from adapters.vision import ProgressBar

    if getattr(args, "json", False) or getattr(args, "quiet", False):
        return None
    bar: Callable[[int, int, str], None] = ProgressBar(every=10).update
    return bar


def _cmd_dataset(args: argparse.Namespace) -> int:
    from adapters.vision import parse_seeds, require_vision, write_dataset

    require_vision("cv2")
    seeds = parse_seeds(args.seeds)
    manifest = write_dataset(Path(args.out), args.scenario, seeds,
                             progress=_progress(args))
    n = sum(s["frames"] for s in manifest["shards"] if s["scenario"] == args.scenario)
    total = sum(s["frames"] for s in manifest["shards"])
    print(f"{args.out}: {n} frames of {args.scenario} seeds {args.seeds} "
          f"({total} frames in the dataset)")
    return 0


def _class_weight(text: str | None) -> dict[str, float]:
    """``NAME=FACTOR,...`` as a dict, or a ValidationError naming the bad entry."""
    from lsg_db import ValidationError

    out: dict[str, float] = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError(item)
            out[name.strip()] = float(value)
        except ValueError:
            raise ValidationError(f"class-weight must look like tailgate=2,headlight=1.5, got "
                                  f"{item!r} in {text!r}", field="class_weight") from None
    return out


def _cmd_train(args: argparse.Namespace) -> int:
    from adapters.vision import check_class_weight, require_vision, train_dataset

    extra = check_class_weight(_class_weight(args.class_weight))

    require_vision("torch", "cv2")
    widths = None
    if args.widths:
        try:
            widths = tuple(int(w) for w in args.widths.split(","))
        except ValueError:
            from lsg_db import ValidationError

            raise ValidationError(f"widths must look like 16,32,48,96,128, got {args.widths!r}",
                                  field="widths") from None
    res = train_dataset(Path(args.data), Path(args.out), epochs=args.epochs, batch=args.batch,
                        lr=args.lr, seed=args.seed, max_steps=args.max_steps,
                        threads=args.threads,
                        init=Path(args.init) if args.init else None, widths=widths,
                        coarse=True if args.coarse else None,
                        pair_weight=args.pair_weight, class_weight=extra,
                        progress=_progress(args))
    ep = sorted(res.epoch_seconds)[len(res.epoch_seconds) // 2]
    print(f"{args.out}: {res.params} parameters, {len(res.losses)} steps, final loss "
          f"{res.meta['final_loss']:.3f}, {ep:.0f} s an epoch, sha256 {res.sha256}")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from adapters.vision import LearnedSegmenter, evaluate, require_vision

    require_vision("torch", "cv2")
    w, _, h = args.resolution.partition("x")
    try:
        width, height = int(w), int(h)
    except ValueError:
        from lsg_db import ValidationError

        raise ValidationError(f"resolution must look like 320x240, got {args.resolution!r}",
                              field="resolution") from None
    seg = LearnedSegmenter(args.model, threads=args.threads, structure=not args.no_structure)
    ev = evaluate(seg, args.scenario, args.seed, frames=args.frames, width=width,
                  height=height, progress=_progress(args))
    if args.record:
        from adapters.vision import file_sha256

        record = {"model": seg.model.path.name, "sha256": file_sha256(seg.model.path),
                  "evaluation": ev.as_json(), "training": seg.model.meta,
                  "command": "lsg perception eval " + " ".join(
                      f"--{k} {v}" for k, v in (("scenario", args.scenario),
                                                ("seed", args.seed), ("frames", args.frames),
                                                ("resolution", args.resolution))
                      if v is not None) + (" --no-structure" if args.no_structure else "")}
        Path(args.record).write_text(json.dumps(record, indent=1) + "\n")
    if args.json:
        print(json.dumps(ev.as_json()))
        return 0
    print(f"{args.scenario} seed {args.seed}: mIoU {ev.miou:.3f} over {len(ev.per_class)} "
          f"classes, {ev.frames} frames, {ev.ms_per_frame:.1f} ms a frame at {width}x{height}")
    for name, iou in ev.per_class.items():
        print(f"  {name:<18} {iou:.3f}")
    return 0


def register(commands: argparse._SubParsersAction,  # type: ignore[type-arg]
             groups: Mapping[str, argparse._SubParsersAction]) -> None:  # type: ignore[type-arg]
    """Add ``lsg perception dataset|train|eval`` to the root's subcommands."""
    del groups
    top = commands.add_parser("perception", help="learned perception: data, training, "
                              "evaluation of the segmenter (needs the vision extra)")
    sub = top.add_subparsers(title="commands", dest="perception_command", metavar="COMMAND")

    def show_help(args: argparse.Namespace) -> int:
        top.print_help(sys.stderr)
        return 2

    top.set_defaults(handler=show_help)

    p = sub.add_parser("dataset", help="render labelled frames from mission-like viewpoints")
    p.add_argument("--scenario", required=True,
                   help="scenario name (small-city, campus-two-cars, random, showroom:car)")
    p.add_argument("--seeds", required=True, help="scenario seeds, e.g. 1-20 or 1,4,9")
    p.add_argument("--out", required=True, help="dataset folder (created; shards are added)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_dataset)

    p = sub.add_parser("train", help="train the segmenter on CPU (seeded) and write a checkpoint")
    p.add_argument("data", help="dataset folder made by `lsg perception dataset`")
    p.add_argument("--out", required=True, help="checkpoint to write (MODEL.pt, plus .sha256)")
    p.add_argument("--epochs", type=int, default=8, help="passes over the data (default 8)")
    p.add_argument("--batch", type=int, default=8, help="frames a step (default 8)")
    p.add_argument("--lr", type=float, default=3e-3, help="peak learning rate (default 3e-3)")
    p.add_argument("--seed", type=int, default=0, help="seed of weights and batches (default 0)")
    p.add_argument("--max-steps", type=int, default=None, help="stop after this many steps")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    p.add_argument("--init", default=None,
                   help="continue from this checkpoint's weights (same classes and size)")
    p.add_argument("--widths", default=None,
                   help="channels per level, 3 (16,32,48) or 5 with the context levels "
                        "(16,32,48,96,128); default: those of --init, else 16,32,48")
    p.add_argument("--coarse", action="store_true",
                   help="add quarter-resolution logits from the deep layers (grown at zero "
                        "from --init; default: as --init)")
    p.add_argument("--pair-weight", type=float, default=1.0,
                   help="multiply the loss weight of the front/back part pairs (hood and "
                        "trunk, bumpers, windshield and rear window, lights, diagonal doors) "
                        "by this (default 1)")
    p.add_argument("--class-weight", default=None, metavar="NAME=FACTOR,...",
                   help="multiply the loss weight of these target or part classes, e.g. "
                        "tailgate=2,headlight=1.5 (on top of the class balance and "
                        "--pair-weight)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_train)

    p = sub.add_parser("eval", help="mIoU of a checkpoint on a scene it never saw")
    p.add_argument("--model", default=None,
                   help="checkpoint (default: the shipped models/segnet-sim-v4.pt)")
    p.add_argument("--scenario", required=True, help="scenario name")
    p.add_argument("--seed", type=int, required=True, help="scenario seed (not a training seed)")
    p.add_argument("--frames", type=int, default=None,
                   help="evaluate this many frames spread over the views (default all)")
    p.add_argument("--resolution", default="320x240",
                   help="frame size WxH rendered and segmented (default 320x240)")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    p.add_argument("--no-structure", action="store_true",
                   help="score the network's per-pixel labels alone, without the part "
                        "vocabulary and front/back rules missions use")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object {miou, per_class, frames, ms_per_frame}")
    p.add_argument("--record", default=None,
                   help="also write the evaluation and the model's training record as JSON "
                        "(the model card's data, e.g. models/segnet-sim-v4.json)")
    p.set_defaults(handler=_cmd_eval)


if __name__ == "__main__":  # pragma: no cover - development entry before the CLI tree lands
    _root = argparse.ArgumentParser(prog="lsg")
    _cmds = _root.add_subparsers(dest="command", required=True)
    register(_cmds, {})
    _args = _root.parse_args()
    sys.exit(_args.handler(_args))
