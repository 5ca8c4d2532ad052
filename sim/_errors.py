"""Errors raised by the simulator.

``sim`` knows nothing of the store, so it has its own small error root. Every subclass also
derives from the builtin exception a caller would naturally catch.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "InvalidPoseError",
    "ScenarioError",
    "SimError",
    "SimUnavailableError",
    "UnknownClassError",
    "UnknownScenarioError",
    "WorldClosedError",
]

INSTALL_HINT = "pip install 'lsg-db[sim]'"


class SimError(Exception):
    """Root of every error the simulator raises."""


class SimUnavailableError(SimError, ImportError):
    """pybullet (the ``sim`` extra) is not installed."""


class UnknownScenarioError(SimError, ValueError):
    """A scenario name that is not one of the known scenarios."""


class ScenarioError(SimError, ValueError):
    """A scenario cannot be built with the parameters given (e.g. too many targets)."""


class ConfigError(SimError, ValueError):
    """Invalid parameters of a sensor or robot model."""


class InvalidPoseError(SimError, ValueError):
    """A pose that is not a finite 7-vector (or 4-vector x, y, z, yaw where one is accepted)."""


class UnknownClassError(SimError, ValueError):
    """A target or part class the simulator does not model."""


class WorldClosedError(SimError, RuntimeError):
    """An operation on a world whose physics client has been disconnected."""
