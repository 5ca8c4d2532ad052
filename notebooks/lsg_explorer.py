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
# # Exploring an LSG as data
#
# A mission's Layered Semantic Graph is a property graph, but it is also a handful of tables:
# here it is read as Arrow/pandas straight from the store, as Parquet with DuckDB, one local
# graph goes to networkx, and a DSL question shows the Cypher it runs.
# The mission is `$LSG_MISSION` (default: the README's mission).

# %%
# %matplotlib inline
import shutil
import tempfile
from pathlib import Path

import duckdb
import matplotlib.pyplot as plt
import networkx as nx
from IPython.display import display

import dsl
from adapters.analysis import open_mission
from lsg_db import Layer, Status, export_parquet

store = open_mission()
stats = store.stats()
print(store.manifest.mission_id, {layer.value: s.order_union for layer, s in stats.items()})

# %% [markdown]
# ## Tables through the store (Arrow, pandas)
#
# `store.query` runs Cypher and returns Arrow; `.to_pandas()` gives a DataFrame.

# %%
targets = store.query(
    "MATCH (t:Target) RETURN t.id AS id, t.class AS class, t.status AS status, "
    "t.confidence AS confidence, t.t_created AS t_created, t.t_inspected AS t_inspected "
    "ORDER BY t.id").to_pandas()
assert sorted(targets["id"]) == sorted(store.nodes(Layer.TARGET)[0] + [
    *store.targets(Status.PRUNED)])
display(targets)

# %% [markdown]
# ## The same mission as Parquet, with DuckDB
#
# `lsg_db.export_parquet` writes one folder per table, Hive-partitioned by mission id.

# %%
tmp = Path(tempfile.mkdtemp(prefix="lsg-explorer-"))
dataset = export_parquet(store, tmp / "dataset")
con = duckdb.connect()
per_table = {}
for table in ("agent", "target", "level", "pose", "feature"):
    glob = f"{dataset}/{table}/*/*.parquet"
    per_table[table] = con.execute(
        f"SELECT count(*) FILTER (WHERE t_removed IS NULL) AS n FROM read_parquet('{glob}', "
        "hive_partitioning = true)").fetchone()[0]
print(per_table)
assert per_table["agent"] + per_table["target"] == stats[Layer.TARGET].order_union
for layer in (Layer.LEVEL, Layer.POSE, Layer.FEATURE):
    assert per_table[layer.value] == stats[layer].order_union, layer
features = con.execute(
    f"SELECT class, count(*) AS n, round(avg(confidence), 3) AS mean_confidence "
    f"FROM read_parquet('{dataset}/feature/*/*.parquet', hive_partitioning = true) "
    "WHERE t_removed IS NULL GROUP BY class ORDER BY n DESC").df()
assert features["n"].sum() == stats[Layer.FEATURE].order_union
display(features)

# %% [markdown]
# ## One local graph in networkx
#
# The largest Pose graph (a level's view poses, with the level's copy as its frontier node),
# exported with its edge weights; networkx's Dijkstra agrees with the graph's own lengths.

# %%
levels = [lv for t in store.local_graph(Layer.TARGET).children
          for lv in (store.local_graph(Layer.LEVEL, t).children if store.alive(t) else ())]
graphs = [store.local_graph(Layer.POSE, lv) for lv in levels]
graphs = [g for g in graphs if g.order > 1]
if graphs:
    g = max(graphs, key=lambda g: g.order)
    G = nx.Graph()
    G.add_nodes_from(g.ids)
    for u, v, kind, w in g.edges():
        G.add_edge(u, v, kind=kind.value, weight=w if w is not None else 0.0)
    assert (G.number_of_nodes(), G.number_of_edges()) == (g.order, g.size)
    first, last = g.children[0], g.children[-1]
    nx_length = nx.dijkstra_path_length(G, first, last)
    print(f"{g.parent}: {g.order} nodes, {g.size} edges; {first} -> {last}: {nx_length:.3f} m")
    pos = {n: g.position_of(n)[:2] for n in g.ids}
    fig, ax = plt.subplots(figsize=(6, 5))
    nx.draw_networkx(G, pos, ax=ax, node_size=60, font_size=5, with_labels=False)
    nx.draw_networkx_nodes(G, pos, nodelist=[g.parent], node_color="tab:red", ax=ax)
    ax.set_title(f"Pose graph of {g.parent}")
    ax.set_aspect("equal")
    plt.show()
else:
    print("no inspected target: no pose graph to export")

# %% [markdown]
# ## The Cypher behind a DSL question
#
# `dsl.Session.explain` gives the parameterised Cypher that a question runs; running it
# through the store gives the same rows as asking the question.

# %%
session = dsl.Session(store)
question = "list targets where confidence > 0.5"
query = session.explain(question)
print(query.render())
direct = store.query(query.text, dict(query.params)).to_pylist()
asked = list(session.run(question).rows)
assert direct == asked
print(f"{len(asked)} row(s)")

# %%
con.close()
store.close()
shutil.rmtree(tmp)
