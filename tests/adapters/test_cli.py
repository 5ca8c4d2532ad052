"""The ``lsg`` command line, run as a user runs it: a subprocess of the installed script."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

LSG = [str(Path(sys.executable).parent / "lsg")]


def lsg(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "LSG_DEBUG"}
    return subprocess.run([*LSG, *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=120)


def test_example_info_export_import(tmp_path: Path) -> None:
    mission = tmp_path / "two-car"
    out = lsg("example", "two-car", str(mission))
    assert out.returncode == 0, out.stderr
    assert "Target-I-car-1" in out.stdout and "traversal edge, 9.798 m" in out.stdout
    assert "pruned detections: truck-0" in out.stdout

    info = lsg("info", str(mission), "--json")
    assert info.returncode == 0, info.stderr
    data = json.loads(info.stdout)
    assert data["layers"]["target"] == {"order": 3, "order_union": 3, "size": 3,
                                        "local_graphs": 1}
    assert data["manifest"]["scenario"] == "campus-two-cars"

    assert lsg("export", str(mission), "--parquet", str(tmp_path / "ds")).returncode == 0
    imported = lsg("import", str(tmp_path / "ds"), str(tmp_path / "copy"))
    assert imported.returncode == 0, imported.stderr
    again = json.loads(lsg("info", str(tmp_path / "copy"), "--json").stdout)
    assert again["layers"] == data["layers"]
    assert lsg("migrate", str(mission)).stdout.strip().endswith("up to date")


def test_example_force_replaces_only_missions(tmp_path: Path) -> None:
    mission = tmp_path / "m"
    assert lsg("example", "two-car", str(mission), "--no-images").returncode == 0
    again = lsg("example", "two-car", str(mission))
    assert again.returncode == 1 and "already holds a mission" in again.stderr
    assert lsg("example", "two-car", str(mission), "--force").returncode == 0
    (tmp_path / "notes").mkdir()
    refused = lsg("example", "two-car", str(tmp_path / "notes"), "--force")
    assert refused.returncode == 1 and "not a mission" in refused.stderr
    assert (tmp_path / "notes").is_dir()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("info", "{tmp}/missing"), "no mission at"),
        (("export", "{tmp}/missing", "--parquet", "{tmp}/out"), "no mission at"),
        (("import", "{tmp}/missing", "{tmp}/new"), "not an lsg-db Parquet dataset"),
        (("migrate", "{tmp}/missing"), "no mission at"),
    ],
)
def test_errors_are_one_line_without_traceback(tmp_path: Path, args: tuple[str, ...],
                                               message: str) -> None:
    out = lsg(*(a.format(tmp=tmp_path) for a in args))
    assert out.returncode == 1
    assert out.stderr.startswith("lsg: error: ") and message in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_engine_mismatch_names_the_fix(tmp_path: Path) -> None:
    from lsg_db import engine_name

    mine = engine_name()
    other = "kuzu" if mine == "ladybug" else "ladybug"
    assert lsg("--engine", other, "example", "two-car", str(tmp_path / "m"),
               "--no-images").returncode == 0
    out = lsg("--engine", mine, "info", str(tmp_path / "m"))
    assert out.returncode == 1 and f"LSG_ENGINE={other}" in out.stderr


def test_console_script_is_installed() -> None:
    script = shutil.which("lsg", path=str(Path(sys.executable).parent))
    assert script is not None
    out = subprocess.run([script, "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "example" in out.stdout
