"""Camera: segmentation decoding, part names, metric depth and back-projection."""

from __future__ import annotations

import numpy as np
import pytest

import sim


def _centre_view(world: sim.World, eye_offset: tuple[float, float, float]) -> sim.CameraImage:
    truth = world.truth_of("car-0")
    centre = np.array([*truth.position[:2], 0.7])
    return sim.CameraModel.d455().render(world, sim.look_at(centre + eye_offset, centre))


def _backproject(img: sim.CameraImage, mask: np.ndarray) -> np.ndarray:
    m = img.model
    v, u = np.nonzero(mask & (img.depth > 0))
    z = img.depth[v, u].astype(np.float64)
    pts = np.stack([(u - m.cx) * z / m.fx, (v - m.cy) * z / m.fy, z], axis=1)
    return pts @ sim.quat_to_matrix(img.pose[3:]).T + img.pose[:3]


def test_decode_segmentation_splits_object_and_link() -> None:
    seg = np.array([[-1, 5, 5 + (1 << 24), 7 + (4 << 24)]], dtype=np.int32)
    obj, link = sim.World.decode_segmentation(seg)
    assert obj.tolist() == [[-1, 5, 5, 7]]
    assert link.tolist() == [[-1, -1, 0, 3]]


def test_each_visible_part_has_its_own_id_and_the_right_name(car_world: sim.World) -> None:
    img = _centre_view(car_world, (3.5, 3.5, 1.2))  # front-left, 5 m away
    body = car_world.body_id("car-0")
    truth = car_world.truth_of("car-0")
    on_car = img.object_ids == body
    links = sorted(set(np.unique(img.link_ids[on_car]).tolist()))
    names = [truth.parts[li + 1].name for li in links]
    assert len(links) >= 10
    assert len(set(names)) == len(names)
    for expected in ("hood", "front-bumper", "front-left-door", "windshield", "front-left-wheel"):
        assert expected in names
    for name in ("rear-right-door", "front-right-door"):  # the far side is hidden
        assert name not in names
    for li in links:
        part = truth.parts[li + 1]
        pts = _backproject(img, on_car & (img.link_ids == li))
        inside = np.all((pts >= np.array(part.aabb_min) - 0.03)
                        & (pts <= np.array(part.aabb_max) + 0.03), axis=1)
        assert inside.mean() > 0.97, f"{part.name}: pixels fall outside its box"


def test_part_centroid_at_5m_lies_in_its_box(car_world: sim.World) -> None:
    truth = car_world.truth_of("car-0")
    door = truth.part("front-left-door")
    target = np.array(door.centre)
    eye = target + np.array([0.0, 5.0, 0.3])
    img = sim.CameraModel.d455().render(car_world, sim.look_at(eye, target))
    body = car_world.body_id("car-0")
    checked = 0
    for part in truth.parts:
        mask = (img.object_ids == body) & (img.link_ids == part.link)
        if mask.sum() < 200:
            continue
        centroid = _backproject(img, mask).mean(axis=0)
        assert part.contains(centroid, tol=0.05), part.name
        checked += 1
    assert checked >= 5


def test_depth_matches_ray_distance(car_world: sim.World) -> None:
    img = _centre_view(car_world, (0.0, 5.0, 0.5))
    m = img.model
    rot = sim.quat_to_matrix(img.pose[3:])
    rng = np.random.default_rng(0)
    vs, us = np.nonzero(img.depth > 0)
    pick = rng.choice(len(vs), size=50, replace=False)
    dirs = np.stack([(us[pick] - m.cx) / m.fx, (vs[pick] - m.cy) / m.fy, np.ones(50)], axis=1)
    ends = img.pose[:3] + (dirs * 100.0) @ rot.T
    hits = car_world.ray_test(img.pose[:3], ends)
    z_ray = ((hits.position - img.pose[:3]) @ rot)[:, 2]
    err = np.abs(z_ray - img.depth[vs[pick], us[pick]])
    assert np.median(err) < 0.01
    assert np.percentile(err, 90) < 0.05  # silhouette pixels may hit a neighbour


def test_sky_has_no_depth_and_no_object(car_world: sim.World) -> None:
    eye = np.array([0.0, 8.0, 1.5])
    cam = sim.CameraModel.d455(width=160, height=120)
    img = cam.render(car_world, sim.look_at(eye, eye + np.array([0.0, 1.0, 0.5])))
    sky = img.object_ids < 0
    assert sky.any()
    assert np.all(img.depth[sky] == 0)
    assert np.all(img.rgb[sky] == sim.SKY_COLOUR)


def test_intrinsics_of_a_d455() -> None:
    cam = sim.CameraModel.d455()
    assert (cam.width, cam.height) == (640, 480)
    assert cam.hfov_deg == pytest.approx(87.0)
    assert cam.cx == pytest.approx(319.5)


def test_off_centre_principal_point_projects_where_intrinsics_say(car_world: sim.World) -> None:
    base = sim.CameraModel.d455(width=320, height=240)
    cam = sim.CameraModel(320, 240, base.fx, base.fy, 140.0, 100.0)
    truth = car_world.truth_of("car-0")
    target = np.array(truth.part("front-left-door").centre)
    pose = sim.look_at(target + np.array([0.0, 5.0, 0.0]), target)
    img = cam.render(car_world, pose)
    # the optical axis passes through the door centre, which must image at (cx, cy)
    body = car_world.body_id("car-0")
    link = truth.part("front-left-door").link
    assert img.object_ids[100, 140] == body
    assert img.link_ids[100, 140] == link


def test_camera_rejects_bad_models() -> None:
    with pytest.raises(sim.SimError, match="near < far"):
        sim.CameraModel(near=5.0, far=1.0)
    with pytest.raises(ValueError, match="field of view"):
        sim.CameraModel.from_hfov(640, 480, 200.0)
