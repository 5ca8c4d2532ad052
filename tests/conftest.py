"""Shared fixtures: a temporary mission, and the paper's two-car LSG built once per session."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from lsg_db import MissionStore, build_two_car_example, engine_name


@pytest.fixture(scope="session")
def engine() -> str:
    """The engine this test run uses (``LSG_ENGINE``, default ladybug)."""
    return engine_name()


@pytest.fixture
def store(tmp_path: Path) -> Iterator[MissionStore]:
    """A new, empty mission open for writing (agent ``agent`` at the origin)."""
    s = MissionStore.create(tmp_path / "mission")
    yield s
    s.close()


@pytest.fixture(scope="session")
def two_car_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The two-car field mission, written once; open it read-only in tests."""
    path = tmp_path_factory.mktemp("two-car") / "mission"
    build_two_car_example(path).close()
    return path


@pytest.fixture
def two_car(two_car_path: Path) -> Iterator[MissionStore]:
    """The two-car mission, open read-only."""
    s = MissionStore.open(two_car_path, read_only=True)
    yield s
    s.close()
