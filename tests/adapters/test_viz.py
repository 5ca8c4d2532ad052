"""``lsg viz``: the Rerun recording, read back with rerun's own reader, holds every layer with
the store's node counts at the last time, the trajectory and the view poses' images."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from adapters._cli import main
from lsg_db import Layer, MissionStore

rerun_chunk = pytest.importorskip("rerun.chunk", reason="needs the viz extra: "
                                  "pip install 'lsg-db[viz]'")


def _rows(path: Path) -> dict[str, list[dict[str, Any]]]:
    """Every logged row per entity path, from the file alone."""
    out: dict[str, list[dict[str, Any]]] = {}
    for chunk in rerun_chunk.RrdReader(str(path)).stream().to_chunks():
        out.setdefault(chunk.entity_path, []).extend(chunk.to_record_batch().to_pylist())
    return out


@pytest.fixture(scope="module")
def recording(two_car_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("viz") / "two-car.rrd"
    assert main(["viz", str(two_car_path), "--rrd", str(out)]) == 0
    return out


def test_one_entity_per_layer_with_the_stores_counts(recording: Path,
                                                     two_car: MissionStore) -> None:
    rows = _rows(recording)
    layers = {p.split("/")[2] for p in rows if p.startswith("/lsg/") and
              p.endswith(("/nodes", "/edges"))}
    assert layers == {layer.value for layer in Layer}
    stats = two_car.stats()
    for layer in Layer:
        nodes = max(rows[f"/lsg/{layer.value}/nodes"], key=lambda r: r["mission"])
        edges = max(rows[f"/lsg/{layer.value}/edges"], key=lambda r: r["mission"])
        assert len(nodes["Points3D:positions"]) == stats[layer].order, layer
        assert len(edges["LineStrips3D:strips"]) == stats[layer].size, layer
    # the paper's figure: each layer drawn beneath the one above
    z = {layer: min(p[2] for p in max(rows[f"/lsg/{layer.value}/nodes"],
                                      key=lambda r: r["mission"])["Points3D:positions"])
         for layer in Layer}
    assert z[Layer.TARGET] > z[Layer.LEVEL] > z[Layer.POSE] > z[Layer.FEATURE]


def test_images_and_frustums_at_every_view_pose(recording: Path, two_car: MissionStore) -> None:
    rows = _rows(recording)
    with_image = two_car.query("MATCH (p:Pose) WHERE p.image IS NOT NULL RETURN count(p) AS n")
    n = with_image.column("n")[0].as_py()
    assert n == 45
    assert len(rows["/lsg/robot/camera/rgb"]) == n
    pinholes = [r for r in rows["/lsg/robot/camera"] if r.get("Pinhole:image_from_camera")]
    assert len(pinholes) == n
    path = max(rows["/lsg/robot/trajectory"], key=lambda r: r["mission"])
    assert len(path["LineStrips3D:strips"][0]) == 1 + n  # the start, then every view pose


@pytest.mark.skipif(shutil.which("rerun", path=str(Path(sys.executable).parent)) is None,
                    reason="no rerun CLI beside this Python")
def test_rerun_verifies_the_file(recording: Path) -> None:
    cli = shutil.which("rerun", path=str(Path(sys.executable).parent))
    assert cli is not None
    run = subprocess.run([cli, "rrd", "verify", str(recording)], capture_output=True,
                         text=True, timeout=120, check=False)
    assert run.returncode == 0, run.stderr[-2000:]


def test_rrd_in_a_missing_directory(two_car_path: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "missing" / "m.rrd"
    assert main(["viz", str(two_car_path), "--rrd", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"lsg: error: cannot write {out}: the directory {out.parent} does not exist"]


def test_viz_of_a_directory_that_is_not_a_mission(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["viz", str(tmp_path), "--rrd", str(tmp_path / "m.rrd")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a mission directory" in err[0]


def test_mission_run_with_rerun_records_the_finished_mission(tmp_path: Path) -> None:
    """`lsg mission run … --rerun FILE.rrd`: a bad path is refused before anything is written;
    a good one holds the finished mission, every layer with the store's final counts."""
    out = tmp_path / "m"
    assert main(["mission", "run", "showroom:car", "--out", str(out), "--segmenter", "gt",
                 "--noise", "none",
                 "--rerun", str(tmp_path / "missing" / "m.rrd")]) == 1
    assert not out.exists()
    rrd = tmp_path / "m.rrd"
    assert main(["mission", "run", "showroom:car", "--out", str(out), "--segmenter", "gt",
                 "--noise", "none",
                 "--rerun", str(rrd)]) == 0
    rows = _rows(rrd)
    with MissionStore.open(out, read_only=True) as store:
        stats = store.stats()
    assert stats[Layer.POSE].order > 8
    for layer in Layer:
        nodes = max(rows[f"/lsg/{layer.value}/nodes"], key=lambda r: r["mission"])
        assert len(nodes["Points3D:positions"]) == stats[layer].order, layer
