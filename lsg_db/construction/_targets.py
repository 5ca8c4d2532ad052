"""What the construction rules know about a mission's targets, cached from the store.

:class:`TargetCache` holds the attributes of every target the rules have looked at (position,
confidence, mask area fraction, registration time) and the polygons of inspected targets, and
answers the one spatial question both phases ask: which inspected target's polygon holds a
point. Entries are read on first use (:mod:`._recovery`) and kept in step with the
constructor's own commits; a target's attributes never change once written.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import shapely

from .._errors import UnknownNodeError, ValidationError
from .._model import Status
from .._store import MissionStore
from ._geometry import Ring, points_in_polygons, polygon_geometry
from ._recovery import TargetInfo, read_polygon, read_target_infos

__all__ = ["TargetCache", "node_exists", "require_target"]


class TargetCache:
    """Target attributes and inspected polygons of one mission, read once and cached."""

    __slots__ = ("_info", "_store")

    def __init__(self, store: MissionStore) -> None:
        self._store = store
        self._info: dict[str, TargetInfo] = {}

    def infos(self, ids: Sequence[str]) -> list[TargetInfo]:
        """The attributes of targets ``ids``, in that order (one store read for the missing)."""
        missing = [i for i in ids if i not in self._info]
        for info in read_target_infos(self._store, missing):
            self._info[info.id] = info
        return [self._info[i] for i in ids]

    def __getitem__(self, target: str) -> TargetInfo:
        """A target already read (by :meth:`infos` or :meth:`inspected`)."""
        return self._info[target]

    def remember(self, info: TargetInfo) -> None:
        """Cache a target the constructor just registered."""
        self._info[info.id] = info

    def set_polygon(self, target: str, ring: Ring) -> None:
        """Cache the polygon the constructor just stored for ``target``."""
        self.infos([target])[0].polygon = polygon_geometry(ring)

    def inspected(self) -> tuple[list[str], list[shapely.Polygon]]:
        """Inspected targets and their polygons (read from the store when not cached: the
        mission was reopened, or another writer inspected them)."""
        ids = self._store.targets(Status.INSPECTED)
        infos = self.infos(ids)
        polygons = []
        for info in infos:
            if info.polygon is None:
                info.polygon = polygon_geometry(read_polygon(self._store, info.id))
            polygons.append(info.polygon)
        return ids, polygons

    def polygon(self, target: str) -> Ring:
        """The polygon of an inspected target as x, y vertices, counter-clockwise."""
        self.inspected()
        geometry = self._info[target].polygon
        assert geometry is not None
        return tuple((float(x), float(y)) for x, y in geometry.exterior.coords[:-1])

    def holders(self, points: npt.NDArray[np.float64]) -> list[str | None]:
        """Per point: the inspected target whose polygon holds it (boundary included; the
        nearest in x-y when several do), or None."""
        ids, polygons = self.inspected()
        inside = points_in_polygons(polygons, points[:, :2])
        out: list[str | None] = []
        for j in range(len(points)):
            rows = np.flatnonzero(inside[:, j])
            if not len(rows):
                out.append(None)
                continue
            centres = np.array([self._info[ids[r]].position[:2] for r in rows])
            nearest = rows[int(np.argmin(np.linalg.norm(centres - points[j, :2], axis=1)))]
            out.append(ids[int(nearest)])
        return out


def require_target(store: MissionStore, target: object) -> str:
    """``target`` if it names a Target node of the mission; else a clear error."""
    if not isinstance(target, str):
        raise ValidationError(f"a target id is a string, got {target!r}", record="Target")
    try:
        table = store.table_of(target)
    except UnknownNodeError:
        raise UnknownNodeError(f"no target {target!r} in this mission") from None
    if table != "Target":
        raise ValidationError(f"{target!r} is not a target but a node of table {table}",
                              record="Target")
    return target


def node_exists(store: MissionStore, node_id: str) -> bool:
    """Whether the mission has a node ``node_id`` (live or tombstoned)."""
    try:
        store.table_of(node_id)
    except UnknownNodeError:
        return False
    return True
