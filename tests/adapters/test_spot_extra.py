"""Without the ``spot`` extra, ``adapters`` still imports and says what to install."""

from __future__ import annotations

import subprocess
import sys

CODE = """
import sys
for name in ("bosdyn", "bosdyn.client", "grpc"):
    sys.modules[name] = None  # as if the extra were not installed
import adapters, adapters.spot
from adapters.spot import SpotError
from lsg_db import LSGError, MissingExtraError
assert issubclass(SpotError, LSGError)
try:
    adapters.spot.SpotRobot
except MissingExtraError as exc:
    print(exc)
else:
    raise SystemExit("no MissingExtraError")
"""


def test_missing_spot_extra_is_one_line_naming_the_install() -> None:
    res = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr
    [line] = res.stdout.strip().splitlines()
    assert line.endswith("pip install 'lsg-db[spot]'")
    assert "Spot" in line
