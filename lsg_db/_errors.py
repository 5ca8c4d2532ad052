"""The project's one error tree.

Every error that lsg-db raises on purpose is an :class:`LSGError`. Each subclass also subclasses
the builtin exception a Python user would reach for (``ValueError``, ``KeyError``,
``FileNotFoundError`` ...), so ``except ValueError`` keeps working. The storage engines raise bare
``RuntimeError`` with a prefix; :func:`engine_error` maps those onto this tree.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

__all__ = [
    "CypherError",
    "CypherSyntaxError",
    "DuplicateLabelError",
    "EngineError",
    "EngineMismatchError",
    "LSGError",
    "MemoryLimitError",
    "MissingExtraError",
    "MissionExistsError",
    "MissionLockedError",
    "MissionNotFoundError",
    "QueryLimitError",
    "QueryTimeoutError",
    "ReadOnlyError",
    "RecoveryPendingError",
    "SchemaVersionError",
    "StatusTransitionError",
    "TransactionError",
    "UnknownNodeError",
    "ValidationError",
    "close_matches",
    "engine_error",
    "recovery_message",
]


class LSGError(Exception):
    """Root of every error lsg-db raises on purpose.

    Parameters
    ----------
    message
        One line saying what was wrong and where.
    suggestions
        Names the user may have meant (did-you-mean), best first.
    """

    def __init__(self, message: str, *, suggestions: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.message = message
        self.suggestions: tuple[str, ...] = tuple(suggestions)

    def __str__(self) -> str:
        if self.suggestions:
            return f"{self.message} (did you mean {', '.join(map(repr, self.suggestions))}?)"
        return self.message


class ValidationError(LSGError, ValueError):
    """A record or a write is invalid; nothing was written.

    Attributes
    ----------
    record
        The kind of record (``"Target"``, ``"PoseEdge"`` ...) that failed, if any.
    field
        The attribute that was wrong, if one was.
    """

    def __init__(
        self,
        message: str,
        *,
        record: str | None = None,
        field: str | None = None,
        suggestions: Sequence[str] = (),
    ) -> None:
        where = ".".join(part for part in (record, field) if part)
        super().__init__(f"{where}: {message}" if where else message, suggestions=suggestions)
        self.record = record
        self.field = field


class DuplicateLabelError(ValidationError):
    """A label is already taken in its local graph."""


class StatusTransitionError(ValidationError):
    """A target status change that the LSG rules do not allow (e.g. pruned -> inspected)."""


class UnknownNodeError(LSGError, KeyError):
    """A node id that the mission does not hold."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return LSGError.__str__(self)


class MissionNotFoundError(LSGError, FileNotFoundError):
    """No mission directory (or no manifest in it) at the given path."""


class MissionExistsError(LSGError, FileExistsError):
    """A mission is being created where one already is."""


class MissionLockedError(LSGError, BlockingIOError):
    """Another writer holds the mission (another process, or this one)."""


class ReadOnlyError(LSGError, PermissionError):
    """A write was attempted on a mission opened read-only."""


class SchemaVersionError(LSGError, RuntimeError):
    """The mission was written with another schema version."""


class EngineMismatchError(LSGError, RuntimeError):
    """The mission was written by the other storage engine (ladybug vs kuzu)."""


class TransactionError(LSGError, RuntimeError):
    """A transaction was used wrongly (nested, reused after commit, time going backwards)."""


class MissingExtraError(LSGError, ImportError):
    """An optional part of lsg-db needs a package that is not installed."""


class EngineError(LSGError, RuntimeError):
    """The storage engine failed; ``engine_message`` is its own text."""

    def __init__(self, message: str, *, engine_message: str = "") -> None:
        super().__init__(message)
        self.engine_message = engine_message


class CypherError(EngineError):
    """The engine rejected a Cypher statement (binder: unknown table, property, type)."""


class CypherSyntaxError(CypherError, ValueError):
    """The engine could not parse a Cypher statement."""


class QueryLimitError(EngineError):
    """A statement hit one of the resource limits the database was opened with
    (:class:`~lsg_db.EngineConfig`); the message names the limit and how to raise it."""


class QueryTimeoutError(QueryLimitError, TimeoutError):
    """A query ran past the configured timeout and was interrupted."""


class MemoryLimitError(QueryLimitError, MemoryError):
    """A query needed more memory than the configured buffer pool."""


class RecoveryPendingError(EngineError):
    """The database holds an unfinished checkpoint (``lsg.db.wal`` / ``lsg.db.shadow`` beside
    it) that only a read-write open completes; ``lsg verify --repair MISSION`` does it."""


_PREFIXES: tuple[tuple[str, type[EngineError]], ...] = (
    ("Parser exception", CypherSyntaxError),
    ("Binder exception", CypherError),
    ("Interrupted", QueryTimeoutError),
)
#: What the engines say when a read-only open finds an unfinished checkpoint (ladybug, kuzu).
_RECOVERY = ("checkpoint recovery is pending", "replay shadow pages")
#: What they say for a database file that is cut short or not a database.
_DAMAGED = ("outside the database file", "Cannot read checkpoint",
            "Reading past the end of the file", "is not a valid", "Storage exception")


def recovery_message(context: str, mission: str = "MISSION") -> str:
    """What :class:`RecoveryPendingError` says: what happened, and the command that fixes it."""
    return (f"{context}: the database has an unfinished checkpoint (lsg.db.wal / lsg.db.shadow "
            "beside it, left by a session that was killed while checkpointing or that ran "
            "CHECKPOINT on a read-only connection); no read-only open works until it is "
            f"completed: run `lsg verify --repair {mission}`")


def engine_error(exc: BaseException, *, context: str) -> LSGError:
    """Map an engine's bare ``RuntimeError`` onto the error tree.

    Parameters
    ----------
    exc
        What the engine raised.
    context
        What lsg-db was doing, e.g. ``"adding Pose 'car-0/Level-0/pose-3'"``.
    """
    text = str(exc).strip()
    first_line = text.splitlines()[0] if text else type(exc).__name__
    if "Could not set lock" in text:
        return MissionLockedError(
            f"{context}: the database file is locked by another process ({first_line})"
        )
    if any(marker in text for marker in _RECOVERY):
        return RecoveryPendingError(recovery_message(context), engine_message=text)
    if any(marker in text for marker in _DAMAGED):
        first_line = first_line.replace(
            " The database may be checkpointing; please retry later.", "")
        return EngineError(
            f"{context}: the database file is damaged (cut short, overwritten or not a "
            f"database): {first_line}; restore the mission from a copy or an export",
            engine_message=text)
    for prefix, cls in _PREFIXES:
        if text.startswith(prefix) or f"\n{prefix}" in text:
            return cls(f"{context}: {first_line}", engine_message=text)
    if "timeout" in text.lower() or "interrupted" in text.lower():
        return QueryTimeoutError(f"{context}: {first_line}", engine_message=text)
    return EngineError(f"{context}: {first_line}", engine_message=text)


def close_matches(name: str, known: Iterable[str], n: int = 3) -> list[str]:
    """Up to ``n`` of ``known`` that look like ``name`` (for an error's suggestions)."""
    import difflib

    return difflib.get_close_matches(name, list(known), n=n, cutoff=0.75)
