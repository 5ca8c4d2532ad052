"""Hostile Parquet datasets: an import writes nothing outside the new mission, checks the whole
dataset before it writes anything, and a failed import leaves no half-made mission."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from lsg_db import (
    EdgeKind,
    MissionEvent,
    MissionExistsError,
    MissionStore,
    Phase,
    Target,
    TargetEdge,
    ValidationError,
    build_two_car_example,
    export_parquet,
    import_parquet,
)


def _edit(dataset: Path, folder: str, column: str, row: int, value: object) -> None:
    """Set one cell of a dataset's only partition of ``folder`` (as an attacker would)."""
    part = next((dataset / folder).glob("mission_id=*/part-0.parquet"))
    table = pq.read_table(part)
    values = table.column(column).to_pylist()
    values[row] = value
    index = table.column_names.index(column)
    pq.write_table(table.set_column(index, column, pa.array(values, table.schema.field(column)
                                                             .type)), part)


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture
def embedded(two_car: MissionStore, tmp_path: Path) -> Path:
    export_parquet(two_car, tmp_path / "ds", embed_images=True)
    return tmp_path / "ds"


@pytest.mark.parametrize("where", ["absolute", "dotdot"])
def test_embedded_image_outside_the_mission_is_refused(embedded: Path, tmp_path: Path,
                                                       where: str) -> None:
    victim = tmp_path / "victim.png"
    (tmp_path / "a" / "b").mkdir(parents=True)
    mission = tmp_path / "a" / "b" / "copy"
    # ../../ESCAPED.png from the mission directory is tmp_path/a/ESCAPED.png
    escaped = tmp_path / "a" / "ESCAPED.png"
    image = str(victim) if where == "absolute" else "../../ESCAPED.png"
    _edit(embedded, "target", "image", 0, image)
    before = _files(tmp_path)
    with pytest.raises(ValidationError, match=r"Target 'car-0'\.image: must be a path inside"):
        import_parquet(embedded, mission)
    assert not victim.exists() and not escaped.exists()
    assert not mission.exists()
    assert _files(tmp_path) == before


@pytest.mark.parametrize("image", ["images/../../x.png", "images", "images//x.png",
                                   "images/./x.png", "images\\..\\x.png", "images/x\x00.png",
                                   "lsg.db", "mission.json", "images/" + "x" * 2000])
def test_every_image_path_outside_images_is_refused(embedded: Path, tmp_path: Path,
                                                    image: str) -> None:
    _edit(embedded, "pose", "image", 1, image)
    with pytest.raises(ValidationError, match=r"Pose 'car-0/Level-0/pose-1'\.image"):
        import_parquet(embedded, tmp_path / "copy")
    assert not (tmp_path / "copy").exists()


def test_a_bad_row_after_the_images_writes_no_image(embedded: Path, tmp_path: Path) -> None:
    """The dataset is checked whole before anything is written, also into an existing empty
    directory, which is left empty."""
    _edit(embedded, "feature", "parent", 0, "car-9/Level-0/pose-0")
    mission = tmp_path / "empty"
    mission.mkdir()
    with pytest.raises(ValidationError, match="car-9/Level-0/pose-0"):
        import_parquet(embedded, mission)
    assert list(mission.iterdir()) == []


def test_a_failed_write_into_an_existing_directory_removes_only_what_it_added(
        embedded: Path, tmp_path: Path) -> None:
    """A destination whose images/ is a link to elsewhere: refused, nothing written there, the
    directory as it was."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    mission = tmp_path / "mission"
    mission.mkdir()
    (mission / "notes.txt").write_text("mine")
    (mission / "images").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(ValidationError, match="symbolic link"):
        import_parquet(embedded, mission)
    assert list(elsewhere.iterdir()) == []
    assert sorted(p.name for p in mission.iterdir()) == ["images", "notes.txt"]
    assert (mission / "images").is_symlink()


def test_an_image_file_linked_out_of_a_plain_dataset_is_refused(two_car: MissionStore,
                                                                  tmp_path: Path) -> None:
    """A plain dataset whose images folder holds a link to a file of this machine: the link is
    never followed (the file's bytes would end up in the mission)."""
    export_parquet(two_car, tmp_path / "ds")
    secret = tmp_path / "secret.txt"
    secret.write_text("private")
    png = next((tmp_path / "ds" / "images").glob("mission_id=*/car-0.png"))
    png.unlink()
    png.symlink_to(secret)
    with pytest.raises(ValidationError, match=r"car-0\.png is a symbolic link"):
        import_parquet(tmp_path / "ds", tmp_path / "copy")
    assert not (tmp_path / "copy").exists()


def test_a_linked_partition_is_refused(two_car: MissionStore, tmp_path: Path) -> None:
    export_parquet(two_car, tmp_path / "ds")
    part = next((tmp_path / "ds" / "pose").glob("mission_id=*"))
    os.rename(part, tmp_path / "moved")
    part.symlink_to(tmp_path / "moved", target_is_directory=True)
    with pytest.raises(ValidationError, match="symbolic link"):
        import_parquet(tmp_path / "ds", tmp_path / "copy")
    assert not (tmp_path / "copy").exists()


def test_the_intact_dataset_still_imports(embedded: Path, two_car: MissionStore,
                                          tmp_path: Path) -> None:
    with import_parquet(embedded, tmp_path / "copy") as copy:
        path = copy.image_path("car-0")
        source = two_car.image_path("car-0")
        assert path is not None and source is not None
        assert path.read_bytes() == source.read_bytes()
        assert path.resolve().is_relative_to((tmp_path / "copy" / "images").resolve())


def test_a_plain_dataset_with_an_image_path_outside_the_mission_is_refused(
        two_car: MissionStore, tmp_path: Path) -> None:
    """Issue 14, major 3: the path was stored, and a later export --embed-images read the
    file it names."""
    export_parquet(two_car, tmp_path / "ds")
    secret = tmp_path / "secret.txt"
    secret.write_text("private")
    _edit(tmp_path / "ds", "target", "image", 1, "../secret.txt")
    with pytest.raises(ValidationError, match=r"Target 'car-1'\.image: must be a path inside"):
        import_parquet(tmp_path / "ds", tmp_path / "copy")
    assert not (tmp_path / "copy").exists()


@pytest.fixture
def leaky(tmp_path: Path) -> tuple[Path, Path]:
    """A mission whose database names a file outside it as an image (written with raw Cypher,
    as an older lsg-db's import let it be), and the secret file."""
    secret = tmp_path / "secret.txt"
    secret.write_text("private")
    mission = tmp_path / "leaky"
    build_two_car_example(mission).close()
    with MissionStore.open(mission) as store:
        store.query(f"MATCH (t:Target {{id: 'car-0'}}) SET t.image = '{secret}'")
    return mission, secret


def test_export_never_reads_an_image_outside_the_mission(leaky: tuple[Path, Path],
                                                         tmp_path: Path) -> None:
    mission, _ = leaky
    with MissionStore.open(mission, read_only=True) as store:
        with pytest.raises(ValidationError, match=r"Target 'car-0'\.image: must be a path"):
            export_parquet(store, tmp_path / "out", embed_images=True)
        with pytest.raises(ValidationError, match=r"Target 'car-0'\.image: must be a path"):
            export_parquet(store, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_export_never_copies_a_linked_image(tmp_path: Path) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("private")
    mission = tmp_path / "m"
    build_two_car_example(mission).close()
    (mission / "images" / "car-0.png").unlink()
    (mission / "images" / "car-0.png").symlink_to(secret)
    with MissionStore.open(mission, read_only=True) as store:
        for embed in (False, True):
            with pytest.raises(ValidationError, match="symbolic link"):
                export_parquet(store, tmp_path / "out", embed_images=embed)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("label", "why"), [
    ("car/0", "without '/'"),
    ("car-0\n", "control character"),
    ("car-\x1b[2J\x1b]0;pwned\x07", "control character"),
    ("car-\x9b31m", "control character"),
    ("x" * (50 * 1024 * 1024), "longer than 1024 characters"),
    ("", "non-empty string"),
    ("..", "not '\\.' or '\\.\\.'"),
])
def test_import_applies_the_label_rules(two_car: MissionStore, tmp_path: Path, label: str,
                                        why: str) -> None:
    """Issue 14, major 5: such labels were imported and later printed raw to the terminal."""
    export_parquet(two_car, tmp_path / "ds")
    _edit(tmp_path / "ds", "target", "label", 0, label)
    with pytest.raises(ValidationError, match=rf"Target 'car-0'\.label: .*{why}") as caught:
        import_parquet(tmp_path / "ds", tmp_path / "copy")
    assert len(str(caught.value)) < 400  # the error never echoes the 50 MB
    assert not (tmp_path / "copy").exists()


@pytest.mark.parametrize(("folder", "column", "value", "match"), [
    ("target", "class", "car\x1b[31m", r"Target 'car-0'\.class: contains a control"),
    ("target", "class", "ca/r", r"Target row 0\.class: must be a non-empty string"),
    ("target", "removed_reason", "x" * 5000, r"Target 'car-0'\.removed_reason: is longer"),
    ("agent", "label", "sp\x1bot", r"Agent 'spot'\.label: contains a control"),
    ("target_edge", "kind", "symbolic\x07", r"TARGET_EDGE row 0\.kind: contains a control"),
    ("pose", "id", "car-0/Level-0/../pose-0", r"Pose row 0\.id: must be a node id"),
    ("pose", "id", "car-0/Level-0/pose-X", r"Pose .*\.id: .*does not end in its label"),
])
def test_every_text_column_is_checked(two_car: MissionStore, tmp_path: Path, folder: str,
                                      column: str, value: str, match: str) -> None:
    export_parquet(two_car, tmp_path / "ds")
    _edit(tmp_path / "ds", folder, column, 0, value)
    with pytest.raises(ValidationError, match=match):
        import_parquet(tmp_path / "ds", tmp_path / "copy")
    assert not (tmp_path / "copy").exists()


def test_event_text_is_checked(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as mission:
        with mission.transaction(t=1.5) as tx:
            car = tx.add(Target("car-0", "car", (4, 2, 0.8), 0.9, 5000, (640, 480)))
            tx.add(TargetEdge(mission.agent, car, EdgeKind.SYMBOLIC))
            tx.add(MissionEvent(Phase.EXPLORE_360, "register", target=car))
        export_parquet(mission, tmp_path / "ds")
    _edit(tmp_path / "ds", "missionevent", "kind", 0, "reg\x1b[0m")
    with pytest.raises(ValidationError, match=r"MissionEvent .*\.kind: contains a control"):
        import_parquet(tmp_path / "ds", tmp_path / "copy")
    assert not (tmp_path / "copy").exists()


@pytest.mark.parametrize(("manifest", "match"), [
    ("[1,2,3]", "not a JSON object"),
    ("{not json", "is not valid"),
    ('{"mission_id": "a/../b", "params": {}}', r"missions\.mission_id: must be letters"),
    ('{"mission_id": "x", "params": []}', "params object"),
])
def test_a_bad_dataset_manifest_is_one_validation_error(two_car: MissionStore, tmp_path: Path,
                                                        manifest: str, match: str) -> None:
    export_parquet(two_car, tmp_path / "ds")
    _edit(tmp_path / "ds", "missions", "manifest", 0, manifest)
    with pytest.raises(ValidationError, match=match):
        import_parquet(tmp_path / "ds", tmp_path / "copy")
    assert not (tmp_path / "copy").exists()


def test_a_file_that_is_not_parquet_is_one_validation_error(two_car: MissionStore,
                                                            tmp_path: Path) -> None:
    export_parquet(two_car, tmp_path / "ds")
    part = next((tmp_path / "ds" / "level").glob("mission_id=*/part-0.parquet"))
    part.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(ValidationError, match=r"level/mission_id=.* is not a readable Parquet"):
        import_parquet(tmp_path / "ds", tmp_path / "copy")
    assert not (tmp_path / "copy").exists()


def test_an_import_sweeps_dead_builds_beside_its_target_but_not_live_ones(
        embedded: Path, tmp_path: Path) -> None:
    from lsg_db._mission import WriterLock

    dead = tmp_path / ".copy.importing-deadbeef"
    live = tmp_path / ".copy.importing-0badcafe"
    for build in (dead, live):
        build.mkdir()
        (build / "lsg.db").write_bytes(b"half")
        (build / "writer.lock").write_text("")
    other = tmp_path / ".other.importing-deadbeef"  # another target's: never touched
    shutil.copytree(dead, other)
    held = WriterLock(live / "writer.lock")
    held.acquire()  # an import still running (in this process, as good as another)
    try:
        import_parquet(embedded, tmp_path / "copy").close()
        assert not dead.exists()
        assert live.exists() and other.exists()
    finally:
        held.release()


def test_an_export_sweeps_what_a_killed_export_left_but_never_overwrites(
        two_car: MissionStore, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    export_parquet(two_car, out)
    mission = two_car.mission_id
    shutil.rmtree(out / "missions" / f"mission_id={mission}")  # killed before the manifest
    (out / f".lsg-export-{mission}-12345678").mkdir()
    stray = out / "pose" / f"mission_id={mission}" / "part-0.parquet"
    stray.write_bytes(b"half a file")
    export_parquet(two_car, out)
    assert not list(out.glob(".lsg-export-*"))
    import_parquet(out, tmp_path / "copy").close()
    with pytest.raises(MissionExistsError, match="already exported"):
        export_parquet(two_car, out)
