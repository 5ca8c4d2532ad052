"""Ctrl-C reaching the ``lsg`` program anywhere in its start-up (the seconds it spends importing
the command modules) or in a command is one line and exit 130, never a Python traceback: a real
``lsg`` process (the installed script) sent SIGINT at several delays."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO

import pytest

LSG = Path(sys.executable).with_name("lsg")
#: Seconds after lsg's first code ran (its Ctrl-C handler is in place) to the SIGINT: through
#: the imports of ``adapters`` (lsg_db, numpy, pyarrow), the parser's import of every command
#: module, and into the command (about 3 s on a loaded two-core machine).
DELAYS = (0.0, 0.1, 0.3, 0.6, 1.0, 1.5, 2.2, 3.0, 4.5, 6.0, 8.0)
EXTRA: dict[str, str] = {}
_FIRST = re.compile(r"^import time:.*\|\s+adapters\._cli$")

pytestmark = pytest.mark.skipif(not LSG.is_file(), reason=f"no installed lsg script at {LSG}")


def _interrupt(args: list[str], delay: float) -> tuple[int, list[str]]:
    """Run ``lsg ARGS``, SIGINT it ``delay`` s after its first module (``adapters._cli``) was
    imported; its exit code and stderr lines (not blank, not Python's import-time lines).

    Python's ``-X importtime`` (``PYTHONPROFILEIMPORTTIME``) says when that import is done: the
    interpreter's own start before it (tens of milliseconds, more under load) runs no lsg code,
    so no lsg code can catch a Ctrl-C there."""
    env = {**os.environ, "PYTHONPROFILEIMPORTTIME": "1", **EXTRA}
    proc = subprocess.Popen([str(LSG), *args], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stderr is not None and proc.stdout is not None
    first = threading.Event()
    lines: list[str] = []

    def read(stream: IO[str]) -> None:
        for line in stream:
            if line.startswith("import time:"):
                if _FIRST.match(line.rstrip()):
                    first.set()
            elif line.strip():
                lines.append(line.rstrip("\n"))

    reader = threading.Thread(target=read, args=(proc.stderr,), daemon=True)
    reader.start()
    try:
        assert first.wait(120), "lsg never imported adapters._cli"
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        proc.stdout.read()
        code = proc.wait(timeout=120)
    finally:
        proc.kill()
        reader.join(timeout=30)
    return code, lines


@pytest.mark.slow
@pytest.mark.parametrize("delay", DELAYS)
def test_ctrl_c_during_start_up_is_one_line_and_130(delay: float, tmp_path: Path) -> None:
    # a mission run: its start-up imports the most (the simulator), and it outlives the delays
    # (small-city runs for tens of seconds; a one-car showroom can finish inside 8 s when idle)
    code, lines = _interrupt(["mission", "run", "small-city", "--segmenter", "gt",
                              "--noise", "none", "--out", str(tmp_path / "m")], delay)
    assert not any("Traceback" in line or "Error" in line for line in lines), lines
    assert code == 130, (code, lines)
    if lines and lines[0] == "lsg: interrupted":
        assert lines == ["lsg: interrupted"]  # in the imports: that line and nothing else
    else:  # the mission had started: it stops between frames and says how to resume
        assert any("lsg mission resume" in line for line in lines), lines


@pytest.mark.slow
def test_ctrl_c_during_the_start_up_of_a_short_command(tmp_path: Path) -> None:
    """``lsg info`` is over once it has imported: every delay inside that start-up ends in the
    one line (a delay past its end finds it done: exit 0)."""
    codes = []
    for delay in DELAYS[:5]:
        code, lines = _interrupt(["info", str(tmp_path / "nowhere")], delay)
        assert not any("Traceback" in line for line in lines), lines
        if code == 130:
            assert lines == ["lsg: interrupted"]
        else:  # it had finished
            assert code == 1 and len(lines) == 1 and lines[0].startswith("lsg: error:"), lines
        codes.append(code)
    assert codes.count(130) >= 3, codes


def test_importing_adapters_leaves_ctrl_c_to_the_importer() -> None:
    """A library user (a notebook, a test run) keeps Python's own KeyboardInterrupt."""
    done = subprocess.run(
        [sys.executable, "-c", "import signal, adapters, adapters._cli; "
         "assert signal.getsignal(signal.SIGINT) is signal.default_int_handler; print('ok')"],
        capture_output=True, text=True, check=False, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def _failing_import(cause: BaseException | None) -> None:
    try:
        raise cause if cause is not None else RuntimeError("a bug in an extension's init")
    except BaseException as exc:
        raise ImportError("initialization failed") from exc


@pytest.mark.parametrize(("cause", "code"), [(KeyboardInterrupt(), 130), (None, 70)])
def test_an_extension_init_cut_short_by_ctrl_c_is_an_interrupt(
        cause: BaseException | None, code: int, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """pybind11 modules (open3d, cv2, matplotlib) turn a Ctrl-C during their import into
    ``ImportError: initialization failed`` raised from it: that is an interrupt (130), while
    the same error from anything else stays an internal error (70)."""
    from adapters import _cli

    monkeypatch.delenv("LSG_DEBUG", raising=False)
    monkeypatch.setattr(_cli, "build_parser", lambda: _failing_import(cause))
    assert _cli.main(["info", "x"]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert err == (["lsg: interrupted"] if code == 130 else err)
    assert len(err) == 1 and ("internal error" in err[0]) == (code == 70)
