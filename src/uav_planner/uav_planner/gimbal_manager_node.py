"""gimbal_manager_node: where the camera looks, the manager half of a policy (``--planner``).

Subscribes ``/<uav>/tracks`` and ``/<uav>/nav``; publishes ``/<uav>/gimbal/point_of_interest``
(``map``), one per tracks message, stamped like it: ``poi_k = manager.choose(tracks_k, nav_k,
t_k)``, the in-process pipeline's call.  The policy is ``make_policy(planner, ctx).manager``
with ``planner`` a registered name (``baseline``, ``method1``, ``method2``, ...) or
``package.module:Class``; the :class:`~uav_planner.policy.PlanningContext` is built from
parameters (``camera.*``, ``ekf.*`` and the platform values, :mod:`uav_planner.params`; run_all
fills them from the scenario), so this package never reads a scenario file.

In a team (``team.index`` >= 0, ``team.contexts``: every aircraft's context) the policy is
``make_aircraft_policy(planner, contexts, index)`` and, with two or more aircraft, it also waits
for ``/<uav>/comms/navs`` stamped k (the navigation solutions this UAV has heard, the comms
node's): ``poi_k = policy.choose(tracks_k, heard_navs_k, t_k)``, the team pipeline's call.

The manager and the path planner of a policy run in two processes: a policy whose planner
reads its manager's state in memory cannot be split this way (none of the registered ones
does; their only coupling is the point of interest, which travels on the topic).

    python -m uav_planner.gimbal_manager_node --ros-args -p planner:=method2
"""

from __future__ import annotations

from typing import Any

from geometry_msgs.msg import PointStamped
from rclpy.node import Node

from uav_msgs_py import node_runner, qos, topics
from uav_msgs_py import node_support as ns
from uav_planner.params import POLICY_SPECS, planning_context_from, policy_from, team_policy_from
from uav_planner.policy import PlannerOutputError, PlanningContext, check_pointing


def declare_planning_context(node: Node) -> PlanningContext:
    """Declare the policy parameters (:data:`uav_planner.params.POLICY_SPECS`) and build the
    :class:`PlanningContext` they describe (defaults: the ``paper`` scenario)."""
    return planning_context_from(ns.declare_specs(node, POLICY_SPECS))


class GimbalManagerNode(Node):
    """The gimbal manager of one UAV (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("gimbal_manager", **kwargs)
        values = ns.declare_specs(self, POLICY_SPECS)
        self.team = team_policy_from(values)  # None: one UAV, the policy of make_policy
        if self.team is None:
            self.policy = policy_from(values)
            self.manager = self.policy.manager
        self.policy_name: str = values["planner"] if self.team is not None else self.policy.name
        self.uav, self.mode, self.startup_timeout_s, self.wait_subscribers = ns.declare_common(self)
        self.exit_code: int | None = None
        self.drops = ns.DropCounter(self)
        self.heard = self.team is not None and self.team[1] > 1  # the comms node's navs table
        self.sync = ns.StampSync(("tracks", "nav", "navs") if self.heard else ("tracks", "nav"),
                                 max_lead_ns=ns.declare_stamp_lead(self, values["frame_period_s"]))
        self.t_poi = topics.point_of_interest_topic(self.uav)
        self.pub_poi = self.create_publisher(PointStamped, self.t_poi, qos.DATA_QOS)

    def wait_ready(self) -> None:
        """Block until every output topic has the subscribers the graph expects.

        Raises:
            GraphTimeoutError: not matched within the start-up timeout.
        """
        n = self.wait_subscribers.get(self.t_poi, 1)
        ns.wait_for_matches({self.t_poi: (self.pub_poi, n)}, timeout_s=self.startup_timeout_s, node=self)

    def start(self) -> None:
        """Subscribe to the tracks and the navigation state; each synced pair is one decision."""
        self.t_tracks, self.t_nav = ns.subscribe_tracks_and_nav(self, self.drops, self.sync, self.uav, self._advance)
        expected = {self.t_tracks: ("tracker",), self.t_nav: ("world",), topics.CLOCK_TOPIC: ("world",)}
        if self.heard:
            expected[ns.subscribe_heard_navs(self, self.drops, self.sync, self.uav, self._advance)] = ("comms",)
        self.foreign = ns.ForeignPublishers(self, self.drops, expected)

    def _choose(self, f: dict[str, Any], t_s: float) -> Any:
        if self.team is None:
            return self.manager.choose(f["tracks"], f["nav"], t_s)
        return self.team[0].choose(f["tracks"], f.get("navs", [f["nav"]]), t_s)

    def _advance(self) -> None:
        ns.publish_each_frame(self, self.sync, self.pub_poi, lambda f, t_s: check_pointing(self._choose(f, t_s)),
                              (PlannerOutputError,), f"planner {self.policy_name!r}", node_runner.EXIT_BAD_OUTPUT)


def main(args: list[str] | None = None) -> int:
    """Run the ``gimbal_manager`` node until the run ends; returns the process exit code."""
    return node_runner.run_node(GimbalManagerNode, args, name="gimbal_manager")


if __name__ == "__main__":
    raise SystemExit(main())
