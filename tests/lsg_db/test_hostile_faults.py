"""SIGKILL at random points of imports, exports and image-writing frames: never a partial
mission or dataset that later reads as valid (checked with ``verify_mission`` and the import's
own validation), and what a kill leaves is swept by the next run."""

from __future__ import annotations

import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lsg_db import (
    Invariant,
    LSGError,
    MissionStore,
    export_parquet,
    import_parquet,
    verify_mission,
)

_IMPORT = """
import sys
from lsg_db import import_parquet
import_parquet(sys.argv[1], sys.argv[2]).close()
"""

_EXPORT = """
import sys
from lsg_db import MissionStore, export_parquet
with MissionStore.open(sys.argv[1], read_only=True) as store:
    export_parquet(store, sys.argv[2], embed_images=sys.argv[3] == "embed")
"""

_FRAMES = """
import sys
import numpy as np
from lsg_db import Level, MissionStore, Pose, Target
rng = np.random.default_rng(0)
with MissionStore.open(sys.argv[1]) as store:
    t0 = store.t_last + 1.0
    with store.transaction(t=t0) as tx:
        tx.add(Target("car-9", "car", (40, 40, 0.8), 0.9, 500, (64, 48)))
        tx.add(Level(parent="car-9", index=0, position=(40, 40, 0)))
    print("ready", flush=True)
    for i in range(100000):
        with store.transaction(t=t0 + 1.0 + i) as tx:
            for k in range(3):
                tx.add(Pose(parent="car-9/Level-0", index=3 * i + k,
                            pose=(40.0 + i, 41.0, 0.0, 0.0, 0.0, 0.0, 1.0),
                            image=rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)))
"""


def _run(code: str, *args: str) -> float:
    started = time.monotonic()
    subprocess.run([sys.executable, "-c", code, *args], check=True, timeout=120)
    return time.monotonic() - started


def _kill_after(code: str, delay: float, *args: str) -> None:
    proc = subprocess.Popen([sys.executable, "-c", code, *args])
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)


def _same_as(store: MissionStore, source: MissionStore, what: str) -> None:
    assert store.stats() == source.stats(), f"{what}: a partial mission"
    for node in ("car-0", "car-1/Level-0/pose-3"):
        path, original = store.image_path(node), source.image_path(node)
        assert path is not None and original is not None
        assert path.read_bytes() == original.read_bytes(), f"{what}: {node}"


@pytest.mark.slow
def test_sigkill_during_import_leaves_no_partial_mission(two_car: MissionStore,
                                                         tmp_path: Path) -> None:
    dataset = tmp_path / "ds"
    export_parquet(two_car, dataset, embed_images=True)
    duration = _run(_IMPORT, str(dataset), str(tmp_path / "full"))
    rng = random.Random(14)
    outcomes = {"absent": 0, "complete": 0}
    for trial in range(12):
        target = tmp_path / f"trial-{trial}"
        if trial % 2:
            target.mkdir()  # an existing empty directory
        _kill_after(_IMPORT, rng.uniform(0.3, 1.0) * duration, str(dataset), str(target))
        if not target.exists() or not any(target.iterdir()):
            outcomes["absent"] += 1
            # the next import into the same place sweeps what the killed one left beside it
            import_parquet(dataset, target).close()
            left = [p for p in tmp_path.glob(f".{target.name}.importing-*")
                    if (p / "writer.lock").exists()]
            assert left == [], f"trial {trial}: {left}"
        else:
            outcomes["complete"] += 1
        assert verify_mission(target) == [], f"trial {trial}"
        with MissionStore.open(target, read_only=True) as store:
            _same_as(store, two_car, f"trial {trial}")
    assert sum(outcomes.values()) == 12


@pytest.mark.slow
def test_sigkill_during_export_leaves_no_dataset_that_imports(two_car: MissionStore,
                                                              tmp_path: Path) -> None:
    source = str(two_car.path)
    duration = _run(_EXPORT, source, str(tmp_path / "full"), "files")
    rng = random.Random(41)
    outcomes = {"no mission": 0, "complete": 0}
    for trial in range(10):
        out = tmp_path / f"ds-{trial}"
        embed = "embed" if trial % 2 else "files"
        _kill_after(_EXPORT, rng.uniform(0.3, 1.0) * duration, source, str(out), embed)
        target = tmp_path / f"imported-{trial}"
        try:
            import_parquet(out, target).close()
        except LSGError:  # the import's own validation refuses what the kill left
            assert not target.exists()
            outcomes["no mission"] += 1
            # exporting again sweeps the leftovers and gives a dataset that imports
            export_parquet(two_car, out, embed_images=bool(trial % 2))
            assert not list(out.glob(".lsg-export-*"))
            import_parquet(out, target).close()
        else:
            outcomes["complete"] += 1
        assert verify_mission(target) == [], f"trial {trial}"
        with MissionStore.open(target, read_only=True) as store:
            _same_as(store, two_car, f"trial {trial}")
    assert sum(outcomes.values()) == 10


@pytest.mark.slow
def test_sigkill_during_frames_that_write_images_leaves_no_orphan_png(two_car_path: Path,
                                                                      tmp_path: Path) -> None:
    rng = random.Random(7)
    for trial in range(10):
        mission = tmp_path / f"m-{trial}"
        shutil.copytree(two_car_path, mission)
        proc = subprocess.Popen([sys.executable, "-c", _FRAMES, str(mission)],
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.05, 0.6))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        proc.stdout.close()
        found = verify_mission(mission)
        # a kill may leave a frame's hidden pending images (and, after its commit, nodes
        # whose image is still pending), never a PNG that no node names
        assert all(v.repairable and v.invariant in (Invariant.FILES, Invariant.IMAGE)
                   for v in found), f"trial {trial}: {found}"
        assert not any("no node names" in v.message for v in found)
        with MissionStore.open(mission):  # the writable open sweeps them
            pass
        assert verify_mission(mission) == [], f"trial {trial}"
