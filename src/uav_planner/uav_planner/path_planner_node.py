"""path_planner_node: where the UAV flies, the path-planner half of a policy (``--planner``).

Subscribes ``/<uav>/tracks``, ``/<uav>/nav`` and ``/<uav>/gimbal/point_of_interest``;
publishes ``/<uav>/goal`` (``map``), one per tracks message, stamped like it:
``goal_k = planner.plan(tracks_k, nav_k, poi_k, t_k)``, the in-process pipeline's call.  Any
node that keeps that contract (subscribe tracks (+ nav), publish one goal per tracks message,
stamped like it) can replace this one: ``run_all --no-planner``.

In a team (``team.index`` >= 0) the policy is the aircraft's (as the gimbal manager's) and,
with two or more aircraft, it also waits for ``/<uav>/comms/navs`` stamped k: ``goal_k =
policy.plan(tracks_k, heard_navs_k, poi_k, t_k)``; a policy whose plan reads its choice
(``plan_needs_choose``) calls ``choose`` first on the same inputs, so this copy holds the
manager's state.

Parameters as :mod:`uav_planner.gimbal_manager_node` (``planner``, ``camera.*``, ``ekf.*``,
platform values, :mod:`uav_planner.params`) and, for a planner that has weights (``method2``),
``weights``: ``(w1, w2, w3)``, settable while the node runs.

    python -m uav_planner.path_planner_node --ros-args -p planner:=method2
"""

from __future__ import annotations

from functools import partial
from typing import Any

from geometry_msgs.msg import PointStamped
from rclpy.node import Node

from uav_msgs_py import node_runner, qos, topics
from uav_msgs_py import node_support as ns
from uav_msgs_py import plausibility as pl
from uav_msgs_py.wire.readers import stamped_point_from_msg
from uav_planner.params import POLICY_SPECS, WEIGHTS, policy_from, team_policy_from, weights_spec
from uav_planner.policy import PlannerOutputError, check_goal


class PathPlannerNode(Node):
    """The path planner of one UAV (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("path_planner", **kwargs)
        values = ns.declare_specs(self, POLICY_SPECS)
        self.team = team_policy_from(values)  # None: one UAV, the policy of make_policy
        if self.team is None:
            self.policy = policy_from(values)
            self.planner = self.policy.planner
            weights = weights_spec(self.planner)
            if weights is not None:  # a planner with weights: settable while the node runs
                self.planner.weights = ns.declare_specs(self, (weights,))[weights.name]  # type: ignore[attr-defined]
                ns.on_parameter_change(self, (weights,), self._on_parameter)
        self.policy_name: str = values["planner"] if self.team is not None else self.policy.name
        self.uav, self.mode, self.startup_timeout_s, self.wait_subscribers = ns.declare_common(self)
        self.exit_code: int | None = None
        self.drops = ns.DropCounter(self)
        self.heard = self.team is not None and self.team[1] > 1  # the comms node's navs table
        self.sync = ns.StampSync(("tracks", "nav", "poi", "navs") if self.heard else ("tracks", "nav", "poi"),
                                 max_lead_ns=ns.declare_stamp_lead(self, values["frame_period_s"]))
        self.t_goal = topics.goal_topic(self.uav)
        self.pub_goal = self.create_publisher(PointStamped, self.t_goal, qos.DATA_QOS)

    def _on_parameter(self, name: str, value: Any) -> None:
        if name == WEIGHTS.name:
            self.planner.weights = value  # type: ignore[attr-defined]

    def wait_ready(self) -> None:
        """Block until every output topic has the subscribers the graph expects.

        Raises:
            GraphTimeoutError: not matched within the start-up timeout.
        """
        n = self.wait_subscribers.get(self.t_goal, 1)
        ns.wait_for_matches({self.t_goal: (self.pub_goal, n)}, timeout_s=self.startup_timeout_s, node=self)

    def start(self) -> None:
        """Subscribe to the tracks, the navigation state and the point of interest; each synced set is one plan."""
        self.t_tracks, self.t_nav = ns.subscribe_tracks_and_nav(self, self.drops, self.sync, self.uav, self._advance)
        self.t_poi = topics.point_of_interest_topic(self.uav)
        now = partial(ns.clock_ns, self)
        ns.subscribe_synced(self, self.drops, self.sync, "poi", PointStamped, self.t_poi,
                            stamped_point_from_msg, self._advance, qos.DATA_QOS, check=pl.check_point,
                            now_ns=now)
        expected = {self.t_tracks: ("tracker",), self.t_nav: ("world",), self.t_poi: ("gimbal_manager",),
                    topics.CLOCK_TOPIC: ("world",)}
        if self.heard:
            expected[ns.subscribe_heard_navs(self, self.drops, self.sync, self.uav, self._advance)] = ("comms",)
        self.foreign = ns.ForeignPublishers(self, self.drops, expected)

    def _plan(self, f: dict[str, Any], t_s: float) -> Any:
        if self.team is None:
            return self.planner.plan(f["tracks"], f["nav"], f["poi"], t_s)
        policy, navs = self.team[0], f.get("navs", [f["nav"]])
        if policy.plan_needs_choose:
            policy.choose(f["tracks"], navs, t_s)
        return policy.plan(f["tracks"], navs, f["poi"], t_s)

    def _advance(self) -> None:
        ns.publish_each_frame(self, self.sync, self.pub_goal, lambda f, t_s: check_goal(self._plan(f, t_s)),
                              (PlannerOutputError,), f"planner {self.policy_name!r}", node_runner.EXIT_BAD_OUTPUT)


def main(args: list[str] | None = None) -> int:
    """Run the ``path_planner`` node until the run ends; returns the process exit code."""
    return node_runner.run_node(PathPlannerNode, args, name="path_planner")


if __name__ == "__main__":
    raise SystemExit(main())
