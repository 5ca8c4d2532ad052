"""Every analysis notebook runs headless on a mission, and what it shows holds."""

from __future__ import annotations

import base64
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from adapters.analysis import NOTEBOOKS, NotebookError, notebook_path, run_notebook
from lsg_db import Layer, MissionNotFoundError, MissionStore

pytestmark = pytest.mark.slow


def _images(nb: Any) -> list[np.ndarray]:
    out = []
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            png = o.get("data", {}).get("image/png")
            if png:
                out.append(np.asarray(Image.open(io.BytesIO(base64.b64decode(png)))))
    return out


def _stdout(nb: Any) -> str:
    return "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", [])
                   if o.get("output_type") == "stream" and o.get("name") == "stdout")


def _non_empty(image: np.ndarray) -> bool:
    """A figure with something drawn: many distinct colours, not one flat canvas."""
    flat = image.reshape(-1, image.shape[-1])
    return image.shape[0] > 100 and image.shape[1] > 100 and len(np.unique(flat, axis=0)) > 20


def test_every_notebook_is_a_jupytext_percent_file() -> None:
    for name in NOTEBOOKS:
        text = notebook_path(name).read_text()
        assert "format_name: percent" in text and "# %%" in text, name


def test_mission_analysis_on_the_two_car_mission(two_car_path: Path) -> None:
    nb = run_notebook("mission_analysis", mission=two_car_path)
    images = _images(nb)
    assert len(images) >= 3  # layers over time, map, Table I
    assert all(_non_empty(im) for im in images)
    summary = json.loads(_stdout(nb).strip().splitlines()[-1])
    with MissionStore.open(two_car_path, read_only=True) as store:
        stats = store.stats()
        assert summary["mission"] == store.mission_id
    # the paper's two-car LSG (README): cumulative order 3/4/47/202, union 3/2/45/157
    assert {k: v["order"] for k, v in summary["layers"].items()} == {
        layer.value: stats[layer].order for layer in Layer} == {
        "target": 3, "level": 4, "pose": 47, "feature": 202}
    assert summary["layers"]["feature"]["union"] == 157
    assert summary["queries"] == 4  # Return to Base and the paper's three operator queries
    html = "".join(o["data"].get("text/html", "") for c in nb.cells
                   for o in c.get("outputs", []) if "data" in o)
    assert "Visit tailgate-1 in Level-0 of car-1" in html and "paper pose ms" in html


def test_mission_analysis_on_a_logged_mission(short_mission_path: Path) -> None:
    """With an event log: the trajectory by phase, HP against VP and phase durations too."""
    nb = run_notebook("mission_analysis", mission=short_mission_path)
    images = _images(nb)
    assert len(images) == 5  # layers, map, Table I, HP vs VP, phases
    assert all(_non_empty(im) for im in images)
    out = _stdout(nb)
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["events"] == 16 and summary["queries"] == 3  # 1 recorded, 2 planned
    # phase durations as the log says: explore_360 0-6 s, inspect 12-40 s, operator 60-75 s
    durations = dict(ln.split() for ln in out.splitlines()
                     if ln.split() and ln.split()[0] in {"explore_360", "inspect", "operator"}
                     and len(ln.split()) == 2)
    assert {k: float(v) for k, v in durations.items()} == {
        "explore_360": 6.0, "inspect": 28.0, "operator": 15.0}
    html = "".join(o["data"].get("text/html", "") for c in nb.cells
                   for o in c.get("outputs", []) if "data" in o)
    assert "Visit door-4 in Level-0 of car-0" in html and ">events<" in html


def test_lsg_explorer_on_the_two_car_mission(two_car_path: Path) -> None:
    nb = run_notebook("lsg_explorer", mission=two_car_path)
    assert len(_images(nb)) == 1 and _non_empty(_images(nb)[0])
    out = _stdout(nb)
    assert "MATCH (n:Target)" in out  # the Cypher of the DSL question
    assert "car-0/Level-0: 24 nodes, 24 edges" in out  # the larger pose graph, as the paper


def test_fleet_of_two_missions(two_car_path: Path, second_mission_path: Path) -> None:
    nb = run_notebook("fleet", mission=two_car_path,
                      env={"LSG_FLEET_MISSIONS": str(second_mission_path)})
    assert "2 mission ids in the dataset" in _stdout(nb)
    assert len(_images(nb)) == 1 and _non_empty(_images(nb)[0])


def test_a_failing_cell_fails_the_run(tmp_path: Path, two_car_path: Path) -> None:
    broken = tmp_path / "broken.py"
    broken.write_text("# %%\nx = 1\n\n# %%\nassert x == 2, 'the figure disagrees'\n")
    with pytest.raises(NotebookError, match=r"broken.py failed in cell 1: AssertionError: "
                                            r"the figure disagrees"):
        run_notebook(str(broken), mission=two_car_path)


def test_a_directory_that_is_not_a_mission(tmp_path: Path) -> None:
    with pytest.raises(MissionNotFoundError, match="not a mission directory"):
        run_notebook("mission_analysis", mission=tmp_path)
