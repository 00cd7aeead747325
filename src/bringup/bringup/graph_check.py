"""Opening a run's DDS domain: rclpy, run_all's evaluation, and a watch for another graph on it.

Without ``--domain-id`` a free domain is allocated through a lock file (:mod:`bringup.domains`);
either way the domain is watched for :data:`GRAPH_CHECK_S` for the nodes or the published topics
of another graph (a viewer only subscribes: it is not one), before anything of ours starts.
"""

from __future__ import annotations

import contextlib
from typing import Any

from bringup import domains
from bringup.evaluation import Evaluation
from bringup.launch import GRAPH_NODES, Plan
from uav_msgs_py import graph, topics

#: Highest usable ROS_DOMAIN_ID (DESIGN.md: 233 and above fail).
MAX_DOMAIN_ID = domains.MAX_DOMAIN_ID


#: Wall seconds run_all watches a domain for another graph's nodes before it starts its own (node
#: names arrive through discovery, which can take seconds).
GRAPH_CHECK_S = 4.0


#: Domains tried when the allocated one turns out to hold another graph.
DOMAIN_ATTEMPTS = 5


def graph_node_names(plan: Plan) -> list[str]:
    """The node names of this run's graph (another graph on the domain would have them too)."""
    names = [name for name, _ in GRAPH_NODES if not (plan.args.no_planner and name == "path_planner")]
    if len(plan.uavs) > 1:
        names.append(graph.node_name(graph.COMMS))
    return [*names, graph.node_name(graph.RECORDER), graph.node_name(graph.EVALUATION)]


def graph_topics_published(plan: Plan) -> list[str]:
    """The topics whose publisher means another graph: ``/clock``, the world's simulation time.

    Only the clock: a node that publishes a data topic before the run (a test's injector, a
    replayed bag, your own planner) is not a graph, and the nodes refuse its messages by stamp,
    bounds and duplicate rules (:mod:`uav_msgs_py.stepping`, :mod:`uav_msgs_py.plausibility`).
    """
    del plan  # the same for every run
    return [topics.CLOCK_TOPIC]


class DomainBusyError(RuntimeError):
    """Another graph's nodes are on the domain: the message is run_all's one line."""


def open_domain(plan: Plan) -> tuple[Any, Evaluation, domains.DomainLease | None]:
    """Init rclpy on the run's domain, build the evaluation (subscribed from here on) and watch
    the domain for another graph's nodes; without ``--domain-id``, allocate a free domain and
    move on to another one when the allocated one is busy.

    Returns:
        ``(context, evaluation, lease or None)``; ``plan.domain_id`` is set.

    Raises:
        DomainBusyError: when ``--domain-id`` names a domain with another graph on it (or no
            allocated domain was free of one).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from uav_msgs_py.discovery import wait_for_foreign_nodes

    args, busy = plan.args, set[int]()
    for _ in range(DOMAIN_ATTEMPTS):
        lease = None
        if args.domain_id is None:
            try:
                lease = domains.allocate(1, MAX_DOMAIN_ID, exclude=busy)
            except domains.NoFreeDomainError as exc:
                raise DomainBusyError(str(exc)) from None
            plan.domain_id = lease.domain_id
        else:
            plan.domain_id = args.domain_id
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=plan.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        evaluation = Evaluation(plan.scenario, args.uav, context, record=args.dump_npz is not None, uavs=plan.uavs)
        found = wait_for_foreign_nodes(evaluation.node, graph_node_names(plan), GRAPH_CHECK_S,
                                       topics=graph_topics_published(plan))
        if not found:
            return context, evaluation, lease
        evaluation.close()
        with contextlib.suppress(Exception):
            rclpy.shutdown(context=context)
        if lease is None:
            raise DomainBusyError(f"ROS_DOMAIN_ID={plan.domain_id} already has a graph on it ("
                             f"{', '.join(found)}): another run_all? pick another --domain-id")
        lease.release()
        busy.add(plan.domain_id)
    raise DomainBusyError(f"every allocated ROS_DOMAIN_ID ({', '.join(map(str, sorted(busy)))}) had another graph on it")
