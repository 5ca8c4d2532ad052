"""Many local searches in one call: the walks of one question over batches of local graphs
(:meth:`lsg_db.LSGView.local_graphs`), searched together by the planner's C kernel
(:mod:`planner._native`), or where it is not built by scipy's C Dijkstra.

A walk may start or end at its graph's parent but never passes through it (the rule of
:func:`planner.shortest_path`): each parent is split into a sink that only receives the edges
of its graph and a source copy that only sends them. Parallel edges keep their shortest
length; symbolic edges carry none and are left out. Lengths are summed along the path from
the source as :func:`planner.shortest_path` sums them; between paths of equal length the
choice may differ from it.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.sparse import csgraph

from lsg_db import LocalGraphs

from ._native import CSRPaths, native_kernel

__all__ = ["astar_lists", "csr_of_arcs", "dijkstra_lists", "euclid_bound", "search_batches"]

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
_FEW = 4  # walks searched in Python rather than by one scipy call


def astar_lists(neighbours: Sequence[Sequence[tuple[int, float]]], source: int, target: int,
                *, blocked: int, bound: Sequence[float] | None = None
                ) -> tuple[list[int], float] | None:
    """A* (Dijkstra without ``bound``) over adjacency lists (node -> (neighbour, length)
    pairs): the path and its length, or None. ``bound`` is a consistent lower bound of every
    node's distance to ``target`` (the straight line on a metric graph, or
    :class:`planner._bounds.TargetBounds`). ``blocked`` (a node, or -1) is never passed
    through. The result does not depend on the order of the lists (the heap's keys order
    every pop)."""
    if source == target:
        return [source], 0.0
    n = len(neighbours)
    h = bound
    inf = math.inf
    dist = [inf] * n
    prev = [-1] * n
    done = [False] * n
    dist[source] = 0.0
    # ties go to the deeper node (-g), which keeps A* on grids from fanning out
    heap: list[tuple[float, float, int]] = [(h[source] if h else 0.0, 0.0, source)]
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        _, _, u = pop(heap)
        if u == target:
            break
        if done[u] or (u == blocked and u != source):
            continue
        done[u] = True
        d = dist[u]
        if h is None:
            for v, w in neighbours[u]:
                nd = d + w
                if nd < dist[v]:
                    dist[v] = nd
                    prev[v] = u
                    push(heap, (nd, -nd, v))
        else:
            for v, w in neighbours[u]:
                nd = d + w
                if nd < dist[v]:
                    dist[v] = nd
                    prev[v] = u
                    push(heap, (nd + h[v], -nd, v))
    if dist[target] == inf:
        return None
    path = [target]
    while path[-1] != source:
        path.append(prev[path[-1]])
    path.reverse()
    return path, dist[target]


def euclid_bound(positions: FloatArray, metric: bool, target: int) -> list[float] | None:
    """The straight line to ``target`` from every node, as :func:`astar_lists` takes it, on
    a metric graph of more than 64 nodes (on smaller ones the bound costs more than it
    saves); None otherwise."""
    if not metric or len(positions) <= 64:
        return None
    bound: list[float] = np.sqrt(((positions - positions[target]) ** 2).sum(axis=1)).tolist()
    return bound


def dijkstra_lists(
    lists: tuple[list[int], list[int], list[float]], source: int, target: int
) -> tuple[list[int], float] | None:
    """Dijkstra over CSR lists (``indptr``, ``indices``, ``data`` as Python lists: a small
    graph searched for one walk costs less in Python than a scipy call) from ``source`` until
    ``target`` is settled; the path (source first) and its length, or None."""
    indptr, indices, data = lists
    dist = {source: 0.0}
    prev: dict[int, int] = {}
    done: set[int] = set()
    heap = [(0.0, source)]
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        d, u = pop(heap)
        if u == target:
            path = [u]
            while path[-1] != source:
                path.append(prev[path[-1]])
            path.reverse()
            return path, d
        if u in done:
            continue
        done.add(u)
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            nd = d + data[e]
            if nd < dist.get(v, math.inf):
                dist[v] = nd
                prev[v] = u
                push(heap, (nd, v))
    return None


def search_batches(
    batches: Sequence[LocalGraphs], walks: Sequence[tuple[int, int, int]],
    cache: dict[tuple[int, ...], Any] | None = None,
) -> list[tuple[list[int], float] | None]:
    """Shortest paths for ``walks`` (batch number, source, target: batch node indices) over
    the graphs of ``batches`` (:class:`lsg_db.LocalGraphs`): per walk the path (batch node
    indices, source first) and its length, or None where no path joins the two. ``cache``
    keeps the search graphs of the last few combinations of batches (owned by the caller,
    who keeps it no longer than the batches' view)."""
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
    graph, starts = _search_graph(tuple(batches[b] for b in used), cache)
    base = {b: starts[i] for i, b in enumerate(used)}

    def node(b: int, i: int, *, as_source: bool) -> int:
        g = batches[b]
        p = int(g.graph_of[i])
        if as_source and int(g.start[p]) == i:
            return base[b] + len(g.positions) + p
        return base[b] + i

    sources = [node(walks[k][0], walks[k][1], as_source=True) for k in todo]
    if graph.native is not None:  # the C kernel: each walk searched until its target
        found = graph.native.paths(sources, [base[walks[k][0]] + walks[k][2] for k in todo],
                                   [-base[walks[k][0]] for k in todo])
        for k, hit in zip(todo, found, strict=True):
            if hit is not None:
                g = batches[walks[k][0]]
                if hit[0][0] >= len(g.positions):  # the source copy: the parent itself
                    hit[0][0] = int(g.start[hit[0][0] - len(g.positions)])
                out[k] = hit
        return out
    if len(todo) <= _FEW:  # a few walks (a question asked again): Python beats the C call
        for k, s in zip(todo, sources, strict=True):
            b, _, t = walks[k]
            found = dijkstra_lists(graph.lists, s, base[b] + t)
            if found is not None:
                path, d = found
                n = len(batches[b].positions)
                local = [x - base[b] for x in path]
                if local[0] >= n:  # the source copy: the parent itself
                    local[0] = int(batches[b].start[local[0] - n])
                out[k] = (local, d)
        return out
    rows = {s: r for r, s in enumerate(dict.fromkeys(sources))}
    dist, pred = csgraph.dijkstra(graph.matrix, directed=True, indices=list(rows),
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


def csr_of_arcs(src: IntArray, dst: IntArray, w: FloatArray, n: int) -> Any:
    """The ``n``-node CSR matrix (scipy) of the arcs ``src -> dst`` of lengths ``w``: one arc
    per ordered pair, the shortest of parallel ones, in a canonical order (what it holds does
    not depend on how the arcs were listed); explicit zeros stay arcs, as scipy's searches
    take them."""
    order = np.lexsort((w, dst, src))  # parallel arcs: the shortest first, then dropped
    src, dst, w = src[order], dst[order], w[order]
    first = np.ones(len(src), dtype=bool)
    first[1:] = (src[1:] != src[:-1]) | (dst[1:] != dst[:-1])
    src, dst, w = src[first], dst[first], w[first]
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
    return sparse.csr_matrix((w, dst.astype(np.int32), indptr), shape=(n, n))


def _search_graph(batches: tuple[LocalGraphs, ...], cache: dict[tuple[int, ...], Any] | None
                  ) -> tuple[Any, list[int]]:
    """The directed search graph over ``batches`` and each batch's first node in it (kept
    in ``cache`` for the last few combinations: a question asked again builds none)."""
    key = tuple(id(b) for b in batches)
    hit = None if cache is None else cache.get(key)
    if hit is not None and all(x is y for x, y in zip(hit[0], batches, strict=True)):
        return hit[1], hit[2]
    starts: list[int] = []
    srcs, dsts, ws = [], [], []
    total = 0
    for g in batches:
        n = len(g.positions)
        starts.append(total)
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
    matrix = csr_of_arcs(src, dst, w, total)
    if native_kernel() is not None:  # searched in C: no Python lists needed
        graph = SimpleNamespace(matrix=matrix, lists=None, native=CSRPaths(
            matrix.indptr, matrix.indices, matrix.data))
    else:
        graph = SimpleNamespace(matrix=matrix, native=None, lists=(
            matrix.indptr.tolist(), matrix.indices.tolist(), matrix.data.tolist()))
    if cache is not None:
        cache[key] = (batches, graph, starts)  # holds the batches: their ids stay theirs
        while len(cache) > 16:
            del cache[next(iter(cache))]
    return graph, starts
