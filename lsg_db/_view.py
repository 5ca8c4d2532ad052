"""The read view of a mission's graph: live or as of a mission time, served from the mirror."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import pyarrow as pa

from ._errors import UnknownNodeError, ValidationError
from ._events import Phase
from ._mirror import LocalGraph, Mirror
from ._model import Layer, Status
from ._stats import LayerStats, layer_stats

__all__ = ["LSGView"]

T = TypeVar("T")


class LSGView:
    """Read access to a mission's graph, live or as of a mission time ``t``.

    :class:`MissionStore` is the live view; :meth:`MissionStore.at` gives a past one.
    """

    def __init__(self, mirror: Mirror, t: float | None) -> None:
        self._mirror = mirror
        self._t = t

    @property
    def t(self) -> float | None:
        """The mission time this view shows; None for the live graph."""
        return self._t

    @property
    def agent(self) -> str:
        """Id of the mission's agent (parent of the Target graph)."""
        agent = self._mirror.agent_id()
        if agent is None:
            raise UnknownNodeError("this mission has no agent")
        return agent

    def local_graph(self, layer: Layer, parent: str | None = None) -> LocalGraph:
        """The local graph of ``layer`` nested in ``parent`` (default for Target: the agent).

        Served from the in-memory mirror: the live graph is cached until a commit changes it.
        """
        if parent is None:
            if layer is not Layer.TARGET:
                raise ValidationError(f"a {layer.name.title()} graph needs its parent node's id")
            parent = self.agent
        return self._mirror.local_graph(layer, parent, self._t)

    @property
    def version(self) -> int:
        """Grows with every committed change: a cache key for data derived from the graph."""
        return self._mirror.version

    @property
    def cache_key(self) -> tuple[int, int, float | None]:
        """(mirror token, version, t): equal only for views of one graph at one version and
        time. The token is never reused in the process (unlike ``id()``), so a reopened or
        another mission never shares a key with this one."""
        return (self._mirror.token, self._mirror.version, self._t)

    def derived(self, name: str, build: Callable[[LSGView], T]) -> T:
        """A value derived from this view's graph, built once per (name, version, t).

        ``build(view)`` runs on first use; later calls with the same ``name`` on a view of the
        same graph version and time return the same object. The value is kept on the mission's
        mirror: the first read after a commit drops every derived value, closing the store
        drops them all, and values for past times are kept for a bounded number of
        (name, t) pairs. Use one ``name`` per kind of value (``"planner/pose-index"``); the
        value must depend only on the view's graph.

        Examples
        --------
        >>> store.derived("example/targets", lambda view: len(view.targets()))
        2
        """
        if not isinstance(name, str) or not name:
            raise ValidationError(f"a derived value needs a non-empty name, got {name!r}")
        return self._mirror.derived.get(name, self._mirror.version, self._t,
                                        lambda: build(self))

    def nodes(self, layer: Layer) -> tuple[list[str], list[str], list[str | None]]:
        """(ids, labels, parents) of every node of a layer's own table alive at this view's
        time, in creation order: a bulk read for indexes over the whole mission."""
        return self._mirror.columns(layer.table, self._t)

    def alive(self, node_id: str) -> bool:
        """Whether the node exists and is not pruned (at this view's time)."""
        try:
            return self._mirror.alive(node_id, self._t)
        except UnknownNodeError:
            return False

    def status(self, target_id: str) -> Status:
        """A target's status at this view's time."""
        status = self._mirror.status(target_id, self._t)
        if status is None:
            raise UnknownNodeError(f"{target_id!r} is not a target of this mission (at this time)")
        return status

    def parent_of(self, node_id: str) -> str | None:
        return self._mirror.parent_of(node_id)

    def table_of(self, node_id: str) -> str:
        return self._mirror.locate(node_id)[0]

    def targets(self, status: Status | None = None) -> list[str]:
        """Ids of the targets alive at this view's time (or with ``status``, pruned included)."""
        cols = self._mirror.nodes[Layer.TARGET.table]
        out = []
        for node_id in cols.ids:
            s = self._mirror.status(node_id, self._t)
            if s is None:
                continue
            if (status is None and s is not Status.PRUNED) or s is status:
                out.append(node_id)
        return out

    def stats(self) -> dict[Layer, LayerStats]:
        """Order (cumulative and union) and size of each layer at this view's time."""
        return layer_stats(self._mirror, self._t)

    def events(self, *, phase: Phase | None = None, kind: str | None = None) -> pa.Table:
        """The mission's events up to this view's time (of one ``phase`` and/or ``kind``), as
        an Arrow table ordered by (t, id): columns id, t, phase, kind, target, detail (JSON)."""
        return self._mirror.events.table(t=self._t, phase=phase, kind=kind)
