"""Fixtures of the query-language tests: sessions and resolvers on the two-car mission."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from dsl import Resolver, Session
from lsg_db import MissionStore


@pytest.fixture(scope="module")
def mission(two_car_path: object) -> Iterator[MissionStore]:
    """The two-car mission, open read-only once per test module."""
    store = MissionStore.open(two_car_path, read_only=True)  # type: ignore[arg-type]
    yield store
    store.close()


@pytest.fixture(scope="module")
def session(mission: MissionStore) -> Session:
    return Session(mission)


@pytest.fixture(scope="module")
def resolver(mission: MissionStore) -> Resolver:
    return Resolver(mission)
