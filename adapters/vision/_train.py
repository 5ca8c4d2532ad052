"""Training of a :class:`SegNet` on a rendered dataset, on CPU, seeded."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch
from numpy.typing import NDArray
from torch.nn import functional as F

from lsg_db import ValidationError

from ._classes import SIM_CLASSES, ClassSet
from ._data import load_dataset
from ._model_file import file_sha256, load_model, save_model
from ._net import SegNet, to_input

__all__ = ["ProgressBar", "TrainResult", "check_class_weight", "class_weights", "train",
           "train_dataset"]


class ProgressBar:
    """A one-line progress bar on a terminal stream (plain lines when it is not a TTY)."""

    def __init__(self, *, stream: TextIO | None = None, every: int = 20) -> None:
        self.total, self.stream = 1, stream if stream is not None else sys.stderr
        self.start = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = every

    def update(self, done: int, total: int, text: str) -> None:
        """Show ``done`` of ``total`` with ``text``."""
        self.total = max(1, total)
        if not self.tty and done % self.every and done != self.total:
            return
        el = time.perf_counter() - self.start
        eta = el / done * (self.total - done) if done else 0.0
        n = int(30 * done / self.total)
        line = (f"[{'#' * n}{'.' * (30 - n)}] {done}/{self.total} {text} "
                f"{el:.0f}s elapsed, eta {eta:.0f}s")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        if self.tty and done == self.total:
            self.stream.write("\n")
        self.stream.flush()


@dataclass(frozen=True)
class TrainResult:
    """What a training run did.

    Attributes
    ----------
    losses
        Loss of every step.
    epoch_seconds
        Wall time of every epoch.
    params
        Trainable parameters.
    sha256
        SHA-256 of the written checkpoint ("" if none was written).
    """

    losses: list[float]
    epoch_seconds: list[float]
    params: int
    sha256: str = ""
    meta: dict[str, Any] = field(default_factory=dict)


def class_weights(labels: NDArray[np.uint8], n: int, *, power: float = 0.5,
                  cap: float = 12.0) -> NDArray[np.float32]:
    """Loss weights ``(median freq / freq) ** power`` (capped), 1 for absent labels."""
    counts = np.bincount(labels.ravel(), minlength=n).astype(np.float64)[:n]
    present = counts > 0
    freq = counts / counts.sum()
    w = np.ones(n)
    med = float(np.median(freq[present]))
    w[present] = np.minimum((med / freq[present]) ** power, cap)
    return w.astype(np.float32)


def check_pair_weight(pair_weight: float) -> float:
    """``pair_weight`` as a float, or a :class:`ValidationError` naming it."""
    try:
        w = float(pair_weight)
    except (TypeError, ValueError):
        raise ValidationError(f"pair_weight must be a number > 0, got {pair_weight!r}",
                              field="pair_weight") from None
    if not math.isfinite(w) or w <= 0.0:
        raise ValidationError(f"pair_weight must be a finite number > 0, got {pair_weight!r}",
                              field="pair_weight")
    return w


def check_class_weight(class_weight: Mapping[str, float] | None, classes: ClassSet = SIM_CLASSES
                       ) -> dict[str, float]:
    """``class_weight`` as ``{class: factor}``, or a :class:`ValidationError` naming the bad entry.

    Every name must be one of ``classes``' target or part classes and every factor a finite
    number > 0.
    """
    out: dict[str, float] = {}
    for name, factor in (class_weight or {}).items():
        if name not in classes.all_classes:
            raise ValidationError(f"class_weight names {name!r}, not a class of the model "
                                  f"(one of {', '.join(classes.all_classes)})",
                                  field="class_weight")
        try:
            f = float(factor)
        except (TypeError, ValueError):
            f = float("nan")
        if not math.isfinite(f) or f <= 0.0:
            raise ValidationError(f"class_weight of {name!r} must be a finite number > 0, got "
                                  f"{factor!r}", field="class_weight")
        out[name] = f
    return out


def _augment(rgb: torch.Tensor, depth: torch.Tensor, tgt: torch.Tensor, part: torch.Tensor,
             mirror: torch.Tensor, gen: torch.Generator
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Mirror half the batch (swapping left/right parts) and jitter colour per image."""
    n = rgb.shape[0]
    flip = torch.rand(n, generator=gen) < 0.5
    if flip.any():
        rgb[flip] = rgb[flip].flip(2)
        depth[flip] = depth[flip].flip(2)
        tgt[flip] = tgt[flip].flip(2)
        part[flip] = mirror[part[flip].flip(2).long()].to(part.dtype)
    x = to_input(rgb, depth)
    gain = 1.0 + 0.25 * (torch.rand(n, 3, 1, 1, generator=gen) - 0.5)
    bias = 0.12 * (torch.rand(n, 1, 1, 1, generator=gen) - 0.5)
    x[:, :3] = (x[:, :3] * gain + bias).clamp(0.0, 1.0)
    return x, depth, tgt, part


def train(
    data: dict[str, NDArray[Any]],
    *,
    epochs: int = 10,
    batch: int = 8,
    lr: float = 3e-3,
    seed: int = 0,
    widths: tuple[int, ...] | None = None,
    coarse: bool | None = None,
    max_steps: int | None = None,
    threads: int | None = None,
    classes: ClassSet = SIM_CLASSES,
    init: SegNet | None = None,
    pair_weight: float = 1.0,
    class_weight: Mapping[str, float] | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> tuple[SegNet, TrainResult]:
    """Train a network on arrays ``rgb, depth, target, part`` (as :func:`load_dataset` gives).

    Cross-entropy on both heads, class-balanced; AdamW with a one-cycle schedule; mirror and
    colour augmentation. The same data, seed and thread count give the same weights.
    ``init`` continues from a network's weights. ``widths`` (default: those of ``init``, else
    ``(16, 32, 48)``) may grow a three-level ``init`` by the two context levels: its weights
    are kept and the context starts at zero, so training starts from what ``init`` computes.
    ``coarse`` (default: that of ``init``, else False) adds the coarse logits the same way.
    ``pair_weight`` multiplies the part loss weight of both members of every front/back pair
    (:data:`FRONT_BACK_PAIRS`: hood and trunk, the bumpers, ...), the classes a model confuses
    when it mistakes a car's front for its back. ``class_weight`` multiplies the loss weight
    of each named class (a target class in the target head, a part class in the part head)
    by its factor, on top of the class balance and ``pair_weight``.

    Raises
    ------
    ValidationError
        If there are no frames, ``epochs`` or ``batch`` is below 1, ``pair_weight`` is not a
        finite number > 0, ``class_weight`` names an unknown class or a factor that is not
        a finite number > 0, or ``widths`` do not start with those of ``init``.
    """
    n = len(data["rgb"])
    if n == 0 or epochs < 1 or batch < 1:
        raise ValidationError(f"need frames, epochs >= 1 and batch >= 1 (got {n} frames, "
                              f"{epochs} epochs, batch {batch})")
    check_pair_weight(pair_weight)
    extra = check_class_weight(class_weight, classes)
    if threads is not None:
        torch.set_num_threads(threads)
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    if widths is None:
        widths = init.widths if init is not None else (16, 32, 48)
    if coarse is None:
        coarse = init is not None and init.coarse is not None
    net = SegNet(classes.n_target_labels, classes.n_part_labels, widths, coarse=coarse)
    if init is not None:
        if tuple(net.widths[:len(init.widths)]) != tuple(init.widths):
            raise ValidationError(f"widths {net.widths} do not extend those of the initial "
                                  f"network {init.widths}", field="widths")
        missing, unexpected = net.load_state_dict(init.state_dict(), strict=False)
        if unexpected or any(not k.startswith(("context.", "coarse.")) for k in missing):
            raise ValidationError("the initial network's tensors do not fit (missing "
                                  f"{missing[:3]}, unexpected {unexpected[:3]})", field="init")
    wt_np = class_weights(data["target"], classes.n_target_labels)
    wp_np = class_weights(data["part"], classes.n_part_labels)
    for a, b in classes.front_back_pairs():
        wp_np[[a, b]] *= pair_weight
    for name, factor in extra.items():
        if name in classes.targets:
            wt_np[classes.target_label(name)] *= factor
        else:
            wp_np[classes.part_label(name)] *= factor
    wt = torch.from_numpy(wt_np)
    wp = torch.from_numpy(wp_np)
    mirror = torch.tensor(classes.mirror_lut(), dtype=torch.long)
    steps_per_epoch = math.ceil(n / batch)
    total = epochs * steps_per_epoch if max_steps is None else min(max_steps,
                                                                   epochs * steps_per_epoch)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=max(total, 2),
                                                pct_start=0.15)
    rgb_all, depth_all = torch.from_numpy(data["rgb"]), torch.from_numpy(
        data["depth"].astype(np.float32))
    tgt_all, part_all = torch.from_numpy(data["target"]), torch.from_numpy(data["part"])
    losses: list[float] = []
    epoch_s: list[float] = []
    step = 0
    net.train()
    for epoch in range(epochs):
        t0 = time.perf_counter()
        order = torch.randperm(n, generator=gen)
        for s in range(steps_per_epoch):
            if step >= total:
                break
            idx = order[s * batch:(s + 1) * batch]
            x, _, tg, pt = _augment(rgb_all[idx].clone(), depth_all[idx].clone(),
                                    tgt_all[idx].clone(), part_all[idx].clone(), mirror, gen)
            lt, lp = net(x)
            loss = (F.cross_entropy(lt, tg.long(), weight=wt)
                    + F.cross_entropy(lp, pt.long(), weight=wp))
            opt.zero_grad(set_to_none=True)
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            sched.step()
            step += 1
            losses.append(float(loss.detach()))
            if progress is not None:
                recent = float(np.mean(losses[-20:]))
                progress(step, total, f"epoch {epoch + 1}/{epochs} loss {recent:.3f}")
        epoch_s.append(time.perf_counter() - t0)
        if step >= total:
            break
    net.eval()
    params = sum(p.numel() for p in net.parameters())
    return net, TrainResult(losses, epoch_s, params)


def train_dataset(root: Path, out: Path, *, epochs: int = 10, batch: int = 8, lr: float = 3e-3,
                  seed: int = 0, max_steps: int | None = None, threads: int | None = None,
                  init: Path | None = None, widths: tuple[int, ...] | None = None,
                  coarse: bool | None = None, pair_weight: float = 1.0,
                  class_weight: Mapping[str, float] | None = None,
                  progress: Callable[[int, int, str], None] | None = None) -> TrainResult:
    """Train on a dataset folder and write the checkpoint to ``out`` (plus ``.sha256``).

    ``init`` continues from a checkpoint (checked like any load); its training record is kept
    in the new one's ``meta["init"]``. ``widths``, ``coarse`` and ``pair_weight`` as in
    :func:`train`, and so is ``class_weight``.
    """
    check_pair_weight(pair_weight)
    extra = check_class_weight(class_weight)
    manifest, data = load_dataset(root)
    size = (int(manifest["size"][0]), int(manifest["size"][1]))
    start = load_model(init) if init is not None else None
    if start is not None and start.input_size != size:
        raise ValidationError(f"{init} runs at {start.input_size}, the dataset is {size}",
                              field="init")
    t0 = time.perf_counter()
    net, res = train(data, epochs=epochs, batch=batch, lr=lr, seed=seed, max_steps=max_steps,
                     threads=threads, init=start.net if start is not None else None,
                     widths=widths, coarse=coarse, pair_weight=pair_weight,
                     class_weight=extra, progress=progress)
    meta = {
        "data": [{"scenario": s["scenario"], "seed": s["seed"], "frames": s["frames"]}
                 for s in manifest["shards"]],
        "frames": len(data["rgb"]), "epochs": epochs, "batch": batch, "lr": lr, "seed": seed,
        "steps": len(res.losses), "params": res.params, "widths": list(net.widths),
        "coarse": net.coarse is not None, "pair_weight": float(pair_weight),
        "class_weight": extra,
        "final_loss": float(np.mean(res.losses[-50:])), "train_seconds":
        time.perf_counter() - t0, "torch": str(torch.__version__),
    }
    if start is not None:
        meta["init"] = {"path": str(init), "sha256": file_sha256(start.path),
                        "meta": start.meta}
    digest = save_model(out, net, SIM_CLASSES, size, meta)
    return TrainResult(res.losses, res.epoch_seconds, res.params, digest, meta)
