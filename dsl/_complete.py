"""Completion and highlighting of statements as they are typed (for the console).

Keywords come from the LALR parser itself: the terminals its interactive parser accepts at the
cursor. Labels come from the mission through the :class:`~dsl.Resolver`'s label indexes, chosen
by what the cursor follows (``in`` → levels, ``of`` → targets, ``car-1/`` → its children, a
``class`` comparison or ``nearest`` → classes, ...).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from lsg_db import Layer, LSGError

from ._grammar import iter_keywords, keywords
from ._parser import MAX_LENGTH, expected_at, lex

__all__ = ["Completion", "complete", "highlight"]

_PREFIX = re.compile(r"[\w\-]*$")
_PATH_HEAD = re.compile(r"((?:[^\W\d][\w\-]*/)+)$")
_BARE = re.compile(r"^[^\W\d][\w\-]*$")
_LAST_WORDS = re.compile(r"([\w\-]+|[=<>!]+)\s*$")
_STATUSES = ("detected", "inspected", "pruned")


@dataclass(frozen=True, slots=True)
class Completion:
    """One completion: replace the ``len(prefix)`` characters before the cursor by ``text``."""

    text: str
    start: int
    kind: str  # keyword | label | class | status


def _quote(label: str) -> str:
    if _BARE.match(label) and label.lower() not in keywords():
        return label
    return '"' + label.replace("\\", "\\\\").replace('"', '\\"') + '"'


def complete(
    text: str,
    labels: Callable[[str, str | None], Iterable[str]] | None = None,
    classes: Callable[[Layer], Iterable[str]] | None = None,
    *,
    limit: int = 200,
) -> list[Completion]:
    """Completions for the statement ``text`` typed so far (the cursor at its end).

    Parameters
    ----------
    labels
        ``labels(kind, scope)`` gives node labels: kind ``target``, ``level``, ``node`` or
        ``child`` (of node id ``scope``). Usually :meth:`Resolver.labels` wrapped with
        :meth:`Resolver.resolve_scope_path` (see :func:`mission_labels`).
    classes
        The classes of a layer (Target, Feature) present in the mission.
    """
    if len(text) > MAX_LENGTH:
        return []
    prefix = _PREFIX.search(text)
    word = prefix.group(0) if prefix else ""
    head = text[: len(text) - len(word)]
    accepted = expected_at(head)
    if accepted is None:
        return []
    out: list[Completion] = []
    folded = word.casefold()
    for kw in iter_keywords(accepted):
        if kw.startswith(folded) and kw != folded:
            out.append(Completion(kw, -len(word), "keyword"))
    if "NAME" in accepted or "STRING" in accepted:
        for kind, candidates in _names(head, labels, classes):
            seen = {c.text for c in out}
            for label in sorted(set(candidates)):
                if label.casefold().startswith(folded) and label != word:
                    text_ = _quote(label)
                    if text_ not in seen:
                        out.append(Completion(text_, -len(word), kind))
                        seen.add(text_)
                if len(out) >= limit:
                    return out
    return out[:limit]


def _names(
    head: str,
    labels: Callable[[str, str | None], Iterable[str]] | None,
    classes: Callable[[Layer], Iterable[str]] | None,
) -> list[tuple[str, Iterable[str]]]:
    """Which names fit after ``head``: [(kind, candidates)]."""
    try:
        path = _PATH_HEAD.search(head)
        if path is not None:
            if labels is None:
                return []
            return [("label", labels("child", path.group(1).rstrip("/")))]
        m = _LAST_WORDS.search(head)
        last = m.group(1).lower() if m else ""
        before = head[: m.start()] if m else head
        prev = _LAST_WORDS.search(before)
        prev_word = prev.group(1).lower() if prev else ""
        if last == "nearest" or (prev_word == "class" and last in ("=", "==", "!=", "<>")) or (
            last in ("(", ",") and re.search(r"\bclass\s+in\s*\(", head, re.IGNORECASE)
        ):
            if classes is None:
                return []
            return [("class", [*classes(Layer.TARGET), *classes(Layer.FEATURE)])]
        if (prev_word == "status" and last in ("=", "==", "!=", "<>")) or (
            re.search(r"\bstatus\s+in\s*\([^)]*$", head, re.IGNORECASE)
        ):
            return [("status", _STATUSES)]
        if labels is None:
            return []
        if last == "in":
            return [("label", labels("level", None))]
        if last == "of":
            listing = re.match(r"\s*(list|count)\b", head, re.IGNORECASE)
            if listing:
                return [("label", [*labels("target", None), *labels("level", None)])]
            return [("label", labels("target", None))]
        return [("label", labels("node", None))]
    except LSGError:
        return []


def highlight(text: str) -> list[tuple[str, str]]:
    """``text`` cut into (kind, piece) for colouring: kind is ``keyword``, ``name``,
    ``string``, ``number``, ``operator``, ``cypher``, ``space`` or ``error`` (from the first
    character that cannot continue a statement)."""
    tokens, error = lex(text)
    out: list[tuple[str, str]] = []
    pos = 0
    for tok in tokens:
        if error is not None and tok.start >= error:
            break
        if tok.start > pos:
            out.append(("space", text[pos : tok.start]))
        out.append((_kind(tok.type, tok.keyword), text[tok.start : tok.end]))
        pos = tok.end
    if error is not None and error < len(text):
        if error > pos:
            out.append(("space", text[pos:error]))
            pos = error
        out.append(("error", text[pos:]))
    elif pos < len(text):
        out.append(("space", text[pos:]))
    return [(k, s) for k, s in out if s]


def _kind(type_: str, keyword: bool) -> str:
    if keyword:
        return "keyword"
    return {"NAME": "name", "STRING": "string", "NUMBER": "number",
            "CYPHER_TEXT": "cypher"}.get(type_, "operator")
