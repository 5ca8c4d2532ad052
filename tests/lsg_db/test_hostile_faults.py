"""SIGKILL at random points of an import: never a partial mission that reads as valid."""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lsg_db import LSGError, MissionStore, export_parquet

_IMPORT = """
import sys
from lsg_db import import_parquet
import_parquet(sys.argv[1], sys.argv[2]).close()
"""


@pytest.mark.slow
def test_sigkill_during_import_leaves_no_partial_mission(two_car: MissionStore,
                                                         tmp_path: Path) -> None:
    dataset = tmp_path / "ds"
    export_parquet(two_car, dataset, embed_images=True)
    started = time.monotonic()
    subprocess.run([sys.executable, "-c", _IMPORT, str(dataset), str(tmp_path / "full")],
                   check=True, timeout=120)
    duration = time.monotonic() - started
    rng = random.Random(14)
    outcomes = {"absent": 0, "complete": 0}
    for trial in range(12):
        target = tmp_path / f"trial-{trial}"
        if trial % 2:
            target.mkdir()  # an existing empty directory
        proc = subprocess.Popen([sys.executable, "-c", _IMPORT, str(dataset), str(target)])
        time.sleep(rng.uniform(0.3, 1.0) * duration)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        if not target.exists() or not any(target.iterdir()):
            outcomes["absent"] += 1
            continue
        try:
            store = MissionStore.open(target, read_only=True)
        except LSGError as exc:  # pragma: no cover - would be a partial mission
            pytest.fail(f"trial {trial}: {target} holds an unreadable mission: {exc}")
        with store:
            assert store.stats() == two_car.stats(), f"trial {trial}: a partial mission"
            for node in ("car-0", "car-1/Level-0/pose-3"):
                path, source = store.image_path(node), two_car.image_path(node)
                assert path is not None and source is not None
                assert path.read_bytes() == source.read_bytes(), f"trial {trial}: {node}"
        outcomes["complete"] += 1
    assert sum(outcomes.values()) == 12
