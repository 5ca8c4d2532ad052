"""The :class:`planner.ports.Robot` port on a Boston Dynamics Spot, through the Spot SDK."""

from __future__ import annotations

import io
import logging
import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.ports import Frame, Intrinsics, MoveResult, as_pose

from ._errors import (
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

try:
    import bosdyn.client
    from bosdyn.api import basic_command_pb2, image_pb2
    from bosdyn.client import exceptions as bd_exc
    from bosdyn.client import frame_helpers
    from bosdyn.client.auth import InvalidLoginError
    from bosdyn.client.estop import EstopClient
    from bosdyn.client.image import ImageClient, build_image_request
    from bosdyn.client.lease import Error as LeaseWalletError
    from bosdyn.client.lease import LeaseClient, LeaseKeepAlive
    from bosdyn.client.point_cloud import PointCloudClient, build_pc_request
    from bosdyn.client.power import EstoppedError as PowerEstoppedError
    from bosdyn.client.power import PowerClient, power_off_motors, power_on_motors
    from bosdyn.client.robot_command import (
        NotPoweredOnError,
        RobotCommandBuilder,
        RobotCommandClient,
        blocking_sit,
        blocking_stand,
    )
    from bosdyn.client.robot_id import RobotIdClient
    from bosdyn.client.robot_state import RobotStateClient
except ImportError as _exc:  # pragma: no cover - exercised without the extra
    raise missing_extra(_exc) from _exc

__all__ = ["SpotRobot", "parse_address"]

_LOG = logging.getLogger(__name__)
_SE2FB = basic_command_pb2.SE2TrajectoryCommand.Feedback
_PROCESSING = basic_command_pb2.RobotCommandFeedbackStatus.STATUS_PROCESSING
_TIMED_OUT = basic_command_pb2.RobotCommandFeedbackStatus.STATUS_COMMAND_TIMED_OUT
_SEGMENTATION_SOURCE = "frontleft_segmentation_in_visual_frame"


def parse_address(text: str) -> tuple[str, int | None]:
    """``HOST[:PORT]`` of ``--spot`` -> host and port (``None``: the SDK's 443).

    Raises
    ------
    ValidationError
        If the port is not a number in 1..65535 or the host is empty.
    """
    from lsg_db import ValidationError

    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, ""
    if not host:
        raise ValidationError(f"--spot {text!r}: expected HOST:PORT")
    if not port:
        return host, None
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValidationError(f"--spot {text!r}: the port must be a number in 1..65535")
    return host, int(port)


def _se2_yaw(q: NDArray[np.float64]) -> float:
    x, y, z, w = (float(v) for v in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class SpotRobot:
    """A Spot driven through the Spot SDK, seen through the ``Robot`` port.

    Opening it authenticates (``BOSDYN_CLIENT_USERNAME`` / ``BOSDYN_CLIENT_PASSWORD``),
    syncs time, checks the E-Stop, acquires the body lease (kept alive in the background),
    powers the motors on and stands. Closing it (also on Ctrl-C inside ``with``) sits the
    robot down, powers the motors off and returns the lease. Poses are in Spot's ``odom``
    frame, which is the mission's world frame; :meth:`pose` is the body frame flattened to
    its heading. :meth:`scan` back-projects the depth image (Spot has no LiDAR by default).

    Parameters
    ----------
    host
        The robot's address (``127.0.0.1`` for ``lsg sim spot-server``).
    port
        Its TLS port; ``None`` keeps the SDK's 443.
    ca
        CA certificate to trust (``lsg sim spot-server`` prints it); ``None`` trusts the
        SDK's Boston Dynamics robot CA, as for a real Spot.
    rgb_source, depth_source
        Image sources: a visual camera and its ``depth_in_visual_frame`` twin.
    segmentation_source
        Ground-truth segmentation source of a simulated Spot; when set, :meth:`capture`
        returns :class:`adapters.SimFrame` (needs the ``sim`` extra).
    point_cloud_source
        A source of the robot's point-cloud service (a LiDAR payload; a simulated Spot's
        ``LIDAR_SOURCE``); when set, :meth:`scan` returns its cloud instead of the depth
        image back-projected.
    rpc_timeout
        Seconds before any single call gives up.
    move_timeout
        Seconds a move may take beyond its length at ``min_speed`` (and turn at 0.5 rad/s).
    take_lease
        Take the lease even if another client holds it (default: fail).

    Attributes
    ----------
    robot
        The SDK's ``Robot`` (its clients are the ones this class uses).
    robot_id
        The robot's ``RobotId`` (a simulated Spot's nickname names its scenario).
    """

    def __init__(
        self,
        host: str,
        *,
        port: int | None = None,
        ca: str | Path | None = None,
        rgb_source: str = "frontleft_fisheye_image",
        depth_source: str = "frontleft_depth_in_visual_frame",
        segmentation_source: str | None = None,
        point_cloud_source: str | None = None,
        rpc_timeout: float = 5.0,
        move_timeout: float = 10.0,
        min_speed: float = 0.5,
        feedback_interval: float = 0.05,
        take_lease: bool = False,
        client_name: str = "lsg-db",
    ) -> None:
        self.host, self.port = host, port
        self.rgb_source, self.depth_source = rgb_source, depth_source
        self.segmentation_source = segmentation_source
        self.point_cloud_source = point_cloud_source
        self.rpc_timeout = rpc_timeout
        self.move_timeout = move_timeout
        self.min_speed = min_speed
        self.feedback_interval = feedback_interval
        self._keepalive: LeaseKeepAlive | None = None
        self._cloud: Any = None
        self._keepalive_error: Exception | None = None
        self._lock = threading.RLock()
        self._closed = False
        self._powered = False
        self._time_synced = False
        self._t0 = time.monotonic()
        self.intrinsics: Intrinsics | None = None
        user = os.environ.get("BOSDYN_CLIENT_USERNAME")
        password = os.environ.get("BOSDYN_CLIENT_PASSWORD")
        if not user or not password:
            raise SpotAuthError(
                "set BOSDYN_CLIENT_USERNAME and BOSDYN_CLIENT_PASSWORD to log in to the Spot "
                f"at {self.where}"
            )
        if ca is not None and not Path(ca).is_file():
            raise SpotConnectionError(f"--spot-ca {ca}: no such CA certificate file")
        try:
            with self._sdk("connecting"):
                kw = {} if ca is None else {"cert_resource_glob": str(ca)}
                self._sdk_obj = bosdyn.client.create_standard_sdk(client_name, **kw)
                self.robot = self._sdk_obj.create_robot(host)
                if port is not None:
                    self.robot.update_secure_channel_port(port)
            with self._sdk("reading the robot id"):
                self.robot_id: Any = self.robot.ensure_client(
                    RobotIdClient.default_service_name).get_id(timeout=rpc_timeout)
            with self._sdk("logging in"):
                self.robot.authenticate(user, password, timeout=rpc_timeout)
            del password
            with self._sdk("syncing time"):
                self._time_synced = True
                self.robot.time_sync.wait_for_sync(timeout_sec=rpc_timeout)
            self._state = self.robot.ensure_client(RobotStateClient.default_service_name)
            self._estop = self.robot.ensure_client(EstopClient.default_service_name)
            self._lease = self.robot.ensure_client(LeaseClient.default_service_name)
            self._power = self.robot.ensure_client(PowerClient.default_service_name)
            self._command = self.robot.ensure_client(RobotCommandClient.default_service_name)
            self._image = self.robot.ensure_client(ImageClient.default_service_name)
            if point_cloud_source is not None:
                with self._sdk("listing point-cloud sources"):
                    self._cloud = self.robot.ensure_client(
                        PointCloudClient.default_service_name)
                    names = [s.name for s in self._cloud.list_point_cloud_sources(
                        timeout=rpc_timeout)]
                if point_cloud_source not in names:
                    raise SpotImageError(
                        f"Spot at {self.where} has no point-cloud source "
                        f"{point_cloud_source!r}; it has {', '.join(sorted(names)) or 'none'}")
            self.check_estop()
            with self._sdk("acquiring the body lease"):
                if take_lease:
                    self._lease.take(timeout=rpc_timeout)
                else:
                    self._lease.acquire(timeout=rpc_timeout)
                self._keepalive = LeaseKeepAlive(
                    self._lease, must_acquire=True, return_at_exit=True,
                    on_failure_callback=self._on_keepalive_failure, warnings=False)
            with self._sdk("powering on"):
                power_on_motors(self._power, timeout_sec=rpc_timeout * 2,
                                update_frequency=20.0, timeout=rpc_timeout)
                self._powered = True
            with self._sdk("standing up"):
                blocking_stand(self._command, timeout_sec=rpc_timeout * 2,
                               update_frequency=20.0)
            self._sources()
        except BaseException:
            self.close()
            raise

    @classmethod
    def connect(cls, address: str, *, ca: str | Path | None = None, **options: Any) -> SpotRobot:
        """Open ``HOST:PORT`` (the mission runner's ``--spot`` / ``--spot-ca``)."""
        host, port = parse_address(address)
        return cls(host, port=port, ca=ca, **options)

    @property
    def where(self) -> str:
        return f"{self.host}:{self.port if self.port is not None else 443}"

    # ------------------------------------------------------------------------ errors
    def _on_keepalive_failure(self, exc: Exception) -> None:
        self._keepalive_error = exc

    @contextmanager
    def _sdk(self, what: str) -> Iterator[None]:
        """Turn the SDK's exceptions into the project's, saying what was being done."""
        try:
            yield
        except SpotError:
            raise
        except (InvalidLoginError, bd_exc.UnauthenticatedError) as exc:
            raise SpotAuthError(f"Spot at {self.where} refused the login while {what}: "
                                f"wrong user name or password ({type(exc).__name__})") from exc
        except PowerEstoppedError as exc:
            raise SpotEstopError(f"Spot at {self.where} is E-Stopped ({what})") from exc
        except NotPoweredOnError as exc:
            if self._is_estopped_quiet():
                raise SpotEstopError(f"Spot at {self.where} is E-Stopped; motors are off "
                                     f"({what})") from exc
            raise SpotPowerError(f"Spot at {self.where}: motors are off ({what})") from exc
        except (bd_exc.LeaseUseError, LeaseWalletError) as exc:
            raise SpotLeaseError(self._lease_message(what, exc)) from exc
        except bd_exc.TimedOutError as exc:
            raise SpotTimeoutError(f"Spot at {self.where} did not answer within "
                                   f"{self.rpc_timeout:g} s while {what}") from exc
        except bd_exc.RpcError as exc:
            raise SpotConnectionError(f"lost the connection to Spot at {self.where} while "
                                      f"{what}: {type(exc).__name__}") from exc
        except bd_exc.ResponseError as exc:
            name = type(exc).__name__
            if "Lease" in name or "ResourceAlreadyClaimed" in name:
                raise SpotLeaseError(self._lease_message(what, exc)) from exc
            raise SpotCommandError(f"Spot at {self.where} refused {what}: {name}: "
                                   f"{getattr(exc, 'error_message', '')}".rstrip(": ")) from exc
        except bd_exc.Error as exc:
            raise SpotError(f"Spot at {self.where}: {what} failed: {type(exc).__name__}: "
                            f"{exc}") from exc

    def _lease_message(self, what: str, exc: Exception) -> str:
        owner = ""
        resp = getattr(exc, "response", None)
        lease_owner = getattr(resp, "lease_owner", None)
        lur = getattr(exc, "lease_use_result", None) or getattr(resp, "lease_use_result", None)
        if lur is not None and getattr(lur, "owner", None) is not None:
            lease_owner = lur.owner
        if lease_owner is not None and lease_owner.client_name:
            owner = f" (held by {lease_owner.client_name!r})"
        return (f"Spot at {self.where}: the body lease is not ours while {what}: another "
                f"client holds or took it{owner} ({type(exc).__name__})")

    def _is_estopped_quiet(self) -> bool:
        try:
            from bosdyn.client.estop import is_estopped

            return bool(is_estopped(self._estop, timeout=self.rpc_timeout))
        except Exception:  # only used to pick the clearer of two messages
            return False

    def _check_alive(self, what: str) -> None:
        if self._closed:
            raise SpotConnectionError(f"Spot at {self.where} was closed ({what})")
        err = self._keepalive_error
        if err is not None:
            self._keepalive_error = None
            with self._sdk(f"{what} (lease keep-alive)"):
                raise err
        thread_exc = self.robot.time_sync.thread_exception
        if thread_exc is not None:
            with self._sdk(f"{what} (time sync)"):
                raise thread_exc

    # ------------------------------------------------------------------------ checks
    def check_estop(self) -> None:
        """Raise :class:`SpotEstopError` if the robot is E-Stopped."""
        from bosdyn.client.estop import is_estopped

        with self._sdk("checking the E-Stop"):
            if is_estopped(self._estop, timeout=self.rpc_timeout):
                raise SpotEstopError(
                    f"Spot at {self.where} is E-Stopped; release the E-Stop and retry")

    def _robot_state(self, what: str) -> Any:
        with self._sdk(what):
            return self._state.get_robot_state(timeout=self.rpc_timeout)

    # ------------------------------------------------------------------------ Robot port
    def pose(self) -> NDArray[np.float64]:
        """The body in odom, flattened to its heading (x, y, z, 0, 0, qz, qw)."""
        self._check_alive("reading the body pose")
        state = self._robot_state("reading the body pose")
        return self._flat(state.kinematic_state.transforms_snapshot)

    @staticmethod
    def _flat(snapshot: Any) -> NDArray[np.float64]:
        p = frame_helpers.get_odom_tform_body(snapshot)
        q = np.array([p.rot.x, p.rot.y, p.rot.z, p.rot.w])
        yaw = _se2_yaw(q)
        return as_pose([p.x, p.y, p.z, 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)])

    def clock(self) -> float:
        """Seconds since this robot was opened."""
        return time.monotonic() - self._t0

    def _sources(self) -> None:
        with self._sdk("listing image sources"):
            sources = {s.name: s for s in self._image.list_image_sources(
                timeout=self.rpc_timeout)}
        for name in (self.rgb_source, self.depth_source, self.segmentation_source):
            if name is not None and name not in sources:
                raise SpotImageError(f"Spot at {self.where} has no image source {name!r}; it "
                                     f"has {', '.join(sorted(sources)) or 'none'}")

    def _images(self, what: str) -> list[Any]:
        img = image_pb2.Image
        reqs = [build_image_request(self.rgb_source, image_format=img.FORMAT_RAW,
                                    pixel_format=img.PIXEL_FORMAT_RGB_U8),
                build_image_request(self.depth_source, image_format=img.FORMAT_RAW,
                                    pixel_format=img.PIXEL_FORMAT_DEPTH_U16)]
        if self.segmentation_source is not None:
            reqs.append(build_image_request(self.segmentation_source,
                                            image_format=img.FORMAT_RAW))
        with self._sdk(what):
            return list(self._image.get_image(reqs, timeout=self.rpc_timeout))

    def capture(self) -> Frame:
        """RGB + depth (in the visual frame) with intrinsics and the camera pose in odom."""
        self._check_alive("capturing")
        responses = self._images("capturing")
        rgb_resp, depth_resp = responses[0], responses[1]
        rgb = _decode_rgb(rgb_resp, self.rgb_source)
        depth = _decode_depth(depth_resp, self.depth_source)
        k = _intrinsics(rgb_resp, self.rgb_source)
        kd = _intrinsics(depth_resp, self.depth_source)
        if (kd.width, kd.height) != (k.width, k.height) or depth.shape != rgb.shape[:2]:
            raise SpotImageError(f"{self.depth_source} ({kd.width}x{kd.height}) is not in the "
                                 f"visual frame of {self.rgb_source} ({k.width}x{k.height})")
        shot = rgb_resp.shot
        with self._sdk("reading the camera pose"):
            tf = frame_helpers.get_a_tform_b(shot.transforms_snapshot,
                                             frame_helpers.ODOM_FRAME_NAME,
                                             shot.frame_name_image_sensor)
        if tf is None:
            raise SpotImageError(f"{self.rgb_source}: no transform from odom to "
                                 f"{shot.frame_name_image_sensor!r} in the image response")
        cam = [tf.x, tf.y, tf.z, tf.rot.x, tf.rot.y, tf.rot.z, tf.rot.w]
        self.intrinsics = k
        t = self.clock()
        if self.segmentation_source is None:
            return Frame(rgb, depth, k, np.asarray(cam), t)
        from adapters.sim_robot import SimFrame

        seg = responses[2].shot.image
        packed = np.frombuffer(seg.data, dtype="<u2").reshape(seg.rows, seg.cols, 2)
        obj = packed[:, :, 0].astype(np.int32) - 1
        link = packed[:, :, 1].astype(np.int32) - 2
        return SimFrame(rgb, depth, k, np.asarray(cam), t, obj, link)

    def scan(self) -> NDArray[np.float64]:
        """Range points (Nx3, odom): the point-cloud source's cloud when one is set, else
        one depth image back-projected (a Spot without a LiDAR payload)."""
        from adapters.localise import backproject

        self._check_alive("scanning")
        if self._cloud is not None:
            return self._point_cloud()
        frame = self.capture()
        return backproject(frame.depth, frame.intrinsics, frame.camera_pose)

    def _point_cloud(self) -> NDArray[np.float64]:
        from bosdyn.api import point_cloud_pb2

        with self._sdk("reading the point cloud"):
            resp = self._cloud.get_point_cloud([build_pc_request(self.point_cloud_source)],
                                               timeout=self.rpc_timeout)[0]
        cloud = resp.point_cloud
        if cloud.encoding != point_cloud_pb2.PointCloud.ENCODING_XYZ_32F:
            raise SpotImageError(f"{self.point_cloud_source}: expected ENCODING_XYZ_32F")
        pts = np.frombuffer(cloud.data, dtype="<f4").reshape(-1, 3).astype(np.float64)
        with self._sdk("reading the LiDAR pose"):
            tf = frame_helpers.get_a_tform_b(cloud.source.transforms_snapshot,
                                             frame_helpers.ODOM_FRAME_NAME,
                                             cloud.source.frame_name_sensor)
        if tf is None:
            raise SpotImageError(f"{self.point_cloud_source}: no transform from odom to "
                                 f"{cloud.source.frame_name_sensor!r} in the response")
        m = tf.to_matrix()
        out: NDArray[np.float64] = pts @ m[:3, :3].T + m[:3, 3]
        return out

    def move_to(self, pose: ArrayLike) -> MoveResult:
        """Walk to ``pose`` (x, y, heading; z, roll and pitch are ignored) in odom.

        Sends an SE2 trajectory command and follows its feedback until the robot is at the
        goal and settled, Spot reports the goal blocked (the robot is stopped there), or the
        move runs past its time (stopped, reported). Never raises for a blocked move.

        Raises
        ------
        SpotEstopError, SpotLeaseError, SpotPowerError, SpotConnectionError
            If the robot cannot move at all.
        """
        goal = as_pose(pose, what="goal pose")
        self._check_alive("moving")
        start = self.pose()
        gyaw = _se2_yaw(goal[3:])
        dist = float(np.linalg.norm(goal[:2] - start[:2]))
        dyaw = abs(math.remainder(gyaw - _se2_yaw(start[3:]), 2.0 * math.pi))
        budget = self.move_timeout + dist / self.min_speed + dyaw / 0.5
        cmd = RobotCommandBuilder.synchro_se2_trajectory_point_command(
            goal_x=float(goal[0]), goal_y=float(goal[1]), goal_heading=gyaw,
            frame_name=frame_helpers.ODOM_FRAME_NAME)
        with self._sdk("sending a move"):
            cmd_id = self._command.robot_command(cmd, end_time_secs=time.time() + budget,
                                                 timeout=self.rpc_timeout)
        deadline = time.monotonic() + budget + self.rpc_timeout
        while True:
            with self._sdk("following a move"):
                fb = self._command.robot_command_feedback(cmd_id, timeout=self.rpc_timeout)
            mob = fb.feedback.synchronized_feedback.mobility_command_feedback
            traj = mob.se2_trajectory_feedback
            settled = traj.body_movement_status == _SE2FB.BODY_STATUS_SETTLED
            if mob.status == _TIMED_OUT:
                return self._stopped(f"move to ({goal[0]:.2f}, {goal[1]:.2f}) ran past its "
                                     f"{budget:.1f} s")
            if mob.status != _PROCESSING:
                self.check_estop()
                self._check_alive("moving")
                name = basic_command_pb2.RobotCommandFeedbackStatus.Status.Name(mob.status)
                raise SpotCommandError(f"Spot at {self.where} abandoned the move ({name})")
            if traj.status == _SE2FB.STATUS_AT_GOAL and settled:
                return MoveResult(True, None, self.pose())
            if traj.final_goal_status == _SE2FB.FINAL_GOAL_STATUS_BLOCKED and settled:
                here = self._stopped(None)
                moved = float(np.linalg.norm(here.pose[:2] - start[:2]))
                return MoveResult(False, f"blocked: Spot stopped short of "
                                         f"({goal[0]:.2f}, {goal[1]:.2f}) after {moved:.2f} m "
                                         f"of {dist:.2f} m", here.pose)
            if time.monotonic() > deadline:
                return self._stopped(f"move to ({goal[0]:.2f}, {goal[1]:.2f}) timed out "
                                     f"after {budget:.1f} s")
            time.sleep(self.feedback_interval)

    def _stopped(self, reason: str | None) -> MoveResult:
        with self._sdk("stopping"):
            self._command.robot_command(RobotCommandBuilder.stop_command(),
                                        timeout=self.rpc_timeout)
        return MoveResult(False, reason, self.pose())

    # ------------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Sit down, power off, return the lease, stop the SDK's threads (best effort).

        Steps that fail because the robot is gone are logged, not raised: closing must
        not hide the error that made the caller close.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
        robot = getattr(self, "robot", None)
        steps: list[tuple[str, Callable[[], object]]] = []
        if self._powered:
            steps.append(("sitting down", lambda: blocking_sit(
                self._command, timeout_sec=self.rpc_timeout, update_frequency=20.0)))
            steps.append(("powering off", lambda: power_off_motors(
                self._power, timeout_sec=self.rpc_timeout, update_frequency=20.0,
                timeout=self.rpc_timeout)))
        if self._keepalive is not None:
            steps.append(("returning the lease", self._keepalive.shutdown))
        if robot is not None and self._time_synced:
            steps.append(("stopping time sync", robot.stop_time_sync))
        for what, step in steps:
            try:
                step()
            except Exception as exc:  # reported; the robot may be unreachable
                _LOG.warning("Spot at %s: %s failed: %s", self.where, what,
                             type(exc).__name__)
        if robot is not None:
            robot.shutdown()

    def __enter__(self) -> SpotRobot:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


# ---------------------------------------------------------------------------- decoding
def _intrinsics(resp: Any, name: str) -> Intrinsics:
    src = resp.source
    if not src.HasField("pinhole"):
        raise SpotImageError(f"{name}: not a pinhole camera model")
    k = src.pinhole.intrinsics
    cols, rows = resp.shot.image.cols or src.cols, resp.shot.image.rows or src.rows
    return Intrinsics(k.focal_length.x, k.focal_length.y, k.principal_point.x,
                      k.principal_point.y, int(cols), int(rows))


def _decode_rgb(resp: Any, name: str) -> NDArray[np.uint8]:
    im = resp.shot.image
    img = image_pb2.Image
    if im.format == img.FORMAT_JPEG:
        from PIL import Image as PILImage

        arr = np.asarray(PILImage.open(io.BytesIO(im.data)).convert("RGB"), dtype=np.uint8)
    elif im.format == img.FORMAT_RAW and im.pixel_format == img.PIXEL_FORMAT_RGB_U8:
        arr = np.frombuffer(im.data, dtype=np.uint8).reshape(im.rows, im.cols, 3)
    elif im.format == img.FORMAT_RAW and im.pixel_format == img.PIXEL_FORMAT_GREYSCALE_U8:
        g = np.frombuffer(im.data, dtype=np.uint8).reshape(im.rows, im.cols)
        arr = np.repeat(g[:, :, None], 3, axis=2)
    else:
        raise SpotImageError(f"{name}: cannot decode format {img.Format.Name(im.format)} / "
                             f"{img.PixelFormat.Name(im.pixel_format)}")
    return np.array(arr, dtype=np.uint8)


def _decode_depth(resp: Any, name: str) -> NDArray[np.float32]:
    im = resp.shot.image
    img = image_pb2.Image
    if im.pixel_format != img.PIXEL_FORMAT_DEPTH_U16 or im.format != img.FORMAT_RAW:
        raise SpotImageError(f"{name}: expected RAW DEPTH_U16, got "
                             f"{img.Format.Name(im.format)} / "
                             f"{img.PixelFormat.Name(im.pixel_format)}")
    scale = resp.source.depth_scale or 1000.0
    raw = np.frombuffer(im.data, dtype="<u2").reshape(im.rows, im.cols)
    return (raw.astype(np.float32) / np.float32(scale)).astype(np.float32)

