"""The hierarchical planner behind the DSL's ``path to``: plans from the robot's position to the
resolver's :class:`lsg_db.Terminal` over the same view and returns the typed
:class:`planner.Route`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from lsg_db import LSGView, Terminal
from planner import Route, plan_route

__all__ = ["HierarchicalPathPlanner"]


class HierarchicalPathPlanner:
    """A :class:`dsl.PathPlanner` backed by :func:`planner.plan_route`.

    Keyword options go to :func:`planner.plan_route` (``snap_radius``, ``expand_landmarks``).
    """

    def __init__(self, **options: Any) -> None:
        self.options = options

    def __call__(self, view: LSGView, terminal: Terminal, robot: Sequence[float]) -> Route:
        return plan_route(view, robot, terminal, **self.options)
