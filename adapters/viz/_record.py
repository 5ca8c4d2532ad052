"""A mission as a Rerun recording (``.rrd``), on the mission's own timeline.

Entities (all under ``lsg/``):

- ``lsg/<layer>/nodes`` (Points3D, labelled) and ``lsg/<layer>/edges`` (LineStrips3D) for the
  Target, Level, Pose and Feature layers: every local graph of the layer with its parent copy,
  as the paper's figure draws them, each layer ``layer_gap`` metres beneath the one above, so
  a nested graph hangs under its parent node. Logged at every time the graph changed.
- ``lsg/robot/trajectory`` (LineStrips3D): the robot's path so far.
- ``lsg/robot/camera`` (Transform3D + Pinhole: the camera frustum) at every view pose, and
  ``lsg/robot/camera/rgb`` (Image): that pose's RGB image.
- ``lsg/world/obstacles`` (Boxes3D, static): the scenario's buildings for simulated missions.

Needs the ``viz`` extra (``rerun-sdk``, pinned), imported on first use.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from lsg_db import Layer, MissingExtraError, MissionStore, ValidationError

__all__ = ["ENTITY_ROOT", "RERUN_VERSION", "Recording", "check_recording_path", "layer_entity",
           "record_mission"]

#: The rerun-sdk version this module is written and tested against (the read API changed
#: within 0.3x-0.4x).
RERUN_VERSION = "0.46.1"
ENTITY_ROOT = "lsg"
TIMELINE = "mission"
_COLOURS = {Layer.TARGET: (230, 80, 60), Layer.LEVEL: (240, 170, 40),
            Layer.POSE: (60, 130, 230), Layer.FEATURE: (150, 80, 200)}


def layer_entity(layer: Layer) -> str:
    """The entity path of a layer (``lsg/pose``); its nodes and edges are children of it."""
    return f"{ENTITY_ROOT}/{layer.value}"


@dataclass(frozen=True, slots=True)
class Recording:
    """What :func:`record_mission` wrote: the file, the times logged, and per layer the
    node and edge counts at the last time."""

    path: Path
    times: int
    nodes: dict[Layer, int]
    edges: dict[Layer, int]
    images: int


def _rerun() -> Any:
    try:
        import rerun
    except ImportError as exc:
        raise MissingExtraError(
            f"Rerun recordings need rerun-sdk: pip install 'lsg-db[viz]' "
            f"(rerun-sdk=={RERUN_VERSION})") from exc
    return rerun


def _graphs(view: Any, layer: Layer) -> list[Any]:
    if layer is Layer.TARGET:
        return [view.local_graph(Layer.TARGET)]
    _, _, parents = view.nodes(layer)
    return [view.local_graph(layer, p) for p in dict.fromkeys(parents) if p is not None]


def _layer_geometry(view: Any, layer: Layer, gap: float) -> tuple[np.ndarray, list[str],
                                                                  list[np.ndarray]]:
    points: list[np.ndarray] = []
    labels: list[str] = []
    strips: list[np.ndarray] = []
    offset = np.array([0.0, 0.0, -gap * list(Layer).index(layer)])
    for g in _graphs(view, layer):
        pos = np.asarray(g.positions, dtype=np.float64) + offset
        points.append(pos)
        labels.extend(g.labels)
        strips.extend(pos[[i, j]] for i, j in np.asarray(g.edge_index).reshape(-1, 2))
    xyz = np.concatenate(points) if points else np.empty((0, 3))
    return xyz, labels, strips


def check_recording_path(path: str | os.PathLike[str]) -> Path:
    """Check where a recording will go before a long run writes it (``--rerun FILE.rrd``):
    a ``.rrd`` name in an existing directory, and rerun-sdk installed. Returns the path;
    raises ValidationError or MissingExtraError."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValidationError(f"a Rerun recording's file name ends in .rrd, not {path.name!r}")
    if not path.parent.is_dir():
        raise ValidationError(
            f"cannot write {path}: the directory {path.parent} does not exist")
    if path.is_dir():
        raise ValidationError(f"cannot write {path}: it is a directory")
    _rerun()
    return path


def record_mission(store: MissionStore, path: str | os.PathLike[str], *,
                   layer_gap: float = 4.0, images: bool = True,
                   intrinsics: tuple[float, int, int] = (320.0, 640, 480)) -> Recording:
    """Write a mission's LSG, trajectory, camera frustums and view-pose images to ``path``.

    Parameters
    ----------
    layer_gap
        Metres between two layers' drawings (lower layers beneath).
    images
        Log each view pose's RGB image (where the mission has the file).
    intrinsics
        (focal length px, width, height) of the frustums drawn at view poses without an
        image; with one, the frustum takes the image's size and the focal length scales.

    Raises
    ------
    ValidationError
        ``path`` does not end in ``.rrd`` or its directory does not exist.
    MissingExtraError
        rerun-sdk is not installed.
    """
    from adapters.analysis import scenario_of, trajectory

    out = check_recording_path(path)
    rr = _rerun()
    rec = rr.RecordingStream(f"lsg-db-{store.mission_id}", recording_id=store.mission_id)
    tmp = out.with_name(out.name + ".tmp")
    rec.save(str(tmp))
    try:
        world = scenario_of(store)
        if world is not None and world.obstacles:
            rec.log(f"{ENTITY_ROOT}/world/obstacles", rr.Boxes3D(
                centers=[o.position for o in world.obstacles],
                half_sizes=[o.half_extents for o in world.obstacles],
                rotation_axis_angles=[rr.RotationAxisAngle(axis=(0, 0, 1), radians=o.yaw)
                                      for o in world.obstacles],
                labels=[o.name for o in world.obstacles], colors=(160, 160, 160)),
                static=True)
        times = np.unique(store.timeline().column("t").to_numpy())
        nodes: dict[Layer, int] = {layer: 0 for layer in Layer}
        edges: dict[Layer, int] = {layer: 0 for layer in Layer}
        for t in times:
            rec.set_time(TIMELINE, duration=float(t))
            view = store.at(float(t))
            for layer in Layer:
                xyz, labels, strips = _layer_geometry(view, layer, layer_gap)
                rec.log(f"{layer_entity(layer)}/nodes",
                        rr.Points3D(xyz, labels=labels, colors=_COLOURS[layer], radii=0.15))
                rec.log(f"{layer_entity(layer)}/edges",
                        rr.LineStrips3D(strips, colors=_COLOURS[layer], radii=0.03))
                nodes[layer], edges[layer] = len(xyz), len(strips)
        path_ = trajectory(store)
        image_files = {r["id"]: r["image"] for r in store.query(
            "MATCH (p:Pose) WHERE p.image IS NOT NULL RETURN p.id AS id, p.image AS image"
        ).to_pylist()}
        f, w, h = intrinsics
        n_images = 0
        for i, t in enumerate(path_.t):
            rec.set_time(TIMELINE, duration=float(t))
            rec.log(f"{ENTITY_ROOT}/robot/trajectory",
                    rr.LineStrips3D([path_.positions[: i + 1]], colors=(20, 20, 20), radii=0.05))
            pose_id = path_.view_pose[i]
            if pose_id is None:
                continue
            x, y, z, qx, qy, qz, qw = path_.poses[i]
            rel = image_files.get(pose_id)
            rgb = None
            if images and rel and (store.path / rel).is_file():
                with Image.open(store.path / rel) as im:
                    rgb = np.asarray(im.convert("RGB"))
            # the frustum has the image's own size (focal length scaled to it)
            width, height = (rgb.shape[1], rgb.shape[0]) if rgb is not None else (w, h)
            rec.log(f"{ENTITY_ROOT}/robot/camera", rr.Transform3D(
                translation=(x, y, z), quaternion=rr.Quaternion(xyzw=(qx, qy, qz, qw))))
            rec.log(f"{ENTITY_ROOT}/robot/camera", rr.Pinhole(
                focal_length=f * width / w, width=width, height=height,
                camera_xyz=rr.ViewCoordinates.FLU, image_plane_distance=0.5))
            if rgb is not None:
                rec.log(f"{ENTITY_ROOT}/robot/camera/rgb", rr.Image(rgb))
                n_images += 1
        rec.flush()
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    rec.disconnect()
    os.replace(tmp, out)
    return Recording(out, len(times), nodes, edges, n_images)
