"""Labelled frames rendered from the simulator, from viewpoints like a mission's.

A scene is a scenario at a seed. Its views are a survey (the robot turning on the spot at a
few places) and, for every target, an inspection ring (close, all around, at a few heights)
and an exploration ring (far). Every scene gets its own random lighting and paint, so a
model does not learn one sun or one car colour.

Frames are stored as ``.npz`` shards at the model's input size plus a ``dataset.json``
manifest; nothing here needs torch.
"""

from __future__ import annotations

import colorsys
import json
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lsg_db import ValidationError
from sim import BodyKind, CameraModel, PartClass, Scenario, World, look_at, scenario

from ._classes import SIM_CLASSES, ClassSet

__all__ = [
    "DATASET_FORMAT",
    "LabelledFrame",
    "Lighting",
    "downsample",
    "label_maps",
    "load_dataset",
    "mission_views",
    "parse_seeds",
    "render_labelled",
    "repaint",
    "ring_poses",
    "scene_frames",
    "write_dataset",
]

DATASET_FORMAT = "lsg-perception-dataset/1"
SKY = (186, 212, 235)
_PAINTED = frozenset({
    PartClass.BODY, PartClass.HOOD, PartClass.TRUNK, PartClass.TAILGATE, PartClass.BED,
    PartClass.FRONT_LEFT_DOOR, PartClass.FRONT_RIGHT_DOOR, PartClass.REAR_LEFT_DOOR,
    PartClass.REAR_RIGHT_DOOR,
})


@dataclass(frozen=True)
class Lighting:
    """TinyRenderer light of one scene."""

    direction: tuple[float, float, float] = (0.45, 0.3, 1.0)
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05
    shadow: bool = False

    @classmethod
    def random(cls, rng: np.random.Generator) -> Lighting:
        """A sun somewhere above the horizon, slightly tinted, sometimes with shadows."""
        az = float(rng.uniform(0.0, 2.0 * math.pi))
        el = float(rng.uniform(0.25, 1.45))
        d = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        tint = rng.uniform(0.85, 1.0, size=3)
        return cls(d, (float(tint[0]), float(tint[1]), float(tint[2])),
                   float(rng.uniform(0.45, 0.8)), float(rng.uniform(0.2, 0.55)),
                   float(rng.uniform(0.0, 0.25)), bool(rng.random() < 0.15))


@dataclass(frozen=True, eq=False)
class LabelledFrame:
    """One rendered frame with its per-pixel labels.

    Attributes
    ----------
    rgb, depth
        HxWx3 uint8 and HxW float32 metres (0: no return).
    target, part
        HxW uint8 labels of :data:`SIM_CLASSES` (0: background).
    pose
        Camera optical frame in the world.
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    target: NDArray[np.uint8]
    part: NDArray[np.uint8]
    pose: NDArray[np.float64]


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"A-B"`` (inclusive), ``"A,B,C"`` or a mix (``"1-4,9"``).

    Raises
    ------
    ValidationError
        If the text is not such a list or is empty.
    """
    out: list[int] = []
    try:
        for chunk in text.split(","):
            chunk = chunk.strip()
            if not chunk:
                continue
            a, sep, b = chunk.partition("-")
            lo, hi = int(a), int(b) if sep else int(a)
            if hi < lo:
                raise ValueError(chunk)
            out.extend(range(lo, hi + 1))
    except ValueError:
        raise ValidationError(f"seeds must look like 1-20 or 1,2,5, got {text!r}",
                              field="seeds") from None
    if not out:
        raise ValidationError(f"no seeds in {text!r}", field="seeds")
    return out


def repaint(world: World, rng: np.random.Generator) -> None:
    """Give every car and truck a random paint and every house random walls."""
    pb, cid = world.pb, world.client
    for body in world.target_bodies():
        info = world.body(body)
        h, s, v = float(rng.uniform()), float(rng.uniform(0, 0.9)), float(rng.uniform(0.1, 0.95))
        paint = np.array(colorsys.hsv_to_rgb(h, s, v))
        shapes = {int(d[1]): d[7] for d in pb.getVisualShapeData(body, physicsClientId=cid)}
        base = np.asarray(shapes.get(-1, (0.5, 0.5, 0.5, 1.0))[:3], dtype=np.float64)
        base_lum = max(float(base.mean()), 1e-3)
        for i, cls in enumerate(info.part_classes):
            link = i - 1
            if cls in _PAINTED or (cls is PartClass.WALL and rng.random() < 0.8):
                orig = np.asarray(shapes.get(link, (*base, 1.0))[:3], dtype=np.float64)
                shade = float(orig.mean()) / base_lum if cls in _PAINTED else 1.0
                rgb = np.clip(paint * shade, 0.0, 1.0)
                pb.changeVisualShape(body, link, rgbaColor=[*rgb.tolist(), 1.0],
                                     physicsClientId=cid)


def label_maps(world: World, obj: NDArray[np.int32], link: NDArray[np.int32],
               classes: ClassSet = SIM_CLASSES) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Target and part label images from the renderer's body and link ids."""
    target = np.zeros(obj.shape, dtype=np.uint8)
    part = np.zeros(obj.shape, dtype=np.uint8)
    for body in np.unique(obj).tolist():
        if body < 0:
            continue
        info = world.body(body)
        if info.kind is not BodyKind.TARGET or info.target_cls is None:
            continue
        on = obj == body
        target[on] = classes.target_label(info.target_cls.value)
        lut = np.array([classes.part_label(c.value) for c in info.part_classes], dtype=np.uint8)
        li = np.clip(link[on] + 1, 0, len(lut) - 1)
        part[on] = lut[li]
    return target, part


def render_labelled(world: World, camera: CameraModel, pose: NDArray[np.float64],
                    lighting: Lighting) -> LabelledFrame:
    """Render one frame (TinyRenderer) under ``lighting`` with its labels."""
    pb = world.pb
    _, _, rgba, dbuf, seg = pb.getCameraImage(
        camera.width, camera.height,
        viewMatrix=camera.view_matrix(pose), projectionMatrix=camera.projection_matrix(),
        renderer=pb.ER_TINY_RENDERER, flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        shadow=1 if lighting.shadow else 0, lightDirection=list(lighting.direction),
        lightColor=list(lighting.colour), lightAmbientCoeff=lighting.ambient,
        lightDiffuseCoeff=lighting.diffuse, lightSpecularCoeff=lighting.specular,
        physicsClientId=world.client,
    )
    h, w = camera.height, camera.width
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
    d = np.asarray(dbuf, dtype=np.float64).reshape(h, w)
    n, f = camera.near, camera.far
    z = f * n / (f - (f - n) * d)
    obj, link = World.decode_segmentation(np.asarray(seg).reshape(h, w))
    depth = np.where((obj < 0) | (z >= f * 0.999), 0.0, z).astype(np.float32)
    rgb[obj < 0] = SKY
    target, part = label_maps(world, obj, link)
    return LabelledFrame(rgb, depth, target, part, np.asarray(pose, dtype=np.float64))


def _free(world: World, eye: NDArray[np.float64], margin: float = 0.3) -> bool:
    lo, hi = eye - margin, eye + margin
    for b in world.overlapping(lo.tolist(), hi.tolist()):
        if world.body(b).kind not in (BodyKind.GROUND, BodyKind.ROAD):
            return False
    return True


def mission_views(sc: Scenario, world: World, rng: np.random.Generator, *,
                  survey: int = 16, ring: int = 10, far: int = 4) -> list[NDArray[np.float64]]:
    """Camera poses like a mission's: survey turns, inspection and exploration rings.

    Parameters
    ----------
    survey
        Views of the turn on the spot at the start and at one random place.
    ring
        Close views around each target (1.5-5 m from its box, heights 0.5 m to above it).
    far
        Exploration views of each target from 7-18 m.
    """
    poses: list[NDArray[np.float64]] = []
    sx, sy, _ = sc.start_xy_yaw
    half = sc.extent / 2.0
    places = [(sx, sy), tuple(rng.uniform(-half * 0.8, half * 0.8, size=2))]
    for px, py in places:
        for k in range(survey // len(places)):
            yaw = 2.0 * math.pi * k / (survey // len(places)) + float(rng.uniform(-0.2, 0.2))
            eye = np.array([px, py, float(rng.choice([0.7, 0.7, rng.uniform(1.0, 4.0)]))])
            tgt = eye + np.array([math.cos(yaw), math.sin(yaw), float(rng.uniform(-0.25, 0.05))])
            if _free(world, eye):
                poses.append(look_at(eye, tgt))
    for t in sc.ground_truth():
        lo, hi = np.asarray(t.aabb_min), np.asarray(t.aabb_max)
        centre = (lo + hi) / 2.0
        radius = float(np.linalg.norm((hi - lo)[:2])) / 2.0
        height = float(hi[2])
        for k in range(ring + far):
            close = k < ring
            bearing = float(rng.uniform(0.0, 2.0 * math.pi))
            dist = radius + float(rng.uniform(1.5, 5.0) if close else rng.uniform(7.0, 18.0))
            z = 0.7 if rng.random() < 0.4 else float(rng.uniform(0.5, height + 2.0))
            eye = np.array([centre[0] + dist * math.cos(bearing),
                            centre[1] + dist * math.sin(bearing), z])
            aim = centre + np.append(rng.uniform(-0.3, 0.3, size=2) * (hi - lo)[:2],
                                     float(rng.uniform(-0.3, 0.2)) * height)
            if _free(world, eye):
                poses.append(look_at(eye, aim))
    return poses


def scene_frames(name: str, seed: int, *, width: int = 320, height: int = 240,
                 survey: int = 16, ring: int = 10, far: int = 4, randomise: bool = True,
                 frames: int | None = None) -> Iterator[LabelledFrame]:
    """Render the mission-like views of a scene (at the camera's resolution).

    ``frames`` renders only that many views, spread evenly over them (``None``: all).
    """
    sc = scenario(name, seed=seed)
    rng = np.random.default_rng([seed, 7177])
    camera = CameraModel.d455(width, height)
    with World(sc) as world:
        if randomise:
            repaint(world, rng)
        light = Lighting.random(rng) if randomise else Lighting()
        poses = mission_views(sc, world, rng, survey=survey, ring=ring, far=far)
        if frames is not None:
            if frames < 1:
                raise ValidationError(f"frames must be >= 1, got {frames}", field="frames")
            pick = np.unique(np.linspace(0, len(poses) - 1, min(frames, len(poses))).round())
            poses = [poses[int(i)] for i in pick]
        for pose in poses:
            yield render_labelled(world, camera, pose, light)


def downsample(frame: LabelledFrame, size: tuple[int, int]) -> LabelledFrame:
    """The frame at ``size`` (w, h): RGB area-averaged, depth and labels nearest."""
    import cv2

    w, h = size
    if frame.rgb.shape[:2] == (h, w):
        return frame
    nn = cv2.INTER_NEAREST
    return LabelledFrame(
        np.asarray(cv2.resize(frame.rgb, (w, h), interpolation=cv2.INTER_AREA), np.uint8),
        np.asarray(cv2.resize(frame.depth, (w, h), interpolation=nn), np.float32),
        np.asarray(cv2.resize(frame.target, (w, h), interpolation=nn), np.uint8),
        np.asarray(cv2.resize(frame.part, (w, h), interpolation=nn), np.uint8),
        frame.pose,
    )


def write_dataset(out: Path, name: str, seeds: Sequence[int], *,
                  size: tuple[int, int] = (160, 120),
                  progress: Callable[[int, int, str], None] | None = None) -> dict[str, Any]:
    """Render ``name`` at every seed into ``out`` (one shard a seed) and write the manifest.

    Returns
    -------
    dict
        The manifest (also in ``out/dataset.json``).

    Raises
    ------
    ValidationError
        If ``out`` holds a dataset of another format or class set.
    """
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / "dataset.json"
    manifest: dict[str, Any] = {"format": DATASET_FORMAT, "size": list(size),
                                "targets": list(SIM_CLASSES.targets),
                                "parts": list(SIM_CLASSES.parts), "shards": []}
    if manifest_path.exists():
        old = json.loads(manifest_path.read_text())
        if (old.get("format") != DATASET_FORMAT or old.get("size") != list(size)
                or old.get("parts") != manifest["parts"]):
            raise ValidationError(f"{out} holds a dataset of another format, size or class "
                                  "set; choose an empty folder", field="out")
        manifest["shards"] = [s for s in old["shards"]
                              if not (s["scenario"] == name and s["seed"] in set(seeds))]
    for i, seed in enumerate(seeds):
        frames = [downsample(f, size) for f in scene_frames(name, seed)]
        shard = f"{name.replace(':', '_')}-{seed}.npz"
        np.savez_compressed(
            out / shard,
            rgb=np.stack([f.rgb for f in frames]),
            depth=np.stack([f.depth for f in frames]).astype(np.float16),
            target=np.stack([f.target for f in frames]),
            part=np.stack([f.part for f in frames]),
        )
        manifest["shards"].append({"file": shard, "scenario": name, "seed": seed,
                                   "frames": len(frames)})
        manifest_path.write_text(json.dumps(manifest, indent=1) + "\n")
        if progress is not None:
            progress(i + 1, len(seeds), f"{name} seed {seed}: {len(frames)} frames")
    return manifest


def load_dataset(root: Path) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    """Read a dataset written by :func:`write_dataset` (all shards concatenated).

    Raises
    ------
    ValidationError
        If ``root`` has no manifest, another format or class set, or a missing shard.
    """
    path = root / "dataset.json"
    if not path.is_file():
        raise ValidationError(f"{root} is not a perception dataset (no dataset.json); make "
                              "one with `lsg perception dataset`", field="data")
    manifest = json.loads(path.read_text())
    if manifest.get("format") != DATASET_FORMAT:
        raise ValidationError(f"{path}: format {manifest.get('format')!r}, expected "
                              f"{DATASET_FORMAT!r}", field="data")
    if (tuple(manifest["targets"]), tuple(manifest["parts"])) != (SIM_CLASSES.targets,
                                                                  SIM_CLASSES.parts):
        raise ValidationError(f"{path}: the dataset's classes differ from the simulator's; "
                              "render it again", field="data")
    arrays: dict[str, list[NDArray[Any]]] = {k: [] for k in ("rgb", "depth", "target", "part")}
    for s in manifest["shards"]:
        f = root / s["file"]
        if not f.is_file():
            raise ValidationError(f"{root}: shard {s['file']} is missing", field="data")
        with np.load(f) as z:
            for k, v in arrays.items():
                v.append(z[k])
    if not arrays["rgb"]:
        raise ValidationError(f"{root}: the dataset has no frames", field="data")
    return manifest, {k: np.concatenate(v) for k, v in arrays.items()}


def ring_poses(truth_lo: Sequence[float], truth_hi: Sequence[float], *, n: int = 8,
               standoff: float = 3.0, height: float = 0.7,
               phase: float = 0.0) -> list[NDArray[np.float64]]:
    """``n`` camera poses on a ring ``standoff`` metres outside a box, facing its centre.

    Like the view poses of an inspection level (or, with a large ``standoff``, of
    exploration views); ``phase`` turns the ring, radians.
    """
    lo, hi = np.asarray(truth_lo, dtype=np.float64), np.asarray(truth_hi, dtype=np.float64)
    centre = (lo + hi) / 2.0
    radius = float(np.linalg.norm((hi - lo)[:2])) / 2.0 + standoff
    out = []
    for k in range(n):
        a = phase + 2.0 * math.pi * k / n
        eye = np.array([centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a),
                        height])
        out.append(look_at(eye, np.array([centre[0], centre[1], min(height, centre[2])])))
    return out
