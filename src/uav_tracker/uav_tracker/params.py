"""The tracker's ROS parameters: the filter's noise model (``ekf.*``) and the tracker node's options.

The ``ekf.*`` specs come from :class:`~uav_tracker.ekf_config.EkfConfig`'s field metadata; the
gimbal manager and path planner declare the same specs (their predicted covariances use the
same model).  ROS-free: :func:`uav_msgs_py.node_support.declare_specs` declares them.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import Any

from uav_msgs_py.params import (
    TEAM_INDEX,
    TEAM_SIZE,
    ParameterError,
    ParamSpec,
    ParamValue,
    config_kwargs,
    specs_from_dataclass,
    values_from_config,
)
from uav_tracker.consider import gauss_markov_steady_sigma
from uav_tracker.ekf_config import EkfConfig, turn_velocity_density
from uav_tracker.measurement import camera_los_sigma_rad

#: The ``paper`` scenario's noise model: the defaults when a node runs on its own (a test
#: checks them against ``uav_geoloc_sim.components.ekf_config(load_scenario("paper"))``).
DEFAULT_EKF = EkfConfig(
    q_velocity=0.1 + turn_velocity_density(5.0, 90.0, 30.0),
    q_range=1.0,
    gps_sigma_ned_m=(0.21, 0.21, 0.40),
    attitude_sigma_rad=(math.radians(1.0), math.radians(1.0), math.radians(2.0)),
    los_sigma_rad=camera_los_sigma_rad(2.0, 320.0 / math.tan(math.radians(15.0)), math.radians(0.5)),
    floor_sigma_m=0.1,
    gps_bias_sigma_ned_m=(gauss_markov_steady_sigma(0.21, 1.0, 1100.0),
                          gauss_markov_steady_sigma(0.21, 1.0, 1100.0), gauss_markov_steady_sigma(0.40, 1.0, 1100.0)),
    gps_bias_tau_s=1100.0,
)

#: ``ekf.*``: one parameter per :class:`EkfConfig` field.
EKF_SPECS: tuple[ParamSpec, ...] = specs_from_dataclass(DEFAULT_EKF, prefix="ekf.")

#: How often the tracker node publishes its markers (settable while it runs).
MARKERS_EVERY_N = ParamSpec("markers_every_n", "integer", 10, "publish /<uav>/markers every n frames "
                            "(0: never)", "frames", 0, 10000, read_only=False)

#: How many frames late the team's link may deliver a measurement (the tracker's history).
TEAM_LATENCY_FRAMES = ParamSpec("team.latency_frames", "integer", 0, "frames the team's link delays a "
                                "measurement (the history a late one may roll the tracker back over)",
                                "frames", 0, 100000)

#: The camera's detection range (the CameraInfo does not carry it): the tracker's footprint of the
#: negative information (``ekf.negative_info_p_detect``); the planner nodes declare the same spec.
CAMERA_RANGE_M = ParamSpec("camera.range_m", "double", 250.0, "largest slant range of a detection",
                           "m", 1.0, 1.0e5, attr="range_m")

#: Every aircraft's camera range in a team (JSON): the footprint of each aircraft's frames' misses.
TEAM_CAMERA_RANGES_M = ParamSpec("team.camera_ranges_m", "string", "", "with team.index >= 0: a JSON list, by "
                                 "team index, of every aircraft's camera range in m (the footprint of its "
                                 "frames' misses, ekf.negative_info_p_detect); empty: each as camera.range_m")

#: The tracker node's own parameters (besides the common ones).
TRACKER_SPECS: tuple[ParamSpec, ...] = (*EKF_SPECS, CAMERA_RANGE_M, MARKERS_EVERY_N, TEAM_INDEX, TEAM_SIZE,
                                        TEAM_LATENCY_FRAMES, TEAM_CAMERA_RANGES_M)


def camera_ranges_from(value: str, team_size: int) -> tuple[float, ...] | None:
    """The ``team.camera_ranges_m`` value -> every aircraft's camera range (None when empty).

    Args:
        value: the parameter's value.
        team_size: the team's size (``team.size``).

    Returns:
        The ranges by team index, m, or None.

    Raises:
        ParameterError: naming the parameter, for a value that is not a JSON list of
            ``team_size`` numbers in ``camera.range_m``'s range.
    """
    if not value:
        return None
    name, lo, hi = TEAM_CAMERA_RANGES_M.name, CAMERA_RANGE_M.lo, CAMERA_RANGE_M.hi
    assert lo is not None and hi is not None
    try:
        raw = json.loads(value)
    except ValueError as exc:
        raise ParameterError(f"parameter {name!r}: not JSON: {exc}") from None
    if (not isinstance(raw, list) or len(raw) != team_size
            or not all(isinstance(r, (int, float)) and not isinstance(r, bool) and lo <= r <= hi for r in raw)):
        raise ParameterError(f"parameter {name!r}: must be a list of {team_size} ranges in [{lo:g}, {hi:g}] m, "
                             f"got {value[:60]!r}")
    return tuple(float(r) for r in raw)


def camera_ranges_value(ranges_m: Any) -> str:
    """The ``team.camera_ranges_m`` value of every aircraft's camera range (what a launcher passes)."""
    return json.dumps([float(r) for r in ranges_m], separators=(",", ":"))


def ekf_config_from(values: Mapping[str, Any]) -> EkfConfig:
    """The :class:`EkfConfig` of read-back ``ekf.*`` values (keyed by ROS name)."""
    return EkfConfig(**config_kwargs(EKF_SPECS, values))


def ekf_parameters(cfg: EkfConfig, tracker_options: Mapping[str, Any] | None = None) -> dict[str, ParamValue]:
    """The ``ekf.*`` values of ``cfg`` with a policy's ``tracker_options`` (EkfConfig fields) applied."""
    return values_from_config(EKF_SPECS, dataclasses.replace(cfg, **dict(tracker_options or {})))
