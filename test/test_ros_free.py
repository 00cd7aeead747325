"""The cores and the ROS-free parts of uav_msgs_py import no rclpy and no message package.

DESIGN.md's rule: cores import neither rclpy nor message packages.  Besides
``uav_msgs_py.geometry``, the shared pieces the cores use are ROS-free by design: the topic table,
the parameter specs, the stepping rule, the plausibility bounds and the wire readers.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

ROS_FREE = [
    "uav_msgs_py.geometry", "uav_msgs_py.graph", "uav_msgs_py.params", "uav_msgs_py.stepping",
    "uav_msgs_py.plausibility", "uav_msgs_py.wire.readers", "uav_msgs_py.wire.cloud", "uav_msgs_py.wire.values",
    "uav_tracker.ekf", "uav_tracker.consider", "uav_tracker.fusion", "uav_tracker.params",
    "uav_planner.policy", "uav_planner.dwg_mpc", "uav_planner.team_gimbal", "uav_planner.holdall",
    "uav_planner.params", "uav_geoloc_sim.pipeline", "uav_geoloc_sim.experiment", "uav_geoloc_sim.scoring",
    "uav_geoloc_sim.oracle", "uav_geoloc_sim.tf_tree", "uav_geoloc_sim.params",
]


@pytest.mark.parametrize("module", ROS_FREE)
def test_module_imports_no_ros(module: str) -> None:
    code = (f"import sys, {module}\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy' or m.split('.')[0].endswith('_msgs')"
            " or m.split('.')[0] in ('rosgraph_msgs', 'builtin_interfaces', 'rcl_interfaces'))\n"
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"{module} imports ROS: {out.stdout.strip()}"
