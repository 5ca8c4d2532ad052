"""The ``lsg`` command line: one parser tree, one error policy.

Each command lives in a module ``adapters/_cmd_<name>.py`` that defines
``register(commands, groups)``: ``commands`` is the root's sub-parsers, ``groups["sim"]`` the
sub-parsers of ``lsg sim``. Each parser it adds has ``help=`` text for itself and every argument
and ``set_defaults(handler=fn)`` with ``fn(args) -> int`` (the exit code). :data:`COMMANDS` lists
the modules; adding a command is adding its name there.

Error policy (:func:`main`), see ``docs/architecture.md#command-line``:

- a project error (any exception whose class is defined in ``lsg_db``, ``dsl``, ``planner``,
  ``sim`` or ``adapters``, in practice :class:`lsg_db.LSGError` and ``sim.SimError``) or an
  :class:`OSError` prints one line ``lsg: error: <message>`` on stderr, or, when the command's
  ``--json`` is set, one object ``{"error": {"type": ..., "message": ...}}`` on stdout; exit 1;
- a usage error (argparse) prints the usage and exits 2; so does a bare ``lsg`` or ``lsg sim``,
  after printing its help on stderr (no command ran: a script must not take it for success);
- Ctrl-C prints ``lsg: interrupted`` and exits 130; a closed stdout pipe exits 141 quietly;
- anything else is a bug: ``lsg: internal error: …`` and exit 70 (``EX_SOFTWARE``);
- ``LSG_DEBUG=1`` lets every exception through with its traceback.

>>> main(["--version"])  # doctest: +ELLIPSIS
lsg ...
0
>>> main(["info", str(tmp / "nowhere")])
1
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import json
import os
import sys
import unicodedata
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

__all__ = ["COMMANDS", "ENGINES", "build_parser", "iter_parsers", "main"]

#: The command modules, ``adapters/_cmd_<name>.py``, in the order their commands are listed.
COMMANDS: tuple[str, ...] = (
    "example",
    "info",
    "export",
    "import",
    "migrate",
    "verify",
    "query",
    "console",
    "sim",
    "spot",
    "perception",
    "mission",
    "report",
    "viz",
    "fleet",
)

#: The storage engines ``--engine`` accepts.
ENGINES: tuple[str, ...] = ("ladybug", "kuzu")

#: Parent commands whose sub-commands several modules add: name -> help text.
_GROUPS: dict[str, str] = {
    "sim": "pybullet simulator tools (needs the sim extra)",
}

_PROJECT_PACKAGES = frozenset({"lsg_db", "dsl", "planner", "sim", "adapters"})
_EX_SOFTWARE = 70
_ENGINE_HELP = "storage engine (default: $LSG_ENGINE or ladybug); also accepted {where} the command"


def _version() -> str:
    try:
        return importlib.metadata.version("lsg-db")
    except importlib.metadata.PackageNotFoundError:  # run from a source tree, not installed
        return "unknown (not installed)"


def _help_handler(parser: argparse.ArgumentParser) -> Callable[[argparse.Namespace], int]:
    """The handler of a parser that only groups commands: its help on stderr, exit 2."""

    def show_help(args: argparse.Namespace) -> int:
        parser.print_help(sys.stderr)
        return 2

    return show_help


class _Groups(Mapping[str, "argparse._SubParsersAction[argparse.ArgumentParser]"]):
    """``groups`` of ``register``: a group's parser is made when a module first asks for it, so
    it is listed where its first sub-command is and an empty group never shows."""

    def __init__(self, commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
        self._commands = commands
        self._made: dict[str, argparse._SubParsersAction[argparse.ArgumentParser]] = {}

    def __getitem__(self, name: str) -> argparse._SubParsersAction[argparse.ArgumentParser]:
        if name not in self._made:
            if name not in _GROUPS:
                raise KeyError(f"no command group {name!r}; groups are {sorted(_GROUPS)}")
            group = self._commands.add_parser(name, help=_GROUPS[name],
                                              description=f"lsg {name}: {_GROUPS[name]}.")
            group.set_defaults(handler=_help_handler(group))
            self._made[name] = group.add_subparsers(
                title="commands", dest=f"{name}_command", metavar="COMMAND")
        return self._made[name]

    def __iter__(self) -> Iterator[str]:
        return iter(_GROUPS)

    def __len__(self) -> int:
        return len(_GROUPS)


def iter_parsers(parser: argparse.ArgumentParser, path: str = "lsg"
                 ) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Every parser of the tree under ``parser``, with its command path (``"lsg sim snapshot"``)."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from iter_parsers(sub, f"{path} {name}")


def build_parser() -> argparse.ArgumentParser:
    """The whole ``lsg`` parser tree, with every module of :data:`COMMANDS` registered."""
    parser = argparse.ArgumentParser(
        prog="lsg",
        description="Layered Semantic Graph missions: build, inspect, query, export.",
        epilog="Run 'lsg COMMAND --help' for a command's options. LSG_DEBUG=1 shows tracebacks.")
    parser.add_argument("--version", action="version", version=f"lsg {_version()}",
                        help="print the version of lsg-db and exit")
    parser.add_argument("--engine", choices=ENGINES, default=None,
                        help=_ENGINE_HELP.format(where="after"))
    parser.set_defaults(handler=_help_handler(parser))
    commands = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND")
    groups = _Groups(commands)
    for name in COMMANDS:
        module = importlib.import_module(f"adapters._cmd_{name}")
        module.register(commands, groups)
    for _, sub in iter_parsers(parser):
        is_leaf = not any(isinstance(a, argparse._SubParsersAction) for a in sub._actions)
        if sub is not parser and is_leaf and "--engine" not in sub._option_string_actions:
            # SUPPRESS: an --engine before the command is kept unless one after overrides it
            sub.add_argument("--engine", choices=ENGINES, default=argparse.SUPPRESS,
                             help=_ENGINE_HELP.format(where="before"))
    return parser


def _parse(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """``parse_args``, except that a command may collect positionals given after its options.

    argparse gives a ``nargs="*"`` positional only the words before the first option, so
    ``lsg query M --json "list targets"`` would be a usage error. A command that sets
    ``set_defaults(more_positionals="dest")`` gets such trailing words appended to
    ``args.dest``; any other leftover is the usual usage error.
    """
    args, extras = parser.parse_known_args(argv)
    dest = getattr(args, "more_positionals", None)
    unknown = extras if dest is None else [e for e in extras if e.startswith("-")]
    if unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    if extras and dest is not None:
        getattr(args, dest).extend(extras)
    return args


# ----------------------------------------------------------------------------- errors
def _is_project_error(exc: BaseException) -> bool:
    return any(cls.__module__.split(".")[0] in _PROJECT_PACKAGES for cls in type(exc).__mro__)


def _one_line(text: str) -> str:
    """The message on one line, control characters escaped (a label may hold anything)."""
    text = " | ".join(part.strip() for part in text.strip().splitlines() if part.strip())
    return "".join(c if unicodedata.category(c) != "Cc" else f"\\x{ord(c):02x}" for c in text)


def _message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and not _is_project_error(exc) and exc.strerror:
        where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        return f"{exc.strerror}: {where}" if where else exc.strerror
    return str(exc) or type(exc).__name__


def _report(exc: BaseException, args: argparse.Namespace | None, *, internal: bool) -> None:
    message = _one_line(_message(exc))
    if args is not None and getattr(args, "json", False) is True:
        print(json.dumps({"error": {"type": type(exc).__name__, "message": message}}),
              flush=True)
        return
    if internal:
        print(f"lsg: internal error: {type(exc).__name__}: {message} (a bug; rerun with "
              "LSG_DEBUG=1 for the traceback and report it)", file=sys.stderr)
    else:
        print(f"lsg: error: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``lsg``; returns the exit code (see the module's error policy).

    Parameters
    ----------
    argv
        The arguments after the program name; default ``sys.argv[1:]``.
    """
    debug = bool(os.environ.get("LSG_DEBUG"))
    args: argparse.Namespace | None = None
    try:
        try:
            args = _parse(build_parser(), argv)
        except SystemExit as exc:  # --help, --version (0) and usage errors (2)
            return exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 2
        handler: Callable[[argparse.Namespace], Any] = args.handler
        return int(handler(args))
    except KeyboardInterrupt:
        if debug:
            raise
        print("\nlsg: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`lsg query … | head`): nothing more can be said on stdout
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:
        if debug:
            raise
        known = _is_project_error(exc) or isinstance(exc, OSError)
        _report(exc, args, internal=not known)
        return 1 if known else _EX_SOFTWARE


if __name__ == "__main__":
    sys.exit(main())
