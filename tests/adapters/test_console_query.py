"""``lsg query`` / ``lsg console`` run as a user runs them: subprocesses of the installed
``lsg`` script."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from lsg_db import Layer, MissionStore

ROOT = Path(__file__).resolve().parents[2]
LSG = str(Path(sys.executable).parent / "lsg")


def query(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "LSG_DEBUG"}
    return subprocess.run([LSG, "query", *args],
                          capture_output=True, text=True, input=stdin, cwd=ROOT, env=env,
                          timeout=120)


def test_navigation_json(two_car_path: Path) -> None:
    out = query(str(two_car_path), "Visit front-bumper-1 in Level-0 of car-1", "--json")
    assert out.returncode == 0, out.stderr
    terminal = json.loads(out.stdout)["terminal"]
    with MissionStore.open(two_car_path, read_only=True) as store:
        assert store.parent_of(terminal["feature"]) == terminal["pose"]
        assert store.parent_of(terminal["pose"]) == terminal["level"] == "car-1/Level-0"
    assert terminal["target"] == "car-1"
    base = json.loads(query(str(two_car_path), "return to base", "--json").stdout)
    assert base == {"terminal": {"target": "spot", "level": None, "pose": None,
                                 "feature": None}}


def test_statements_from_stdin_one_json_object_each(two_car_path: Path) -> None:
    script = textwrap.dedent("""\
        # a comment, then a blank line

        list targets where confidence > 0.8
        visit car-7
        count poses of car-1
        """)
    out = query(str(two_car_path), "--json", stdin=script)
    assert out.returncode == 1  # one statement failed
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    with MissionStore.open(two_car_path, read_only=True) as store:
        props = store.node("car-1").properties
    (row,) = lines[0]["rows"]
    assert (row["id"], row["status"], row["confidence"], row["area"]) == (
        "car-1", props["status"], props["confidence"], props["mask_area"])
    err = lines[1]["error"]
    assert err["type"] == err["kind"] == "UnknownNameError"
    # line 4 of stdin (the script's line, not the statement's), column 7
    assert (err["line"], err["column"]) == (4, 7) and "car-7" in err["message"]
    assert "car-1" in err["suggestions"]
    assert lines[2] == {"rows": [{"count": 22}]}


def test_statements_may_follow_the_options(two_car_path: Path) -> None:
    out = query(str(two_car_path), "count targets", "--json", "--robot", "1,2,0",
                "count poses of car-1")
    assert out.returncode == 0, out.stderr
    assert [json.loads(line) for line in out.stdout.splitlines()] == [
        {"rows": [{"count": 2}]}, {"rows": [{"count": 22}]}]
    unknown = query(str(two_car_path), "--json", "count targets", "--bogus")
    assert unknown.returncode == 2 and "unrecognized arguments: --bogus" in unknown.stderr


def test_tables_and_caret_errors_without_json(two_car_path: Path) -> None:
    out = query(str(two_car_path), "list targets")
    assert out.returncode == 0 and "car-0" in out.stdout and "2 rows" in out.stdout
    bad = query(str(two_car_path), "visit car-1 @")
    assert bad.returncode == 1 and "Traceback" not in bad.stderr
    assert bad.stderr.splitlines() == [
        "lsg: error: line 1, column 13: syntax error: unexpected '@'; expected 'as', 'in', 'of', "
        "'/' or end of input",
        "  visit car-1 @",
        "              ^",
    ]
    planned = query(str(two_car_path), "path to tailgate-1 of car-1")
    assert planned.returncode == 0 and "car-1/Level-0" in planned.stdout


def test_path_to_json_gives_the_route(two_car_path: Path) -> None:
    """`path to` plans with the hierarchical planner from the robot (here at car-0's first
    view pose) and prints the route as the planner issue specifies."""
    from lsg_db import Layer, MissionStore

    with MissionStore.open(two_car_path, read_only=True) as store:
        start = store.local_graph(Layer.POSE, "car-0/Level-0").positions[1]
        terminal = query(str(two_car_path), "visit tailgate-1 in Level-0 of car-1", "--json")
        goal = json.loads(terminal.stdout)["terminal"]
    robot = ",".join(f"{x:.4f}" for x in start)
    out = query(str(two_car_path), "path to tailgate-1 in Level-0 of car-1", "--json",
                "--robot", robot)
    assert out.returncode == 0, out.stderr
    route = json.loads(out.stdout)["route"]
    layers = [s["layer"] for s in route["segments"]]
    assert layers == ["pose", "target", "pose"]
    assert route["segments"][1]["nodes"] == ["car-0", "car-1"]
    assert route["segments"][1]["length"] == pytest.approx(9.798, abs=1e-3)
    assert route["segments"][-1]["nodes"][-1] == goal["pose"]
    assert route["segments"][0]["parent"] == "car-0/Level-0"
    assert route["length"] == pytest.approx(sum(s["length"] for s in route["segments"]))
    assert all(len(w) == 7 for w in route["waypoints"]) and {
        "edges", "order", "time_ms"} <= set(route["segments"][0])


def test_missing_mission_is_one_line(tmp_path: Path) -> None:
    """The mission is opened before any statement runs: one error for the command."""
    out = query(str(tmp_path / "nope"), "list targets", "count targets", "--json")
    assert out.returncode == 1
    (line,) = out.stdout.splitlines()
    assert json.loads(line)["error"]["type"] == "MissionNotFoundError"
    plain = query(str(tmp_path / "nope"), "list targets", "count targets")
    assert plain.returncode == 1 and len(plain.stderr.strip().splitlines()) == 1


def test_cypher_writes_need_writable(two_car_path: Path, tmp_path: Path) -> None:
    shutil.copytree(two_car_path, tmp_path / "m")
    stmt = "cypher CREATE (:LSGMeta {key: 'note', value: 'hi'})"
    refused = query(str(tmp_path / "m"), stmt, "--json")
    assert json.loads(refused.stdout)["error"]["type"] == "WriteRefusedError"
    done = query(str(tmp_path / "m"), stmt, "--writable", "--json")
    assert done.returncode == 0, done.stdout + done.stderr
    read = query(str(tmp_path / "m"), "cypher MATCH (m:LSGMeta {key: 'note'}) RETURN m.value AS v",
                 "--json")
    assert json.loads(read.stdout) == {"rows": [{"v": "hi"}]}


WRITER = textwrap.dedent("""\
    import sys, time
    from lsg_db import EdgeKind, MissionStore, Target, TargetEdge
    store = MissionStore.open(sys.argv[1])
    with store.transaction(t=store.t_last + 1) as tx:
        tx.add(Target("car-9", "car", (40, 0, 0.7), 0.8, 900, (640, 480)))
        tx.add(TargetEdge(store.agent, "car-9", EdgeKind.SYMBOLIC))
    print("written", flush=True)
    sys.stdin.readline()  # hold the mission open (and its writer lock) until told
    store.close()
""")


@pytest.mark.ladybug_only
def test_console_reads_a_mission_another_process_is_writing(two_car_path: Path,
                                                             tmp_path: Path) -> None:
    from adapters._console import MissionHandle

    shutil.copytree(two_car_path, tmp_path / "m")
    handle = MissionHandle(tmp_path / "m")
    assert [r["count"] for r in handle.session().run("count targets").rows] == [2]  # type: ignore[union-attr]
    child = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path / "m")], cwd=ROOT,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "written"
        # the files changed: the next statement reopens the mission read-only and sees car-9
        result = handle.session().run("count targets")
        assert [r["count"] for r in result.rows] == [3]  # type: ignore[union-attr]
        assert handle.session().run("visit car-9").to_json()["terminal"]["target"] == "car-9"
    finally:
        assert child.stdin is not None
        child.stdin.write("\n")
        child.stdin.close()
        child.wait(timeout=60)
        handle.close()
    assert Layer.TARGET  # the mission is still readable after the writer closed
    with MissionStore.open(tmp_path / "m", read_only=True) as store:
        assert "car-9" in store.targets()
