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
# # Mission analysis
#
# How a mission's Layered Semantic Graph grew, where the robot went, and what the operator's
# queries cost: the paper's figures and its Table I, redrawn from the mission's own store.
# The mission is `$LSG_MISSION` (default: the README's mission). Every figure is checked
# against the store before it is shown.

# %%
# %matplotlib inline
import json

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import display
from matplotlib.patches import Polygon, Rectangle

from adapters.analysis import (
    PAPER_TABLE_I,
    map_layers,
    open_mission,
    phase_at,
    phase_spans,
    recorded_plans,
    scenario_of,
    table_one,
    table_rows,
    trajectory,
)
from lsg_db import Layer, Phase, Status

store = open_mission()
m = store.manifest
print(f"mission {m.mission_id}  scenario {m.scenario or '-'}  engine {m.engine}  "
      f"schema v{m.schema_version}  last change at t = {store.t_last:.1f} s")

# %% [markdown]
# ## Order and size per layer over mission time
#
# *Cumulative* order counts each local graph's parent copy, as the paper's plots do; *union*
# order counts every node once, in its own layer. Size is the number of edges.

# %%
timeline = store.timeline().to_pandas()
stats = store.stats()
fig, (ax_order, ax_size) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
for layer in Layer:
    rows = timeline[timeline["layer"] == layer.value]
    line, = ax_order.step(rows["t"], rows["order"], where="post", label=f"{layer.value}")
    ax_order.step(rows["t"], rows["order_union"], where="post", ls="--",
                  color=line.get_color(), label=f"{layer.value} (union)")
    ax_size.step(rows["t"], rows["size"], where="post", color=line.get_color(),
                 label=layer.value)
    last = rows.iloc[-1]
    assert (last["order"], last["order_union"], last["size"]) == (
        stats[layer].order, stats[layer].order_union, stats[layer].size), layer
ax_order.set_ylabel("graph order |N|")
ax_size.set_ylabel("graph size |E|")
ax_size.set_xlabel("mission time (s)")
ax_order.legend(ncol=2, fontsize=7)
ax_size.legend(fontsize=7)
ax_order.set_title("LSG order and size per layer")
fig.tight_layout()
plt.show()
display(pd.DataFrame([{"layer": layer.value, "order": s.order, "union": s.order_union,
               "size": s.size, "local graphs": s.local_graphs}
              for layer, s in stats.items()]))

# %% [markdown]
# ## Where the robot went
#
# Top-down map: the trajectory (coloured by the mission loop's phase where the mission logged
# its events), targets with their status, the view-pose polygon of each inspected target, the
# features, and the scenario's buildings when the mission ran in the simulator.

# %%
layers = map_layers(store)
path = trajectory(store)
spans = phase_spans(store)
world = scenario_of(store)
PHASE_COLOURS = dict(zip(Phase, plt.get_cmap("tab10").colors, strict=False))
STATUS_MARKERS = {Status.DETECTED: ("o", "tab:orange"), Status.INSPECTED: ("s", "tab:green"),
                  Status.PRUNED: ("x", "tab:gray")}

fig, ax = plt.subplots(figsize=(8, 8))
if world is not None:
    for ob in world.obstacles:
        (cx, cy, _), (hx, hy, _) = ob.position, ob.half_extents
        ax.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy,
                               angle=float(np.degrees(ob.yaw)), rotation_point="center",
                               color="0.75", zorder=0))
for t in layers.targets:
    if t["polygon"]:
        ax.add_patch(Polygon(t["polygon"], closed=True, fill=False, ls=":", color="tab:green"))
if layers.features:
    f = np.asarray([r["position"] for r in layers.features])
    ax.scatter(f[:, 0], f[:, 1], s=3, color="tab:purple", alpha=0.5, label="features")
if len(layers.poses):
    ax.scatter(layers.poses[:, 0], layers.poses[:, 1], s=8, color="tab:blue",
               label="view poses")
xy = path.positions[:, :2]
# each step is coloured by the phase half-way through it; a step between two view poses of
# one level is the inspection's own, any other is drawn dashed: the robot's way there was
# not logged, the line is straight
middle = (path.t[1:] + path.t[:-1]) / 2 if len(path.t) > 1 else np.empty(0)
phases = phase_at(spans, middle) if spans else [None] * len(middle)
parent = [store.parent_of(v) if v else None for v in path.view_pose]
for i in range(1, len(xy)):
    colour = PHASE_COLOURS.get(phases[i - 1], "0.3")
    same_level = parent[i] is not None and parent[i] == parent[i - 1]
    ax.plot(xy[i - 1:i + 1, 0], xy[i - 1:i + 1, 1], color=colour, lw=1.5,
            ls="-" if same_level else "--")
for phase in sorted({p for p in phases if p is not None}, key=list(Phase).index):
    ax.plot([], [], color=PHASE_COLOURS[phase], label=f"trajectory: {phase.value}")
if not spans:
    ax.plot([], [], color="0.3", label="trajectory (no mission events)")
ax.plot([], [], color="0.3", ls="--", label="straight line (way not logged)")
for status, (marker, colour) in STATUS_MARKERS.items():
    pts = [t for t in layers.targets if t["status"] == status.value]
    if pts:
        p = np.asarray([t["position"] for t in pts])
        ax.scatter(p[:, 0], p[:, 1], marker=marker, s=90, color=colour,
                   label=f"{status.value} targets", zorder=5)
        for t in pts if status is not Status.PRUNED else ():  # pruned ones: marker only
            ax.annotate(f"Target-{status.letter}-{t['label']}", t["position"][:2], fontsize=8,
                        xytext=(4, 4), textcoords="offset points")
if len(xy):
    ax.scatter(*xy[0], marker="*", s=200, color="k", label="start", zorder=6)
ax.set_aspect("equal")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
ax.set_title(f"{m.scenario or 'mission'}: trajectory {path.length:.1f} m")
ax.legend(fontsize=7, loc="best")
plt.show()

counts = layers.status_counts()
for status in Status:
    assert counts[status] == len(store.targets(status)), f"{status.value} targets on the map"
assert len(layers.poses) == stats[Layer.POSE].order_union, "view poses on the map"
assert len(layers.features) == stats[Layer.FEATURE].order_union, "features on the map"
assert len(path.t) >= 1 + len(layers.poses), "the trajectory passes every view pose"

# %% [markdown]
# ## Table I: the operator's queries
#
# Per layer: planning time (ms), route length (m) and |E|/|N| of the local graphs planned
# over (`*`: summed over several graphs), beside the paper's values (field run on a Jetson
# Orin) where the query is one of the paper's. First the operator queries the mission ran
# (source `events`, as its loop recorded them), then queries planned here on the final LSG
# (source `planned`: the paper's when the mission has its parts, else one visit per inspected
# target), from where the robot ended, each from where the previous one ended.

# %%
plans = table_one(store)
table = pd.DataFrame(table_rows(plans)).set_index("query")
assert len(plans) >= 1
for p in plans:  # a route is at least as long as its parts through the local graphs
    assert p.length >= sum(c.length for c in p.layers.values()) - 1e-6, p.query

labels = [p.query for p in plans]
fig, ax = plt.subplots(figsize=(9, 4))
width = 0.2
x = np.arange(len(plans))
for k, layer in enumerate((Layer.TARGET, Layer.POSE)):
    ours = [p.layers[layer].time_ms if layer in p.layers else 0.0 for p in plans]
    paper = [(PAPER_TABLE_I.get(q, {}).get(layer, (None,))[0] or 0.0) for q in labels]
    ax.bar(x + (2 * k - 1.5) * width, ours, width, label=f"{layer.value} (this mission)")
    ax.bar(x + (2 * k - 0.5) * width, paper, width, alpha=0.5, label=f"{layer.value} (paper)")
ax.set_xticks(x, [q.replace(" in Level-0 of ", "\n") for q in labels], fontsize=7)
ax.set_ylabel("planning time (ms)")
ax.set_title("Table I: hierarchical planning time per layer")
ax.legend(fontsize=7)
fig.tight_layout()
plt.show()
display(table)

# %% [markdown]
# ## HP against VP
#
# The mission loop records which planner produced each route it drove (`planner` in the
# event's detail: `hp` for the hierarchical planner, `vp` for the volumetric baseline).
# Where both exist, their planning times and lengths are compared here.

# %%
routes = pd.DataFrame([
    {"t": p.t, "phase": p.detail["phase"], "query": p.query, "planner": p.detail["planner"],
     "time_ms": p.total_ms, "length": p.length}
    for p in recorded_plans(store, phase=None, planner=None)
], columns=["t", "phase", "query", "planner", "time_ms", "length"])
planners = set(routes["planner"])
if {"hp", "vp"} <= planners:
    fig, (ax_t, ax_l) = plt.subplots(1, 2, figsize=(9, 3.5))
    for name, group in routes.groupby("planner"):
        ax_t.scatter(group["t"], group["time_ms"], label=name)
        ax_l.scatter(group["t"], group["length"], label=name)
    ax_t.set_yscale("log")
    ax_t.set_ylabel("planning time (ms)")
    ax_l.set_ylabel("route length (m)")
    for ax in (ax_t, ax_l):
        ax.set_xlabel("mission time (s)")
        ax.legend()
    fig.suptitle("HP against VP on the mission's routes")
    fig.tight_layout()
    plt.show()
    medians = routes.groupby("planner")[["time_ms", "length"]].median()
    assert (medians["time_ms"] > 0).all()
    display(medians)
else:
    print(f"this mission recorded {len(routes)} route(s) from planner(s) "
          f"{sorted(planners) or 'none'}: no HP/VP comparison to draw")

# %% [markdown]
# ## Phase durations
#
# Time spent in each phase of the explore–inspect–explore loop, from the event log.

# %%
if spans:
    durations = pd.DataFrame([{"phase": s.phase.value, "start": s.start, "end": s.end,
                               "duration": s.duration} for s in spans])
    total = durations.groupby("phase", sort=False)["duration"].sum()
    assert abs(total.sum() - (spans[-1].end - spans[0].start)) < 1e-6
    fig, ax = plt.subplots(figsize=(8, 2.5))
    for s in spans:
        ax.barh(0, s.duration, left=s.start, color=PHASE_COLOURS[s.phase])
    for phase in total.index:
        ax.barh(0, 0, color=PHASE_COLOURS[Phase(phase)], label=phase)
    ax.set_yticks([])
    ax.set_xlabel("mission time (s)")
    ax.legend(ncol=4, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.35))
    ax.set_title("phases of the mission loop")
    fig.tight_layout()
    plt.show()
    print(total.to_string())
else:
    print("this mission has no event log (schema v2 MissionEvent): no phase durations")

# %%
summary = {
    "mission": m.mission_id,
    "layers": {layer.value: {"order": s.order, "union": s.order_union, "size": s.size}
               for layer, s in stats.items()},
    "queries": len(plans),
    "events": store.events().num_rows,
}
print(json.dumps(summary))
store.close()
