"""Hostile mission directories: a writer lock never followed through a link, a held mission
never removed, a manifest whose id disagrees with the database refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lsg_db import (
    Level,
    MissionExistsError,
    MissionLockedError,
    MissionNotFoundError,
    MissionStore,
    Target,
    ValidationError,
    build_two_car_example,
    export_parquet,
    remove_mission,
)
from lsg_db._images import write_image


def test_a_linked_writer_lock_is_refused_and_its_target_untouched(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m"):
        pass
    victim = tmp_path / "victim.txt"
    victim.write_text("do not truncate me")
    lock = tmp_path / "m" / "writer.lock"
    lock.unlink()
    lock.symlink_to(victim)
    with pytest.raises(MissionLockedError, match=r"writer\.lock"):
        MissionStore.open(tmp_path / "m")
    assert victim.read_text() == "do not truncate me"


def test_remove_mission_refuses_a_mission_open_for_writing(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as store:
        with pytest.raises(MissionLockedError, match="not removing it"):
            remove_mission(tmp_path / "m")
        assert (tmp_path / "m" / "mission.json").is_file()
        assert store.local_graph is not None
    remove_mission(tmp_path / "m")
    assert [p.name for p in (tmp_path / "m").iterdir()] == ["writer.lock"]
    build_two_car_example(tmp_path / "m", images=False).close()  # the directory is reusable


def test_remove_mission_refuses_a_directory_that_is_not_a_mission(tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "file").write_text("x")
    with pytest.raises(MissionExistsError, match="not a mission"):
        remove_mission(tmp_path / "d")
    assert (tmp_path / "d" / "file").exists()


def _edit_manifest(mission: Path, **changes: object) -> None:
    path = mission / "mission.json"
    data = json.loads(path.read_text())
    data.update(changes)
    path.write_text(json.dumps(data))


@pytest.mark.parametrize("bad", ["x/../../ESCAPED", "..", "/etc", "a\x1b[31m", "", "x" * 200,
                                 7, None])
def test_a_manifest_mission_id_that_is_not_an_id_is_refused(tmp_path: Path, bad: object
                                                            ) -> None:
    build_two_car_example(tmp_path / "m", images=False).close()
    _edit_manifest(tmp_path / "m", mission_id=bad)
    with pytest.raises(ValidationError, match=r"not a valid mission manifest: mission_id: must "
                                              r"be letters, digits"):
        MissionStore.open(tmp_path / "m", read_only=True)


def test_export_refuses_an_escaping_manifest_id_and_writes_nothing(tmp_path: Path) -> None:
    """Issue 14, major 4: ``mission_id`` edited to ``x/../../ESCAPED``."""
    mission = tmp_path / "m"
    build_two_car_example(mission, images=False).close()
    _edit_manifest(mission, mission_id="x/../../ESCAPED")
    out = tmp_path / "out" / "ds"
    before = {p for p in tmp_path.rglob("*")}
    with pytest.raises(ValidationError, match="mission_id"), \
            MissionStore.open(mission, read_only=True) as store:
        export_parquet(store, out)
    assert {p for p in tmp_path.rglob("*")} == before


def test_a_manifest_id_the_database_does_not_hold_is_refused_on_open(tmp_path: Path) -> None:
    """An edited mission.json id is refused when the mission is opened (so nothing, export
    included, ever acts on the wrong id), naming both ids."""
    mission = tmp_path / "m"
    build_two_car_example(mission, images=False).close()
    with MissionStore.open(mission, read_only=True) as store:
        real = store.mission_id
    _edit_manifest(mission, mission_id="20200101T000000-deadbeef")
    for read_only in (True, False):
        with pytest.raises(ValidationError, match=f"its database '{real}'"):
            MissionStore.open(mission, read_only=read_only)



@pytest.mark.parametrize(("text", "why"), [
    ("[]", "JSON list, not an object"),
    ('{"format": "lsg-mission", "mission_id": "a", "engine": "ladybug", "engine_version": "1",'
     ' "schema_version": "1", "created": "now"}', "schema_version must be int, got '1'"),
])
def test_a_malformed_manifest_is_one_validation_error(tmp_path: Path, text: str, why: str
                                                      ) -> None:
    build_two_car_example(tmp_path / "m", images=False).close()
    (tmp_path / "m" / "mission.json").write_text(text)
    with pytest.raises(ValidationError, match=why):
        MissionStore.open(tmp_path / "m", read_only=True)


@pytest.mark.parametrize("label", [".", "..", "a\x7fb", "a\x9b[31mred", "x" * 257])
def test_labels_that_are_path_parts_or_control_characters_are_refused(label: str) -> None:
    """A target and a level labelled '..' would put a pose's image at images/../../pose-0.png,
    outside the mission; DEL and C1 characters (CSI is \\x9b) are terminal escapes."""
    with pytest.raises(ValidationError, match="must be a non-empty string"):
        Target(label, "car", (4, 2, 0.8), 0.9, 5000, (640, 480))
    with pytest.raises(ValidationError, match="must be a non-empty string"):
        Level(parent="car-0", index=0, position=(4, 2, 0), label=label)


def test_write_image_never_leaves_the_images_folder(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match=r"has a '\.' or '\.\.' part"):
        write_image(tmp_path / "m" / "images" / ".." / ".." / "pose-0.png",
                    np.zeros((4, 4, 3), np.uint8))
    assert not (tmp_path / "pose-0.png").exists()


def test_a_missing_directory_is_named_as_missing(tmp_path: Path) -> None:
    with pytest.raises(MissionNotFoundError, match="the path does not exist"):
        MissionStore.open(tmp_path / "nowhere", read_only=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(MissionNotFoundError, match="the path is not a directory"):
        MissionStore.open(tmp_path / "file", read_only=True)
    (tmp_path / "empty").mkdir()
    with pytest.raises(MissionNotFoundError, match=r"no mission\.json in it"):
        MissionStore.open(tmp_path / "empty", read_only=True)
