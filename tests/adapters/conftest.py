"""Fixtures of the adapter tests: a simulated robot in a one-car world."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

import sim
from adapters.sim_robot import SimRobot


@pytest.fixture(scope="module")
def car_robot() -> Iterator[SimRobot]:
    """A Spot-like robot 4.9 m to the right of a car, facing it."""
    with SimRobot.launch(sim.showroom("car", seed=3)) as robot:
        yield robot
