"""Many local searches in one call: the walks of one question over batches of local graphs
(:meth:`lsg_db.LSGView.local_graphs`), searched together by scipy's C Dijkstra.

A walk may start or end at its graph's parent but never passes through it (the rule of
:func:`planner.shortest_path`): each parent is split into a sink that only receives the edges
of its graph and a source copy that only sends them. Parallel edges keep their shortest
length; symbolic edges carry none and are left out. Lengths are summed along the path from
the source as :func:`planner.shortest_path` sums them; between paths of equal length the
choice may differ from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.sparse import csgraph

__all__ = ["search_batches"]

IntArray = npt.NDArray[np.int64]


def search_batches(
    batches: Sequence[Any], walks: Sequence[tuple[int, int, int]]
) -> list[tuple[list[int], float] | None]:
    """Shortest paths for ``walks`` (batch number, source, target: batch node indices) over
    the graphs of ``batches`` (:class:`lsg_db.LocalGraphs`): per walk the path (batch node
    indices, source first) and its length, or None where no path joins the two."""
    out: list[tuple[list[int], float] | None] = [None] * len(walks)
    todo = []
    for k, (_, s, t) in enumerate(walks):
        if s == t:
            out[k] = ([s], 0.0)
        else:
            todo.append(k)
    if not todo:
        return out
    used = sorted({walks[k][0] for k in todo})
    base: dict[int, int] = {}
    srcs, dsts, ws = [], [], []
    total = 0
    for b in used:
        g = batches[b]
        n = len(g.positions)
        base[b] = total
        is_parent = np.zeros(n, dtype=bool)
        is_parent[g.start[:-1]] = True
        keep = (g.edge_kind != 0) & ~np.isnan(g.edge_weight)
        u, v = g.edge_index[keep, 0], g.edge_index[keep, 1]
        w = g.edge_weight[keep]
        a = np.concatenate([u, v])
        c = np.concatenate([v, u])
        w2 = np.concatenate([w, w])
        loop = a == c
        a, c, w2 = a[~loop], c[~loop], w2[~loop]
        # an arc out of a parent leaves from its source copy (n + graph number)
        a = np.where(is_parent[a], n + g.graph_of[a], a)
        srcs.append(a + total)
        dsts.append(c + total)
        ws.append(w2)
        total += n + len(g)
    src = np.concatenate(srcs)
    dst = np.concatenate(dsts)
    w = np.concatenate(ws)
    order = np.lexsort((w, dst, src))  # parallel arcs: the shortest first, then dropped
    src, dst, w = src[order], dst[order], w[order]
    first = np.ones(len(src), dtype=bool)
    first[1:] = (src[1:] != src[:-1]) | (dst[1:] != dst[:-1])
    src, dst, w = src[first], dst[first], w[first]
    indptr = np.zeros(total + 1, dtype=np.int32)
    np.cumsum(np.bincount(src, minlength=total), out=indptr[1:])
    graph = sparse.csr_matrix((w, dst.astype(np.int32), indptr), shape=(total, total))

    def node(b: int, i: int, *, as_source: bool) -> int:
        g = batches[b]
        p = int(g.graph_of[i])
        if as_source and int(g.start[p]) == i:
            return base[b] + len(g.positions) + p
        return base[b] + i

    sources = [node(walks[k][0], walks[k][1], as_source=True) for k in todo]
    rows = {s: r for r, s in enumerate(dict.fromkeys(sources))}
    dist, pred = csgraph.dijkstra(graph, directed=True, indices=list(rows),
                                  return_predecessors=True)
    for k, s in zip(todo, sources, strict=True):
        b, _, t = walks[k]
        g = batches[b]
        n = len(g.positions)
        r = rows[s]
        p = int(g.graph_of[t])
        lo = int(g.start[p])
        d = float(dist[r, base[b] + t])
        if not np.isfinite(d):
            continue
        # the walk stays in its graph's slice of the batch; only its source may be the
        # parent's source copy, outside the slice
        back = pred[r, base[b] + lo : base[b] + int(g.start[p + 1])].tolist()
        s_local = s - base[b]
        path = [t]
        j = t
        while j != s_local:
            j = back[j - lo] - base[b]
            path.append(j)
        if path[-1] >= n:  # the source copy: the parent itself
            path[-1] = lo
        path.reverse()
        out[k] = (path, d)
    return out
