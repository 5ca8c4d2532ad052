"""Mission analysis: what the notebooks, ``lsg report``, ``lsg viz`` and ``lsg fleet`` read.

Plain functions over a mission's store (its timeline, statistics, events, local graphs and
Cypher) returning records and Arrow tables; plotting lives in the notebooks under
``notebooks/``, which :func:`run_notebook` executes headless.

>>> from adapters.analysis import table_one
>>> [p.query for p in table_one(store)][:2]   # the two-car example's Table I
['Return to Base', 'Visit front-bumper-1 in Level-0 of car-1']
"""

from __future__ import annotations

from ._fleet import append_mission, check_dataset, dataset_missions, fleet_query
from ._mission import (
    DEFAULT_MISSION,
    MISSION_ENV,
    MapLayers,
    PhaseSpan,
    Trajectory,
    layer_counts,
    map_layers,
    mission_path,
    open_mission,
    phase_at,
    phase_spans,
    scenario_of,
    trajectory,
)
from ._notebooks import NOTEBOOKS, NotebookError, notebook_path, run_notebook
from ._report import Report, render_html, write_report
from ._table import (
    PAPER_QUERIES,
    PAPER_TABLE_I,
    LayerCost,
    QueryPlan,
    end_position,
    operator_queries,
    recorded_plans,
    table_one,
    table_rows,
)

__all__ = [
    "DEFAULT_MISSION",
    "MISSION_ENV",
    "NOTEBOOKS",
    "PAPER_QUERIES",
    "PAPER_TABLE_I",
    "LayerCost",
    "MapLayers",
    "NotebookError",
    "PhaseSpan",
    "QueryPlan",
    "Report",
    "Trajectory",
    "append_mission",
    "check_dataset",
    "dataset_missions",
    "end_position",
    "fleet_query",
    "layer_counts",
    "map_layers",
    "mission_path",
    "notebook_path",
    "open_mission",
    "operator_queries",
    "phase_at",
    "phase_spans",
    "recorded_plans",
    "render_html",
    "run_notebook",
    "scenario_of",
    "table_one",
    "table_rows",
    "trajectory",
    "write_report",
]
