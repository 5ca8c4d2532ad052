"""gRPC services of a simulated Spot, speaking the Spot API (``bosdyn-api``) over TLS.

Implemented: RobotId, Auth, Directory, TimeSync, Lease, Estop, Power, RobotState,
RobotCommand (stand, sit, stop, SE2 trajectories, with feedback) and Image (source list,
RGB, depth in the visual frame, and a simulator-only ground-truth segmentation source) and
PointCloud (a simulator-only LiDAR source standing in for an EAP payload's VLP-16).
Every response carries ``header.error.code`` (``CODE_OK`` unless the request was malformed)
and explicit status fields, as a robot's do. Calls other than Auth and RobotId need a valid
user token (``authorization: Bearer``); without one they fail with gRPC ``UNAUTHENTICATED``.
"""

from __future__ import annotations

import ctypes
import secrets
from concurrent import futures
from typing import Any

import grpc
from bosdyn.api import (
    auth_pb2,
    auth_service_pb2_grpc,
    directory_pb2,
    directory_service_pb2_grpc,
    estop_pb2,
    estop_service_pb2_grpc,
    image_service_pb2_grpc,
    lease_pb2,
    lease_service_pb2_grpc,
    point_cloud_service_pb2_grpc,
    power_pb2,
    power_service_pb2_grpc,
    robot_command_service_pb2_grpc,
    robot_id_pb2,
    robot_id_service_pb2_grpc,
    robot_state_service_pb2_grpc,
    time_sync_pb2,
    time_sync_service_pb2_grpc,
)
from bosdyn.util import (
    seconds_to_duration,
    seconds_to_timestamp,
    timestamp_to_nsec,
    timestamp_to_sec,
)

from ._body import ImageService, RobotCommandService, RobotStateService
from ._certs import CertificatePaths
from ._lidar import LIDAR_SOURCE, PointCloudService
from ._service import CAMERA_FRAME, DEPTH_SOURCE, RGB_SOURCE, SEGMENTATION_SOURCE, Service, invalid
from ._simspot import LEASE_RESOURCE, POWER_S, SimSpot, Stance

__all__ = [
    "CAMERA_FRAME",
    "DEPTH_SOURCE",
    "LIDAR_SOURCE",
    "RGB_SOURCE",
    "SEGMENTATION_SOURCE",
    "SpotServer",
]

_SERVICES = (
    # name, type, authority, token required
    ("auth", "bosdyn.api.AuthService", "auth.spot.robot", False),
    ("robot-id", "bosdyn.api.RobotIdService", "id.spot.robot", False),
    ("directory", "bosdyn.api.DirectoryService", "api.spot.robot", True),
    ("time-sync", "bosdyn.api.TimeSyncService", "api.spot.robot", True),
    ("lease", "bosdyn.api.LeaseService", "api.spot.robot", True),
    ("estop", "bosdyn.api.EstopService", "estop.spot.robot", True),
    ("power", "bosdyn.api.PowerService", "power.spot.robot", True),
    ("robot-state", "bosdyn.api.RobotStateService", "state.spot.robot", True),
    ("robot-command", "bosdyn.api.RobotCommandService", "command.spot.robot", True),
    ("image", "bosdyn.api.ImageService", "api.spot.robot", True),
    ("point-cloud", "bosdyn.api.PointCloudService", "api.spot.robot", True),
)


# ---------------------------------------------------------------------------- identity
class _RobotId(Service, robot_id_service_pb2_grpc.RobotIdServiceServicer):  # type: ignore[misc]
    def GetRobotId(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            rid = resp.robot_id
            rid.serial_number = self.spot.serial
            rid.species = "spot"
            rid.version = "V3"
            seed = "" if self.spot.seed is None else f", seed {self.spot.seed}"
            rid.nickname = f"lsg-sim-spot ({self.spot.scenario_name}{seed})"
            rid.computer_serial_number = self.spot.serial
            rid.software_release.version.major_version = 5
            rid.software_release.version.minor_version = 2
            rid.software_release.name = "lsg-db simulated Spot"
        return self.serve(req, robot_id_pb2.RobotIdResponse(), context, body, token=False)


class _Auth(Service, auth_service_pb2_grpc.AuthServiceServicer):  # type: ignore[misc]
    def GetAuthToken(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = auth_pb2.GetAuthTokenResponse
            if req.token:
                token = self.spot.refresh(req.token)
                resp.status = st.STATUS_OK if token else st.STATUS_INVALID_TOKEN
            else:
                token = self.spot.login(req.username, req.password)
                resp.status = st.STATUS_OK if token else st.STATUS_INVALID_LOGIN
            if token:
                resp.token = token
        return self.serve(req, auth_pb2.GetAuthTokenResponse(), context, body, token=False)


class _Directory(Service, directory_service_pb2_grpc.DirectoryServiceServicer):  # type: ignore[misc]
    @staticmethod
    def _entry(name: str, typ: str, authority: str, token: bool) -> Any:
        return directory_pb2.ServiceEntry(name=name, type=typ, authority=authority,
                                          user_token_required=token)

    def ListServiceEntries(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            resp.service_entries.extend(self._entry(*s) for s in _SERVICES)
        return self.serve(req, directory_pb2.ListServiceEntriesResponse(), context, body)

    def GetServiceEntry(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = directory_pb2.GetServiceEntryResponse
            for s in _SERVICES:
                if s[0] == req.service_name:
                    resp.service_entry.CopyFrom(self._entry(*s))
                    resp.status = st.STATUS_OK
                    return
            resp.status = st.STATUS_NONEXISTENT_SERVICE
        return self.serve(req, directory_pb2.GetServiceEntryResponse(), context, body)


class _TimeSync(Service, time_sync_service_pb2_grpc.TimeSyncServiceServicer):  # type: ignore[misc]
    def TimeSyncUpdate(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            cid = req.clock_identifier
            has_rt = req.HasField("previous_round_trip")
            if has_rt and not cid:
                invalid(resp, "previous_round_trip given without a clock_identifier")
                return
            if cid and cid not in self.spot.clocks:
                invalid(resp, f"unknown clock_identifier {cid!r}")
                return
            if not cid:
                cid = self.spot.new_clock()
            samples = self.spot.clocks[cid]
            if has_rt:
                rt = req.previous_round_trip
                ctx, srx = timestamp_to_nsec(rt.client_tx), timestamp_to_nsec(rt.server_rx)
                stx, crx = timestamp_to_nsec(rt.server_tx), timestamp_to_nsec(rt.client_rx)
                rtt = ((crx - ctx) - (stx - srx)) * 1e-9
                skew = ((srx - ctx) + (stx - crx)) * 0.5e-9
                samples.append((rtt, skew))
                resp.previous_estimate.round_trip_time.CopyFrom(seconds_to_duration(rtt))
                resp.previous_estimate.clock_skew.CopyFrom(seconds_to_duration(skew))
            resp.clock_identifier = cid
            st = time_sync_pb2.TimeSyncState
            if self.spot.clock_synced(cid):
                rtt, skew = min(samples)
                resp.state.best_estimate.round_trip_time.CopyFrom(seconds_to_duration(rtt))
                resp.state.best_estimate.clock_skew.CopyFrom(seconds_to_duration(skew))
                resp.state.status = st.STATUS_OK
            else:
                resp.state.status = st.STATUS_MORE_SAMPLES_NEEDED
            resp.state.measurement_time.CopyFrom(seconds_to_timestamp(now))
        return self.serve(req, time_sync_pb2.TimeSyncUpdateResponse(), context, body)


# ---------------------------------------------------------------------------- lease
class _Lease(Service, lease_service_pb2_grpc.LeaseServiceServicer):  # type: ignore[misc]
    def _owner(self, req: Any) -> Any:
        return lease_pb2.LeaseOwner(client_name=req.header.client_name,
                                    user_name=self.spot.username)

    def AcquireLease(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = lease_pb2.AcquireLeaseResponse
            if req.resource != LEASE_RESOURCE:
                resp.status = st.STATUS_INVALID_RESOURCE
            elif not self.spot.lease_stale(now):
                resp.status = st.STATUS_RESOURCE_ALREADY_CLAIMED
                assert self.spot.lease.owner is not None
                resp.lease_owner.CopyFrom(self.spot.lease.owner)
            else:
                resp.lease.CopyFrom(self.spot.grant_lease(self._owner(req), now))
                resp.lease_owner.CopyFrom(self._owner(req))
                resp.status = st.STATUS_OK
        return self.serve(req, lease_pb2.AcquireLeaseResponse(), context, body)

    def TakeLease(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = lease_pb2.TakeLeaseResponse
            if req.resource != LEASE_RESOURCE:
                resp.status = st.STATUS_INVALID_RESOURCE
                return
            resp.lease.CopyFrom(self.spot.grant_lease(self._owner(req), now))
            resp.lease_owner.CopyFrom(self._owner(req))
            resp.status = st.STATUS_OK
        return self.serve(req, lease_pb2.TakeLeaseResponse(), context, body)

    def ReturnLease(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = lease_pb2.ReturnLeaseResponse
            ls = self.spot.lease
            if req.lease.resource != LEASE_RESOURCE:
                resp.status = st.STATUS_INVALID_RESOURCE
            elif (req.lease.epoch != ls.epoch or not req.lease.sequence
                  or req.lease.sequence[0] != ls.sequence or ls.returned):
                resp.status = st.STATUS_NOT_ACTIVE_LEASE
            else:
                ls.returned = True
                ls.owner = None
                resp.status = st.STATUS_OK
        return self.serve(req, lease_pb2.ReturnLeaseResponse(), context, body)

    def ListLeases(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            res = resp.resources.add(resource=LEASE_RESOURCE)
            ls = self.spot.lease
            if ls.sequence and not ls.returned:
                res.lease.CopyFrom(ls.root())
                if ls.owner is not None:
                    res.lease_owner.CopyFrom(ls.owner)
            res.is_stale = self.spot.lease_stale(now)
            resp.resource_tree.resource = LEASE_RESOURCE
            resp.resource_tree.sub_resources.add(resource="mobility")
        return self.serve(req, lease_pb2.ListLeasesResponse(), context, body)

    def RetainLease(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            resp.lease_use_result.CopyFrom(self.spot.use_lease(req.lease, now, retain=True))
        return self.serve(req, lease_pb2.RetainLeaseResponse(), context, body)


# ---------------------------------------------------------------------------- E-Stop
class _Estop(Service, estop_service_pb2_grpc.EstopServiceServicer):  # type: ignore[misc]
    def GetEstopConfig(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            resp.request.CopyFrom(req)
            resp.active_config.CopyFrom(self.spot.estop_config)
        return self.serve(req, estop_pb2.GetEstopConfigResponse(), context, body)

    def SetEstopConfig(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = estop_pb2.SetEstopConfigResponse
            resp.request.CopyFrom(req)
            spot = self.spot
            if req.target_config_id != spot.estop_config_id:
                resp.status = st.STATUS_INVALID_ID
            elif spot.motors_on:
                resp.status = st.STATUS_MOTORS_ON
            else:
                spot.estop_config_id = secrets.token_hex(4)
                cfg = estop_pb2.EstopConfig(unique_id=spot.estop_config_id)
                for ep in req.config.endpoints:
                    new = cfg.endpoints.add()
                    new.CopyFrom(ep)
                    new.unique_id = ep.unique_id or secrets.token_hex(6)
                spot.estop_config = cfg
                spot.estop_endpoints.clear()
                resp.status = st.STATUS_SUCCESS
            resp.active_config.CopyFrom(spot.estop_config)
        return self.serve(req, estop_pb2.SetEstopConfigResponse(), context, body)

    def RegisterEstopEndpoint(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            from ._simspot import EstopEndpoint

            st = estop_pb2.RegisterEstopEndpointResponse
            resp.request.CopyFrom(req)
            spot = self.spot
            if req.target_config_id != spot.estop_config_id:
                resp.status = st.STATUS_CONFIG_MISMATCH
                return
            slot = next((e for e in spot.estop_config.endpoints
                         if e.unique_id == req.target_endpoint.unique_id
                         or (not req.target_endpoint.unique_id
                             and e.role == req.target_endpoint.role)), None)
            timeout = timestamp_to_sec(req.new_endpoint.timeout)
            if slot is None:
                resp.status = st.STATUS_ENDPOINT_MISMATCH
                return
            if not timeout > 0 or req.new_endpoint.role != slot.role:
                resp.status = st.STATUS_INVALID_ENDPOINT
                return
            new = estop_pb2.EstopEndpoint()
            new.CopyFrom(req.new_endpoint)
            new.unique_id = slot.unique_id
            slot.CopyFrom(new)
            spot.estop_endpoints[new.unique_id] = EstopEndpoint(new, last_valid=now)
            resp.new_endpoint.CopyFrom(new)
            resp.status = st.STATUS_SUCCESS
        return self.serve(req, estop_pb2.RegisterEstopEndpointResponse(), context, body)

    def DeregisterEstopEndpoint(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = estop_pb2.DeregisterEstopEndpointResponse
            resp.request.CopyFrom(req)
            spot = self.spot
            if req.target_config_id != spot.estop_config_id:
                resp.status = st.STATUS_CONFIG_MISMATCH
            elif req.target_endpoint.unique_id not in spot.estop_endpoints:
                resp.status = st.STATUS_ENDPOINT_MISMATCH
            elif spot.motors_on:
                resp.status = st.STATUS_MOTORS_ON
            else:
                del spot.estop_endpoints[req.target_endpoint.unique_id]
                resp.status = st.STATUS_SUCCESS
        return self.serve(req, estop_pb2.DeregisterEstopEndpointResponse(), context, body)

    def EstopCheckIn(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = estop_pb2.EstopCheckInResponse
            resp.request.CopyFrom(req)
            ep = self.spot.estop_endpoints.get(req.endpoint.unique_id)
            if ep is None:
                resp.status = st.STATUS_ENDPOINT_UNKNOWN
                return
            expected = (None if ep.challenge is None
                        else ctypes.c_ulonglong(~ep.challenge).value)
            ep.challenge = secrets.randbits(63)
            resp.challenge = ep.challenge
            if expected is None or req.response != expected:
                resp.status = st.STATUS_INCORRECT_CHALLENGE_RESPONSE
                return
            if req.stop_level == estop_pb2.ESTOP_LEVEL_UNKNOWN:
                invalid(resp, "stop_level must be set")
                return
            ep.level = int(req.stop_level)
            ep.last_valid = now
            resp.status = st.STATUS_OK
            self.spot.tick(now)
        return self.serve(req, estop_pb2.EstopCheckInResponse(), context, body)

    def GetEstopSystemStatus(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            for ep in self.spot.estop_endpoints.values():
                e = resp.status.endpoints.add(stop_level=ep.effective_level(now))
                e.endpoint.CopyFrom(ep.proto)
                e.time_since_valid_response.CopyFrom(seconds_to_duration(now - ep.last_valid))
            resp.status.stop_level = self.spot.stop_level(now)
            if not self.spot.estop_endpoints:
                resp.status.stop_level_details = "no E-Stop endpoints registered (released)"
        return self.serve(req, estop_pb2.GetEstopSystemStatusResponse(), context, body)


# ---------------------------------------------------------------------------- power
class _Power(Service, power_service_pb2_grpc.PowerServiceServicer):  # type: ignore[misc]
    def PowerCommand(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            spot = self.spot
            rq = power_pb2.PowerCommandRequest
            if req.request not in (rq.REQUEST_ON_MOTORS, rq.REQUEST_OFF_MOTORS):
                if req.request == rq.REQUEST_UNKNOWN:
                    invalid(resp, "power request not set")
                else:
                    resp.lease_use_result.status = lease_pb2.LeaseUseResult.STATUS_OK
                    resp.status = power_pb2.STATUS_INCOMPATIBLE_HARDWARE_ERROR
                return
            resp.lease_use_result.CopyFrom(spot.use_lease(req.lease, now))
            if resp.lease_use_result.status != lease_pb2.LeaseUseResult.STATUS_OK:
                return
            if req.request == rq.REQUEST_ON_MOTORS:
                if spot.estopped(now):
                    resp.status = power_pb2.STATUS_ESTOPPED
                    return
                spot.motors_on = True
                spot.motors_on_at = now + POWER_S
            else:
                spot.halt(now, overridden=True)
                spot.motors_on = False
                spot.stance, spot.stance_t = Stance.SITTING, now
            cid = spot.next_id()
            spot.power_commands[cid] = (now + POWER_S, int(req.request))
            resp.power_command_id = cid
            resp.status = power_pb2.STATUS_IN_PROGRESS
        return self.serve(req, power_pb2.PowerCommandResponse(), context, body)

    def PowerCommandFeedback(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            rec = self.spot.power_commands.get(req.power_command_id)
            if rec is None:
                invalid(resp, f"unknown power_command_id {req.power_command_id}")
                return
            done, what = rec
            if what == power_pb2.PowerCommandRequest.REQUEST_ON_MOTORS and not self.spot.motors_on:
                resp.status = power_pb2.STATUS_ESTOPPED if self.spot.estopped(now) \
                    else power_pb2.STATUS_OVERRIDDEN
            else:
                resp.status = (power_pb2.STATUS_SUCCESS if now >= done
                               else power_pb2.STATUS_IN_PROGRESS)
        return self.serve(req, power_pb2.PowerCommandFeedbackResponse(), context, body)


# ---------------------------------------------------------------------------- server
class SpotServer:
    """The gRPC server of a :class:`SimSpot`, on a loopback address over TLS.

    Parameters
    ----------
    spot
        The simulated robot (closed by :meth:`stop`).
    certs
        Server certificate and key (see :func:`ensure_certificates`).
    port
        TCP port; 0 picks a free one (see :attr:`port` after :meth:`start`).
    host
        Address to bind; tests and the CLI use 127.0.0.1 only.
    """

    def __init__(self, spot: SimSpot, certs: CertificatePaths, *, port: int = 0,
                 host: str = "127.0.0.1", max_workers: int = 8) -> None:
        self.spot = spot
        self.host = host
        self._server = grpc.server(futures.ThreadPoolExecutor(max_workers=max_workers))
        for servicer, add in (
            (_RobotId, robot_id_service_pb2_grpc.add_RobotIdServiceServicer_to_server),
            (_Auth, auth_service_pb2_grpc.add_AuthServiceServicer_to_server),
            (_Directory, directory_service_pb2_grpc.add_DirectoryServiceServicer_to_server),
            (_TimeSync, time_sync_service_pb2_grpc.add_TimeSyncServiceServicer_to_server),
            (_Lease, lease_service_pb2_grpc.add_LeaseServiceServicer_to_server),
            (_Estop, estop_service_pb2_grpc.add_EstopServiceServicer_to_server),
            (_Power, power_service_pb2_grpc.add_PowerServiceServicer_to_server),
            (RobotStateService,
             robot_state_service_pb2_grpc.add_RobotStateServiceServicer_to_server),
            (RobotCommandService,
             robot_command_service_pb2_grpc.add_RobotCommandServiceServicer_to_server),
            (ImageService, image_service_pb2_grpc.add_ImageServiceServicer_to_server),
            (PointCloudService,
             point_cloud_service_pb2_grpc.add_PointCloudServiceServicer_to_server),
        ):
            add(servicer(spot), self._server)
        creds = grpc.ssl_server_credentials([(certs.key.read_bytes(), certs.cert.read_bytes())])
        self.port: int = self._server.add_secure_port(f"{host}:{port}", creds)
        if self.port == 0:
            raise OSError(f"could not bind {host}:{port}")

    def start(self) -> int:
        """Start serving; returns the port."""
        self._server.start()
        return int(self.port)

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the server stops (or ``timeout``)."""
        return bool(self._server.wait_for_termination(timeout))

    def stop(self, grace: float = 0.5) -> None:
        """Stop serving and close the world."""
        self._server.stop(grace).wait()
        self.spot.close()
