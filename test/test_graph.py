"""The node graph: the lockstep protocol, the nodes one by one, and run_all end to end.

* Node tests: a private rclpy Context per test (own DDS domain id), the node under test and a
  helper node on one executor, bounded spinning; children and contexts always torn down.
* Whole-graph tests start ``python -m bringup.run_all`` (every node its own process, and for
  the lockstep check also one process per UAV and all in one) in their own domain, with bounded waits; the process group is killed in teardown whatever happens.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import pytest
import rclpy
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2

from uav_msgs_py import node_runner, qos, topics
from uav_msgs_py import node_support as ns
from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth
from uav_msgs_py.wire.readers import cues_from_msg, stamp_ns, time_from_msg, tracks_from_msg
from uav_msgs_py.wire.writers import (
    camera_info_to_msg,
    cues_to_msg,
    detections_to_msg,
    gimbal_to_msg,
    nav_to_msg,
    point_to_msg,
    targets_to_msg,
)

ROOT = Path(__file__).resolve().parent.parent
_leases: list[Any] = []


def _domain() -> int:
    """A DDS domain id of its own for each test: held through a lock file for the session
    (:mod:`bringup.domains`), so that no other test process of this machine gets it."""
    from bringup import domains

    lease = domains.allocate(1, domains.MAX_DOMAIN_ID)
    _leases.append(lease)
    return lease.domain_id


# ============================================================================================
# Pure helpers: stamp matching, cues, parameters
# ============================================================================================


def test_stamp_sync_pairs_by_stamp_in_any_order() -> None:
    s = ns.StampSync(("a", "b"))
    s.put("b", 200, "b2")
    s.put("a", 100, "a1")
    assert s.pop_ready() == []
    s.put("a", 200, "a2")
    assert s.pop_ready() == [(200, {"a": "a2", "b": "b2"})]
    s.put("b", 100, "b1")  # older than the last frame handed out: stale
    assert s.pop_ready() == []
    s.put("a", 300, "a3")
    s.put("b", 300, "b3")
    s.put("a", 400, "a4")
    s.put("b", 400, "b4")
    assert s.pop_next() == (300, {"a": "a3", "b": "b3"})
    assert s.pop_next() == (400, {"a": "a4", "b": "b4"})
    assert s.pop_next() is None


def test_cues_round_trip_and_refuse_nan() -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    rng = np.random.default_rng(3)
    p, v = rng.normal(size=(4, 2)) * 100, rng.normal(size=(4, 2))
    msg = deserialize_message(serialize_message(cues_to_msg(np.arange(4), p, v, 20.0, 2.0)), PointCloud2)
    c = cues_from_msg(msg)
    assert np.array_equal(c.ids, np.arange(4)) and np.array_equal(c.p_ne_m, p) and np.array_equal(c.v_ne_mps, v)
    assert np.array_equal(c.sigma_p_m, np.full(4, 20.0)) and np.array_equal(c.sigma_v_mps, np.full(4, 2.0))
    p[1, 0] = np.nan
    with pytest.raises(MalformedMessageError, match="cues"):
        cues_to_msg(np.arange(4), p, v, 20.0, 2.0)


@pytest.mark.parametrize(("value", "text"), [
    (1.0, "1.0"), (1e-6, "1.0e-06"), (2, "2"), (True, "true"), ("paper", "paper"), ("1", "'1'"),
    ("pkg.mod:Class", "pkg.mod:Class"), ([0.5, 1.0], "[0.5,1.0]"), (["/a=1"], "['/a=1']"),
])
def test_parameter_values_keep_their_type_on_the_command_line(value: Any, text: str) -> None:
    from uav_msgs_py.params import format_value

    assert format_value(value) == text


def test_node_parameters_equal_the_pipelines_configuration() -> None:
    """What run_all passes rebuilds exactly the pipeline's EkfConfig and PlanningContext."""
    from uav_geoloc_sim.components import ekf_config, planning_context
    from uav_geoloc_sim.params import planning_parameters
    from uav_geoloc_sim.scenario import load_scenario
    from uav_planner.gimbal_manager_node import declare_planning_context

    s = load_scenario("paper")
    with _context() as ctx:
        params = [Parameter(k, value=list(v) if isinstance(v, (list, tuple)) else v)
                  for k, v in planning_parameters(s).items()]
        node = Node("ctx_test", context=ctx, parameter_overrides=params)
        try:
            ctx_graph = declare_planning_context(node)
        finally:
            node.destroy_node()
    assert ctx_graph == planning_context(s)
    assert ctx_graph.ekf == ekf_config(s)


def test_a_policys_tracker_options_reach_the_tracker_node() -> None:
    import dataclasses

    from uav_geoloc_sim.components import ekf_config, planning_context
    from uav_geoloc_sim.params import ekf_parameters
    from uav_geoloc_sim.scenario import load_scenario
    from uav_planner.policy import make_policy
    from uav_tracker.tracker_node import declare_ekf_config

    s = load_scenario("paper")
    options = make_policy("holdall", planning_context(s)).tracker_options
    assert options
    with _context() as ctx:
        params = [Parameter(k, value=list(v) if isinstance(v, (list, tuple)) else v)
                  for k, v in ekf_parameters(s, options).items()]
        node = Node("ekf_options_test", context=ctx, parameter_overrides=params)
        try:
            cfg = declare_ekf_config(node)
        finally:
            node.destroy_node()
    assert cfg == dataclasses.replace(ekf_config(s), **options)


# ============================================================================================
# Nodes in process, each test on its own context and domain
# ============================================================================================


class _Ctx:
    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=_domain())

    def __enter__(self) -> rclpy.Context:
        return self.ctx

    def __exit__(self, *exc: Any) -> None:
        rclpy.try_shutdown(context=self.ctx)


def _context() -> _Ctx:
    return _Ctx()


def _spin_until(executor: Any, cond: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        executor.spin_once(timeout_sec=0.02)
    return cond()


@pytest.fixture
def graph_ctx() -> Iterator[tuple[rclpy.Context, Any, list[Node]]]:
    """A private context, an executor on it, and a list of nodes destroyed in teardown."""
    with _context() as ctx:
        ex = node_runner.make_executor(ctx)
        nodes: list[Node] = []
        try:
            yield ctx, ex, nodes
        finally:
            for n in nodes:
                n.destroy_node()
            ex.shutdown()


@pytest.mark.parametrize(("cls", "params", "error"), [
    ("uav_geoloc_sim.world_node:WorldNode", {"seed": -1}, InvalidParameterValueException),
    ("uav_geoloc_sim.world_node:WorldNode", {"mode": "fast"}, ns.ParameterError),
    ("uav_geoloc_sim.world_node:WorldNode", {"scenario": "no_such_scenario"}, ns.ParameterError),
    ("uav_geoloc_sim.world_node:WorldNode", {"stall_timeout_s": 0.0}, InvalidParameterValueException),
    ("uav_geoloc_sim.sensor_node:SensorNode", {"uav": "bad/name"}, ns.ParameterError),
    ("uav_tracker.tracker_node:TrackerNode", {"ekf.gps_sigma_ned_m": [0.1, 0.1]}, ns.ParameterError),
    ("uav_tracker.tracker_node:TrackerNode", {"ekf.q_velocity": -1.0}, InvalidParameterValueException),
    ("uav_planner.gimbal_manager_node:GimbalManagerNode", {"planner": "nope"}, ns.ParameterError),
    ("uav_planner.path_planner_node:PathPlannerNode", {"camera.width_px": 0}, InvalidParameterValueException),
])
def test_bad_parameters_are_refused(graph_ctx: Any, cls: str, params: dict[str, Any], error: type) -> None:
    import importlib

    ctx, _, _ = graph_ctx
    mod, _, name = cls.partition(":")
    node_cls = getattr(importlib.import_module(mod), name)
    with pytest.raises(error):
        node_cls(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_every_parameter_has_a_description(graph_ctx: Any) -> None:
    from uav_geoloc_sim.sensor_node import SensorNode
    from uav_geoloc_sim.world_node import WorldNode
    from uav_planner.gimbal_manager_node import GimbalManagerNode
    from uav_planner.path_planner_node import PathPlannerNode
    from uav_tracker.tracker_node import TrackerNode

    ctx, _, nodes = graph_ctx
    for cls in (WorldNode, SensorNode, TrackerNode, GimbalManagerNode, PathPlannerNode):
        node = cls(context=ctx)
        nodes.append(node)
        names = [n for n in node._parameters if n != "use_sim_time"]
        for name, desc in zip(names, node.describe_parameters(names)):
            assert desc.description, f"{cls.__name__}.{name} has no description"
            if node.get_parameter(name).type_ == Parameter.Type.DOUBLE:
                assert desc.floating_point_range, f"{cls.__name__}.{name} has no range"
            if node.get_parameter(name).type_ == Parameter.Type.INTEGER:
                assert desc.integer_range, f"{cls.__name__}.{name} has no range"


def test_world_stall_names_the_missing_topic(graph_ctx: Any, capsys: pytest.CaptureFixture[str]) -> None:
    """Frame 0's point of interest arrives, its goal never does: the world stops naming /uav0/goal.

    The stall timeout is long until the world holds frame 0's point of interest (however slow
    the machine), then short: the stall can only be the goal's.  Before the aircraft's first reply
    the limit is at least the start-up timeout."""
    from uav_geoloc_sim.world_node import WorldNode

    ctx, ex, nodes = graph_ctx
    world = WorldNode(context=ctx, parameter_overrides=[
        Parameter("stall_timeout_s", value=600.0), Parameter("duration_s", value=1.0),
        Parameter("wait_subscribers", value=f"{topics.WORLD_TARGETS_TOPIC}=0,/uav0/truth=0,/uav0/nav=0")])
    helper = Node("helper", context=ctx)
    nodes += [world, helper]
    pub_poi = helper.create_publisher(PointStamped, topics.point_of_interest_topic(), qos.DATA_QOS)
    helper.create_publisher(PointStamped, topics.goal_topic(), qos.DATA_QOS)

    def on_nav(msg: Odometry) -> None:  # answer every frame with a point of interest only
        pub_poi.publish(point_to_msg(np.zeros(3), time_from_msg(msg.header.stamp)))

    sub = helper.create_subscription(Odometry, topics.nav_topic(), on_nav, qos.DATA_QOS)
    ex.add_node(world)
    ex.add_node(helper)
    pub_nav = world.crafts[0].endpoints["pub_nav"]
    ns.wait_for_matches({"nav": (pub_nav, 1), "poi": (pub_poi, 1)}, {"nav": (sub, 1)}, timeout_s=60.0)
    world.wait_ready()
    world.set_parameters([Parameter("stall_timeout_s", value=0.3)])
    assert world.stall_limit_s() == world.startup_timeout_s  # no reply yet: frame 0 is start-up
    world.set_parameters([Parameter("stall_timeout_s", value=600.0)])
    world.start()
    assert _spin_until(ex, lambda: world.replies.has(world.expect_ns, "poi"), 60.0)
    world.set_parameters([Parameter("stall_timeout_s", value=0.3)])
    assert world.stall_limit_s() == 0.3  # a reply came: the stall timeout alone
    assert _spin_until(ex, lambda: world.exit_code is not None, 60.0)
    assert world.exit_code == node_runner.EXIT_STALL
    err = capsys.readouterr().err
    assert "stall at frame 0" in err and "/uav0/goal (nothing received yet)" in err
    assert "point_of_interest" not in err.split("within")[1]


def _truth(t: float, yaw: float = 0.3) -> NavState:
    return NavState(t, np.array([10.0 * t, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.05, 0.0, yaw)


def test_sensor_waits_for_the_previous_point_of_interest(graph_ctx: Any) -> None:
    """Frame 1 is observed only after the point of interest stamped 0, whatever the order."""
    from uav_geoloc_sim.sensor_node import SensorNode

    ctx, ex, nodes = graph_ctx
    sensor = SensorNode(context=ctx)
    helper = Node("helper", context=ctx)
    nodes += [sensor, helper]
    got: list[int] = []
    helper.create_subscription(JointState, topics.gimbal_joint_states_topic(),
                               lambda m: got.append(stamp_ns(m.header.stamp)), qos.DATA_QOS)
    helper.create_subscription(PointCloud2, topics.detections_topic(), lambda m: None, qos.DATA_QOS)
    pub_truth = helper.create_publisher(Odometry, topics.truth_topic(), qos.DATA_QOS)
    pub_targets = helper.create_publisher(PointCloud2, topics.WORLD_TARGETS_TOPIC, qos.DATA_QOS)
    pub_poi = helper.create_publisher(PointStamped, topics.point_of_interest_topic(), qos.DATA_QOS)
    ex.add_node(sensor)
    ex.add_node(helper)
    sensor.wait_ready()
    sensor.start()
    ns.wait_for_matches({"truth": (pub_truth, 1), "targets": (pub_targets, 1), "poi": (pub_poi, 1)},
                        timeout_s=60.0)
    targets = TargetTruth(0.0, np.arange(2), np.array([[30.0, 0.0], [0.0, 40.0]]), np.zeros((2, 2)))
    for t in (0.0, 0.1):
        pub_targets.publish(targets_to_msg(TargetTruth(t, targets.ids, targets.p_ne_m, targets.v_ne_mps)))
        pub_truth.publish(nav_to_msg(_truth(t), child_frame_id="uav0/base_link"))
    assert _spin_until(ex, lambda: got == [0], 60.0)
    # frame 1's inputs are in the sensor (it decides on their arrival), and still held
    assert _spin_until(ex, lambda: all(sensor.frames.has(100_000_000, k) for k in ("truth", "targets")), 60.0)
    assert got == [0], "frame 1 must wait for the point of interest of frame 0"
    pub_poi.publish(point_to_msg(np.array([30.0, 0.0, 0.0]), 0.0))
    assert _spin_until(ex, lambda: got == [0, 100_000_000], 60.0)


def test_tracker_drops_a_malformed_frame_and_never_filters_it(graph_ctx: Any) -> None:
    from uav_tracker.tracker_node import TrackerNode

    ctx, ex, nodes = graph_ctx
    tracker = TrackerNode(context=ctx, parameter_overrides=[Parameter("markers_every_n", value=0)])
    helper = Node("helper", context=ctx)
    nodes += [tracker, helper]
    tracks: list[Any] = []
    helper.create_subscription(PointCloud2, topics.tracks_topic(), lambda m: tracks.append(tracks_from_msg(m)),
                               qos.DATA_QOS)
    pubs = {
        "info": helper.create_publisher(CameraInfo, topics.camera_info_topic(), qos.LATCHED_QOS),
        "cues": helper.create_publisher(PointCloud2, topics.WORLD_CUES_TOPIC, qos.LATCHED_QOS),
        "nav": helper.create_publisher(Odometry, topics.nav_topic(), qos.DATA_QOS),
        "joint": helper.create_publisher(JointState, topics.gimbal_joint_states_topic(), qos.DATA_QOS),
        "det": helper.create_publisher(PointCloud2, topics.detections_topic(), qos.DATA_QOS),
    }
    ex.add_node(tracker)
    ex.add_node(helper)
    tracker.wait_ready()
    tracker.start()
    ns.wait_for_matches({k: (p, 1) for k, p in pubs.items()}, timeout_s=60.0)
    f = 320.0 / math.tan(math.radians(15.0))
    pubs["info"].publish(camera_info_to_msg(width_px=640, height_px=640, focal_px=f, frame_id="uav0/camera_optical"))
    pubs["cues"].publish(cues_to_msg([0, 1], [[30.0, 0.0], [0.0, 40.0]], np.zeros((2, 2)), 20.0, 2.0))

    def frame(t: float, eps: np.ndarray) -> None:
        pubs["nav"].publish(nav_to_msg(_truth(t), child_frame_id="uav0/base_link"))
        pubs["joint"].publish(gimbal_to_msg(GimbalState(t, 0.0, 1.2, True)))
        det = detections_to_msg(Detections(t, np.array([0]), np.zeros((1, 2))), frame_id="uav0/camera_optical",
                                   cx_px=320.0, cy_px=320.0)
        raw = np.frombuffer(bytes(det.data), dtype="<i4").copy()
        raw[1:].view("<f8")[:] = eps  # poke the pixel values (NaN cannot be built through the API)
        det.data = raw.tobytes()
        pubs["det"].publish(det)

    frame(0.0, np.array([np.nan, 320.0]))
    assert _spin_until(ex, lambda: tracker.drops.total > 0, 60.0)
    assert tracker.drops.counts[topics.detections_topic()] == 1
    assert tracker.bank is None and tracks == []
    frame(0.1, np.array([320.0, 320.0]))
    assert _spin_until(ex, lambda: len(tracks) == 1, 60.0)
    assert tracks[0].t_s == pytest.approx(0.1) and np.isfinite(tracks[0].x).all()


# ============================================================================================
# The whole graph through run_all (every node its own process)
# ============================================================================================


def _env(domain: int | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    paths = [str(ROOT), str(ROOT / "src" / "bringup")]  # bench, examples and bringup without an install
    env["PYTHONPATH"] = os.pathsep.join(paths + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    return env


class _Proc:
    """A child process in its own session whose stderr is collected line by line; killed (its
    whole process tree) on exit."""

    def __init__(self, argv: list[str], env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, start_new_session=True)
        self.err: list[str] = []
        self._out: list[str] = []
        self._threads = [threading.Thread(target=self._read, args=(stream, sink), daemon=True)
                         for stream, sink in ((self.proc.stderr, self.err), (self.proc.stdout, self._out))]
        for t in self._threads:
            t.start()

    @staticmethod
    def _read(stream: Any, sink: list[str]) -> None:
        for line in stream:
            sink.append(line)

    def wait(self, timeout_s: float) -> int:
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise
        for t in self._threads:
            t.join(timeout=2.0)
        return self.proc.returncode

    @property
    def out(self) -> str:
        return "".join(self._out)

    def wait_for(self, text: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.proc.poll() is None:
            if any(text in line for line in self.err):
                return True
            time.sleep(0.05)
        return any(text in line for line in self.err)

    def kill(self) -> None:
        try:
            tree = psutil.Process(self.proc.pid).children(recursive=True)
        except psutil.Error:
            tree = []
        for p in [*tree]:
            with contextlib.suppress(psutil.Error):
                p.kill()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=5.0)

    @property
    def stderr(self) -> str:
        return "".join(self.err)


@pytest.fixture
def procs() -> Iterator[list[_Proc]]:
    started: list[_Proc] = []
    try:
        yield started
    finally:
        for p in started:
            p.kill()


def _run_all(procs: list[_Proc], *args: str, domain: int | None = None) -> _Proc:
    """run_all in ``domain``; None: run_all allocates one itself (a lock file, and a domain where
    another graph runs is skipped: no collision with a concurrent suite)."""
    pick = [] if domain is None else ["--domain-id", str(domain)]
    p = _Proc([sys.executable, "-m", "bringup.run_all", *pick, *args], _env())
    procs.append(p)
    return p


def _planners() -> list[str]:
    from uav_planner.policy import policy_names

    # holdall also checks that the policy's tracker options reach the tracker node (among them the
    # tracker's negative information: its camera model from the CameraInfo and camera.range_m, and its
    # particle estimate: its ekf.particle_estimate_* and turn model), none that a policy without camera
    # reaches the sensor node (camera_enabled), holdall-v2+belief-loiter that a path planner reading the
    # manager's belief steps its own copy of the manager, holdall-v4 the tracker without the particle estimate
    return [p for p in ("method1", "method2", "holdall", "none", "holdall-v2+belief-loiter", "holdall-v4")
            if p in policy_names()]


def _layouts() -> list[tuple[str, str]]:
    """``(planner, --processes)``: every planner as separate processes; holdall also one process
    per UAV and all in one process (bringup.container).  (test_graph_team.py runs the team in
    all three layouts; each graph start costs seconds of ``make test``.)"""
    planners = _planners()
    return [(p, "per-node") for p in planners] + [("holdall", layout) for layout in ("per-uav", "one")
                                                  if "holdall" in planners]


@pytest.mark.parametrize(("planner", "processes"), _layouts())
def test_lockstep_graph_equals_the_in_process_pipeline(procs: list[_Proc], tmp_path: Path, planner: str,
                                                       processes: str) -> None:
    """20 s of paper, seed 1: the same estimates as run_pipeline, frame by frame (1e-9), in
    each process layout (``baseline``: the recorded run below)."""
    from uav_geoloc_sim.pipeline import run_pipeline
    from uav_geoloc_sim.scenario import load_scenario

    summary, npz = tmp_path / "summary.json", tmp_path / "frames.npz"
    p = _run_all(procs, "--scenario", "paper", "--seed", "1", "--planner", planner, "--duration", "20",
                 "--summary-json", str(summary), "--dump-npz", str(npz), "--processes", processes)
    assert p.wait(120.0) == 0, p.stderr
    _assert_equals_the_pipeline(p, summary, npz, run_pipeline(load_scenario("paper"), 1, planner, duration_s=20.0,
                                                              record=True))


def _assert_equals_the_pipeline(p: _Proc, summary: Path, npz: Path, ref: Any) -> None:
    """The run's summary and frames (``--summary-json``, ``--dump-npz``) against ``run_pipeline``'s ``ref``."""
    assert ref.history is not None
    got = json.loads(summary.read_text())
    want = ref.to_json_dict()
    assert set(got) == set(want) | {"drops"}
    assert got["drops"] == {}, "a clean run drops nothing"
    assert got["frames"] == want["frames"] == 200
    for g, w in zip(got["per_target"], want["per_target"]):
        assert g["id"] == w["id"] and g["frames_detected"] == w["frames_detected"]
        for k in ("mean_abs_error_north_m", "mean_abs_error_east_m", "rmse_m"):
            assert g[k] == pytest.approx(w[k], abs=1e-6)
    frames = np.load(npz)
    np.testing.assert_allclose(frames["x_est"], ref.history.x_est, rtol=0, atol=1e-9)
    np.testing.assert_allclose(frames["P_diag"], ref.history.P_diag, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(frames["detected"], ref.history.detected)
    np.testing.assert_allclose(frames["uav_ned_m"], ref.history.uav_ned_m, rtol=0, atol=1e-9)
    assert "scenario paper, seed 1" in p.out


def test_the_bag_of_a_lockstep_run_holds_every_topic_once_per_frame(procs: list[_Proc], tmp_path: Path) -> None:
    """20 s of paper, seed 1, ``baseline``, recorded: one message per frame on every per-frame
    topic, and the same estimates as run_pipeline, frame by frame (1e-9), in the bag and in the
    run's summary and frames (the lockstep test's checks for ``baseline``: one graph run for both)."""
    from uav_geoloc_sim import bag
    from uav_geoloc_sim.pipeline import run_pipeline
    from uav_geoloc_sim.scenario import load_scenario
    from uav_msgs_py.graph import topic_names

    out, summary, npz = tmp_path / "bag", tmp_path / "summary.json", tmp_path / "frames.npz"
    p = _run_all(procs, "--scenario", "paper", "--seed", "1", "--planner", "baseline", "--duration", "20",
                 "--record", str(out), "--summary-json", str(summary), "--dump-npz", str(npz))
    assert p.wait(120.0) == 0, p.stderr
    assert bag.is_closed(out)
    counts = bag.topic_counts(out)
    once = {"/world/cues", "/tf_static", "/uav0/camera/camera_info"}
    per_frame = [t for t, row in topic_names(["uav0"]) if row.per_frame]
    assert set(per_frame) <= set(counts)
    # /clock: one tick per frame, plus the start-up tick at t = 0 when the recorder already listens
    clock_stamps = [t_ns for _, _, t_ns, _ in bag.iter_raw(out, ["/clock"])]
    assert len(set(clock_stamps)) == 200 and counts["/clock"] in (200, 201)
    per_frame.remove("/clock")
    assert {t: counts[t] for t in per_frame} == {t: 200 for t in per_frame}
    assert all(counts[t] == 1 for t in once)
    run = bag.read_run(out)  # rosbags only
    ref = run_pipeline(load_scenario("paper"), 1, "baseline", duration_s=20.0, record=True)
    assert ref.history is not None
    np.testing.assert_allclose(run.x_est, ref.history.x_est, rtol=0, atol=1e-9)
    _assert_equals_the_pipeline(p, summary, npz, ref)


def test_killing_the_tracker_stops_the_run_naming_it(procs: list[_Proc], tmp_path: Path) -> None:
    from uav_geoloc_sim import bag

    out = tmp_path / "bag"
    # no stall can end this run in time: only the tracker's death is noticed (no wall-clock limit)
    p = _run_all(procs, "--duration", "600", "--planner", "baseline", "--record", str(out),
                 "--stall-timeout", "3600")
    assert p.wait_for("graph matched, stepping", 120.0), p.stderr
    tracker = [c for c in psutil.Process(p.proc.pid).children()
               if "uav_tracker.tracker_node" in " ".join(c.cmdline())]
    assert len(tracker) == 1
    tracker[0].kill()
    rc = p.wait(120.0)
    assert rc != 0
    assert "node 'tracker'" in p.stderr and "SIGKILL" in p.stderr
    assert bag.is_closed(out), "the recorder must close the bag when a node dies"
    assert bag.topic_counts(out)["/world/targets"] > 0


def test_a_planner_node_of_your_own_drives_the_uav(procs: list[_Proc], tmp_path: Path) -> None:
    """``--no-planner`` and examples/circle_planner_node.py: the run completes, the UAV circles."""
    d = _domain()
    planner = _Proc([sys.executable, str(ROOT / "examples" / "circle_planner_node.py")], _env(d))
    procs.append(planner)
    summary, npz = tmp_path / "summary.json", tmp_path / "frames.npz"
    p = _run_all(procs, "--no-planner", "--duration", "60", "--summary-json", str(summary),
                 "--dump-npz", str(npz), domain=d)
    assert p.wait(120.0) == 0, p.stderr
    assert json.loads(summary.read_text())["frames"] == 600
    r = np.hypot(*np.load(npz)["uav_ned_m"][:, :2].T)
    assert r.max() < 200.0  # a straight flight would be 780 m out after 60 s
    assert 100.0 < r[-100:].mean() < 170.0  # on the 150 m circle (a coordinated turn cuts it a little)
    assert planner.proc.poll() is None  # the user's node is the user's: run_all leaves it running


@pytest.mark.parametrize(("args", "message"), [
    (["--planner", "no_such_planner"], "unknown planner 'no_such_planner'"),
    (["--planner", "os.path:NoSuchClass"], "cannot load planner"),
    (["--scenario", "no_such_scenario"], "unknown scenario 'no_such_scenario'"),
    (["--scenario", "BAD_YAML"], "camera.fov_deg"),
    (["--duration", "-5"], "duration_s"),
    (["--domain-id", "300"], "--domain-id must be in 0..232"),
    (["--stall-timeout", "0"], "--stall-timeout"),
    (["--mode", "fast"], "invalid choice"),
])
def test_bad_options_are_refused_before_anything_starts(procs: list[_Proc], tmp_path: Path, args: list[str],
                                                        message: str) -> None:
    if "BAD_YAML" in args:
        from importlib import resources

        text = (resources.files("uav_geoloc_sim") / "scenarios" / "paper.yaml").read_text()
        bad = tmp_path / "bad.yaml"
        bad.write_text(text.replace("fov_deg: 30.0", "fov_deg: 300.0"))
        args = [str(bad) if a == "BAD_YAML" else a for a in args]
    p = _Proc([sys.executable, "-m", "bringup.run_all", *args], _env())
    procs.append(p)
    assert p.wait(60.0) == 2
    assert message in p.stderr
    assert "started" not in p.stderr and "ROS_DOMAIN_ID" not in p.stderr
