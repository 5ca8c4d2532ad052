"""The ``lsg`` command line, run as a user runs it: a subprocess of the installed script; the
parser tree and the error policy also in-process through ``adapters._cli.main``."""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from adapters import _cli, _cmd_info

LSG = [str(Path(sys.executable).parent / "lsg")]


def lsg(*args: str, cwd: Path | None = None, env: dict[str, str] | None = None
        ) -> subprocess.CompletedProcess[str]:
    env = {**{k: v for k, v in os.environ.items() if k != "LSG_DEBUG"}, **(env or {})}
    return subprocess.run([*LSG, *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=120)


def test_example_info_export_import(tmp_path: Path) -> None:
    mission = tmp_path / "two-car"
    out = lsg("example", "two-car", str(mission))
    assert out.returncode == 0, out.stderr
    assert "Target-I-car-1" in out.stdout and "traversal edge, 9.798 m" in out.stdout
    assert "pruned detections: truck-0" in out.stdout

    info = lsg("info", str(mission), "--json")
    assert info.returncode == 0, info.stderr
    data = json.loads(info.stdout)
    assert data["layers"]["target"] == {"order": 3, "order_union": 3, "size": 3,
                                        "local_graphs": 1}
    assert data["manifest"]["scenario"] == "campus-two-cars"

    assert lsg("export", str(mission), "--parquet", str(tmp_path / "ds")).returncode == 0
    imported = lsg("import", str(tmp_path / "ds"), str(tmp_path / "copy"))
    assert imported.returncode == 0, imported.stderr
    again = json.loads(lsg("info", str(tmp_path / "copy"), "--json").stdout)
    assert again["layers"] == data["layers"]
    assert lsg("migrate", str(mission)).stdout.strip().endswith("up to date")


def test_example_force_replaces_only_missions(tmp_path: Path) -> None:
    mission = tmp_path / "m"
    assert lsg("example", "two-car", str(mission), "--no-images").returncode == 0
    again = lsg("example", "two-car", str(mission))
    assert again.returncode == 1 and "already holds a mission" in again.stderr
    assert lsg("example", "two-car", str(mission), "--force").returncode == 0
    (tmp_path / "notes").mkdir()
    refused = lsg("example", "two-car", str(tmp_path / "notes"), "--force")
    assert refused.returncode == 1 and "not a mission" in refused.stderr
    assert (tmp_path / "notes").is_dir()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("info", "{tmp}/missing"), "no mission at"),
        (("export", "{tmp}/missing", "--parquet", "{tmp}/out"), "no mission at"),
        (("import", "{tmp}/missing", "{tmp}/new"), "not an lsg-db Parquet dataset"),
        (("migrate", "{tmp}/missing"), "no mission at"),
        (("query", "{tmp}/missing", "list targets"), "no mission at"),
        (("console", "{tmp}/missing"), "no mission at"),
        (("sim", "snapshot", "atlantis", "--out", "{tmp}/snap"), "unknown scenario 'atlantis'"),
    ],
)
def test_errors_are_one_line_without_traceback(tmp_path: Path, args: tuple[str, ...],
                                               message: str) -> None:
    out = lsg(*(a.format(tmp=tmp_path) for a in args))
    assert out.returncode == 1
    assert out.stderr.startswith("lsg: error: ") and message in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert out.stdout == ""


@pytest.mark.parametrize("command", ["info", "query"])
def test_json_errors_are_one_object_on_stdout(tmp_path: Path, command: str) -> None:
    out = lsg(command, str(tmp_path / "missing"), "--json")
    assert out.returncode == 1 and out.stderr == ""
    (line,) = out.stdout.splitlines()
    error = json.loads(line)["error"]
    assert error["type"] == "MissionNotFoundError"
    assert error["message"].startswith(f"no mission at {tmp_path / 'missing'}")


def test_usage_errors_exit_2() -> None:
    out = lsg("info")
    assert out.returncode == 2 and "required: MISSION" in out.stderr
    assert lsg("frobnicate").returncode == 2
    bad = lsg("sim", "snapshot", "small-city", "--out", "x", "--pose", "1,2")
    assert bad.returncode == 2 and "--pose must be X,Y,Z,YAW" in bad.stderr
    assert lsg("sim", "snapshot", "small-city", "--out", "x", "--width", "0").returncode == 2


@pytest.mark.parametrize(("args", "listed"), [((), "example"), (("sim",), "snapshot")])
def test_a_bare_group_prints_its_help_and_exits_2(args: tuple[str, ...], listed: str) -> None:
    out = lsg(*args)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.startswith(f"usage: {' '.join(('lsg', *args))} ") and listed in out.stderr
    assert "Traceback" not in out.stderr


def test_version() -> None:
    out = lsg("--version")
    assert out.returncode == 0
    assert out.stdout.strip() == f"lsg {importlib.metadata.version('lsg-db')}"


def test_control_characters_in_errors_are_escaped(tmp_path: Path) -> None:
    out = lsg("info", str(tmp_path / "red\x1b[31mzone\nsecond"))
    assert out.returncode == 1 and "\x1b" not in out.stderr
    assert "red\\x1b[31mzone" in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_engine_mismatch_names_the_fix(tmp_path: Path) -> None:
    from lsg_db import engine_name

    mine = engine_name()
    other = "kuzu" if mine == "ladybug" else "ladybug"
    assert lsg("--engine", other, "example", "two-car", str(tmp_path / "m"),
               "--no-images").returncode == 0
    out = lsg("--engine", mine, "info", str(tmp_path / "m"))
    assert out.returncode == 1 and f"LSG_ENGINE={other}" in out.stderr


def test_engine_is_accepted_after_the_command(tmp_path: Path) -> None:
    from lsg_db import engine_name

    mine = engine_name()
    other = "kuzu" if mine == "ladybug" else "ladybug"
    made = lsg("example", "two-car", str(tmp_path / "m"), "--no-images", "--engine", other)
    assert made.returncode == 0, made.stderr
    manifest = json.loads((tmp_path / "m" / "mission.json").read_text())
    assert manifest["engine"] == other
    assert lsg("info", str(tmp_path / "m"), "--engine", other).returncode == 0
    # after the command wins over before it; and the default (mine) is refused with the fix
    assert lsg("--engine", mine, "info", str(tmp_path / "m"), "--engine", other).returncode == 0
    refused = lsg("info", str(tmp_path / "m"), "--engine", mine)
    assert refused.returncode == 1 and f"LSG_ENGINE={other}" in refused.stderr


def _sigint_as_in_a_terminal() -> None:
    """In the child before exec: SIGINT's default action, as a shell in a terminal gives it.
    A runner started in the background of a script (``make test &``) passes SIGINT on as
    ignored, and Python then installs no handler: the signal would never reach ``lsg``."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_exits_130_with_one_line(two_car_path: Path) -> None:
    """A real SIGINT while ``lsg query`` waits for statements on stdin."""
    env = {k: v for k, v in os.environ.items() if k != "LSG_DEBUG"}
    proc = subprocess.Popen([*LSG, "query", str(two_car_path)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=_sigint_as_in_a_terminal)
    try:
        deadline = time.monotonic() + 20
        wchan = Path(f"/proc/{proc.pid}/wchan")
        while "pipe_read" not in wchan.read_text() and time.monotonic() < deadline:
            time.sleep(0.05)  # until it blocks reading stdin (Python's SIGINT handler is set)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
        assert proc.stdin is not None
        proc.stdin.close()
    assert proc.returncode == 130, err
    assert err.strip() == "lsg: interrupted" and out == ""


def test_a_closed_pipe_ends_quietly(two_car_path: Path) -> None:
    """``lsg query … | head -1``: the reader goes away; no traceback, no 'Exception ignored'."""
    env = {k: v for k, v in os.environ.items() if k != "LSG_DEBUG"}
    statements = ["list features of car-1"] * 60  # far more than a pipe's 64 KiB buffer
    proc = subprocess.Popen([*LSG, "query", str(two_car_path), "--json", *statements],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    assert proc.stdout is not None and proc.stderr is not None
    assert proc.stdout.read(10).startswith(b'{"rows"')
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and err == ""


def test_internal_errors_are_one_line_and_exit_70(monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    def broken(args: argparse.Namespace) -> int:
        return 1 // 0

    monkeypatch.delenv("LSG_DEBUG", raising=False)
    monkeypatch.setattr(_cmd_info, "run", broken)
    assert _cli.main(["info", "somewhere"]) == 70
    err = capsys.readouterr().err
    assert err.startswith("lsg: internal error: ZeroDivisionError: ") and "LSG_DEBUG=1" in err
    monkeypatch.setenv("LSG_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        _cli.main(["info", "somewhere"])


def test_lsg_debug_shows_the_traceback(tmp_path: Path) -> None:
    out = lsg("info", str(tmp_path / "missing"), env={"LSG_DEBUG": "1"})
    assert out.returncode == 1
    assert "Traceback" in out.stderr and "MissionNotFoundError" in out.stderr


# ----------------------------------------------------------------------------- the tree
def _walk() -> list[tuple[str, argparse.ArgumentParser]]:
    return list(_cli.iter_parsers(_cli.build_parser()))


def test_every_command_module_registers_its_commands() -> None:
    names = {path for path, _ in _walk()}
    for expected in ("lsg example", "lsg info", "lsg export", "lsg import", "lsg migrate",
                     "lsg query", "lsg console", "lsg sim snapshot"):
        assert expected in names
    for name in _cli.COMMANDS:  # a module per name, each with register(commands, groups)
        module = importlib.import_module(f"adapters._cmd_{name}")
        assert callable(module.register), name


def test_every_parser_and_argument_has_help_and_every_command_a_handler() -> None:
    """Walks the tree built from every module in ``COMMANDS``, so commands added at merge time
    are checked too."""
    missing: list[str] = []
    for path, parser in _walk():
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                helped = {a.dest for a in action._get_subactions() if a.help}
                missing += [f"{path} {name}: no help=" for name in action.choices
                            if name not in helped]
            elif not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{path}: argument {action.dest!r} has no help text")
        handler = parser.get_default("handler")
        if not callable(handler):
            missing.append(f"{path}: no set_defaults(handler=...)")
        if not subs and path != "lsg" and "--engine" not in parser._option_string_actions:
            missing.append(f"{path}: does not accept --engine after the command")
    assert not missing, "\n".join(missing)


def test_console_script_is_installed() -> None:
    script = shutil.which("lsg", path=str(Path(sys.executable).parent))
    assert script is not None
    out = subprocess.run([script, "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "example" in out.stdout
    assert importlib.metadata.entry_points(group="console_scripts", name="lsg")[
        "lsg"].value == "adapters._cli:main"
