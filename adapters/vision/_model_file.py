"""Checkpoints of a :class:`SegNet`: save and a checked load (format, shape, classes, hash)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from lsg_db import ValidationError

from ._classes import SIM_CLASSES, ClassSet
from ._errors import ModelFileError, ModelNotFoundError
from ._net import SegNet

__all__ = [
    "MODEL_FORMAT",
    "REBUILD_HINT",
    "SHIPPED_MODEL",
    "LoadedModel",
    "file_sha256",
    "load_model",
    "save_model",
    "weights_sha256",
]

MODEL_FORMAT = "lsg-segnet/1"
SHIPPED_MODEL = Path(__file__).resolve().parents[2] / "models" / "segnet-sim-v4.pt"
"""The checkpoint shipped in the repository (see ``models/README.md``)."""

REBUILD_HINT = (
    "rebuild it with `lsg perception dataset --scenario random --seeds 1-40 --out DATA`, "
    "`lsg perception dataset --scenario small-city --seeds 1-12 --out DATA`, then the "
    "`lsg perception train DATA --out models/segnet-sim-v4.pt --init ...` stages listed in "
    "models/README.md"
)


@dataclass(frozen=True, eq=False)
class LoadedModel:
    """A network in eval mode with what it was trained for.

    Attributes
    ----------
    net
        The network.
    classes
        Its label sets.
    input_size
        (width, height) the network runs at.
    meta
        Training record (data, seed, epochs, losses).
    path
        Where it was loaded from.
    """

    net: SegNet
    classes: ClassSet
    input_size: tuple[int, int]
    meta: dict[str, Any]
    path: Path


def weights_sha256(state: dict[str, torch.Tensor]) -> str:
    """SHA-256 of the tensors of a state dict (names, shapes, dtypes, bytes; sorted by name)."""
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        h.update(f"{name}|{tuple(t.shape)}|{t.dtype}|".encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save_model(path: Path, net: SegNet, classes: ClassSet, input_size: tuple[int, int],
               meta: dict[str, Any]) -> str:
    """Write a checkpoint and its ``.sha256`` sidecar; return the file's SHA-256."""
    state = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
    blob = {
        "format": MODEL_FORMAT,
        "targets": list(classes.targets),
        "parts": list(classes.parts),
        "input_size": list(input_size),
        "widths": list(net.widths),
        "coarse": net.coarse is not None,
        "state": state,
        "weights_sha256": weights_sha256(state),
        "meta": meta,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(blob, tmp)
    tmp.replace(path)
    digest = file_sha256(path)
    path.with_suffix(path.suffix + ".sha256").write_text(f"{digest}  {path.name}\n")
    return digest


def _bad(path: Path, why: str) -> ModelFileError:
    return ModelFileError(f"model file {path} {why}; {REBUILD_HINT}", field="model")


def load_model(path: Path | str | None = None, *,
               expected: ClassSet | None = SIM_CLASSES) -> LoadedModel:
    """Load and check a checkpoint (default: the shipped one).

    Checks the file's SHA-256 against its ``.sha256`` sidecar (required for the shipped
    model), the format, the class set against ``expected`` (``None``: any), the tensor shapes
    against the architecture and the weights' own SHA-256.

    Raises
    ------
    ModelNotFoundError
        If the file does not exist.
    ModelFileError
        If it is corrupt, of another format, of another class set, or of the wrong shapes.
    """
    p = Path(path) if path is not None else SHIPPED_MODEL
    if not p.is_file():
        raise ModelNotFoundError(f"model file {p} does not exist; {REBUILD_HINT}")
    sidecar = p.with_suffix(p.suffix + ".sha256")
    if sidecar.is_file():
        want = sidecar.read_text().split()[0] if sidecar.read_text().split() else ""
        if file_sha256(p) != want:
            raise _bad(p, f"does not match the SHA-256 in {sidecar.name} (corrupt or replaced)")
    elif path is None:
        raise _bad(p, f"has no {sidecar.name} beside it")
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a damaged file
        raise _bad(p, f"cannot be read as a torch checkpoint ({type(exc).__name__}: "
                      f"{str(exc).splitlines()[0] if str(exc) else ''})") from exc
    if not isinstance(blob, dict) or blob.get("format") != MODEL_FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise _bad(p, f"has format {got!r}, expected {MODEL_FORMAT!r}")
    classes = ClassSet(tuple(blob["targets"]), tuple(blob["parts"]))
    if expected is not None and classes != expected:
        extra = sorted(set(classes.all_classes) - set(expected.all_classes))
        missing = sorted(set(expected.all_classes) - set(classes.all_classes))
        raise _bad(p, "was trained for another class set (extra: "
                      f"{', '.join(extra) or 'none'}; missing: {', '.join(missing) or 'none'}"
                      f"{'; order differs' if not extra and not missing else ''})")
    state = blob["state"]
    if weights_sha256(state) != blob.get("weights_sha256"):
        raise _bad(p, "has weights that do not match their recorded SHA-256")
    try:
        net = SegNet(classes.n_target_labels, classes.n_part_labels, blob["widths"],
                     coarse=bool(blob.get("coarse", False)))
    except (ValidationError, TypeError, KeyError) as exc:
        raise _bad(p, f"describes no network this code builds ({exc})") from exc
    want_shapes = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    got_shapes = {k: tuple(v.shape) for k, v in state.items()}
    if want_shapes != got_shapes:
        wrong = sorted(k for k in want_shapes.keys() | got_shapes.keys()
                       if want_shapes.get(k) != got_shapes.get(k))
        raise _bad(p, f"has tensors of the wrong shape or name ({', '.join(wrong[:3])})")
    net.load_state_dict(state)
    net.eval()
    w, h = (int(v) for v in blob["input_size"])
    return LoadedModel(net, classes, (w, h), dict(blob.get("meta", {})), p)
