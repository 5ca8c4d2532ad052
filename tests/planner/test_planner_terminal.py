"""One terminal type from the query language to the planner, and a typed route end to end:
what ``dsl.Session`` resolves is what ``planner.plan_route`` takes, and ``path to`` answers
with the planner's own :class:`planner.Route`."""

from __future__ import annotations

from collections.abc import Sequence

import networkx as nx
import pytest

import dsl
import lsg_db
import planner
from lsg_db import Layer, LSGView, MissionStore, Terminal, ValidationError
from planner import Route, plan_route


def test_one_class_for_the_three_packages() -> None:
    assert dsl.Terminal is planner.Terminal is lsg_db.Terminal


@pytest.mark.parametrize("bad", [
    dict(target=None, level="car-1/Level-0"),
    dict(target=None, pose="car-1/Level-0/pose-1"),
    dict(target="car-1", feature="car-1/Level-0/pose-1/hood-0"),  # a feature needs its pose
    dict(target=""),
    dict(target=3),
])
def test_malformed_terminals_are_refused(bad: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        Terminal(**bad)  # type: ignore[arg-type]


def test_base_and_json() -> None:
    base = Terminal.base()
    assert base.is_base and base.node is None and base.layer is Layer.TARGET
    assert base.to_json(agent="spot") == {"target": "spot", "level": None, "pose": None,
                                          "feature": None}
    t = Terminal("car-1", "car-1/Level-0", "car-1/Level-0/pose-3", "car-1/Level-0/pose-3/hood-0")
    assert (t.node, t.layer, t.is_base) == ("car-1/Level-0/pose-3/hood-0", Layer.FEATURE, False)
    assert hash(t) == hash(Terminal(*t.to_json().values()))  # frozen, usable as a key


def plan(view: LSGView, terminal: Terminal, robot: Sequence[float]) -> Route:
    return plan_route(view, robot, terminal)


def test_session_resolves_and_plans_with_the_same_terminal(two_car: MissionStore) -> None:
    """The resolved terminal goes to the planner as it is; the route is the planner's Route,
    and its pose segment ends at the feature's parent pose (read from the graph here)."""
    start = two_car.local_graph(Layer.POSE, "car-0/Level-0").positions[1]
    session = dsl.Session(two_car, planner=plan, robot=start)
    goal = session.run("visit tailgate-1 in Level-0 of car-1")
    assert isinstance(goal, dsl.TerminalResult)
    result = session.run("path to tailgate-1 in Level-0 of car-1")
    assert isinstance(result, dsl.RouteResult) and isinstance(result.route, Route)
    assert result.route.terminal == goal.terminal == result.terminal
    assert goal.terminal.feature is not None
    assert result.route.segments[-1].nodes[-1] == two_car.parent_of(goal.terminal.feature)
    assert [s.layer for s in result.route.segments] == [Layer.POSE, Layer.TARGET, Layer.POSE]
    # the JSON keeps its shape; table rows join the nodes
    body = result.to_json()["route"]
    assert set(body) == {"length", "total_length", "approach", "segments", "waypoints",
                         "handover", "handover_length"}
    assert body["segments"][1]["nodes"] == ["car-0", "car-1"]
    assert result.rows[1]["nodes"] == "car-0 > car-1"
    # the pose-graph leg is a shortest path of that graph (networkx as the reference)
    last = result.route.segments[-1]
    g = two_car.local_graph(Layer.POSE, last.parent)
    ref = nx.Graph()
    ref.add_weighted_edges_from((u, v, w) for u, v, _, w in g.edges() if w is not None)
    ref.remove_node(last.parent)  # the level node is no shortcut
    assert last.length == pytest.approx(nx.shortest_path_length(
        ref, last.nodes[0], last.nodes[-1], weight="weight"))


def test_return_to_base_is_one_terminal_for_both(two_car: MissionStore) -> None:
    session = dsl.Session(two_car, planner=plan,
                          robot=two_car.local_graph(Layer.POSE, "car-0/Level-0").positions[2])
    goal = session.run("return to base")
    assert isinstance(goal, dsl.TerminalResult) and goal.terminal == Terminal.base()
    assert goal.to_json() == {"terminal": {"target": two_car.agent, "level": None,
                                           "pose": None, "feature": None}}
    routed = session.run("path to base")
    assert isinstance(routed, dsl.RouteResult)
    assert routed.route.handover == two_car.agent and routed.terminal.is_base
    assert routed.route.waypoints[-1].tolist() == pytest.approx(
        two_car.local_graph(Layer.TARGET).pose_of(two_car.agent).tolist())
