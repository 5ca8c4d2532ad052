"""Shared parts of the simulated Spot's gRPC services: token check, response headers."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

import grpc
from bosdyn.api import (
    basic_command_pb2,
    header_pb2,
)
from bosdyn.client.server_util import ResponseContext

from ._simspot import SimSpot

__all__ = [
    "CAMERA_FRAME",
    "DEPTH_SCALE",
    "DEPTH_SOURCE",
    "MAX_COMMAND_HORIZON_S",
    "RGB_SOURCE",
    "SEGMENTATION_SOURCE",
    "Service",
    "invalid",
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

def invalid(resp: Any, message: str) -> None:
    resp.header.error.code = _CODE.CODE_INVALID_REQUEST
    resp.header.error.message = message


class Service:
    def __init__(self, spot: SimSpot) -> None:
        self.spot = spot

    def require_token(self, context: grpc.ServicerContext) -> None:
        md = dict(context.invocation_metadata())
        auth = str(md.get("authorization", ""))
        token = auth[len("Bearer "):] if auth.startswith("Bearer ") else ""
        with self.spot.lock:
            ok = self.spot.token_valid(token)
        if not ok:
            context.abort(grpc.StatusCode.UNAUTHENTICATED,
                          "401 Unauthorized: missing, expired or unknown user token")

    def serve(self, req: Any, resp: _R, context: grpc.ServicerContext,
               body: Callable[[_R, float], None], *, token: bool = True) -> _R:
        if token:
            self.require_token(context)
        with ResponseContext(resp, req), self.spot.lock:
            now = time.time()
            self.spot.tick(now)
            body(resp, now)
        return resp


