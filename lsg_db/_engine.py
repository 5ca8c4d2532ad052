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
import sys
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import pyarrow as pa

from ._errors import EngineError, LSGError, MissingExtraError, engine_error

__all__ = ["ENGINES", "Engine", "EngineConfig", "engine_name", "load_engine"]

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
        A query running longer is interrupted and raises ``QueryTimeoutError``.
    """

    buffer_pool_mb: int = 512
    max_db_size_gb: int = 64
    threads: int = 2
    query_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        gb = self.max_db_size_gb
        if gb <= 0 or gb & (gb - 1):
            raise ValueError(f"max_db_size_gb must be a power of two, got {gb}")
        if self.buffer_pool_mb < 16 or self.threads < 1 or self.query_timeout_s <= 0:
            raise ValueError(f"invalid engine configuration {self}")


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
            self._conn.set_query_timeout(int(config.query_timeout_s * 1000))
        except RuntimeError as exc:
            raise engine_error(exc, context=f"opening {path} with {name}") from exc

    def execute(
        self, query: str, params: Mapping[str, Any] | None = None, *, context: str
    ) -> Any:
        """Run one statement; engine errors become :class:`LSGError`."""
        with self.lock:
            try:
                if params:
                    return self._conn.execute(query, dict(params))
                return self._conn.execute(query)
            except RuntimeError as exc:
                raise engine_error(exc, context=context) from exc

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

    def close(self) -> None:
        with self.lock:
            self._conn.close()
            self._db.close()
