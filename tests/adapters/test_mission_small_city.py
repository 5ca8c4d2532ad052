"""The acceptance runs: small-city with the ground robot (the gt segmenter without noise: all 7
targets; `make mission`, the learned segmenter: at least 6 within 2 m, every miss and every
spurious inspection named), a multirotor's levels on a truck, and reading a mission while it is
written.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from lsg_db import Layer, MissionStore

pytestmark = pytest.mark.slow


def _lsg(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from adapters._cli import main; "
            "sys.exit(main(sys.argv[1:]))", *args]


def _run(out: Path, *args: str) -> dict[str, Any]:
    done = subprocess.run(_lsg("mission", "run", *args, "--out", str(out), "--json"),
                          capture_output=True, text=True, timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    report: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return report


@pytest.fixture(scope="module")
def truth() -> dict[str, Any]:
    done = subprocess.run(_lsg("sim", "truth", "small-city", "--json"), capture_output=True,
                          text=True, check=True)
    data: dict[str, Any] = json.loads(done.stdout)
    return data


@pytest.fixture(scope="module")
def noiseless(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("sc") / "none"
    return out, _run(out, "small-city", "--segmenter", "gt", "--noise", "none")


#: The operator statements of the README's main job (`make mission`), run on the same mission.
MAKE_MISSION_STATEMENTS = re.findall(
    r'--then "([^"]+)"', (Path(__file__).parents[2] / "Makefile").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def noisy(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """`make mission`: small-city, seed 0, the defaults (the learned segmenter, Open3D
    localisation and meshes), the Makefile's statements."""
    out = tmp_path_factory.mktemp("sc") / "default"
    then = [arg for statement in MAKE_MISSION_STATEMENTS for arg in ("--then", statement)]
    return out, _run(out, "small-city", "--seed", "0", *then)


def test_make_mission_statements_reach_their_terminals(
        noisy: tuple[Path, dict[str, Any]]) -> None:
    """`make mission` runs this mission (small-city, seed 0, the learned segmenter) with these
    statements: each names nodes of it and drives the robot there."""
    _, report = noisy
    assert len(MAKE_MISSION_STATEMENTS) >= 2
    assert [q["statement"] for q in report["queries"]] == MAKE_MISSION_STATEMENTS
    assert all(q["reached"] for q in report["queries"]), report["queries"]


def _ply_vertices(path: Path) -> int:
    """The vertex count a PLY file's header declares."""
    with path.open("rb") as f:
        for line in iter(f.readline, b""):
            if line.startswith(b"element vertex "):
                return int(line.split()[2])
            if line.strip() == b"end_header":
                break
    raise AssertionError(f"{path} declares no vertices")


def truth_xy_of(truth: dict[str, Any], label: str) -> list[float]:
    return next(t["position"][:2] for t in truth["targets"] if t["label"] == label)


def _check(out: Path, report: dict[str, Any], truth: dict[str, Any], *, at_least: int,
           spurious: int = 0) -> None:
    inspected = [t for t in report["targets"] if t["status"] == "inspected"]
    matched = [row for row in report["score"] if row["inspected"] is not None]
    assert len(matched) >= at_least, report["score"]
    # at most `spurious` inspections of no target or second inspections of a truth target,
    # each named: every inspected target is a match, a false positive or a duplicate
    fps, dups = report["false_positives"], report.get("duplicates", [])
    assert len(fps) + len(dups) <= spurious, (fps, dups)
    assert len(inspected) == len({r["inspected"] for r in matched}) + len(fps) + len(dups)
    assert {r["inspected"] for r in matched}.isdisjoint(fp["id"] for fp in fps)
    for dup in dups:  # checked against the truth, not the report's own matching
        xy = next(t.get("centre") or t["position"] for t in inspected if t["id"] == dup["id"])
        twin = next(r for r in matched if r["truth"] == dup["truth"])
        assert twin["inspected"] == dup["duplicate_of"] != dup["id"]
        assert math.dist(xy[:2], truth_xy_of(truth, dup["truth"])) < 3.0
    by_label = {t["label"]: t for t in truth["targets"]}
    for row in report["score"]:
        if row["inspected"] is None:
            assert row["missed"]  # the run says why it missed it
            assert row["why"] in ("never_detected", "misclassified", "given_up")
            assert row["truth"] in {m["truth"] for m in report["missed"]}
        else:
            assert row["error_m"] < 2.0, row
            got = next(t for t in inspected if t["id"] == row["inspected"])
            truth_xy = by_label[row["truth"]]["position"][:2]
            assert math.dist(got["centre"][:2], truth_xy) == pytest.approx(row["error_m"])
            assert math.dist(got["position"][:2], truth_xy) \
                == pytest.approx(row["registered_error_m"])
            assert row["error_m"] < 0.5, row  # the box fused from the inspection's views
    for t in inspected:  # every inspected target has its mesh, of at least 1,000 vertices
        assert report["meshes"][t["id"]] == f"meshes/{t['id']}.ply"
        assert _ply_vertices(out / "meshes" / f"{t['id']}.ply") >= 1000
    for t in inspected:
        assert t["levels"] == 1 and t["poses"] >= 8 and t["features"] > 0, t
    with MissionStore.open(out, read_only=True) as store:
        graph = store.local_graph(Layer.TARGET)
        live = [graph.position_of(t) for t in store.targets()]
        for i in range(len(live)):
            for j in range(i + 1, len(live)):
                assert math.dist(live[i], live[j]) > 5.0
        kinds = set(store.events().column("kind").to_pylist())
        assert {"phase", "register", "prune", "select", "level_complete", "inspected",
                "plan"} <= kinds
    assert len(truth["targets"]) == 7


def test_small_city_without_noise_inspects_all_seven(
        noiseless: tuple[Path, dict[str, Any]], truth: dict[str, Any]) -> None:
    _check(*noiseless, truth, at_least=7)


def test_make_mission_learned_inspects_at_least_six(
        noisy: tuple[Path, dict[str, Any]], truth: dict[str, Any]) -> None:
    """The paper's YOLO result: 6 of 7 within 2 m; the learned model may inspect one thing
    that is no target and one target twice (once per class), and the report names them."""
    _check(*noisy, truth, at_least=6, spurious=2)


def test_uav_flies_more_than_one_level_around_a_truck(tmp_path: Path) -> None:
    report = _run(tmp_path / "uav", "showroom:truck", "--robot", "uav", "--segmenter", "gt",
                  "--noise", "none")
    trucks = [t for t in report["targets"] if t["status"] == "inspected"]
    assert len(trucks) == 1 and trucks[0]["levels"] >= 2
    with MissionStore.open(tmp_path / "uav", read_only=True) as store:
        levels = store.local_graph(Layer.LEVEL, trucks[0]["id"])
        heights = sorted(levels.position_of(lv)[2] for lv in levels.children)
        assert heights[-1] > heights[0] + 1.0


def test_query_reads_a_mission_while_it_is_written(tmp_path: Path) -> None:
    out = tmp_path / "live"
    proc = subprocess.Popen(_lsg("mission", "run", "campus-two-cars", "--segmenter", "gt",
                                 "--out", str(out)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        rows: list[Any] = []
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(1.0)
            if not (out / "mission.json").exists():
                continue
            q = subprocess.run(_lsg("query", str(out), "count targets", "--json"),
                               capture_output=True, text=True, timeout=60, check=False)
            if q.returncode == 0 and q.stdout.strip():
                rows.append(json.loads(q.stdout.strip().splitlines()[-1]))
                if len(rows) >= 2:
                    break
        assert proc.poll() is None, "the mission ended before it could be read live"
        assert len(rows) >= 2, "no read succeeded while the mission ran"
    finally:
        proc.kill()
        proc.wait()
