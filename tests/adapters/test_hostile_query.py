"""Issue #14, the query side: hostile and careless input to ``lsg query`` and ``lsg console``,
run as a user runs them (subprocesses of the installed ``lsg``, a pseudo-terminal for the
console), each on the exact input the issue describes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pexpect
import pytest

from lsg_db import MissionStore

ROOT = Path(__file__).resolve().parents[2]
LSG = str(Path(sys.executable).parent / "lsg")
#: Far longer than any test may wait (27e9 rows): it only ends when interrupted (or when the
#: engine's 60 s query timeout hits).
LONG = ("cypher UNWIND range(1, 3000) AS x UNWIND range(1, 3000) AS y "
        "UNWIND range(1, 3000) AS z RETURN sum(x + y + z) AS s")


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "LSG_DEBUG"}
    return {**env, **extra}


def query(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([LSG, "query", *args], capture_output=True, text=True, input=stdin,
                          cwd=ROOT, env=_env(), timeout=120)


@pytest.fixture(scope="module", params=["ladybug", "kuzu"])
def engine_mission(request: pytest.FixtureRequest,
                   tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """The two-car mission written by each engine (in its own process: the two engines never
    share one)."""
    engine = request.param
    path = tmp_path_factory.mktemp(f"hostile-{engine}") / "mission"
    made = subprocess.run([LSG, "--engine", engine, "example", "two-car", str(path),
                           "--no-images"], capture_output=True, text=True, cwd=ROOT,
                          env=_env(), timeout=300)
    assert made.returncode == 0, made.stderr
    return engine, path


# ----------------------------------------------------------------------------- major 7
def test_two_statements_are_one_clear_error_not_a_traceback(two_car_path: Path) -> None:
    text = "cypher MATCH (t:Target) RETURN t.id; MATCH (p:Pose) RETURN count(*)"
    out = query(str(two_car_path), text)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert "AttributeError" not in out.stderr and "internal error" not in out.stderr
    first, *caret = out.stderr.splitlines()
    assert first.startswith(f"lsg: error: line 1, column {text.index(';') + 1}: ")
    assert "one statement per 'cypher' line" in first
    assert caret[-1].strip() == "^"
    body = json.loads(query(str(two_car_path), text, "--json").stdout)["error"]
    assert body["kind"] == "InvalidQueryError" and body["column"] == text.index(";") + 1


@pytest.fixture
def console(engine_mission: tuple[str, Path], tmp_path: Path) -> Iterator[pexpect.spawn]:
    engine, path = engine_mission
    env = _env(LSG_HISTORY=str(tmp_path / "history"), PROMPT_TOOLKIT_NO_CPR="1",
               TERM="xterm", LSG_ENGINE=engine)
    child = pexpect.spawn(LSG, ["console", str(path)], cwd=str(ROOT), env=env,
                          encoding="utf-8", timeout=30, dimensions=(40, 160))
    child.expect("lsg>")
    yield child
    if child.isalive():
        child.terminate(force=True)


def test_ctrl_c_cancels_a_long_query_and_keeps_the_console(console: pexpect.spawn) -> None:
    console.sendline(LONG)
    time.sleep(1.5)  # the query is running
    started = time.monotonic()
    console.send("\x03")
    seen = console.expect(["interrupted", "Traceback", pexpect.EOF, pexpect.TIMEOUT],
                          timeout=20)
    elapsed = time.monotonic() - started
    assert seen == 0, console.before
    assert elapsed < 10  # cancelled, not run to the engine's 60 s timeout
    console.expect("lsg>")
    # the session goes on, on the same mission
    console.sendline("count targets")
    console.expect(r"│ 2 ")
    console.expect("1 row")
    console.expect("lsg>")
    # Ctrl-C twice in a row, soon after Enter, is cancelled too (bytes typed before the
    # prompt hands the terminal back are the prompt's, not a signal: wait that long)
    console.sendline(LONG)
    time.sleep(0.3)
    console.send("\x03")
    console.send("\x03")
    assert console.expect(["interrupted", "Traceback"], timeout=20) == 0
    console.expect("lsg>")
    console.sendline(".quit")
    console.expect(pexpect.EOF)
    console.close()
    assert console.exitstatus == 0


def test_ctrl_c_in_lsg_query_exits_130_with_one_line(engine_mission: tuple[str, Path]) -> None:
    engine, path = engine_mission
    proc = subprocess.Popen([LSG, "--engine", engine, "query", str(path), "--json",
                             "count targets", LONG],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env=_env())
    assert proc.stdout is not None
    # the first answer is printed (and flushed) before the long query starts
    assert json.loads(proc.stdout.readline()) == {"rows": [{"count": 2}]}
    time.sleep(1.0)  # the long query runs
    started = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert time.monotonic() - started < 10
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_timeout_flag_stops_a_long_query(two_car_path: Path) -> None:
    started = time.monotonic()
    out = query(str(two_car_path), "--timeout", "1", "--json", LONG, "count targets")
    assert time.monotonic() - started < 30  # not the default 60 s
    first, second = (json.loads(line) for line in out.stdout.splitlines())
    assert first["error"]["type"] == "QueryTimeoutError"
    assert second == {"rows": [{"count": 2}]}  # the next statement runs
    for bad in ("0", "-1", "nan", "1e9", "soon"):
        refused = query(str(two_car_path), "--timeout", bad, "count targets")
        assert refused.returncode == 2 and "--timeout takes a number" in refused.stderr


# ----------------------------------------------------------------------------- major 8
def test_path_to_from_far_away_reports_the_straight_approach(two_car_path: Path) -> None:
    robot = np.array([100.0, 100.0, 0.0])
    out = query(str(two_car_path), "path to car-1", "--robot", "100,100,0", "--json")
    assert out.returncode == 0, out.stderr
    route = json.loads(out.stdout)["route"]
    # the reference: car-1's Level-0 view pose nearest the robot, by brute force
    with MissionStore.open(two_car_path, read_only=True) as store:
        poses = store.query("MATCH (p:Pose) WHERE p.parent = 'car-1/Level-0' "
                            "RETURN p.position AS x").to_pylist()
    positions = np.array([p["x"] for p in poses], dtype=float)
    nearest = positions[np.argmin(np.linalg.norm(positions - robot, axis=1))]
    approach = route["approach"]
    assert approach["planned"] is False
    assert approach["from"] == [100.0, 100.0, 0.0]
    assert approach["to"] == pytest.approx(nearest.tolist())
    assert approach["length"] == pytest.approx(float(np.linalg.norm(nearest - robot)))
    assert approach["length"] > 100
    assert route["total_length"] == pytest.approx(
        approach["length"] + route["length"] + route["handover_length"])
    table = query(str(two_car_path), "path to car-1", "--robot", "100,100,0")
    assert table.returncode == 0, table.stderr
    assert "approach" in table.stdout and "straight (unplanned)" in table.stdout
    assert f"{approach['length']:.2f} m in all" in table.stdout


def test_path_to_from_a_pose_has_no_approach(two_car_path: Path) -> None:
    with MissionStore.open(two_car_path, read_only=True) as store:
        (row,) = store.query("MATCH (p:Pose) WHERE p.id = 'car-1/Level-0/pose-1' "
                             "RETURN p.position AS x").to_pylist()
    at = ",".join(str(v) for v in row["x"])
    out = query(str(two_car_path), "path to tailgate-1 of car-1", "--robot", at, "--json")
    assert out.returncode == 0, out.stderr
    route = json.loads(out.stdout)["route"]
    assert route["approach"] is None and route["total_length"] == pytest.approx(
        route["length"] + route["handover_length"])


# ----------------------------------------------------------------------------- minors
def test_huge_limit_names_the_maximum(two_car_path: Path) -> None:
    out = query(str(two_car_path), "list targets limit 99999999999999999999999")
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert "pybind" not in out.stderr.lower() and "cast" not in out.stderr
    assert "the most is 9223372036854775807" in out.stderr.splitlines()[0]
    largest = query(str(two_car_path), "list targets limit 9223372036854775807", "--json")
    assert largest.returncode == 0 and len(json.loads(largest.stdout)["rows"]) == 2


def test_as_of_on_cypher_is_a_clear_error(two_car_path: Path) -> None:
    out = query(str(two_car_path), "cypher MATCH (t:Target) RETURN t.id as of 1")
    assert out.returncode == 1
    assert "Parser exception" not in out.stderr
    assert "'as of' belongs to the query language's questions" in out.stderr


def test_statements_from_stdin_report_their_own_line_and_column(two_car_path: Path) -> None:
    script = "count targets\n# a comment\n\n  visit car-7\nlist targets limit 1.5\n"
    out = query(str(two_car_path), "--json", stdin=script)
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    assert lines[0] == {"rows": [{"count": 2}]}
    assert (lines[1]["error"]["line"], lines[1]["error"]["column"]) == (4, 9)
    assert (lines[2]["error"]["line"], lines[2]["error"]["column"]) == (5, 20)
    text = query(str(two_car_path), stdin=script)
    assert "lsg: error: line 4, column 9: no node labelled 'car-7'" in text.stderr
    assert "lsg: error: line 5, column 20: limit must be a whole number" in text.stderr


def test_errors_on_huge_statements_echo_a_window(two_car_path: Path) -> None:
    n = 99_000
    script = "\n".join([
        'list targets where label = "' + "x" * n + '" @',
        "visit " + "a" * n,
        "cypher MATCH (n:Target) RETURN n." + "a" * n,
        "cypher MATCH (n:Target) RETURN n.id AS " + "a" * n + " ; RETURN 1",
    ]) + "\n"
    out = query(str(two_car_path), stdin=script)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    errors = [line for line in out.stderr.splitlines() if line.startswith("lsg: error:")]
    assert len(errors) == 4
    assert len(out.stderr) < 4 * 600  # not 300 KB
    as_json = query(str(two_car_path), "--json", stdin=script)
    assert all(len(line) < 600 for line in as_json.stdout.splitlines())


def test_the_guard_through_the_command_line(two_car_path: Path, tmp_path: Path) -> None:
    secret = tmp_path / "secret.csv"
    secret.write_text("canary-4711\n")
    out = query(str(two_car_path), f"cypher LOAD FROM '{secret}' (header=false) RETURN *",
                "cypher CALL file_search_path='/etc'",
                "cypher MATCH (t:Target) RETURN t.id AS use, t.id AS set, t.id AS begin")
    assert out.returncode == 1
    assert "canary" not in out.stdout
    assert "LOAD FROM reads or writes files" in out.stderr
    assert "CALL runs engine procedures" in out.stderr
    assert "car-0" in out.stdout and "car-1" in out.stdout  # the read ran
