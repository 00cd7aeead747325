"""The command line of every child process of ``bringup.run_all``, from a validated plan.

Each graph node runs as ``sys.executable -m <pkg>.<node> --ros-args -r __node:=<name> -p ...``
with its parameters from the scenario (:mod:`uav_geoloc_sim.params`) and the subscribers
its publishers wait for before frame 0, computed from the topic table for the consumers this
run has: their node names (:func:`uav_msgs_py.graph.wait_peers`) when the nodes match by name
(:func:`waits_by_name`), else their counts (:func:`uav_msgs_py.graph.wait_counts`).  The
world also gets the consumers whose acknowledgements it waits for (``wait_acks``,
:func:`uav_msgs_py.graph.ack_peers`), the recorder the topics its acknowledgement covers
(``--ack``, :func:`uav_msgs_py.graph.acked_topics`).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from typing import Any

from uav_geoloc_sim.params import ekf_parameters, planning_parameters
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
#: The class of each graph node (its module's ``Node`` subclass), for a container (:mod:`bringup.container`).
NODE_CLASSES: dict[str, str] = {
    "path_planner": "PathPlannerNode", "gimbal_manager": "GimbalManagerNode", "tracker": "TrackerNode",
    "sensor": "SensorNode", "tf": "TfNode", "world": "WorldNode",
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
    from uav_msgs_py.discovery import Peers, format_peer_spec
    from uav_msgs_py.node_support import format_wait_spec

    if waits_by_name():
        foreign = graph.node_name(graph.PATH_PLANNER) if external_planner else None
        out: dict[str, str] = {}
        for role, peers in graph.wait_peers(roles, uavs).items():
            spec: dict[str, Peers] = {t: (len(n) if foreign in n else n) for t, n in peers.items()}
            out[role] = format_peer_spec(spec)
        return out
    return {role: format_wait_spec(counts) for role, counts in graph.wait_counts(roles, uavs).items()}


def ack_parameters(roles: dict[str, graph.Presence], uav: str) -> dict[str, str]:
    """The world's waits for its peers by name: ``wait_acks``, the consumers of the run that
    acknowledge frames (:func:`uav_msgs_py.graph.ack_peers`), and ``wait_publishers``, the
    publishers of its replies (:func:`uav_msgs_py.graph.publisher_peers`)."""
    from uav_msgs_py.discovery import format_peer_spec

    return {"wait_acks": format_peer_spec(graph.ack_peers(roles, [uav])),
            "wait_publishers": format_peer_spec(graph.publisher_peers(graph.WORLD, roles, [uav]))}


def node_commands(plan: Plan) -> list[tuple[str, list[str]]]:
    """``(name, argv)`` of every child process, in start order (the recorder and the Foxglove bridge first)."""
    a, s = plan.args, plan.scenario
    roles = graph.run_roles(planner=not a.no_planner, external_planner=a.no_planner,
                            recorder=a.record is not None, eval_truth=a.dump_npz is not None)
    waits = wait_specs(roles, [a.uav], external_planner=a.no_planner)
    common = {"uav": a.uav, "mode": a.mode, "startup_timeout_s": float(a.startup_timeout)}
    run = {"scenario": str(a.scenario), "seed": int(a.seed), "run": int(a.run)}
    per_node: dict[str, dict[str, Any]] = {
        "world": {**run, "duration_s": float(s.duration_s), "stall_timeout_s": float(a.stall_timeout),
                  "realtime_factor": float(a.realtime_factor), **ack_parameters(roles, a.uav)},
        "sensor": {**run, "camera_enabled": plan.uses_camera},
        "tf": {},
        "tracker": {**ekf_parameters(s, plan.tracker_options),
                    "markers_every_n": 0 if a.no_markers else max(1, int(round(s.frame_rate_hz)))},
        "gimbal_manager": {"planner": a.planner, **planning_parameters(s)},
        "path_planner": {"planner": a.planner, **planning_parameters(s)},
    }
    out: list[tuple[str, list[str]]] = []
    if a.record is not None:
        meta = [f"scenario={s.name}", f"seed={a.seed}", f"run={a.run}", f"planner={plan.planner_label}",
                f"mode={a.mode}", f"duration_s={s.duration_s:g}"]
        out.append((RECORDER[0], [sys.executable, "-m", RECORDER[1], "--out", str(a.record), "--uav", a.uav]
                    + [x for m in meta for x in ("--meta", m)] + ["--ack", *graph.acked_topics(roles, [a.uav])]))
    if getattr(a, "foxglove", None) is not None:
        out.append((FOXGLOVE[0], [sys.executable, "-m", FOXGLOVE[1], "--port", str(a.foxglove), "--uav", a.uav]))
    for name, module in GRAPH_NODES:
        if name == "path_planner" and a.no_planner:
            continue
        params = {**common, **per_node[name], "wait_subscribers": waits.get(name, "")}
        if name != "world":
            params["use_sim_time"] = True
        out.append((name, [sys.executable, "-m", module, "--ros-args", "-r", f"__node:={name}",
                           *ros_args(params)]))
    return out


def group_processes(nodes: list[tuple[str, list[str]]], layout: str, uav: str) -> list[Process]:
    """The child processes of ``--processes layout`` for the per-node commands ``nodes``
    (:func:`node_commands`), in start order.

    ``per-node``: each command as it is.  ``per-uav``: the world its own process, the UAV's
    nodes one container named by its token.  ``one``: every graph node in one container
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
    modules = dict(GRAPH_NODES)
    groups: dict[str, list[tuple[str, list[str]]]] = {}
    out: list[Process] = []
    for name, argv in nodes:
        if name not in modules:
            out.append(Process(name, argv))
        else:
            group = CONTAINER if layout == "one" else ("world" if name == "world" else uav)
            groups.setdefault(group, []).append((name, argv))
    for group, members in groups.items():
        if len(members) == 1 and group == "world":
            out.append(Process(*members[0]))
            continue
        comps = [Component(name, f"{modules[name]}:{NODE_CLASSES[name]}", tuple(argv[3:])) for name, argv in members]
        out.append(Process(group, [sys.executable, "-m", "bringup.container", *component_argv(comps)],
                           tuple(name for name, _ in members)))
    return out
