"""A real mission's TSDF meshes survive ``lsg export`` and ``lsg import``: the showroom car run
with the renderer's masks and Open3D (the vision extra), exported to Parquet, imported as a new
mission that ``lsg verify`` passes, each mesh byte for byte and readable by Open3D."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adapters._cli import main

o3d = pytest.importorskip("open3d", reason="needs the vision extra: pip install 'lsg-db[vision]'")
pytest.importorskip("cv2", reason="needs the vision extra: pip install 'lsg-db[vision]'")


def _lsg(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from adapters._cli import main; "
            "sys.exit(main(sys.argv[1:]))", *args]


@pytest.mark.slow
def test_a_missions_meshes_survive_export_and_import(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    mission, dataset, copy = tmp_path / "m", tmp_path / "ds", tmp_path / "copy"
    done = subprocess.run(_lsg("mission", "run", "showroom:car", "--seed", "2", "--segmenter",
                               "gt", "--noise", "none", "--localiser", "open3d", "--out",
                               str(mission), "--json"),
                          capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    meshes = json.loads(done.stdout.strip().splitlines()[-1])["meshes"]
    assert meshes, "the mission meshed no target"
    assert main(["export", str(mission), "--parquet", str(dataset)]) == 0
    assert main(["import", str(dataset), str(copy)]) == 0
    capsys.readouterr()
    assert main(["verify", str(copy)]) == 0, capsys.readouterr()
    for rel in meshes.values():
        original, restored = (mission / rel).read_bytes(), (copy / rel).read_bytes()
        assert restored == original
        vertices = np.asarray(o3d.io.read_triangle_mesh(str(copy / rel)).vertices)
        assert len(vertices) >= 1000
    assert sorted(p.name for p in (copy / "meshes").iterdir()) == \
        sorted(Path(rel).name for rel in meshes.values())
