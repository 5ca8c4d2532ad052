"""Hostile input through the ``lsg`` command line: one error line, exit 1, nothing written
outside the mission, no mission deleted from under its writer."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from adapters import _cli
from lsg_db import MissionStore, export_parquet


def _set_cell(dataset: Path, folder: str, column: str, row: int, value: object) -> None:
    part = next((dataset / folder).glob("mission_id=*/part-0.parquet"))
    table = pq.read_table(part)
    values = table.column(column).to_pylist()
    values[row] = value
    field = table.schema.field(column)
    pq.write_table(table.set_column(table.column_names.index(column), column,
                                    pa.array(values, field.type)), part)


def test_import_of_an_image_path_outside_the_mission_exits_1(
        two_car: MissionStore, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    export_parquet(two_car, tmp_path / "ds", embed_images=True)
    victim = tmp_path / "victim"
    _set_cell(tmp_path / "ds", "target", "image", 0, str(victim))
    assert _cli.main(["import", str(tmp_path / "ds"), str(tmp_path / "copy")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("lsg: error: Target 'car-0'.image: must be a path inside")
    assert err.count("\n") == 1
    assert not victim.exists() and not (tmp_path / "copy").exists()
