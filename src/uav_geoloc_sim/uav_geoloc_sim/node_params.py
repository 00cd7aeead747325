"""ROS parameters of the graph's nodes, from a scenario (what run_all passes with ``-p``).

The tracker and the planner packages never read a scenario file (the package graph is
``uav_msgs_py <- uav_tracker <- uav_planner <- uav_geoloc_sim``): their noise model and planning
context travel as ROS parameters, built here from the same functions the in-process pipeline
uses (:func:`uav_geoloc_sim.components.ekf_config`, :func:`~uav_geoloc_sim.components.planning_context`),
so the graph and the pipeline configure identical filters and policies.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from uav_geoloc_sim.components import ekf_config, planning_context
from uav_geoloc_sim.scenario import Scenario

ParamValue = bool | int | float | str | Sequence[float] | Sequence[str]


def ekf_parameters(s: Scenario, tracker_options: Mapping[str, Any] | None = None) -> dict[str, ParamValue]:
    """The ``ekf.*`` parameters of the tracker (and of the planners' context).

    ``tracker_options`` are a policy's (:attr:`uav_planner.policy.Policy.tracker_options`),
    applied as in :func:`uav_geoloc_sim.components.make_track_bank`; an option that is off
    travels as -1.
    """
    c = dataclasses.replace(ekf_config(s), **dict(tracker_options or {}))
    off = -1.0
    return {
        "ekf.maneuver_nis_gate": off if c.maneuver_nis_gate is None else float(c.maneuver_nis_gate),
        "ekf.maneuver_velocity_sigma_mps": float(c.maneuver_velocity_sigma_mps),
        "ekf.area_half_width_m": off if c.area_half_width_m is None else float(c.area_half_width_m),
        "ekf.unseen_velocity_decay_s": off if c.unseen_velocity_decay_s is None else float(c.unseen_velocity_decay_s),
        "ekf.unseen_decay_after_s": float(c.unseen_decay_after_s),
        "ekf.q_velocity": float(c.q_velocity),
        "ekf.q_range": float(c.q_range),
        "ekf.gps_sigma_ned_m": [float(v) for v in c.gps_sigma_ned_m],
        "ekf.attitude_sigma_rad": [float(v) for v in c.attitude_sigma_rad],
        "ekf.los_sigma_rad": float(c.los_sigma_rad),
        "ekf.floor_sigma_m": float(c.floor_sigma_m),
        "ekf.gps_bias_sigma_ned_m": [float(v) for v in (c.gps_bias_sigma_ned_m or (0.0, 0.0, 0.0))],
        "ekf.gps_bias_tau_s": off if c.gps_bias_tau_s is None else float(c.gps_bias_tau_s),
    }


def planning_parameters(s: Scenario) -> dict[str, ParamValue]:
    """The parameters of a :class:`uav_planner.policy.PlanningContext` (manager and planner nodes):
    ``camera.*``, ``ekf.*`` and one double per other field (``None``: -1.0)."""
    ctx = planning_context(s)
    cam = ctx.camera
    out: dict[str, ParamValue] = {
        "camera.fov_rad": float(cam.fov_rad),
        "camera.width_px": int(cam.width_px),
        "camera.height_px": int(cam.height_px),
        "camera.range_m": float(cam.range_m),
        "camera.pixel_sigma_px": float(cam.pixel_sigma_px),
    }
    for f in dataclasses.fields(ctx):
        if f.name not in ("camera", "ekf"):
            value = getattr(ctx, f.name)
            out[f.name] = -1.0 if value is None else float(value)
    out.update(ekf_parameters(s))
    return out


def format_value(v: ParamValue) -> str:
    """A value as ``-p name:=VALUE`` must spell it so that rcl parses the intended type:
    floats always with a ``.`` or exponent and 17 significant digits (round trip exact)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"parameter value {v!r} is not finite")
        r = repr(v)
        if "." not in r and "e" not in r and "inf" not in r:
            r += ".0"
        elif "e" in r and "." not in r.split("e")[0]:
            mant, exp = r.split("e")
            r = f"{mant}.0e{exp}"
        return r
    if isinstance(v, str):
        return _quote(v)
    items: list[Any] = list(v)
    if items and all(isinstance(x, str) for x in items):
        return "[" + ",".join(_quote(str(x), always=True) for x in items) + "]"
    return "[" + ",".join(format_value(float(x)) for x in items) + "]"


def _quote(v: str, always: bool = False) -> str:
    """A YAML single-quoted scalar unless the bare text already reads back as this string."""
    if not always:
        try:
            if yaml.safe_load(v) == v and v.strip() == v and "," not in v:
                return v
        except yaml.YAMLError:
            pass
    return "'" + v.replace("'", "''") + "'"


def ros_args(params: Mapping[str, Any]) -> list[str]:
    """``['-p', 'name:=value', ...]`` for ``--ros-args`` (values by :func:`format_value`)."""
    out: list[str] = []
    for name, value in params.items():
        out += ["-p", f"{name}:={format_value(value)}"]
    return out
