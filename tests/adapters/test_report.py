"""``lsg report``: one self-contained HTML page with the figures and Table I, that a headless
Chromium opens without errors."""

from __future__ import annotations

import base64
import io
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from adapters._cli import main

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def report(two_car_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "two-car.html"
    assert main(["report", str(two_car_path), "--out", str(out)]) == 0
    return out


def test_report_holds_the_figures_and_table_one(report: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    page = report.read_text(encoding="utf-8")
    pngs = re.findall(r'<img alt="figure" src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(pngs) >= 3
    for png in pngs:  # every embedded figure decodes to a real, non-blank picture
        image = np.asarray(Image.open(io.BytesIO(base64.b64decode(png))).convert("RGB"))
        assert image.shape[0] > 100 and image.std() > 5
    assert "Table I" in page
    for query in ("Return to Base", "Visit front-bumper-1 in Level-0 of car-1",
                  "Visit front-right-door-1 in Level-0 of car-0",
                  "Visit tailgate-1 in Level-0 of car-1"):
        assert query in page
    assert "0.05302" in page and "19.499" in page  # the paper's values beside ours
    # self-contained: nothing to fetch, no script
    assert not re.search(r'(src|href)="(https?:)?//', page)
    assert "<script" not in page.lower()


def _chromium() -> str | None:
    return shutil.which("chromium-headless-shell") or shutil.which("chromium")


@pytest.mark.skipif(_chromium() is None, reason="no headless Chromium: apt-get install "
                    "chromium-headless-shell (scripts/setup-analysis.sh)")
def test_report_opens_in_headless_chromium(report: Path, tmp_path: Path) -> None:
    shot = tmp_path / "report.png"
    browser = _chromium()
    assert browser is not None
    run = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr",
         "--v=0", f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1100,3000",
         f"--screenshot={shot}", report.as_uri()],
        capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 0, run.stderr[-2000:]
    problems = [ln for ln in run.stderr.splitlines()
                if "CONSOLE" in ln or "net::ERR" in ln or "Failed to load" in ln]
    assert not problems, problems
    image = np.asarray(Image.open(shot).convert("RGB"))
    assert image.shape[:2] == (3000, 1100)
    assert (image < 128).mean() > 0.01  # text and figures were drawn, not a blank page


def test_report_of_a_directory_that_is_not_a_mission(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r.html")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"lsg: error: {tmp_path} is not a mission directory (no mission.json in it);"
                   " write one with `lsg mission run` or `lsg example two-car DIR`"]
    assert not (tmp_path / "r.html").exists()


def test_report_into_a_missing_directory(two_car_path: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "nope" / "r.html"
    assert main(["report", str(two_car_path), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0] and str(out.parent) in err[0]
