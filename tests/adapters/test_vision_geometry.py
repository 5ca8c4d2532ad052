"""Open3D geometry: target boxes from masked depth and TSDF meshes, against the sim's truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("open3d", reason="needs the vision extra: pip install 'lsg-db[vision]'")
pytest.importorskip("cv2", reason="needs the vision extra: pip install 'lsg-db[vision]'")

import open3d as o3d

import sim
from adapters.localise import localise
from adapters.vision import FrameError, integrate_tsdf, localise_target, ring_poses, write_mesh
from planner.ports import Frame, Intrinsics

CAM = sim.CameraModel.d455(320, 240)
INTR = Intrinsics(CAM.fx, CAM.fy, CAM.cx, CAM.cy, 320, 240)


@pytest.fixture(scope="module")
def ring() -> tuple[sim.TargetTruth, list[tuple[np.ndarray, Frame, np.ndarray]]]:
    """A car in the showroom and 10 inspection views of it: (target mask, frame, object ids)."""
    with sim.World(sim.showroom("car", seed=5)) as world:
        truth = world.truth[0]
        body = world.body_id(truth.label)
        views = []
        for pose in ring_poses(truth.aabb_min, truth.aabb_max, n=10, standoff=2.5):
            img = CAM.render(world, pose)
            views.append((np.asarray(img.object_ids == body),
                          Frame(img.rgb, img.depth, INTR, img.pose, 0.0),
                          np.asarray(img.object_ids)))
    return truth, views


def _centre(truth: sim.TargetTruth) -> np.ndarray:
    return (np.asarray(truth.aabb_min) + np.asarray(truth.aabb_max)) / 2.0


def test_fused_ring_box_matches_the_truth(ring: tuple) -> None:
    truth, views = ring
    box = localise_target([(m, f) for m, f, _ in views], complete=False)
    assert box is not None and not box.completed
    assert np.linalg.norm(box.centre[:2] - _centre(truth)[:2]) < 0.15
    size = np.asarray(truth.aabb_max) - np.asarray(truth.aabb_min)
    got = sorted(box.extent[:2])
    assert np.allclose(got, sorted(size[:2]), atol=0.25), (got, size)
    assert abs(box.extent[2] - size[2]) < 0.25


def test_single_view_box_beats_the_surface_centroid(ring: tuple) -> None:
    truth, views = ring
    c = _centre(truth)[:2]
    better = 0
    for m, f, _ in views:
        cen = localise(m, f.depth, f.intrinsics, f.camera_pose)
        box = localise_target([(m, f)], cls="car")
        assert cen is not None and box is not None
        e_cen = np.linalg.norm(cen.centre[:2] - c)
        e_box = np.linalg.norm(box.centre[:2] - c)
        assert e_box < 0.8
        better += e_box < e_cen
    assert better >= 8


def test_background_in_the_mask_is_dropped(ring: tuple) -> None:
    """A mask bleeding 5 px onto the ground and the wall behind the car: the car is kept."""
    import cv2

    _, views = ring
    m, f, obj = views[3]
    bleed = cv2.dilate(m.astype(np.uint8), np.ones((11, 11), np.uint8)).astype(bool)
    assert ((bleed & ~m) & (obj >= 0)).sum() > 500  # it does reach other bodies
    box = localise_target([(bleed, f)], cls="car")
    clean = localise_target([(m, f)], cls="car")
    assert box is not None and clean is not None
    assert np.linalg.norm(box.centre[:2] - clean.centre[:2]) < 0.3


def test_tsdf_mesh_lies_in_the_true_box(ring: tuple, tmp_path: Path) -> None:
    truth, views = ring
    mesh = integrate_tsdf([(m, f) for m, f, _ in views])
    v = np.asarray(mesh.vertices)
    assert len(v) >= 1000
    lo, hi = np.asarray(truth.aabb_min) - 0.3, np.asarray(truth.aabb_max) + 0.3
    inside = np.all((v >= lo) & (v <= hi), axis=1).mean()
    assert inside > 0.95, inside
    p = write_mesh(mesh, tmp_path / "meshes" / f"{truth.label}.ply", min_vertices=1000)
    back = o3d.io.read_triangle_mesh(str(p))
    assert len(back.vertices) == len(v) and len(back.triangles) == len(mesh.triangles)


def test_bad_input_is_refused(ring: tuple, tmp_path: Path) -> None:
    _, views = ring
    m, f, _ = views[0]
    with pytest.raises(FrameError, match="empty"):
        localise_target([(np.zeros_like(m), f)])
    with pytest.raises(FrameError, match="mask of view 0 must be a 240x320 bool"):
        localise_target([(m.astype(np.uint8), f)])
    with pytest.raises(FrameError, match="at least one"):
        localise_target([])
    nan = f.depth.copy()
    nan[0, :] = np.nan
    with pytest.raises(FrameError, match="NaN"):
        integrate_tsdf([(m, Frame(f.rgb, nan, INTR, f.camera_pose, 0.0))])
    with pytest.raises(FrameError, match="empty"):
        integrate_tsdf([(np.zeros_like(m), f)])
    empty = o3d.geometry.TriangleMesh()
    with pytest.raises(FrameError, match="0 vertices"):
        write_mesh(empty, tmp_path / "x.ply", min_vertices=1000)
    assert not (tmp_path / "x.ply").exists()
