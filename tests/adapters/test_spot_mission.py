"""``lsg mission run --spot`` against ``lsg sim spot-server campus-two-cars``: the mission over
the Spot SDK matches the direct simulator mission; bad password, E-Stop and a killed server.

One server for the module (loopback only, ``--time-scale 50``); the kill test runs last and
restarts it on the same port and certificates.
"""

from __future__ import annotations

import importlib.util
import json
import os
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

import bosdyn.client
from bosdyn.client.estop import EstopClient, EstopEndpoint, EstopKeepAlive

from lsg_db import Layer, MissionStore, Status

_spec = importlib.util.spec_from_file_location(
    "_spot_test_support", Path(__file__).with_name("test_spot_support.py"))
assert _spec is not None and _spec.loader is not None
support: Any = sys.modules.setdefault(_spec.name, importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(support)

pytestmark = pytest.mark.slow

SCENARIO = "campus-two-cars"
SERVER_ARGS = ("--seed", "0", "--camera", "320x240", "--time-scale", "50")
ENV = {**os.environ, "BOSDYN_CLIENT_USERNAME": "user", "BOSDYN_CLIENT_PASSWORD": "password"}


def _lsg(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from adapters._cli import main; "
            "sys.exit(main(sys.argv[1:]))", *args]


def _spot_run(server: Any, out: Path) -> list[str]:
    # --noise none: the gt noise is keyed by the frame's mission time, which over Spot is
    # wall time; without it both missions see the same detections
    return _lsg("mission", "run", "--spot", f"127.0.0.1:{server.port}", "--spot-ca",
                str(server.ca), "--segmenter", "gt", "--noise", "none", "--out", str(out),
                "--json")


def _last_json(text: str) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(text.strip().splitlines()[-1])
    return out


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    certs = tmp_path_factory.mktemp("spot-certs")
    box: dict[str, Any] = {"server": support.start(SCENARIO, certs, extra=SERVER_ARGS),
                           "certs": certs}
    yield box
    box["server"].stop()


def _targets(path: Path) -> dict[tuple[float, float], dict[str, Any]]:
    """Inspected targets keyed by their position rounded to 1 m (ids are detection numbers)."""
    out = {}
    with MissionStore.open(path, read_only=True) as store:
        for tid in store.targets(Status.INSPECTED):
            levels = store.local_graph(Layer.LEVEL, tid).children
            poses = [store.local_graph(Layer.POSE, lv).pose_of(p)[:3].tolist()
                     for lv in levels for p in store.local_graph(Layer.POSE, lv).children]
            x, y = store.node(tid).properties["position"][:2]
            out[(round(x), round(y))] = {"id": tid, "levels": len(levels), "poses": poses}
    return out


def _poses(path: Path) -> dict[str, list[float]]:
    with MissionStore.open(path, read_only=True) as store:
        ids, _, _ = store.nodes(Layer.POSE)
        return {i: list(store.node(i).properties["pose"]) for i in ids}


def _wait_for_inspection(proc: subprocess.Popen[str], out: Path, *, steps: int,
                         timeout: float = 120.0) -> None:
    """Block until the mission's checkpoint is inside an inspection, ``steps`` steps in."""
    deadline = time.monotonic() + timeout
    path = out / "loop.json"
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            stdout, stderr = proc.communicate()
            raise AssertionError(f"the mission ended early: {stdout[-1000:]} {stderr[-2000:]}")
        try:
            after = json.loads(path.read_text(encoding="utf-8"))["after"]
        except (OSError, ValueError, KeyError):
            after = None
        if after is not None and after["phase"] == "inspect" and after["steps"] >= steps:
            return
        time.sleep(0.05)
    raise AssertionError("the mission did not reach an inspection in time")


def _assert_kept_and_complete(before: dict[str, list[float]], path: Path) -> None:
    after = _poses(path)
    assert before, "the fault came before any pose was committed"
    for pid, pose in before.items():
        assert pid in after, f"{pid} committed before the fault is gone"
        assert after[pid] == pytest.approx(pose, abs=1e-9), pid
    targets = _targets(path)
    assert len(targets) == 2 and all(t["levels"] == 1 and len(t["poses"]) >= 8
                                     for t in targets.values()), targets


def test_mission_over_spot_matches_the_direct_simulator_mission(
        server: dict[str, Any], tmp_path: Path) -> None:
    direct = subprocess.run(
        _lsg("mission", "run", SCENARIO, "--seed", "0", "--segmenter", "gt", "--noise", "none",
             "--out",
             str(tmp_path / "direct"), "--json"),
        capture_output=True, text=True, timeout=300, check=False)
    assert direct.returncode == 0, direct.stderr[-2000:]
    done = subprocess.run(_spot_run(server["server"], tmp_path / "spot"), capture_output=True,
                          text=True, timeout=300, check=False, env=ENV)
    assert done.returncode == 0, done.stderr[-2000:]
    report, ref = _last_json(done.stdout), _last_json(direct.stdout)
    assert (report["scenario"], report["seed"]) == (SCENARIO, 0)  # from the robot's id
    # both cars of the scenario's truth, each matched to an inspected target
    assert [r["truth"] for r in report["score"]] == [r["truth"] for r in ref["score"]]
    assert all(r["inspected"] is not None for r in report["score"]), report["score"]
    a, b = _targets(tmp_path / "direct"), _targets(tmp_path / "spot")
    assert set(a) == set(b), (a, b)
    for key, ta in a.items():
        tb = b[key]
        assert tb["levels"] == ta["levels"], key
        na, nb = len(ta["poses"]), len(tb["poses"])
        assert abs(nb - na) <= 0.1 * na, (key, na, nb)
        # the view poses themselves: ground footprints where the simulator's robot stood
        n = min(na, nb)
        np.testing.assert_allclose(tb["poses"][:n], ta["poses"][:n], atol=0.1, err_msg=str(key))
    # the lease came back: another client can acquire it at once
    sdk = bosdyn.client.create_standard_sdk("probe", cert_resource_glob=str(server["server"].ca))
    robot = sdk.create_robot("127.0.0.1")
    robot.update_secure_channel_port(server["server"].port)
    robot.authenticate("user", "password", timeout=5)
    lease_client = robot.ensure_client("lease")
    lease = lease_client.acquire(timeout=5)
    lease_client.return_lease(lease, timeout=5)
    robot.shutdown()


def test_bad_password_is_a_clear_error_and_writes_nothing(server: dict[str, Any],
                                                          tmp_path: Path) -> None:
    out = tmp_path / "m"
    env = {**ENV, "BOSDYN_CLIENT_PASSWORD": "wrong"}
    done = subprocess.run(_spot_run(server["server"], out), capture_output=True, text=True,
                          timeout=120, check=False, env=env)
    assert done.returncode == 1
    error = _last_json(done.stdout)["error"]
    assert error["type"] == "SpotAuthError"
    assert "wrong user name or password" in error["message"]
    assert "wrong" not in error["message"].replace("wrong user", "")  # no password echoed
    assert "Traceback" not in done.stderr
    assert not out.exists()


def test_estop_mid_mission_stops_clearly_and_resumes(server: dict[str, Any],
                                                     tmp_path: Path) -> None:
    srv = server["server"]
    sdk = bosdyn.client.create_standard_sdk("estop-operator", cert_resource_glob=str(srv.ca))
    operator = sdk.create_robot("127.0.0.1")
    operator.update_secure_channel_port(srv.port)
    operator.authenticate("user", "password", timeout=5)
    estop_client = operator.ensure_client(EstopClient.default_service_name)
    endpoint = EstopEndpoint(estop_client, "operator", estop_timeout=9.0)
    endpoint.force_simple_setup()
    keep = EstopKeepAlive(endpoint)
    out = tmp_path / "m"
    try:
        deadline = time.monotonic() + 5
        while estop_client.get_status(timeout=5).stop_level != 4 and time.monotonic() < deadline:
            time.sleep(0.05)
        proc = subprocess.Popen(_spot_run(srv, out), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=ENV)
        try:
            _wait_for_inspection(proc, out, steps=12)
            keep.stop()  # the operator presses the E-Stop
            stdout, stderr = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 1, stderr[-2000:]
        error = _last_json(stdout)["error"]
        assert error["type"] == "SpotEstopError" and "E-Stopped" in error["message"]
        assert f"lsg mission resume {out}" in error["message"]
        before = _poses(out)  # the store opens: intact
        keep.allow()
        resumed = subprocess.run(_lsg("mission", "resume", str(out), "--json"),
                                 capture_output=True, text=True, timeout=300, check=False,
                                 env=ENV)
        assert resumed.returncode == 0, resumed.stderr[-2000:]
    finally:
        keep.shutdown()
        endpoint.deregister()
        operator.shutdown()
    _assert_kept_and_complete(before, out)


def test_server_killed_mid_mission_then_restarted_resumes_without_loss(
        server: dict[str, Any], tmp_path: Path) -> None:
    srv = server["server"]
    out = tmp_path / "m"
    proc = subprocess.Popen(_spot_run(srv, out), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        _wait_for_inspection(proc, out, steps=20)
        srv.kill()
        stdout, stderr = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, stderr[-2000:]
    error = _last_json(stdout)["error"]
    assert error["type"] in ("SpotConnectionError", "SpotTimeoutError"), error
    assert "stopped between frames" in error["message"]
    assert f"lsg mission resume {out}" in error["message"]
    before = _poses(out)
    checkpoint = json.loads((out / "loop.json").read_text(encoding="utf-8"))
    # a rebooted Spot: same port and CA, the body back at the scenario's start
    server["server"] = support.start(SCENARIO, server["certs"], port=srv.port,
                                     extra=SERVER_ARGS)
    resumed = subprocess.run(_lsg("mission", "resume", str(out), "--json"),
                             capture_output=True, text=True, timeout=300, check=False, env=ENV)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    report = _last_json(resumed.stdout)
    assert all(r["inspected"] is not None for r in report["score"]), report["score"]
    # it walked from the rebooted Spot's start back to the checkpointed pose (no teleport)
    walk = report["spot"]["walked_back"]
    assert walk and walk[0] == pytest.approx([0.0, 0.0], abs=1e-6), walk
    ends = [checkpoint[k]["pose"][:2] for k in ("before", "after")]
    assert any(np.hypot(walk[-1][0] - e[0], walk[-1][1] - e[1]) < 0.05 for e in ends), (walk,
                                                                                       ends)
    _assert_kept_and_complete(before, out)


@pytest.mark.parametrize(("args", "message"), [
    (["--out", "{out}"], "give a SCENARIO"),
    ([SCENARIO, "--spot", "127.0.0.1:1", "--out", "{out}"], "leave out SCENARIO"),
    (["--spot", "127.0.0.1:1", "--robot", "uav", "--out", "{out}"], "--robot uav"),
    (["--spot", "127.0.0.1:99999", "--out", "{out}"], "1..65535"),
])
def test_spot_arguments_are_checked_before_connecting(
        args: list[str], message: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    from adapters._cli import main

    out = tmp_path / "m"
    assert main(["mission", "run", *[a.replace("{out}", str(out)) for a in args]]) == 1
    assert message in capsys.readouterr().err
    assert not out.exists()
