"""The operator query language of lsg-db: grammar, parser, AST, resolver and Cypher translation.

Operators talk to the robot and to a finished mission in statements such as the paper's
``Visit front-bumper-1 in Level-0 of car-1``. A statement parses (:func:`parse`, LALR(1),
grammar file ``grammars/lsg.lark``) into a typed AST; navigation statements resolve
(:class:`Resolver`) to the :class:`Terminal` nodes the hierarchical planner is given; questions
translate to parameterised Cypher (:func:`to_cypher`) and run through the store. A
:class:`Session` does all of it for one mission.

>>> from dsl import Session
>>> s = Session(store)  # a mission, e.g. MissionStore.open("missions/two-car", read_only=True)
>>> s.run("visit front-bumper-1 in Level-0 of car-1").terminal.feature
'car-1/Level-0/pose-10/front-bumper-1'
>>> [row["id"] for row in s.run("list targets where confidence > 0.8").rows]
['car-1']

Every error is an :class:`lsg_db.LSGError`: :class:`QuerySyntaxError` (line, column, caret,
expected tokens), :class:`UnknownNameError` (did-you-mean), :class:`AmbiguousReferenceError`
(candidates), :class:`StatusMismatchError`, :class:`InvalidQueryError`,
:class:`WriteRefusedError` and :class:`PlanningUnavailableError`.
"""

from __future__ import annotations

from lsg_db import Terminal

from ._ast import (
    And,
    Base,
    Comparator,
    Comparison,
    Condition,
    CountNodes,
    Cypher,
    Distance,
    Field,
    GoTo,
    Inspect,
    ListNodes,
    Membership,
    Name,
    Navigation,
    Nearest,
    Not,
    Or,
    Path,
    PathTo,
    Question,
    Ref,
    ReturnToBase,
    Robot,
    Show,
    Span,
    Statement,
    Visit,
)
from ._build import MAX_LIMIT
from ._complete import Completion, complete, highlight
from ._cypher import CypherQuery, to_cypher
from ._errors import (
    AmbiguousReferenceError,
    CypherRefusedError,
    InvalidQueryError,
    PlanningUnavailableError,
    QueryError,
    QuerySyntaxError,
    StatusMismatchError,
    UnknownNameError,
    WriteRefusedError,
    clip_words,
)
from ._grammar import grammar_text, keywords
from ._guard import CypherCheck, Refusal, check_cypher, tokenize_cypher
from ._parser import expected_at, parse
from ._resolver import Resolver
from ._session import (
    PathPlanner,
    PlannedRoute,
    Result,
    RouteResult,
    RouteSegment,
    RowsResult,
    Session,
    TerminalResult,
    error_to_json,
    is_write,
)

__all__ = [
    "MAX_LIMIT",
    "AmbiguousReferenceError",
    "And",
    "Base",
    "Comparator",
    "Comparison",
    "Completion",
    "Condition",
    "CountNodes",
    "Cypher",
    "CypherCheck",
    "CypherQuery",
    "CypherRefusedError",
    "Distance",
    "Field",
    "GoTo",
    "Inspect",
    "InvalidQueryError",
    "ListNodes",
    "Membership",
    "Name",
    "Navigation",
    "Nearest",
    "Not",
    "Or",
    "Path",
    "PathPlanner",
    "PathTo",
    "PlannedRoute",
    "PlanningUnavailableError",
    "QueryError",
    "QuerySyntaxError",
    "Question",
    "Ref",
    "Refusal",
    "Resolver",
    "Result",
    "ReturnToBase",
    "Robot",
    "RouteResult",
    "RouteSegment",
    "RowsResult",
    "Session",
    "Show",
    "Span",
    "Statement",
    "StatusMismatchError",
    "Terminal",
    "TerminalResult",
    "UnknownNameError",
    "Visit",
    "WriteRefusedError",
    "check_cypher",
    "clip_words",
    "complete",
    "error_to_json",
    "expected_at",
    "grammar_text",
    "highlight",
    "is_write",
    "keywords",
    "parse",
    "to_cypher",
    "tokenize_cypher",
]
