"""Hostile input into running nodes and into a running lockstep graph (issue 10, items 1, 2, 8).

* Node tests: the node under test and a helper node (the "attacker", a publisher of another node,
  hence also a foreign publisher) on one private Context and executor; bounded spinning on
  events (a message handled, a drop counted), never on wall-clock margins.  Each reproduces a
  failure of the old code deterministically: the order of the messages that matter is fixed by
  publishing them from one publisher, or by waiting until the node has handled the first ones.
* Graph tests: ``python -m bringup.run_all --no-planner`` in its own domain; the path planner is
  an injector node in this process on the same domain (it answers every frame as the baseline
  planner does, so the lockstep run waits for it: no race with the run's speed) and attacks
  while it answers.  The run must finish with the summary of a clean run (the in-process
  pipeline, which test_graph.py shows equal to a clean graph run) and each node's
  ``drops: {...}`` line must count what was injected.

Every test holds a DDS domain id of its own, allocated under a lock file, so that concurrent
test sessions on one machine never share one.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_support import ROOT, child_env, domain_id, private_graph, spin_until
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2

from uav_msgs_py import node_support as ns
from uav_msgs_py import qos, topics
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth, TrackArrays
from uav_msgs_py.wire.readers import nav_from_msg, stamp_ns, stamped_point_from_msg, tracks_from_msg
from uav_msgs_py.wire.values import time_ns_to_s, time_s_to_ns
from uav_msgs_py.wire.writers import (
    camera_info_to_msg,
    cues_to_msg,
    detections_to_msg,
    gimbal_to_msg,
    nav_to_msg,
    point_to_msg,
    targets_to_msg,
    tracks_to_msg,
)

# the drop reasons and exit code, spelled out so that this file runs (and fails) on the old code
# too; test_hostile_units.py checks them against uav_msgs_py's constants
MALFORMED, IMPLAUSIBLE, FOREIGN_PUBLISHER = "malformed", "implausible", "foreign publisher"
DUPLICATE, FUTURE, STALE = "duplicate", "future stamp", "stale"
DROPS_PREFIX = "drops: "
EXIT_BAD_OUTPUT = 5
MAX_DOMAIN = 232


@pytest.fixture
def domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with domain_id() as d:
        yield d


@pytest.fixture
def graph_ctx(domain: int) -> Iterator[tuple[rclpy.Context, Any, list[Node]]]:
    with private_graph(domain) as g:
        yield g


def _truth(t: float, p: Any = None, yaw: float = 0.3) -> NavState:
    p_ned = np.array([10.0 * t, 0.0, -100.0]) if p is None else np.asarray(p, dtype=float)
    return NavState(t, p_ned, np.array([13.0, 0.0, 0.0]), 0.05, 0.0, yaw)


FOCAL_PX = 320.0 / math.tan(math.radians(15.0))


def _det_msg(t: float, eps: np.ndarray) -> PointCloud2:
    """Detections of target 0 at ``eps`` (NaN allowed: poked into the bytes, as an attacker would)."""
    det = detections_to_msg(Detections(t, np.array([0]), np.zeros((1, 2))), frame_id="uav0/camera_optical",
                               cx_px=320.0, cy_px=320.0)
    raw = np.frombuffer(bytes(det.data), dtype="<i4").copy()
    raw[1:].view("<f8")[:] = np.asarray(eps, dtype=float) + 320.0
    det.data = raw.tobytes()
    return det


def _dropped(drops: Any, topic: str) -> dict[str, int]:
    """The messages of ``topic`` dropped, by reason (the helper node is also counted, whenever
    the graph shows it, as a foreign publisher: not a message)."""
    return {r: n for r, n in drops.summary().get(topic, {}).items() if r != FOREIGN_PUBLISHER}


def _has_nan(msg: Any) -> bool:
    return isinstance(msg, PointCloud2) and bool(np.isnan(np.frombuffer(bytes(msg.data), "<i4")[1:].view("<f8")).any())


class _TrackerRig:
    """A tracker node and a helper publishing its inputs; the tracks it publishes are collected."""

    def __init__(self, graph_ctx: Any, *params: Parameter) -> None:
        from uav_tracker.tracker_node import TrackerNode

        ctx, self.ex, nodes = graph_ctx
        self.tracker = TrackerNode(context=ctx, parameter_overrides=[Parameter("markers_every_n", value=0), *params])
        helper = Node("helper", context=ctx)
        nodes += [self.tracker, helper]
        self.tracks: list[TrackArrays] = []
        helper.create_subscription(PointCloud2, topics.tracks_topic(),
                                   lambda m: self.tracks.append(tracks_from_msg(m)), qos.DATA_QOS)
        self.pubs = {
            "info": helper.create_publisher(CameraInfo, topics.camera_info_topic(), qos.LATCHED_QOS),
            "cues": helper.create_publisher(PointCloud2, topics.WORLD_CUES_TOPIC, qos.LATCHED_QOS),
            "nav": helper.create_publisher(Odometry, topics.nav_topic(), qos.DATA_QOS),
            "joint": helper.create_publisher(JointState, topics.gimbal_joint_states_topic(), qos.DATA_QOS),
            "det": helper.create_publisher(PointCloud2, topics.detections_topic(), qos.DATA_QOS),
        }
        self.ex.add_node(self.tracker)
        self.ex.add_node(helper)
        self.tracker.wait_ready()
        self.tracker.start()
        ns.wait_for_matches({k: (p, 1) for k, p in self.pubs.items()}, timeout_s=30.0)
        self.pubs["info"].publish(camera_info_to_msg(width_px=640, height_px=640, focal_px=FOCAL_PX,
                                                        frame_id="uav0/camera_optical"))
        self.pubs["cues"].publish(cues_to_msg([0, 1], [[30.0, 0.0], [0.0, 40.0]], np.zeros((2, 2)), 20.0, 2.0))
        assert self.spin_until(lambda: self.tracker.camera is not None and self.tracker.cues is not None)

    def spin_until(self, cond: Callable[[], bool]) -> bool:
        return spin_until(self.ex, cond)

    def nav(self, t: float, p: Any = (0.0, 0.0, -100.0)) -> None:
        self.pubs["nav"].publish(nav_to_msg(_truth(t, p), child_frame_id="uav0/base_link"))

    def joint(self, t: float) -> None:
        self.pubs["joint"].publish(gimbal_to_msg(GimbalState(t, 0.0, 1.2, True)))

    def det(self, t: float, eps: Any = (0.0, 0.0)) -> None:
        self.pubs["det"].publish(_det_msg(t, np.asarray(eps, dtype=float)))


# ============================================================================================
# Item 1: a malformed duplicate never replaces good data
# ============================================================================================


def test_a_nan_copy_of_the_detections_never_replaces_the_real_ones(graph_ctx: Any) -> None:
    """Real detections of frame 0.1, then a second valid copy and a NaN copy stamped alike (one
    publisher: in this order); nav and joint_states last.  The frame is filtered with the first
    (the old tracker kept the last, the NaN one, and skipped the frame)."""
    rig = _TrackerRig(graph_ctx)
    key = time_s_to_ns(0.1)
    rig.det(0.1, (5.0, -3.0))
    rig.det(0.1, (100.0, 100.0))
    rig.det(0.1, (np.nan, 0.0))
    det_topic = topics.detections_topic()
    # handled all three: counted twice (new), or the last one held undecoded (old: last arrival wins)
    assert rig.spin_until(lambda: rig.tracker.drops.counts[det_topic] >= 2
                          or _has_nan(rig.tracker.sync.get(key, "detections")))
    rig.nav(0.1)
    rig.joint(0.1)
    assert rig.spin_until(lambda: len(rig.tracks) == 1), "the frame must be filtered, not skipped"
    assert rig.tracks[0].t_s == pytest.approx(0.1) and np.isfinite(rig.tracks[0].x).all()
    assert _dropped(rig.tracker.drops, det_topic) == {MALFORMED: 1, DUPLICATE: 1}
    # the filter saw the first detections: the same tracks as a tracker fed only those
    from uav_tracker.tracks import bank_from_cues

    t = rig.tracker
    assert t.cues is not None and t.camera is not None
    nav = _truth(0.1, p=(0.0, 0.0, -100.0))
    bank = bank_from_cues(t.cues.ids, t.cues.p_ne_m, t.cues.v_ne_mps, t.cues.sigma_p_m, t.cues.sigma_v_mps,
                          nav, t.cfg, t.camera.focal_px)
    bank.predict_to(0.1, nav)
    bank.update(Detections(0.1, np.array([0]), np.array([[5.0, -3.0]])), nav, GimbalState(0.1, 0.0, 1.2, True))
    np.testing.assert_allclose(rig.tracks[0].x, bank.arrays().x, rtol=0, atol=1e-9)


# ============================================================================================
# Item 2: plausibility and stamp discipline
# ============================================================================================


def test_a_nav_1e300_m_away_never_reaches_the_filter(graph_ctx: Any) -> None:
    """A well-formed nav at the frame's stamp with position 1e300 (the old tracker crashed on the
    covariance overflow): dropped as implausible; the real nav then completes the frame."""
    rig = _TrackerRig(graph_ctx)
    rig.det(0.1)
    rig.joint(0.1)
    rig.nav(0.1, p=(1e300, 0.0, -100.0))
    nav_topic = topics.nav_topic()
    assert rig.spin_until(lambda: rig.tracker.drops.counts[nav_topic] >= 1 or len(rig.tracks) > 0)
    assert rig.tracks == [] and rig.tracker.bank is None
    assert _dropped(rig.tracker.drops, nav_topic) == {IMPLAUSIBLE: 1}
    rig.nav(0.1)
    assert rig.spin_until(lambda: len(rig.tracks) == 1)
    assert np.isfinite(rig.tracks[0].x).all() and np.abs(rig.tracks[0].x[:, :2]).max() < 1e3


def test_a_frame_stamped_1e6_s_never_moves_the_tracker_past_the_real_frames(graph_ctx: Any) -> None:
    """A whole frame (nav, joint_states, detections) stamped 1e6 s on a sim-time tracker whose
    /clock reads 0: dropped as future stamps; the real frame 0.1 s is then filtered."""
    rig = _TrackerRig(graph_ctx, Parameter("use_sim_time", value=True))
    far = 1.0e6
    rig.nav(far)
    rig.joint(far)
    rig.det(far)
    assert rig.spin_until(lambda: rig.tracker.drops.total >= 3 or len(rig.tracks) > 0)
    assert rig.tracks == [], "a frame stamped 1e6 s must not be filtered"
    for name in ("nav", "joint", "det"):
        topic = rig.pubs[name].topic_name
        assert _dropped(rig.tracker.drops, topic) == {FUTURE: 1}
    rig.nav(0.1)
    rig.joint(0.1)
    rig.det(0.1)
    assert rig.spin_until(lambda: len(rig.tracks) == 1)
    assert rig.tracks[0].t_s == pytest.approx(0.1)


def test_the_world_keeps_the_first_valid_goal_and_counts_a_foreign_publisher(graph_ctx: Any) -> None:
    """Frame 0's goal, then a goal 1e300 m away and a NaN one stamped alike; then the point of
    interest.  The world flies toward the first goal; the helper is counted as a foreign publisher."""
    from uav_geoloc_sim.world_node import WorldNode

    ctx, ex, nodes = graph_ctx
    world = WorldNode(context=ctx, parameter_overrides=[
        Parameter("duration_s", value=1.0), Parameter("stall_timeout_s", value=600.0),
        Parameter("wait_subscribers", value=f"{topics.WORLD_TARGETS_TOPIC}=0,/uav0/truth=0,/uav0/nav=0")])
    helper = Node("helper", context=ctx)
    nodes += [world, helper]
    pub_goal = helper.create_publisher(PointStamped, topics.goal_topic(), qos.DATA_QOS)
    pub_poi = helper.create_publisher(PointStamped, topics.point_of_interest_topic(), qos.DATA_QOS)
    navs: list[NavState] = []
    helper.create_subscription(Odometry, topics.nav_topic(), lambda m: navs.append(nav_from_msg(m)),
                               qos.DATA_QOS)
    ex.add_node(world)
    ex.add_node(helper)
    pub_nav = world.crafts[0].endpoints["pub_nav"]
    ns.wait_for_matches({"goal": (pub_goal, 1), "poi": (pub_poi, 1), "nav": (pub_nav, 1)}, timeout_s=30.0)
    world.wait_ready()
    world.start()
    goal_topic = topics.goal_topic()
    assert spin_until(ex, lambda: len(navs) == 1)
    ahead = np.array([0.0, 500.0, 0.0])  # east of the UAV, which flies north: it must turn right
    pub_goal.publish(point_to_msg(ahead, 0.0))
    far = point_to_msg(np.zeros(3), 0.0)
    far.point.y = 1e300
    pub_goal.publish(far)
    nan = point_to_msg(np.zeros(3), 0.0)
    nan.point.x = math.nan
    pub_goal.publish(nan)
    assert spin_until(ex, lambda: world.drops.counts[goal_topic] >= 2
                       or (g := world.replies.get(0, "goal")) is not None and not np.allclose(g, ahead))
    pub_poi.publish(point_to_msg(np.zeros(3), 0.0))
    assert spin_until(ex, lambda: len(navs) == 2)
    assert np.isfinite(navs[1].p_ned_m).all() and np.abs(navs[1].p_ned_m).max() < 1e4
    from uav_geoloc_sim.components import make_world

    ref, _ = make_world(world.scenario, world.seed, world.run)
    ref.uav.step(ahead, world.dt_s)  # the world flew one frame toward the first goal
    np.testing.assert_allclose(world.truth.p_ned_m, ref.uav.truth().p_ned_m, rtol=0, atol=1e-9)

    def foreign_counted() -> bool:
        world.foreign.check()  # the world looks at the graph at start and after drops; here, now
        return FOREIGN_PUBLISHER in world.drops.summary()[goal_topic]

    assert spin_until(ex, foreign_counted)
    assert world.drops.summary()[goal_topic] == {FOREIGN_PUBLISHER: 1, IMPLAUSIBLE: 1, MALFORMED: 1}
    assert world.drops.counts[goal_topic] == 2  # a foreign publisher is not a dropped message


# ============================================================================================
# Planners that misbehave (loaded as ``test_hostile_graph:...``, also by test_hostile_units.py)
# ============================================================================================


class NanGoalPlanner:
    """A path planner whose goal is NaN from t = 0.5 s on."""

    def __init__(self, ctx: Any) -> None:
        self.ctx = ctx

    def plan(self, tracks: TrackArrays, nav: NavState, poi_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        return np.full(3, np.nan) if t_s >= 0.5 else np.asarray(poi_ned_m, dtype=float)


class WrongShapeGoalPlanner(NanGoalPlanner):
    """A path planner whose goal has shape (2,) from t = 0.5 s on."""

    def plan(self, tracks: TrackArrays, nav: NavState, poi_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        return np.zeros(2) if t_s >= 0.5 else np.asarray(poi_ned_m, dtype=float)


# ============================================================================================
# Item 8: a bad goal or point of interest stops the planner node with a named error
# ============================================================================================


def _planner_rig(graph_ctx: Any, cls: str, planner: str) -> tuple[Any, Any, dict[str, Any], list[PointStamped]]:
    import importlib

    ctx, ex, nodes = graph_ctx
    mod, _, name = cls.partition(":")
    node = getattr(importlib.import_module(mod), name)(context=ctx, parameter_overrides=[
        Parameter("planner", value=planner)])
    helper = Node("helper", context=ctx)
    nodes += [node, helper]
    out_topic = node.t_goal if hasattr(node, "t_goal") else node.t_poi
    got: list[PointStamped] = []
    helper.create_subscription(PointStamped, out_topic, got.append, qos.DATA_QOS)
    pubs = {"tracks": helper.create_publisher(PointCloud2, topics.tracks_topic(), qos.DATA_QOS),
            "nav": helper.create_publisher(Odometry, topics.nav_topic(), qos.DATA_QOS),
            "poi": helper.create_publisher(PointStamped, topics.point_of_interest_topic(), qos.DATA_QOS)}
    ex.add_node(node)
    ex.add_node(helper)
    node.wait_ready()
    node.start()
    ns.wait_for_matches({k: (p, 1) for k, p in pubs.items() if k != "poi" or hasattr(node, "t_goal")},
                        timeout_s=30.0)
    return node, ex, pubs, got


def _frame(pubs: dict[str, Any], t: float, poi: bool) -> None:
    x = np.array([[30.0, 0.0, 1.0, 0.0, 100.0], [0.0, 40.0, 0.0, 1.0, 100.0]])
    tracks = TrackArrays(t, np.arange(2), x, np.stack([np.eye(5) * 100.0] * 2), np.full(2, -math.inf))
    pubs["tracks"].publish(tracks_to_msg(tracks))
    pubs["nav"].publish(nav_to_msg(_truth(t), child_frame_id="uav0/base_link"))
    if poi:  # the path planner's input (the gimbal manager's output)
        pubs["poi"].publish(point_to_msg(np.array([30.0, 0.0, 0.0]), t))


@pytest.mark.parametrize(("cls", "planner", "message"), [
    ("uav_planner.path_planner_node:PathPlannerNode", "test_hostile_graph:NanGoalPlanner",
     "path planner goal: non-finite coordinate"),
    ("uav_planner.path_planner_node:PathPlannerNode", "test_hostile_graph:WrongShapeGoalPlanner",
     r"path planner goal: expected a NED point of shape (3,), got shape (2,)"),
    ("uav_planner.gimbal_manager_node:GimbalManagerNode", "test_hostile_graph:nan_pointing_policy",
     "gimbal manager point of interest: non-finite coordinate"),
])
def test_bad_planner_output_stops_the_node_with_a_named_error(graph_ctx: Any, capsys: pytest.CaptureFixture[str],
                                                              cls: str, planner: str, message: str) -> None:
    node, ex, pubs, got = _planner_rig(graph_ctx, cls, planner)
    poi = hasattr(node, "t_goal")
    _frame(pubs, 0.0, poi)
    assert spin_until(ex, lambda: len(got) == 1)  # a good answer first
    _frame(pubs, 0.5, poi)
    assert spin_until(ex, lambda: node.exit_code is not None)
    assert node.exit_code == EXIT_BAD_OUTPUT and len(got) == 1
    err = capsys.readouterr().err
    assert f"{node.get_name()}: error: planner '{node.policy.name}' at t = 0.500 s: " in err and message in err


class _NanManager:
    def choose(self, tracks: TrackArrays, nav: NavState, t_s: float) -> np.ndarray:
        return np.array([math.nan, 0.0, 0.0]) if t_s >= 0.5 else np.zeros(3)


def nan_pointing_policy(ctx: Any) -> Any:
    """A policy whose gimbal manager points at NaN from t = 0.5 s on (``test_hostile_graph:...``)."""
    from uav_planner.policy import FlyToPoiPlanner, Policy

    return Policy("nan_pointing", _NanManager(), FlyToPoiPlanner(ctx))


# ============================================================================================
# The whole lockstep graph under injection: the summary of a clean run
# ============================================================================================

DURATION_S = 5.0
INJECT_FROM_S, INJECT_TO_S = 0.5, 3.0
#: How long the injector waits for its readers before frame 0 (the run's stall timeout is longer).
READERS_TIMEOUT_S = 60.0


class Injector:
    """The run's path planner, from outside run_all (``--no-planner``), that also attacks.

    A node named ``path_planner`` on a private Context in the run's domain keeps the planner
    node's contract as the ``baseline`` policy does (goal_k = the point of interest of frame k,
    stamped k, once tracks k have arrived), so the lockstep graph cannot step without it and the
    run equals the pipeline's baseline.  Before it answers a frame of ``[INJECT_FROM_S,
    INJECT_TO_S)`` it publishes the ``kind`` of hostile input; for ``foreign publisher`` a second
    node, ``intruder``, does.
    """

    def __init__(self, domain: int, kind: str) -> None:
        from uav_msgs_py.stepping import StampSync

        self.kind = kind
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = Node("path_planner", context=self.ctx)
        self.intruder = Node("intruder", context=self.ctx)
        n, bad = self.node, self.intruder
        self.pub_goal = n.create_publisher(PointStamped, topics.goal_topic(), qos.DATA_QOS)
        self.pubs = {
            "det": n.create_publisher(PointCloud2, topics.detections_topic(), qos.DATA_QOS),
            "nav": n.create_publisher(Odometry, topics.nav_topic(), qos.DATA_QOS),
            "truth": n.create_publisher(Odometry, topics.truth_topic(), qos.DATA_QOS),
            "targets": n.create_publisher(PointCloud2, topics.WORLD_TARGETS_TOPIC, qos.DATA_QOS),
            "goal": bad.create_publisher(PointStamped, topics.goal_topic(), qos.DATA_QOS),
            "poi": bad.create_publisher(PointStamped, topics.point_of_interest_topic(), qos.DATA_QOS),
        }
        self.injected = 0
        self.readers_matched = False
        self.error: str | None = None  # why the injector could not start (its readers never matched)
        self.sync = StampSync(("tracks", "poi"))
        n.create_subscription(PointCloud2, topics.tracks_topic(),
                              self._on_tracks, qos.DATA_QOS)
        n.create_subscription(PointStamped, topics.point_of_interest_topic(),
                              lambda m: self._put("poi", *stamped_point_from_msg(m)), qos.DATA_QOS)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(n)
        self.executor.add_node(bad)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.ctx.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def _on_tracks(self, msg: PointCloud2) -> None:
        self._put("tracks", stamp_ns(msg.header.stamp), None)

    def _attacked(self) -> list[tuple[Any, tuple[str, ...]]]:
        """The goal's writer and each writer this kind attacks with, beside the nodes that must
        read it (those whose drops :data:`EXPECTED_DROPS` expects)."""
        by_topic = {p.topic_name: p for p in self.pubs.values()}  # one writer per topic
        readers: dict[str, list[str]] = {}
        for node, topic, _ in EXPECTED_DROPS[self.kind]:
            readers.setdefault(topic, []).append(node)
        return [(self.pub_goal, ("world",))] + [(by_topic[t], tuple(dict.fromkeys(n))) for t, n in readers.items()]

    def _wait_for_readers(self) -> None:
        """Block (in the spin thread, before frame 0 is answered; the test's stall timeout is
        longer than this wait) until the goal's and every attacking writer has matched every
        reader the graph lists on its topic, the expected ones among them: discovery with this
        process may finish after the graph's own, and a sample sent before is lost.  A timeout
        is kept in :attr:`error` (the test asserts on it) and the frame is not answered."""
        from uav_msgs_py import discovery

        deadline = time.monotonic() + READERS_TIMEOUT_S
        for pub, named in self._attacked():
            while True:
                seen = discovery.endpoint_nodes(self.node, pub.topic_name, "subscriptions")
                if all(seen[n] for n in named) and pub.get_subscription_count() >= sum(seen.values()):
                    break
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{pub.topic_name}: readers {dict(seen)} (want {named}), "
                                       f"{pub.get_subscription_count()} matched")
                time.sleep(0.01)

    def _put(self, stream: str, key: int, value: Any) -> None:
        self.sync.put(stream, key, value)
        for k, f in self.sync.pop_ready():
            if not self.readers_matched:
                try:
                    self._wait_for_readers()
                except TimeoutError as exc:
                    self.error = str(exc)
                    return
                self.readers_matched = True
            t = time_ns_to_s(k)
            if INJECT_FROM_S <= t < INJECT_TO_S:
                self._inject(t)
            self.pub_goal.publish(point_to_msg(f["poi"], t))  # the baseline's FlyToPoiPlanner

    def _publish(self, name: str, msg: Any) -> None:
        self.pubs[name].publish(msg)
        self.injected += 1

    def _inject(self, t: float) -> None:
        nxt = t + 0.1  # the frame in flight once this one is answered
        if self.kind == "nan duplicate":
            for s in (t, nxt):
                self._publish("det", _det_msg(s, np.array([np.nan, 0.0])))
        elif self.kind == "nav 1e300":
            for s in (t, nxt):
                self._publish("nav", nav_to_msg(_truth(s, p=(1e300, 0.0, -100.0)), child_frame_id="uav0/base_link"))
        elif self.kind == "frame 1e6 s":
            far = 1.0e6 + t
            targets = TargetTruth(far, np.arange(4), np.zeros((4, 2)), np.zeros((4, 2)))
            self._publish("targets", targets_to_msg(targets))
            for name in ("truth", "nav"):
                self._publish(name, nav_to_msg(_truth(far, p=(0.0, 0.0, -100.0)), child_frame_id="uav0/base_link"))
        elif self.kind == "foreign publisher":  # valid-looking replies, stamped long ago and far ahead
            for name in ("goal", "poi"):
                self._publish(name, point_to_msg(np.array([0.0, 3000.0, 0.0]), 0.0))
                self._publish(name, point_to_msg(np.array([0.0, 3000.0, 0.0]), 1.0e6))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.intruder.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _node_drops(log_dir: Path) -> dict[str, dict[str, dict[str, int]]]:
    """Each node's ``drops: {...}`` line from run_all's logs."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    for log in sorted(log_dir.glob("*.log")):
        lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.startswith(DROPS_PREFIX)]
        if lines:
            out[log.stem] = json.loads(lines[-1][len(DROPS_PREFIX):])
    return out


def _reasons(drops: dict[str, dict[str, dict[str, int]]], node: str, topic: str) -> dict[str, int]:
    return drops.get(node, {}).get(topic, {})


# what each injection must show in the nodes' drop lines: (node, topic, reason)
EXPECTED_DROPS: dict[str, list[tuple[str, str, str]]] = {
    "nan duplicate": [("tracker", topics.detections_topic(), MALFORMED)],
    "nav 1e300": [("tracker", topics.nav_topic(), IMPLAUSIBLE), ("gimbal_manager", topics.nav_topic(), IMPLAUSIBLE)],
    "frame 1e6 s": [("sensor", topics.truth_topic(), FUTURE), ("sensor", topics.WORLD_TARGETS_TOPIC, FUTURE),
                    ("tracker", topics.nav_topic(), FUTURE)],
    "foreign publisher": [("world", topics.goal_topic(), FOREIGN_PUBLISHER),
                          ("world", topics.point_of_interest_topic(), FOREIGN_PUBLISHER),
                          ("world", topics.goal_topic(), FUTURE), ("world", topics.goal_topic(), STALE),
                          ("sensor", topics.point_of_interest_topic(), FUTURE)],
}


@pytest.mark.parametrize("kind", list(EXPECTED_DROPS))
def test_a_lockstep_graph_under_injection_gives_the_summary_of_a_clean_run(domain: int, tmp_path: Path,
                                                                          kind: str) -> None:
    from uav_geoloc_sim.pipeline import run_pipeline
    from uav_geoloc_sim.scenario import load_scenario

    injector = Injector(domain, kind)
    summary, logs = tmp_path / "summary.json", tmp_path / "logs"
    proc = subprocess.Popen([sys.executable, "-m", "bringup.run_all", "--domain-id", str(domain), "--scenario", "paper",
                             "--seed", "1", "--planner", "baseline", "--no-planner", "--duration", str(DURATION_S),
                             "--summary-json", str(summary), "--log-dir", str(logs),
                             "--stall-timeout", str(2 * READERS_TIMEOUT_S)],
                            cwd=ROOT, env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=300.0)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        out, err = proc.communicate()
        pytest.fail(f"run_all did not finish:\n{err}")
    finally:
        injector.close()
    assert injector.error is None, injector.error
    assert proc.returncode == 0, err
    assert injector.injected > 0
    got = json.loads(summary.read_text())
    want = run_pipeline(load_scenario("paper"), 1, "baseline", duration_s=DURATION_S).to_json_dict()
    assert got["frames"] == want["frames"] == round(DURATION_S * 10)
    for g, w in zip(got["per_target"], want["per_target"], strict=True):
        assert g["id"] == w["id"] and g["frames_detected"] == w["frames_detected"]
        for k in ("mean_abs_error_north_m", "mean_abs_error_east_m", "rmse_m"):
            assert g[k] == pytest.approx(w[k], abs=1e-6)
    drops = _node_drops(logs)
    assert set(drops) >= {"world", "sensor", "tracker", "gimbal_manager"}, drops
    for node, topic, reason in EXPECTED_DROPS[kind]:
        assert _reasons(drops, node, topic).get(reason, 0) >= 1, (node, topic, reason, drops)


# ============================================================================================
# Why a foreign publisher's messages cannot be refused one by one (rclpy 7.1): a probe
# ============================================================================================


def test_rclpy_message_info_names_no_publisher(graph_ctx: Any) -> None:
    """The message info a two-argument callback receives has no publisher GID, while the graph
    API does give each publisher's node name and GID: foreign publishers can be seen on a topic
    (:class:`uav_msgs_py.node_support.ForeignPublishers`), not matched to a message.  When this
    test fails, rclpy tells the publisher: refuse foreign messages one by one in subscribe_synced."""
    from std_msgs.msg import String

    ctx, _, nodes = graph_ctx
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)  # the EventsExecutor refuses such callbacks
    good, bad, sub = (Node(n, context=ctx) for n in ("world", "intruder", "listener"))
    nodes += [good, bad, sub]
    got: list[tuple[str, Any]] = []
    sub.create_subscription(String, "/probe", lambda m, info: got.append((m.data, info)), 10)
    pubs = [n.create_publisher(String, "/probe", 10) for n in (good, bad)]
    for n in (good, bad, sub):
        ex.add_node(n)
    ns.wait_for_matches({str(i): (p, 1) for i, p in enumerate(pubs)}, timeout_s=30.0)
    for p, text in zip(pubs, ("good", "bad")):
        p.publish(String(data=text))
    try:
        assert spin_until(ex, lambda: len(got) == 2)
    finally:
        ex.shutdown()
    assert all(isinstance(info, dict) and "source_timestamp" in info for _, info in got)
    assert not any(k for _, info in got for k in info if "gid" in k or "publisher" in k.replace("publication", "")), got
    names = {i.node_name: bytes(i.endpoint_gid) for i in sub.get_publishers_info_by_topic("/probe")}
    assert set(names) == {"world", "intruder"} and len(set(names.values())) == 2
