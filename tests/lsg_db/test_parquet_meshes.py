"""The targets' mesh files travel with an export: ``meshes/<id>.ply`` of the mission lands in
``DATASET/meshes/mission_id=<id>/`` and an import puts it back, byte for byte; a mission whose
meshes are missing or reached through links is refused at export (before anything is written),
and a file no target names stays behind."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from lsg_db import (
    LSGError,
    MissionStore,
    ValidationError,
    export_parquet,
    import_parquet,
    verify_mission,
)


def ply(name: str) -> bytes:
    """A small valid ASCII PLY (one triangle), named in a comment."""
    return (f"ply\nformat ascii 1.0\ncomment {name}\nelement vertex 3\nproperty float x\n"
            "property float y\nproperty float z\nelement face 1\n"
            "property list uchar int vertex_indices\nend_header\n"
            "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").encode()


@pytest.fixture
def meshed(tmp_path: Path, two_car_path: Path) -> Path:
    """The two-car mission with a mesh file named by car-0 and by car-1."""
    path = tmp_path / "m"
    shutil.copytree(two_car_path, path)
    (path / "meshes").mkdir()
    with MissionStore.open(path) as store, store.transaction(t=store.t_last + 1) as tx:
        for car in ("car-0", "car-1"):
            (path / "meshes" / f"{car}.ply").write_bytes(ply(car))
            tx.set_mesh(car, f"meshes/{car}.ply")
    return path


def _export(mission: Path, out: Path) -> Path:
    with MissionStore.open(mission, read_only=True) as store:
        return export_parquet(store, out)


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_export_carries_the_named_meshes_and_import_restores_them(meshed: Path,
                                                                  tmp_path: Path) -> None:
    (meshed / "meshes" / "left-by-a-crash.ply").write_bytes(ply("stray"))
    ds = _export(meshed, tmp_path / "ds")
    [part] = (ds / "meshes").iterdir()
    assert part.name.startswith("mission_id=")
    assert _files(part) == {"car-0.ply": ply("car-0"), "car-1.ply": ply("car-1")}
    rows = pq.read_table(ds / "target").to_pylist()
    assert {r["id"]: r["mesh"] for r in rows} == {"car-0": "meshes/car-0.ply",
                                                   "car-1": "meshes/car-1.ply", "truck-0": None}
    import_parquet(ds, tmp_path / "copy").close()
    assert verify_mission(tmp_path / "copy") == []
    assert _files(tmp_path / "copy" / "meshes") == {"car-0.ply": ply("car-0"),
                                                    "car-1.ply": ply("car-1")}


def _refused(mission: Path, out: Path, match: str) -> None:
    with pytest.raises(ValidationError, match=match) as caught:
        _export(mission, out)
    assert isinstance(caught.value, LSGError) and "\n" not in str(caught.value)
    assert not any(out.glob("*/mission_id=*")), "a refused export left partitions"
    assert not any(out.glob(".lsg-export-*")), "a refused export left its staging folder"


def test_export_refuses_a_named_mesh_that_is_missing(meshed: Path, tmp_path: Path) -> None:
    (meshed / "meshes" / "car-1.ply").unlink()
    _refused(meshed, tmp_path / "ds", r"Target 'car-1'\.mesh: .*missing.*lsg verify")


def test_export_refuses_a_mesh_that_is_a_link(meshed: Path, tmp_path: Path) -> None:
    secret = tmp_path / "secret.ply"
    secret.write_bytes(b"private")
    (meshed / "meshes" / "car-0.ply").unlink()
    os.symlink(secret, meshed / "meshes" / "car-0.ply")
    _refused(meshed, tmp_path / "ds", "symbolic link")


def test_export_refuses_a_meshes_folder_that_is_a_link(meshed: Path, tmp_path: Path) -> None:
    shutil.move(meshed / "meshes", tmp_path / "elsewhere")
    os.symlink(tmp_path / "elsewhere", meshed / "meshes")
    _refused(meshed, tmp_path / "ds", "symbolic link")


def test_export_refuses_a_mesh_that_is_a_directory(meshed: Path, tmp_path: Path) -> None:
    (meshed / "meshes" / "car-0.ply").unlink()
    (meshed / "meshes" / "car-0.ply").mkdir()
    _refused(meshed, tmp_path / "ds", "not a regular file")


def test_a_mission_without_meshes_exports_no_meshes_folder(two_car_path: Path,
                                                           tmp_path: Path) -> None:
    ds = _export(two_car_path, tmp_path / "ds")
    assert not (ds / "meshes").exists()
    import_parquet(ds, tmp_path / "copy").close()
    assert not (tmp_path / "copy" / "meshes").exists()
