"""Caches of data derived from one mission graph, owned by that graph's mirror.

Anything computed from a view of the graph (a pose KD-tree, hand-over memos, a label index, a
local graph as of a past time) is memoised per ``(name, t)`` for the mirror's current
``version``: the first access after a commit finds the version changed and drops every entry, so
a value never describes another graph than the one it is read from. The cache lives on the
mirror, so it dies with the store (and :meth:`MissionStore.close` empties it); nothing derived is
kept in module-level dictionaries keyed by ``id()``, which Python reuses.

Entries for the live graph (``t=None``) are kept, one per name, until the version changes;
entries for past times are kept up to ``past_limit`` (least recently used go first).
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["DerivedCache", "new_token"]

T = TypeVar("T")

_TOKENS = itertools.count(1)
_TOKENS_LOCK = threading.Lock()


def new_token() -> int:
    """A number never handed out before in this process: the identity of one mirror."""
    with _TOKENS_LOCK:
        return next(_TOKENS)


class DerivedCache:
    """Values derived from one graph, memoised per (name, t) for one version of it."""

    def __init__(self, *, past_limit: int = 4096) -> None:
        if past_limit < 1:
            raise ValueError(f"past_limit must be positive, got {past_limit}")
        self.past_limit = past_limit
        self._version: int | None = None
        self._live: dict[str, Any] = {}
        self._past: OrderedDict[tuple[str, float], Any] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._live) + len(self._past)

    def get(self, name: str, version: int, t: float | None, build: Callable[[], T]) -> T:
        """The value of ``name`` at time ``t`` for graph ``version``, built on first use."""
        with self._lock:
            if version != self._version:
                self._live.clear()
                self._past.clear()
                self._version = version
            if t is None:
                if name in self._live:
                    hit: T = self._live[name]
                    return hit
            else:
                key = (name, t)
                if key in self._past:
                    self._past.move_to_end(key)
                    past_hit: T = self._past[key]
                    return past_hit
        value = build()  # outside the lock: a build may read other derived values
        with self._lock:
            if version != self._version:  # the graph changed while building: do not keep it
                return value
            if t is None:
                self._live[name] = value
            else:
                self._past[(name, t)] = value
                while len(self._past) > self.past_limit:
                    self._past.popitem(last=False)
        return value

    def clear(self) -> None:
        """Drop every entry."""
        with self._lock:
            self._live.clear()
            self._past.clear()
            self._version = None
