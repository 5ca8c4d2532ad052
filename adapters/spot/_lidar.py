"""A simulated LiDAR payload on the simulated Spot: the Spot API's PointCloudService.

A real Spot has no LiDAR of its own; the Spot EAP payload adds a VLP-16 served through
``bosdyn.api.PointCloudService``. The simulated Spot offers the same service with one
simulator-only source, :data:`LIDAR_SOURCE`: one full revolution cast in the pybullet world
from the LiDAR mount on the body, points ``ENCODING_XYZ_32F`` in the sensor frame
:data:`LIDAR_FRAME`, whose pose the response's transforms snapshot gives.
"""

from __future__ import annotations

from typing import Any

import grpc
import numpy as np
from bosdyn.api import point_cloud_pb2, point_cloud_service_pb2_grpc
from bosdyn.client.math_helpers import SE3Pose
from bosdyn.util import seconds_to_timestamp

from ._body import snapshot
from ._service import Service, invalid
from ._simspot import se3_of

__all__ = ["LIDAR_FRAME", "LIDAR_SOURCE", "PointCloudService"]

LIDAR_SOURCE = "sim_lidar_point_cloud"
"""Simulator-only point-cloud source: a 360° LiDAR sweep (the EAP payload's role)."""
LIDAR_FRAME = "sim_lidar"


class PointCloudService(Service, point_cloud_service_pb2_grpc.PointCloudServiceServicer):  # type: ignore[misc]
    def _source(self) -> Any:
        return point_cloud_pb2.PointCloudSource(name=LIDAR_SOURCE, frame_name_sensor=LIDAR_FRAME)

    def ListPointCloudSources(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            resp.point_cloud_sources.append(self._source())
        return self.serve(req, point_cloud_pb2.ListPointCloudSourcesResponse(), context, body)

    def GetPointCloud(self, req: Any, context: grpc.ServicerContext) -> Any:
        def body(resp: Any, now: float) -> None:
            st = point_cloud_pb2.PointCloudResponse
            for pr in req.point_cloud_requests:
                out = resp.point_cloud_responses.add()
                if pr.point_cloud_source_name != LIDAR_SOURCE:
                    out.status = st.STATUS_UNKNOWN_SOURCE
                    continue
                pose = self.spot.lidar_pose(now)
                lidar = self.spot.lidar
                assert lidar is not None  # set in SimSpot.__post_init__
                scan = lidar.scan(self.spot.world, pose)
                world_t_sensor = se3_of(pose)
                local = (world_t_sensor.inverse().to_matrix()
                         @ np.c_[scan.points, np.ones(len(scan.points))].T)[:3].T
                snap = snapshot(self.spot, now, camera=False)
                odom_t_body = self.spot.odom_tform_body(now)
                body_t_sensor: SE3Pose = odom_t_body.inverse() * world_t_sensor
                edge = snap.child_to_parent_edge_map[LIDAR_FRAME]
                edge.parent_frame_name = "body"
                edge.parent_tform_child.CopyFrom(body_t_sensor.to_proto())
                cloud = out.point_cloud
                cloud.source.CopyFrom(self._source())
                cloud.source.acquisition_time.CopyFrom(seconds_to_timestamp(now))
                cloud.source.transforms_snapshot.CopyFrom(snap)
                cloud.num_points = len(local)
                cloud.encoding = point_cloud_pb2.PointCloud.ENCODING_XYZ_32F
                cloud.data = np.ascontiguousarray(local, dtype="<f4").tobytes()
                out.status = st.STATUS_OK
            if not req.point_cloud_requests:
                invalid(resp, "no point cloud requests")
        return self.serve(req, point_cloud_pb2.GetPointCloudResponse(), context, body)
