"""Target geometry with Open3D: a box from masked depth points, a TSDF mesh from RGB-D views.

Localisation: back-project the masked depth of one or more views, drop statistical outliers,
keep the largest DBSCAN cluster (the target, not the wall behind it), fit a box upright on
the ground (yaw only: targets stand on the ground). A single view sees only the near faces,
so the box may be completed with the class's typical footprint, extended away from the
camera -- the surface centroid of those faces is biased toward the camera by about half the
target's depth.
"""

from __future__ import annotations

import math
import os
import stat
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from lsg_db import MESHES_DIR, MissionStore, ValidationError, check_mesh_path
from planner.ports import Box, Frame, MeshResult, View

from ..localise import backproject
from ._checks import check_frame, check_mask
from ._errors import FrameError
from ._o3d import o3d

__all__ = ["FOOTPRINTS", "MIN_MESH_VERTICES", "Open3DLocaliser", "TargetBox", "TargetMesher",
           "integrate_tsdf", "localise_target", "write_mesh"]

#: An inspected target's mesh has at least this many vertices, or none is written.
MIN_MESH_VERTICES = 1000

FOOTPRINTS: dict[str, tuple[float, float]] = {
    "car": (4.4, 1.8),
    "truck": (5.55, 1.97),
    "house": (9.0, 7.5),
}
"""Typical (length, width) of a target class in metres (the simulator's size ranges' middles)."""


@dataclass(frozen=True, eq=False)
class TargetBox:
    """An upright box around a target.

    Attributes
    ----------
    centre
        Box centre, world frame.
    extent
        Sizes along the box's axes (x', y', z), metres.
    yaw
        Rotation of the box about z, radians.
    points, inliers
        Points back-projected; points kept (outliers and other clusters removed).
    completed
        Whether the class footprint extended the box beyond what was seen.
    spread
        RMS distance of the kept points from their mean, metres.
    """

    centre: NDArray[np.float64]
    extent: NDArray[np.float64]
    yaw: float
    points: int
    inliers: int
    completed: bool
    spread: float = 0.0

    def box(self) -> Box:
        """The box as the mission loop's :class:`planner.ports.Box`."""
        return Box(self.centre, self.extent, self.yaw, self.points, self.inliers, self.spread)

    def obb(self) -> o3d.geometry.OrientedBoundingBox:
        """The box as an Open3D oriented bounding box."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return o3d.geometry.OrientedBoundingBox(self.centre, rot, self.extent)


def _cloud(views: Sequence[tuple[NDArray[np.bool_], Frame]]) -> tuple[NDArray[np.float64],
                                                                      NDArray[np.float64]]:
    pts, eyes = [], []
    for i, (mask, frame) in enumerate(views):
        check_frame(frame)
        check_mask(mask, frame, what=f"mask of view {i}")
        pts.append(backproject(frame.depth, frame.intrinsics, frame.camera_pose, mask))
        eyes.append(np.asarray(frame.camera_pose[:3], dtype=np.float64))
    return np.concatenate(pts), np.mean(eyes, axis=0)


def _complete(centre: NDArray[np.float64], axes: NDArray[np.float64], ext: NDArray[np.float64],
              eye: NDArray[np.float64], footprint: tuple[float, float]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    """Grow the 2-D box to the footprint, away from the camera on axes it looks along."""
    view = centre - eye[:2]
    view /= max(float(np.linalg.norm(view)), 1e-9)
    along = np.abs(axes @ view)  # |cos| of each axis with the view direction
    best: tuple[float, NDArray[np.float64]] | None = None
    for dims in (np.array(footprint), np.array(footprint[::-1])):
        grow = np.maximum(dims - ext, 0.0)
        over = np.maximum(ext - dims, 0.0).sum()
        # growing an axis seen face-on (perpendicular to the view) is implausible
        cost = 10.0 * over + float(grow @ (1.0 - along)) * 3.0 + float(grow @ along)
        if best is None or cost < best[0]:
            best = (cost, dims)
    assert best is not None
    dims = best[1]
    new_ext = np.maximum(ext, dims)
    grow = new_ext - ext
    shift = np.zeros(2)
    for i in range(2):
        if along[i] > 0.3:
            shift += np.sign(float(axes[i] @ view)) * axes[i] * grow[i] / 2.0
    return centre + shift, new_ext, bool(grow.max() > 1e-6)


class _Clock:
    def __init__(self, out: dict[str, float] | None) -> None:
        self.out, self.t = out, time.perf_counter()

    def lap(self, name: str) -> None:
        if self.out is not None:
            now = time.perf_counter()
            self.out[name] = self.out.get(name, 0.0) + now - self.t
            self.t = now


def localise_target(
    views: Sequence[tuple[NDArray[np.bool_], Frame]],
    *,
    cls: str | None = None,
    voxel: float = 0.04,
    nb_neighbors: int = 16,
    std_ratio: float = 2.0,
    eps: float = 0.35,
    min_points: int = 10,
    ground_z: float | None = 0.0,
    ground_margin: float = 0.08,
    complete: bool = True,
    timings: dict[str, float] | None = None,
) -> TargetBox | None:
    """Centre and extent of a target from its masks in one or more frames.

    Parameters
    ----------
    views
        ``(mask, frame)`` pairs: an HxW bool mask of the target in each frame.
    cls
        Target class; with ``complete``, a footprint from :data:`FOOTPRINTS` completes the
        unseen side.
    voxel
        Voxel size of the down-sampling before the outlier tests, metres.
    nb_neighbors, std_ratio
        Statistical outlier removal: drop points whose mean distance to their neighbours is
        more than ``std_ratio`` standard deviations above the average.
    eps, min_points
        DBSCAN radius (metres) and core size; the largest cluster is kept.
    ground_z, ground_margin
        Points below ``ground_z + ground_margin`` are ground returns (a mask bleeding onto
        the road) and are dropped; ``None`` keeps them.
    timings
        If given, receives the seconds of each step (``backproject``, ``downsample``,
        ``outliers``, ``dbscan``, ``box``).

    Returns
    -------
    TargetBox or None
        ``None`` when fewer than ``min_points`` points survive.

    Raises
    ------
    FrameError
        If a frame is malformed (NaN depth, wrong dtype) or a mask is empty or of the wrong
        shape.
    """
    if not views:
        raise FrameError("localise_target needs at least one (mask, frame) view", field="views")
    clock = _Clock(timings)
    pts, eye = _cloud(views)
    n_all = len(pts)
    if ground_z is not None:
        pts = pts[pts[:, 2] > ground_z + ground_margin]
    clock.lap("backproject")
    if len(pts) < min_points:
        return None
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if voxel > 0:
        pcd = pcd.voxel_down_sample(voxel)
    clock.lap("downsample")
    if len(pcd.points) > nb_neighbors:
        pcd, _ = pcd.remove_statistical_outlier(nb_neighbors=nb_neighbors, std_ratio=std_ratio)
    clock.lap("outliers")
    if len(pcd.points) < min_points:
        return None
    labels = np.asarray(pcd.cluster_dbscan(eps=eps, min_points=min_points))
    clock.lap("dbscan")
    if labels.size == 0 or labels.max() < 0:
        return None
    keep = labels == np.bincount(labels[labels >= 0]).argmax()
    p = np.asarray(pcd.points)[keep]
    (cx, cy), (w, h), angle = cv2.minAreaRect(p[:, :2].astype(np.float32))
    yaw = math.radians(angle)
    axes = np.array([[math.cos(yaw), math.sin(yaw)], [-math.sin(yaw), math.cos(yaw)]])
    centre2 = np.array([cx, cy], dtype=np.float64)
    ext2 = np.array([w, h], dtype=np.float64)
    done = False
    if complete and cls in FOOTPRINTS:
        centre2, ext2, done = _complete(centre2, axes, ext2, eye, FOOTPRINTS[cls])
    zlo, zhi = float(p[:, 2].min()), float(p[:, 2].max())
    centre = np.array([centre2[0], centre2[1], (zlo + zhi) / 2.0])
    extent = np.array([ext2[0], ext2[1], zhi - zlo])
    spread = float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1))))
    clock.lap("box")
    return TargetBox(centre, extent, yaw, n_all, int(keep.sum()), done, spread)


PARTIAL = 0.8
"""Several views whose box is shorter than this share of the class footprint's length saw the
target only part way round; :class:`Open3DLocaliser` completes their box too."""


class Open3DLocaliser:
    """The mission's :class:`planner.ports.Localiser` with Open3D (:func:`localise_target`).

    One view (a detection while exploring) is completed with the class footprint; several
    views (an inspection's ring) are fused as seen (``complete_views``: the most views that
    always get the footprint completion), unless their box is shorter than :data:`PARTIAL`
    of the footprint's length (an inspection that went part way round).

    Parameters
    ----------
    complete_views
        Views up to this many are completed with the class footprint.
    options
        Keyword options of :func:`localise_target` (``voxel``, ``eps``, ...); the voxel is
        0.08 m unless given (DBSCAN of a view ten times faster than at 0.04 m, the same
        error in ``bench/localisation.py``).
    """

    def __init__(self, *, complete_views: int = 1, **options: float) -> None:
        self.complete_views = int(complete_views)
        self.options = {"voxel": 0.08, **options}

    def localise(self, views: Sequence[View], *, cls: str | None = None) -> Box | None:
        """The target's box from ``views``.

        Raises
        ------
        FrameError
            A frame or mask is malformed (shape, dtype, NaN depth, empty mask).
        """
        single = len(views) <= self.complete_views
        found = localise_target(views, cls=cls, complete=single,
                                **self.options)  # type: ignore[arg-type]
        if found is not None and not single and cls in FOOTPRINTS and \
                float(found.extent[:2].max()) < PARTIAL * max(FOOTPRINTS[cls]):
            # the views went part way round (an inspection cut short): complete the unseen
            # side away from where they were taken
            found = localise_target(views, cls=cls, complete=True,
                                    **self.options)  # type: ignore[arg-type]
        return None if found is None else found.box()


def _extrinsic(pose: NDArray[np.float64]) -> NDArray[np.float64]:
    x, y, z, w = (float(v) for v in pose[3:7])
    rot = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    ext = np.eye(4)
    ext[:3, :3] = rot.T
    ext[:3, 3] = -rot.T @ pose[:3]
    return ext


def integrate_tsdf(
    views: Sequence[tuple[NDArray[np.bool_] | None, Frame]],
    *,
    voxel: float = 0.04,
    trunc: float = 0.16,
    depth_max: float = 15.0,
) -> o3d.geometry.TriangleMesh:
    """A triangle mesh fused from RGB-D frames (Open3D's scalable TSDF volume).

    Parameters
    ----------
    views
        ``(mask, frame)`` pairs; with a mask only its pixels' depth is fused (the target
        alone), ``None`` fuses the whole frame.
    voxel, trunc
        Voxel size and truncation distance, metres.
    depth_max
        Depth beyond this is ignored, metres.

    Raises
    ------
    FrameError
        If a frame or mask is malformed or no views are given.
    """
    if not views:
        raise FrameError("integrate_tsdf needs at least one view", field="views")
    vol = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=voxel, sdf_trunc=trunc,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8)
    for i, (mask, frame) in enumerate(views):
        check_frame(frame)
        depth = np.array(frame.depth, dtype=np.float32)
        if mask is not None:
            depth[~check_mask(mask, frame, what=f"mask of view {i}")] = 0.0
        k = frame.intrinsics
        intr = o3d.camera.PinholeCameraIntrinsic(k.width, k.height, k.fx, k.fy, k.cx, k.cy)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(frame.rgb)), o3d.geometry.Image(depth),
            depth_scale=1.0, depth_trunc=depth_max, convert_rgb_to_intensity=False)
        vol.integrate(rgbd, intr, _extrinsic(np.asarray(frame.camera_pose)))
    mesh = vol.extract_triangle_mesh()
    mesh.compute_vertex_normals()
    return mesh


def write_mesh(mesh: o3d.geometry.TriangleMesh, path: Path | str, *,
               min_vertices: int = 1) -> Path:
    """Write a mesh as binary ``.ply`` (parent folders created).

    Raises
    ------
    FrameError
        If the mesh has fewer than ``min_vertices`` vertices (nothing is written).
    """
    n = len(mesh.vertices)
    if n < min_vertices:
        raise FrameError(f"mesh has {n} vertices, fewer than {min_vertices}; not written to "
                         f"{path}", field="mesh")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not o3d.io.write_triangle_mesh(str(p), mesh, write_ascii=False):
        raise OSError(f"Open3D could not write {p}")
    return p



class TargetMesher:
    """The mission's :class:`planner.ports.Mesher`: a TSDF mesh of a target's masked views,
    written to ``meshes/<target>.ply`` in the mission, then named in the target's ``mesh``.

    The file is written first (to a temporary name, then renamed), the node names it after:
    a crash in between leaves an unnamed file, which
    :func:`planner.mission.sweep_meshes` removes on resume; a node never names a file that was
    not written. ``meshes/`` is never written through a symbolic link.

    Parameters
    ----------
    store
        The mission, open for writing.
    min_vertices
        Fewer vertices than this: no file, no name (the result says why).
    options
        Keyword options of :func:`integrate_tsdf` (``voxel``, ``trunc``, ``depth_max``).
    """

    def __init__(self, store: MissionStore, *, min_vertices: int = MIN_MESH_VERTICES,
                 **options: float) -> None:
        self.store = store
        self.min_vertices = int(min_vertices)
        self.options = dict(options)

    def mesh(self, target: str, views: Sequence[View]) -> MeshResult:
        """Fuse, write and name the mesh of ``target``.

        Raises
        ------
        FrameError
            A frame or mask is malformed, or ``views`` is empty; nothing is written.
        lsg_db.ValidationError
            The mesh path would leave the mission's ``meshes/`` (a hostile target id) or
            ``meshes/`` is a symbolic link; nothing is written.
        """
        rel = check_mesh_path(f"{MESHES_DIR}/{target}.ply", record=target)
        folder = self.store.path / MESHES_DIR
        fused = integrate_tsdf(views, **self.options)
        n = len(fused.vertices)
        if n < self.min_vertices:
            return MeshResult(None, n, f"the fused mesh has {n} vertices, fewer than "
                                       f"{self.min_vertices}: not written")
        _refuse_link(folder)
        folder.mkdir(exist_ok=True)
        _refuse_link(folder)
        path = self.store.path / rel
        tmp = path.with_name(f".{path.stem}.tmp.ply")
        write_mesh(fused, tmp, min_vertices=self.min_vertices)
        os.replace(tmp, path)
        # named in a frame at the latest view's time, or the mission's latest change if later
        t = max(self.store.t_last, *(frame.time for _, frame in views))
        with self.store.transaction(t=t) as tx:
            tx.set_mesh(target, rel)
        return MeshResult(rel, n)


def _refuse_link(path: Path) -> None:
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if stat.S_ISLNK(mode) or not stat.S_ISDIR(mode):
        raise ValidationError(f"{path} is a symbolic link or not a directory; meshes are never "
                              "written through links", field="mesh")
