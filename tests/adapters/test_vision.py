"""Learned perception: training, checkpoints, the segmenter port and bad input.

Needs the ``vision`` extra; skipped with the reason when it is absent.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch", reason="needs the vision extra: pip install 'lsg-db[vision]'")
pytest.importorskip("cv2", reason="needs the vision extra: pip install 'lsg-db[vision]'")

import sim
from adapters.vision import (
    SHIPPED_MODEL,
    SIM_CLASSES,
    ClassSet,
    FrameError,
    LearnedSegmenter,
    ModelFileError,
    ModelNotFoundError,
    SegNet,
    downsample,
    load_model,
    parse_seeds,
    save_model,
    scene_frames,
    train,
)
from lsg_db import LSGError, ValidationError
from planner.ports import Frame, Intrinsics

INTR = Intrinsics.from_hfov(320, 240, 87.0)


def _tiny_data(size: tuple[int, int] = (80, 64), n: int = 8) -> dict[str, np.ndarray]:
    frames = [downsample(f, size) for f in
              scene_frames("showroom:car", 1, survey=2, ring=n, far=0, frames=n)]
    return {"rgb": np.stack([f.rgb for f in frames]),
            "depth": np.stack([f.depth for f in frames]),
            "target": np.stack([f.target for f in frames]),
            "part": np.stack([f.part for f in frames])}


@pytest.fixture(scope="module")
def tiny_data() -> dict[str, np.ndarray]:
    return _tiny_data()


@pytest.fixture(scope="module")
def car_frame() -> tuple[Frame, np.ndarray, np.ndarray]:
    """A 320x240 frame of a car at 5 m, with its true target and part labels."""
    f = next(scene_frames("showroom:car", 11, survey=0, ring=1, far=0, randomise=False))
    return Frame(f.rgb, f.depth, INTR, f.pose, 0.0), f.target, f.part


def test_import_adapters_imports_no_heavy_library() -> None:
    code = ("import sys, adapters, adapters.vision, adapters._cmd_perception; "
            "bad = [m for m in ('torch', 'cv2', 'open3d') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_tiny_training_run_lowers_the_loss(tiny_data: dict[str, np.ndarray]) -> None:
    _, res = train(tiny_data, epochs=12, batch=4, lr=5e-3, seed=3, threads=1)
    assert len(res.losses) == 24
    first, last = np.mean(res.losses[:4]), np.mean(res.losses[-4:])
    assert last < 0.85 * first, (first, last)


def test_training_is_seeded(tiny_data: dict[str, np.ndarray]) -> None:
    a = train(tiny_data, epochs=1, batch=4, seed=7, max_steps=2, threads=1)[1].losses
    b = train(tiny_data, epochs=1, batch=4, seed=7, max_steps=2, threads=1)[1].losses
    c = train(tiny_data, epochs=1, batch=4, seed=8, max_steps=2, threads=1)[1].losses
    assert a == b
    assert a != c


def test_training_rejects_empty_data() -> None:
    empty = {k: np.zeros((0, 64, 80) + ((3,) if k == "rgb" else ()), np.uint8)
             for k in ("rgb", "depth", "target", "part")}
    with pytest.raises(ValidationError, match="need frames"):
        train(empty)


def test_mirror_table_swaps_doors_only() -> None:
    lut = SIM_CLASSES.mirror_lut()
    names = ("background", *SIM_CLASSES.parts)
    swapped = {names[i]: names[j] for i, j in enumerate(lut) if i != j}
    assert swapped == {"front-left-door": "front-right-door", "front-right-door":
                       "front-left-door", "rear-left-door": "rear-right-door",
                       "rear-right-door": "rear-left-door"}


def test_growing_a_context_keeps_what_the_initial_network_computes(
        tiny_data: dict[str, np.ndarray]) -> None:
    import torch

    small, _ = train(tiny_data, epochs=1, batch=4, seed=5, max_steps=2, threads=1,
                     widths=(8, 8, 8))
    grown = SegNet(small.n_targets, small.n_parts, (8, 8, 8, 16, 16))
    grown.load_state_dict(small.state_dict(), strict=False)
    grown.eval()
    x = torch.rand(2, 4, 64, 80)
    with torch.no_grad():
        for a, b in zip(small(x), grown(x), strict=True):
            assert torch.equal(a, b)
    net, res = train(tiny_data, epochs=2, batch=4, seed=5, threads=1, init=small,
                     widths=(8, 8, 8, 16, 16))
    assert net.widths == (8, 8, 8, 16, 16) and len(res.losses) == 4
    assert any(float(p.detach().abs().sum()) > 0
               for p in net.context.out.parameters())
    with pytest.raises(ValidationError, match="do not extend"):
        train(tiny_data, epochs=1, max_steps=1, init=small, widths=(8, 16, 8, 16, 16))
    with pytest.raises(ValidationError, match="3 or 5 positive"):
        SegNet(4, 23, (8, 8, 8, 8))


# ----------------------------------------------------------------------------- checkpoints
def _net(cs: ClassSet) -> SegNet:
    return SegNet(cs.n_target_labels, cs.n_part_labels, (8, 8, 8))


@pytest.mark.parametrize("widths", [(8, 8, 8), (8, 8, 8, 16, 16)])
def test_checkpoint_round_trip(tmp_path: Path, widths: tuple[int, ...]) -> None:
    net = SegNet(SIM_CLASSES.n_target_labels, SIM_CLASSES.n_part_labels, widths)
    p = tmp_path / "m.pt"
    digest = save_model(p, net, SIM_CLASSES, (80, 64), {"note": "x"})
    assert (tmp_path / "m.pt.sha256").read_text().split()[0] == digest
    m = load_model(p)
    assert m.input_size == (80, 64) and m.classes == SIM_CLASSES and m.meta == {"note": "x"}
    import torch

    for k, v in net.state_dict().items():
        assert torch.equal(v, m.net.state_dict()[k])


def test_model_of_another_class_set_is_refused(tmp_path: Path) -> None:
    other = ClassSet(("car", "truck", "bus"), SIM_CLASSES.parts)
    p = tmp_path / "bus.pt"
    save_model(p, _net(other), other, (80, 64), {})
    with pytest.raises(ModelFileError, match=r"another class set \(extra: bus; missing: house"):
        load_model(p)
    assert load_model(p, expected=None).classes == other


def test_corrupt_model_file_names_how_to_rebuild(tmp_path: Path) -> None:
    p = tmp_path / "m.pt"
    save_model(p, _net(SIM_CLASSES), SIM_CLASSES, (80, 64), {})
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match=r"SHA-256.*lsg perception train"):
        load_model(p)
    (tmp_path / "m.pt.sha256").unlink()
    p.write_bytes(b"not a checkpoint")
    with pytest.raises(ModelFileError, match=r"cannot be read.*lsg perception train"):
        load_model(p)


def test_model_file_of_an_unknown_architecture_is_refused(tmp_path: Path) -> None:
    import torch

    p = tmp_path / "m.pt"
    save_model(p, _net(SIM_CLASSES), SIM_CLASSES, (80, 64), {})
    blob = torch.load(p, weights_only=True)
    blob["widths"] = [8, 8, 8, 8]
    torch.save(blob, p)
    (tmp_path / "m.pt.sha256").unlink()
    with pytest.raises(ModelFileError, match=r"describes no network.*3 or 5.*lsg perception"):
        load_model(p)
    blob["widths"], blob["coarse"] = [8, 8, 8], True  # claims a head its tensors lack
    torch.save(blob, p)
    with pytest.raises(ModelFileError, match=r"wrong shape or name \(coarse\.bias"):
        load_model(p)


def test_missing_model_file(tmp_path: Path) -> None:
    with pytest.raises(ModelNotFoundError, match=r"does not exist.*lsg perception dataset"):
        LearnedSegmenter(tmp_path / "nope.pt")
    assert issubclass(ModelNotFoundError, FileNotFoundError)
    assert issubclass(ModelFileError, LSGError)


# ----------------------------------------------------------------------------- segmenter
def test_shipped_model_loads_with_its_hash() -> None:
    m = load_model()
    assert m.classes == SIM_CLASSES
    assert SHIPPED_MODEL.stat().st_size < 5_000_000
    assert SHIPPED_MODEL.name == "segnet-sim-v4.pt" and len(m.net.widths) == 5
    # The file is the one the model card describes: its SHA-256 (hashed here, not by the
    # code under test) is the one in the card's record, its sidecar and models/README.md.
    digest = hashlib.sha256(SHIPPED_MODEL.read_bytes()).hexdigest()
    assert json.loads(SHIPPED_MODEL.with_suffix(".json").read_text())["sha256"] == digest
    assert SHIPPED_MODEL.with_suffix(".pt.sha256").read_text().split()[0] == digest
    assert f"`{digest}`" in (SHIPPED_MODEL.parent / "README.md").read_text()
    v1 = load_model(SHIPPED_MODEL.with_name("segnet-sim-v1.pt"))  # the recipe's start
    assert v1.net.widths == (16, 32, 48) and v1.net.context is None


def test_segment_gives_instances_the_port_expects(
        car_frame: tuple[Frame, np.ndarray, np.ndarray]) -> None:
    frame, truth_t, _ = car_frame
    seg = LearnedSegmenter()
    out = seg.segment(frame, ["car", "truck", "house", "wheel", "hood", "body"])
    cars = [i for i in out if i.cls == "car"]
    assert len(cars) == 1
    car = cars[0]
    truth = truth_t == SIM_CLASSES.target_label("car")
    iou = (car.mask & truth).sum() / (car.mask | truth).sum()
    assert iou > 0.7
    for inst in out:
        ys, xs = np.nonzero(inst.mask)
        assert inst.bbox == (xs.min(), ys.min(), xs.max() - xs.min() + 1,
                             ys.max() - ys.min() + 1)
        is_target = inst.cls in SIM_CLASSES.targets
        assert inst.area >= (seg.min_target_area_px if is_target else seg.min_area_px)
        assert inst.confidence >= (seg.min_target_confidence if is_target
                                   else seg.min_confidence)
        assert 0.0 <= inst.confidence <= 1.0
        assert inst.mask[inst.contour[:, 1], inst.contour[:, 0]].all()
        assert inst.part == (inst.cls if inst.cls in ("hood", "body") else None)
    assert seg.segment(frame, []) == []


def test_segment_rejects_bad_frames(car_frame: tuple[Frame, np.ndarray, np.ndarray]) -> None:
    frame, _, _ = car_frame
    seg = LearnedSegmenter()
    with pytest.raises(sim.UnknownClassError, match="bicycle"):
        seg.segment(frame, ["car", "bicycle"])
    nan = frame.depth.copy()
    nan[10, 10] = np.nan
    with pytest.raises(FrameError, match="depth has 1 NaN"):
        seg.segment(Frame(frame.rgb, nan, INTR, frame.camera_pose, 0.0), ["car"])
    bad = Frame(frame.rgb, frame.depth, INTR, frame.camera_pose, 0.0)
    object.__setattr__(bad, "rgb", frame.rgb.astype(np.float32))
    with pytest.raises(FrameError, match="rgb must be HxWx3 uint8"):
        seg.segment(bad, ["car"])
    object.__setattr__(bad, "rgb", frame.rgb[:, :, 0])
    with pytest.raises(FrameError, match="rgb must be HxWx3"):
        seg.segment(bad, ["car"])
    with pytest.raises(FrameError, match=r"expected a planner\.ports\.Frame"):
        seg.segment(frame.rgb, ["car"])


def test_parse_seeds() -> None:
    assert parse_seeds("1-3,7") == [1, 2, 3, 7]
    for bad in ("", "3-1", "a-b"):
        with pytest.raises(ValidationError, match="seeds"):
            parse_seeds(bad)
