"""The analysis on a mission made in the test: a short campus mission of the FLIE loop
(``lsg mission run campus-two-cars``), through every notebook, ``lsg report``, ``lsg viz``
and a fleet with the two-car mission."""

from __future__ import annotations

import base64
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from adapters import _cli
from adapters.analysis import phase_spans, run_notebook
from lsg_db import Layer, MissionStore, Phase

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif("mission" not in _cli.COMMANDS,
                       reason="the mission runner (lsg mission run) is not on this branch yet"),
]


@pytest.fixture(scope="module")
def campus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("campus") / "mission"
    code = _cli.main(["mission", "run", "campus-two-cars", "--segmenter", "gt", "--out", str(out),
                      "--then", "return to base"])
    assert code == 0
    return out


def _figures(nb: object) -> list[np.ndarray]:
    return [np.asarray(Image.open(io.BytesIO(base64.b64decode(o["data"]["image/png"]))))
            for c in nb.cells for o in c.get("outputs", [])  # type: ignore[attr-defined]
            if "image/png" in o.get("data", {})]


def test_mission_analysis_on_the_campus_mission(campus: Path) -> None:
    nb = run_notebook("mission_analysis", mission=campus)
    figures = _figures(nb)
    with MissionStore.open(campus, read_only=True) as store:
        stats = store.stats()
        spans = phase_spans(store)
        events = store.events().num_rows
    assert events > 0 and {s.phase for s in spans} >= {Phase.EXPLORE_360, Phase.INSPECT}
    assert len(figures) >= 4  # layers, map, Table I, phases (and HP/VP where both ran)
    assert all(f.shape[0] > 100 and f.std() > 5 for f in figures)
    out = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", [])
                  if o.get("name") == "stdout")
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["events"] == events
    assert summary["layers"] == {layer.value: {"order": s.order, "union": s.order_union,
                                               "size": s.size} for layer, s in stats.items()}
    assert stats[Layer.POSE].order_union > 0  # the loop inspected something


def test_lsg_explorer_on_the_campus_mission(campus: Path) -> None:
    nb = run_notebook("lsg_explorer", mission=campus)
    assert len(_figures(nb)) == 1


def test_fleet_of_the_campus_and_two_car_missions(campus: Path, two_car_path: Path) -> None:
    nb = run_notebook("fleet", mission=campus, env={"LSG_FLEET_MISSIONS": str(two_car_path)})
    out = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", [])
                  if o.get("name") == "stdout")
    assert "2 mission ids in the dataset" in out


def test_report_and_recording_of_the_campus_mission(campus: Path, tmp_path: Path) -> None:
    page = tmp_path / "campus.html"
    assert _cli.main(["report", str(campus), "--out", str(page)]) == 0
    html = page.read_text(encoding="utf-8")
    assert len(re.findall(r'src="data:image/png;base64,', html)) >= 3
    assert "Table I" in html and "return to base" in html
    rerun_chunk = pytest.importorskip("rerun.chunk", reason="needs the viz extra")
    rrd = tmp_path / "campus.rrd"
    assert _cli.main(["viz", str(campus), "--rrd", str(rrd)]) == 0
    last: dict[str, dict[str, object]] = {}
    images = 0
    for chunk in rerun_chunk.RrdReader(str(rrd)).stream().to_chunks():
        for row in chunk.to_record_batch().to_pylist():
            if chunk.entity_path == "/lsg/robot/camera/rgb":
                images += 1
            if chunk.entity_path.endswith("/nodes") and (
                    chunk.entity_path not in last
                    or row["mission"] >= last[chunk.entity_path]["mission"]):  # type: ignore[operator]
                last[chunk.entity_path] = row
    with MissionStore.open(campus, read_only=True) as store:
        stats = store.stats()
        with_image = store.query("MATCH (p:Pose) WHERE p.image IS NOT NULL "
                                 "RETURN count(p) AS n").column("n")[0].as_py()
    for layer in Layer:
        assert len(last[f"/lsg/{layer.value}/nodes"]["Points3D:positions"]) == \
            stats[layer].order  # type: ignore[arg-type]
    assert images == with_image == stats[Layer.POSE].order_union
