"""A mission directory on disk: its layout, manifest and writer lock.

::

    MISSION/
        mission.json     manifest: mission id, engine + version, schema version, created, scenario
        lsg.db           the graph database (plus the engine's WAL beside it)
        images/          PNG images of detections and view poses, named by node id
        writer.lock      held (flock) by the one process writing the mission; holds its PID
"""

from __future__ import annotations

import datetime as dt
import fcntl
import json
import os
import re
import shutil
import socket
import threading
import uuid
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from ._engine import ENGINES
from ._errors import (
    MissionExistsError,
    MissionLockedError,
    MissionNotFoundError,
    ValidationError,
)

__all__ = ["MAX_MISSION_ID", "Manifest", "MissionPaths", "WriterLock", "check_database_file",
           "check_mission_id", "remove_mission", "writer_holds"]

MANIFEST_FORMAT = "lsg-mission"
#: The longest mission id accepted (characters).
MAX_MISSION_ID = 128
_MISSION_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def check_mission_id(value: object, *, where: str = "mission_id") -> str:
    """A mission id: letters, digits, ``.``, ``_`` and ``-``, starting with a letter or digit,
    at most :data:`MAX_MISSION_ID` characters. It names folders (``mission_id=<id>``
    partitions), so it can never be a path (no ``/``, no ``..``) nor hold control characters.

    Examples
    --------
    >>> check_mission_id("20261215T140000-1a2b3c4d")
    '20261215T140000-1a2b3c4d'
    >>> check_mission_id("x/../../ESCAPED")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    lsg_db._errors.ValidationError: mission_id: must be letters, digits, '.', '_' or '-' ...
    """
    if not isinstance(value, str) or len(value) > MAX_MISSION_ID or not _MISSION_ID.fullmatch(
            value):
        shown = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + "..."
        raise ValidationError(
            f"must be letters, digits, '.', '_' or '-' (starting with a letter or digit, at "
            f"most {MAX_MISSION_ID} characters), got {shown}", field=where)
    return value


@dataclass(frozen=True)
class MissionPaths:
    root: Path

    @property
    def manifest(self) -> Path:
        return self.root / "mission.json"

    @property
    def database(self) -> Path:
        return self.root / "lsg.db"

    @property
    def images(self) -> Path:
        return self.root / "images"

    @property
    def lock(self) -> Path:
        return self.root / "writer.lock"


@dataclass(frozen=True)
class Manifest:
    """What a mission says about itself (``mission.json``)."""

    mission_id: str
    engine: str
    engine_version: str
    schema_version: int
    created: str
    scenario: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    lsg_db_version: str = ""
    format: str = MANIFEST_FORMAT

    @staticmethod
    def new_id() -> str:
        return f"{dt.datetime.now(dt.UTC):%Y%m%dT%H%M%S}-{uuid.uuid4().hex[:8]}"

    @staticmethod
    def now() -> str:
        return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")

    def __post_init__(self) -> None:
        check_mission_id(self.mission_id)

    def with_schema_version(self, version: int) -> Manifest:
        return replace(self, schema_version=version)

    def write(self, path: Path) -> None:
        """Write atomically: a crash leaves the old manifest or the new one, never half."""
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(asdict(self), indent=2, sort_keys=True) + "\n", encoding="utf-8")
        os.replace(tmp, path)

    @classmethod
    def read(cls, path: Path) -> Manifest:
        if not path.parent.is_dir():
            what = "is not a directory" if path.parent.exists() else "does not exist"
            raise MissionNotFoundError(f"no mission at {path.parent}: the path {what}")
        if not path.is_file():
            raise MissionNotFoundError(f"no mission at {path.parent} (no {path.name} in it)")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            if not isinstance(data, dict):
                raise ValueError(f"it holds a JSON {type(data).__name__}, not an object")
            if data.get("format") != MANIFEST_FORMAT:
                raise ValueError(f"format is {data.get('format')!r}, not {MANIFEST_FORMAT!r}")
            known = {f for f in cls.__dataclass_fields__}
            manifest = cls(**{k: v for k, v in data.items() if k in known})
            for name, kind in (("engine", str), ("engine_version", str), ("created", str),
                               ("schema_version", int), ("params", dict)):
                value = getattr(manifest, name)
                if not isinstance(value, kind) or isinstance(value, bool):
                    raise ValueError(f"{name} must be {kind.__name__}, got {value!r}"[:200])
            if manifest.engine not in ENGINES:
                raise ValueError(f"engine is {manifest.engine[:40]!r}, not one of "
                                 f"{', '.join(ENGINES)}")
            if manifest.scenario is not None and not isinstance(manifest.scenario, str):
                raise ValueError(f"scenario must be a string, got {manifest.scenario!r}"[:200])
            return manifest
        except (ValueError, TypeError) as exc:
            raise ValidationError(f"{path} is not a valid mission manifest: {exc}") from exc


def check_database_file(paths: MissionPaths) -> None:
    """The mission's ``lsg.db`` is a regular, non-empty file (an engine would create a new,
    empty database in its place, or open an empty one as a database without tables).

    Raises
    ------
    MissionNotFoundError
        There is no ``lsg.db`` (or it is a link or not a file).
    ValidationError
        ``lsg.db`` is empty.
    """
    db = paths.database
    if db.is_symlink() or not db.is_file():
        what = ("is a symbolic link" if db.is_symlink() else "is missing" if not
                os.path.lexists(db) else "is not a regular file")
        raise MissionNotFoundError(f"mission {paths.root}: its database {db.name} {what}; "
                                   "the mission is incomplete or damaged")
    if db.stat().st_size == 0:
        raise ValidationError(f"mission {paths.root}: its database {db.name} is empty (0 "
                              "bytes); restore the mission from a copy or an export")


def writer_holds(paths: MissionPaths) -> bool:
    """Whether a live process holds the mission's writer lock (probed without taking it or
    writing anything; a lock file reached through a link counts as not held)."""
    try:
        fd = os.open(paths.lock, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


_held: set[Path] = set()
_held_lock = threading.Lock()


class WriterLock:
    """One writer per mission, across processes (``flock``) and within this process.

    The kernel drops the lock when its process dies, so a crashed writer never blocks the next.
    """

    def __init__(self, path: Path) -> None:
        self.path = path.parent.resolve() / path.name  # never the target of a link
        self._fd: int | None = None

    def acquire(self, *, hint: str | None = None) -> None:
        """Take the lock or raise :class:`MissionLockedError` naming who holds it and ``hint``.

        The lock file is never opened through a symbolic link.
        """
        with _held_lock:
            if self.path in _held:
                raise MissionLockedError(
                    f"mission {self.path.parent} is already open for writing in this process "
                    f"(PID {os.getpid()}); {hint or 'close it first or open it read-only'}"
                )
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
            except OSError as exc:
                raise MissionLockedError(
                    f"cannot open the writer lock {self.path}: {exc.strerror} (a lock file is "
                    "never followed through a link)"
                ) from exc
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raw = os.read(fd, 200).decode("utf-8", "replace").strip()
                holder = "".join(c if c.isprintable() else "?" for c in raw) or "another process"
                os.close(fd)
                raise MissionLockedError(
                    f"mission {self.path.parent} is being written by {holder}; "
                    f"{hint or 'open it read-only (read_only=True) or stop that writer'}"
                ) from None
            os.ftruncate(fd, 0)
            os.write(
                fd,
                f"PID {os.getpid()} on {socket.gethostname()} since {Manifest.now()}\n".encode(),
            )
            self._fd = fd
            _held.add(self.path)

    def release(self) -> None:
        if self._fd is None:
            return
        with _held_lock:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
            _held.discard(self.path)


def remove_mission(path: str | os.PathLike[str]) -> None:
    """Delete the mission at ``path`` (its directory stays, empty but for the lock file), while
    holding its writer lock, so a mission that a live writer holds is never removed.

    Entries are removed without following links (a link is deleted, never its target).

    Raises
    ------
    MissionExistsError
        ``path`` exists and is not a mission (no ``mission.json``); nothing is removed.
    MissionLockedError
        Another writer holds the mission; the message names it. Nothing is removed.
    """
    paths = MissionPaths(Path(path))
    if not paths.manifest.is_file() or paths.manifest.is_symlink():
        raise MissionExistsError(f"{paths.root} exists and is not a mission; not removing it")
    lock = WriterLock(paths.lock)
    lock.acquire(hint="not removing it: stop that writer first")
    try:
        for entry in sorted(paths.root.iterdir()):
            if entry.name == paths.lock.name:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
    finally:
        lock.release()
