"""The common question of a live mission, planned in batch numbers over the kept search space.

The robot stands at a view pose of one inspected target and the goal is another inspected
target (its Level-0, a level, a view pose). :func:`planner.plan_route` answers it here, over the
view's :class:`planner._search.SearchSpace`, with the rules of the general way
(:class:`planner._hierarchical._Planner`) but none of its bookkeeping: every node is a number
in the space's batches, every hand-over and every walk is known before one search, and node
ids and poses are read once for the whole route. The route is the general way's (between
paths of equal length the choice may differ): out of the robot's level to its Level-0 view
pose nearest the next landmark, across each intermediate landmark's Level-0 from the view pose
nearest the previous exit to the one nearest the next landmark, then into the goal's level.

Kept between questions, with the search space (a commit drops them): the landmark routes, the
hand-overs, and the walks whose ends depend on the graph alone (between frontier nodes and
hand-over poses); walks from the robot's pose or to the goal pose are searched each time.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from lsg_db import Layer, LSGView, Status, Terminal

from ._bounds import target_route
from ._route import Place, Route, Segment
from ._search import SearchSpace

__all__ = ["plan_in_space", "robot_index"]

_ROUTES_KEPT = 4096  # landmark routes kept with the search space
_PATHS_KEPT = 65536  # walks kept with the search space

Walk = tuple[int, int, int, int]  # batch (0: poses, 1: levels), graph, source, target
_POSES, _LEVELS = 0, 1


def robot_index(space: SearchSpace, place: Place) -> int | None:
    """Batch index in ``space.poses`` of the view pose ``place`` stands at (None: at none,
    or not in the space)."""
    if place.pose is None or place.level is None:
        return None
    g = space.graph_of["P"].get(place.level)
    if g is None:
        return None
    try:
        return int(space.poses.index_of(g, place.pose))
    except KeyError:
        return None


def plan_in_space(view: LSGView, space: SearchSpace, place: Place, robot: int,
                  terminal: Terminal) -> Route | None:
    """The route from ``place`` (the robot at view pose ``robot`` of ``space.poses``) to
    ``terminal``, or None where the question is not of this kind (the goal is the base, a
    detected target or the robot's own target) or goes wrong: the general way then answers
    it, or raises its error."""
    target = terminal.target
    if target is None or target == place.target or (terminal.pose is not None and
                                                    terminal.level is None):
        return None
    targets = view.local_graph(Layer.TARGET)
    tb = targets.index.get(target)  # alive targets are the graph's children
    if not tb or view.status(target) is not Status.INSPECTED:
        return None
    level_of_target, level0_of, level_node = space.level0
    poses, levels = space.poses, space.levels
    start0 = space.starts[_POSES]
    # the terminal's level must be one of the goal's, its pose one of that level's view
    # poses (else the general way says what is wrong, before anything is planned)
    k_goal = level_of_target[tb]
    g_in = level0_of[k_goal]
    if g_in < 0:
        return None
    g_goal = g_in if terminal.level is None else space.graph_of["P"].get(terminal.level)
    if g_goal is None or levels.graph_of[level_node[g_goal]] != k_goal:
        return None
    goal_pose: int | None = None
    if terminal.pose is not None:
        try:
            goal_pose = int(poses.index_of(g_goal, terminal.pose))
        except KeyError:
            return None
        if goal_pose == start0[g_goal]:  # the level node itself
            return None
    g_robot = int(poses.graph_of[robot])
    k_robot = int(levels.graph_of[level_node[g_robot]])
    ta = space.targets.child_indices[k_robot]

    # (b) the landmark route through the Target graph
    t0 = time.perf_counter_ns()
    routes = space.routes
    found = routes.get((int(ta), tb))
    if found is None:
        found = target_route(view, space.target_neighbours, int(ta), tb)
        if found is None:
            return None  # the general way raises the NoRouteError
        routes[(int(ta), tb)] = found
        while len(routes) > _ROUTES_KEPT:  # the oldest first
            del routes[next(iter(routes))]
    route, route_length = found
    t1 = time.perf_counter_ns()
    ks = [level_of_target[t] for t in route]
    l0 = [level0_of[k] for k in ks]
    if min(l0) < 0:
        return None  # a target without levels: the general way says which
    route_ids = targets.ids
    landmarks = tuple(route_ids[t] for t in route)
    target_segment = Segment(Layer.TARGET, targets.parent, landmarks, float(route_length),
                             (t1 - t0) / 1e6, targets.size, targets.order)

    # (c) hand-overs: each landmark's exit toward the next, the next one's entry nearest it
    names = poses.parent_ids
    hand = space.handovers(route, l0, [names[g] for g in l0],
                           np.take(targets.positions, route, axis=0))

    # (d) the walks, in the order the robot drives them; None stands for the Target segment
    moves: list[tuple[Walk, bool] | None] = []
    exit0 = hand[0][0]
    if g_robot != l0[0]:  # up from the robot's level to Level-0 first
        moves.append(((_POSES, g_robot, robot, start0[g_robot]), False))
        moves.append(((_LEVELS, k_robot, level_node[g_robot], level_node[l0[0]]), True))
        moves.append(((_POSES, l0[0], start0[l0[0]], exit0), True))
    else:
        moves.append(((_POSES, l0[0], robot, exit0), False))
    moves.append(None)
    for k in range(1, len(route) - 1):
        moves.append(((_POSES, l0[k], hand[k - 1][1], hand[k][0]), True))
    entry = hand[-1][1]
    end_at_entry = False
    if g_goal == g_in:
        if goal_pose is not None:
            moves.append(((_POSES, g_in, entry, goal_pose), False))
        else:  # a bare target (or its Level-0) ends at its entry view pose
            end_at_entry = True
    else:
        moves.append(((_POSES, g_in, entry, start0[g_in]), True))
        moves.append(((_LEVELS, k_goal, level_node[g_in], level_node[g_goal]), True))
        if goal_pose is None:  # the goal level's view pose nearest the entry
            goal_pose = int(space.nearest_children(
                [g_goal], np.take(poses.positions, [entry], axis=0), [names[g_goal]])[0])
        moves.append(((_POSES, g_goal, start0[g_goal], goal_pose), False))

    # search what is not kept, all together
    kept = space.paths
    walks = [m for m in moves if m is not None]
    paths: list[tuple[list[int], float] | None] = [
        kept.get(w) if remember else None for w, remember in walks]
    todo = [k for k, hit in enumerate(paths) if hit is None]
    if todo:
        for k, hit in zip(todo, space.search([walks[k][0] for k in todo]), strict=True):
            if hit is None:
                return None  # a cut local graph: the general way raises the NoRouteError
            paths[k] = hit
            if walks[k][1]:
                kept[walks[k][0]] = hit
        while len(kept) > _PATHS_KEPT:  # the oldest first
            del kept[next(iter(kept))]

    # node ids and waypoint poses, read once for the whole route
    hits = [hit for hit in paths if hit is not None]
    in_poses = [w[0] == _POSES for w, _ in walks]
    lens = [len(hit[0]) for hit in hits]
    flat_p = np.fromiter(itertools.chain.from_iterable(
        hit[0] for hit, pose in zip(hits, in_poses, strict=True) if pose), dtype=np.int64,
        count=sum(n for n, pose in zip(lens, in_poses, strict=True) if pose))
    ids_p = poses.ids(flat_p)
    ids_l = levels.ids(list(itertools.chain.from_iterable(
        hit[0] for hit, pose in zip(hits, in_poses, strict=True) if not pose)))
    # the waypoints: every pose walked but the parents, which only ever end a walk
    tops = np.repeat([start0[w[1]] for (w, _), pose in zip(walks, in_poses, strict=True)
                      if pose], [n for n, pose in zip(lens, in_poses, strict=True) if pose])
    waypoints = flat_p[flat_p != tops]
    if end_at_entry:  # a bare target ends at its entry view pose
        waypoints = np.append(waypoints, entry)
    sizes, orders = space.sizes, space.orders
    parents = (poses.parent_ids, levels.parent_ids)
    share = (time.perf_counter_ns() - t1) / max(len(walks), 1) / 1e6
    segments: list[Segment] = []
    at_p = at_l = n = 0
    for move in moves:
        if move is None:
            segments.append(target_segment)
            continue
        b, p = move[0][0], move[0][1]
        length, size = hits[n][1], lens[n]
        n += 1
        if b == _POSES:
            nodes = tuple(ids_p[at_p : at_p + size])
            at_p += size
            layer = Layer.POSE
        else:
            nodes = tuple(ids_l[at_l : at_l + size])
            at_l += size
            layer = Layer.LEVEL
        segments.append(Segment(layer, parents[b][p], nodes, length, share, sizes[b][p],
                                orders[b][p]))
    return Route(place, terminal, tuple(segments), poses.poses_of(waypoints), None, 0.0,
                 landmarks)
