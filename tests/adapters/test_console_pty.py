"""The console for real, through a pseudo-terminal: type a query and see the table, press Tab
and see the completion, see a caret error, leave with Ctrl-D."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pexpect
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def console(two_car_path: Path, tmp_path: Path) -> pexpect.spawn:
    env = {**os.environ, "LSG_HISTORY": str(tmp_path / "history"), "PROMPT_TOOLKIT_NO_CPR": "1",
           "TERM": "xterm"}
    env.pop("LSG_DEBUG", None)
    child = pexpect.spawn(str(Path(sys.executable).parent / "lsg"), ["console",
                                                                     str(two_car_path)],
                          cwd=str(ROOT), env=env, encoding="utf-8", timeout=30,
                          dimensions=(40, 160))
    child.expect("lsg>")
    yield child
    if child.isalive():
        child.terminate(force=True)


def test_query_completion_and_exit(console: pexpect.spawn, tmp_path: Path) -> None:
    console.sendline("list targets where confidence > 0.8")
    console.expect("car-1")
    console.expect("1 row")
    console.expect("lsg>")

    console.send("visit fro")
    console.send("\t")
    console.expect("front-bumper-0")  # the completion menu (or the inserted completion)
    console.send("\x03")  # Ctrl-C drops the line
    console.expect("lsg>")

    console.sendline("visit front-bumpr-1 of car-1")
    console.expect("did you mean 'front-bumper-1'")
    console.expect(r"\^{13}")
    console.expect("lsg>")

    console.sendline(".cypher count poses of car-1")
    console.expect(r"MATCH \(n:Pose\)")
    console.expect("lsg>")

    console.sendeof()
    console.expect(pexpect.EOF)
    console.close()
    assert console.exitstatus == 0
    history = (tmp_path / "history").read_text()
    assert "+list targets where confidence > 0.8" in history
