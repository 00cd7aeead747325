"""Flow control of the lockstep graph (issue 10): the consumers outside the loop acknowledge frames,
the world keeps within a window of them, and a world suspended by SIGSTOP reports no false stall.

* Node tests: a world node and a helper node (it answers every frame as the decision nodes do
  and acknowledges as a consumer would, or holds its acknowledgements back) on one private
  Context; bounded spinning on events, never on wall-clock margins.
* run_all tests: a consumer (the recorder, the TF node) or the world SIGSTOPped while a recorded
  lockstep run steps.  A paused consumer stays paused until a watcher on the run's domain has
  seen the world reach the end of its window (however slowly the graph runs); the stall timeout
  is far longer, or, where a stall is the point, shorter, so no assertion depends on how fast
  the machine is.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import pytest
import rclpy
import test_hostile_run_all as hostile
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_support import domain_id, private_graph, spin_until
from std_msgs.msg import Header

from uav_msgs_py import node_runner, qos, topics
from uav_msgs_py import node_support as ns
from uav_msgs_py.stepping import DEFAULT_ACK_WINDOW
from uav_msgs_py.wire.readers import stamp_ns, time_from_msg
from uav_msgs_py.wire.values import time_s_to_ns
from uav_msgs_py.wire.writers import point_to_msg

ACK = "/uav0/ack/tf"  # the helper plays the TF node: its ack topic, its node name
WINDOW = 3


@pytest.fixture
def graph_ctx(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[rclpy.Context, Any, list[Node]]]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with domain_id() as d, private_graph(d) as g:
        yield g


class _Rig:
    """A world (2 s: 20 frames, window 3, waiting for the acknowledgements of node ``tf``) and
    a helper named ``tf`` that answers every frame (goal and point of interest) and acknowledges
    frames only when told (:meth:`ack`)."""

    def __init__(self, graph_ctx: Any, stall_timeout_s: float = 600.0, world_executor: Any = None) -> None:
        from uav_geoloc_sim.world_node import WorldNode

        ctx, self.ex, nodes = graph_ctx
        self.world = WorldNode(context=ctx, parameter_overrides=[
            Parameter("stall_timeout_s", value=stall_timeout_s), Parameter("duration_s", value=2.0),
            Parameter("wait_acks", value=f"{ACK}=tf"), Parameter("ack_window", value=WINDOW),
            Parameter("wait_subscribers", value=f"{topics.WORLD_TARGETS_TOPIC}=0,/uav0/truth=0,/uav0/nav=0")])
        helper = Node("tf", context=ctx)
        nodes += [self.world, helper]
        self.pub_poi = helper.create_publisher(PointStamped, topics.point_of_interest_topic(), qos.DATA_QOS)
        self.pub_goal = helper.create_publisher(PointStamped, topics.goal_topic(), qos.DATA_QOS)
        self.pub_ack = helper.create_publisher(Header, ACK, qos.qos_for_topic(ACK))
        self.frames: list[float] = []  # the stamps of the frames the world published
        sub = helper.create_subscription(Odometry, topics.nav_topic(), self._on_nav, qos.DATA_QOS)
        self.wex = world_executor or self.ex
        self.wex.add_node(self.world)
        self.ex.add_node(helper)
        pub_nav = self.world.crafts[0].endpoints["pub_nav"]
        ns.wait_for_matches({"nav": (pub_nav, 1), "poi": (self.pub_poi, 1), "goal": (self.pub_goal, 1)},
                            {"nav": (sub, 1)}, timeout_s=60.0)
        self.world.wait_ready()  # the ack publisher of node 'tf' is matched
        self.world.start()

    def _on_nav(self, msg: Odometry) -> None:
        t = time_from_msg(msg.header.stamp)
        self.frames.append(t)
        self.pub_poi.publish(point_to_msg(np.zeros(3), t))
        self.pub_goal.publish(point_to_msg(np.array([100.0, 0.0, -100.0]), t))

    def ack(self, frame: int) -> None:
        msg = Header()
        msg.stamp.sec, msg.stamp.nanosec = divmod(time_s_to_ns(self.frames[frame]), 1_000_000_000)
        self.pub_ack.publish(msg)

    def spin_until(self, cond: Any, executor: Any = None) -> bool:
        return spin_until(executor or self.ex, cond, 60.0)

    def spin_both_until(self, cond: Any) -> bool:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not cond():
            self.ex.spin_once(timeout_sec=0.01)
            if self.wex is not self.ex:
                self.wex.spin_once(timeout_sec=0.01)
        return bool(cond())


def test_the_world_holds_a_frame_until_the_consumer_acknowledged_the_window(graph_ctx: Any) -> None:
    rig = _Rig(graph_ctx)
    w = rig.world
    # no acknowledgement: frames 0..WINDOW-1 go out, frame WINDOW is held (however long it takes)
    assert rig.spin_until(lambda: w.held)
    assert w.k == WINDOW and len(rig.frames) == WINDOW and w.exit_code is None
    rig.ack(0)
    assert rig.spin_until(lambda: len(rig.frames) == WINDOW + 1 and w.held)  # one more, then held again
    assert w.k == WINDOW + 1
    for k in range(1, 19):  # acknowledge every frame as it comes: the world goes to the end
        assert rig.spin_until(lambda k=k: len(rig.frames) > k)
        rig.ack(k)
    assert rig.spin_until(lambda: w.finishing)
    assert len(rig.frames) == 20 and w.exit_code is None  # the last frame is not acknowledged yet
    rig.ack(19)
    assert rig.spin_until(lambda: w.exit_code is not None)
    assert w.exit_code == node_runner.EXIT_OK and w.holds >= 2 and w.drops.summary().get(ACK) is None


def test_an_acknowledgement_of_a_frame_not_sent_is_dropped(graph_ctx: Any) -> None:
    rig = _Rig(graph_ctx)
    assert rig.spin_until(lambda: rig.world.held)
    forged = Header()
    forged.stamp.sec = 1_000_000  # 1e6 s: no consumer has handled that frame
    rig.pub_ack.publish(forged)
    assert rig.spin_until(lambda: rig.world.drops.summary().get(ACK, {}).get("future stamp") == 1)
    assert rig.world.held and rig.world.acks.acked[ACK] == -1


def test_a_consumer_that_stops_acknowledging_is_a_stall_naming_it(graph_ctx: Any,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """The stall timeout is long until the world holds a frame for the consumer, then short."""
    rig = _Rig(graph_ctx)
    assert rig.spin_until(lambda: rig.world.held)
    rig.ack(0)  # something acknowledged, then nothing more
    assert rig.spin_until(lambda: len(rig.frames) == WINDOW + 1 and rig.world.held)
    rig.world.set_parameters([Parameter("stall_timeout_s", value=0.3)])
    assert rig.spin_until(lambda: rig.world.exit_code is not None)
    assert rig.world.exit_code == node_runner.EXIT_STALL
    err = capsys.readouterr().err
    assert f"stall at frame {WINDOW + 1}" in err and f"held until frame 1 (t = {rig.frames[1]:.3f} s)" in err
    assert f"on {ACK} (last received stamped 0.000 s) [node 'tf']" in err


def test_a_check_after_a_suspension_of_the_world_is_no_stall(graph_ctx: Any) -> None:
    """SIGSTOP and SIGCONT, as the world sees them: its callbacks do not run for longer than its
    stall timeout while the replies wait in its queue, and the stall check runs first."""
    ctx = graph_ctx[0]
    wex = node_runner.make_executor(ctx)  # the world's own executor, not spun while "suspended"
    try:
        rig = _Rig(graph_ctx, stall_timeout_s=0.5, world_executor=wex)
        w = rig.world
        assert rig.spin_until(lambda: len(rig.frames) == 1)  # the helper answered frame 0
        time.sleep(2.0)  # suspended: four stall timeouts, replies queued, no callback of the world runs
        w._check_stall()  # the timer comes first after the resume
        assert w.exit_code is None and w.waiting is not None and w.waiting.suspended_s > 1.0
        rig.ack(0)
        assert rig.spin_both_until(lambda: w.k >= 1)  # the queued replies step the world
        assert w.exit_code is None
    finally:
        wex.shutdown()


# ==== run_all end to end ======================================================================


_RunAll = hostile._RunAll
runs = hostile.runs  # the fixture: every run_all started is killed at the end


def _stepping(r: _RunAll, module: str) -> psutil.Process:
    """The child of ``r`` running ``module``, once the graph steps."""
    assert r.wait_for("started world", 120.0), r.stderr
    child = r.child(module)
    assert r.wait_for("graph matched, stepping", 120.0), r.stderr
    return child


class _Watch:
    """A node on a run_all's domain that follows how far the world and one consumer have got:
    the consumer's last acknowledgement, and the last frame both replies (goal and point of
    interest) answered, as frame numbers (-1: none yet)."""

    def __init__(self, ctx: rclpy.Context, nodes: list[Node], ack_topic: str, dt_s: float) -> None:
        self.node = Node("flow_watch", context=ctx)
        nodes.append(self.node)
        self.dt_ns = time_s_to_ns(dt_s)
        self.acked = -1
        self.answered: dict[str, int] = {"goal": -1, "poi": -1}
        self.node.create_subscription(Header, ack_topic, self._on_ack, qos.qos_for_topic(ack_topic))
        for key, topic in (("goal", topics.goal_topic()), ("poi", topics.point_of_interest_topic())):
            self.node.create_subscription(PointStamped, topic, lambda m, key=key: self._on_reply(key, m),
                                          qos.DATA_QOS)

    def _frame(self, stamp: Any) -> int:
        return round(stamp_ns(stamp) / self.dt_ns)

    def _on_ack(self, msg: Header) -> None:
        self.acked = max(self.acked, self._frame(msg.stamp))

    def _on_reply(self, key: str, msg: PointStamped) -> None:
        self.answered[key] = max(self.answered[key], self._frame(msg.header.stamp))

    def world_at_window(self, short: int = 0) -> bool:
        """Whether frame ``acked + window - short`` is answered: the world, which sends frame k only
        once frame k - window is acknowledged (:class:`uav_msgs_py.stepping.AckGate`), holds the next."""
        return min(self.answered.values()) >= self.acked + DEFAULT_ACK_WINDOW - short


#: Frames of the paused-consumer runs (``paper`` at 10 Hz).
PAUSED_RUN_FRAMES = 2000


@pytest.mark.parametrize("module", ["bringup.recorder", "uav_geoloc_sim.tf_node"])
def test_a_paused_consumer_makes_the_world_wait_and_nothing_is_lost(runs: list[_RunAll], tmp_path: Path,
                                                                    module: str, monkeypatch: pytest.MonkeyPatch
                                                                    ) -> None:
    """A consumer outside the loop SIGSTOPped until the world has gone a whole window past its last
    acknowledgement (the stall timeout is far longer): the world holds its frames, the run
    completes, and the bag holds every frame of every per-frame topic (before the flow control,
    both lost frames: the bag was incomplete)."""
    from uav_geoloc_sim import bag
    from uav_geoloc_sim.scenario import load_scenario
    from uav_msgs_py import graph

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # as run_all's
    out, summary, logs = tmp_path / "bag", tmp_path / "summary.json", tmp_path / "logs"
    role = graph.RECORDER if module == "bringup.recorder" else graph.TF
    with domain_id() as d, private_graph(d) as (ctx, ex, nodes):
        watch = _Watch(ctx, nodes, graph.ack_topic(role), load_scenario("paper").dt_s)
        ex.add_node(watch.node)
        # 2,000 frames: long enough that the consumer is suspended far from the run's end (it is
        # suspended once the watch heard it, a few frames in (discovery may take seconds on a busy
        # machine); the window is 20 frames), where the
        # world could never get a whole window past its last acknowledgement
        r = _RunAll("--duration", str(PAUSED_RUN_FRAMES / 10), "--record", str(out), "--summary-json",
                    str(summary), "--log-dir", str(logs), "--stall-timeout", "600", domain=d)
        runs.append(r)
        consumer = _stepping(r, module)
        # the watch's own subscriptions matched (a message on each): discovery between this process
        # and the run's may finish frames after the world's, and a volatile reply missed before is
        # never seen (on a slow machine the watch once heard no goal, and the test failed)
        assert spin_until(ex, lambda: min(watch.acked, *watch.answered.values()) >= 0
                          or r.proc.poll() is not None, 120.0), ("the watch heard nothing", watch.acked,
                                                                 watch.answered)
        consumer.suspend()
        try:
            spin_until(ex, lambda: watch.world_at_window(short=1) or r.proc.poll() is not None, 200.0)
            # the consumer's last acknowledgement may have reached this watch and not the world when
            # the consumer stopped (its writer sends to one reader after the other): the world then
            # holds one frame earlier; otherwise the next frame comes at once
            spin_until(ex, lambda: watch.world_at_window() or r.proc.poll() is not None, 30.0)
            assert watch.world_at_window(short=1), ("the world never got a window past the paused consumer",
                                                    watch.acked, watch.answered, r.proc.poll(), r.stderr)
        finally:
            consumer.resume()
    assert r.wait(300.0) == 0, r.stderr
    assert json.loads(summary.read_text())["frames"] == PAUSED_RUN_FRAMES
    from bringup.outcome import bag_losses

    assert bag.is_closed(out) and bag_losses(out, "uav0", PAUSED_RUN_FRAMES) == ""
    world_log = (logs / "world.log").read_text()
    held = int(world_log.split("; held ")[1].split(" times")[0])
    assert held >= 1, world_log  # the world did wait


def test_a_consumer_paused_past_the_stall_timeout_ends_the_run_naming_it(runs: list[_RunAll]) -> None:
    r = _RunAll("--duration", "600", "--stall-timeout", "5")
    runs.append(r)
    tf = _stepping(r, "uav_geoloc_sim.tf_node")
    tf.suspend()
    try:
        assert r.wait_for("stall at frame", 300.0), r.stderr
    finally:
        with contextlib.suppress(psutil.Error):  # run_all may have stopped it already
            tf.resume()
    assert r.wait(120.0) == 1, r.stderr
    assert "no acknowledgement within 5 s on /uav0/ack/tf (" in r.stderr and "[node 'tf']" in r.stderr
    assert "stopped answering: node 'tf' (/uav0/ack/tf)" in r.stderr


def test_a_world_paused_longer_than_its_stall_timeout_resumes_without_a_false_stall(runs: list[_RunAll],
                                                                                   tmp_path: Path) -> None:
    """The default stall timeout (10 s): after the resume, DDS's reliable repair of what the
    suspension cost takes up to its heartbeat period (Fast DDS: 3 s), and the old world reported
    a stall at once."""
    summary = tmp_path / "summary.json"
    r = _RunAll("--duration", "30", "--summary-json", str(summary))
    runs.append(r)
    world = _stepping(r, "uav_geoloc_sim.world_node")
    world.suspend()
    try:
        time.sleep(12.0)  # longer than the stall timeout
    finally:
        world.resume()
    assert r.wait(300.0) == 0, r.stderr
    assert "stall" not in r.stderr and json.loads(summary.read_text())["frames"] == 300


def test_the_world_waits_for_its_replies_from_the_named_publishers(graph_ctx: Any) -> None:
    """Another node publishing the point of interest meets a count, not the name: the world does
    not start before the gimbal manager's publisher is matched (it started early, and lost frame
    0's reply, in a run under injection)."""
    from uav_geoloc_sim.world_node import WorldNode

    ctx, _, nodes = graph_ctx
    world = WorldNode(context=ctx, parameter_overrides=[
        Parameter("startup_timeout_s", value=0.5), Parameter("duration_s", value=1.0),
        Parameter("wait_publishers", value=f"{topics.point_of_interest_topic()}=gimbal_manager"),
        Parameter("wait_subscribers", value=f"{topics.WORLD_TARGETS_TOPIC}=0,/uav0/truth=0,/uav0/nav=0")])
    intruder = Node("intruder", context=ctx)
    nodes += [world, intruder]
    pubs = [intruder.create_publisher(PointStamped, t, qos.DATA_QOS)
            for t in (topics.point_of_interest_topic(), topics.goal_topic())]
    ns.wait_for_matches({str(i): (p, 1) for i, p in enumerate(pubs)}, timeout_s=60.0)
    with pytest.raises(ns.GraphTimeoutError, match="point_of_interest: no publisher from node.s. gimbal_manager"):
        world.wait_ready()


@pytest.mark.parametrize(("name", "value", "match"), [
    ("wait_acks", "ack_tf", r"parameter 'wait_acks': 'ack_tf' is not '/topic=name\+name' or '/topic=count'"),
    ("wait_publishers", "/uav0/goal=x+", r"parameter 'wait_publishers': '/uav0/goal=x\+': '' is not a node name"),
])
def test_a_bad_wait_spec_of_the_world_names_its_parameter(graph_ctx: Any, name: str, value: str, match: str) -> None:
    from uav_geoloc_sim.world_node import WorldNode

    with pytest.raises(ns.ParameterError, match=f"^{match}$"):
        WorldNode(context=graph_ctx[0], parameter_overrides=[Parameter(name, value=value)])
