# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A fleet of missions
#
# Many missions (seeds × scenarios × robots) in one Parquet dataset, each its own
# `mission_id=` partition, asked with DuckDB: inspected ratio, time per target, poses per
# target, planner times.
#
# The dataset is `$LSG_FLEET` when set; otherwise one is made in a temporary folder from
# `$LSG_MISSION` (default: the README's mission) and the missions listed in
# `$LSG_FLEET_MISSIONS` (separated by `:`).

# %%
# %matplotlib inline
import os
import shutil
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
from IPython.display import display

from adapters.analysis import append_mission, dataset_missions, fleet_query, open_mission
from lsg_db import Layer

if os.environ.get("LSG_FLEET"):
    dataset = Path(os.environ["LSG_FLEET"])
    reference = None
else:
    dataset = Path(tempfile.mkdtemp(prefix="lsg-fleet-")) / "fleet"
    paths = [None] + [p for p in os.environ.get("LSG_FLEET_MISSIONS", "").split(":") if p]
    reference = {}
    for path in paths:
        with open_mission(path) as store:
            append_mission(store, dataset)
            reference[store.mission_id] = {
                layer: s.order_union for layer, s in store.stats().items()}
missions = dataset_missions(dataset)
print(f"{dataset}: {len(missions)} mission(s)")

# %%
overview = fleet_query(dataset, """
    SELECT m.mission_id,
           json_extract_string(m.manifest, '$.scenario') AS scenario,
           count(t.id) FILTER (WHERE t.status <> 'pruned') AS targets,
           count(t.id) FILTER (WHERE t.status = 'inspected') AS inspected,
           round(count(t.id) FILTER (WHERE t.status = 'inspected')
                 / nullif(count(t.id) FILTER (WHERE t.status <> 'pruned'), 0), 3)
               AS inspected_ratio
    FROM missions m LEFT JOIN target t USING (mission_id)
    GROUP BY ALL ORDER BY m.mission_id""").to_pandas()
assert sorted(overview["mission_id"]) == missions
display(overview)

# %% [markdown]
# ## Poses and time per inspected target
#
# Time per target: from the target's first view pose to its inspection's end
# (`t_inspected`).

# %%
per_target = fleet_query(dataset, """
    SELECT t.mission_id, t.id AS target, count(p.id) AS poses,
           max(t.t_inspected) - min(p.t_created) AS inspect_s
    FROM target t
    JOIN level l ON l.mission_id = t.mission_id AND l.parent = t.id
    JOIN pose p ON p.mission_id = l.mission_id AND p.parent = l.id
    WHERE t.status = 'inspected' AND p.t_removed IS NULL
    GROUP BY ALL ORDER BY ALL""").to_pandas()
if reference is not None:
    for mission, counts in reference.items():
        ours = per_target[per_target["mission_id"] == mission]["poses"].sum()
        assert ours == counts[Layer.POSE], (mission, ours, counts[Layer.POSE])
fig, (ax_p, ax_t) = plt.subplots(1, 2, figsize=(9, 3.5))
for mission, group in per_target.groupby("mission_id"):
    ax_p.bar(group["target"] + "\n" + mission[-8:], group["poses"])
    ax_t.bar(group["target"] + "\n" + mission[-8:], group["inspect_s"])
ax_p.set_ylabel("view poses")
ax_t.set_ylabel("inspection time (s)")
for ax in (ax_p, ax_t):
    ax.tick_params(axis="x", labelsize=6, rotation=90)
fig.suptitle("per inspected target, all missions")
fig.tight_layout()
plt.show()
display(per_target.groupby("mission_id")[["poses", "inspect_s"]].agg(["count", "median"]))

# %% [markdown]
# ## Planner times
#
# Routes the mission loops recorded in their event logs (`planner` and `time_ms` in each
# event's detail).

# %%
planning = fleet_query(dataset, """
    SELECT mission_id, phase,
           coalesce(json_extract_string(detail, '$.planner'), 'hp') AS planner,
           count(*) AS plans,
           median(CAST(json_extract(detail, '$.time_ms') AS DOUBLE)) AS median_ms
    FROM missionevent
    WHERE json_extract(detail, '$.time_ms') IS NOT NULL
    GROUP BY ALL ORDER BY ALL""").to_pandas()
print(planning.to_string() if len(planning) else
      "no mission of this fleet recorded planning times in its event log")

# %%
ids = fleet_query(dataset, "SELECT count(DISTINCT mission_id) AS n FROM missions")
assert ids.column("n")[0].as_py() == len(missions)
print(f"{len(missions)} mission ids in the dataset")

# %%
if reference is not None:  # the dataset was made here: leave nothing behind
    shutil.rmtree(dataset.parent)
