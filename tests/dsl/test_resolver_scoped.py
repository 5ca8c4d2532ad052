"""The resolver looks a scoped name up one label at a time (by its code in the store's label
column, then ignoring case); its answers must be those of a brute force that reads every label
of the scope as a string through the per-graph reads (``LSGView.local_graph``).

The mission is reopened (its groupings bulk built) and then grown and pruned (rows appended
after the bulk part), and holds labels shared between poses and labels that differ only in
case on every layer below the targets. Checked live and as of every event instant, for
``visit X in L of T``, ``visit X of T`` and ``visit T/L/P/F``.
"""

from __future__ import annotations

import random
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from dsl import AmbiguousReferenceError, Resolver, UnknownNameError, parse
from lsg_db import (
    Agent,
    EdgeKind,
    Feature,
    FeatureEdge,
    Layer,
    Level,
    LevelEdge,
    LSGError,
    LSGView,
    MissionStore,
    Pose,
    PoseEdge,
    Target,
    TargetEdge,
    Terminal,
)

PARTS = ("hood", "HOOD", "door", "Roof", "wheel")
NAMES = ("hood-0", "HOOD-0", "Hood-0", "door-1", "DOOR-1", "roof-2", "Roof-2", "wheel-0",
         "pose-1", "POSE-1", "Pose-1", "pose-2", "Level-1", "level-1", "LEVEL-0", "nothing")


def _frame(store: MissionStore, rng: random.Random, t: float, poses: list[str],
           used: dict[str, set[str]]) -> None:
    with store.transaction(t=t) as tx:
        for pose in rng.sample(poses, min(len(poses), 5)):
            if not store.alive(pose):
                continue
            seen = used.setdefault(pose, set())
            for part in rng.sample(PARTS, rng.randint(1, 3)):
                label = f"{part}-{rng.randrange(3)}"
                if label not in seen:
                    seen.add(label)
                    f = tx.add(Feature(pose, label, part.lower(), (0.0, 0.0, 1.0), 0.8, 10))
                    tx.add(FeatureEdge(pose, f, EdgeKind.SYMBOLIC))


def _prune(store: MissionStore, rng: random.Random, t: float, poses: list[str], *,
           features: bool) -> None:
    with store.transaction(t=t) as tx:
        for pose in rng.sample(poses, 3):
            if not store.alive(pose):
                continue
            kids = store.local_graph(Layer.FEATURE, pose).children
            if not features:
                tx.prune(pose, reason="test")
            elif kids:
                tx.prune(kids[0], reason="test")


def build(path: Path, seed: int) -> tuple[MissionStore, float]:
    rng = random.Random(seed)
    poses: list[str] = []
    used: dict[str, set[str]] = {}
    t = 1.0
    with MissionStore.create(path, agent=Agent(label="robot")) as store:
        with store.transaction(t=t) as tx:
            for i in range(2):
                target = tx.add(Target(f"car-{i}", "car", (10.0 * i, 0, 0.7), 0.9, 10, (64, 48)))
                tx.add(TargetEdge("robot", target, EdgeKind.SYMBOLIC))
                for lv in range(3):
                    label = "level-1" if (i, lv) == (0, 2) else None  # twin of Level-1
                    level = tx.add(Level(target, lv, (10.0 * i, 0, 0.7 + lv), label=label))
                    tx.add(LevelEdge(target, level, EdgeKind.SYMBOLIC))
                    for k in range(4):
                        plabel = "POSE-1" if k == 3 and lv != 1 else None  # twin of pose-1
                        pose = tx.add(Pose(level, k, (10.0 * i + k, 1, 0.7, 0, 0, 0, 1),
                                           label=plabel))
                        tx.add(PoseEdge(f"{level}/pose-{k - 1}" if k else level, pose))
                        poses.append(pose)
        for _ in range(3):
            t += 1.0
            _frame(store, rng, t, poses, used)
        t += 1.0
        _prune(store, rng, t, poses, features=True)
    store = MissionStore.open(path)  # bulk-built groupings; the rest is appended after them
    for _ in range(2):
        t += 1.0
        _frame(store, rng, t, poses, used)
    t += 1.0
    _prune(store, rng, t, poses, features=False)
    t += 1.0
    _prune(store, rng, t, poses, features=True)
    return store, t


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[tuple[MissionStore, float]]]:
    root = tmp_path_factory.mktemp("resolver-scoped")
    out = [build(root / f"m{seed}", seed) for seed in range(3)]
    yield out
    for store, _ in out:
        store.close()


# ----------------------------------------------------------------------------- brute force
class Refused(Exception):
    """What the brute force expects the resolver to refuse: ambiguous (with candidates) or
    unknown (candidates empty)."""

    def __init__(self, candidates: Sequence[str] = ()) -> None:
        super().__init__(candidates)
        self.candidates = sorted(candidates)


def _key(name: str, labels: Sequence[str]) -> tuple[str | None, list[str]]:
    """The label ``name`` means among ``labels``: itself, else the one equal ignoring case;
    and the labels equal ignoring case when there are several."""
    if name in labels:
        return name, []
    folded = sorted({lab for lab in labels if lab.casefold() == name.casefold()})
    return (folded[0], []) if len(folded) == 1 else (None, folded)


def _level_contents(view: LSGView, target: str, level: str
                    ) -> tuple[list[tuple[str, Terminal]], list[tuple[str, Terminal]]]:
    graph = view.local_graph(Layer.POSE, level)
    poses = [(lab, Terminal(target, level, p))
             for p, lab in zip(graph.children, graph.labels[1:], strict=True)]
    features = []
    for p in graph.children:
        fg = view.local_graph(Layer.FEATURE, p)
        features += [(lab, Terminal(target, level, p, f))
                     for f, lab in zip(fg.children, fg.labels[1:], strict=True)]
    return poses, features


def _in_levels(view: LSGView, target: str, levels: Sequence[str], name: str) -> Terminal:
    pose_hits: list[Terminal] = []
    feature_hits: list[Terminal] = []
    twins: set[str] = set()
    for level in levels:
        poses, features = _level_contents(view, target, level)
        for found, hits in ((poses, pose_hits), (features, feature_hits)):
            key, folded = _key(name, [lab for lab, _ in found])
            hits += [term for lab, term in found if lab == key]
            twins.update(folded)
    hits = pose_hits or feature_hits
    if not hits:
        raise Refused(sorted(twins) if len(twins) > 1 else ())
    if len(hits) > 1:
        raise Refused([h.node for h in hits if h.node])
    return hits[0]


def _levels(view: LSGView, target: str) -> list[tuple[str, str]]:
    graph = view.local_graph(Layer.LEVEL, target)
    return list(zip(graph.labels[1:], graph.children, strict=True))


def brute_in_level(view: LSGView, target: str, level_name: str, name: str) -> Terminal:
    levels = _levels(view, target)
    key, folded = _key(level_name, [lab for lab, _ in levels])
    if key is None:
        raise Refused(folded)
    return _in_levels(view, target, [lv for lab, lv in levels if lab == key], name)


def brute_of_target(view: LSGView, target: str, name: str) -> Terminal:
    levels = _levels(view, target)
    key, _ = _key(name, [lab for lab, _ in levels])
    if key is not None:
        return Terminal(target, next(lv for lab, lv in levels if lab == key))
    return _in_levels(view, target, [lv for _, lv in levels], name)


def _check(resolver: Resolver, text: str, want: Terminal | Refused) -> str:
    """'ok', 'ambiguous' or 'unknown': how the resolver answered (asserted equal to want)."""
    if isinstance(want, Terminal):
        assert resolver.resolve(parse(text)) == want, text
        return "ok"
    with pytest.raises((UnknownNameError, AmbiguousReferenceError)) as exc:
        resolver.resolve(parse(text))
    if want.candidates:
        assert isinstance(exc.value, AmbiguousReferenceError), (text, exc.value)
        assert sorted(exc.value.candidates) == want.candidates, text
        return "ambiguous"
    assert isinstance(exc.value, UnknownNameError), (text, exc.value)
    return "unknown"


def _expect(fn: object, *args: object) -> Terminal | Refused:
    try:
        out = fn(*args)  # type: ignore[operator]
    except Refused as refused:
        return refused
    assert isinstance(out, Terminal)
    return out


def test_scoped_names_match_brute_force_live_and_as_of_every_instant(
        stores: list[tuple[MissionStore, float]]) -> None:
    seen: dict[str, int] = {"ok": 0, "ambiguous": 0, "unknown": 0}
    for store, last in stores:
        for t in [None, *(float(k) for k in range(1, int(last) + 2))]:
            view: LSGView = store if t is None else store.at(t)
            suffix = "" if t is None else f" as of {t!r}"
            resolver = Resolver(store)
            for target in view.targets():
                level_names = {lab for lab, _ in _levels(view, target)} | {"LEVEL-1"}
                for name in NAMES:
                    for level_name in sorted(level_names):
                        want = _expect(brute_in_level, view, target, level_name, name)
                        text = f"visit {name} in {level_name} of {target}{suffix}"
                        seen[_check(resolver, text, want)] += 1
                    want = _expect(brute_of_target, view, target, name)
                    seen[_check(resolver, f"visit {name} of {target}{suffix}", want)] += 1
    assert min(seen.values()) > 100, seen


def test_paths_match_the_graph_live_and_as_of_every_instant(
        stores: list[tuple[MissionStore, float]]) -> None:
    """``visit T/L/P/F`` names the feature F seen from pose P (exact spelling, else the one
    label of the level equal ignoring case); the brute force checks it per pose graph."""
    checked = 0
    for store, last in stores:
        for t in [None, *(float(k) for k in range(1, int(last) + 2, 2))]:
            view: LSGView = store if t is None else store.at(t)
            suffix = "" if t is None else f" as of {t!r}"
            resolver = Resolver(store)
            for target in view.targets():
                for level_label, level in _levels(view, target):
                    poses, features = _level_contents(view, target, level)
                    for pose_label, pose in poses:
                        for name in ("hood-0", "HOOD-0", "hood-1", "roof-2", "Roof-1"):
                            key, _ = _key(name, [lab for lab, _ in features])
                            hits = [term for lab, term in features
                                    if lab == key and term.pose == pose.pose]
                            text = f"visit {target}/{level_label}/{pose_label}/{name}{suffix}"
                            if len(hits) == 1:
                                assert resolver.resolve(parse(text)) == hits[0], text
                            else:
                                assert not hits
                                with pytest.raises(LSGError):
                                    resolver.resolve(parse(text))
                            checked += 1
    assert checked > 500
