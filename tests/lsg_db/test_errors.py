"""Engine errors become the project's errors; the tree subclasses the matching builtins."""

from __future__ import annotations

import pytest

import lsg_db
from lsg_db import (
    CypherError,
    CypherSyntaxError,
    LSGError,
    MissionLockedError,
    MissionStore,
    QueryTimeoutError,
    UnknownNodeError,
)
from lsg_db._errors import EngineError, engine_error


@pytest.mark.parametrize(
    ("text", "cls"),
    [
        ("Parser exception: mismatched input 'MATC'", CypherSyntaxError),
        ("Binder exception: Table Nope does not exist.", CypherError),
        ("Interrupted.", QueryTimeoutError),
        ("IO exception: Could not set lock on file : /x/lsg.db", MissionLockedError),
        ("Runtime exception: Found duplicated primary key value car-0", EngineError),
    ],
)
def test_engine_messages_map_onto_the_tree(text: str, cls: type[LSGError]) -> None:
    err = engine_error(RuntimeError(text), context="doing x")
    assert type(err) is cls and str(err).startswith("doing x: ")


def test_query_errors_from_a_real_engine(two_car: MissionStore) -> None:
    with pytest.raises(CypherSyntaxError) as info:
        two_car.query("MATC (n) RETURN n")
    assert isinstance(info.value, ValueError) and "Parser exception" in info.value.engine_message
    with pytest.raises(CypherError, match="does not exist"):
        two_car.query("MATCH (n:Nope) RETURN n")
    with pytest.raises(LSGError):  # read-only databases refuse writes through Cypher too
        two_car.query("CREATE (:Target {id: 'x'})")


def test_unknown_node_suggests_names(store: MissionStore) -> None:
    from lsg_db import Level

    with pytest.raises(lsg_db.ValidationError) as info, store.transaction(t=1) as tx:
        tx.add(Level("agnet", 0, (0, 0, 0)))
    assert info.value.suggestions == ("agent",) and "did you mean 'agent'" in str(info.value)
    with pytest.raises(UnknownNodeError) as unknown:
        store.node("car-0")
    assert isinstance(unknown.value, KeyError) and str(unknown.value) == (
        "no node 'car-0' in this mission")


def test_every_public_error_is_an_lsg_error() -> None:
    errors = [getattr(lsg_db, n) for n in lsg_db.__all__ if n.endswith("Error")]
    assert len(errors) >= 15
    assert all(issubclass(e, LSGError) for e in errors)
    builtin = (ValueError, KeyError, OSError, RuntimeError, ImportError, TimeoutError)
    assert all(issubclass(e, builtin) for e in errors if e is not LSGError)
