"""``lsg mission run|resume`` and ``lsg sim truth`` end to end on campus-two-cars."""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from adapters._cli import main
from lsg_db import Layer, MissionStore, Status

SCENARIO = "campus-two-cars"
THEN = ["visit front-bumper-1 in Level-0 of car-1", "return to base"]


def _lsg(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from adapters._cli import main; "
            "sys.exit(main(sys.argv[1:]))", *args]


def _last_json(text: str) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(text.strip().splitlines()[-1])
    return out


def _lsg_shape(path: Path) -> dict[str, Any]:
    """What must match between two runs: labels, statuses, counts, levels/poses/features."""
    with MissionStore.open(path, read_only=True) as store:
        shape: dict[str, Any] = {
            "stats": {layer.value: (s.order, s.size) for layer, s in store.stats().items()}}
        targets = {}
        for tid in store.targets() + store.targets(Status.PRUNED):
            node = store.node(tid)
            entry: dict[str, Any] = {"status": store.status(tid).value,
                                     "position": list(node.properties["position"])}
            if store.status(tid) is Status.INSPECTED:
                levels = store.local_graph(Layer.LEVEL, tid).children
                entry["levels"] = len(levels)
                entry["poses"] = [
                    [store.local_graph(Layer.POSE, lv).pose_of(p).tolist()
                     for p in store.local_graph(Layer.POSE, lv).children] for lv in levels]
                entry["features"] = sorted(
                    f for lv in levels for p in store.local_graph(Layer.POSE, lv).children
                    for f in store.local_graph(Layer.FEATURE, p).children)
            targets[tid] = entry
        shape["targets"] = targets
    return shape


def _assert_same(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a["stats"] == b["stats"]
    assert set(a["targets"]) == set(b["targets"])
    for tid, ta in a["targets"].items():
        tb = b["targets"][tid]
        assert ta["status"] == tb["status"], tid
        assert ta["position"] == pytest.approx(tb["position"], abs=1e-6), tid
        assert ta.get("levels") == tb.get("levels"), tid
        assert ta.get("features") == tb.get("features"), tid
        for la, lb in zip(ta.get("poses", []), tb.get("poses", []), strict=True):
            np.testing.assert_allclose(np.array(la), np.array(lb), atol=1e-6, err_msg=tid)


@pytest.fixture(scope="module")
def campus(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("campus") / "m"
    cmd = _lsg("mission", "run", SCENARIO, "--segmenter", "gt", "--out", str(out), "--json",
               *[a for s in THEN for a in ("--then", s)])
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr
    return out, _last_json(done.stdout)


@pytest.mark.slow
def test_campus_inspects_both_cars_the_second_found_around_the_first(
        campus: tuple[Path, dict[str, Any]]) -> None:
    out, report = campus
    assert set(report) >= {"mission", "scenario", "seed", "robot", "wall_s", "mission_s",
                           "targets", "queries"}
    inspected = [t for t in report["targets"] if t["status"] == "inspected"]
    assert len(inspected) == 2
    truth = json.loads(subprocess.run(_lsg("sim", "truth", SCENARIO, "--json"),
                                      capture_output=True, text=True, check=True).stdout)
    for tt in truth["targets"]:  # the registered estimate, and the box of the inspection
        err = min(math.dist(tt["position"][:2], t["position"][:2]) for t in inspected)
        assert err < 3.0, (tt["label"], err)
        err = min(math.dist(tt["position"][:2], t["centre"][:2]) for t in inspected)
        assert err < 0.5, (tt["label"], err)
    for t in inspected:
        assert t["levels"] == 1 and t["poses"] >= 8 and t["features"] > 0
    with MissionStore.open(out, read_only=True) as store:
        first, second = sorted(inspected, key=lambda t: store.node(t["id"]).t_created)
        t_first_done = store.node(first["id"]).properties["t_inspected"]
        # the second car was registered only after the first was inspected (local exploration)
        assert store.node(second["id"]).t_created > t_first_done
        hidden = next(tt for tt in truth["targets"] if tt["label"] == "car-1")
        assert math.dist(hidden["position"][:2], second["centre"][:2]) < 0.5
        live = [store.local_graph(Layer.TARGET).position_of(t) for t in store.targets()]
        for i in range(len(live)):
            for j in range(i + 1, len(live)):
                assert math.dist(live[i], live[j]) > 5.0


@pytest.mark.slow
def test_operator_statements_drive_to_the_terminal_pose(
        campus: tuple[Path, dict[str, Any]]) -> None:
    out, report = campus
    queries = report["queries"]
    assert [q["statement"] for q in queries] == THEN
    visit = queries[0]
    inspected = {t["id"] for t in report["targets"] if t["status"] == "inspected"}
    if "car-1" in inspected:  # labels are this run's: car-1 may be a pruned duplicate
        assert visit["terminal"]["feature"].endswith("/front-bumper-1")
        assert visit["terminal"]["pose"] == visit["terminal"]["feature"].rsplit("/", 1)[0]
        assert visit["reached"] is True and visit["length"] > 0
    else:
        assert visit["reached"] is False and "car-1" in visit["table_row"]
    assert queries[1]["reached"] is True
    with MissionStore.open(out, read_only=True) as store:
        recorded = store.events(kind="query").column("detail").to_pylist()
    assert [json.loads(d)["statement"] for d in recorded] == THEN


@pytest.mark.slow
def test_sigkill_at_random_points_then_resume_gives_the_same_lsg(
        campus: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    reference, _ = campus
    out = tmp_path / "killed"
    # Kill points are tied to progress, not to wall time (a quiet machine would finish the
    # mission between two timed kills): the n-th kill comes once the mission has saved a
    # randomly chosen number of its range scans, drawn over the whole uninterrupted run.
    total = len(list((reference / "scans").iterdir()))
    rng = random.Random(7)
    thresholds = sorted(rng.sample(range(2, total - 1), 5))
    cmd = _lsg("mission", "run", SCENARIO, "--segmenter", "gt", "--out", str(out), "--json",
               *[a for s in THEN for a in ("--then", s)])
    kills = 0
    for threshold in thresholds:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                text=True)
        deadline = time.monotonic() + 300
        while proc.poll() is None and time.monotonic() < deadline:
            scans = out / "scans"
            if scans.is_dir() and len(list(scans.iterdir())) >= threshold:
                break
            time.sleep(0.01)
        if proc.poll() is not None:
            break
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
        cmd = _lsg("mission", "resume", str(out), "--json")
    assert kills >= 5
    done = subprocess.run(_lsg("mission", "resume", str(out), "--json"), capture_output=True,
                          text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr
    _assert_same(_lsg_shape(reference), _lsg_shape(out))


def test_bad_input_is_refused_before_the_robot_moves(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "m"
    assert main(["mission", "run", "atlantis", "--out", str(out)]) == 1
    assert "unknown scenario" in capsys.readouterr().err
    assert main(["mission", "run", SCENARIO, "--out", str(out), "--then", "visit (("]) == 1
    assert "syntax error" in capsys.readouterr().err
    assert main(["mission", "run", SCENARIO, "--out", str(out), "--then",
                 "visit spoiler-1 of car-1"]) == 1
    assert "spoiler-1" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit):
        from adapters._cli import build_parser
        build_parser().parse_args(["mission", "run", SCENARIO, "--out", str(out),
                                   "--robot", "tank"])
    held = tmp_path / "held"
    MissionStore.create(held).close()
    before = sorted(p.name for p in held.iterdir())
    assert main(["mission", "run", SCENARIO, "--out", str(held), "--json"]) == 1
    err = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert err["error"]["type"] == "MissionExistsError"
    assert sorted(p.name for p in held.iterdir()) == before


def test_sim_truth_prints_targets_and_parts(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "truth", "small-city", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["targets"]) == 7
    car = data["targets"][0]
    assert set(car) == {"label", "class", "position", "yaw", "parts"}
    assert {"name", "class", "position"} <= set(car["parts"][0])


@pytest.mark.slow
def test_table_one_statements_with_this_missions_labels(
        campus: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    import shutil

    from adapters._cmd_mission import MissionRun

    src, report = campus
    out = tmp_path / "copy"
    shutil.copytree(src, out)
    inspected = [t["id"] for t in report["targets"] if t["status"] == "inspected"]
    store = MissionStore.open(out)
    run = MissionRun(store.manifest.params["mission"], store, resume=True)
    try:
        before = store.events(kind="query").num_rows
        for target in inspected:
            level0 = f"{target}/Level-0"
            poses = store.local_graph(Layer.POSE, level0).children
            labels = {store.node(f).label for p in poses
                      for f in store.local_graph(Layer.FEATURE, p).children}
            part = "front-bumper-1" if "front-bumper-1" in labels else sorted(labels)[0]
            query = run.loop.operator(f"visit {part} in Level-0 of {target}")
            terminal = query["terminal"]
            assert query["reached"] is True, query
            goal = store.local_graph(Layer.POSE, level0).pose_of(terminal["pose"])
            assert np.allclose(run.robot.pose()[:2], goal[:2], atol=0.3)
            assert store.node(terminal["feature"]).label == part
            assert "|" in query["table_row"]
        back = run.loop.operator("return to base")
        assert back["reached"] is True
        assert store.events(kind="query").num_rows == before + len(inspected) + 1
        missing = run.loop.operator("visit front-bumper-1 in Level-0 of car-99")
        assert missing["reached"] is False and "car-99" in missing["error"]
    finally:
        run.close()


@pytest.mark.slow
def test_ctrl_c_stops_between_frames_and_says_how_to_resume(tmp_path: Path) -> None:
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(_lsg("mission", "run", SCENARIO, "--segmenter", "gt", "--out",
                                 str(out)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "loop.json").exists() and time.monotonic() < deadline:
        time.sleep(0.2)  # the loop runs (it has committed a step): Ctrl-C it
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert f"lsg mission resume {out}" in err
    done = subprocess.run(_lsg("mission", "resume", str(out), "--json"), capture_output=True,
                          text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr
    report = _last_json(done.stdout)
    assert sum(t["status"] == "inspected" for t in report["targets"]) == 2


@pytest.mark.slow
def test_learned_segmenter_mission_inspects_both_cars(tmp_path: Path) -> None:
    """`--segmenter learned` (the shipped checkpoint) finds and inspects both cars within 2 m
    of the truth; a false detection whose inspection bounds no polygon is given up (pruned,
    with its reason), never a crash."""
    out = tmp_path / "learned"
    done = subprocess.run(_lsg("mission", "run", SCENARIO, "--segmenter", "learned",
                               "--out", str(out), "--json"),
                          capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    report = _last_json(done.stdout)
    assert all(row["inspected"] is not None and row["error_m"] < 2.0
               for row in report["score"]), report["score"]
    with MissionStore.open(out, read_only=True) as store:
        for target in store.targets(Status.INSPECTED):
            assert store.node(target).properties["polygon_x"]
        gave_up = store.events(kind="give_up").column("target").to_pylist()
        for target in gave_up:
            assert store.status(target) is Status.PRUNED
