"""ROS parameters of the graph's nodes from a scenario (what run_all passes with ``-p``).

A thin caller kept for its importers: the mapping is :mod:`uav_geoloc_sim.params` (from the
specs the nodes declare), the command-line spelling :mod:`uav_msgs_py.params`.
"""

from __future__ import annotations

from uav_geoloc_sim.params import ekf_parameters, planning_parameters
from uav_msgs_py.params import ParamValue, format_value, ros_args

__all__ = ["ParamValue", "ekf_parameters", "format_value", "planning_parameters", "ros_args"]
