"""The simulator's ROS parameters (world and sensor nodes), the scenario -> ``-p`` mapping of the
other nodes, and the README's parameter table of the whole graph.

The tracker and the planner packages never read a scenario file (the package graph is
``uav_msgs_py <- uav_tracker <- uav_planner <- uav_geoloc_sim``): their noise model and planning
context travel as ROS parameters, built here from the same functions the in-process pipeline
uses (:func:`uav_geoloc_sim.components.ekf_config`, :func:`~uav_geoloc_sim.components.planning_context`)
and the same specs the nodes declare, so the graph and the pipeline configure identical filters
and policies.

    python -m uav_geoloc_sim.params      # prints the markdown parameter table of every node
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from uav_geoloc_sim.components import ekf_config, planning_context
from uav_geoloc_sim.scenario import MAX_DURATION_S, Scenario, ScenarioError, load_scenario
from uav_msgs_py.params import (
    COMMON_SPECS,
    ParameterError,
    ParamSpec,
    ParamValue,
    read_values,
    render_table,
)
from uav_msgs_py.stepping import DEFAULT_ACK_WINDOW
from uav_planner.params import POLICY_SPECS, WEIGHTS
from uav_planner.params import planning_parameters as _planning_parameters
from uav_tracker.params import CAMERA_RANGE_M, TRACKER_SPECS
from uav_tracker.params import ekf_parameters as _ekf_parameters

#: What names one run: the scenario and the random streams (world and sensor nodes).
RUN_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario", "string", "paper", "scenario name (paper, ideal) or YAML path"),
    ParamSpec("seed", "integer", 1, "scenario seed of the random streams (32-bit)", "", 0, 2**32 - 1),
    ParamSpec("run", "integer", 0, "run index (Monte Carlo stream)", "", 0, 1_000_000),
)

#: How long a lockstep reply may take before the run stops (settable while the world runs).
STALL_TIMEOUT_S = ParamSpec("stall_timeout_s", "double", 10.0, "lockstep: wall time to wait for a reply "
                            "before the run stops with a stall error", "s", 0.001, 86400.0, read_only=False)

#: The world node's own parameters (besides the run and the common ones).
WORLD_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("duration_s", "double", 0.0, "run length (0: the scenario's)", "s", 0.0, MAX_DURATION_S),
    STALL_TIMEOUT_S,
    ParamSpec("realtime_factor", "double", 1.0, "realtime mode: sim seconds per wall second", "", 0.001, 1.0e4),
    ParamSpec("wait_publishers", "string", "", "start-up: comma-separated '/topic=node' (or '/topic=count') "
              "pairs, the publishers of the replies the world waits for before frame 0 (default: 1 each)"),
    # flow control (uav_msgs_py.stepping.AckGate): the consumers outside the lockstep loop
    ParamSpec("wait_acks", "string", "", "lockstep: comma-separated '/ack/topic=node' pairs, the consumers "
              "that acknowledge frames; frame k is published once each acknowledged frame k - ack_window "
              "(default: none)"),
    ParamSpec("ack_window", "integer", DEFAULT_ACK_WINDOW, "lockstep: how many frames an acknowledging "
              "consumer may be behind (kept below the queues' depth of 50 frames)", "frames", 1, 40),
)

#: The sensor node's own parameters: ``camera_enabled`` false is a policy that never uses the
#: camera (``none``, ``none-holdall``: :attr:`uav_planner.policy.Policy.uses_camera`).
SENSOR_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("camera_enabled", "bool", True, "publish the detections the camera makes (false: every frame "
              "publishes none, as a policy without camera)"),
)

#: The comms node's own parameter: a fault schedule of radio outages.
COMMS_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("link_down", "string", "", "radio outages, comma-separated '<uav>:<start_s>-<end_s>' (sim time): "
              "that UAV neither sends nor hears (uav_geoloc_sim.comms.parse_outages)"),
)

#: Every node of the graph and its parameters, as the README's table lists them.
NODE_PARAMETERS: dict[str, tuple[ParamSpec, ...]] = {
    "world": (*COMMON_SPECS, *RUN_SPECS, *WORLD_SPECS),
    "sensor": (*COMMON_SPECS, *RUN_SPECS, *SENSOR_SPECS),
    "tracker": (*COMMON_SPECS, *TRACKER_SPECS),
    "gimbal_manager": (*COMMON_SPECS, *POLICY_SPECS),
    "path_planner": (*COMMON_SPECS, *POLICY_SPECS, WEIGHTS),
    "comms": (*COMMON_SPECS, *RUN_SPECS, *COMMS_SPECS),
}


def load_run(values: Mapping[str, Any]) -> tuple[Scenario, int, int]:
    """``(scenario, seed, run)`` of read-back :data:`RUN_SPECS` values, the scenario loaded.

    Raises:
        ParameterError: for a scenario that does not load (the message says why).
    """
    try:
        scenario = load_scenario(values["scenario"])
    except ScenarioError as exc:
        raise ParameterError(f"parameter 'scenario': {exc}") from None
    return scenario, int(values["seed"]), int(values["run"])


def ekf_parameters(s: Scenario, tracker_options: Mapping[str, Any] | None = None) -> dict[str, ParamValue]:
    """The ``ekf.*`` parameters of the tracker node for a scenario.

    ``tracker_options`` are a policy's (:attr:`uav_planner.policy.Policy.tracker_options`),
    applied as in :func:`uav_geoloc_sim.components.make_track_bank`; an option that is off
    travels as -1.
    """
    return _ekf_parameters(ekf_config(s), tracker_options)


def tracker_parameters(s: Scenario, tracker_options: Mapping[str, Any] | None = None) -> dict[str, ParamValue]:
    """The scenario's parameters of the tracker node: :func:`ekf_parameters` and ``camera.range_m``."""
    return {**ekf_parameters(s, tracker_options), CAMERA_RANGE_M.name: s.camera.range_m}


def planning_parameters(s: Scenario) -> dict[str, ParamValue]:
    """The ``camera.*``, ``ekf.*`` and platform parameters of the manager and planner nodes."""
    return _planning_parameters(planning_context(s))


def check_node_parameters(s: Scenario) -> None:
    """Check that every node accepts the parameters a scenario gives it.

    Args:
        s: a scenario whose own values are already checked.

    Raises:
        ScenarioError: naming the scenario and the node parameter that its values put out of the
            parameter's range (e.g. a derived line-of-sight noise).
    """
    nodes = {"tracker": (TRACKER_SPECS, tracker_parameters(s)), "gimbal_manager": (POLICY_SPECS, planning_parameters(s))}
    for node, (specs, values) in nodes.items():
        try:
            read_values(specs, values)
        except ParameterError as exc:
            raise ScenarioError(f"scenario {s.name!r} gives the {node} node a value it refuses: {exc}") from None


def parameter_table(nodes: Mapping[str, Sequence[ParamSpec]] | None = None) -> str:
    """The README's markdown parameter table of :data:`NODE_PARAMETERS` (or of ``nodes``)."""
    return render_table(NODE_PARAMETERS if nodes is None else nodes)


def main() -> int:
    """Print the parameter table."""
    print(parameter_table(), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
