"""A simulated Spot killed mid-sequence and restarted; ``lsg sim spot-server`` option errors."""

from __future__ import annotations

import importlib.util
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pybullet", reason="the simulated Spot needs the 'sim' extra (pybullet)")
pytest.importorskip("bosdyn.client",
                    reason="the Spot tests need the 'spot' extra: pip install 'lsg-db[spot]'")

from adapters.spot import SpotConnectionError, SpotError, SpotRobot

_spec = importlib.util.spec_from_file_location(
    "_spot_test_support", Path(__file__).with_name("test_spot_support.py"))
assert _spec is not None and _spec.loader is not None
support: Any = sys.modules.setdefault(_spec.name, importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(support)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def creds(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("BOSDYN_CLIENT_USERNAME", "operator")
    monkeypatch.setenv("BOSDYN_CLIENT_PASSWORD", "s3cret-from-env")


@pytest.fixture
def server(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    monkeypatch.setenv("SPOT_TEST_PASSWORD", "s3cret-from-env")
    port = free_port()
    extra = ("--username", "operator", "--password-env", "SPOT_TEST_PASSWORD")
    srv = support.start("campus-two-cars", tmp_path / "certs", port=port, extra=extra)
    srv.extra = extra
    srv.certs = tmp_path / "certs"
    yield srv
    srv.stop()


def test_killed_server_is_a_clear_error_and_a_fresh_robot_continues(server: Any,
                                                                     creds: None) -> None:
    robot = SpotRobot("127.0.0.1", port=server.port, ca=server.ca, rpc_timeout=2.0)
    try:
        assert robot.move_to([2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]).reached
        server.kill()
        t = time.monotonic()
        with pytest.raises(SpotConnectionError, match=f"127.0.0.1:{server.port}"):
            robot.capture()
        with pytest.raises(SpotError):
            robot.move_to([3.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        assert time.monotonic() - t < 10
    finally:
        t = time.monotonic()
        robot.close()  # the robot is gone: logged, not raised, and no hang
        assert time.monotonic() - t < 30
    restarted = support.start("campus-two-cars", server.certs, port=server.port,
                              extra=server.extra)
    try:
        assert restarted.port == server.port and restarted.ca == server.ca  # same CA kept
        with SpotRobot("127.0.0.1", port=restarted.port, ca=restarted.ca,
                       rpc_timeout=2.0) as again:
            np.testing.assert_allclose(again.pose()[:2], [0.0, 0.0], atol=1e-9)  # rebooted
            assert again.move_to([2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]).reached
            assert again.capture().depth.any()
    finally:
        restarted.stop()


def run_cli(args: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    import os

    return subprocess.run(support.command(args), capture_output=True, text=True, timeout=60,
                          env={**os.environ, **(env or {})})


def test_cli_rejects_a_missing_password_variable(tmp_path: Path) -> None:
    res = run_cli(["campus-two-cars", "--certs", str(tmp_path), "--password-env",
                   "LSG_TEST_NO_SUCH_VAR"])
    assert res.returncode == 1
    assert res.stderr.strip().splitlines() == [
        "lsg: error: --password-env LSG_TEST_NO_SUCH_VAR: that environment variable is not set"]
    assert res.stdout == ""


def test_cli_rejects_an_unknown_scenario(tmp_path: Path) -> None:
    res = run_cli(["no-such-town", "--certs", str(tmp_path)])
    assert res.returncode == 1
    [line] = [x for x in res.stderr.strip().splitlines()
              if not x.startswith("pybullet build time")]  # printed by pybullet's C code
    assert line.startswith("lsg: error: SCENARIO 'no-such-town': unknown scenario")
