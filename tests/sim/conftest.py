"""Fixtures of the simulator tests: small worlds, built once per module."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

import sim


@pytest.fixture(scope="module")
def car_world() -> Iterator[sim.World]:
    """One car at the origin heading +x, a wall at y = -12, the start at y = -4.9."""
    with sim.World(sim.showroom("car", seed=3)) as world:
        yield world


@pytest.fixture(scope="module")
def city_world() -> Iterator[sim.World]:
    with sim.World(sim.small_city()) as world:
        yield world


@pytest.fixture(scope="module")
def campus_world() -> Iterator[sim.World]:
    with sim.World(sim.campus_two_cars()) as world:
        yield world
