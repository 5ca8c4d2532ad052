"""Hostile input through the ``lsg`` command line: one error line, exit 1, nothing written
outside the mission, no mission deleted from under its writer."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from adapters import _cli
from lsg_db import Layer, MissionStore, build_two_car_example, export_parquet


def _set_cell(dataset: Path, folder: str, column: str, row: int, value: object) -> None:
    part = next((dataset / folder).glob("mission_id=*/part-0.parquet"))
    table = pq.read_table(part)
    values = table.column(column).to_pylist()
    values[row] = value
    field = table.schema.field(column)
    pq.write_table(table.set_column(table.column_names.index(column), column,
                                    pa.array(values, field.type)), part)


def test_import_of_an_image_path_outside_the_mission_exits_1(
        two_car: MissionStore, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    export_parquet(two_car, tmp_path / "ds", embed_images=True)
    victim = tmp_path / "victim"
    _set_cell(tmp_path / "ds", "target", "image", 0, str(victim))
    assert _cli.main(["import", str(tmp_path / "ds"), str(tmp_path / "copy")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("lsg: error: Target 'car-0'.image: must be a path inside")
    assert err.count("\n") == 1
    assert not victim.exists() and not (tmp_path / "copy").exists()


_WRITER = """
import sys
from lsg_db import MissionStore, Target
with MissionStore.open(sys.argv[1]) as store:
    print("ready", flush=True)
    sys.stdin.readline()
    with store.transaction(t=10000.0) as tx:
        tx.add(Target("late-car", "car", (9.0, 9.0, 0.0), 0.5, 1, (10, 10)))
    print("committed", flush=True)
"""


def test_example_force_never_deletes_a_mission_a_live_writer_holds(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = tmp_path / "m"
    assert _cli.main(["example", "two-car", str(mission), "--no-images"]) == 0
    capsys.readouterr()
    before = sorted(p.name for p in mission.iterdir())
    writer = subprocess.Popen([sys.executable, "-c", _WRITER, str(mission)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout is not None and writer.stdin is not None
        assert writer.stdout.readline().strip() == "ready"
        assert _cli.main(["example", "two-car", str(mission), "--force"]) == 1
        err = capsys.readouterr().err
        assert err.startswith(f"lsg: error: mission {mission.resolve()} is being written by "
                              f"PID {writer.pid} on ")
        assert "not removing it" in err and err.count("\n") == 1
        assert sorted(p.name for p in mission.iterdir()) == before
        writer.stdin.write("go\n")
        writer.stdin.flush()
        assert writer.stdout.readline().strip() == "committed"
        assert writer.wait(timeout=60) == 0
    finally:
        if writer.poll() is None:
            writer.kill()
            writer.wait()
    with MissionStore.open(mission, read_only=True) as store:  # the writer's frame is there
        assert "late-car" in store.local_graph(Layer.TARGET).ids
    # once the writer is gone, --force replaces it
    assert _cli.main(["example", "two-car", str(mission), "--force"]) == 0
    with MissionStore.open(mission, read_only=True) as store:
        assert "late-car" not in store.local_graph(Layer.TARGET).ids


def test_example_force_does_not_follow_links_out_of_the_mission(tmp_path: Path) -> None:
    mission = tmp_path / "m"
    assert _cli.main(["example", "two-car", str(mission), "--no-images"]) == 0
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "precious.txt").write_text("x")
    (mission / "link").symlink_to(keep, target_is_directory=True)
    assert _cli.main(["example", "two-car", str(mission), "--force", "--no-images"]) == 0
    assert (keep / "precious.txt").read_text() == "x"
    assert not (mission / "link").exists()


def test_export_embed_images_does_not_exfiltrate_a_file_named_by_the_database(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("private-bytes")
    mission = tmp_path / "m"
    build_two_car_example(mission, images=False).close()
    with MissionStore.open(mission) as store:
        store.query(f"MATCH (t:Target {{id: 'car-1'}}) SET t.image = '{secret}'")
    out = tmp_path / "out"
    assert _cli.main(["export", str(mission), "--parquet", str(out), "--embed-images"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("lsg: error: Target 'car-1'.image: must be a path inside")
    leaked = [p for p in out.rglob("*") if p.is_file() and b"private-bytes" in p.read_bytes()]
    assert leaked == []
    assert not any(p.name.startswith("mission_id=") for p in out.rglob("*"))


def test_export_of_an_edited_manifest_id_writes_nothing_outside(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = tmp_path / "m"
    build_two_car_example(mission, images=False).close()
    manifest = json.loads((mission / "mission.json").read_text())
    manifest["mission_id"] = "x/../../ESCAPED"
    (mission / "mission.json").write_text(json.dumps(manifest))
    before = set(tmp_path.rglob("*"))
    out = tmp_path / "out" / "ds"
    assert _cli.main(["export", str(mission), "--parquet", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("lsg: error: ") and "mission_id: must be letters" in err
    assert err.count("\n") == 1
    assert set(tmp_path.rglob("*")) == before


# ----------------------------------------------------------------------------- lsg verify
def test_verify_exits_0_on_a_sound_mission_and_1_naming_each_violation(
        two_car_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = tmp_path / "m"
    shutil.copytree(two_car_path, mission)
    assert _cli.main(["verify", str(mission)]) == 0
    assert capsys.readouterr().out == f"{mission}: ok\n"
    (mission / "images" / "truck-0.png").unlink()
    (mission / "images" / "car-1" / "Level-0" / "pose-2.png").write_bytes(b"")
    assert _cli.main(["verify", str(mission)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{mission}: 2 violation(s)"
    assert sorted(out[1:]) == [
        "  [image] Pose 'car-1/Level-0/pose-2': image images/car-1/Level-0/pose-2.png is not "
        "a PNG file",
        "  [image] Target 'truck-0': image file images/truck-0.png is missing",
    ]
    assert _cli.main(["verify", str(mission), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is False and len(report["violations"]) == 2
    assert {v["invariant"] for v in report["violations"]} == {"image"}


def test_a_raw_read_only_checkpoint_is_named_and_verify_repair_fixes_it(
        two_car_path: Path, tmp_path: Path, engine: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    mission = tmp_path / "m"
    shutil.copytree(two_car_path, mission)
    code = (f"import {engine} as e\n"
            f"db = e.Database({str(mission / 'lsg.db')!r}, read_only=True)\n"
            "c = e.Connection(db)\n"
            "try:\n    c.execute('CHECKPOINT')\nexcept RuntimeError:\n    pass\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    assert (mission / "lsg.db.shadow").exists()
    assert _cli.main(["info", str(mission)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"run `lsg verify --repair {mission}`" in err
    assert _cli.main(["verify", str(mission)]) == 1
    out = capsys.readouterr().out
    assert "[recovery] lsg.db.shadow: an unfinished checkpoint" in out
    assert f"lsg verify --repair {mission}" in out
    assert _cli.main(["verify", "--repair", str(mission)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("repaired: completed the unfinished checkpoint")
    assert out.endswith(f"{mission}: ok\n")
    assert _cli.main(["info", str(mission)]) == 0


def test_query_checkpoint_on_a_read_only_mission_is_refused_and_changes_nothing(
        two_car_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = tmp_path / "m"
    shutil.copytree(two_car_path, mission)
    before = sorted(p.name for p in mission.iterdir())
    assert _cli.main(["query", str(mission), "cypher CHECKPOINT"]) == 1
    capsys.readouterr()
    assert sorted(p.name for p in mission.iterdir()) == before
    assert _cli.main(["verify", str(mission)]) == 0
