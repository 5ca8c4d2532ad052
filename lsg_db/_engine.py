"""The one place that knows which storage engine runs: ``ladybug`` (default) or ``kuzu``.

Both expose the same Python API and Cypher, but their files are not interchangeable and the two
must never be imported into one process (it crashes). The engine is chosen by the ``engine=``
keyword, else the ``LSG_ENGINE`` environment variable, else ``ladybug``. Every connection is
opened with bounded resources (:class:`EngineConfig`), and every engine error is mapped onto the
project's error tree.
"""

from __future__ import annotations

import importlib
import os
import shlex
import sys
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import pyarrow as pa

from ._cypher_lex import CypherLexError, tokenize_cypher
from ._errors import (
    EngineError,
    LSGError,
    MemoryLimitError,
    MissingExtraError,
    QueryTimeoutError,
    ReadOnlyError,
    RecoveryPendingError,
    ValidationError,
    engine_error,
    recovery_message,
)

__all__ = ["ENGINES", "Engine", "EngineConfig", "Reader", "engine_name", "load_engine",
           "writing_statement"]

ENGINES = ("ladybug", "kuzu")
_EXTRA = {"ladybug": "lsg-db", "kuzu": "lsg-db[kuzu]"}


@dataclass(frozen=True, slots=True)
class EngineConfig:
    """Resource bounds for one open database. The engines' defaults are dangerous (the buffer
    pool takes 80% of RAM, queries never time out), so every database is opened with these.

    Parameters
    ----------
    buffer_pool_mb
        Buffer pool size in MiB.
    max_db_size_gb
        Largest the database may grow, GiB (a power of two; it reserves address space).
    threads
        Threads a query may use.
    query_timeout_s
        Every statement running longer is interrupted and raises ``QueryTimeoutError``.
    var_length_max_depth
        The most hops a variable-length pattern (``-[*1..n]-``) may take.

    :meth:`from_env` reads the defaults from ``LSG_QUERY_TIMEOUT_S``, ``LSG_BUFFER_POOL_MB``,
    ``LSG_THREADS`` and ``LSG_VAR_LENGTH_MAX_DEPTH``; a store opened without ``config=`` uses
    it.
    """

    buffer_pool_mb: int = 512
    max_db_size_gb: int = 64
    threads: int = 2
    query_timeout_s: float = 60.0
    var_length_max_depth: int = 30

    def __post_init__(self) -> None:
        gb = self.max_db_size_gb
        if isinstance(gb, bool) or not isinstance(gb, int) or gb <= 0 or gb & (gb - 1):
            raise ValidationError(f"max_db_size_gb must be a power of two, got {gb!r}",
                                  record="EngineConfig", field="max_db_size_gb")
        for name, low in (("buffer_pool_mb", 16), ("threads", 1), ("var_length_max_depth", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValidationError(f"must be an integer of at least {low}, got {value!r}",
                                      record="EngineConfig", field=name)
        timeout = self.query_timeout_s
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not (
                0.001 <= timeout <= 86400 * 7):
            raise ValidationError(f"must be a number of seconds in [0.001, 604800], got "
                                  f"{timeout!r}", record="EngineConfig", field="query_timeout_s")

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: Any
                 ) -> EngineConfig:
        """The configuration from ``LSG_*`` environment variables (unset ones keep the
        defaults), then ``overrides`` (e.g. a command's ``--timeout``)."""
        env = os.environ if environ is None else environ
        values: dict[str, Any] = {}
        for name, var, kind in _ENV:
            raw = env.get(var)
            if raw is None or not raw.strip():
                continue
            try:
                values[name] = kind(raw.strip())
            except ValueError:
                what = "an integer" if kind is int else "a number"
                raise ValidationError(f"{var}={raw[:40]!r} is not {what}", field=var) from None
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)


_ENV: tuple[tuple[str, str, type[int] | type[float]], ...] = (
    ("query_timeout_s", "LSG_QUERY_TIMEOUT_S", float),
    ("buffer_pool_mb", "LSG_BUFFER_POOL_MB", int),
    ("threads", "LSG_THREADS", int),
    ("var_length_max_depth", "LSG_VAR_LENGTH_MAX_DEPTH", int),
)

#: Statements a read-only database must never run: they write its files (CHECKPOINT leaves an
#: unfinished checkpoint behind, after which no read-only open works) or write or load files
#: elsewhere (COPY ... TO, EXPORT/IMPORT DATABASE, extensions, attached databases).
_WRITING = frozenset({"CHECKPOINT", "COPY", "EXPORT", "IMPORT", "INSTALL", "UNINSTALL",
                      "ATTACH", "DETACH", "USE", "CREATE", "DROP", "ALTER", "MERGE",
                      "SET", "DELETE"})
_PREFIX_WORDS = frozenset({"EXPLAIN", "PROFILE"})


def _statement_heads(query: str) -> list[tuple[str, str]]:
    """(first keyword, second keyword) of each ``;``-separated statement of ``query``, upper
    case; strings, quoted names and comments are skipped, never split."""
    try:
        tokens = tokenize_cypher(query)
    except CypherLexError as exc:
        # the engine refuses an unclosed string or comment; the statements before it are
        # still judged (the prefix up to where it opened lexes cleanly)
        tokens = tokenize_cypher(query[: exc.start])
    heads: list[tuple[str, str]] = []
    words: list[str] = []
    for token in tokens:
        if token.kind == "punct" and token.text == ";":
            heads.append(_head(words))
            words = []
        elif token.kind == "word":
            words.append(token.text.upper())
        elif token.kind in ("string", "name"):
            words.append("")  # a literal or quoted name is never a keyword
    heads.append(_head(words))
    return heads


def _head(words: list[str]) -> tuple[str, str]:
    words = [w for w in words if w]  # the first words, whatever punctuation is before them
    while words and words[0] in _PREFIX_WORDS:
        words = words[1:]
    return (words[0] if words else "", words[1] if len(words) > 1 else "")


def writing_statement(query: str) -> str | None:
    """The keyword of the first statement in ``query`` that writes files (the database's or
    others'), or None when every statement only reads.

    Examples
    --------
    >>> writing_statement("MATCH (n) RETURN n.id AS checkpoint; CHECKPOINT")
    'CHECKPOINT'
    >>> writing_statement("COPY (MATCH (n) RETURN n) TO '/tmp/x.csv'")
    'COPY'
    >>> writing_statement("MATCH (n:Target) RETURN n.label // CHECKPOINT") is None
    True
    """
    for first, second in _statement_heads(query):
        if first in _WRITING or (first == "LOAD" and second == "EXTENSION"):
            return first if first != "LOAD" else "LOAD EXTENSION"
    return None


_WRITING_WORDS = _WRITING | {"REMOVE", "DETACH", "LOAD"}


def _writing_word(query: str) -> str | None:
    """The first word of ``query`` (strings, quoted names and comments skipped) that names a
    writing clause or statement, or None."""
    try:
        tokens = tokenize_cypher(query)
    except CypherLexError:
        return "a statement with an unterminated string, quoted name or comment"
    for token in tokens:
        if token.kind == "word" and token.text.upper() in _WRITING_WORDS:
            return token.text.upper()
    return None


def engine_name(engine: str | None = None) -> str:
    """Resolve the engine: the argument, else ``$LSG_ENGINE``, else ``"ladybug"``."""
    name = engine or os.environ.get("LSG_ENGINE") or "ladybug"
    name = name.strip().lower()
    if name not in ENGINES:
        raise EngineError(f"unknown storage engine {name!r}; choose one of {', '.join(ENGINES)}")
    return name


def load_engine(name: str) -> ModuleType:
    """Import the engine module, refusing to load the second engine into one process."""
    for other in ENGINES:
        if other != name and other in sys.modules:
            raise EngineError(
                f"this process already loaded the {other!r} engine; {name!r} cannot be loaded "
                f"beside it (the two crash together). Use a separate process, e.g. "
                f"LSG_ENGINE={name} lsg ..."
            )
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise MissingExtraError(
            f"the {name!r} storage engine is not installed: pip install '{_EXTRA[name]}'"
        ) from exc


class Engine:
    """One open database and its single connection.

    lsg-db keeps one writer connection per process and serialises every statement on it with a
    lock (a second concurrent ``BEGIN TRANSACTION`` can crash the engine).
    """

    def __init__(
        self,
        path: Path,
        *,
        name: str,
        read_only: bool,
        config: EngineConfig,
    ) -> None:
        self.name = name
        self.module = load_engine(name)
        self.version: str = getattr(self.module, "__version__", "unknown")
        self.path = path
        self.read_only = read_only
        self.config = config
        self.lock = threading.RLock()
        try:
            self._db = self.module.Database(
                str(path),
                buffer_pool_size=config.buffer_pool_mb * 1024 * 1024,
                max_num_threads=config.threads,
                max_db_size=config.max_db_size_gb * 1024**3,
                read_only=read_only,
            )
            self._conn = self.module.Connection(self._db, num_threads=config.threads)
            self._conn.set_query_timeout(max(1, int(config.query_timeout_s * 1000)))
            self._conn.execute(f"CALL var_length_extend_max_depth={config.var_length_max_depth}")
        except RuntimeError as exc:
            error = engine_error(exc, context=f"opening {path} with {name}")
            if isinstance(error, RecoveryPendingError):
                error = RecoveryPendingError(
                    recovery_message(f"opening {path} with {name}", shlex.quote(str(path.parent))),
                    engine_message=error.engine_message)
            raise error from exc

    def execute(
        self, query: str, params: Mapping[str, Any] | None = None, *, context: str
    ) -> Any:
        """Run one statement (or several, ``;``-separated) under the configured limits; engine
        errors become :class:`LSGError`.

        Raises
        ------
        ReadOnlyError
            The database is open read-only and a statement would write files
            (:func:`writing_statement`); nothing ran.
        QueryTimeoutError, MemoryLimitError
            A statement hit the timeout or the buffer pool; the message names the limit.
        """
        if self.read_only:
            keyword = writing_statement(query)
            if keyword is not None:
                raise ReadOnlyError(
                    f"{context}: {self.path.parent} is open read-only and {keyword} writes "
                    "files; nothing ran (open the mission writable to run it, e.g. "
                    "`lsg query --writable`)")
        with self.lock:
            try:
                if params:
                    return self._conn.execute(query, dict(params))
                return self._conn.execute(query)
            except RuntimeError as exc:
                raise self._limit_error(engine_error(exc, context=context), context) from exc

    def _limit_error(self, error: LSGError, context: str) -> LSGError:
        """Name the limit a statement hit, and how to raise it."""
        cfg = self.config
        if not isinstance(error, EngineError):
            return error
        text = error.engine_message
        if "buffer pool is full" in text or "Unable to allocate memory" in text:
            return MemoryLimitError(
                f"{context}: the statement needed more memory than the "
                f"buffer pool of {cfg.buffer_pool_mb} MiB (raise it with "
                "EngineConfig(buffer_pool_mb=...) or LSG_BUFFER_POOL_MB, or narrow the query)",
                engine_message=text)
        if isinstance(error, QueryTimeoutError):
            return QueryTimeoutError(
                f"{context}: the statement ran past the query timeout of "
                f"{cfg.query_timeout_s:g} s and was interrupted (raise it with "
                "EngineConfig(query_timeout_s=...) or LSG_QUERY_TIMEOUT_S, or narrow the "
                "query)", engine_message=text)
        return error

    def arrow(
        self, query: str, params: Mapping[str, Any] | None = None, *, context: str
    ) -> pa.Table:
        """Run a query and return its rows as an Arrow table."""
        result = self.execute(query, params, context=context)
        if not result.get_column_names():  # a statement without RETURN: the engine's Arrow
            return pa.table({})  # conversion divides by the column count
        try:
            table: pa.Table = result.get_as_arrow()
        except RuntimeError as exc:
            raise engine_error(exc, context=context) from exc
        return table

    def rows(
        self, query: str, params: Mapping[str, Any] | None = None, *, context: str
    ) -> list[list[Any]]:
        """Run a query and return its rows as lists."""
        rows: list[list[Any]] = self.execute(query, params, context=context).get_all()
        return rows

    def run_script(self, statements: list[str], *, context: str) -> None:
        """Run statements one by one inside one transaction; all or nothing."""
        with self.lock:
            self.execute("BEGIN TRANSACTION", context=context)
            try:
                for statement in statements:
                    self.execute(statement, context=f"{context}: {statement[:60]!r}")
            except LSGError:
                self.rollback_quietly()
                raise
            self.execute("COMMIT", context=context)

    def rollback_quietly(self) -> None:
        """Roll back after a failed statement. The engine has usually rolled back by itself
        already (then ROLLBACK reports "no active transaction", which is expected)."""
        try:
            self._conn.execute("ROLLBACK")
        except RuntimeError as exc:
            if "No active transaction" not in str(exc):
                raise engine_error(exc, context="rolling back") from exc

    def interrupt(self) -> None:
        """Interrupt the statement running on the connection (call it from another thread:
        it does not wait for the lock); it then fails with "Interrupted". No-op when idle."""
        self._conn.interrupt()

    def reader(self) -> Reader:
        """A second connection to this database for read-only statements that run beside the
        main connection's (the mirror rebuild's bulk scans on two threads). Close it before
        the engine; it refuses writing statements whatever the database's mode."""
        return Reader(self)

    def close(self) -> None:
        with self.lock:
            self._conn.close()
            self._db.close()


class Reader:
    """A read-only side connection of an :class:`Engine` (see :meth:`Engine.reader`): its own
    lock, the engine's limits, the same error mapping; never a transaction."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.lock = threading.RLock()
        config = engine.config
        try:
            self._conn = engine.module.Connection(engine._db, num_threads=config.threads)
            self._conn.set_query_timeout(max(1, int(config.query_timeout_s * 1000)))
        except RuntimeError as exc:
            raise engine_error(exc, context=f"opening a read connection to {engine.path}") \
                from exc

    def execute(self, query: str, *, context: str) -> Any:
        """Run one read-only statement; engine errors become :class:`LSGError`.

        Raises
        ------
        ReadOnlyError
            A word of the statement (outside strings, quoted names and comments) is a clause
            that writes (``CREATE``, ``SET``, ``DELETE`` ...) or a statement that writes files;
            nothing ran. Stricter than :meth:`Engine.execute`'s check of each statement's first
            keyword: the database may be writable, and this connection must never write.
        """
        keyword = _writing_word(query)
        if keyword is not None:
            raise ReadOnlyError(f"{context}: a read connection runs reads only, not {keyword}; "
                                "nothing ran")
        with self.lock:
            try:
                return self._conn.execute(query)
            except RuntimeError as exc:
                raise self.engine._limit_error(engine_error(exc, context=context),
                                               context) from exc

    def close(self) -> None:
        with self.lock:
            self._conn.close()

    def __enter__(self) -> Reader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
