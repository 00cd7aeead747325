"""Parameter specs (uav_msgs_py.params and each package's params.py), settable parameters on
running nodes, the README table, track start-up, and the rule that no node imports another."""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_support import leased_context

from uav_msgs_py import params
from uav_msgs_py.geometry.states import NavState

ROOT = Path(__file__).resolve().parent.parent


def _all_specs() -> list[params.ParamSpec]:
    from uav_geoloc_sim.params import NODE_PARAMETERS

    return list(dict.fromkeys(s for specs in NODE_PARAMETERS.values() for s in specs))


# ============================================================================================
# Specs, ROS-free
# ============================================================================================


def test_every_config_field_is_a_parameter() -> None:
    from uav_planner.params import CAMERA_SPECS, PLATFORM_SPECS
    from uav_planner.policy import PlanningContext
    from uav_tracker.ekf_config import EkfConfig
    from uav_tracker.params import EKF_SPECS

    assert [s.attr for s in EKF_SPECS] == [f.name for f in dataclasses.fields(EkfConfig)]
    assert all(s.name == "ekf." + s.attr for s in EKF_SPECS)
    assert [s.attr for s in PLATFORM_SPECS] == [f.name for f in dataclasses.fields(PlanningContext)][2:]
    assert {s.attr for s in CAMERA_SPECS} == {"fov_rad", "width_px", "height_px", "range_m", "pixel_sigma_px"}


def test_the_defaults_are_the_paper_scenario() -> None:
    from uav_geoloc_sim.components import ekf_config, planning_context
    from uav_geoloc_sim.scenario import load_scenario
    from uav_planner.params import DEFAULT_CONTEXT
    from uav_tracker.params import DEFAULT_EKF

    s = load_scenario("paper")
    assert ekf_config(s) == DEFAULT_EKF
    assert planning_context(s) == DEFAULT_CONTEXT


@pytest.mark.parametrize("scenario", ["paper", "ideal"])
@pytest.mark.parametrize("planner", ["baseline", "holdall"])
def test_the_scenario_mapping_reads_back_to_the_same_config(scenario: str, planner: str) -> None:
    """values_from_config and read_values are inverses (what run_all passes, what a node reads)."""
    from uav_geoloc_sim.components import ekf_config, planning_context
    from uav_geoloc_sim.params import ekf_parameters, planning_parameters
    from uav_geoloc_sim.scenario import load_scenario
    from uav_planner.params import POLICY_SPECS, planning_context_from
    from uav_planner.policy import make_policy
    from uav_tracker.params import EKF_SPECS, ekf_config_from

    s = load_scenario(scenario)
    options = make_policy(planner, planning_context(s)).tracker_options
    ekf = ekf_config_from(params.read_values(EKF_SPECS, ekf_parameters(s, options)))
    assert ekf == dataclasses.replace(ekf_config(s), **options)
    ctx = planning_context_from(params.read_values(POLICY_SPECS, planning_parameters(s)))
    assert ctx == planning_context(s)


def test_ranges_are_real_and_hold_the_defaults() -> None:
    for s in _all_specs():
        assert s.description, s.name
        if s.kind in ("integer", "double", "double_array"):
            assert s.lo is not None and s.hi is not None
            assert s.hi not in (2**31 - 1, 2**63 - 1) and abs(s.hi) < 1e10 and s.lo > -1e10, s.name
        s.from_ros(s.to_ros(s.default))  # raises if a default is out of its own range


def test_only_the_run_time_safe_parameters_are_settable() -> None:
    assert {s.name for s in _all_specs() if not s.read_only} == {"markers_every_n", "stall_timeout_s", "weights"}


@pytest.mark.parametrize(("spec", "value", "error"), [
    (params.ParamSpec("x", "double", 1.0, "x", "m", 0.0, 2.0), 3.0, "not a finite number in \\[0, 2\\]"),
    (params.ParamSpec("x", "double", 1.0, "x", "m", 0.0, 2.0), float("nan"), "finite"),
    (params.ParamSpec("x", "integer", 1, "x", "", 0, 5), 6, "in \\[0, 5\\]"),
    (params.ParamSpec("x", "double_array", (1.0, 1.0), "x", "", 0.0, 2.0, length=2), [1.0], "expected 2 values"),
    (params.ParamSpec("x", "double_array", (1.0, 1.0), "x", "", 0.0, 2.0, length=2), [1.0, -1.0], "in \\[0, 2\\]"),
    (params.ParamSpec("x", "string", "a", "x", choices=("a", "b")), "c", "not one of a, b"),
    (params.ParamSpec("x", "double", None, "x", "s", 1.0, 2.0, optional=True), 0.5, "in \\[1, 2\\]"),
])
def test_a_spec_refuses_what_it_cannot_use(spec: params.ParamSpec, value: Any, error: str) -> None:
    with pytest.raises(params.ParameterError, match=error):
        spec.from_ros(value)


def test_an_optional_parameter_is_off_when_negative() -> None:
    s = params.ParamSpec("x", "double", None, "x", "s", 0.0, 10.0, optional=True)
    assert s.to_ros(None) == params.OFF and s.from_ros(-1.0) is None and s.from_ros(-0.5) is None
    assert s.from_ros(3.0) == 3.0 and s.ros_lo == params.OFF


@pytest.mark.parametrize("kwargs", [
    {"kind": "double", "default": 1.0},                                     # no range
    {"kind": "double", "default": 1.0, "lo": 0.0, "hi": float("inf")},      # a placeholder range
    {"kind": "double", "default": 3.0, "lo": 0.0, "hi": 2.0},               # default out of range
    {"kind": "double_array", "default": (1.0,), "lo": 0.0, "hi": 2.0},      # no length
    {"kind": "float", "default": 1.0, "lo": 0.0, "hi": 2.0},                # unknown kind
])
def test_a_bad_spec_is_refused(kwargs: dict[str, Any]) -> None:
    with pytest.raises((ValueError, params.ParameterError)):
        params.ParamSpec("x", description="x", **kwargs)


def test_a_field_without_metadata_is_named() -> None:
    @dataclasses.dataclass(frozen=True)
    class Cfg:
        a: float = dataclasses.field(default=1.0, metadata=params.ros_param("a", "a", "m", 0.0, 2.0))
        b: float = 2.0

    with pytest.raises(TypeError, match="Cfg.b has no ROS parameter metadata"):
        params.specs_from_dataclass(Cfg())
    (spec,) = params.specs_from_dataclass(Cfg(), prefix="g.", skip=("b",))
    assert (spec.name, spec.attr, spec.kind, spec.unit) == ("g.a", "a", "double", "m")


# ============================================================================================
# The README table
# ============================================================================================


def test_the_parameter_table_is_deterministic_and_lists_every_parameter() -> None:
    from uav_geoloc_sim.params import NODE_PARAMETERS, parameter_table

    text = parameter_table()
    assert text == parameter_table()
    lines = text.splitlines()
    assert lines[0] == "| node | name | type | default | range | unit | settable | description |"
    names = {n for specs in NODE_PARAMETERS.values() for n in (s.name for s in specs)}
    assert {re.search(r"`([^`]+)`", ln).group(1) for ln in lines[2:]} == names  # type: ignore[union-attr]
    assert "| all | `uav` |" in text
    assert re.search(r"\| world \| `stall_timeout_s` \| double \| 10 \| \[0.001, 86400\] \| s \| yes \|", text)
    assert "| tracker, gimbal_manager, path_planner | `ekf.maneuver_nis_gate` | double | -1 (off) |" in text


# ============================================================================================
# No node imports another; track start-up in one place
# ============================================================================================


def test_no_node_module_imports_another() -> None:
    nodes = sorted((ROOT / "src").glob("*/*/*_node.py"))
    assert len(nodes) >= 5
    names = {p.stem for p in nodes}
    for p in nodes:
        imported = set(re.findall(r"^\s*(?:from|import)\s+[\w.]*?(\w+_node)\b", p.read_text(), re.M))
        assert not imported & names, f"{p.name} imports {imported & names}"


def test_track_start_up_is_one_function_for_scalar_and_per_target_sigmas() -> None:
    from uav_geoloc_sim.components import Cues, ekf_config, make_track_bank
    from uav_geoloc_sim.scenario import load_scenario
    from uav_tracker.tracks import bank_from_cues

    s = load_scenario("paper")
    rng = np.random.default_rng(4)
    cues = Cues(np.arange(3), rng.normal(size=(3, 2)) * 100, rng.normal(size=(3, 2)), 20.0, 2.0)
    nav0 = NavState(0.0, np.array([0.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.0, 0.0, 0.0)
    ref = make_track_bank(s, cues, nav0)
    focal = s.camera.model().focal_px
    same = bank_from_cues(cues.ids, cues.p_ne_m, cues.v_ne_mps, np.full(3, 20.0), np.full(3, 2.0), nav0,
                          ekf_config(s), focal)
    assert np.array_equal(same.x, ref.x) and np.array_equal(same.P, ref.P)
    mixed = bank_from_cues(cues.ids, cues.p_ne_m, cues.v_ne_mps, [20.0, 10.0, 20.0], 2.0, nav0, ekf_config(s), focal)
    assert np.allclose(mixed.x, ref.x, rtol=0, atol=1e-12)
    assert np.allclose(mixed.P[[0, 2]], ref.P[[0, 2]], rtol=0, atol=1e-12)
    assert mixed.P[1, 0, 0] == pytest.approx(100.0)


# ============================================================================================
# Settable parameters on running nodes (a private Context each)
# ============================================================================================

@pytest.fixture
def ctx() -> Iterator[rclpy.Context]:
    with leased_context() as context:  # a leased domain: no other test's or run_all's graph on it
        yield context


def _set(node: Node, name: str, value: Any) -> bool:
    (result,) = node.set_parameters([Parameter(name, value=value)])
    return bool(result.successful)


def test_markers_every_n_changes_on_a_running_tracker(ctx: rclpy.Context) -> None:
    from uav_tracker.params import DEFAULT_EKF
    from uav_tracker.tracker_node import TrackerNode

    node = TrackerNode(context=ctx)
    try:
        assert node.markers_every_n == 10
        assert _set(node, "markers_every_n", 3)
        assert node.markers_every_n == 3 and node.get_parameter("markers_every_n").value == 3
        assert not _set(node, "markers_every_n", -1)  # out of range: refused, unchanged
        assert node.markers_every_n == 3
        assert not _set(node, "ekf.q_velocity", 0.2)  # read-only
        assert node.cfg.q_velocity == pytest.approx(DEFAULT_EKF.q_velocity)
    finally:
        node.destroy_node()


def test_a_team_tracker_node_takes_the_negative_information(ctx: rclpy.Context) -> None:
    """A team's tracker applies it (the refusal of earlier releases is gone), each aircraft's frames
    at its camera range (``team.camera_ranges_m``; a bad value is refused by name)."""
    from uav_msgs_py.params import ParameterError
    from uav_tracker.tracker_node import TrackerNode

    params = [Parameter("team.index", value=0), Parameter("team.size", value=2),
              Parameter("ekf.negative_info_p_detect", value=0.1), Parameter("team.camera_ranges_m", value="[250, 300.5]")]
    node = TrackerNode(context=ctx, parameter_overrides=params)
    try:
        assert node.cfg.negative_info_p_detect == pytest.approx(0.1)
        assert node.get_parameter("ekf.negative_info_p_detect").value == pytest.approx(0.1)
        assert node.camera_ranges_m == (250.0, 300.5)
    finally:
        node.destroy_node()
    for bad in ("[250]", '[250, "x"]', "[250, 0.5]", "{", "[250, true]"):  # wrong length, type, range, JSON
        with pytest.raises(ParameterError, match="team.camera_ranges_m"):
            TrackerNode(context=ctx, parameter_overrides=[*params[:3], Parameter("team.camera_ranges_m", value=bad)])


def test_the_tracker_nodes_camera_model_is_the_scenarios(ctx: rclpy.Context) -> None:
    import dataclasses

    from uav_geoloc_sim.params import tracker_parameters
    from uav_geoloc_sim.scenario import load_scenario
    from uav_msgs_py.wire.layouts import PinholeParams
    from uav_tracker.tracker_node import TrackerNode

    s = load_scenario("paper")
    cam = dataclasses.replace(s.camera, range_m=180.0).model()  # not the default: it travels
    node = TrackerNode(context=ctx, parameter_overrides=[Parameter("camera.range_m", value=cam.range_m)])
    try:
        info = PinholeParams(cam.width_px, cam.height_px, cam.focal_px, cam.width_px / 2, cam.height_px / 2, "c")
        assert node._camera_model(info) == dataclasses.replace(cam, pixel_sigma_px=0.0)
    finally:
        node.destroy_node()
    assert tracker_parameters(s)["camera.range_m"] == s.camera.range_m


def test_stall_timeout_changes_on_a_running_world(ctx: rclpy.Context) -> None:
    from uav_geoloc_sim.world_node import WorldNode

    node = WorldNode(context=ctx)
    try:
        assert _set(node, "stall_timeout_s", 0.5)
        assert node.stall_timeout_s == 0.5
        assert not _set(node, "realtime_factor", 2.0)  # read-only
        assert not _set(node, "stall_timeout_s", 0.0)  # below its range
        assert node.stall_timeout_s == 0.5
    finally:
        node.destroy_node()


def test_a_planners_weights_change_while_it_runs(ctx: rclpy.Context) -> None:
    from uav_planner.path_planner_node import PathPlannerNode

    node = PathPlannerNode(context=ctx, parameter_overrides=[Parameter("planner", value="method2"),
                                                             Parameter("weights", value=[1.0, 2.0, 3.0])])
    try:
        assert node.planner.weights == (1.0, 2.0, 3.0)
        assert _set(node, "weights", [0.5, 0.0, 1.0])
        assert node.planner.weights == (0.5, 0.0, 1.0)
        assert not _set(node, "weights", [1.0, 1.0])  # wrong length: refused by the spec
        assert node.planner.weights == (0.5, 0.0, 1.0)
    finally:
        node.destroy_node()


def test_a_planner_without_weights_has_no_weights_parameter(ctx: rclpy.Context) -> None:
    from uav_planner.path_planner_node import PathPlannerNode

    node = PathPlannerNode(context=ctx)
    try:
        assert not node.has_parameter("weights")
    finally:
        node.destroy_node()
