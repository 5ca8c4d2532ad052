"""Geometry behind the LSG construction rules, vectorised over all candidates.

Pure functions on NumPy arrays, no store: the view-pose polygon of an inspected target, the
point-in-polygon test against every inspected polygon at once, the ``d_valid`` neighbourhood
suppression of the prune, and the terms of the utility ``U = S_p·P + S_a·A + S_n·N``. Hulls and
point-in-polygon come from shapely 2 (GEOS), neighbourhoods from ``scipy.spatial.cKDTree``,
pairwise distances from ``scipy.spatial.distance.cdist``; nothing here is hand-rolled geometry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import shapely
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from .._errors import ValidationError

__all__ = [
    "UtilityTerms",
    "points_in_polygons",
    "polygon_geometry",
    "suppress_neighbours",
    "utility_terms",
    "view_pose_polygon",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]
Ring = tuple[tuple[float, float], ...]

_CDIST_BLOCK = 1024  # rows of the pairwise distance matrix held at once (memory bound)


def view_pose_polygon(xy: npt.ArrayLike, *, where: str = "level 0") -> Ring:
    """The bounding polygon of a target: the 2-D convex hull of its level-0 view poses.

    The paper's polygon ``P`` bounds "the individual view-pose configurations maintained within
    the first level". We store their **convex hull**, not the ordered ring of poses: the hull is
    always a valid simple polygon whatever order the poses were visited in (the robot may detour,
    backtrack or close the level short of its first pose, and such a ring self-intersects, which
    makes point-in-polygon ill-defined); it does not depend on pose indices surviving a prune;
    and FLIE's poses sit at a safety distance around a car or truck, whose footprint is convex,
    so the ring and its hull nearly coincide. The cost: for a concave target (an L-shaped house)
    the hull also covers the concave nook, so a detection there counts as the same target.

    Parameters
    ----------
    xy
        ``(n, 2)`` (or ``(n, 3)``, z ignored) view-pose positions, metres.
    where
        Names the poses in the error message.

    Returns
    -------
    tuple of (x, y)
        Hull vertices counter-clockwise, the closing vertex not repeated.

    Raises
    ------
    ValidationError
        Fewer than three non-collinear poses: they bound no area.

    Examples
    --------
    >>> view_pose_polygon([(0, 0), (2, 0), (1, 1), (2, 2), (0, 2)])
    ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0))
    """
    pts = np.asarray(xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValidationError(f"view poses of {where} must be (n, 2) positions, got shape "
                              f"{pts.shape}", record="Target", field="polygon")
    hull = shapely.MultiPoint(pts[:, :2]).convex_hull if len(pts) else shapely.Polygon()
    if not isinstance(hull, shapely.Polygon) or hull.is_empty or not hull.area > 0:
        raise ValidationError(
            f"the {len(pts)} view pose(s) of {where} bound no area (a polygon needs at least "
            f"three non-collinear poses)", record="Target", field="polygon",
        )
    ring = shapely.geometry.polygon.orient(hull, sign=1.0).exterior.coords[:-1]
    return tuple((float(x), float(y)) for x, y in ring)


def polygon_geometry(ring: Sequence[Sequence[float]]) -> shapely.Polygon:
    """A prepared shapely polygon of a stored ring (for repeated point-in-polygon tests)."""
    poly = shapely.Polygon([(float(p[0]), float(p[1])) for p in ring])
    shapely.prepare(poly)
    return poly


def points_in_polygons(polygons: Sequence[shapely.Polygon], xy: npt.ArrayLike) -> BoolArray:
    """Which points lie in which polygons, the boundary counting as inside.

    One vectorised GEOS call for all ``m × n`` pairs (``shapely.intersects_xy`` broadcast).
    The boundary counts as inside (a closed polygon): the polygon's vertices are the robot's own
    view poses at a safety distance from the target's surface, so a position estimate on that
    ring is where the robot stood while inspecting it, not another target.

    Parameters
    ----------
    polygons
        ``m`` polygons (see :func:`polygon_geometry`).
    xy
        ``(n, 2)`` or ``(n, 3)`` points; z is ignored.

    Returns
    -------
    numpy.ndarray
        ``(m, n)`` booleans.

    Examples
    --------
    >>> square = polygon_geometry([(0, 0), (4, 0), (4, 4), (0, 4)])
    >>> points_in_polygons([square], [(2, 2), (4, 2), (5, 2)]).tolist()
    [[True, True, False]]
    """
    pts = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    if not len(polygons) or pts.size == 0:
        return np.zeros((len(polygons), len(pts) if pts.size else 0), dtype=bool)
    geoms = np.asarray(polygons, dtype=object)[:, None]
    return np.asarray(shapely.intersects_xy(geoms, pts[None, :, 0], pts[None, :, 1]), dtype=bool)


def suppress_neighbours(
    positions: npt.ArrayLike, order: Sequence[int] | IntArray, radius: float
) -> tuple[IntArray, FloatArray]:
    """Greedy neighbourhood suppression: walk the nodes best first, keep a node unless a kept
    node lies within ``radius`` (``d ≤ radius``, ``d`` the 3-D Euclidean distance as
    ``math.dist`` computes it), else suppress it.

    This resolves chains the pairwise rule leaves open (A best, B within ``radius`` of A, C of B
    only: A kept, B suppressed, C kept, since its only better neighbour is gone) and guarantees
    that no two kept nodes are within ``radius`` of each other.

    Parameters
    ----------
    positions
        ``(n, 3)`` positions.
    order
        A permutation of ``range(n)``, best node first.
    radius
        The neighbourhood radius (``d_valid``).

    Returns
    -------
    by, distance
        Per node: ``-1`` if kept, else the index of the best kept node within ``radius`` that
        suppressed it, and the distance to it (NaN if kept).

    Examples
    --------
    >>> by, d = suppress_neighbours([(0, 0, 0), (3, 4, 0), (8, 0, 0)], [1, 0, 2], 5.0)
    >>> by.tolist(), d.tolist()[0]
    ([1, -1, -1], 5.0)
    """
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    n = len(pts)
    by = np.full(n, -1, dtype=np.int64)
    dist = np.full(n, np.nan)
    if n == 0:
        return by, dist
    rank = np.empty(n, dtype=np.int64)
    rank[np.asarray(order, dtype=np.int64)] = np.arange(n)
    # the tree finds candidates (radius padded against its own rounding); the rule itself is
    # decided on math.dist, the distance the store weighs edges with
    candidates = cKDTree(pts).query_ball_point(pts, r=radius * (1 + 1e-9) + 1e-12)
    rows = pts.tolist()
    kept = np.zeros(n, dtype=bool)
    for i in np.asarray(order, dtype=np.int64).tolist():
        best, best_d = -1, math.nan
        for j in candidates[i]:
            if kept[j] and (best < 0 or rank[j] < rank[best]):
                d = math.dist(rows[i], rows[j])
                if d <= radius:
                    best, best_d = j, d
        if best >= 0:
            by[i], dist[i] = best, best_d
        else:
            kept[i] = True
    return by, dist


class UtilityTerms:
    """The terms of the utility of ``n`` candidates (arrays of length ``n``).

    ``distance`` is ‖x_robot − x_target‖, ``mean_distance`` the mean distance to the other
    candidates (NaN when there is none), ``proximity`` P, ``area`` A, ``centrality`` N and
    ``utility`` U.
    """

    __slots__ = ("area", "centrality", "distance", "mean_distance", "proximity", "utility")

    def __init__(self, distance: FloatArray, mean_distance: FloatArray, proximity: FloatArray,
                 area: FloatArray, centrality: FloatArray, utility: FloatArray) -> None:
        self.distance = distance
        self.mean_distance = mean_distance
        self.proximity = proximity
        self.area = area
        self.centrality = centrality
        self.utility = utility


def utility_terms(
    positions: npt.ArrayLike,
    area_fraction: npt.ArrayLike,
    robot: npt.ArrayLike,
    *,
    s_p: float,
    s_a: float,
    s_n: float,
    min_distance: float,
) -> UtilityTerms:
    """``U = S_p·P + S_a·A + S_n·N`` for every candidate at once.

    ``P = 1/max(‖x_robot − x‖, min_distance)``, ``A`` is given (mask area over image area),
    ``N = 1/max(d̄, min_distance)`` with ``d̄`` the mean 3-D distance to the *other* candidates.
    Distances are floored at ``min_distance`` so a robot standing on a position estimate, or
    candidates on one spot, give a large finite term instead of a division by zero. A single
    candidate has no others: ``d̄`` is undefined and ``N = 0`` (no centrality bonus; the ranking
    of one candidate does not depend on it).

    Examples
    --------
    >>> u = utility_terms([(3, 4, 0), (6, 8, 0)], [0.5, 0.25], (0, 0, 0),
    ...                   s_p=1, s_a=1, s_n=1, min_distance=0.1)
    >>> u.proximity.tolist(), u.centrality.tolist(), u.utility.round(6).tolist()
    ([0.2, 0.1], [0.2, 0.2], [0.9, 0.55])
    """
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    area = np.asarray(area_fraction, dtype=np.float64).reshape(-1)
    n = len(pts)
    distance = np.linalg.norm(pts - np.asarray(robot, dtype=np.float64).reshape(1, 3), axis=1)
    proximity = 1.0 / np.maximum(distance, min_distance)
    if n > 1:
        sums = np.concatenate([cdist(pts[i : i + _CDIST_BLOCK], pts).sum(axis=1)
                               for i in range(0, n, _CDIST_BLOCK)])
        mean_distance = sums / (n - 1)
        centrality = 1.0 / np.maximum(mean_distance, min_distance)
    else:
        mean_distance = np.full(n, np.nan)
        centrality = np.zeros(n)
    utility = s_p * proximity + s_a * area + s_n * centrality
    return UtilityTerms(distance, mean_distance, proximity, area, centrality, utility)
