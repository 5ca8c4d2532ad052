"""Hierarchical path planning over the nested local graphs (paper §"Hierarchical and Semantic
Path Planning"; ``docs/architecture.md``).

(a) localise the robot in the Target, Level and Pose graphs; (b) plan a landmark route through
the Target graph; (c) choose frontier nodes for each transition; (d) plan each local route. Leaving
a target walks its pose graph back to the level node, the level graph to Level-0, then Level-0's
pose graph to the view pose nearest the next landmark; entering one starts at its Level-0 view pose
nearest to where the robot comes from. Every search runs over one small local graph from the
store's in-memory mirror: no Cypher on the planning path.

What is kept between questions (with the view's graph, :meth:`lsg_db.LSGView.derived`, so a
commit drops it): the KD-tree of view poses that :func:`localise` reads, each target's Level-0,
the hand-over poses, and the walks whose ends are frontier nodes or hand-over poses (bounded
in number by the graph, shared by routes between different pairs). Walks from the robot's pose
or to the goal pose are planned anew each time.

Choices the paper leaves open, and why:

- A local graph's parent (a level node inside its pose graph) is a place to change layers, never
  a shortcut: a search may end or start there but does not pass through it (the level node sits
  at the target's centre, so first pose -> level -> last pose would cut through the car).
- The agent's edges are symbolic (registrations, not travelled links): the Target-layer route uses
  traversal edges only. A robot at no view pose starts at the agent node: it goes straight to the
  first landmark's nearest Level-0 pose (the target was registered from where it stood).
- Return to base goes through the inspected target nearest to the base, then straight to the base
  pose; a detected (not yet inspected) target is reached straight from the current target's view
  pose nearest to it. These straight legs are hand-overs (for the volumetric planner), not graph
  segments; the paper's Table I shows them as "Nil" on the Target layer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from lsg_db import (
    Layer,
    LocalGraph,
    LSGView,
    Status,
    Terminal,
    UnknownNodeError,
    ValidationError,
)

from ._batch import astar_lists, euclid_bound, search_batches
from ._bounds import target_route
from ._route import NoRouteError, Place, PlanningError, Route, Segment
from ._search import SearchSpace, search_space
from ._space_route import plan_in_space, robot_index

__all__ = ["localise", "plan_route", "shortest_path"]

FloatArray = npt.NDArray[np.float64]
HANDOVER_STANDOFF = 2.5  # metres short of a detected target's position estimate
_POSE_INDEX = "planner/pose-index"  # names of the planner's values in LSGView.derived
_MEMO = "planner/handover-memo"
_WALKS = "planner/landmark-walks"
_LEVELS = "planner/levels"
_BATCHES = "planner/graph-batches"
_SEARCH_GRAPHS = "planner/search-graphs"
_BATCHES_KEPT = 64
_ROUTES_KEPT = 4096  # landmark routes kept with the search space


def shortest_path(
    graph: LocalGraph, source: int, target: int, *, through_parent: bool = False
) -> tuple[list[int], float]:
    """Shortest path over a local graph's weighted and traversal edges (indices into
    ``graph.ids``): A* with the straight-line heuristic where the graph is metric (every edge at
    least as long as the straight line between its ends), Dijkstra otherwise.

    The parent (index 0) may be the source or the target, but is not passed through unless
    ``through_parent``. Raises :class:`NoRouteError` when no path exists.
    """
    found = astar_lists(graph.neighbours, source, target, blocked=-1 if through_parent else 0,
                        bound=euclid_bound(graph.positions, graph.is_metric, target))
    if found is None:
        a, b = graph.ids[source], graph.ids[target]
        raise NoRouteError(
            f"no path from {a!r} to {b!r} in the {graph.layer.name.title()} graph of "
            f"{graph.parent!r}", layer=graph.layer, source=a, target=b,
        )
    return found


@dataclass(frozen=True)
class _PoseIndex:
    """The view poses of the inspected targets: ``nearest(point)`` gives the distance to the
    nearest and its number, ``place(number)`` its (target, level, pose) ids."""

    nearest: Callable[[FloatArray, float], tuple[float, int]]  # (point, probably within)
    place: Callable[[int], tuple[str, str, str]]
    #: the numbers are batch indices of the kept search space's view poses
    in_space: bool = False


def _build_levels(view: LSGView) -> dict[str, list[tuple[str, str]]]:
    ids, labels, parents = view.nodes(Layer.LEVEL)
    out: dict[str, list[tuple[str, str]]] = {}
    for level, label, target in zip(ids, labels, parents, strict=True):
        if target is not None:
            out.setdefault(target, []).append((level, label))
    return out


def _levels(view: LSGView) -> dict[str, list[tuple[str, str]]]:
    """Each target's (level id, label) pairs in creation order, as its Level graph lists them:
    one bulk read of the mission's levels (:meth:`lsg_db.LSGView.nodes`), kept with the view's
    graph."""
    levels: dict[str, list[tuple[str, str]]] = view.derived(_LEVELS, _build_levels)
    return levels


def _tree(points: FloatArray) -> Callable[[FloatArray, float], tuple[float, int]]:
    # an unbalanced tree with larger leaves builds ~3x faster and answers as fast here
    tree = cKDTree(points, leafsize=64, balanced_tree=False, compact_nodes=False)

    def nearest(point: FloatArray, _within: float = 0.0) -> tuple[float, int]:
        distance, i = tree.query(point)
        return float(distance), int(i)

    return nearest


def _build_pose_index(view: LSGView) -> _PoseIndex | None:
    """Every view pose (of every level) of the inspected targets: for the live graph from the
    kept search space (:mod:`planner._search`, which holds every Pose graph already; searched
    through the graphs' bounding boxes, :class:`planner._search.ViewPoses`), for a past view
    from the layers' node arrays (:meth:`lsg_db.LSGView.layer_nodes`) in a KD-tree; no local
    graph and no Python object per pose either way."""
    if view.t is None:
        try:
            space = search_space(view)
        except UnknownNodeError:  # no agent: no Target graph to read the graphs through
            space = None
        if space is not None:
            return _pose_index_of_space(view, space)
    targets = view.layer_nodes(Layer.TARGET)
    levels = view.layer_nodes(Layer.LEVEL)
    poses = view.layer_nodes(Layer.POSE)
    inspected = np.fromiter((s is Status.INSPECTED for s in targets.statuses), dtype=bool,
                            count=len(targets))
    level_of = poses.parent_index
    target_of = np.full(len(poses), -1, dtype=np.int64)
    has_level = level_of >= 0
    target_of[has_level] = levels.parent_index[level_of[has_level]]
    keep = target_of >= 0
    keep[keep] = inspected[target_of[keep]]
    rows = np.flatnonzero(keep).astype(np.int64)
    if not len(rows):
        return None
    # target by target, each target's levels in creation order, each level's poses in order
    rows = rows[np.lexsort((rows, level_of[rows], target_of[rows]))]
    rows.flags.writeable = False

    def place(k: int) -> tuple[str, str, str]:
        row = int(rows[k])
        level = int(poses.parent_index[row])
        return (targets.id_of(int(levels.parent_index[level])), levels.id_of(level),
                poses.id_of(row))

    return _PoseIndex(_tree(poses.positions[rows]), place)


def _pose_index_of_space(view: LSGView, space: SearchSpace) -> _PoseIndex | None:
    """The pose index over the kept Pose graphs."""
    targets = view.layer_nodes(Layer.TARGET)
    ids = space.levels.parent_ids
    statuses = targets.statuses
    if targets.ids != ids:  # every alive target is a child of the agent: in the same order
        index = targets.index
        statuses = tuple(statuses[index[t]] if t in index else Status.DETECTED for t in ids)
    inspected = np.fromiter((s is Status.INSPECTED for s in statuses), dtype=bool,
                            count=len(ids))
    poses = space.view_poses(inspected)
    if poses is None:
        return None
    return _PoseIndex(poses.nearest, space.place, in_space=True)


def _pose_index(view: LSGView) -> _PoseIndex | None:
    """The KD-tree over the view poses of inspected targets, owned by the view's graph
    (:meth:`lsg_db.LSGView.derived`: rebuilt after a commit, gone with the store)."""
    index: _PoseIndex | None = view.derived(_POSE_INDEX, _build_pose_index)
    return index


def _memo(view: LSGView) -> dict[tuple[str, ...], str]:
    """Answers that depend only on the graph (a target's Level-0, hand-over poses), kept with
    the view's graph like the pose index."""
    memo: dict[tuple[str, ...], str] = view.derived(_MEMO, lambda _view: {})
    return memo


@dataclass(frozen=True, slots=True)
class _Step:
    """One local route as a segment needs it: node ids, length, the graph's |E| and |N|, and
    for a pose graph the waypoint poses it drives through (the parent left out) with their
    ids."""

    nodes: tuple[str, ...]
    length: float
    size: int
    order: int
    block: FloatArray
    block_ids: tuple[str, ...]


def _step(graph: LocalGraph, source: str, target: str) -> _Step:
    try:
        i, j = graph.index[source], graph.index[target]
    except KeyError as exc:
        raise PlanningError(f"{exc.args[0]!r} is not in the {graph.layer.name.title()} graph "
                            f"of {graph.parent!r}") from None
    path, length = shortest_path(graph, i, j)
    ids = graph.ids
    rows = [k for k in path if k != 0] if graph.layer is Layer.POSE else []
    block = graph.poses[rows] if rows else np.empty((0, 7))
    block.flags.writeable = False
    return _Step(tuple(ids[k] for k in path), float(length), graph.size, graph.order, block,
                 tuple(ids[k] for k in rows))


def _batches(view: LSGView) -> dict[tuple[str, ...], Any]:
    """The last batches of local graphs read (by layer and parents), kept with the view's
    graph: a question asked again reads none."""
    kept: dict[tuple[str, ...], Any] = view.derived(_BATCHES, lambda _view: {})
    return kept


def _lcode(layer: Layer) -> str:
    """A layer as a short string for hot dictionary keys (an Enum hashes in Python)."""
    return "P" if layer is Layer.POSE else "L" if layer is Layer.LEVEL else (
        "T" if layer is Layer.TARGET else "F")


def _walks(view: LSGView) -> dict[tuple[str, str, str, str], _Step]:
    """Local routes across intermediate landmarks (entry pose to exit pose), kept with the
    view's graph: routes between different pairs share most of their landmarks."""
    walks: dict[tuple[str, str, str, str], _Step] = view.derived(_WALKS, lambda _view: {})
    return walks


def _segment_argmin(d: FloatArray, seg: npt.NDArray[np.int64], firsts: npt.NDArray[np.int64]
                    ) -> npt.NDArray[np.int64]:
    """Per segment of ``d`` (segment ``seg[i]`` of element i; segments start at ``firsts``),
    the position of its first minimum, as ``np.argmin`` gives for each segment alone."""
    mins = np.minimum.reduceat(d, firsts)
    hit = np.flatnonzero(d == mins[seg])
    _, first = np.unique(seg[hit], return_index=True)
    if len(first) == len(firsts):
        out: npt.NDArray[np.int64] = hit[first]
        return out
    ends = np.append(firsts[1:], len(d))  # NaN somewhere: segment by segment, as argmin does
    return np.array([a + int(np.argmin(d[a:e])) for a, e in zip(firsts.tolist(), ends.tolist(),
                                                              strict=True)], dtype=np.int64)


def localise(view: LSGView, position: Sequence[float], *, snap_radius: float = 1.0) -> Place:
    """Find the inspected target, level and view pose the robot stands at.

    The robot is at the view pose nearest to ``position`` if it lies within ``snap_radius``
    metres; otherwise it is at no pose and plans from the agent node.
    """
    return _localise(view, position, snap_radius=snap_radius)[0]


def _localise(view: LSGView, position: Sequence[float], *, snap_radius: float
              ) -> tuple[Place, int | None]:
    """:func:`localise`, and the view pose's batch index in the kept search space when the
    pose index is the space's (else None)."""
    p = np.asarray(position, dtype=np.float64)[:3]
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValidationError(f"robot position must be 3 finite numbers, got {position!r}")
    xyz = (float(p[0]), float(p[1]), float(p[2]))
    index = _pose_index(view)
    if index is None:
        return Place(xyz), None
    distance, i = index.nearest(p, snap_radius)
    if distance > snap_radius:
        return Place(xyz, distance=float(distance)), None
    target, level, pose = index.place(int(i))
    return (Place(xyz, target=target, level=level, pose=pose, distance=float(distance)),
            int(i) if index.in_space else None)


class _Planner:
    """One planning call: accumulates segments and waypoints.

    With ``batched`` (the default of :func:`plan_route`), the local graphs a question walks
    are read as batches of arrays (:meth:`lsg_db.LSGView.local_graphs`) instead of one
    :class:`LocalGraph` each, the hand-over poses of every intermediate landmark are found in
    one vectorised step, and the walks are deferred and searched together
    (:func:`planner._batch.search_batches`) when the route is finished. Otherwise each walk
    builds its graph and searches it with :func:`shortest_path` at once (the per-graph way).
    """

    def __init__(self, view: LSGView, *, expand_landmarks: bool = True,
                 batched: bool = True) -> None:
        self.view = view
        self.expand_landmarks = expand_landmarks
        self.batched = batched
        self.memo = _memo(view)
        self.walks = _walks(view)
        self.segments: list[Segment] = []
        self.blocks: list[FloatArray] = []  # waypoint poses, one block per move
        self.last_node: str | None = None
        # batched: fetched graphs, and the moves not yet searched (in order)
        self.batches: list[Any] = []
        self.slots: dict[tuple[str, str], tuple[int, int]] = {}
        self.ops: list[tuple[Any, ...]] = []
        self.here: FloatArray | None = None  # where the deferred moves end, when known
        self.here_node: str | None = None  # and the view pose they end at
        self.found: dict[tuple[str, str], int] = {}  # (level, pose) -> index in its batch
        self.batch_ns = 0
        self.levels: dict[str, list[tuple[str, str]]] | None = None
        # live views: every Level and Pose graph, kept (batches 0 and 1 of ``batches``)
        self.space: SearchSpace | None = None

    # -------------------------------------------------------------- helpers
    def level0(self, target: str) -> str:
        """The target's Level-0 (its first level if none is labelled so), from one bulk read
        of the mission's levels rather than a Level graph per target."""
        if self.levels is None:
            self.levels = _levels(self.view)
        levels = self.levels.get(target)
        if not levels:
            raise PlanningError(f"target {target!r} has no levels: it was not inspected")
        for node, label in levels:
            if label == "Level-0":
                return node
        return levels[0][0]

    def kept(self) -> SearchSpace | None:
        """The view's kept search space (batched planning over a live view), as batches 0
        and 1 of :attr:`batches`; None otherwise."""
        if self.space is None and self.batched and not self.batches and self.view.t is None:
            self.space = search_space(self.view)
            self.batches.extend(self.space.batches)
        return self.space

    def prefetch(self, layer: Layer, parents: Sequence[str]) -> None:
        """Read the local graphs of ``layer`` in ``parents`` (those not read yet) as one
        batch (batched planning only)."""
        if not self.batched:
            return
        t0 = time.perf_counter_ns()
        code = _lcode(layer)
        todo = [q for q in dict.fromkeys(parents) if (code, q) not in self.slots]
        space = self.kept() if todo else None
        if space is not None and code in space.graph_of:
            b = 0 if code == "P" else 1
            number = space.graph_of[code]
            rest = []
            for q in todo:
                k = number.get(q)
                if k is None:  # not a graph of the kept ones: read below, as its own batch
                    rest.append(q)
                else:
                    self.slots[(code, q)] = (b, k)
            todo = rest
        if todo:
            kept = _batches(self.view)
            key = (code, *todo)
            batch = kept.get(key)
            if batch is None:
                batch = kept[key] = self.view.local_graphs(layer, todo)
                while len(kept) > _BATCHES_KEPT:  # the oldest first
                    del kept[next(iter(kept))]
            b = len(self.batches)
            self.batches.append(batch)
            for k, q in enumerate(todo):
                self.slots[(code, q)] = (b, k)
        self.batch_ns += time.perf_counter_ns() - t0

    def graph(self, layer: Layer, parent: str) -> tuple[Any, int]:
        """(batch, graph number) of a local graph, read on first use."""
        slot = self.slots.get((_lcode(layer), parent))
        if slot is None:
            self.prefetch(layer, [parent])
            slot = self.slots[(_lcode(layer), parent)]
        return self.batches[slot[0]], slot[1]

    def index(self, layer: Layer, parent: str, node: str) -> int:
        if layer is Layer.POSE:
            known = self.found.get((parent, node))
            if known is None and self.space is not None:
                known = self.space.found.get((parent, node))
            if known is not None:
                return known
        g, k = self.graph(layer, parent)
        try:
            i = int(g.index_of(k, node))
        except KeyError:
            raise PlanningError(f"{node!r} is not in the {layer.name.title()} graph "
                                f"of {parent!r}") from None
        if layer is Layer.POSE:
            self.remember_index(parent, node, i)
        return i

    def remember_index(self, level: str, node: str, i: int) -> None:
        """Keep the batch index of a node of ``level``'s Pose graph: for this question, and
        for later ones when it is in the kept search space (whose batches do not change)."""
        if self.space is not None and self.slots[("P", level)][0] < 2:
            self.space.found[(level, node)] = i
        else:
            self.found[(level, node)] = i

    def nearest_pose(self, level: str, point: FloatArray) -> str:
        if self.batched:
            g, k = self.graph(Layer.POSE, level)
            lo, hi = int(g.start[k]) + 1, int(g.start[k + 1])
            if hi <= lo:
                raise PlanningError(f"level {level!r} has no view poses")
            d = np.einsum("ij,ij->i", g.positions[lo:hi] - point, g.positions[lo:hi] - point)
            return str(g.id_of(lo + int(np.argmin(d))))
        graph = self.view.local_graph(Layer.POSE, level)
        if graph.order < 2:
            raise PlanningError(f"level {level!r} has no view poses")
        d = np.einsum("ij,ij->i", graph.positions[1:] - point, graph.positions[1:] - point)
        return graph.ids[1 + int(np.argmin(d))]

    def position(self, layer: Layer, parent: str, node: str) -> FloatArray:
        if self.batched:
            g, _ = self.graph(layer, parent)
            position: FloatArray = g.positions[self.index(layer, parent, node)]
            return position
        return self.view.local_graph(layer, parent).position_of(node)

    def pose_of(self, parent: str, node: str) -> FloatArray:
        """7-D pose of a view pose of ``parent``'s Pose graph."""
        if self.batched:
            g, _ = self.graph(Layer.POSE, parent)
            pose: FloatArray = g.poses_of([self.index(Layer.POSE, parent, node)])[0]
            return pose
        return self.view.local_graph(Layer.POSE, parent).pose_of(node)

    def walk(self, layer: Layer, parent: str, source: str, target: str, *,
             remember: bool = False, at: tuple[int, int] | None = None) -> None:
        """Plan one local route and append it. ``remember`` keeps the route with the view's
        graph for later questions: routes whose ends are frontier nodes or hand-over poses
        (crossings of intermediate landmarks, walks between levels), which depend on the graph
        alone and are bounded in number; walks from the robot's pose or to the goal pose, which
        differ with every question, are not kept."""
        key = (_lcode(layer), parent, source, target)
        if self.batched:
            step = self.walks.get(key) if remember else None
            if step is None:
                g, _ = self.graph(layer, parent)
                i, j = at if at is not None else (self.index(layer, parent, source),
                                                  self.index(layer, parent, target))
                self.ops.append(("walk", key, remember, i, j, layer))
                here = g.positions[j]
            else:  # remembered: no graph to read (its last waypoint is the target)
                self.ops.append(("step", key, step, layer))
                here = step.block[-1, :3] if len(step.block) else None
            if layer is Layer.POSE:
                self.here = None if target == parent else here
                self.here_node = None if target == parent else target
            return
        start = time.perf_counter_ns()
        step = self.walks.get(key) if remember else None
        if step is None:
            step = _step(self.view.local_graph(layer, parent), source, target)
            if remember:
                self.walks[key] = step
        elapsed = (time.perf_counter_ns() - start) / 1e6
        self.append_step(step, layer, parent, elapsed)

    def append_step(self, step: _Step, layer: Layer, parent: str, elapsed: float) -> None:
        self.segments.append(Segment(layer, parent, step.nodes, step.length, elapsed, step.size,
                                     step.order))
        if step.block_ids:
            block, ids = step.block, step.block_ids
            if ids[0] == self.last_node:
                block, ids = block[1:], ids[1:]  # the previous move ended there
            if ids:
                self.blocks.append(block)
                self.last_node = ids[-1]

    def add_segment(self, segment: Segment) -> None:
        if self.ops:
            self.ops.append(("segment", segment))
        else:
            self.segments.append(segment)

    def add_waypoint(self, pose: FloatArray, node: str | None = None) -> None:
        if self.ops:
            self.ops.append(("waypoint", pose, node))
            self.here = np.asarray(pose, dtype=np.float64)[:3]
            return
        if node is not None and node == self.last_node:
            return
        self.blocks.append(np.asarray(pose, dtype=np.float64).reshape(1, 7))
        self.last_node = node

    def current_position(self, fallback: FloatArray) -> FloatArray:
        if self.ops:
            if self.here is not None:
                return self.here
            self.finish()
        return self.blocks[-1][-1, :3] if self.blocks else fallback

    def finish(self) -> None:
        """Search the deferred walks together and append the moves in order."""
        if not self.ops:
            return
        t0 = time.perf_counter_ns()
        ops, self.ops = self.ops, []
        todo = [op for op in ops if op[0] == "walk"]
        slots = [self.slots[(op[1][0], op[1][1])] for op in todo]
        walks = [(b, op[3], op[4]) for (b, _), op in zip(slots, todo, strict=True)]
        kept = 2 if self.space is not None else 0  # batches 0 and 1: the kept search space
        found: list[tuple[list[int], float] | None] = [None] * len(walks)
        if self.space is not None:
            mine = [k for k, w in enumerate(walks) if w[0] < kept]
            for k, hit in zip(mine, self.space.search([(*slots[k], todo[k][3], todo[k][4])
                                                       for k in mine]), strict=True):
                found[k] = hit
        rest = [k for k, w in enumerate(walks) if w[0] >= kept]
        if rest:
            hits = search_batches(self.batches, [walks[k] for k in rest],
                                  self.view.derived(_SEARCH_GRAPHS, lambda _view: {}))
            for k, hit in zip(rest, hits, strict=True):
                found[k] = hit
        for op, hit in zip(todo, found, strict=True):
            if hit is None:
                (_, parent, source, target), layer = op[1], op[5]
                raise NoRouteError(
                    f"no path from {source!r} to {target!r} in the {layer.name.title()} graph "
                    f"of {parent!r}", layer=layer, source=source, target=target)
        # ids and poses of every path's nodes read in one call per batch, then cut up
        by_batch: dict[int, list[int]] = {}
        for k, w in enumerate(walks):
            by_batch.setdefault(w[0], []).append(k)
        steps: dict[int, _Step] = {}
        space = self.space
        empty = np.empty((0, 7))
        empty.flags.writeable = False
        for b, ks in by_batch.items():
            g = self.batches[b]
            if space is not None and b < kept:  # |N|, |E| and first nodes as Python lists
                starts, sizes, orders = space.starts[b], space.sizes[b], space.orders[b]
            else:
                starts = g.start.tolist()
                sizes = np.diff(g.edge_start).tolist()
                orders = np.diff(g.start).tolist()
            paths = [found[k][0] for k in ks]  # type: ignore[index]
            flat = [i for path in paths for i in path]
            ids = g.ids(flat)
            poses = g.poses_of(flat) if g.layer is Layer.POSE else None
            if poses is not None:
                poses.flags.writeable = False  # the blocks below are views of it
            at = 0
            for k, path in zip(ks, paths, strict=True):
                op = todo[k]
                end = at + len(path)
                nodes = tuple(ids[at:end])
                q = slots[k][1]
                if poses is not None:  # the parent only ever at an end of a walk
                    top = starts[q]
                    lo = at + (path[0] == top)
                    hi = end - (path[-1] == top and len(path) > 1)
                    block = poses[lo:hi] if hi > lo else empty
                    block_ids = tuple(ids[lo:hi])
                else:
                    block, block_ids = empty, ()
                step = _Step(nodes, found[k][1], sizes[q], orders[q],  # type: ignore[index]
                             block, block_ids)
                if op[2]:
                    self.walks[op[1]] = step
                steps[id(op)] = step
                at = end
        self.batch_ns += time.perf_counter_ns() - t0
        moves = sum(1 for op in ops if op[0] in ("walk", "step")) or 1
        share = self.batch_ns / moves / 1e6  # the batch's time, shared by its moves
        self.batch_ns = 0
        for op in ops:
            kind = op[0]
            if kind == "walk":
                self.append_step(steps[id(op)], op[5], op[1][1], share)
            elif kind == "step":
                self.append_step(op[2], op[3], op[1][1], share)
            elif kind == "segment":
                self.segments.append(op[1])
            else:
                _, pose, node = op
                if node is None or node != self.last_node:
                    self.blocks.append(np.asarray(pose, dtype=np.float64).reshape(1, 7))
                    self.last_node = node
        self.here = None

    # -------------------------------------------------------------- moves
    def leave(self, place: Place, toward: FloatArray | None, exit_pose: str | None = None
              ) -> str:
        """From the robot's pose to the Level-0 view pose of its target nearest ``toward``
        (or to ``exit_pose``, found so already)."""
        assert place.target is not None and place.level is not None and place.pose is not None
        level0 = self.level0(place.target)
        start = place.pose
        if place.level != level0:
            self.walk(Layer.POSE, place.level, place.pose, place.level)
            self.walk(Layer.LEVEL, place.target, place.level, level0, remember=True)
            start = level0
        if exit_pose is None:
            assert toward is not None
            exit_pose = self.nearest_pose(level0, toward)
        self.walk(Layer.POSE, level0, start, exit_pose, remember=start == level0)
        return exit_pose

    def within(self, target: str, entry: str, level: str | None, pose: str | None) -> None:
        """From a Level-0 entry pose of ``target`` to its terminal level and pose."""
        level0 = self.level0(target)
        goal_level = level or (self.view.parent_of(pose) if pose else None)
        if goal_level is None or goal_level == level0:
            if pose is not None:
                self.walk(Layer.POSE, level0, entry, pose)
            else:  # a bare target (or its Level-0) ends at its entry view pose
                self.add_waypoint(self.pose_of(level0, entry), entry)
            return
        self.walk(Layer.POSE, level0, entry, level0, remember=True)
        self.walk(Layer.LEVEL, target, level0, goal_level, remember=True)
        here = self.position(Layer.POSE, level0, entry)
        self.walk(Layer.POSE, goal_level, goal_level,
                  pose if pose is not None else self.nearest_pose(goal_level, here))

    def landmarks(self, source: str, target: str) -> tuple[list[str], Segment]:
        start = time.perf_counter_ns()
        graph = self.view.local_graph(Layer.TARGET)
        i, j = graph.index[source], graph.index[target]
        if self.batched and self.view.t is None:  # the kept adjacency lists (same route)
            space = search_space(self.view)
            routes = space.routes
            found = routes.get((i, j))
            if found is None:
                found = target_route(self.view, space.target_neighbours, i, j)
                if found is not None:
                    routes[(i, j)] = found
                    while len(routes) > _ROUTES_KEPT:  # the oldest first
                        del routes[next(iter(routes))]
        else:
            found = target_route(self.view, graph.neighbours, i, j)
        if found is None:
            raise NoRouteError(
                f"no route from {source!r} to {target!r} in the Target graph: no chain of "
                f"traversal edges links them (a traversal edge appears when one inspected "
                f"target is seen while exploring around the other)",
                layer=Layer.TARGET, source=source, target=target,
            )
        path, length = found
        nodes = tuple(graph.ids[k] for k in path)
        return list(nodes), Segment(Layer.TARGET, graph.parent, nodes, float(length),
                                    (time.perf_counter_ns() - start) / 1e6, graph.size,
                                    graph.order)

    def through(self, place: Place, route: list[str], segment: Segment) -> str:
        """Leave the current target, follow the landmark route (its Target-layer ``segment``)
        and cross the intermediate landmarks; returns the entry view pose of the last one."""
        targets = self.view.local_graph(Layer.TARGET)
        space = self.kept() if self.expand_landmarks else None
        if space is not None:
            entry = self.through_kept(place, route, segment, targets, space)
            if entry is not None:
                return entry
        fallback = np.asarray(place.position)
        self.leave(place, targets.position_of(route[1]))
        self.add_segment(segment)
        if not self.expand_landmarks:  # planned on arrival at each landmark, as the paper does
            came_from = targets.position_of(route[-2]) if len(route) > 2 else \
                self.current_position(fallback)
            return self.nearest_pose(self.level0(route[-1]), came_from)
        if self.batched and len(route) > 2 and self.cross(route, targets, fallback):
            return self.nearest_pose(self.level0(route[-1]), self.current_position(fallback))
        memo = self.memo
        for k in range(1, len(route) - 1):
            level0 = self.level0(route[k])
            # hand-over poses depend only on the graph: remember them for later routes
            key = ("entry", level0, self.last_node or "")
            entry = memo.get(key)
            if entry is None:
                entry = memo[key] = self.nearest_pose(level0, self.current_position(fallback))
            key = ("exit", level0, route[k + 1])
            exit_pose = memo.get(key)
            if exit_pose is None:
                exit_pose = memo[key] = self.nearest_pose(
                    level0, targets.position_of(route[k + 1]))
            self.walk(Layer.POSE, level0, entry, exit_pose, remember=True)
        return self.nearest_pose(self.level0(route[-1]), self.current_position(fallback))

    def through_kept(self, place: Place, route: list[str], segment: Segment,
                     targets: LocalGraph, space: SearchSpace) -> str | None:
        """:meth:`through` over the kept search space: every hand-over of the landmark
        route (the exit pose of each target toward the next, the entry pose of the next
        nearest that exit) from the space's memo or two vectorised steps, then the walks
        across the landmarks with their batch indices known. None (nothing done) when a
        Level-0 on the way is not in the space."""
        level0s = [self.level0(t) for t in route]
        number = space.graph_of["P"]
        graphs = [number.get(q) for q in level0s]
        if any(g is None for g in graphs):
            return None
        slots = self.slots
        for q, g in zip(level0s, graphs, strict=True):
            slots[("P", q)] = (0, g)  # type: ignore[assignment]
        index = targets.index
        positions = np.take(targets.positions, [index[t] for t in route], axis=0)
        hand = space.handovers([index[t] for t in route], graphs,  # type: ignore[arg-type]
                               level0s, positions)
        flat = [i for pair in hand for i in pair]
        ids = space.poses.ids(flat)
        for k in range(len(hand)):  # where walk() and position() find them again
            space.found[(level0s[k], ids[2 * k])] = flat[2 * k]
            space.found[(level0s[k + 1], ids[2 * k + 1])] = flat[2 * k + 1]
        self.leave(place, None, ids[0])
        self.add_segment(segment)
        for k in range(1, len(route) - 1):
            self.walk(Layer.POSE, level0s[k], ids[2 * k - 1], ids[2 * k], remember=True,
                      at=(flat[2 * k - 1], flat[2 * k]))
        return ids[-1]

    def prefetch_route(self, place: Place, route: Sequence[str], goal_level: str | None
                       ) -> None:
        """Read the graphs a route between two targets needs whatever was remembered, as
        one Pose batch: the robot's level, Level-0 of both ends, the goal level; and the two
        Level graphs whose walks are not remembered yet. Landmarks on the way are read by
        :meth:`cross`, only where their crossing is not remembered."""
        if not self.batched:
            return
        assert place.target is not None
        poses = [place.level, self.level0(place.target), self.level0(route[-1]), goal_level]
        self.prefetch(Layer.POSE, [q for q in poses if q is not None])
        levels = []
        if place.level is not None and ("L", place.target, place.level,
                                        self.level0(place.target)) not in self.walks:
            levels.append(place.target)
        if goal_level is not None and ("L", route[-1], self.level0(route[-1]),
                                       goal_level) not in self.walks:
            levels.append(route[-1])
        self.prefetch(Layer.LEVEL, levels)

    def nearest_many(self, levels: Sequence[str], points: FloatArray) -> list[str]:
        """:meth:`nearest_pose` for several levels at once (one vectorised step when their
        graphs are in one batch, read together if need be)."""
        t0 = time.perf_counter_ns()
        self.prefetch(Layer.POSE, levels)
        slots = [self.slots[("P", q)] for q in levels]
        b = slots[0][0]
        if any(slot[0] != b for slot in slots):
            self.batch_ns += time.perf_counter_ns() - t0
            return [self.nearest_pose(q, x) for q, x in zip(levels, points, strict=True)]
        g = self.batches[b]
        ps = np.fromiter((slot[1] for slot in slots), dtype=np.int64, count=len(slots))
        lo = g.start[ps] + 1
        counts = g.start[ps + 1] - lo
        if np.any(counts <= 0):
            empty = levels[int(np.flatnonzero(counts <= 0)[0])]
            raise PlanningError(f"level {empty!r} has no view poses")
        seg = np.repeat(np.arange(len(ps)), counts)
        firsts = np.cumsum(counts) - counts
        idx = np.arange(int(counts.sum())) - np.repeat(firsts, counts) + np.repeat(lo, counts)
        diff = g.positions[idx] - points[seg]
        found = idx[_segment_argmin(np.einsum("ij,ij->i", diff, diff), seg, firsts)]
        self.batch_ns += time.perf_counter_ns() - t0
        ids: list[str] = g.ids(found)
        for q, node, i in zip(levels, ids, found.tolist(), strict=True):
            self.remember_index(q, node, i)  # where walk() and position() find it again
        return ids

    def cross(self, route: Sequence[str], targets: LocalGraph, fallback: FloatArray) -> bool:
        """Cross the intermediate landmarks of ``route`` (batched). Hand-over poses and walks
        remembered from earlier questions are taken as they are (no graph is read for them);
        the missing exit poses (nearest the next landmark), then the missing entry poses
        (nearest the previous exit) are found in one vectorised step each, over the graphs of
        the landmarks that need them, read as one batch; missing walks are deferred."""
        memo, inner = self.memo, route[1:-1]
        level0s = [self.level0(t) for t in inner]
        exits: list[str | None] = [memo.get(("exit", q, nxt))
                                   for q, nxt in zip(level0s, route[2:], strict=True)]
        todo = [k for k, e in enumerate(exits) if e is None]
        if todo:
            points = np.stack([targets.position_of(route[k + 2]) for k in todo])
            for k, e in zip(todo, self.nearest_many([level0s[k] for k in todo], points),
                            strict=True):
                exits[k] = memo[("exit", level0s[k], route[k + 2])] = e
        done = [e for e in exits if e is not None]
        came_from = [self.here_node or "", *done[:-1]]
        entries: list[str | None] = [memo.get(("entry", q, c))
                                     for q, c in zip(level0s, came_from, strict=True)]
        todo = [k for k, e in enumerate(entries) if e is None]
        if todo:
            points = np.stack([self.current_position(fallback) if k == 0 else
                               self.position(Layer.POSE, level0s[k - 1], done[k - 1])
                               for k in todo])
            for k, e in zip(todo, self.nearest_many([level0s[k] for k in todo], points),
                            strict=True):
                entries[k] = memo[("entry", level0s[k], came_from[k])] = e
        for q, entry, exit_pose in zip(level0s, entries, done, strict=True):
            assert entry is not None
            self.walk(Layer.POSE, q, entry, exit_pose, remember=True)
        return True

    def handover(self, point: FloatArray, orientation: FloatArray | None,
                 fallback: FloatArray) -> float:
        """A straight leg off the graph to ``point`` (the base, or short of a detected
        target, facing it)."""
        here = self.current_position(fallback)
        if orientation is None:  # stop short of the target and face it
            offset = point - here
            distance = float(np.linalg.norm(offset[:2]))
            yaw = math.atan2(offset[1], offset[0])
            reach = max(0.0, distance - HANDOVER_STANDOFF)
            stop = here + offset * (reach / distance if distance else 0.0)
            pose = np.array([stop[0], stop[1], here[2], 0.0, 0.0, math.sin(yaw / 2),
                             math.cos(yaw / 2)])
        else:
            pose = np.concatenate([point, orientation])
        self.add_waypoint(pose)
        return float(np.linalg.norm(pose[:3] - here))


def plan_route(
    view: LSGView,
    start: Place | Sequence[float],
    terminal: Terminal,
    *,
    snap_radius: float = 1.0,
    expand_landmarks: bool = True,
    batched: bool = True,
) -> Route:
    """Plan a hierarchical route from the robot to a terminal.

    Parameters
    ----------
    view
        The LSG to plan over (a store, or ``store.at(t)``).
    start
        The robot's :class:`Place`, or its position / 7-D pose (then :func:`localise` runs).
    terminal
        Target (or the base), optionally level and pose.
    expand_landmarks
        Plan the way across every intermediate landmark now (default). ``False`` plans as the
        paper's robot does: the landmark route, the way out of the current target and into the
        terminal one; each intermediate landmark's local route is planned on arrival
        (``Route.landmarks`` lists them).
    batched
        Read the local graphs the route walks as batches of arrays and search its walks
        together in C (default; a question that touches many graphs for the first time costs
        a fraction of the per-graph way). ``False`` builds a :class:`lsg_db.LocalGraph` per
        graph and searches each with :func:`shortest_path`: the same route (between paths
        of equal length the choice may differ), each segment timed alone (batched segments
        share the batch's time equally).

    Raises
    ------
    NoRouteError
        Two targets on the way are not linked in the Target graph (or a local graph is cut).
    UnknownNodeError, ValidationError
        The terminal names nodes the mission does not hold, or that do not nest in each other.
    """
    robot: int | None = None
    if isinstance(start, Place):
        place = start
    else:
        place, robot = _localise(view, start, snap_radius=snap_radius)
    if batched and expand_landmarks and view.t is None and place.target is not None and \
            not terminal.is_base:
        # the common question (robot at a view pose, goal at another inspected target):
        # in batch numbers over the kept search space, which checks the terminal itself
        space = search_space(view)
        if robot is None:
            robot = robot_index(space, place)
        if robot is not None:
            route = plan_in_space(view, space, place, robot, terminal)
            if route is not None:
                return route
    _check_terminal(view, terminal)
    p = _Planner(view, expand_landmarks=expand_landmarks, batched=batched)
    here = np.asarray(place.position, dtype=np.float64)
    handover: str | None = None
    handover_length = 0.0
    approach_node: str | None = None
    landmarks: list[str] = []
    targets = view.local_graph(Layer.TARGET)
    if terminal.is_base:
        base = targets.pose_of(view.agent)
        handover = view.agent
        if place.target is not None:
            via = _nearest_inspected(view, base[:3])
            if via == place.target:
                p.leave(place, base[:3])
            else:
                landmarks, segment = p.landmarks(place.target, via)
                p.prefetch_route(place, landmarks, None)
                entry = p.through(place, landmarks, segment)
                level0 = p.level0(via)
                p.walk(Layer.POSE, level0, entry, p.nearest_pose(level0, base[:3]),
                       remember=True)
        handover_length = p.handover(base[:3], base[3:], here)
    else:
        target = terminal.target
        assert target is not None
        status = view.status(target)
        if status is Status.DETECTED:
            handover = target
            if place.target is not None:
                p.leave(place, targets.position_of(target))
            handover_length = p.handover(targets.position_of(target), None, here)
        elif place.target is None:
            entry = approach_node = p.nearest_pose(p.level0(target), here)
            p.add_waypoint(p.pose_of(p.level0(target), entry), entry)
            p.within(target, entry, terminal.level, terminal.pose)
        elif place.target == target:
            _local(p, place, terminal)
        else:
            landmarks, segment = p.landmarks(place.target, target)
            p.prefetch_route(place, landmarks, terminal.level or (
                view.parent_of(terminal.pose) if terminal.pose else None))
            entry = p.through(place, landmarks, segment)
            p.within(target, entry, terminal.level, terminal.pose)
    p.finish()
    waypoints = np.concatenate(p.blocks) if p.blocks else np.empty((0, 7))
    return Route(place, terminal, tuple(p.segments), waypoints, handover, handover_length,
                 tuple(landmarks), approach_node=approach_node)


def _local(p: _Planner, place: Place, terminal: Terminal) -> None:
    """Moves within the target the robot is already at."""
    assert place.target is not None and place.level is not None and place.pose is not None
    goal_level = terminal.level or (p.view.parent_of(terminal.pose) if terminal.pose else None)
    if goal_level is None:
        return  # already at the target
    if goal_level == place.level:
        if terminal.pose is not None:
            p.walk(Layer.POSE, place.level, place.pose, terminal.pose)
        return
    here = np.asarray(place.position)
    p.walk(Layer.POSE, place.level, place.pose, place.level)
    p.walk(Layer.LEVEL, place.target, place.level, goal_level, remember=True)
    p.walk(Layer.POSE, goal_level, goal_level,
           terminal.pose if terminal.pose is not None else p.nearest_pose(goal_level, here))


def _nearest_inspected(view: LSGView, point: FloatArray) -> str:
    """The inspected target nearest ``point`` (the first of equal distances, in the Target
    graph's order): one bulk status read and one array step, not a call per target."""
    targets = view.local_graph(Layer.TARGET)
    done = set(view.targets(Status.INSPECTED))
    inspected = [t for t in targets.children if t in done]
    if not inspected:
        raise PlanningError("no inspected target to plan through")
    diff = targets.positions[[targets.index[t] for t in inspected]] - point
    return inspected[int(np.argmin(np.sqrt(np.einsum("ij,ij->i", diff, diff))))]


def _check_terminal(view: LSGView, terminal: Terminal) -> None:
    if terminal.is_base:  # a Terminal checks itself that the base has nothing below it
        return
    assert terminal.target is not None
    if view.table_of(terminal.target) != "Target" or not view.alive(terminal.target):
        raise UnknownNodeError(f"{terminal.target!r} is not a live target of this mission")
    if terminal.level is not None and view.parent_of(terminal.level) != terminal.target:
        raise ValidationError(f"level {terminal.level!r} is not a level of {terminal.target!r}")
    if terminal.pose is not None:
        level = view.parent_of(terminal.pose)
        if view.table_of(terminal.pose) != "Pose" or (
            terminal.level is not None and level != terminal.level
        ) or (level is not None and view.parent_of(level) != terminal.target):
            raise ValidationError(
                f"pose {terminal.pose!r} is not a view pose of "
                f"{terminal.level or terminal.target!r}"
            )
    if view.status(terminal.target) is Status.DETECTED and (terminal.level or terminal.pose):
        raise ValidationError(f"{terminal.target!r} is only detected: it has no levels yet")
