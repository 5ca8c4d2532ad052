"""Did-you-mean: the known names closest to a name that matched nothing."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["suggest"]


def suggest(word: str, known: Iterable[str], *, n: int = 3, cutoff: float = 0.6) -> list[str]:
    """Up to ``n`` of ``known`` (duplicates dropped, first spelling kept) that read most like
    ``word``, best first (:func:`difflib.get_close_matches` with ``cutoff``).

    >>> suggest("front-bumpr-1", ["front-bumper-1", "rear-bumper-1", "hood-0"])
    ['front-bumper-1', 'rear-bumper-1']
    """
    return difflib.get_close_matches(word, list(dict.fromkeys(known)), n=n, cutoff=cutoff)
