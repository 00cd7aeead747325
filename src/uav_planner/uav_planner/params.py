"""The decision layer's ROS parameters: the policy name, its :class:`PlanningContext`, its weights.

The gimbal manager and path planner nodes declare :data:`POLICY_SPECS`: ``planner``, the
camera model (``camera.*``), the tracker's noise model (``ekf.*``,
:data:`uav_tracker.params.EKF_SPECS`) and one parameter per platform field of
:class:`~uav_planner.policy.PlanningContext` (from its field metadata).  A planner that has
``weights`` (``method2``'s ``(w1, w2, w3)`` of Eqs. (20), (22)) takes :data:`WEIGHTS` too,
settable while the node runs.  ROS-free.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.pointing import pose_change_threshold_rad
from uav_msgs_py.params import (
    TEAM_INDEX,
    ParameterError,
    ParamSpec,
    ParamValue,
    config_kwargs,
    read_values,
    specs_from_dataclass,
    values_from_config,
)
from uav_planner.policy import (
    AircraftPolicy,
    PlanningContext,
    Policy,
    PolicyError,
    make_aircraft_policy,
    make_policy,
)
from uav_tracker.params import (
    CAMERA_RANGE_M,
    DEFAULT_EKF,
    EKF_SPECS,
    ekf_config_from,
    ekf_parameters,
)

#: The ``paper`` scenario's camera (the default when a node runs on its own).
DEFAULT_CAMERA = CameraModel(fov_rad=math.radians(30.0), width_px=640, height_px=640, range_m=250.0,
                             pixel_sigma_px=2.0)

#: The ``paper`` scenario's planning context (defaults; a test checks them against the scenario).
DEFAULT_CONTEXT = PlanningContext(
    camera=DEFAULT_CAMERA, ekf=DEFAULT_EKF, uav_speed_mps=13.0, altitude_m=100.0, decision_period_s=1.0,
    slew_time_s=2.0, slew_threshold_rad=pose_change_threshold_rad(math.radians(30.0)), frame_period_s=0.1, area_half_width_m=250.0)

#: ``camera.*``: the camera model (CameraModel carries no metadata of its own: it is geometry).
CAMERA_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("camera.fov_rad", "double", DEFAULT_CAMERA.fov_rad, "full field of view", "rad", 0.01, 3.0,
              attr="fov_rad"),
    ParamSpec("camera.width_px", "integer", DEFAULT_CAMERA.width_px, "image width", "px", 1, 16384,
              attr="width_px"),
    ParamSpec("camera.height_px", "integer", DEFAULT_CAMERA.height_px, "image height", "px", 1, 16384,
              attr="height_px"),
    CAMERA_RANGE_M,
    ParamSpec("camera.pixel_sigma_px", "double", DEFAULT_CAMERA.pixel_sigma_px, "1-sigma pixel noise",
              "px", 0.0, 100.0, attr="pixel_sigma_px"),
)

#: The platform fields of the context (one parameter each, same name as the field).
PLATFORM_SPECS: tuple[ParamSpec, ...] = specs_from_dataclass(DEFAULT_CONTEXT, skip=("camera", "ekf"))

#: The policy's name.
PLANNER = ParamSpec("planner", "string", "baseline", "policy: a registered name (baseline, method1, "
                    "method2, holdall, ...) or package.module:Class")

#: A planner's user weights (w1, w2, w3) of Eqs. (20), (22); declared only for a planner that has them.
WEIGHTS = ParamSpec("weights", "double_array", (1.0, 1.0, 1.0), "path planner weights (w1, w2, w3) of "
                    "Eqs. (20), (22), after normalisation (planners with weights: method2)", "", 0.0, 100.0,
                    read_only=False, length=3)

#: Every aircraft's planning parameters in a team (JSON), so each decides as the team's copy.
TEAM_CONTEXTS = ParamSpec("team.contexts", "string", "", "with team.index >= 0: a JSON list, by team index, "
                          "of every aircraft's camera.*, ekf.* and platform values (as this node's own)")

#: What both policy nodes declare (besides the common parameters).
POLICY_SPECS: tuple[ParamSpec, ...] = (PLANNER, *CAMERA_SPECS, *EKF_SPECS, *PLATFORM_SPECS, TEAM_INDEX,
                                       TEAM_CONTEXTS)


def planning_context_from(values: Mapping[str, Any]) -> PlanningContext:
    """The :class:`PlanningContext` of read-back values (keyed by ROS name)."""
    camera = CameraModel(**config_kwargs(CAMERA_SPECS, values))
    return PlanningContext(camera=camera, ekf=ekf_config_from(values), **config_kwargs(PLATFORM_SPECS, values))


def planning_parameters(ctx: PlanningContext) -> dict[str, ParamValue]:
    """``camera.*``, ``ekf.*`` and the platform values of ``ctx`` (what a launcher passes with ``-p``)."""
    return {**values_from_config(CAMERA_SPECS, ctx.camera), **ekf_parameters(ctx.ekf),
            **values_from_config(PLATFORM_SPECS, ctx)}


def policy_from(values: Mapping[str, Any]) -> Policy:
    """The policy that read-back :data:`POLICY_SPECS` values name, on their context.

    Raises:
        ParameterError: for an unknown planner or one that cannot be loaded.
    """
    try:
        return make_policy(values[PLANNER.name], planning_context_from(values))
    except PolicyError as exc:
        raise ParameterError(f"parameter {PLANNER.name!r}: {exc}") from None


def team_policy_from(values: Mapping[str, Any]) -> tuple[AircraftPolicy, int] | None:
    """The aircraft policy of a team's UAV (:func:`~uav_planner.policy.make_aircraft_policy` on every
    aircraft's context of ``team.contexts``) and the team's size, or None for a one-UAV graph
    (``team.index`` -1).

    Raises:
        ParameterError: for contexts that do not parse, an index outside them or an unknown planner.
    """
    index = int(values[TEAM_INDEX.name])
    if index < 0:
        return None
    try:
        raw = json.loads(values[TEAM_CONTEXTS.name])
        ctxs = [planning_context_from({**values, **read_values(POLICY_SPECS, d)}) for d in raw]
    except (ValueError, TypeError) as exc:
        raise ParameterError(f"parameter {TEAM_CONTEXTS.name!r}: {exc}") from None
    if not 0 <= index < len(ctxs):
        raise ParameterError(f"parameter {TEAM_INDEX.name!r}: {index} is outside the {len(ctxs)} team contexts")
    try:
        return make_aircraft_policy(values[PLANNER.name], ctxs, index), len(ctxs)
    except PolicyError as exc:
        raise ParameterError(f"parameter {PLANNER.name!r}: {exc}") from None


def team_contexts_value(ctxs: Sequence[PlanningContext]) -> str:
    """The ``team.contexts`` value of every aircraft's context (what a launcher passes)."""
    return json.dumps([planning_parameters(c) for c in ctxs], separators=(",", ":"))


def weights_spec(planner: Any) -> ParamSpec | None:
    """:data:`WEIGHTS` with the planner's own weights as default, or None for a planner without any."""
    w = getattr(planner, "weights", None)
    return None if w is None else dataclasses.replace(WEIGHTS, default=tuple(float(x) for x in w))
