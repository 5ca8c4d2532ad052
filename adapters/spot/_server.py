"""gRPC services of a simulated Spot, speaking the Spot API (``bosdyn-api``) over TLS.

Implemented: RobotId, Auth, Directory, TimeSync, Lease, Estop, Power, RobotState,
RobotCommand (stand, sit, stop, SE2 trajectories, with feedback) and Image (source list,
RGB, depth in the visual frame, and a simulator-only ground-truth segmentation source).
Every response carries ``header.error.code`` (``CODE_OK`` unless the request was malformed)
and explicit status fields, as a robot's do. Calls other than Auth and RobotId need a valid
user token (``authorization: Bearer``); without one they fail with gRPC ``UNAUTHENTICATED``.
"""

from __future__ import annotations

import ctypes
import io
import math
import secrets
import time
from collections.abc import Callable
from concurrent import futures
from typing import Any, TypeVar

import grpc
import numpy as np
from bosdyn.api import (
    auth_pb2,
    auth_service_pb2_grpc,
    basic_command_pb2,
    directory_pb2,
    directory_service_pb2_grpc,
    estop_pb2,
    estop_service_pb2_grpc,
    geometry_pb2,
    header_pb2,
    image_pb2,
    image_service_pb2_grpc,
    lease_pb2,
    lease_service_pb2_grpc,
    power_pb2,
    power_service_pb2_grpc,
    robot_command_pb2,
    robot_command_service_pb2_grpc,
    robot_id_pb2,
    robot_id_service_pb2_grpc,
    robot_state_pb2,
    robot_state_service_pb2_grpc,
    time_sync_pb2,
    time_sync_service_pb2_grpc,
)
from bosdyn.client.math_helpers import SE3Pose
from bosdyn.client.server_util import ResponseContext
from bosdyn.util import seconds_to_duration, seconds_to_timestamp, timestamp_to_nsec, timestamp_to_sec

from ._certs import CertificatePaths
from ._simspot import LEASE_RESOURCE, POWER_S, STANCE_S, SimSpot, Stance

__all__ = [
    "CAMERA_FRAME",
    "DEPTH_SOURCE",
    "RGB_SOURCE",
    "SEGMENTATION_SOURCE",
    "SpotServer",
]

RGB_SOURCE = "frontleft_fisheye_image"
DEPTH_SOURCE = "frontleft_depth_in_visual_frame"
SEGMENTATION_SOURCE = "frontleft_segmentation_in_visual_frame"
"""Simulator-only: per pixel two little-endian uint16, object id + 1 and link index + 2."""
CAMERA_FRAME = "frontleft_fisheye"
DEPTH_SCALE = 1000.0
MAX_COMMAND_HORIZON_S = 1200.0

_R = TypeVar("_R")
_CODE = header_pb2.CommonError
_Mobility = basic_command_pb2.RobotCommandFeedbackStatus
_SE2FB = basic_command_pb2.SE2TrajectoryCommand.Feedback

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
)


def _invalid(resp: Any, message: str) -> None:
    resp.header.error.code = _CODE.CODE_INVALID_REQUEST
    resp.header.error.message = message


class _Service:
    def __init__(self, spot: SimSpot) -> None:
        self.spot = spot

    def _require_token(self, context: grpc.ServicerContext) -> None:
        md = dict(context.invocation_metadata())
        auth = str(md.get("authorization", ""))
        token = auth[len("Bearer "):] if auth.startswith("Bearer ") else ""
        with self.spot.lock:
            ok = self.spot.token_valid(token)
        if not ok:
            context.abort(grpc.StatusCode.UNAUTHENTICATED,
                          "401 Unauthorized: missing, expired or unknown user token")

    def _serve(self, req: Any, resp: _R, context: grpc.ServicerContext,
               body: Callable[[_R, float], None], *, token: bool = True) -> _R:
        if token:
            self._require_token(context)
        with ResponseContext(resp, req), self.spot.lock:
            now = time.time()
            self.spot.tick(now)
            body(resp, now)
        return resp


# ---------------------------------------------------------------------------- identity
class _RobotId(_Service, robot_id_service_pb2_grpc.RobotIdServiceServicer):
    def GetRobotId(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            rid = resp.robot_id
            rid.serial_number = self.spot.serial
            rid.species = "spot"
            rid.version = "V3"
            rid.nickname = f"lsg-sim-spot ({self.spot.scenario_name})"
            rid.computer_serial_number = self.spot.serial
            rid.software_release.version.major_version = 5
            rid.software_release.version.minor_version = 2
            rid.software_release.name = "lsg-db simulated Spot"
        return self._serve(req, robot_id_pb2.RobotIdResponse(), context, body, token=False)


class _Auth(_Service, auth_service_pb2_grpc.AuthServiceServicer):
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
        return self._serve(req, auth_pb2.GetAuthTokenResponse(), context, body, token=False)


class _Directory(_Service, directory_service_pb2_grpc.DirectoryServiceServicer):
    @staticmethod
    def _entry(name: str, typ: str, authority: str, token: bool) -> Any:
        return directory_pb2.ServiceEntry(name=name, type=typ, authority=authority,
                                          user_token_required=token)

    def ListServiceEntries(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            resp.service_entries.extend(self._entry(*s) for s in _SERVICES)
        return self._serve(req, directory_pb2.ListServiceEntriesResponse(), context, body)

    def GetServiceEntry(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = directory_pb2.GetServiceEntryResponse
            for s in _SERVICES:
                if s[0] == req.service_name:
                    resp.service_entry.CopyFrom(self._entry(*s))
                    resp.status = st.STATUS_OK
                    return
            resp.status = st.STATUS_NONEXISTENT_SERVICE
        return self._serve(req, directory_pb2.GetServiceEntryResponse(), context, body)


class _TimeSync(_Service, time_sync_service_pb2_grpc.TimeSyncServiceServicer):
    def TimeSyncUpdate(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            cid = req.clock_identifier
            has_rt = req.HasField("previous_round_trip")
            if has_rt and not cid:
                _invalid(resp, "previous_round_trip given without a clock_identifier")
                return
            if cid and cid not in self.spot.clocks:
                _invalid(resp, f"unknown clock_identifier {cid!r}")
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
        return self._serve(req, time_sync_pb2.TimeSyncUpdateResponse(), context, body)


# ---------------------------------------------------------------------------- lease
class _Lease(_Service, lease_service_pb2_grpc.LeaseServiceServicer):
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
        return self._serve(req, lease_pb2.AcquireLeaseResponse(), context, body)

    def TakeLease(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = lease_pb2.TakeLeaseResponse
            if req.resource != LEASE_RESOURCE:
                resp.status = st.STATUS_INVALID_RESOURCE
                return
            resp.lease.CopyFrom(self.spot.grant_lease(self._owner(req), now))
            resp.lease_owner.CopyFrom(self._owner(req))
            resp.status = st.STATUS_OK
        return self._serve(req, lease_pb2.TakeLeaseResponse(), context, body)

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
        return self._serve(req, lease_pb2.ReturnLeaseResponse(), context, body)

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
        return self._serve(req, lease_pb2.ListLeasesResponse(), context, body)

    def RetainLease(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            resp.lease_use_result.CopyFrom(self.spot.use_lease(req.lease, now))
        return self._serve(req, lease_pb2.RetainLeaseResponse(), context, body)


# ---------------------------------------------------------------------------- E-Stop
class _Estop(_Service, estop_service_pb2_grpc.EstopServiceServicer):
    def GetEstopConfig(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            resp.request.CopyFrom(req)
            resp.active_config.CopyFrom(self.spot.estop_config)
        return self._serve(req, estop_pb2.GetEstopConfigResponse(), context, body)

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
        return self._serve(req, estop_pb2.SetEstopConfigResponse(), context, body)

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
        return self._serve(req, estop_pb2.RegisterEstopEndpointResponse(), context, body)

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
        return self._serve(req, estop_pb2.DeregisterEstopEndpointResponse(), context, body)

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
                _invalid(resp, "stop_level must be set")
                return
            ep.level = int(req.stop_level)
            ep.last_valid = now
            resp.status = st.STATUS_OK
            self.spot.tick(now)
        return self._serve(req, estop_pb2.EstopCheckInResponse(), context, body)

    def GetEstopSystemStatus(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            for ep in self.spot.estop_endpoints.values():
                e = resp.status.endpoints.add(stop_level=ep.effective_level(now))
                e.endpoint.CopyFrom(ep.proto)
                e.time_since_valid_response.CopyFrom(seconds_to_duration(now - ep.last_valid))
            resp.status.stop_level = self.spot.stop_level(now)
            if not self.spot.estop_endpoints:
                resp.status.stop_level_details = "no E-Stop endpoints registered (released)"
        return self._serve(req, estop_pb2.GetEstopSystemStatusResponse(), context, body)


# ---------------------------------------------------------------------------- power
class _Power(_Service, power_service_pb2_grpc.PowerServiceServicer):
    def PowerCommand(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            spot = self.spot
            rq = power_pb2.PowerCommandRequest
            if req.request not in (rq.REQUEST_ON_MOTORS, rq.REQUEST_OFF_MOTORS):
                if req.request == rq.REQUEST_UNKNOWN:
                    _invalid(resp, "power request not set")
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
        return self._serve(req, power_pb2.PowerCommandResponse(), context, body)

    def PowerCommandFeedback(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            rec = self.spot.power_commands.get(req.power_command_id)
            if rec is None:
                _invalid(resp, f"unknown power_command_id {req.power_command_id}")
                return
            done, what = rec
            if what == power_pb2.PowerCommandRequest.REQUEST_ON_MOTORS and not self.spot.motors_on:
                resp.status = power_pb2.STATUS_ESTOPPED if self.spot.estopped(now) \
                    else power_pb2.STATUS_OVERRIDDEN
            else:
                resp.status = (power_pb2.STATUS_SUCCESS if now >= done
                               else power_pb2.STATUS_IN_PROGRESS)
        return self._serve(req, power_pb2.PowerCommandFeedbackResponse(), context, body)


# ---------------------------------------------------------------------------- state
def _snapshot(spot: SimSpot, now: float, *, camera: bool) -> Any:
    snap = geometry_pb2.FrameTreeSnapshot()
    edges = snap.child_to_parent_edge_map
    odom_t_body = spot.odom_tform_body(now)
    body_t_odom = odom_t_body.inverse().to_proto()
    edges["body"].parent_frame_name = ""
    edges["body"].parent_tform_child.CopyFrom(SE3Pose.from_identity().to_proto())
    for name in ("odom", "vision"):
        edges[name].parent_frame_name = "body"
        edges[name].parent_tform_child.CopyFrom(body_t_odom)
    edges["flat_body"].parent_frame_name = "body"
    edges["flat_body"].parent_tform_child.CopyFrom(SE3Pose.from_identity().to_proto())
    if camera:
        body_t_cam = odom_t_body.inverse() * spot.world_tform_camera(now)
        edges[CAMERA_FRAME].parent_frame_name = "body"
        edges[CAMERA_FRAME].parent_tform_child.CopyFrom(body_t_cam.to_proto())
    return snap


def motor_state(spot: SimSpot, now: float) -> int:
    ps = robot_state_pb2.PowerState
    if not spot.motors_on:
        return int(ps.MOTOR_POWER_STATE_OFF)
    if now < spot.motors_on_at:
        return int(ps.MOTOR_POWER_STATE_POWERING_ON)
    return int(ps.MOTOR_POWER_STATE_ON)


class _RobotState(_Service, robot_state_service_pb2_grpc.RobotStateServiceServicer):
    def GetRobotState(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            spot = self.spot
            rs = resp.robot_state
            ts = seconds_to_timestamp(now)
            ps = rs.power_state
            ps.timestamp.CopyFrom(ts)
            ps.motor_power_state = motor_state(spot, now)
            ps.shore_power_state = robot_state_pb2.PowerState.SHORE_POWER_STATE_OFF
            ps.robot_power_state = robot_state_pb2.PowerState.ROBOT_POWER_STATE_ON
            ps.locomotion_charge_percentage.value = 90.0
            bat = rs.battery_states.add(identifier="sim-battery", timestamp=ts)
            bat.charge_percentage.value = 90.0
            bat.status = robot_state_pb2.BatteryState.STATUS_DISCHARGING
            es = robot_state_pb2.EStopState
            rs.estop_states.add(name="hardware_estop", type=es.TYPE_HARDWARE,
                                state=es.STATE_NOT_ESTOPPED, timestamp=ts)
            soft = spot.estopped(now)
            rs.estop_states.add(
                name="software_estop", type=es.TYPE_SOFTWARE, timestamp=ts,
                state=es.STATE_ESTOPPED if soft else es.STATE_NOT_ESTOPPED,
                state_description=f"stop level "
                                  f"{estop_pb2.EstopStopLevel.Name(spot.stop_level(now))}")
            ks = rs.kinematic_state
            ks.acquisition_timestamp.CopyFrom(ts)
            ks.transforms_snapshot.CopyFrom(_snapshot(spot, now, camera=True))
            m = spot.current.motion if spot.current is not None else None
            if m is not None and not m.settled(now) and m.duration > 0:
                v = (m.outcome.pose[:2] - m.start[:2]) / m.duration
                ks.velocity_of_body_in_odom.linear.x = float(v[0])
                ks.velocity_of_body_in_odom.linear.y = float(v[1])
            ks.velocity_of_body_in_vision.CopyFrom(ks.velocity_of_body_in_odom)
        return self._serve(req, robot_state_pb2.RobotStateResponse(), context, body)


# ---------------------------------------------------------------------------- commands
class _RobotCommand(_Service, robot_command_service_pb2_grpc.RobotCommandServiceServicer):
    def RobotCommand(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            self._command(req, resp, now)
        return self._serve(req, robot_command_pb2.RobotCommandResponse(), context, body)

    def _command(self, req: Any, resp: Any, now: float) -> None:
        spot = self.spot
        st = robot_command_pb2.RobotCommandResponse
        resp.lease_use_result.CopyFrom(spot.use_lease(req.lease, now))
        if resp.lease_use_result.status != lease_pb2.LeaseUseResult.STATUS_OK:
            return
        which = req.command.WhichOneof("command")
        if which is None:
            resp.status, resp.message = st.STATUS_INVALID_REQUEST, "empty robot command"
            return
        if motor_state(spot, now) != robot_state_pb2.PowerState.MOTOR_POWER_STATE_ON:
            resp.status, resp.message = st.STATUS_NOT_POWERED_ON, "motors are off"
            return
        if which == "full_body_command":
            if req.command.full_body_command.WhichOneof("command") != "stop_request":
                resp.status, resp.message = st.STATUS_UNSUPPORTED, "only stop is supported"
                return
            spot.halt(now, overridden=True)
            cmd = spot.start_command("stop-full-body", now)
            resp.status, resp.robot_command_id = st.STATUS_OK, cmd.command_id
            return
        sync = req.command.synchronized_command
        if sync.HasField("arm_command") or sync.HasField("gripper_command"):
            resp.status, resp.message = st.STATUS_UNSUPPORTED, "this Spot has no arm"
            return
        mob = sync.mobility_command.WhichOneof("command")
        if mob is None:
            resp.status, resp.message = st.STATUS_INVALID_REQUEST, "no mobility command"
            return
        if mob in ("stand_request", "sit_request", "stop_request"):
            cmd = spot.start_command(mob.removesuffix("_request"), now)
            resp.status, resp.robot_command_id = st.STATUS_OK, cmd.command_id
            return
        if mob != "se2_trajectory_request":
            resp.status, resp.message = st.STATUS_UNSUPPORTED, f"{mob} is not supported"
            return
        traj = sync.mobility_command.se2_trajectory_request
        frame = traj.se2_frame_name
        if frame not in ("odom", "vision", "body", "flat_body"):
            resp.status, resp.message = st.STATUS_UNKNOWN_FRAME, f"unknown frame {frame!r}"
            return
        if not traj.trajectory.points:
            resp.status, resp.message = st.STATUS_INVALID_REQUEST, "trajectory has no points"
            return
        if not traj.HasField("end_time"):
            resp.status, resp.message = st.STATUS_INVALID_REQUEST, "trajectory needs end_time"
            return
        if not spot.clock_synced(req.clock_identifier):
            resp.status = st.STATUS_NO_TIMESYNC
            resp.message = "time sync with this robot is not established"
            return
        end = timestamp_to_sec(traj.end_time)
        if end <= now:
            resp.status, resp.message = st.STATUS_EXPIRED, "end_time is in the past"
            return
        if end > now + MAX_COMMAND_HORIZON_S:
            resp.status = st.STATUS_TOO_DISTANT
            resp.message = f"end_time more than {MAX_COMMAND_HORIZON_S:g} s ahead"
            return
        goal = traj.trajectory.points[-1].pose
        x, y, yaw = goal.position.x, goal.position.y, goal.angle
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            resp.status, resp.message = st.STATUS_INVALID_REQUEST, "goal is not finite"
            return
        if frame in ("body", "flat_body"):
            here = spot.odom_tform_body(now)
            g = here * SE3Pose(x, y, 0.0, SE3Pose.from_identity().rot)
            h = here.rot.to_yaw()
            x, y, yaw = g.x, g.y, h + yaw
        cmd = spot.start_trajectory(x, y, yaw, now, end)
        resp.status, resp.robot_command_id = st.STATUS_OK, cmd.command_id

    def RobotCommandFeedback(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            cmd = self.spot.commands.get(req.robot_command_id)
            if cmd is None:
                _invalid(resp, f"unknown robot_command_id {req.robot_command_id}")
                return
            resp.lease_use_result.status = lease_pb2.LeaseUseResult.STATUS_OK
            status = (_Mobility.STATUS_COMMAND_OVERRIDDEN if cmd.overridden
                      else _Mobility.STATUS_PROCESSING)
            fb = resp.feedback
            if cmd.kind == "stop-full-body":
                fb.full_body_feedback.status = status
                fb.full_body_feedback.stop_feedback.SetInParent()
                return
            mfb = fb.synchronized_feedback.mobility_command_feedback
            if cmd.kind == "stop":
                mfb.stop_feedback.SetInParent()
            elif cmd.kind == "stand":
                s = basic_command_pb2.StandCommand.Feedback
                done = now - self.spot.stance_t >= STANCE_S
                mfb.stand_feedback.status = s.STATUS_IS_STANDING if done else s.STATUS_IN_PROGRESS
                mfb.stand_feedback.standing_state = s.STANDING_CONTROLLED
            elif cmd.kind == "sit":
                s2 = basic_command_pb2.SitCommand.Feedback
                done = now - self.spot.stance_t >= STANCE_S
                mfb.sit_feedback.status = s2.STATUS_IS_SITTING if done else s2.STATUS_IN_PROGRESS
            elif cmd.motion is not None:
                m = cmd.motion
                tfb = mfb.se2_trajectory_feedback
                settled = m.settled(now)
                if m.timed_out and not cmd.overridden:
                    status = _Mobility.STATUS_COMMAND_TIMED_OUT
                if m.outcome.reached and not m.overridden and settled and not m.timed_out:
                    tfb.status = _SE2FB.STATUS_AT_GOAL
                    tfb.final_goal_status = _SE2FB.FINAL_GOAL_STATUS_ACHIEVABLE
                else:
                    left = float(np.linalg.norm(m.goal[:2] - m.pose_at(now)[:2]))
                    tfb.status = (_SE2FB.STATUS_NEAR_GOAL if left < 0.25
                                  else _SE2FB.STATUS_GOING_TO_GOAL)
                    tfb.final_goal_status = (
                        _SE2FB.FINAL_GOAL_STATUS_BLOCKED if not m.outcome.reached and settled
                        else _SE2FB.FINAL_GOAL_STATUS_ACHIEVABLE)
                tfb.body_movement_status = (_SE2FB.BODY_STATUS_SETTLED if settled
                                            else _SE2FB.BODY_STATUS_MOVING)
            mfb.status = status
        return self._serve(req, robot_command_pb2.RobotCommandFeedbackResponse(), context, body)


# ---------------------------------------------------------------------------- images
class _Image(_Service, image_service_pb2_grpc.ImageServiceServicer):
    def _sources(self) -> list[Any]:
        cam = self.spot.camera
        assert cam is not None
        img = image_pb2.Image
        out = []
        for name, typ, fmts, pfs in (
            (RGB_SOURCE, image_pb2.ImageSource.IMAGE_TYPE_VISUAL,
             [img.FORMAT_RAW, img.FORMAT_JPEG], [img.PIXEL_FORMAT_RGB_U8]),
            (DEPTH_SOURCE, image_pb2.ImageSource.IMAGE_TYPE_DEPTH,
             [img.FORMAT_RAW], [img.PIXEL_FORMAT_DEPTH_U16]),
            (SEGMENTATION_SOURCE, image_pb2.ImageSource.IMAGE_TYPE_UNKNOWN,
             [img.FORMAT_RAW], [img.PIXEL_FORMAT_RGBA_U8]),
        ):
            src = image_pb2.ImageSource(name=name, cols=cam.width, rows=cam.height,
                                        image_type=typ, image_formats=fmts, pixel_formats=pfs)
            if name == DEPTH_SOURCE:
                src.depth_scale = DEPTH_SCALE
            k = src.pinhole.intrinsics
            k.focal_length.x, k.focal_length.y = cam.fx, cam.fy
            k.principal_point.x, k.principal_point.y = cam.cx, cam.cy
            out.append(src)
        return out

    def ListImageSources(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            resp.image_sources.extend(self._sources())
            resp.transforms_snapshot.CopyFrom(_snapshot(self.spot, now, camera=True))
        return self._serve(req, image_pb2.ListImageSourcesResponse(), context, body)

    def GetImage(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            if not req.image_requests:
                _invalid(resp, "no image requests")
                return
            sources = {s.name: s for s in self._sources()}
            render = None
            snap = _snapshot(self.spot, now, camera=True)
            st = image_pb2.ImageResponse
            img = image_pb2.Image
            for ir in req.image_requests:
                out = resp.image_responses.add()
                src = sources.get(ir.image_source_name)
                if src is None:
                    out.status = st.STATUS_UNKNOWN_CAMERA
                    continue
                out.source.CopyFrom(src)
                pf = ir.pixel_format or src.pixel_formats[0]
                fmt = ir.image_format or (img.FORMAT_JPEG if src.name == RGB_SOURCE
                                          else img.FORMAT_RAW)
                if pf not in src.pixel_formats:
                    out.status = st.STATUS_UNSUPPORTED_PIXEL_FORMAT_REQUESTED
                    continue
                if fmt not in src.image_formats:
                    out.status = st.STATUS_UNSUPPORTED_IMAGE_FORMAT_REQUESTED
                    continue
                if ir.resize_ratio not in (0.0, 1.0):
                    out.status = st.STATUS_UNSUPPORTED_RESIZE_RATIO_REQUESTED
                    continue
                if render is None:
                    render = self.spot.render(now)
                shot = out.shot
                shot.acquisition_time.CopyFrom(seconds_to_timestamp(now))
                shot.transforms_snapshot.CopyFrom(snap)
                shot.frame_name_image_sensor = CAMERA_FRAME
                shot.image.cols, shot.image.rows = src.cols, src.rows
                shot.image.format, shot.image.pixel_format = fmt, pf
                shot.image.data = _encode(src.name, render, fmt, ir.quality_percent)
                out.status = st.STATUS_OK
        return self._serve(req, image_pb2.GetImageResponse(), context, body)


def _encode(name: str, render: Any, fmt: int, quality: float) -> bytes:
    if name == DEPTH_SOURCE:
        mm = np.clip(np.rint(render.depth.astype(np.float64) * DEPTH_SCALE), 0, 65535)
        return mm.astype("<u2").tobytes()
    if name == SEGMENTATION_SOURCE:
        packed = np.stack([render.object_ids + 1, render.link_ids + 2], axis=-1)
        return np.clip(packed, 0, 65535).astype("<u2").tobytes()
    if fmt == image_pb2.Image.FORMAT_JPEG:
        from PIL import Image as PILImage

        buf = io.BytesIO()
        q = int(quality) if quality > 0 else 75
        PILImage.fromarray(render.rgb).save(buf, format="JPEG", quality=q)
        return buf.getvalue()
    return bytes(np.ascontiguousarray(render.rgb).tobytes())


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
            (_RobotState, robot_state_service_pb2_grpc.add_RobotStateServiceServicer_to_server),
            (_RobotCommand,
             robot_command_service_pb2_grpc.add_RobotCommandServiceServicer_to_server),
            (_Image, image_service_pb2_grpc.add_ImageServiceServicer_to_server),
        ):
            add(servicer(spot), self._server)
        creds = grpc.ssl_server_credentials([(certs.key.read_bytes(), certs.cert.read_bytes())])
        self.port = self._server.add_secure_port(f"{host}:{port}", creds)
        if self.port == 0:
            raise OSError(f"could not bind {host}:{port}")

    def start(self) -> int:
        """Start serving; returns the port."""
        self._server.start()
        return self.port

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the server stops (or ``timeout``)."""
        return bool(self._server.wait_for_termination(timeout))

    def stop(self, grace: float = 0.5) -> None:
        """Stop serving and close the world."""
        self._server.stop(grace).wait()
        self.spot.close()
