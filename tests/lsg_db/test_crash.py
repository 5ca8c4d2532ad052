"""Crash safety: a writer killed with SIGKILL at random moments loses no committed frame and
leaves no partial one."""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lsg_db import EdgeKind, Layer, Level, LevelEdge, MissionStore, Target, TargetEdge

WRITER = """
import sys
from lsg_db import EdgeKind, Feature, FeatureEdge, Layer, MissionStore, Pose, PoseEdge
store = MissionStore.open(sys.argv[1])
level = "car-0/Level-0"
i = store.local_graph(Layer.POSE, level).order - 1
while True:
    with store.transaction(t=10.0 + i) as tx:
        pose = tx.add(Pose(level, i, (float(i), 0.0, 0.7, 0.0, 0.0, 0.0, 1.0)))
        tx.add(PoseEdge(f"{level}/pose-{i - 1}" if i else level, pose))
        for k in range(6):
            f = tx.add(Feature(pose, f"part{k}-{i}", f"part{k}", (float(i), 1.0, 1.0), 0.9, 50))
            tx.add(FeatureEdge(pose, f, EdgeKind.SYMBOLIC))
    print(i, flush=True)
    i += 1
"""


def check_frames(store: MissionStore) -> int:
    """Every frame is whole: pose i, its chain edge, 6 features with their edges."""
    poses = store.local_graph(Layer.POSE, "car-0/Level-0")
    n = poses.order - 1
    assert poses.children == tuple(f"car-0/Level-0/pose-{i}" for i in range(n))
    assert poses.size == n
    for pose in poses.children:
        features = store.local_graph(Layer.FEATURE, pose)
        assert (features.order, features.size) == (7, 6), pose
    db = store.query("MATCH (p:Pose) RETURN count(p) AS c").to_pylist()[0]["c"]
    db_features = store.query("MATCH (:Pose)-[e:FEATURE_EDGE]->(:Feature) RETURN count(e) AS c")
    assert db == n and db_features.to_pylist()[0]["c"] == 6 * n
    return n


@pytest.mark.slow
def test_sigkill_during_writes_loses_nothing_committed(tmp_path: Path) -> None:
    path = tmp_path / "m"
    with MissionStore.create(path) as store, store.transaction(t=1) as tx:
        tx.add(Target("car-0", "car", (0, 0, 0.7), 0.9, 10, (64, 48)))
        tx.add(TargetEdge("agent", "car-0", EdgeKind.SYMBOLIC))
        tx.add(Level("car-0", 0, (0, 0, 0.7)))
        tx.add(LevelEdge("car-0", "car-0/Level-0", EdgeKind.SYMBOLIC))
    rng = random.Random(20261213)
    confirmed = -1
    kills = 0
    for _ in range(12):
        child = subprocess.Popen([sys.executable, "-c", WRITER, str(path)],
                                 stdout=subprocess.PIPE, text=True)
        assert child.stdout is not None
        first = child.stdout.readline()  # wait until it writes, then kill at a random moment
        assert first.strip().isdigit(), first
        time.sleep(rng.uniform(0.0, 0.4))
        child.send_signal(signal.SIGKILL)
        out, _ = child.communicate()
        printed = [int(line) for line in [first, *out.splitlines()] if line.strip()]
        confirmed = max(confirmed, *printed)
        kills += child.returncode == -signal.SIGKILL
        with MissionStore.open(path, read_only=True) as store:
            n = check_frames(store)
        assert n - 1 >= confirmed  # every acknowledged frame survived
        assert n - 1 <= confirmed + 1  # at most the frame committed before its print
        confirmed = n - 1
    assert kills >= 10
    with MissionStore.open(path) as store:  # and the mission accepts new writes
        with store.transaction(t=10_000) as tx:
            tx.add(Level("car-0", 1, (0, 0, 2.0)))
        assert store.local_graph(Layer.LEVEL, "car-0").order == 3
