"""The DSL console (``lsg console MISSION``) and the output of ``lsg query``.

The console is a prompt_toolkit prompt with a history file (``$LSG_HISTORY``, default
``~/.local/state/lsg/history``), completion of keywords (the LALR parser's accepted tokens at the
cursor) and of the mission's labels, syntax highlighting that marks where a statement stops
parsing, and results as rich tables. Dot-commands: ``.help``, ``.schema``, ``.cypher
<question>``, ``.refresh``, ``.quit``.

A mission that another process is still writing is opened read-only and reopened whenever its
database files change (and on ``.refresh``): ladybug lets readers open a mission while a writer
holds it; kuzu locks the file against every other process, so with kuzu the console can only
open a mission nobody is writing.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, TypeVar

import dsl
from lsg_db import EngineConfig, LSGError, MissionLockedError, MissionStore

from ._planning import HierarchicalPathPlanner

if TYPE_CHECKING:
    import argparse

__all__ = [
    "MissionHandle",
    "history_path",
    "iter_statements",
    "numbered_statements",
    "open_handle",
    "print_error",
    "print_result",
    "run_console",
    "run_statement",
]

HELP = """\
Statements (keywords in any case; labels as the mission spells them):
  visit front-bumper-1 in Level-0 of car-1     terminal nodes for the planner
  visit Target-D-car-0 | visit car-1/Level-0/front-bumper-1 | go to car-1
  inspect car-0 | return to base
  list targets [where class = car and confidence > 0.8] [limit N]
  list levels|poses|features of <ref> [where …]     count … (same forms)
  show <ref> | nearest <class> [to <ref>|to robot] [where …]
  path to <ref>                                plan without moving (with the straight,
                                               unplanned approach from the robot)
  … as of <t>                                  any statement but cypher, at mission time t
  cypher <text>                                one Cypher statement: reads (MATCH, WITH,
                                               UNWIND, RETURN ...); writes with --writable;
                                               never LOAD FROM, COPY, CALL, schema changes
Filters: class, status, confidence, area, label, utility (=, !=, <, <=, >, >=, in (…)),
  distance [to <ref>|to robot] < metres; combine with and, or, not, ( ).
  'robot' is the base unless the console was given --robot X,Y,Z.
Console: .help  .schema  .cypher <question>  .refresh  .quit (or Ctrl-D);
  Ctrl-C cancels the running statement and keeps the console."""


def history_path() -> Path:
    """Where the console keeps its history: ``$LSG_HISTORY`` or ``~/.local/state/lsg/history``."""
    env = os.environ.get("LSG_HISTORY")
    if env:
        return Path(env).expanduser()
    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "lsg" / "history"


# ----------------------------------------------------------------------------- the mission
class MissionHandle:
    """A mission opened for the console: reopened when its files change or on request.

    Read-only by default; ``writable`` opens it read-write (taking the writer lock) and lets
    ``cypher`` statements write.
    """

    def __init__(self, path: str | os.PathLike[str], *, engine: str | None = None,
                 writable: bool = False, robot: Sequence[float] | None = None,
                 timeout: float | None = None) -> None:
        self.path = Path(path)
        self.engine = engine
        self.writable = writable
        self.robot = robot
        #: Seconds a query may run (``--timeout``); None keeps the engine configuration's.
        self.timeout = timeout
        self._store: MissionStore | None = None
        self._session: dsl.Session | None = None
        self._signature: tuple[tuple[str, int, int], ...] = ()

    def _files_signature(self) -> tuple[tuple[str, int, int], ...]:
        out = []
        try:
            entries = sorted(os.scandir(self.path), key=lambda e: e.name)
        except OSError:
            return ()
        for entry in entries:
            if entry.name.startswith("lsg.db") or entry.name == "mission.json":
                try:
                    st = entry.stat()
                except OSError:
                    continue
                out.append((entry.name, st.st_mtime_ns, st.st_size))
        return tuple(out)

    def _open(self) -> MissionStore:
        signature = self._files_signature()
        try:
            config = EngineConfig.from_env(query_timeout_s=self.timeout)
            store = MissionStore.open(self.path, read_only=not self.writable, engine=self.engine,
                                      config=config)
        except MissionLockedError as exc:
            if not self.writable and (self.engine or os.environ.get("LSG_ENGINE", "")).lower() \
                    == "kuzu":
                raise MissionLockedError(
                    f"{exc} — kuzu locks a mission against every other process while it is "
                    "being written; to read a mission that is still being written use the "
                    "ladybug engine (the default)") from None
            raise
        self._signature = signature
        return store

    def session(self) -> dsl.Session:
        """The session on the mission as it is now (reopened if its files changed)."""
        if self._store is not None and not self.writable and \
                self._files_signature() != self._signature:
            self.refresh()
        if self._store is None:
            self._store = self._open()
            self._session = dsl.Session(self._store, writable=self.writable, robot=self.robot,
                                        planner=HierarchicalPathPlanner())
        assert self._session is not None
        return self._session

    def refresh(self) -> None:
        """Close the mission; the next statement reopens it."""
        if self._store is not None:
            self._store.close()
        self._store = None
        self._session = None

    def close(self) -> None:
        self.refresh()

    def interrupt(self) -> None:
        """Interrupt the engine query running on the mission (from another thread)."""
        if self._store is not None:
            self._store.interrupt()


_T = TypeVar("_T")

#: Seconds to wait, after Ctrl-C, for the interrupted statement to stop before giving up on it.
INTERRUPT_GRACE_S = 10.0


def run_interruptibly(handle: MissionHandle, work: Callable[[], _T]) -> _T:
    """``work()`` in a worker thread, so that Ctrl-C can cancel the engine query it runs.

    The main thread waits; on Ctrl-C it interrupts the engine (``MissionStore.interrupt``),
    waits until the worker has stopped (the store is usable again) and raises
    :class:`KeyboardInterrupt`. Work in Python (resolving, planning) is not cut short: its
    result is dropped when it ends; after :data:`INTERRUPT_GRACE_S` seconds the wait is
    given up (the worker is a daemon thread: ``lsg query`` exits regardless).
    """
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["value"] = work()
        except BaseException as exc:  # handed to the main thread below
            box["error"] = exc

    worker = threading.Thread(target=target, name="lsg-statement", daemon=True)
    worker.start()
    give_up: float | None = None  # when to stop waiting for an interrupted worker
    while worker.is_alive():
        try:
            worker.join(0.05)
        except KeyboardInterrupt:
            if give_up is None:
                give_up = time.monotonic() + INTERRUPT_GRACE_S
        if give_up is not None:
            if time.monotonic() > give_up:
                break  # it does not stop (Python work, or stuck): leave it, do not hang
            # again and again: the engine drops an interrupt that comes while the query is
            # still compiling, and a statement may run several queries
            handle.interrupt()
    if give_up is not None:
        raise KeyboardInterrupt
    if "error" in box:
        raise box["error"]
    value: _T = box["value"]
    return value


def open_handle(args: argparse.Namespace) -> MissionHandle:
    """The mission that ``lsg console``'s or ``lsg query``'s arguments name, opened: an error
    opening it raises here, before any statement runs."""
    handle = MissionHandle(args.mission, engine=getattr(args, "engine", None),
                           writable=args.writable, robot=args.robot,
                           timeout=getattr(args, "timeout", None))
    handle.session()
    return handle


# ----------------------------------------------------------------------------- output
def _fmt(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return "(" + ", ".join(_fmt(v) for v in value) + ")"
    return str(value)


def print_result(result: dsl.Result, out: IO[str] | None = None, *, as_json: bool = False,
                 color: bool | None = None) -> None:
    """Print a result: a rich table (or the ``--json`` object)."""
    from rich.console import Console
    from rich.table import Table

    out = out or sys.stdout
    if as_json:
        out.write(json.dumps(result.to_json()) + "\n")
        return
    console = Console(file=out, highlight=False, soft_wrap=False,
                      force_terminal=color, no_color=color is False,
                      width=None if out.isatty() else 160)
    if isinstance(result, dsl.TerminalResult):
        table = Table(title="terminal nodes", show_header=True, title_justify="left")
        table.add_column("layer")
        table.add_column("node")
        for layer, node in result.to_json()["terminal"].items():  # the base as the agent
            table.add_row(layer, node or "–")
        console.print(table)
        return
    rows = result.rows
    caption = f"{len(rows)} row{'' if len(rows) == 1 else 's'}"
    if isinstance(result, dsl.RouteResult):
        straight = sum(r["length"] for r in rows if not r["planned"])
        caption = (f"{result.total_length:.2f} m in all: {result.route.length:.2f} m planned "
                   f"along the graph, {straight:.2f} m straight (unplanned)")
    table = Table(show_header=True, caption=caption, caption_justify="left")
    for column in result.columns:
        table.add_column(column, overflow="fold")
    for row in rows:
        table.add_row(*(_fmt(row.get(c)) for c in result.columns))
    console.print(table)


def print_error(exc: LSGError, out: IO[str] | None = None, *, as_json: bool = False,
                prefix: str = "error: ") -> None:
    """One clear line (or, for a statement's error, the line and a caret under it).

    With ``as_json`` one object ``{"error": {"type", "message", "kind", "line", "column",
    ...}}``: the ``type`` and ``message`` of every ``lsg`` error, the statement's position.

    >>> print_error(dsl.QueryError("no target 'car-7'"), sys.stdout, as_json=True)
    {"error": {"type": "QueryError", "kind": "QueryError", "message": "no target 'car-7'", \
"line": null, "column": null}}
    """
    out = out or sys.stderr
    if as_json:
        body = dsl.error_to_json(exc)
        body["error"] = {"type": type(exc).__name__, **body["error"]}
        out.write(json.dumps(body) + "\n")
        return
    if isinstance(exc, dsl.QueryError):
        out.write(f"{prefix}{exc.render()}\n")
    else:  # the engine's messages may quote the statement: cut what is long
        out.write(f"{prefix}{dsl.clip_words(str(exc))}\n")


def print_schema(store: MissionStore, out: IO[str] | None = None) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(file=out or sys.stdout, highlight=False)
    schema = store.schema
    table = Table(title=f"schema v{schema.version} ({store.engine})", title_justify="left")
    table.add_column("table")
    table.add_column("kind")
    table.add_column("properties", overflow="fold")
    for name, cols in schema.node_tables().items():
        if name == "LSGMeta":
            continue
        table.add_row(name, "node", ", ".join(f"{c} {t}" for c, t in cols))
    for name, cols in schema.rel_tables().items():
        table.add_row(name, "rel", ", ".join(f"{c} {t}" for c, t in cols))
    console.print(table)


# ----------------------------------------------------------------------------- statements
def run_statement(handle: MissionHandle, text: str, *, out: IO[str], err: IO[str],
                  as_json: bool = False, prefix: str = "error: ", line_offset: int = 0) -> bool:
    """Run one statement or console command; True when it succeeded.

    A statement's error is printed (to ``err``, or as JSON to ``out``; ``prefix`` starts the
    line) and gives False; the next statement runs as if nothing happened. ``line_offset``
    is the number of lines before the statement in its script (errors give the script's line).
    The statement runs in a worker thread: Ctrl-C cancels its engine query and raises
    :class:`KeyboardInterrupt` once the mission is usable again (:func:`run_interruptibly`).

    >>> handle = MissionHandle(store.path)
    >>> run_statement(handle, "count poses of car-1", out=sys.stdout, err=sys.stdout,
    ...               as_json=True)
    {"rows": [{"count": 22}]}
    True
    >>> run_statement(handle, "visit car-7", out=sys.stdout, err=sys.stdout)
    error: line 1, column 7: no node labelled 'car-7' in this mission (did you mean 'car-1', \
'car-0'?)
      visit car-7
            ^^^^^
    False
    >>> handle.close()
    """
    line = text.rstrip()  # leading blanks stay: columns count from the line's start
    if not line.strip():
        return True
    try:
        if line.lstrip().startswith("."):
            return _dot(handle, line.strip(), out=out, err=err)
        session = handle.session()
        result = run_interruptibly(handle, lambda: session.run(line))
        if isinstance(result.statement, dsl.Cypher) and dsl.is_write(result.statement.text):
            handle.refresh()  # the in-memory graph no longer matches the database
        print_result(result, out, as_json=as_json)
        out.flush()  # each statement's answer as soon as it is there (``lsg query | jq``)
        return True
    except LSGError as exc:
        if isinstance(exc, dsl.QueryError):
            exc.line_offset = line_offset
        print_error(exc, err if not as_json else out, as_json=as_json, prefix=prefix)
        return False


def _dot(handle: MissionHandle, line: str, *, out: IO[str], err: IO[str]) -> bool:
    command, _, rest = line.partition(" ")
    if command == ".help":
        out.write(HELP + "\n")
    elif command == ".schema":
        print_schema(handle.session().store, out)
    elif command == ".refresh":
        handle.refresh()
        store = handle.session().store
        out.write(f"reopened {store.path} (t_last = {store.t_last:g})\n")
    elif command == ".cypher":
        if not rest.strip():
            err.write("error: .cypher needs a question, e.g. .cypher list targets\n")
            return False
        out.write(handle.session().explain(rest.strip()).render() + "\n")
    elif command in (".quit", ".exit"):
        raise EOFError
    else:
        err.write(f"error: unknown console command {command!r}; try .help\n")
        return False
    return True


def iter_statements(stream: Iterable[str]) -> Iterator[str]:
    """Statements from a script: one a line; blank lines and ``#`` comments are skipped."""
    for _, line in numbered_statements(stream):
        yield line.strip()


def numbered_statements(stream: Iterable[str]) -> Iterator[tuple[int, str]]:
    """Statements from a script with their 1-based line numbers; blank lines and ``#``
    comments are skipped, leading blanks kept (so error columns are the script's)."""
    for number, raw in enumerate(stream, start=1):
        line = raw.rstrip("\r\n")
        if line.strip() and not line.lstrip().startswith("#"):
            yield number, line


# ----------------------------------------------------------------------------- the console
def run_console(handle: MissionHandle) -> int:
    """The interactive console; returns when the user quits (Ctrl-D, ``.quit``)."""
    from prompt_toolkit import PromptSession
    from prompt_toolkit.completion import CompleteEvent, Completer, Completion
    from prompt_toolkit.document import Document
    from prompt_toolkit.formatted_text import StyleAndTextTuples
    from prompt_toolkit.history import FileHistory, History, InMemoryHistory
    from prompt_toolkit.lexers import Lexer
    from prompt_toolkit.styles import Style

    class DSLCompleter(Completer):
        def get_completions(self, document: Document,
                            complete_event: CompleteEvent) -> Iterator[Completion]:
            text = document.text_before_cursor
            if text.lstrip().startswith("."):
                return
            try:
                session = handle.session()
                found = dsl.complete(text, session.labels, session.classes)
            except LSGError:
                return
            for c in found:
                yield Completion(c.text, start_position=c.start, display_meta=c.kind)

    class DSLLexer(Lexer):
        def lex_document(self, document: Document) -> Any:
            lines = document.lines

            def get_line(i: int) -> StyleAndTextTuples:
                text = lines[i] if i < len(lines) else ""
                if text.lstrip().startswith("."):
                    return [("class:command", text)]
                return [(f"class:{kind}", piece) for kind, piece in dsl.highlight(text)]

            return get_line

    style = Style.from_dict({
        "keyword": "bold ansiblue", "name": "ansigreen", "string": "ansigreen",
        "number": "ansimagenta", "operator": "", "cypher": "ansicyan", "space": "",
        "error": "bg:ansired ansiwhite", "command": "ansiyellow",
    })
    history: History
    path = history_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch(exist_ok=True)
        history = FileHistory(str(path))
    except OSError:
        history = InMemoryHistory()
    prompt: PromptSession[str] = PromptSession(
        history=history, completer=DSLCompleter(), lexer=DSLLexer(), style=style,
        complete_while_typing=False)
    store = handle.session().store
    sys.stdout.write(f"lsg console — mission {store.mission_id} ({store.engine}, "
                     f"{'read-write' if handle.writable else 'read-only'}); .help for help, "
                     "Ctrl-D to quit\n")
    sys.stdout.flush()
    while True:
        try:
            text = prompt.prompt("lsg> ")
        except KeyboardInterrupt:
            continue
        except EOFError:
            break
        try:
            run_statement(handle, text, out=sys.stdout, err=sys.stdout)
        except EOFError:
            break
        except KeyboardInterrupt:  # Ctrl-C while a statement ran: cancelled, the session stays
            sys.stdout.write("interrupted: the statement was cancelled (Ctrl-D quits)\n")
        sys.stdout.flush()
    return 0
