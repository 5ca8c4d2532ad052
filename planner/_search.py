"""Every Level and Pose graph of a live view, kept as one search structure for all questions.

A question that crosses many landmarks walks many small local graphs. Reading them as a batch
per question and building a search graph for it costs milliseconds (most of a cold question);
this module reads *every* Level and Pose graph of the view once, as two
:class:`lsg_db.LocalGraphs` batches (the agent's Target graph, then the graphs one and two
layers down, through :meth:`lsg_db.LocalGraphs.below`: no node id is looked up), and builds one
directed search graph over all of them in CSR arrays. It is kept with the view's graph
(:meth:`lsg_db.LSGView.derived`), so a commit drops it like the planner's other values.

Layout: the nodes of local graph ``p`` of a batch are one contiguous *block*, in
:class:`lsg_db.LocalGraph` order (its parent first, then its children), followed by one more
node, the parent's *source copy*. The parent itself only receives the graph's edges and the
copy only sends them, so a walk may start or end at the parent but never passes through it
(the rule of :func:`planner.shortest_path`). Block-local numbers are thus the graph's own node
indices, with ``order`` for the source copy. Parallel edges stay as parallel arcs (a search
takes the shortest); symbolic edges carry no length and are left out; self-loops are dropped.

A question's walks are searched together, in one call of the planner's C kernel
(:mod:`planner._native`) over the whole CSR arrays: a search from a node never leaves its block.
Where the kernel is not built, the blocks they use are cut out of the CSR arrays into one small
graph and searched by one call of scipy's C Dijkstra (a handful of walks, a question asked
again, go through a Python Dijkstra over the block alone instead). Lengths are
summed along the path from the source as :func:`planner.shortest_path` sums them; between
paths of equal length the choice may differ from it.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from lsg_db import Layer, LocalGraphs, LSGView

from ._batch import dijkstra_lists
from ._native import CSRPaths, native_kernel
from ._route import PlanningError

__all__ = ["SearchSpace", "ViewPoses", "search_space"]

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
_NAME = "planner/search-space"
_FEW = 4  # walks searched in Python, block by block, rather than by one scipy call
Found = tuple[list[int], float] | None


class SearchSpace:
    """Every Level and Pose graph of one view, and the search graph over them.

    Attributes
    ----------
    targets
        The agent's Target graph, as a batch of one.
    poses, levels
        The batches: every Pose graph of the view's alive levels of alive targets, and every
        Level graph of its alive targets (graph ``k`` of ``levels`` nested in the target
        ``levels.parent_ids[k]``).
    graph_of
        Per layer code (``"P"``: Pose, ``"L"``: Level): parent id -> graph number in its
        batch.
    indptr, indices, weights
        The search graph (CSR): the blocks of ``poses`` then those of ``levels``.
    block_start
        Per batch (0: poses, 1: levels), the first search node of each graph's block (one
        entry more than graphs: the end of the last block).
    """

    #: most candidate poses :meth:`nearest_children` pads into one run
    pad_budget = 1 << 20

    def __init__(self, view: LSGView) -> None:
        targets = view.local_graphs(Layer.TARGET, [view.agent])
        levels = targets.below()
        poses = levels.below()
        self.targets = targets
        self.poses = poses
        self.levels = levels
        self.batches: tuple[LocalGraphs, LocalGraphs] = (poses, levels)
        self.graph_of: dict[str, dict[str, int]] = {  # by layer code: "P" Pose, "L" Level
            "P": {q: k for k, q in enumerate(poses.parent_ids)},
            "L": {q: k for k, q in enumerate(levels.parent_ids)},
        }
        #: per batch: each graph's first node, |N| and |E| as Python lists (hot lookups)
        self.starts = (poses.start.tolist(), levels.start.tolist())
        self.orders = tuple(np.diff(g.start).tolist() for g in self.batches)
        self.sizes = tuple(np.diff(g.edge_start).tolist() for g in self.batches)
        #: (source, target) Target-graph indices -> landmark route (indices) and length
        self.routes: dict[tuple[int, int], tuple[list[int], float]] = {}
        starts, srcs, dsts, ws = [], [], [], []
        base = 0
        for batch in self.batches:
            src, dst, w, block = _arcs(batch, base)
            srcs.append(src)
            dsts.append(dst)
            ws.append(w)
            starts.append(block)
            base = int(block[-1])
        src, dst, w = np.concatenate(srcs), np.concatenate(dsts), np.concatenate(ws)
        # group the arcs by source: a stable sort (the arcs come in runs of ascending
        # sources, which it merges in linear time); parallel arcs stay, the search takes
        # the shortest
        order = np.argsort(src, kind="stable")
        indptr = np.zeros(base + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=base), out=indptr[1:])
        self.indptr = indptr
        self.indices = np.take(dst, order)  # int32, as scipy's CSR keeps them
        self.weights = np.take(w, order)
        self.block_start: tuple[IntArray, IntArray] = (starts[0], starts[1])
        #: every block's first search node, poses' then levels' (block ``p`` of batch 1 is
        #: global block ``len(poses) + p``), one entry more: the node count
        self.global_start = np.concatenate([starts[0][:-1], starts[1]])
        self.nodes = base
        #: per batch, each graph's first search node as a Python list (hot lookups)
        self._firsts = (starts[0].tolist(), starts[1].tolist())
        self._lists: dict[int, tuple[list[int], list[int], list[float]]] = {}
        #: (level, pose) -> batch index in :attr:`poses`, as questions find them
        self.found: dict[tuple[str, str], int] = {}
        #: (batch, graph, source, target) -> path and length of walks that depend on the
        #: graph alone (see :mod:`planner._space_route`)
        self.paths: dict[tuple[int, int, int, int], tuple[list[int], float]] = {}
        #: hand-overs met so far (:meth:`handovers`), by ``a * len(targets.positions) + b``
        self.handover: dict[int, tuple[int, int]] = {}
        for array in (self.indptr, self.indices, self.weights, *self.block_start,
                      self.global_start):
            array.flags.writeable = False

    @functools.cached_property
    def level0(self) -> tuple[list[int], list[int], list[int]]:
        """The layout of the targets, as Python lists: per node of :attr:`targets` (the
        agent first), the number of its Level graph in :attr:`levels` (-1: the agent); per
        Level graph, the Pose graph number (in :attr:`poses`) of its Level-0: its first
        level labelled ``Level-0``, else its first level (-1: it has no levels); and per
        Pose graph, the batch index of its level node in :attr:`levels`."""
        levels = self.levels
        kids = levels.child_indices  # pose graph j is nested in level node kids[j]
        owner = np.take(levels.graph_of, kids)  # ascending: the graphs' children in order
        labels = levels.labels(kids)
        named = np.fromiter((x == "Level-0" for x in labels), dtype=bool, count=len(labels))
        choice = np.full(len(levels), -1, dtype=np.int64)
        graphs, first = np.unique(owner, return_index=True)
        choice[graphs] = first
        graphs, first = np.unique(owner[named], return_index=True)
        choice[graphs] = np.flatnonzero(named)[first]
        of_target = np.full(len(self.targets.positions), -1, dtype=np.int64)
        of_target[self.targets.child_indices] = np.arange(len(levels))
        return of_target.tolist(), choice.tolist(), kids.tolist()

    @functools.cached_property
    def target_neighbours(self) -> tuple[list[tuple[int, float]], ...]:
        """The Target graph's adjacency lists, as :attr:`lsg_db.LocalGraph.neighbours` has
        them (weighted and traversal edges, both ways; in another order)."""
        g = self.targets
        keep = np.flatnonzero(g.edge_kind != 0)
        u = np.take(g.edge_index[:, 0], keep)
        v = np.take(g.edge_index[:, 1], keep)
        w = np.take(g.edge_weight, keep)
        a, c, ww = np.concatenate([u, v]), np.concatenate([v, u]), np.concatenate([w, w])
        order = np.argsort(a, kind="stable")
        bounds = np.searchsorted(a[order], np.arange(len(g.positions) + 1)).tolist()
        pairs = list(zip(c[order].tolist(), ww[order].tolist(), strict=True))
        return tuple(pairs[bounds[i] : bounds[i + 1]] for i in range(len(g.positions)))

    def view_poses(self, inspected: npt.NDArray[np.bool_]) -> ViewPoses | None:
        """The view poses of the targets flagged in ``inspected`` (by graph of
        :attr:`levels`) as a :class:`ViewPoses` index (None: there are none)."""
        levels, poses = self.levels, self.poses
        target_of_graph = np.take(levels.graph_of, levels.child_indices)  # pose graph -> target
        counts = np.diff(poses.start) - 1  # children of each pose graph
        graphs = np.flatnonzero(np.take(inspected, target_of_graph) & (counts > 0))
        if not len(graphs):
            return None
        return ViewPoses(poses.positions, poses.start[graphs] + 1, poses.start[graphs + 1])

    def nearest_children(self, graphs: Sequence[int], points: FloatArray,
                         levels: Sequence[str]) -> IntArray:
        """Per Pose graph ``graphs[k]`` (of :attr:`poses`), its child nearest ``points[k]``
        (batch indices; the first of several at the same distance, as ``np.argmin`` over the
        graph's children gives). ``levels`` names the graphs for the error when one has no
        children.

        Each graph's children are padded to the widest by repeating its last child
        (``argmin`` takes the first of equal distances, so a repeat never wins over the
        child it repeats); graphs are sorted by size and cut into runs of at most about a
        million candidate poses when one large level would otherwise pad them all. The C
        kernel, where it is built, measures graph by graph instead."""
        lo, counts = self._children_runs(graphs, levels)
        if not counts:
            return np.empty(0, dtype=np.int64)
        if self._native is not None:  # graph by graph in C: nothing padded
            return np.array(self._native.nearest(self._positions, lo, counts,
                                                 np.ascontiguousarray(points, dtype=np.float64)),
                            dtype=np.int64)
        budget = self.pad_budget
        if max(counts) * len(counts) <= budget:
            return self._nearest_run(np.array(lo), np.array(counts), points)
        out = np.empty(len(counts), dtype=np.int64)
        order = np.argsort(counts, kind="stable")
        ordered = [counts[r] for r in order.tolist()]
        lo_a, counts_a = np.array(lo), np.array(counts)
        k = 0
        while k < len(counts):  # the longest run from k whose widest graph (its last) fits
            a, b = k + 1, len(counts)
            while a < b:
                mid = (a + b + 1) // 2
                a, b = (mid, b) if ordered[mid - 1] * (mid - k) <= budget else (a, mid - 1)
            rows = order[k:a]
            out[rows] = self._nearest_run(np.take(lo_a, rows), np.take(counts_a, rows),
                                          np.take(points, rows, axis=0))
            k = a
        return out

    def _children_runs(self, graphs: Sequence[int], levels: Sequence[str]
                       ) -> tuple[list[int], list[int]]:
        """Each Pose graph's first child (batch index) and child count; raises
        :class:`planner.PlanningError` naming the first of ``levels`` without children."""
        start = self.starts[0]
        lo = [start[g] + 1 for g in graphs]
        counts = [start[g + 1] - first for g, first in zip(graphs, lo, strict=True)]
        for k, count in enumerate(counts):
            if count <= 0:
                raise PlanningError(f"level {levels[k]!r} has no view poses")
        return lo, counts

    def _nearest_run(self, lo: IntArray, counts: IntArray, points: FloatArray) -> IntArray:
        width = int(counts.max())
        index = np.minimum(np.arange(width, dtype=np.int64), (counts - 1)[:, None]) + lo[:, None]
        # one flat gather and a repeat: a 2-D gather with broadcasting costs twice as much
        diff = np.take(self.poses.positions, index.ravel(), axis=0) - np.repeat(points, width,
                                                                                axis=0)
        d = np.einsum("ij,ij->i", diff, diff)  # as argmin's input
        out: IntArray = lo + np.argmin(d.reshape(len(lo), width), axis=1)
        return out

    def handovers(self, route: Sequence[int], graphs: Sequence[int], levels: Sequence[str],
                  positions: FloatArray) -> list[tuple[int, int]]:
        """The hand-over for each consecutive pair (a, b) of the landmark ``route`` (node
        indices of :attr:`targets`, their Level-0 Pose graphs ``graphs`` named ``levels``,
        their ``positions``): the exit pose of a's Level-0 nearest b, and the entry pose of
        b's Level-0 nearest that exit (batch indices of :attr:`poses`). Pairs met before
        are read from :attr:`handover`; the others are found in one call of the C kernel
        (else in two vectorised steps: the exits, then the entries) and kept. Raises
        :class:`planner.PlanningError` naming a level without view poses.

        (Finding every Target edge's hand-over at once costs ~8 ms at 1,000 targets, a
        fifth of the first question after opening; a question's ~20 new pairs ~0.06 ms.)"""
        known, n = self.handover, len(self.targets.positions)
        keys = [a * n + b for a, b in itertools.pairwise(route)]
        out = [known.get(key) for key in keys]
        todo = [k for k, h in enumerate(out) if h is None]
        if not todo:
            return out  # type: ignore[return-value]
        if self._native is not None:  # both steps in one call of the C kernel
            runs = [self._children_runs([graphs[k + step] for k in todo],  # exits checked first
                                        [levels[k + step] for k in todo]) for step in (0, 1)]
            found = self._native.handovers(
                self._positions, *runs[0],
                np.ascontiguousarray(positions[[k + 1 for k in todo]], dtype=np.float64),
                *runs[1])
            for k, pair in zip(todo, found, strict=True):
                out[k] = known[keys[k]] = pair
            return out  # type: ignore[return-value]
        exits = self.nearest_children([graphs[k] for k in todo],
                                      positions[[k + 1 for k in todo]],
                                      [levels[k] for k in todo])
        entries = self.nearest_children([graphs[k + 1] for k in todo],
                                        np.take(self.poses.positions, exits, axis=0),
                                        [levels[k + 1] for k in todo])
        for k, e, m in zip(todo, exits.tolist(), entries.tolist(), strict=True):
            out[k] = known[keys[k]] = (e, m)
        return out  # type: ignore[return-value]

    def place(self, i: int) -> tuple[str, str, str]:
        """(target, level, pose) ids of view pose ``i`` of :attr:`poses`."""
        g = int(self.poses.graph_of[i])
        level = self.poses.parent_ids[g]
        target = self.levels.parent_ids[int(self.levels.graph_of[self.levels.child_indices[g]])]
        return target, level, self.poses.id_of(i)

    def block(self, b: int, p: int) -> tuple[int, int]:
        """First and end search node of graph ``p`` of batch ``b`` (its source copy is the
        last node of the block)."""
        starts = self.block_start[b]
        return int(starts[p]), int(starts[p + 1])

    def search(self, walks: Sequence[tuple[int, int, int, int]]) -> list[Found]:
        """Shortest paths for ``walks`` (batch number, graph number, source, target: batch
        node indices of that graph): per walk the path (batch node indices, source first)
        and its length, or None where no path joins the two."""
        native = self._native
        if native is not None:
            return self._search_native(native, walks)
        out: list[Found] = [None] * len(walks)
        todo: list[tuple[int, int, int, int, int]] = []  # walk, b, p, local source, target
        for k, (b, p, s, t) in enumerate(walks):
            if s == t:
                out[k] = ([s], 0.0)
                continue
            lo = self.starts[b][p]
            # a walk from the parent leaves from its source copy (block-local ``order``)
            todo.append((k, b, p, self.orders[b][p] if s == lo else s - lo, t - lo))
        if len(todo) <= _FEW:
            for k, b, p, ls, lt in todo:
                out[k] = self._one(b, p, ls, lt)
            return out
        # rounds of one source per block: the blocks are disjoint, so one scipy call with
        # ``min_only`` grows each source's own tree
        rounds: list[dict[tuple[int, int], int]] = []
        for _, b, p, ls, _ in todo:
            for sources in rounds:
                have = sources.get((b, p))
                if have is None or have == ls:
                    sources[(b, p)] = ls
                    break
            else:
                rounds.append({(b, p): ls})
        shift = len(self.batches[0])
        for sources in rounds:
            blocks = list(sources)
            matrix, first = self._subgraph([p + shift * b for b, p in blocks])
            at = dict(zip(blocks, first, strict=False))
            dist, pred, _ = csgraph.dijkstra(
                matrix, directed=True, min_only=True, return_predecessors=True,
                indices=[at[bp] + ls for bp, ls in sources.items()])
            back = pred.tolist()
            mine = [w for w in todo if out[w[0]] is None and sources.get((w[1], w[2])) == w[3]]
            far = np.take(dist, [at[(b, p)] + lt for _, b, p, _, lt in mine]).tolist()
            for (k, b, p, ls, lt), d in zip(mine, far, strict=True):
                if d == math.inf:
                    continue
                f = at[(b, p)]
                lo = self.starts[b][p]
                path = [lo + lt]
                j = f + lt
                source = f + ls
                while j != source:
                    j = back[j]
                    path.append(lo + j - f)
                if ls == self.orders[b][p]:  # the source copy: the parent itself
                    path[-1] = lo
                path.reverse()
                out[k] = (path, d)
        return out

    @functools.cached_property
    def _native(self) -> CSRPaths | None:
        """The C kernel over the whole search graph (None: not built). Its scratch arrays
        hold one entry per search node, lent to each call and given back as they were."""
        if native_kernel() is None:
            return None
        return CSRPaths(self.indptr, self.indices, self.weights)

    @functools.cached_property
    def _positions(self) -> FloatArray:
        """:attr:`poses` positions as one C-contiguous array, as the C kernel reads them."""
        return np.ascontiguousarray(self.poses.positions, dtype=np.float64)

    def _search_native(self, native: CSRPaths,
                       walks: Sequence[tuple[int, int, int, int]]) -> list[Found]:
        """:meth:`search` by the C kernel, in search-node numbers: the blocks are disjoint,
        so a search from a node of one never leaves it."""
        out: list[Found] = [None] * len(walks)
        sources: list[int] = []
        targets: list[int] = []
        shifts: list[int] = []  # batch index - search node
        todo: list[tuple[int, int]] = []  # walk, parent or -1
        starts, orders, firsts = self.starts, self.orders, self._firsts
        for k, (b, p, s, t) in enumerate(walks):
            if s == t:
                out[k] = ([s], 0.0)
                continue
            lo, f = starts[b][p], firsts[b][p]
            # a walk from the parent leaves from its source copy (block-local ``order``)
            sources.append(f + orders[b][p] if s == lo else f + s - lo)
            targets.append(f + t - lo)
            shifts.append(lo - f)
            todo.append((k, lo if s == lo else -1))
        for (k, parent), hit in zip(todo, native.paths(sources, targets, shifts), strict=True):
            if hit is not None:
                if parent >= 0:  # the source copy: the parent itself
                    hit[0][0] = parent
                out[k] = hit
        return out

    def _to_batch(self, b: int, p: int, path: list[int]) -> list[int]:
        """Block-local path (source first) -> batch indices; the source copy is the parent
        itself."""
        lo = self.starts[b][p]
        if path[0] == self.orders[b][p]:
            path[0] = 0
        return [lo + j for j in path]

    def _subgraph(self, blocks: list[int]) -> tuple[Any, list[int]]:
        """The search graph cut down to ``blocks`` (global block numbers, in that order:
        :attr:`global_start`) and the first node of each block in it (one entry more: the
        node count)."""
        g = np.array(blocks, dtype=np.int64)
        los = np.take(self.global_start, g)
        sizes = np.take(self.global_start, g + 1) - los
        ends = np.cumsum(sizes)
        m = int(ends[-1])
        shift = np.repeat(los - ends + sizes, sizes)  # whole-graph node = sub node + shift
        a0 = np.take(self.indptr, los)
        counts = np.take(self.indptr, los + sizes) - a0
        arc_ends = np.cumsum(counts)
        arc_shift = a0 - arc_ends + counts  # whole-graph arc = sub arc + arc_shift
        # each row's first arc, moved down by its block's arc shift; then the end
        sub_ptr = np.empty(m + 1, dtype=np.int64)
        sub_ptr[:m] = np.take(self.indptr, np.arange(m, dtype=np.int64) + shift) - np.repeat(
            arc_shift, sizes)
        sub_ptr[m] = int(arc_ends[-1])
        arcs = np.arange(int(arc_ends[-1]), dtype=np.int64) + np.repeat(arc_shift, counts)
        indices = np.take(self.indices, arcs) - np.repeat(los - ends + sizes,
                                                          counts).astype(np.int32)
        matrix = sparse.csr_matrix((np.take(self.weights, arcs), indices,
                                    sub_ptr.astype(np.int32)), shape=(m, m))
        return matrix, [0, *ends.tolist()]

    def _one(self, b: int, p: int, source: int, target: int) -> Found:
        """Dijkstra over one block in Python (block-local numbers) until ``target`` is
        settled."""
        lo, hi = self.block(b, p)
        lists = self._lists.get(lo)
        if lists is None:
            a0, a1 = int(self.indptr[lo]), int(self.indptr[hi])
            lists = self._lists[lo] = ((self.indptr[lo : hi + 1] - a0).tolist(),
                                       (self.indices[a0:a1] - lo).tolist(),
                                       self.weights[a0:a1].tolist())
        found = dijkstra_lists(lists, source, target)
        if found is None:
            return None
        return self._to_batch(b, p, found[0]), found[1]


class ViewPoses:
    """The nearest of many view poses, exactly, without a KD-tree over every pose: the poses
    are whole local graphs (contiguous runs ``lo[k]`` to ``hi[k] - 1`` of ``positions``),
    each with its bounding box, and a KD-tree over the boxes' centres. A query measures the
    poses of every box whose centre lies within the distance to the nearest centre plus
    twice the largest box's half-diagonal (the only boxes that can hold the nearest pose).

    (A KD-tree over the 120,000 poses of a 1,000-target LSG costs ~10 ms to build, about a
    quarter of the first question after opening; this one ~1 ms.)
    """

    def __init__(self, positions: FloatArray, lo: IntArray, hi: IntArray) -> None:
        self.positions = positions
        self.lo, self.hi = lo, hi
        counts = hi - lo
        firsts = np.zeros(len(lo), dtype=np.int64)
        np.cumsum(counts[:-1], out=firsts[1:])
        rows = np.arange(int(counts.sum()), dtype=np.int64) + np.repeat(lo - firsts, counts)
        box_lo, box_hi = np.empty((len(lo), 3)), np.empty((len(lo), 3))
        for axis in range(3):  # 1-D reductions: numpy reduces (n, 3) along axis 0 slowly
            column = np.take(positions[:, axis], rows)
            box_lo[:, axis] = np.minimum.reduceat(column, firsts)
            box_hi[:, axis] = np.maximum.reduceat(column, firsts)
        self.reach = float(np.linalg.norm(box_hi - box_lo, axis=1).max()) / 2.0
        centres = (box_lo + box_hi) / 2.0
        self.tree = cKDTree(centres)
        #: what the C kernel reads (None: it is not built), as contiguous arrays
        kernel = native_kernel()
        self._native: tuple[ModuleType, FloatArray, IntArray, IntArray] | None = (
            None if kernel is None else (
                kernel, np.ascontiguousarray(positions, dtype=np.float64),
                np.ascontiguousarray(lo, dtype=np.int64),
                np.ascontiguousarray(hi, dtype=np.int64)))
        # for a guessed query: the boxes as Python ints, and inf at every node of
        # ``positions`` that is in no box (parents, poses of other targets)
        self._lo, self._hi = lo.tolist(), hi.tolist()
        outside = np.full(len(positions), np.inf)
        outside[rows] = 0.0
        outside.flags.writeable = False
        self._outside = outside

    def _closest(self, boxes: Sequence[int], point: FloatArray) -> tuple[float, int]:
        """Squared distance to the nearest pose of ``boxes`` (ascending) and its index."""
        if len(boxes) <= 4:  # box by box: fewer array operations than gathering them
            best, at = math.inf, -1
            for k in boxes:
                first = int(self.lo[k])
                diff = self.positions[first : int(self.hi[k])] - point
                d2 = np.einsum("ij,ij->i", diff, diff)
                i = int(np.argmin(d2))
                if d2[i] < best:  # strictly: between equal distances the first in order
                    best, at = float(d2[i]), first + i
            return best, at
        lo, hi = self.lo[boxes], self.hi[boxes]
        counts = hi - lo
        firsts = np.cumsum(counts) - counts
        rows = np.arange(int(counts.sum()), dtype=np.int64) + np.repeat(lo - firsts, counts)
        diff = np.take(self.positions, rows, axis=0) - point
        d2 = np.einsum("ij,ij->i", diff, diff)
        i = int(np.argmin(d2))
        return float(d2[i]), int(rows[i])

    def _measure(self, boxes: list[int], point: FloatArray) -> tuple[float, int]:
        """Squared distance to the nearest pose of ``boxes`` and its index (between equal
        distances the first in order)."""
        if self._native is not None:  # in C, box by box
            kernel, positions, lo, hi = self._native
            found: tuple[float, int] = kernel.nearest_pose(
                positions, lo, hi, boxes, float(point[0]), float(point[1]), float(point[2]))
            return found
        # the run of nodes from the first box to the last, measured at once when it is
        # short: nodes in no box are at infinity, and poses of boxes not asked for are real
        # poses (the nearest of a superset is no farther)
        first = min(self._lo[k] for k in boxes)
        end = max(self._hi[k] for k in boxes)
        if end - first <= 4 * sum(self._hi[k] - self._lo[k] for k in boxes) + 64:
            diff = self.positions[first:end] - point
            d = np.einsum("ij,ij->i", diff, diff) + self._outside[first:end]
            i = int(np.argmin(d))
            return float(d[i]), first + i
        return self._closest(sorted(boxes), point)

    def nearest(self, point: FloatArray, within: float = 0.0) -> tuple[float, int]:
        """Distance to the nearest view pose and its index in ``positions`` (between poses
        at the same distance, the first in order). ``within``: a distance the nearest
        probably lies within (a robot's snap radius); a good guess saves a tree query."""
        # a box holding a pose at distance d has its centre within d + reach; so when the
        # boxes with centres within R hold a pose at d with d + reach <= R, no other box can
        # hold a nearer one (a margin for rounding: more boxes are only slower)
        if within > 0.0:
            radius = (within + 2.0 * self.reach) * (1.0 + 1e-9) + 1e-9
            boxes = self.tree.query_ball_point(point, radius)
            if boxes:
                d2, i = self._measure(boxes, point)
                if math.sqrt(d2) + self.reach <= radius / (1.0 + 1e-9) - 1e-9:
                    return math.sqrt(d2), i
        # the box with the nearest centre c holds a pose within |c - point| + reach; every box
        # with a pose that near has its centre within that plus reach
        centre, _ = self.tree.query(point)
        radius = (float(centre) + 2.0 * self.reach) * (1.0 + 1e-9) + 1e-9
        d2, i = self._measure(self.tree.query_ball_point(point, radius), point)
        return math.sqrt(d2), i


def _arcs(g: LocalGraphs, base: int
          ) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32], FloatArray, IntArray]:
    """The arcs of a batch's weighted and traversal edges in search-node numbers (from
    ``base``): sources, targets, lengths, and each graph's first search node (one entry
    more: the end of the last block)."""
    p = len(g)
    start = g.start
    block = base + start + np.arange(p + 1, dtype=np.int64)  # each earlier graph adds a copy
    w = g.edge_weight
    keep = np.flatnonzero((g.edge_kind != 0) & (w == w) & (g.edge_index[:, 0] !=
                                                           g.edge_index[:, 1]))
    u, v = np.take(g.edge_index[:, 0], keep), np.take(g.edge_index[:, 1], keep)
    w = np.take(w, keep)
    graph_of = g.graph_of
    gu, gv = np.take(graph_of, u), np.take(graph_of, v)
    nu, nv = u + gu + base, v + gv + base  # node i of graph p: base + i + p
    is_parent = np.zeros(len(g.positions), dtype=bool)
    is_parent[start[:-1]] = True
    # an arc out of a parent leaves from its source copy, the last node of its block
    su, sv = nu.copy(), nv.copy()
    up = np.take(is_parent, u)
    su[up] = np.take(block, gu[up] + 1) - 1
    vp = np.take(is_parent, v)
    sv[vp] = np.take(block, gv[vp] + 1) - 1
    src = np.concatenate([su, sv]).astype(np.int32)
    dst = np.concatenate([nv, nu]).astype(np.int32)
    return src, dst, np.concatenate([w, w]), block


def search_space(view: LSGView) -> SearchSpace:
    """The view's :class:`SearchSpace`, built on first use and kept with its graph."""
    space: SearchSpace = view.derived(_NAME, SearchSpace)
    return space
