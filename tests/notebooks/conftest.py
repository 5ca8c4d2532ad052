"""Fixtures of the notebook tests: a second two-car mission (another seed) for fleets."""

from __future__ import annotations

from pathlib import Path

import pytest

from lsg_db import build_two_car_example


@pytest.fixture(scope="session")
def second_mission_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A two-car mission with another seed and mission id, written once."""
    path = tmp_path_factory.mktemp("two-car-b") / "mission"
    build_two_car_example(path, seed=3).close()
    return path
