"""``lsg sim snapshot``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from adapters import main

LSG = str(Path(sys.executable).parent / "lsg")


@pytest.mark.slow
def test_snapshot_command_writes_three_pngs(tmp_path: Path) -> None:
    out = tmp_path / "snap"
    env = {k: v for k, v in os.environ.items() if k != "LSG_DEBUG"}
    proc = subprocess.run(
        [LSG, "sim", "snapshot", "small-city", "--out", str(out), "--width", "320",
         "--height", "240"],
        capture_output=True, text=True, timeout=120, env=env,
    )
    assert proc.returncode == 0, proc.stderr
    for name in ("rgb.png", "depth.png", "segmentation.png"):
        with Image.open(out / name) as im:
            assert im.size == (320, 240) and im.mode == "RGB"
    seg = np.asarray(Image.open(out / "segmentation.png")).reshape(-1, 3)
    colours = {tuple(c) for c in np.unique(seg, axis=0).tolist()}
    saturated = {c for c in colours if max(c) - min(c) > 60}  # part colours, not greys
    assert len(saturated) >= 8


def test_snapshot_at_a_pose(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "snapshot", "showroom:car", "--out", str(tmp_path),
                 "--pose", "0,-6,1.5,90", "--width", "160", "--height", "120"]) == 0
    assert "segmentation.png" in capsys.readouterr().out
    seg = np.asarray(Image.open(tmp_path / "segmentation.png")).reshape(-1, 3)
    assert len({tuple(c) for c in seg.tolist() if max(c) - min(c) > 60}) >= 5


@pytest.mark.parametrize(("argv", "code", "message"), [
    (["sim", "snapshot", "atlantis", "--out", "x"], 1, "lsg: error: unknown scenario 'atlantis'"),
    (["sim", "snapshot", "small-city", "--out", "x", "--pose", "1,2"], 2, "X,Y,Z,YAW"),
    (["sim", "snapshot", "small-city", "--out", "x", "--pose", "1,2,nan,0"], 2, "finite"),
    (["sim", "snapshot", "small-city", "--out", "x", "--height", "-3"], 2, "at least 1"),
])
def test_snapshot_errors(argv: list[str], code: int, message: str, tmp_path: Path,
                         capsys: pytest.CaptureFixture[str],
                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("LSG_DEBUG", raising=False)
    argv = [a if a != "x" else str(tmp_path / "out") for a in argv]
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert message in err.splitlines()[-1] and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # nothing written
