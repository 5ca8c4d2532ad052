"""The guard in front of the ``cypher`` pass-through: which Cypher statements may run.

A statement is split into tokens as the engine's lexer splits it (strings with backslash
escapes, ```quoted``` names with doubled back-quotes, ``//`` and ``/* */`` comments, Unicode
white space), so a keyword inside a string, a comment or a quoted name is no keyword. Each word
then gets a role: it is a *name* where a clause cannot start (after ``.``, ``:``, ``$``, ``(``,
``[``, ``,``, after ``AS`` and the other keywords that an operand must follow, before a ``:``;
the engine lets ``AS``, ``RETURN``, ``MATCH`` ... be names too, so they count only where they
are certainly keywords); anywhere else it is a *keyword*. Only keywords are judged:

- read-only (the default) allows statements made of reading clauses: ``MATCH``, ``OPTIONAL
  MATCH``, ``WITH``, ``UNWIND``, ``RETURN``, ``WHERE``, ``ORDER BY``, ``SKIP``, ``LIMIT``,
  ``UNION`` (and ``EXPLAIN`` / ``PROFILE`` before them);
- writable adds the data writes (``CREATE``, ``MERGE``, ``SET``, ``DELETE``, ``DETACH DELETE``,
  ``REMOVE``) and ``CHECKPOINT`` / ``ANALYZE``;
- never: file access (``LOAD FROM``, ``COPY``, ``IMPORT`` / ``EXPORT DATABASE``, ``INSTALL``,
  ``LOAD EXTENSION``, ``ATTACH``), ``CALL`` (engine procedures and settings such as
  ``file_search_path`` or the query timeout), schema changes (``CREATE NODE TABLE``, ``ALTER``,
  ``DROP``, ``COMMENT ON``: the mission's schema is versioned, see ``lsg migrate``), and
  transactions or database switches (``BEGIN``, ``COMMIT``, ``ROLLBACK``, ``USE``), which would
  break the store's own transactions.

The guard errs on the side of refusing: a name spelled like a refused keyword where a clause
could start (``WHERE n.x = set`` after ``AS set``) is refused with a hint to back-quote it.
One statement per ``cypher`` line (a trailing ``;`` is dropped); ``as of`` belongs to the query
language's questions, not to Cypher.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from lsg_db import CypherLexError, CypherToken, tokenize_cypher

from ._suggest import suggest

__all__ = ["CypherCheck", "CypherToken", "Refusal", "check_cypher", "tokenize_cypher"]


class Refusal(enum.Enum):
    """Why a statement may not run."""

    WRITE = "writes"  # refused unless the session is writable
    FILES = "files"  # reads or writes files, loads code or other databases: always refused
    CALL = "call"  # engine procedures and settings: always refused
    SCHEMA = "schema"  # changes the mission's schema: always refused
    SESSION = "session"  # transactions, database switches: always refused
    SHAPE = "shape"  # not one statement, not a statement the guard knows how to judge


@dataclass(frozen=True, slots=True)
class CypherCheck:
    """The guard's verdict on one statement.

    ``text`` is the statement to send (a trailing ``;`` and what follows it removed); when
    ``refusal`` is set, ``message`` says why and ``start``/``end`` locate the offending
    token in the original text. ``writes`` is the first data-writing keyword, if any.
    """

    text: str
    refusal: Refusal | None = None
    message: str = ""
    start: int = 0
    end: int = 0
    writes: str | None = None
    suggestions: tuple[str, ...] = ()


# Every statement start the engine's parser lists (ladybug 0.22 / kuzu 0.11), plus the clauses
# that only occur inside a query; tests/dsl/test_dsl_guard.py checks this against the engine.
_READ_STARTS = frozenset({"MATCH", "OPTIONAL", "WITH", "UNWIND", "RETURN"})
_PREFIXES = frozenset({"EXPLAIN", "PROFILE"})
_DATA_WRITES = frozenset({"CREATE", "MERGE", "SET", "DELETE", "DETACH", "REMOVE", "FOREACH"})
_MAINTENANCE = frozenset({"CHECKPOINT", "FORCE", "ANALYZE"})
_FILES = frozenset({"LOAD", "COPY", "IMPORT", "EXPORT", "INSTALL", "UNINSTALL", "UPDATE",
                    "ATTACH"})
_SCHEMA = frozenset({"ALTER", "DROP", "COMMENT"})
_SESSION = frozenset({"USE", "BEGIN", "COMMIT", "ROLLBACK"})
_CALL = frozenset({"CALL"})
#: What may follow CREATE to make it a schema statement rather than a data write.
_DDL_AFTER_CREATE = frozenset({"NODE", "REL", "MACRO", "SEQUENCE", "TYPE", "GRAPH", "TABLE"})
#: Words shown after a refused keyword in its message (``LOAD FROM``, ``CREATE NODE``).
_SHOWN_AFTER = _DDL_AFTER_CREATE | {"FROM", "EXTENSION", "DATABASE", "ON", "WITH"}
#: Reserved keywords (never a name in the engine's grammar) after which an expression or a
#: pattern must come, so the next word is a name. ASC and DESC are not among them: a clause
#: may follow them (``WITH n ORDER BY n.id DESC SET ...``).
_RESERVED_BEFORE_OPERAND = frozenset({
    "WITH", "DISTINCT", "WHERE", "AND", "OR", "XOR", "NOT", "IN", "UNWIND", "CASE", "WHEN",
    "THEN", "ELSE", "STARTS", "ENDS",
})
#: Keywords that may also be names (``WITH 1 AS as``, ``WITH 1 AS return RETURN return``):
#: the next word is a name only where the keyword is certainly the keyword (see
#: :func:`_keyword_flags`).
_AMBIGUOUS_BEFORE_NAME = frozenset({"AS", "RETURN", "MATCH", "BY"})
#: Punctuation after which no clause can start (the next word is a name or an expression).
_NAME_AFTER = frozenset({".", ":", "$", "(", "[", ","})
#: Punctuation that ends an operand (after it, a word cannot be another operand).
_OPERAND_END = frozenset({")", "]", "}"})

#: Which refusal each judged keyword falls under (data writes and maintenance are WRITE).
_ROLE: dict[str, Refusal] = {
    **dict.fromkeys(_DATA_WRITES | _MAINTENANCE, Refusal.WRITE),
    **dict.fromkeys(_FILES, Refusal.FILES),
    **dict.fromkeys(_SCHEMA, Refusal.SCHEMA),
    **dict.fromkeys(_SESSION, Refusal.SESSION),
    **dict.fromkeys(_CALL, Refusal.CALL),
}

def _keyword_flags(tokens: list[CypherToken]) -> list[bool]:
    """For each token: is it a word in keyword position (where a clause could start)?

    A word is a *name* (False) after ``.``, ``:``, ``$``, ``(``, ``[`` or ``,``, before
    ``:``, after a reserved keyword that an operand must follow (``WITH``, ``WHERE``, ...),
    or after ``AS``, ``RETURN``, ``MATCH`` or ``BY`` where that word is certainly the
    keyword: the statement's first word, or right after the end of an operand (a name, a
    literal, ``)``, ``]``, ``}``), where a name could not stand; ``BY`` after ``ORDER``.
    Anywhere else a word may start a clause (True) and is judged.
    """
    flags = [False] * len(tokens)

    def ends_operand(j: int) -> bool:
        if j < 0:
            return False
        tok = tokens[j]
        if tok.kind in ("string", "number", "name"):
            return True
        if tok.kind == "word":
            return not flags[j]
        return tok.kind == "punct" and tok.text in _OPERAND_END

    for k, tok in enumerate(tokens):
        if tok.kind != "word":
            continue
        prev = tokens[k - 1] if k else None
        nxt = tokens[k + 1] if k + 1 < len(tokens) else None
        if nxt is not None and nxt.kind == "punct" and nxt.text == ":":
            continue  # a map key or a variable with its label
        if prev is not None:
            if prev.kind == "punct" and prev.text in _NAME_AFTER:
                continue
            if prev.kind == "word" and flags[k - 1]:
                word = prev.text.upper()
                if word in _RESERVED_BEFORE_OPERAND:
                    continue
                if word in _AMBIGUOUS_BEFORE_NAME and (
                        k - 1 == 0 or ends_operand(k - 2)
                        or (word == "BY" and tokens[k - 2].text.upper() == "ORDER")):
                    continue
        flags[k] = True
    return flags


def _refusal_message(word: str, refusal: Refusal, *, after: str | None) -> str:
    w = word.upper()
    after = after if after in _SHOWN_AFTER else None
    if refusal is Refusal.WRITE:
        return (f"cypher: {w} writes; this session is read-only (start it with --writable "
                "to write: lsg console/lsg query --writable)")
    if refusal is Refusal.FILES:
        what = f"{w} {after}" if after else w
        return (f"cypher: {what} reads or writes files outside the mission (or loads code or "
                "another database); the pass-through never runs it, even --writable: use lsg "
                "import / lsg export")
    if refusal is Refusal.CALL:
        return ("cypher: CALL runs engine procedures and changes engine settings "
                "(file_search_path, timeout, threads); the pass-through never runs it (.schema "
                "shows the tables)")
    if refusal is Refusal.SCHEMA:
        what = f"{w} {after}" if after else w
        return (f"cypher: {what} changes the mission's schema; the pass-through never runs "
                "it (the schema is versioned: see lsg migrate)")
    return (f"cypher: {w} changes the engine session (transactions, the database in use); "
            "the pass-through never runs it: every statement runs in its own transaction")


def _clip(text: str, width: int = 40) -> str:
    return text if len(text) <= width else text[: width - 1] + "\u2026"


def _name_hint(word: str) -> str:
    return f" (if {word!r} is a name here, back-quote it: `{word}`)"


def check_cypher(text: str, *, writable: bool = False) -> CypherCheck:
    """Judge one Cypher statement for the pass-through.

    Parameters
    ----------
    text
        The statement (what follows ``cypher``).
    writable
        Whether the session may write: data writes and ``CHECKPOINT`` are allowed then; file
        access, ``CALL``, schema and session statements never are.

    Examples
    --------
    >>> check_cypher("MATCH (t:Target) RETURN t.id AS use").refusal is None
    True
    >>> check_cypher("LOAD FROM '/etc/passwd' RETURN *", writable=True).refusal
    <Refusal.FILES: 'files'>
    """
    try:
        tokens = tokenize_cypher(text)
    except CypherLexError as exc:
        return CypherCheck(text, Refusal.SHAPE, f"cypher: {exc}", exc.start, exc.start + 1)
    # one statement: a ';' may only end it
    for k, tok in enumerate(tokens):
        if tok.kind == "punct" and tok.text == ";":
            if k + 1 < len(tokens):
                return CypherCheck(
                    text, Refusal.SHAPE,
                    "cypher: one statement per 'cypher' line; this text holds more than one "
                    "(';' here): run each as its own 'cypher' statement, so each gets its "
                    "own result and its own error", tok.start, tok.end)
            text, tokens = text[: tok.start].rstrip(), tokens[:k]
    if not tokens:
        return CypherCheck(text, Refusal.SHAPE, "cypher: no statement after 'cypher'", 0, 1)
    tail = tokens[-3:]
    if (len(tail) == 3 and [t.kind for t in tail] == ["word", "word", "number"]
            and tail[0].text.upper() == "AS" and tail[1].text.upper() == "OF"):
        return CypherCheck(
            text, Refusal.SHAPE,
            "cypher: 'as of' belongs to the query language's questions (list, count, show, "
            "nearest, path to, visit ...), not to Cypher; in Cypher, read the mission at time "
            "t with WHERE n.t_created <= t AND (n.t_removed IS NULL OR n.t_removed > t)",
            tail[0].start, tail[2].end)
    starts = _READ_STARTS | (_DATA_WRITES | _MAINTENANCE if writable else frozenset())
    lead = 0
    while lead < len(tokens) - 1 and tokens[lead].kind == "word" and \
            tokens[lead].text.upper() in _PREFIXES:
        lead += 1
    first = tokens[lead]
    if first.kind != "word" or (first.text.upper() not in starts
                                and first.text.upper() not in _ROLE):
        return CypherCheck(text, Refusal.SHAPE,
                           "cypher: a statement starts with MATCH, OPTIONAL MATCH, WITH, "
                           f"UNWIND or RETURN, not {_clip(first.text)!r}",
                           first.start, first.end,
                           suggestions=tuple(suggest(first.text.upper(), sorted(starts))))
    flags = [True] * lead + _keyword_flags(tokens[lead:])
    flags[lead] = True  # the first word is a clause keyword whatever follows it
    writes: str | None = None
    for k, tok in enumerate(tokens):
        if not flags[k]:
            continue
        word = tok.text.upper()
        refusal = _ROLE.get(word)
        nxt = tokens[k + 1].text.upper() if k + 1 < len(tokens) and \
            tokens[k + 1].kind == "word" else None
        if word == "CREATE" and nxt in _DDL_AFTER_CREATE:
            refusal = Refusal.SCHEMA
        elif word == "DETACH" and nxt != "DELETE":
            refusal = Refusal.FILES  # DETACH <database>
        if refusal is None:
            continue
        if refusal is Refusal.WRITE:
            writes = writes or word
            if writable:
                continue
        message = _refusal_message(tok.text, refusal, after=nxt)
        if k != lead:  # where a clause could start, but it may be meant as a name
            message += _name_hint(tok.text)
        return CypherCheck(text, refusal, message, tok.start, tok.end, writes=writes)
    return CypherCheck(text, writes=writes)
