"""Mission lifecycle: create, open, read-only, reopen, one writer, engine and schema checks."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from lsg_db import (
    ENGINES,
    EngineMismatchError,
    Layer,
    LocalGraph,
    LSGView,
    MissionExistsError,
    MissionLockedError,
    MissionNotFoundError,
    MissionStore,
    SchemaVersionError,
    Target,
    build_two_car_example,
)


def every_local_graph(view: LSGView, store: MissionStore) -> dict[tuple[Layer, str], LocalGraph]:
    graphs = {(Layer.TARGET, view.agent): view.local_graph(Layer.TARGET)}
    frontier = [view.agent]
    for layer in (Layer.LEVEL, Layer.POSE, Layer.FEATURE):
        above = [n for p in frontier for n in graphs[(layer_above(layer), p)].children]
        for parent in above:
            graphs[(layer, parent)] = view.local_graph(layer, parent)
        frontier = above
    return graphs


def layer_above(layer: Layer) -> Layer:
    return list(Layer)[layer.depth - 1]


def same_graph(a: LocalGraph, b: LocalGraph) -> bool:
    def edges(g: LocalGraph) -> set[tuple[object, ...]]:
        return {(frozenset((u, v)), k, None if w is None else round(w, 9)) for u, v, k, w in
                g.edges()}

    return (a.ids == b.ids and a.labels == b.labels and np.allclose(a.positions, b.positions)
            and edges(a) == edges(b))


def test_reopen_rebuilds_the_same_mirror(tmp_path: Path) -> None:
    live = build_two_car_example(tmp_path / "m", images=False)
    live_graphs = every_local_graph(live, live)
    past = {t: every_local_graph(live.at(t), live) for t in (5.0, 100.0)}
    stats, timeline = live.stats(), live.timeline()
    live.close()
    with MissionStore.open(tmp_path / "m", read_only=True) as again:
        rebuilt = every_local_graph(again, again)
        assert live_graphs.keys() == rebuilt.keys() and len(rebuilt) == 1 + 2 + 45 + 2
        assert all(same_graph(live_graphs[k], rebuilt[k]) for k in live_graphs)
        for t, graphs in past.items():
            again_past = every_local_graph(again.at(t), again)
            assert graphs.keys() == again_past.keys()
            assert all(same_graph(graphs[k], again_past[k]) for k in graphs)
        assert again.stats() == stats
        assert again.timeline().equals(timeline)
        assert again.t_last == live.t_last


def test_create_refuses_an_existing_mission(two_car_path: Path) -> None:
    with pytest.raises(MissionExistsError):
        MissionStore.create(two_car_path)


def test_open_missing_mission(tmp_path: Path) -> None:
    with pytest.raises(MissionNotFoundError, match="no mission"):
        MissionStore.open(tmp_path / "nothing-here")


def test_read_only_open_reads_everything(two_car: MissionStore) -> None:
    assert two_car.read_only
    assert two_car.local_graph(Layer.TARGET).labels == ("spot", "car-0", "car-1")
    assert two_car.node("car-1").properties["class"] == "car"


def test_context_manager_and_close_release_the_writer_lock(tmp_path: Path) -> None:
    with MissionStore.create(tmp_path / "m") as s, pytest.raises(MissionLockedError,
                                                                 match="this process"):
        MissionStore.open(tmp_path / "m")
    # released: a new writer is welcome
    with MissionStore.open(tmp_path / "m") as s2, s2.transaction(t=1) as tx:
        tx.add(Target("car-0", "car", (1, 1, 1), 0.5, 1, (10, 10)))
    s.close()  # idempotent


HOLD_WRITER = """
import sys, time
from lsg_db import MissionStore
store = MissionStore.open(sys.argv[1])
print("ready", flush=True)
time.sleep(60)
"""


def test_second_writer_in_another_process_gets_a_clear_error(tmp_path: Path) -> None:
    MissionStore.create(tmp_path / "m").close()
    child = subprocess.Popen([sys.executable, "-c", HOLD_WRITER, str(tmp_path / "m")],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        with pytest.raises(MissionLockedError, match=f"being written by PID {child.pid}"):
            MissionStore.open(tmp_path / "m")
    finally:
        child.kill()
        child.wait()
    MissionStore.open(tmp_path / "m").close()  # the dead writer's lock is gone


@pytest.mark.ladybug_only
def test_reader_sees_a_mission_while_another_process_writes(two_car_path: Path,
                                                            tmp_path: Path) -> None:
    """ladybug lets readers open a mission another process is writing (kuzu does not)."""
    import shutil

    shutil.copytree(two_car_path, tmp_path / "m")
    child = subprocess.Popen([sys.executable, "-c", HOLD_WRITER, str(tmp_path / "m")],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        with MissionStore.open(tmp_path / "m", read_only=True) as reader:
            assert reader.local_graph(Layer.TARGET).order == 3
    finally:
        child.kill()
        child.wait()


def test_mission_of_the_other_engine_is_refused(tmp_path: Path, engine: str) -> None:
    other = next(e for e in ENGINES if e != engine)
    code = f"from lsg_db import MissionStore; MissionStore.create({str(tmp_path / 'm')!r}).close()"
    subprocess.run([sys.executable, "-c", code], check=True,
                   env={**os.environ, "LSG_ENGINE": other})
    with pytest.raises(EngineMismatchError, match=f"written by {other}") as info:
        MissionStore.open(tmp_path / "m")
    assert f"LSG_ENGINE={other}" in str(info.value)


def test_schema_version_mismatch_is_refused(tmp_path: Path) -> None:
    MissionStore.create(tmp_path / "m").close()
    manifest = tmp_path / "m" / "mission.json"
    data = json.loads(manifest.read_text())
    for version, hint in ((0, "lsg migrate"), (99, "upgrade lsg-db")):
        data["schema_version"] = version
        manifest.write_text(json.dumps(data))
        with pytest.raises(SchemaVersionError, match=hint):
            MissionStore.open(tmp_path / "m")


def test_manifest_records_engine_and_schema(two_car: MissionStore, engine: str) -> None:
    m = two_car.manifest
    assert m.engine == engine and m.schema_version == two_car.schema.version
    assert m.scenario == "campus-two-cars"
    meta = dict(two_car.query("MATCH (m:LSGMeta) RETURN m.key, m.value").to_pylist()[i].values()
                for i in range(4))
    assert meta["engine"] == engine and meta["schema_version"] == str(m.schema_version)


def test_engine_selection(monkeypatch: pytest.MonkeyPatch) -> None:
    from lsg_db import EngineError, engine_name

    monkeypatch.setenv("LSG_ENGINE", "KUZU")
    assert engine_name() == "kuzu" and engine_name("ladybug") == "ladybug"
    monkeypatch.delenv("LSG_ENGINE")
    assert engine_name() == "ladybug"
    with pytest.raises(EngineError, match="unknown storage engine"):
        engine_name("neo4j")


def test_two_engines_never_load_into_one_process(engine: str) -> None:
    other = next(e for e in ENGINES if e != engine)
    code = textwrap.dedent(f"""
        import lsg_db
        from lsg_db._engine import load_engine
        load_engine({engine!r})
        try:
            load_engine({other!r})
        except lsg_db.EngineError as e:
            print("refused:", e)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.startswith("refused:") and "already loaded" in out.stdout
