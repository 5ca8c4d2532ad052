"""Helpers of the Spot tests (no tests here): start and stop ``lsg sim spot-server``.

Loaded by file path by the ``test_spot_*`` modules; loopback addresses only.
"""

from __future__ import annotations

import contextlib
import io
import re
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

LINE = re.compile(r"^spot-server listening on 127\.0\.0\.1:(\d+) ca=(.+)$")


def _lsg_knows_spot_server() -> bool:
    """Whether ``lsg`` itself has ``sim spot-server`` (once the integrator wired it)."""
    from adapters._cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            main(["sim", "spot-server", "--help"])
        except SystemExit as exc:
            return exc.code == 0
    return False


def command(args: list[str]) -> list[str]:
    """The command line of ``lsg sim spot-server ARGS`` (via the module until it is wired)."""
    if _lsg_knows_spot_server():
        return [sys.executable, "-c", "import sys; from adapters._cli import main; "
                "sys.exit(main(sys.argv[1:]))", "sim", "spot-server", *args]
    return [sys.executable, "-m", "adapters._cmd_spot", *args]


@dataclass
class Server:
    """A running server process."""

    proc: subprocess.Popen[str]
    port: int
    ca: Path
    line: str

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(10)


def start(scenario: str, certs: Path, *, port: int = 0, extra: tuple[str, ...] = (),
          timeout: float = 60.0) -> Server:
    """Start a server and wait for its one line."""
    args = [scenario, "--port", str(port), "--certs", str(certs), "--time-scale", "20", *extra]
    proc = subprocess.Popen(command(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    box: list[str] = []
    reader = threading.Thread(target=lambda: box.append(proc.stdout.readline()  # type: ignore[union-attr]
                                                        ), daemon=True)
    reader.start()
    reader.join(timeout)
    line = box[0].rstrip("\n") if box else ""
    m = LINE.match(line)
    if m is None:
        proc.kill()
        _, err = proc.communicate(timeout=10)
        raise RuntimeError(f"spot-server did not start: stdout {line!r}, stderr {err[-2000:]!r}")
    return Server(proc, int(m.group(1)), Path(m.group(2)), line)

