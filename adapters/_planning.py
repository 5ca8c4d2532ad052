"""The hierarchical planner behind the DSL's ``path to``: turns the resolver's terminal nodes
into a :class:`planner.Terminal` and plans from the robot's position over the same view."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import dsl
from lsg_db import LSGView
from planner import Terminal, plan_route

__all__ = ["HierarchicalPathPlanner"]


class HierarchicalPathPlanner:
    """A :class:`dsl.PathPlanner` backed by :func:`planner.plan_route`.

    ``base`` resolves to the agent, which the planner treats as the base. Keyword options go to
    :func:`planner.plan_route` (``snap_radius``, ``expand_landmarks``).
    """

    def __init__(self, **options: Any) -> None:
        self.options = options

    def __call__(
        self, view: LSGView, terminal: dsl.Terminal, robot: Sequence[float]
    ) -> Mapping[str, Any]:
        if terminal.target == view.agent:
            goal = Terminal.base()
        else:
            goal = Terminal(terminal.target, terminal.level, terminal.pose, terminal.feature)
        return plan_route(view, robot, goal, **self.options).to_json()
