"""Boston Dynamics Spot: the ``Robot`` port over the Spot SDK, and a Spot the simulator plays.

* :class:`SpotRobot` drives a Spot (real or simulated) with the SDK's own clients.
* :class:`SimSpot` and :class:`SpotServer` serve a pybullet world over the Spot API
  (``lsg sim spot-server``).

Needs the ``spot`` extra (``pip install 'lsg-db[spot]'``); the simulated Spot also needs
``sim``. Names are imported on first use, so ``import adapters.spot`` always works and the
errors are importable without the extra.
"""

from __future__ import annotations

import importlib
from typing import Any

from ._errors import (
    INSTALL_HINT,
    SpotAuthError,
    SpotCommandError,
    SpotConnectionError,
    SpotError,
    SpotEstopError,
    SpotImageError,
    SpotLeaseError,
    SpotPowerError,
    SpotTimeoutError,
    missing_extra,
)

__all__ = [
    "CAMERA_FRAME",
    "DEPTH_SOURCE",
    "INSTALL_HINT",
    "LIDAR_SOURCE",
    "RGB_SOURCE",
    "SEGMENTATION_SOURCE",
    "CertificatePaths",
    "MissionSpot",
    "SimSpot",
    "SpotAuthError",
    "SpotCommandError",
    "SpotConnectionError",
    "SpotError",
    "SpotEstopError",
    "SpotImageError",
    "SpotLeaseError",
    "SpotPowerError",
    "SpotRobot",
    "SpotServer",
    "SpotTimeoutError",
    "ensure_certificates",
    "parse_address",
    "parse_nickname",
]

_LAZY = {
    "SpotRobot": "_robot",
    "MissionSpot": "_mission",
    "parse_nickname": "_mission",
    "parse_address": "_robot",
    "SimSpot": "_simspot",
    "SpotServer": "_server",
    "RGB_SOURCE": "_server",
    "DEPTH_SOURCE": "_server",
    "LIDAR_SOURCE": "_server",
    "SEGMENTATION_SOURCE": "_server",
    "CAMERA_FRAME": "_server",
    "CertificatePaths": "_certs",
    "ensure_certificates": "_certs",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'adapters.spot' has no attribute {name!r}")
    try:
        mod = importlib.import_module(f".{module}", __name__)
    except ImportError as exc:
        if exc.name is not None and exc.name.split(".")[0] in ("bosdyn", "grpc", "cryptography"):
            raise missing_extra(exc) from exc
        raise
    return getattr(mod, name)
