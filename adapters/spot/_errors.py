"""Errors of the Spot adapter (importable without the ``spot`` extra)."""

from __future__ import annotations

from lsg_db import LSGError, MissingExtraError

__all__ = [
    "INSTALL_HINT",
    "SpotAuthError",
    "SpotCommandError",
    "SpotConnectionError",
    "SpotError",
    "SpotEstopError",
    "SpotImageError",
    "SpotLeaseError",
    "SpotPowerError",
    "SpotTimeoutError",
    "missing_extra",
]

INSTALL_HINT = "pip install 'lsg-db[spot]'"


class SpotError(LSGError):
    """Something went wrong talking to a Spot (real or simulated)."""


class SpotConnectionError(SpotError, ConnectionError):
    """The robot could not be reached, or the link was lost."""


class SpotTimeoutError(SpotError, TimeoutError):
    """The robot did not answer or finish in time."""


class SpotAuthError(SpotError, PermissionError):
    """Missing or wrong credentials."""


class SpotLeaseError(SpotError, RuntimeError):
    """The body lease could not be acquired, or another client took it."""


class SpotEstopError(SpotError, RuntimeError):
    """The robot is E-Stopped."""


class SpotPowerError(SpotError, RuntimeError):
    """The motors could not be powered on (or went off)."""


class SpotCommandError(SpotError, RuntimeError):
    """The robot refused or abandoned a command."""


class SpotImageError(SpotError, ValueError):
    """An image source is missing or returned something unusable."""


def missing_extra(exc: ImportError) -> MissingExtraError:
    """The one-line error for a missing ``spot`` extra."""
    return MissingExtraError(
        f"the Spot adapter needs the Boston Dynamics SDK ({exc.name or exc}): {INSTALL_HINT}"
    )
