"""The simulated Spot's body services: RobotState, RobotCommand (with feedback) and Image."""

from __future__ import annotations

import io
import math
from typing import Any

import grpc
import numpy as np
from bosdyn.api import (
    basic_command_pb2,
    estop_pb2,
    geometry_pb2,
    image_pb2,
    image_service_pb2_grpc,
    lease_pb2,
    robot_command_pb2,
    robot_command_service_pb2_grpc,
    robot_state_pb2,
    robot_state_service_pb2_grpc,
)
from bosdyn.client.math_helpers import SE3Pose
from bosdyn.util import (
    seconds_to_timestamp,
    timestamp_to_sec,
)

from ._service import (
    CAMERA_FRAME,
    DEPTH_SCALE,
    DEPTH_SOURCE,
    MAX_COMMAND_HORIZON_S,
    RGB_SOURCE,
    SEGMENTATION_SOURCE,
    Service,
    invalid,
)
from ._simspot import STANCE_S, SimSpot

__all__ = ["ImageService", "RobotCommandService", "RobotStateService", "motor_state", "snapshot"]

_Mobility = basic_command_pb2.RobotCommandFeedbackStatus
_SE2FB = basic_command_pb2.SE2TrajectoryCommand.Feedback


# ---------------------------------------------------------------------------- state
def snapshot(spot: SimSpot, now: float, *, camera: bool) -> Any:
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


class RobotStateService(Service, robot_state_service_pb2_grpc.RobotStateServiceServicer):  # type: ignore[misc]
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
            ks.transforms_snapshot.CopyFrom(snapshot(spot, now, camera=True))
            m = spot.current.motion if spot.current is not None else None
            if m is not None and not m.settled(now) and m.duration > 0:
                v = (m.outcome.pose[:2] - m.start[:2]) / m.duration
                ks.velocity_of_body_in_odom.linear.x = float(v[0])
                ks.velocity_of_body_in_odom.linear.y = float(v[1])
            ks.velocity_of_body_in_vision.CopyFrom(ks.velocity_of_body_in_odom)
        return self.serve(req, robot_state_pb2.RobotStateResponse(), context, body)


# ---------------------------------------------------------------------------- commands
class RobotCommandService(Service, robot_command_service_pb2_grpc.RobotCommandServiceServicer):  # type: ignore[misc]
    def RobotCommand(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            self._command(req, resp, now)
        return self.serve(req, robot_command_pb2.RobotCommandResponse(), context, body)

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
                invalid(resp, f"unknown robot_command_id {req.robot_command_id}")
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
        return self.serve(req, robot_command_pb2.RobotCommandFeedbackResponse(), context, body)


# ---------------------------------------------------------------------------- images
class ImageService(Service, image_service_pb2_grpc.ImageServiceServicer):  # type: ignore[misc]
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
            resp.transforms_snapshot.CopyFrom(snapshot(self.spot, now, camera=True))
        return self.serve(req, image_pb2.ListImageSourcesResponse(), context, body)

    def GetImage(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            if not req.image_requests:
                invalid(resp, "no image requests")
                return
            sources = {s.name: s for s in self._sources()}
            render = None
            snap = snapshot(self.spot, now, camera=True)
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
        return self.serve(req, image_pb2.GetImageResponse(), context, body)


def _encode(name: str, render: Any, fmt: int, quality: float) -> bytes:
    if name == DEPTH_SOURCE:
        mm = np.clip(np.rint(render.depth.astype(np.float64) * DEPTH_SCALE), 0, 65535)
        return bytes(mm.astype("<u2").tobytes())
    if name == SEGMENTATION_SOURCE:
        packed = np.stack([render.object_ids + 1, render.link_ids + 2], axis=-1)
        return bytes(np.clip(packed, 0, 65535).astype("<u2").tobytes())
    if fmt == image_pb2.Image.FORMAT_JPEG:
        from PIL import Image as PILImage

        buf = io.BytesIO()
        q = int(quality) if quality > 0 else 75
        PILImage.fromarray(render.rgb).save(buf, format="JPEG", quality=q)
        return buf.getvalue()
    return bytes(np.ascontiguousarray(render.rgb).tobytes())


