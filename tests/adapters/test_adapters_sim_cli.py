"""``lsg sim snapshot``."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from adapters._sim_cli import register

ROOT = Path(__file__).resolve().parents[2]


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="lsg")
    register(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


@pytest.mark.slow
def test_snapshot_command_writes_three_pngs(tmp_path: Path) -> None:
    out = tmp_path / "snap"
    proc = subprocess.run(
        [sys.executable, "-m", "adapters._sim_cli", "snapshot", "small-city", "--out", str(out),
         "--width", "320", "--height", "240"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    for name in ("rgb.png", "depth.png", "segmentation.png"):
        with Image.open(out / name) as im:
            assert im.size == (320, 240) and im.mode == "RGB"
    seg = np.asarray(Image.open(out / "segmentation.png")).reshape(-1, 3)
    colours = {tuple(c) for c in np.unique(seg, axis=0).tolist()}
    saturated = {c for c in colours if max(c) - min(c) > 60}  # part colours, not greys
    assert len(saturated) >= 8


def test_snapshot_handler_at_a_pose(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = _parse(["sim", "snapshot", "showroom:car", "--out", str(tmp_path),
                   "--pose", "0,-6,1.5,90", "--width", "160", "--height", "120"])
    assert args.func(args) == 0
    assert "segmentation.png" in capsys.readouterr().out
    seg = np.asarray(Image.open(tmp_path / "segmentation.png")).reshape(-1, 3)
    assert len({tuple(c) for c in seg.tolist() if max(c) - min(c) > 60}) >= 5


@pytest.mark.parametrize(("argv", "message"), [
    (["sim", "snapshot", "atlantis", "--out", "x"], "unknown scenario 'atlantis'"),
    (["sim", "snapshot", "small-city", "--out", "x", "--pose", "1,2"], "X,Y,Z,YAW"),
])
def test_snapshot_errors_are_one_line(argv: list[str], message: str, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    argv = [a if a != "x" else str(tmp_path / "out") for a in argv]
    args = _parse(argv)
    assert args.func(args) != 0
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
