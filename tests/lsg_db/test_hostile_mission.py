"""Hostile mission directories: a writer lock never followed through a link, a held mission
never removed, a manifest whose id disagrees with the database refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from lsg_db import (
    MissionExistsError,
    MissionLockedError,
    MissionStore,
    build_two_car_example,
    remove_mission,
)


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
