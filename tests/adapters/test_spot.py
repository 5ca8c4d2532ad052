"""The simulated Spot over the real Spot SDK: a stock SDK client, and SpotRobot against it.

One ``lsg sim spot-server campus-two-cars`` per module, on 127.0.0.1. References are
independent of the code under test: the stock SDK's own clients, and a direct in-process
``SimRobot`` of the same scenario doing the same moves.
"""

from __future__ import annotations

import importlib.util
import math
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
from bosdyn.api import image_pb2
from bosdyn.client import frame_helpers
from bosdyn.client.auth import InvalidLoginError
from bosdyn.client.estop import EstopClient, EstopEndpoint, EstopKeepAlive
from bosdyn.client.exceptions import UnauthenticatedError
from bosdyn.client.image import (
    ImageClient,
    UnknownImageSourceError,
    build_image_request,
)
from bosdyn.client.lease import LeaseClient
from bosdyn.client.robot_state import RobotStateClient

from adapters.sim_robot import SimFrame, SimRobot
from adapters.spot import (
    SEGMENTATION_SOURCE,
    SpotAuthError,
    SpotEstopError,
    SpotLeaseError,
    SpotRobot,
)
from lsg_db import LSGError

_spec = importlib.util.spec_from_file_location(
    "_spot_test_support", Path(__file__).with_name("test_spot_support.py"))
assert _spec is not None and _spec.loader is not None
support: Any = sys.modules.setdefault(_spec.name, importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(support)

SCENARIO = "campus-two-cars"


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    srv = support.start(SCENARIO, tmp_path_factory.mktemp("spot-certs"))
    yield srv
    srv.stop()


@pytest.fixture
def creds(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("BOSDYN_CLIENT_USERNAME", "user")
    monkeypatch.setenv("BOSDYN_CLIENT_PASSWORD", "password")


def stock_robot(server: Any, name: str = "stock-client") -> Any:
    sdk = bosdyn.client.create_standard_sdk(name, cert_resource_glob=str(server.ca))
    robot = sdk.create_robot("127.0.0.1")
    robot.update_secure_channel_port(server.port)
    return robot


def spot(server: Any, **kw: Any) -> SpotRobot:
    return SpotRobot("127.0.0.1", port=server.port, ca=server.ca, rpc_timeout=3.0, **kw)


def yaw_of(q: np.ndarray) -> float:
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def test_server_prints_one_line_with_the_real_port(server: Any) -> None:
    assert server.port > 0
    assert server.line == f"spot-server listening on 127.0.0.1:{server.port} ca={server.ca}"
    assert server.ca.name == "ca.pem" and server.ca.is_file()


def test_stock_sdk_client_logs_in_syncs_reads_state_and_gets_images(server: Any) -> None:
    robot = stock_robot(server)
    assert robot.get_id().species == "spot"
    with pytest.raises(UnauthenticatedError):  # nothing but auth and id before logging in
        robot.ensure_client(RobotStateClient.default_service_name).get_robot_state(timeout=5)
    with pytest.raises(InvalidLoginError):
        robot.authenticate("user", "not-the-password", timeout=5)
    robot.authenticate("user", "password", timeout=5)
    robot.time_sync.wait_for_sync(timeout_sec=5)
    assert abs(robot.time_sync.get_robot_clock_skew().ToNanoseconds()) < 50_000_000
    state = robot.ensure_client(RobotStateClient.default_service_name).get_robot_state(
        timeout=5)
    body = frame_helpers.get_odom_tform_body(state.kinematic_state.transforms_snapshot)
    assert (body.x, body.y) == pytest.approx((0.0, 0.0), abs=1e-9)  # the scenario's start
    assert not robot.is_estopped(timeout=5)
    images = robot.ensure_client(ImageClient.default_service_name)
    sources = {s.name: s for s in images.list_image_sources(timeout=5)}
    rgb_src = sources["frontleft_fisheye_image"]
    depth_src = sources["frontleft_depth_in_visual_frame"]
    assert depth_src.image_type == image_pb2.ImageSource.IMAGE_TYPE_DEPTH
    assert (depth_src.cols, depth_src.rows) == (rgb_src.cols, rgb_src.rows)
    assert depth_src.pinhole.intrinsics == rgb_src.pinhole.intrinsics
    [rgb, depth] = images.get_image([
        build_image_request("frontleft_fisheye_image"),  # the robot picks JPEG
        build_image_request("frontleft_depth_in_visual_frame"),
    ], timeout=10)
    assert rgb.shot.image.format == image_pb2.Image.FORMAT_JPEG
    import io

    from PIL import Image
    jpg = Image.open(io.BytesIO(rgb.shot.image.data))
    assert jpg.size == (rgb_src.cols, rgb_src.rows)
    assert depth.shot.image.pixel_format == image_pb2.Image.PIXEL_FORMAT_DEPTH_U16
    assert len(depth.shot.image.data) == 2 * depth_src.cols * depth_src.rows
    with pytest.raises(UnknownImageSourceError):
        images.get_image_from_sources(["no_such_camera"], timeout=5)
    robot.time_sync.stop()
    robot.shutdown()


def test_spot_robot_moves_and_sees_what_the_simulator_does(server: Any, creds: None) -> None:
    ref = SimRobot.launch(SCENARIO)
    goals = [np.array([3.0, 1.0, 0.0, 0.0, 0.0, math.sin(math.pi / 8), math.cos(math.pi / 8)]),
             np.array([12.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])]  # the second runs into car-0
    try:
        with spot(server, segmentation_source=SEGMENTATION_SOURCE) as robot:
            assert SCENARIO in robot.robot_id.nickname
            for goal in goals:
                got = robot.move_to(goal)
                want = ref.move_to(goal)
                assert got.reached == want.reached
                np.testing.assert_allclose(got.pose[:2], want.pose[:2], atol=1e-6)
                assert yaw_of(got.pose[3:]) == pytest.approx(yaw_of(want.pose[3:]), abs=1e-6)
                np.testing.assert_allclose(robot.pose()[:2], want.pose[:2], atol=1e-6)
            assert not got.reached and got.reason is not None and "blocked" in got.reason
            frame = robot.capture()
            truth = ref.capture()
    finally:
        ref.close()
    assert frame.intrinsics == truth.intrinsics
    np.testing.assert_allclose(frame.camera_pose[:3], truth.camera_pose[:3], atol=1e-9)
    assert abs(float(np.dot(frame.camera_pose[3:], truth.camera_pose[3:]))) == pytest.approx(1.0)
    both = (frame.depth > 0) & (truth.depth > 0)
    assert both.mean() > 0.5 and np.array_equal(frame.depth > 0, truth.depth > 0)
    assert np.abs(frame.depth[both] - truth.depth[both]).max() <= 0.0005 + 1e-6  # mm steps
    assert np.mean(np.all(frame.rgb == truth.rgb, axis=-1)) > 0.999
    assert isinstance(frame, SimFrame)  # the simulator's ground truth rides along
    assert np.mean(frame.object_ids == truth.object_ids) > 0.999
    assert np.mean(frame.link_ids == truth.link_ids) > 0.999


def test_bad_or_missing_credentials_are_a_clear_error(server: Any,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("BOSDYN_CLIENT_PASSWORD", raising=False)
    monkeypatch.setenv("BOSDYN_CLIENT_USERNAME", "user")
    with pytest.raises(SpotAuthError, match="BOSDYN_CLIENT_PASSWORD"):
        spot(server)
    monkeypatch.setenv("BOSDYN_CLIENT_PASSWORD", "hunter2")
    t = time.monotonic()
    with pytest.raises(SpotAuthError, match="wrong user name or password") as info:
        spot(server)
    assert "hunter2" not in str(info.value)
    assert isinstance(info.value, LSGError) and isinstance(info.value, PermissionError)
    assert time.monotonic() - t < 10


def test_lease_held_or_taken_by_another_client(server: Any, creds: None) -> None:
    other = stock_robot(server, "other-client")
    other.authenticate("user", "password", timeout=5)
    leases = other.ensure_client(LeaseClient.default_service_name)
    with spot(server) as robot:
        assert robot.move_to([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).reached
        lease = leases.take(timeout=5)  # the operator's tablet takes control
        with pytest.raises(SpotLeaseError, match="another client"):
            robot.move_to([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    with pytest.raises(SpotLeaseError, match="other-client"):
        spot(server)  # held and kept fresh by the other client
    leases.return_lease(lease, timeout=5)
    with spot(server) as robot:  # free again
        assert robot.move_to([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).reached
    other.shutdown()


def test_estop_engaged_mid_sequence_stops_the_robot(server: Any, creds: None) -> None:
    operator = stock_robot(server, "estop-operator")
    operator.authenticate("user", "password", timeout=5)
    estop_client = operator.ensure_client(EstopClient.default_service_name)
    endpoint = EstopEndpoint(estop_client, "operator", estop_timeout=9.0)
    endpoint.force_simple_setup()  # registers; the first check-in is a stop
    with pytest.raises(SpotEstopError, match="E-Stopped"):
        spot(server)
    keep = EstopKeepAlive(endpoint)  # checks in at "allow"
    try:
        deadline = time.monotonic() + 5
        while estop_client.get_status(timeout=5).stop_level != 4 and time.monotonic() < deadline:
            time.sleep(0.05)
        with spot(server) as robot:
            assert robot.move_to([1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0]).reached
            robot.capture()
            keep.stop()  # the operator presses the E-Stop
            t = time.monotonic()
            with pytest.raises(SpotEstopError, match="E-Stopped"):
                robot.move_to([2.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0])
            assert time.monotonic() - t < 10
        keep.allow()
    finally:
        keep.shutdown()
        endpoint.deregister()
        operator.shutdown()
    with spot(server) as robot:  # no E-Stop registered any more: free to go
        assert robot.move_to([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).reached


def test_malformed_and_refused_requests_get_spot_error_codes(server: Any) -> None:
    from bosdyn.api import time_sync_pb2
    from bosdyn.client.exceptions import InvalidRequestError
    from bosdyn.client.lease import NotActiveLeaseError
    from bosdyn.client.power import PowerClient, power_on_motors
    from bosdyn.client.robot_command import (
        ExpiredError,
        NotPoweredOnError,
        RobotCommandBuilder,
        RobotCommandClient,
        UnknownFrameError,
    )
    from bosdyn.client.time_sync import TimeSyncClient

    robot = stock_robot(server, "malformed-client")
    robot.authenticate("user", "password", timeout=5)
    robot.time_sync.wait_for_sync(timeout_sec=5)
    ts = robot.ensure_client(TimeSyncClient.default_service_name)
    with pytest.raises(InvalidRequestError):  # a round trip needs its clock identifier
        ts.get_time_sync_update(time_sync_pb2.TimeSyncRoundTrip(), "", timeout=5)
    leases = robot.ensure_client(LeaseClient.default_service_name)
    lease = leases.acquire(timeout=5)
    command = robot.ensure_client(RobotCommandClient.default_service_name)
    walk = RobotCommandBuilder.synchro_se2_trajectory_point_command(1.0, 0.0, 0.0, "odom")
    with pytest.raises(NotPoweredOnError):
        command.robot_command(walk, end_time_secs=time.time() + 10, timeout=5)
    power_on_motors(robot.ensure_client(PowerClient.default_service_name), timeout_sec=5,
                    update_frequency=20)
    lost = RobotCommandBuilder.synchro_se2_trajectory_point_command(1.0, 0.0, 0.0, "nowhere")
    with pytest.raises(UnknownFrameError):
        command.robot_command(lost, end_time_secs=time.time() + 10, timeout=5)
    with pytest.raises(ExpiredError):
        command.robot_command(walk, end_time_secs=time.time() - 1, timeout=5)
    leases.return_lease(lease, timeout=5)
    with pytest.raises(NotActiveLeaseError):
        leases.return_lease(lease, timeout=5)
    robot.time_sync.stop()
    robot.shutdown()


def test_ctrl_c_mid_move_sits_the_robot_down_and_returns_the_lease(server: Any,
                                                                   creds: None) -> None:
    import _thread
    import threading

    with pytest.raises(KeyboardInterrupt), spot(server) as robot:
        robot.move_to([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        threading.Timer(0.1, _thread.interrupt_main).start()
        robot.move_to([-6.0, 6.0, 0.0, 0.0, 0.0, 0.0, 1.0])  # ~0.4 s at 20x Spot's pace
    watcher = stock_robot(server, "watcher")
    watcher.authenticate("user", "password", timeout=5)
    state = watcher.ensure_client(RobotStateClient.default_service_name).get_robot_state(
        timeout=5)
    body = frame_helpers.get_odom_tform_body(state.kinematic_state.transforms_snapshot)
    assert body.z == pytest.approx(0.22)  # sitting (0.52 when standing)
    assert -6.0 < body.x < 0.0  # stopped part-way
    assert not watcher.is_powered_on(timeout=5)
    leases = watcher.ensure_client(LeaseClient.default_service_name)
    [res] = leases.list_leases(timeout=5)
    assert not res.HasField("lease_owner") and res.is_stale  # returned, free to acquire
    watcher.shutdown()
