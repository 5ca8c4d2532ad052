"""Labels (and classes) that differ only in case: ``car-0`` and ``CAR-0`` in one mission.

The rule (``dsl/_resolver.py``, ``dsl/_labels.py``): labels match as the mission spells them; a
name that matches no label exactly but exactly one label ignoring case means that label. So an
exact spelling always wins over a case-folded twin, a unique case-folded match is forgiven, and a
spelling that fits two labels only ignoring case must not pick one of them: it is an error that
names every label it could mean. The same holds for classes in ``where class = …`` and
``nearest <class>``. The expected answers below come from the mission as built (labels and
positions written here), not from the resolver.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from dsl import Session
from lsg_db import EdgeKind, Feature, Level, LSGError, MissionStore, Pose, Target, TargetEdge

#: label, class, x: the agent stands at the origin, so nearer targets have smaller x
TARGETS = [("car-0", "car", 9.0), ("CAR-0", "CAR", 5.0), ("car-1", "car", 14.0),
           ("truck-0", "truck", 20.0)]


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Session]:
    path = tmp_path_factory.mktemp("case") / "m"
    with MissionStore.create(path) as store, store.transaction(t=1) as tx:
        for label, cls, x in TARGETS:
            tx.add(Target(label, cls, (x, 0, 0.7), 0.9, 10, (64, 48)))
            tx.add(TargetEdge("agent", label, EdgeKind.SYMBOLIC))
        for target, x in (("car-0", 9.0), ("CAR-0", 5.0)):
            level = tx.add(Level(target, 0, (x, 0, 0.7)))
            tx.add(Level(target, 1, (x, 0, 2.0), label="level-0"))  # case twin of Level-0
            p0 = tx.add(Pose(level, 0, (x + 2, 0, 0.7, 0, 0, 0, 1)))
            p1 = tx.add(Pose(level, 1, (x - 2, 0, 0.7, 0, 0, 0, 1), label="POSE-0"))
            # hood (x + 1) farther from the agent than HOOD (x - 1)
            tx.add(Feature(p0, "hood-0", "hood", (x + 1, 0, 1), 0.9, 5))
            tx.add(Feature(p1, "HOOD-0", "HOOD", (x - 1, 0, 1), 0.9, 5))
    store = MissionStore.open(path, read_only=True)
    yield Session(store)
    store.close()


def _named(exc: LSGError) -> str:
    """Everything an error tells the operator: message, suggestions, candidates."""
    parts = [str(exc), *exc.suggestions, *getattr(exc, "candidates", ())]
    return " ".join(parts)


# ----------------------------------------------------------------------------- exact wins
@pytest.mark.parametrize(("text", "target"), [
    ("visit car-0", "car-0"), ("visit CAR-0", "CAR-0"),
    ("visit Target-D-car-0", "car-0"), ("visit Target-D-CAR-0", "CAR-0"),
    ("visit target-d-CAR-0", "CAR-0"),  # the display prefix is a keyword-like part: any case
    ("visit CAR-1", "car-1"), ("visit Truck-0", "truck-0"),  # one twin ignoring case: forgiven
    ("visit car-0/Level-0", "car-0"), ("visit CAR-0/Level-0", "CAR-0"),
])
def test_exact_spelling_wins_and_a_unique_case_twin_is_forgiven(session: Session, text: str,
                                                                target: str) -> None:
    assert session.run(text).terminal.target == target  # type: ignore[union-attr]


@pytest.mark.parametrize(("text", "node"), [
    ("visit hood-0 of car-0", "car-0/Level-0/pose-0/hood-0"),
    ("visit HOOD-0 of car-0", "car-0/Level-0/POSE-0/HOOD-0"),
    ("visit HOOD-0 in Level-0 of CAR-0", "CAR-0/Level-0/POSE-0/HOOD-0"),
    ("visit pose-0 of CAR-0", "CAR-0/Level-0/pose-0"),
    ("visit POSE-0 of CAR-0", "CAR-0/Level-0/POSE-0"),
    ("visit CAR-0/Level-0/POSE-0/HOOD-0", "CAR-0/Level-0/POSE-0/HOOD-0"),
    ("visit level-0 of car-0", "car-0/level-0"), ("visit Level-0 of car-0", "car-0/Level-0"),
])
def test_exact_spelling_wins_below_the_target_layer(session: Session, text: str,
                                                    node: str) -> None:
    terminal = session.run(text).terminal  # type: ignore[union-attr]
    assert terminal.node == node


def test_scoped_questions_follow_the_exact_spelling(session: Session) -> None:
    def ids(text: str) -> list[str]:
        return [str(r["id"]) for r in session.run(text).rows]  # type: ignore[union-attr]

    assert ids("list levels of CAR-0") == ["CAR-0/Level-0", "CAR-0/level-0"]
    assert ids("list levels of car-0") == ["car-0/Level-0", "car-0/level-0"]
    assert ids("list features of CAR-0") == ["CAR-0/Level-0/POSE-0/HOOD-0",
                                             "CAR-0/Level-0/pose-0/hood-0"]
    assert ids("list targets where class = CAR") == ["CAR-0"]
    assert ids("list targets where class = car") == ["car-0", "car-1"]


# ----------------------------------------------------------------------------- ambiguity
@pytest.mark.parametrize(("text", "twins"), [
    ("visit Car-0", ("car-0", "CAR-0")),
    ("visit Car-0/Level-0", ("car-0", "CAR-0")),
    ("list levels of Car-0", ("car-0", "CAR-0")),
    ("visit Target-D-Car-0", ("car-0", "CAR-0")),
])
def test_a_spelling_fitting_two_targets_only_ignoring_case_names_both(
        session: Session, text: str, twins: tuple[str, ...]) -> None:
    with pytest.raises(LSGError) as info:
        session.run(text)
    told = _named(info.value)
    for twin in twins:
        assert twin in told, (text, told)


@pytest.mark.xfail(strict=True, reason="bug: dsl/_resolver.py _in_level and _levels (with "
                   "dsl/_suggest.py suggest): a level, pose or feature spelling that fits two "
                   "labels only ignoring case ('Hood-0' for hood-0 and HOOD-0) is reported as "
                   "unknown with a did-you-mean naming one of them or none (difflib compares "
                   "case-sensitively), not as ambiguous between both")
@pytest.mark.parametrize(("text", "twins"), [
    ("visit Hood-0 of CAR-0", ("hood-0", "HOOD-0")),
    ("visit Pose-0 of car-0", ("pose-0", "POSE-0")),
    ("visit hood-0 in LEVEL-0 of car-0", ("Level-0", "level-0")),
])
def test_a_spelling_fitting_two_nodes_below_targets_only_ignoring_case_names_both(
        session: Session, text: str, twins: tuple[str, ...]) -> None:
    with pytest.raises(LSGError) as info:
        session.run(text)
    told = _named(info.value)
    for twin in twins:
        assert twin in told, (text, told)


# ----------------------------------------------------------------------------- classes
@pytest.mark.xfail(strict=True, reason="bug: dsl/_cypher.py _class_name ({c.casefold(): c} "
                   "keeps one of 'car'/'CAR') ignores the exact spelling: 'nearest car' can "
                   "answer a CAR target (and 'nearest CAR' a car one), whichever the set "
                   "iterates last")
def test_nearest_follows_the_exact_class_spelling(session: Session) -> None:
    nearest = {cls: session.run(f"nearest {cls}").rows[0]["id"]  # type: ignore[union-attr]
               for cls in ("car", "CAR", "hood", "HOOD")}
    # car-0 (x=9) is the nearest of class car; CAR-0 (x=5) is nearer but of class CAR
    assert nearest == {"car": "car-0", "CAR": "CAR-0",
                       "hood": "CAR-0/Level-0/pose-0/hood-0",
                       "HOOD": "CAR-0/Level-0/POSE-0/HOOD-0"}


@pytest.mark.xfail(strict=True, reason="bug: dsl/_cypher.py _Builder.value (class fallback "
                   "{k.casefold(): k}) takes 'class = Car' to mean one of 'car' and 'CAR', "
                   "silently: it should name both (or match both)")
def test_a_class_fitting_two_classes_only_ignoring_case_is_not_silently_one(
        session: Session) -> None:
    try:
        rows = session.run("list targets where class = Car").rows  # type: ignore[union-attr]
    except LSGError as exc:
        told = _named(exc)
        assert "car" in told.split() or "'car'" in told
        assert "CAR" in told
        return
    assert sorted(str(r["id"]) for r in rows) == ["CAR-0", "car-0", "car-1"]
