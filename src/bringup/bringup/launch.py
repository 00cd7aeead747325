"""The command line of every child process of ``bringup.run_all``, from a validated plan.

Each graph node runs as ``sys.executable -m <pkg>.<node> --ros-args -r __node:=<name> -p ...``
with its parameters from the scenario (:mod:`uav_geoloc_sim.params`) and the subscribers
its publishers wait for before frame 0, computed from the topic table for the consumers this
run has: their node names (:func:`uav_msgs_py.graph.wait_peers`) when the nodes match by name
(:func:`waits_by_name`), else their counts (:func:`uav_msgs_py.graph.wait_counts`).  The
world also gets the consumers whose acknowledgements it waits for (``wait_acks``,
:func:`uav_msgs_py.graph.ack_peers`), the recorder the topics its acknowledgement covers
(``--ack``, :func:`uav_msgs_py.graph.acked_topics`).

A team (a scenario with ``uavs``, or a team policy) starts, per UAV ``<uav>`` of the scenario,
a sensor, tracker, gimbal manager, path planner and TF node in the namespace ``/<uav>``
(``-r __ns:=/<uav>``, child names ``<uav>.<role>``) with their ``team.*`` parameters, and with
two or more UAVs one comms node (:mod:`uav_geoloc_sim.comms_node`) beside the world.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from uav_geoloc_sim.params import planning_parameters, tracker_parameters
from uav_geoloc_sim.scenario import Scenario
from uav_msgs_py import graph
from uav_msgs_py.params import ros_args

#: The graph's nodes: (name, module), in start order.
GRAPH_NODES: tuple[tuple[str, str], ...] = (
    ("path_planner", "uav_planner.path_planner_node"),
    ("gimbal_manager", "uav_planner.gimbal_manager_node"),
    ("tracker", "uav_tracker.tracker_node"),
    ("sensor", "uav_geoloc_sim.sensor_node"),
    ("tf", "uav_geoloc_sim.tf_node"),
    ("world", "uav_geoloc_sim.world_node"),
)
#: The comms node of a team of two or more UAVs (started after the UAVs' nodes, before the world).
COMMS_NODE = ("comms", "uav_geoloc_sim.comms_node")
#: The graph nodes that run once per UAV (in its namespace, in a team).
PER_UAV_NODES: tuple[str, ...] = ("path_planner", "gimbal_manager", "tracker", "sensor", "tf")
#: The class of each graph node (its module's ``Node`` subclass), for a container (:mod:`bringup.container`).
NODE_CLASSES: dict[str, str] = {
    "path_planner": "PathPlannerNode", "gimbal_manager": "GimbalManagerNode", "tracker": "TrackerNode",
    "sensor": "SensorNode", "tf": "TfNode", "comms": "CommsNode", "world": "WorldNode",
}
#: ``--processes``: every node its own process, one process per UAV (the world its own), all in one.
PROCESS_LAYOUTS = ("per-node", "per-uav", "one")
#: The child of ``--processes one``.
CONTAINER = "container"
RECORDER = ("recorder", "bringup.recorder")
#: The live view's bridge (``--foxglove``): started before the graph, like the recorder.
FOXGLOVE = ("foxglove", "bringup.foxglove_bridge")


@dataclass
class Plan:
    """Everything validated: what to start and with which parameters."""

    args: argparse.Namespace
    scenario: Scenario
    domain_id: int | None
    planner_label: str
    tracker_options: dict[str, Any] = field(default_factory=dict)
    #: False for a policy without camera (``none``): the sensor node then publishes no detection.
    uses_camera: bool = True
    nodes: list[tuple[str, list[str]]] = field(default_factory=list)
    #: The child processes (:func:`group_processes` of :attr:`nodes`), in start order.
    processes: list[Process] = field(default_factory=list)
    #: The UAV namespace tokens of the run (the scenario's aircraft in a team, else ``--uav``).
    uavs: list[str] = field(default_factory=list)
    #: Whether the nodes run as a team (``team.*`` parameters): a ``uavs`` section or a team policy.
    team: bool = False
    #: The UAVs whose path planner is the user's (``--no-planner``).
    external_planners: tuple[str, ...] = ()


@dataclass(frozen=True)
class Process:
    """One child process of run_all."""

    name: str
    argv: list[str]
    #: The graph nodes inside a container (:mod:`bringup.container`); empty for a process of its own.
    members: tuple[str, ...] = ()


def waits_by_name() -> bool:
    """Whether the nodes wait for their subscribers by node name (``uav_msgs_py.node_support``
    sets ``WAIT_BY_NAME`` once its ``wait_for_matches`` takes the names of
    :func:`uav_msgs_py.discovery.parse_peer_spec`); else they wait for counts."""
    from uav_msgs_py import node_support

    return bool(getattr(node_support, "WAIT_BY_NAME", False))


def wait_specs(roles: dict[str, graph.Presence], uavs: list[str], *, external_planner: bool = False
               ) -> dict[str, str]:
    """Each publishing node's ``wait_subscribers`` value: the subscribers' node names of the topic
    table (:func:`uav_msgs_py.graph.wait_peers`) when the nodes match by name, their counts
    (:func:`uav_msgs_py.graph.wait_counts`) otherwise.  A planner of your own
    (``external_planner``) has a name we do not know: a topic it subscribes is waited for by count."""
    return team_wait_specs({u: roles for u in uavs}, uavs, uavs if external_planner else ())


def team_wait_specs(roles_of: dict[str, dict[str, graph.Presence]], uavs: list[str],
                    external: Sequence[str] = ()) -> dict[str, str]:
    """:func:`wait_specs` of a team whose UAVs' roles differ (``--no-planner uav1``).

    Args:
        roles_of: each UAV's roles (the global topics' subscribers are the same in every one).
        uavs: the UAV namespace tokens.
        external: the UAVs whose path planner is the user's (waited for by count).

    Returns:
        ``{role: spec}``: one spec per role over every UAV's topics (each node reads its own).
    """
    from uav_msgs_py.discovery import Peers, format_peer_spec
    from uav_msgs_py.node_support import format_wait_spec

    by_name = waits_by_name()
    merged: dict[str, dict[str, Peers]] = {}
    for uav in uavs:
        mine = f"{graph.uav_namespace(uav)}/"
        foreign = graph.node_name(graph.PATH_PLANNER) if uav in external else None
        table: dict[str, dict[str, Any]] = (graph.wait_peers(roles_of[uav], uavs) if by_name
                                            else graph.wait_counts(roles_of[uav], uavs))
        for role, peers in table.items():
            for t, n in peers.items():
                row = graph.lookup(t)
                if row is not None and row.per_uav and not t.startswith(mine):
                    continue  # another UAV's topic: its own roles say
                merged.setdefault(role, {})[t] = (len(n) if foreign in n else n) if by_name else n
    if by_name:
        return {role: format_peer_spec(spec) for role, spec in merged.items()}
    return {role: format_wait_spec(counts) for role, counts in merged.items()}  # type: ignore[arg-type]


def ack_parameters(roles_of: dict[str, dict[str, graph.Presence]], uavs: list[str]) -> dict[str, str]:
    """The world's waits for its peers by name: ``wait_acks``, the consumers of the run that
    acknowledge frames (:func:`uav_msgs_py.graph.ack_peers`), and ``wait_publishers``, the
    publishers of its replies (:func:`uav_msgs_py.graph.publisher_peers`; each UAV's topics
    from that UAV's roles, so a planner of your own on one UAV is waited for by count).

    Args:
        roles_of: each UAV's roles (:func:`uav_msgs_py.graph.run_roles`).
        uavs: the UAV namespace tokens.
    """
    from uav_msgs_py.discovery import Peers, format_peer_spec

    publishers: dict[str, Peers] = {}
    for uav in uavs:
        for t, peers in graph.publisher_peers(graph.WORLD, roles_of[uav], uavs).items():
            row = graph.lookup(t)
            if row is None or not row.per_uav or t.startswith(f"{graph.uav_namespace(uav)}/"):
                publishers[t] = peers
    return {"wait_acks": format_peer_spec(graph.ack_peers(roles_of[uavs[0]], uavs)),
            "wait_publishers": format_peer_spec(publishers)}


def run_roles_of(plan: Plan) -> dict[str, dict[str, graph.Presence]]:
    """Each UAV's roles in the run of ``plan`` (:func:`uav_msgs_py.graph.run_roles`)."""
    a = plan.args
    if not plan.team:
        return {a.uav: graph.run_roles(planner=not a.no_planner, external_planner=bool(a.no_planner),
                                       recorder=a.record is not None, eval_truth=a.dump_npz is not None)}
    n = len(plan.uavs)
    return {u: graph.run_roles(planner=u not in plan.external_planners, external_planner=u in plan.external_planners,
                               recorder=a.record is not None, eval_truth=a.dump_npz is not None, comms=n > 1)
            for u in plan.uavs}


def node_commands(plan: Plan) -> list[tuple[str, list[str]]]:
    """``(name, argv)`` of every child process, in start order (the recorder and the Foxglove bridge first)."""
    a, s = plan.args, plan.scenario
    uavs = plan.uavs or [a.uav]
    out: list[tuple[str, list[str]]] = []
    if a.record is not None:
        meta = [f"scenario={s.name}", f"seed={a.seed}", f"run={a.run}", f"planner={plan.planner_label}",
                f"mode={a.mode}", f"duration_s={s.duration_s:g}"]
        roles = {r: p for per in run_roles_of(plan).values() for r, p in per.items()}
        out.append((RECORDER[0], [sys.executable, "-m", RECORDER[1], "--out", str(a.record)]
                    + [x for u in uavs for x in ("--uav", u)] + [x for m in meta for x in ("--meta", m)]
                    + ["--ack", *graph.acked_topics(roles, uavs)]))
    if getattr(a, "foxglove", None) is not None:
        out.append((FOXGLOVE[0], [sys.executable, "-m", FOXGLOVE[1], "--port", str(a.foxglove)]
                    + [x for u in uavs for x in ("--uav", u)]))
    return out + (_team_commands(plan) if plan.team else _graph_commands(plan))


def _world_parameters(plan: Plan) -> dict[str, Any]:
    a, s = plan.args, plan.scenario
    return {"scenario": str(a.scenario), "seed": int(a.seed), "run": int(a.run), "duration_s": float(s.duration_s),
            "stall_timeout_s": float(a.stall_timeout), "realtime_factor": float(a.realtime_factor)}


def _node_argv(module: str, name: str, params: dict[str, Any], namespace: str | None = None) -> list[str]:
    ns_args = ["-r", f"__ns:={namespace}"] if namespace else []
    return [sys.executable, "-m", module, "--ros-args", "-r", f"__node:={name}", *ns_args, *ros_args(params)]


def _graph_commands(plan: Plan) -> list[tuple[str, list[str]]]:
    """The graph nodes of one UAV (no team)."""
    a, s = plan.args, plan.scenario
    roles = run_roles_of(plan)[a.uav]
    waits = wait_specs(roles, [a.uav], external_planner=a.no_planner)
    common = {"uav": a.uav, "mode": a.mode, "startup_timeout_s": float(a.startup_timeout)}
    run = {"scenario": str(a.scenario), "seed": int(a.seed), "run": int(a.run)}
    per_node: dict[str, dict[str, Any]] = {
        "world": {**_world_parameters(plan), **ack_parameters({a.uav: roles}, [a.uav])},
        "sensor": {**run, "camera_enabled": plan.uses_camera},
        "tf": {},
        "tracker": {**tracker_parameters(s, plan.tracker_options),
                    "markers_every_n": 0 if a.no_markers else max(1, int(round(s.frame_rate_hz)))},
        "gimbal_manager": {"planner": a.planner, **planning_parameters(s)},
        "path_planner": {"planner": a.planner, **planning_parameters(s)},
    }
    out: list[tuple[str, list[str]]] = []
    for name, module in GRAPH_NODES:
        if name == "path_planner" and a.no_planner:
            continue
        params = {**common, **per_node[name], "wait_subscribers": waits.get(name, "")}
        if name != "world":
            params["use_sim_time"] = True
        out.append((name, _node_argv(module, name, params)))
    return out


def member_name(uav: str, role: str, team_size: int) -> str:
    """The child (or container member) name of a UAV's node: ``<uav>.<role>`` in a team of two
    or more, the role alone otherwise."""
    return f"{uav}.{role}" if team_size > 1 else role


def _team_commands(plan: Plan) -> list[tuple[str, list[str]]]:
    """The graph nodes of a team: per UAV in its namespace, the comms node (two or more), the world."""
    from uav_geoloc_sim.components import team_planning_contexts
    from uav_planner.params import team_contexts_value
    from uav_planner.policy import make_aircraft_policy
    from uav_tracker.params import camera_ranges_value

    a, s = plan.args, plan.scenario
    uavs, n = plan.uavs, len(plan.uavs)
    roles_of = run_roles_of(plan)
    waits = team_wait_specs(roles_of, uavs, plan.external_planners)
    common = {"mode": a.mode, "startup_timeout_s": float(a.startup_timeout)}
    run = {"scenario": str(a.scenario), "seed": int(a.seed), "run": int(a.run)}
    ctxs = team_planning_contexts(s)
    contexts = team_contexts_value(ctxs)
    ranges = camera_ranges_value(s.for_uav(k).camera.range_m for k in range(n))  # each tracker's misses by sender
    modules = dict((*GRAPH_NODES, COMMS_NODE))
    out: list[tuple[str, list[str]]] = []
    for k, u in enumerate(uavs):
        sk = s.for_uav(k)
        policy = make_aircraft_policy(a.planner, ctxs, k)
        team = {"team.index": k}
        decide = {"planner": a.planner, **planning_parameters(sk), **team, "team.contexts": contexts}
        per_node: dict[str, dict[str, Any]] = {
            "sensor": {**run, "camera_enabled": policy.uses_camera},
            "tf": {},
            "tracker": {**tracker_parameters(sk, policy.tracker_options), **team, "team.size": n,
                        "team.latency_frames": int(s.comms.latency_frames), "team.camera_ranges_m": ranges,
                        "markers_every_n": 0 if a.no_markers else max(1, int(round(s.frame_rate_hz)))},
            "gimbal_manager": decide,
            "path_planner": decide,
        }
        for role in PER_UAV_NODES:
            if role == "path_planner" and u in plan.external_planners:
                continue
            # the namespace names the UAV (node_support.declare_common): a remap of it moves the node
            params = {**({} if n > 1 else {"uav": u}), **common, **per_node[role],
                      "wait_subscribers": waits.get(role, ""), "use_sim_time": True}
            out.append((member_name(u, role, n), _node_argv(modules[role], role, params,
                                                            graph.uav_namespace(u) if n > 1 else None)))
    if n > 1:
        out.append(("comms", _node_argv(modules["comms"], "comms", {
            **common, **run, "link_down": str(getattr(a, "link_down", "")), "wait_subscribers": waits.get("comms", ""),
            "use_sim_time": True})))
    out.append(("world", _node_argv(modules["world"], "world", {
        "uav": uavs[0], **common, **_world_parameters(plan), **ack_parameters(roles_of, uavs),
        "wait_subscribers": waits.get("world", "")})))
    return out


def group_processes(nodes: list[tuple[str, list[str]]], layout: str, uav: str) -> list[Process]:
    """The child processes of ``--processes layout`` for the per-node commands ``nodes``
    (:func:`node_commands`), in start order.

    ``per-node``: each command as it is.  ``per-uav``: the world its own process (with the comms
    node of a team), each UAV's nodes one container named by its token.  ``one``: every graph node in one container
    (:data:`CONTAINER`).  The recorder and the Foxglove bridge stay processes of their own,
    first.  A container's nodes keep their own ROS arguments and their order.

    Raises:
        ValueError: for a layout not in :data:`PROCESS_LAYOUTS`.
    """
    from bringup.container import Component, component_argv

    if layout not in PROCESS_LAYOUTS:
        raise ValueError(f"unknown process layout {layout!r}; known: {', '.join(PROCESS_LAYOUTS)}")
    if layout == "per-node":
        return [Process(name, argv) for name, argv in nodes]
    modules = dict((*GRAPH_NODES, COMMS_NODE))
    groups: dict[str, list[tuple[str, list[str]]]] = {}
    out: list[Process] = []
    for name, argv in nodes:
        owner, _, role = name.rpartition(".")  # a team's member names are <uav>.<role>
        if role not in modules:
            out.append(Process(name, argv))
        else:
            group = CONTAINER if layout == "one" else ("world" if role in ("world", "comms") else owner or uav)
            groups.setdefault(group, []).append((name, argv))
    for group, members in groups.items():
        if len(members) == 1 and group == "world":
            out.append(Process(*members[0]))
            continue
        comps = [Component(name, f"{modules[name.rpartition('.')[2]]}:{NODE_CLASSES[name.rpartition('.')[2]]}",
                           tuple(argv[3:])) for name, argv in members]
        out.append(Process(group, [sys.executable, "-m", "bringup.container", *component_argv(comps)],
                           tuple(name for name, _ in members)))
    return out
