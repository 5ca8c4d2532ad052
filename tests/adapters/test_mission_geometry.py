"""The mission's geometry: Open3D boxes and TSDF meshes through the Localiser and Mesher ports,
checked against the simulator's ground truth (``sim`` truth boxes, ``lsg sim truth``), the
mesh files' crash rules, bad input, and the report of what the mission missed and why."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import sim
from adapters._cli import main
from adapters._cmd_mission import resolve_localiser
from adapters._mission_report import false_positives, findings, score
from lsg_db import EdgeKind, MissionStore, Target, TargetEdge, ValidationError
from planner.mission import CentroidLocaliser, missing_meshes, sweep_meshes
from planner.ports import Frame, Intrinsics

o3d = pytest.importorskip("open3d", reason="needs the vision extra: pip install 'lsg-db[vision]'")
pytest.importorskip("cv2", reason="needs the vision extra: pip install 'lsg-db[vision]'")

from adapters.vision import (  # noqa: E402
    FrameError,
    Open3DLocaliser,
    TargetMesher,
    ring_poses,
)

CAM = sim.CameraModel.d455(320, 240)
INTR = Intrinsics(CAM.fx, CAM.fy, CAM.cx, CAM.cy, 320, 240)


def _lsg(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from adapters._cli import main; "
            "sys.exit(main(sys.argv[1:]))", *args]


def _inside(points: np.ndarray, truth: Any, widen: float) -> np.ndarray:
    """Which points lie in the truth target's oriented box (its pose, yaw and size from the
    scenario), widened by ``widen`` metres on every side."""
    c, s = math.cos(truth.yaw), math.sin(truth.yaw)
    local = points[:, :2] - np.asarray(truth.position[:2])
    along = local @ np.array([c, s])
    across = local @ np.array([-s, c])
    length, width, height = truth.size
    return ((np.abs(along) <= length / 2 + widen) & (np.abs(across) <= width / 2 + widen)
            & (points[:, 2] >= -widen) & (points[:, 2] <= height + widen))


# ----------------------------------------------------------------------------- the ports
@pytest.fixture(scope="module")
def city_views() -> list[tuple[Any, list[tuple[np.ndarray, Frame]]]]:
    """Every small-city target seen from 6 and 10 m (4 views each, renderer masks)."""
    out = []
    with sim.World(sim.scenario("small-city", seed=0)) as world:
        for truth in world.truth:
            body = world.body_id(truth.label)
            views = []
            for d in (6.0, 10.0):
                for pose in ring_poses(truth.aabb_min, truth.aabb_max, n=4, standoff=d,
                                       phase=0.3):
                    img = CAM.render(world, pose)
                    mask = np.asarray(img.object_ids == body)
                    if mask.sum() >= 60:
                        views.append((mask, Frame(img.rgb, img.depth, INTR, img.pose, 0.0)))
            out.append((truth, views))
    return out


def test_open3d_boxes_beat_the_centroid_on_every_small_city_target(
        city_views: list[tuple[Any, list[tuple[np.ndarray, Frame]]]]) -> None:
    o3d_err, cen_err = [], []
    open3d, centroid = Open3DLocaliser(), CentroidLocaliser(surface_offset=1.0)
    for truth, views in city_views:
        centre = (np.asarray(truth.aabb_min) + np.asarray(truth.aabb_max)) / 2.0
        for view in views:
            a = open3d.localise([view], cls=truth.cls.value)
            b = centroid.localise([view], cls=truth.cls.value)
            assert a is not None and b is not None
            o3d_err.append(float(np.linalg.norm(a.centre[:2] - centre[:2])))
            cen_err.append(float(np.linalg.norm(b.centre[:2] - centre[:2])))
    assert len(o3d_err) >= 40
    assert np.median(o3d_err) < 0.6 * np.median(cen_err), (np.median(o3d_err),
                                                           np.median(cen_err))
    assert np.percentile(o3d_err, 90) < 1.0
    # fused views of one target: its centre and its footprint's size
    for truth, views in city_views:
        box = open3d.localise(views, cls=truth.cls.value)
        assert box is not None
        assert math.dist(box.centre[:2], truth.position[:2]) < 0.5, truth.label
        assert sorted(box.extent[:2]) == pytest.approx(sorted(truth.size[:2]), abs=0.6)


def _mission_store(tmp_path: Path, label: str = "car-0") -> MissionStore:
    store = MissionStore.create(tmp_path / "m")
    with store.transaction(t=1.0) as tx:
        tx.add(Target(label, "car", (0.0, 0.0, 0.7), 0.9, 500, (320, 240)))
        tx.add(TargetEdge(store.agent, label, EdgeKind.SYMBOLIC))
    return store


@pytest.fixture(scope="module")
def showroom_ring() -> tuple[Any, list[tuple[np.ndarray, Frame]]]:
    with sim.World(sim.showroom("car", seed=5)) as world:
        truth = world.truth[0]
        body = world.body_id(truth.label)
        views = []
        for pose in ring_poses(truth.aabb_min, truth.aabb_max, n=8, standoff=2.5):
            img = CAM.render(world, pose)
            views.append((np.asarray(img.object_ids == body),
                          Frame(img.rgb, img.depth, INTR, img.pose, 0.0)))
    return truth, views


def test_mesher_writes_then_names_the_mesh(tmp_path: Path, showroom_ring: Any) -> None:
    truth, views = showroom_ring
    with _mission_store(tmp_path) as store:
        result = TargetMesher(store).mesh("car-0", views)
        assert result.path == "meshes/car-0.ply" and result.reason is None
        assert store.node("car-0").properties["mesh"] == "meshes/car-0.ply"
        mesh = o3d.io.read_triangle_mesh(str(store.path / result.path))
        v = np.asarray(mesh.vertices)
        assert len(v) == result.vertices >= 1000
        assert _inside(v, truth, 0.3).mean() > 0.95
        assert missing_meshes(store) == []
        assert sweep_meshes(store) == []  # a named mesh stays
        (store.path / result.path).unlink()
        [(tid, rel, why)] = missing_meshes(store)
        assert (tid, rel) == ("car-0", "meshes/car-0.ply") and "missing" in why


def test_a_crash_between_writing_and_naming_leaves_a_file_the_sweep_removes(
        tmp_path: Path, showroom_ring: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    _, views = showroom_ring
    with _mission_store(tmp_path) as store:
        def crash(*args: Any, **kwargs: Any) -> Any:
            raise KeyboardInterrupt  # the process dies before the node names its mesh

        monkeypatch.setattr(store, "transaction", crash)
        with pytest.raises(KeyboardInterrupt):
            TargetMesher(store).mesh("car-0", views)
        monkeypatch.undo()
        assert (store.path / "meshes" / "car-0.ply").is_file()
        assert store.node("car-0").properties["mesh"] is None
        assert missing_meshes(store) == []  # no node names a missing file
        assert sweep_meshes(store) == ["meshes/car-0.ply"]
        assert list((store.path / "meshes").iterdir()) == []


def test_bad_input_writes_no_mesh(tmp_path: Path, showroom_ring: Any) -> None:
    _, views = showroom_ring
    mask, frame = views[0]
    nan = np.array(frame.depth)
    nan[5, 5] = np.nan
    bad_frames = {
        "NaN": [(mask, Frame(frame.rgb, nan, INTR, frame.camera_pose, 0.0))],
        "empty": [(np.zeros_like(mask), frame)],
        "must be a 240x320 bool": [(mask[:100], frame)],
        "at least one": [],
    }
    with _mission_store(tmp_path) as store:
        mesher = TargetMesher(store)
        for message, bad in bad_frames.items():
            with pytest.raises(FrameError, match=message):
                mesher.mesh("car-0", bad)
            with pytest.raises(FrameError, match=message):
                Open3DLocaliser().localise(bad, cls="car")
        wrong = object.__new__(Frame)  # a frame built around the port's own checks
        for name, value in (("rgb", frame.rgb.astype(np.float32)), ("depth", frame.depth),
                            ("intrinsics", INTR), ("camera_pose", frame.camera_pose),
                            ("time", 0.0)):
            object.__setattr__(wrong, name, value)
        with pytest.raises(FrameError, match="rgb must be HxWx3 uint8"):
            mesher.mesh("car-0", [(mask, wrong)])
        with pytest.raises(ValidationError, match="meshes/"):
            mesher.mesh("../../escape", views)
        assert not (store.path / "meshes").exists() or not any((store.path / "meshes").iterdir())
        assert store.node("car-0").properties["mesh"] is None


def test_explicit_open3d_without_the_extra_is_one_line(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "open3d" else real(name, *a))
    assert resolve_localiser("auto") == "centroid"
    assert resolve_localiser("centroid") == "centroid"
    out = tmp_path / "m"
    assert main(["mission", "run", "showroom:car", "--segmenter", "gt", "--localiser",
                 "open3d", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "open3d" in err[0] and "pip install 'lsg-db[vision]'" in err[0]
    assert not out.exists()


# ----------------------------------------------------------------------------- a mission
@pytest.mark.slow
def test_showroom_mission_meshes_and_boxes_its_car(tmp_path: Path) -> None:
    out = tmp_path / "m"
    done = subprocess.run(_lsg("mission", "run", "showroom:car", "--seed", "2", "--segmenter",
                               "gt", "--noise", "none", "--out", str(out), "--json"),
                          capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    truth = json.loads(subprocess.run(_lsg("sim", "truth", "showroom:car", "--seed", "2",
                                           "--json"), capture_output=True, text=True,
                                      check=True).stdout)["targets"][0]
    [tid] = [t["id"] for t in report["targets"] if t["status"] == "inspected"]
    assert report["meshes"] == {tid: f"meshes/{tid}.ply"}
    assert report["missed"] == [] and report["false_positives"] == []
    [world_truth] = sim.scenario("showroom:car", seed=2).ground_truth()
    assert world_truth.label == truth["label"]
    with MissionStore.open(out, read_only=True) as store:
        assert store.node(tid).properties["mesh"] == f"meshes/{tid}.ply"
        assert missing_meshes(store) == []
        [geometry] = store.events(kind="geometry").to_pylist()
        detail = json.loads(geometry["detail"]) if isinstance(geometry["detail"], str) \
            else geometry["detail"]
    assert detail["localiser"] == "Open3DLocaliser" and detail["vertices"] >= 1000
    assert math.dist(detail["centre"][:2], truth["position"][:2]) < 0.3
    assert sorted(detail["extent"][:2]) == pytest.approx(sorted(world_truth.size[:2]), abs=0.4)
    mesh = o3d.io.read_triangle_mesh(str(out / "meshes" / f"{tid}.ply"))
    v = np.asarray(mesh.vertices)
    assert len(v) >= 1000 and _inside(v, world_truth, 0.3).mean() > 0.9


# ----------------------------------------------------------------------------- the report
def _t(tid: str, cls: str, xy: tuple[float, float], status: str,
       reason: str | None = None) -> dict[str, Any]:
    return {"id": tid, "class": cls, "position": [xy[0], xy[1], 0.7], "status": status,
            "reason": reason}


def test_the_report_says_what_was_missed_and_why() -> None:
    truth = sim.scenario("small-city", seed=0).ground_truth()
    by = {t.label: (float(t.position[0]), float(t.position[1])) for t in truth}
    labels = [t.label for t in truth]
    hit, wrong, dropped, unseen, swapped = labels[:5]
    near = (by[dropped][0] + 1.0, by[dropped][1])
    targets = [
        _t("car-1", truth[0].cls.value, (by[hit][0] + 0.5, by[hit][1]), "inspected"),
        _t("x-2", "house", by[wrong], "pruned", "outside every polygon"),
        _t("y-3", truth[2].cls.value, near, "pruned", "unreachable: no way found"),
        _t("z-4", "truck" if truth[4].cls.value == "car" else "car", by[swapped],
           "inspected"),
        _t("car-9", "car", (500.0, 500.0), "inspected"),  # nothing is there
    ]
    rest = labels[5:]
    rows = {r["truth"]: r for r in score(truth, targets)}
    assert rows[hit]["inspected"] == "car-1" and rows[hit]["error_m"] == pytest.approx(0.5)
    assert rows[wrong]["why"] == "misclassified" and "house" in rows[wrong]["missed"]
    assert rows[dropped]["why"] == "given_up" and "unreachable" in rows[dropped]["missed"]
    assert rows[unseen]["why"] == "never_detected"
    assert rows[swapped]["inspected"] == "z-4" and rows[swapped]["misclassified_as"]
    for label in rest:
        assert rows[label]["why"] == "never_detected"
    [fp] = false_positives(truth, targets)
    assert fp["id"] == "car-9" and fp["distance_m"] > 400
    found = findings(truth, targets, list(rows.values()))
    assert {m["truth"] for m in found["missed"]} == {wrong, dropped, unseen, *rest}
    assert [m["truth"] for m in found["misclassified"]] == [swapped]
    assert found["false_detections"] == 1


# ----------------------------------------------------------------------------- asks of i14-store
def test_verify_names_a_missing_mesh(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with MissionStore.create(tmp_path / "m") as store, store.transaction(t=1.0) as tx:
        tx.add(Target("car-0", "car", (0.0, 0.0, 0.7), 0.9, 500, (320, 240),
                      mesh="meshes/car-0.ply"))
        tx.add(TargetEdge(store.agent, "car-0", EdgeKind.SYMBOLIC))
    code = main(["verify", str(tmp_path / "m")])
    captured = capsys.readouterr()
    assert code == 1 and "meshes/car-0.ply" in captured.out + captured.err


def test_a_transaction_names_a_mesh(tmp_path: Path) -> None:
    with _mission_store(tmp_path) as store:
        with store.transaction(t=2.0) as tx:
            tx.set_mesh("car-0", "meshes/car-0.ply")
        assert store.node("car-0").properties["mesh"] == "meshes/car-0.ply"


def test_an_inspection_cut_short_is_completed_away_from_its_views() -> None:
    """Three views around one end of a truck: the fused box is grown to the truck's
    footprint on the unseen side, so its centre is the truck's."""
    with sim.World(sim.showroom("truck", seed=1)) as world:
        truth = world.truth[0]
        body = world.body_id(truth.label)
        views = []
        ring = ring_poses(truth.aabb_min, truth.aabb_max, n=24, standoff=1.0,
                          phase=truth.yaw)
        for pose in (ring[-1], ring[0], ring[1]):
            img = CAM.render(world, pose)
            views.append((np.asarray(img.object_ids == body),
                          Frame(img.rgb, img.depth, INTR, img.pose, 0.0)))
    seen = Open3DLocaliser(complete_views=0).localise(views)  # no class: as seen
    box = Open3DLocaliser().localise(views, cls="truck")
    assert seen is not None and box is not None
    centre = np.asarray(truth.position[:2])
    assert max(seen.extent[:2]) < 0.8 * max(truth.size[:2])  # it did see only a part
    assert np.linalg.norm(box.centre[:2] - centre) < 0.6 * np.linalg.norm(
        seen.centre[:2] - centre)
    assert np.linalg.norm(box.centre[:2] - centre) < 0.5
