"""world_node: moving targets, the UAV's kinematics (13)-(16) and its navigation solution.

Publishes ``/clock`` (the graph's sim time; this node itself runs on wall time), per frame k
``/world/targets``, ``/<uav>/truth`` and ``/<uav>/nav`` stamped ``t_k``, and once, latched,
``/world/cues`` (the initial cue of every target, ``components.make_cues`` from the cue
stream).  Subscribes ``/<uav>/goal`` and ``/<uav>/gimbal/point_of_interest``.

* lockstep (default): after publishing frame k it waits for a goal *and* a point of interest
  stamped ``t_k`` (matched by stamp, any arrival order), then flies the UAV toward the goal for
  one frame, moves the targets and publishes frame k+1.  A reply missing for
  ``stall_timeout_s`` of wall time ends the run with exit code 3 and a message naming the
  topic(s), the stamp last received on each and the node(s) publishing it (until every
  aircraft's first reply, at least ``startup_timeout_s``: frame 0 still waits on the start-up
  of the nodes downstream).  Before frame 0 it
  waits for its replies' publishers by name (``wait_publishers``; a count where unnamed).
  ``stall_timeout_s`` may be changed while the world runs (checked at most every 0.5 s).
  A check that comes far later than its period (the world itself was suspended: SIGSTOP, then
  SIGCONT) does not count the time it did not run (:class:`uav_msgs_py.stepping.WaitClock`).
* lockstep flow control: the consumers outside the loop (``wait_acks``: the TF node, run_all's
  evaluation, the recorder) acknowledge the frames they have handled on their ack topics; frame
  k is published only once each has acknowledged frame k - ``ack_window``, and the run ends once
  each has acknowledged the last frame (:class:`uav_msgs_py.stepping.AckGate`).  A consumer
  silent for ``stall_timeout_s`` while the world holds a frame for it is a stall naming it.
* realtime: a wall timer at the frame rate (times ``realtime_factor``) advances the world with
  the latest goal received (straight and level before the first).

A team scenario (a ``uavs`` section) flies every aircraft (``components.make_team``: each its own
streams, as the team pipeline): ``/<uav>/truth`` and ``/<uav>/nav`` per aircraft, and in lockstep
frame k waits for every aircraft's goal and point of interest stamped ``t_k``.

The run ends after ``duration_s`` (the scenario's by default): exit code 0.  Before frame 0 it
waits until its reply topics have publishers and its outputs the expected subscribers
(``wait_subscribers``; see :mod:`uav_msgs_py.node_support` for why that means the whole graph
is matched).  The random streams come from ``make_streams(seed, run)`` as in the pipeline.

    python -m uav_geoloc_sim.world_node --ros-args -p scenario:=paper -p seed:=1
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from uav_geoloc_sim.components import World, make_cues, make_team, make_world
from uav_geoloc_sim.params import RUN_SPECS, STALL_TIMEOUT_S, WORLD_SPECS, load_run
from uav_geoloc_sim.scenario import Scenario, ScenarioError
from uav_geoloc_sim.world import NavigationSource, UavKinematics
from uav_msgs_py import discovery, node_runner, qos, topics
from uav_msgs_py import node_support as ns
from uav_msgs_py import plausibility as pl
from uav_msgs_py.stepping import FUTURE, STALE, AckGate, StampSync, WaitClock
from uav_msgs_py.wire.readers import stamp_ns, stamped_point_from_msg
from uav_msgs_py.wire.values import time_ns_to_s, time_s_to_ns
from uav_msgs_py.wire.writers import clock_to_msg, cues_to_msg, nav_to_msg, targets_to_msg


def nav_sigmas(s: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """1-sigma position error (stationary Gauss-Markov GPS drift, NED) and attitude error (rad)
    that ``/<uav>/nav`` carries in its covariance."""
    nav = s.navigation
    decay = math.exp(-1.0 / (nav.gps_rate_hz * nav.gps_tau_s))
    gain = 1.0 / math.sqrt(max(1.0 - decay**2, 1e-300))
    sp = np.array([nav.gps_sigma_m, nav.gps_sigma_m, nav.gps_sigma_down_m]) * gain
    sa = np.radians([nav.roll_sigma_deg, nav.pitch_sigma_deg, nav.yaw_sigma_deg])
    return sp, sa


@dataclass
class _Craft:
    """One aircraft the world flies: its cores, its state this frame, its topics and endpoints."""

    name: str
    uav: UavKinematics
    navigation: NavigationSource
    sigma_p_ned_m: np.ndarray
    sigma_att_rad: np.ndarray
    goal_stream: str
    poi_stream: str
    truth: Any = None
    nav: Any = None
    latest_goal: np.ndarray | None = None
    endpoints: dict[str, Any] = field(default_factory=dict)

    def sample(self) -> None:
        """This frame's truth and navigation solution."""
        self.truth = self.uav.truth()
        self.nav = self.navigation.sample(self.truth)


class WorldNode(Node):
    """The simulated world of one run (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("world", **kwargs)
        values = ns.declare_specs(self, (*RUN_SPECS, *WORLD_SPECS))
        scenario, self.seed, self.run = load_run(values)
        duration = values["duration_s"]
        self.stall_timeout_s: float = values[STALL_TIMEOUT_S.name]
        self.realtime_factor: float = values["realtime_factor"]
        try:
            acks = discovery.parse_peer_spec(values["wait_acks"], "wait_acks")
            self.wait_publishers = discovery.parse_peer_spec(values["wait_publishers"], "wait_publishers")
        except ValueError as exc:
            raise ns.ParameterError(str(exc)) from None
        ns.on_parameter_change(self, WORLD_SPECS, self._on_parameter)
        self.uav, self.mode, self.startup_timeout_s, self.wait_subscribers = ns.declare_common(self)
        if duration > 0.0:
            try:
                scenario = scenario.with_duration(duration)
            except ScenarioError as exc:
                raise ns.ParameterError(f"parameter 'duration_s': {exc}") from None
        self.scenario = s = scenario
        self.dt_s = s.dt_s
        self.n_frames = s.n_frames
        self.exit_code: int | None = None
        self.drops = ns.DropCounter(self)

        if s.uavs:  # a team: every aircraft with its own streams, as the team pipeline builds them
            field_, team, shared = make_team(s, self.seed, self.run)
            self.world = World(field_, team[0].uav, team[0].navigation)
            self.crafts = [_Craft(a.name, a.uav, a.navigation, *nav_sigmas(a.scenario), f"goal:{a.name}",
                                  f"poi:{a.name}") for a in team]
            cue_rng = shared["cue"]
        else:
            self.world, rngs = make_world(s, self.seed, self.run)
            self.crafts = [_Craft(self.uav, self.world.uav, self.world.navigation, *nav_sigmas(s), "goal", "poi")]
            cue_rng = rngs["cue"]
        for c in self.crafts:
            c.sample()
        self.truth = self.crafts[0].truth  # the first aircraft's truth times the frame
        self.targets = self.world.targets.truth()
        cues = make_cues(s, self.targets, cue_rng)
        self.k = 0
        self.expect_ns = -1
        # lockstep: the replies to frame k, by stamp; a reply never leads the frame it answers
        streams = tuple(st for c in self.crafts for st in (c.goal_stream, c.poi_stream))
        self.replies = StampSync(streams, max_lead_ns=0, trust_clock=True)  # now: its own frame
        self.last_seen_ns: dict[str, int] = {}
        self.frame_wall = time.monotonic()
        self.t_start = 0.0

        self.pub_clock = self.create_publisher(Clock, topics.CLOCK_TOPIC, qos.CLOCK_QOS)
        self.pub_targets = self.create_publisher(PointCloud2, topics.WORLD_TARGETS_TOPIC, qos.DATA_QOS)
        for c in self.crafts:
            e, u = c.endpoints, c.name
            e["base_link"] = topics.base_link_frame(u)
            e["t_truth"], e["t_nav"] = topics.truth_topic(u), topics.nav_topic(u)
            e["t_goal"], e["t_poi"] = topics.goal_topic(u), topics.point_of_interest_topic(u)
            e["pub_truth"] = self.create_publisher(Odometry, e["t_truth"], qos.DATA_QOS)
            e["pub_nav"] = self.create_publisher(Odometry, e["t_nav"], qos.DATA_QOS)
        self.pub_cues = self.create_publisher(PointCloud2, topics.WORLD_CUES_TOPIC, qos.LATCHED_QOS)
        self.pub_cues.publish(cues_to_msg(cues.ids, cues.p_ne_m, cues.v_ne_mps, cues.sigma_p_m,
                                             cues.sigma_v_mps, t_s=self.truth.t_s))
        self.pub_clock.publish(clock_to_msg(self.truth.t_s))
        for c in self.crafts:
            e = c.endpoints
            self.drops.attach(self.replies, c.goal_stream, e["t_goal"])
            self.drops.attach(self.replies, c.poi_stream, e["t_poi"])
            e["sub_goal"] = self.create_subscription(PointStamped, e["t_goal"], partial(self._on_goal, c),
                                                     qos.DATA_QOS)
            e["sub_poi"] = self.create_subscription(PointStamped, e["t_poi"], partial(self._on_poi, c), qos.DATA_QOS)
        # flow control: the consumers' acknowledgements (a feedback loop: subscribed before the wait)
        self.ack_peers = acks
        self.acks = AckGate(tuple(acks), values["ack_window"])
        self.gated = self.mode == "lockstep" and bool(acks)
        self.held = False  # frame k computed, not published: a consumer is too far behind
        self.finishing = False  # the last frame answered: waiting for the last acknowledgements
        self.sub_acks = {t: self.create_subscription(Header, t, self._ack_callback(t), qos.ACK_READER_QOS)
                         for t in acks}
        self.waiting: WaitClock | None = None
        self.holds, self.held_s, self.hold_start = 0, 0.0, 0.0  # how often and how long frames were held

    # ---- start-up -------------------------------------------------------------------------

    def wait_ready(self) -> None:
        """Block until every output topic has the subscribers the graph expects.

        Raises:
            GraphTimeoutError: not matched within the start-up timeout.
        """
        ws = self.wait_subscribers
        outs = [(topics.WORLD_TARGETS_TOPIC, self.pub_targets)]
        wp = self.wait_publishers  # the replies' publishers, by name (a count where unnamed)
        subs: dict[str, tuple[Any, discovery.Peers]] = {}
        for c in self.crafts:
            e = c.endpoints
            outs += [(e["t_truth"], e["pub_truth"]), (e["t_nav"], e["pub_nav"])]
            subs.update({e["t_goal"]: (e["sub_goal"], wp.get(e["t_goal"], 1)),
                         e["t_poi"]: (e["sub_poi"], wp.get(e["t_poi"], 1))})
        pubs = {t: (p, ws.get(t, 1)) for t, p in outs}
        pubs[topics.CLOCK_TOPIC] = (self.pub_clock, ws.get(topics.CLOCK_TOPIC, 0))
        subs.update({t: (sub, self.ack_peers[t]) for t, sub in self.sub_acks.items()})
        waited = ns.wait_for_matches(pubs, subs, timeout_s=self.startup_timeout_s, node=self)
        self.get_logger().info(f"graph matched after {waited:.2f} s; {self.n_frames} frames, {self.mode}")

    def start(self) -> None:
        """Start watching for foreign publishers and publish the first frame."""
        expected = {}
        for c in self.crafts:
            expected.update({c.endpoints["t_goal"]: ("path_planner",), c.endpoints["t_poi"]: ("gimbal_manager",)})
        self.foreign = ns.ForeignPublishers(self, self.drops, expected)
        self.t_start = time.monotonic()
        period = min(0.5, max(0.01, self.stall_timeout_s / 4.0))
        self.waiting = WaitClock(period, self.t_start)
        self._publish_frame()
        if self.mode == "realtime":
            self.create_timer(self.dt_s / self.realtime_factor, self._on_tick, clock=node_runner.steady_clock())
        else:
            self.create_timer(period, self._check_stall, clock=node_runner.steady_clock())

    # ---- frames ---------------------------------------------------------------------------

    def _publish_frame(self) -> None:
        if self.gated and not self.acks.may_send():  # a consumer is a window behind: hold the frame
            if not self.held:
                self.held = True
                self.holds += 1
                self._restart_wait()
                self.hold_start = self.frame_wall
            return
        if self.held:
            self.held = False
            self.held_s += time.monotonic() - self.hold_start
        t = self.truth.t_s
        self.expect_ns = time_s_to_ns(t)
        # the sensor's inputs first (the critical path), then nav (the tracker waits for the
        # sensor anyway; the manager and planner convert it meanwhile), the clock last
        self.pub_targets.publish(targets_to_msg(self.targets))
        for c in self.crafts:
            e = c.endpoints
            e["pub_truth"].publish(nav_to_msg(c.truth, child_frame_id=e["base_link"]))
            e["pub_nav"].publish(nav_to_msg(c.nav, child_frame_id=e["base_link"], sigma_p_ned_m=c.sigma_p_ned_m,
                                               sigma_att_rad=c.sigma_att_rad))
        self.pub_clock.publish(clock_to_msg(t))
        self.acks.sent(self.expect_ns)
        self._restart_wait()

    def _restart_wait(self) -> None:
        self.frame_wall = time.monotonic()
        if self.waiting is not None:
            self.waiting.restart(self.frame_wall)

    def _advance(self, goals: list[np.ndarray | None]) -> None:
        """Integrate to the next frame (the pipeline's ``uav.step`` per aircraft, ``targets.step``) and publish it."""
        w = self.world
        for c, goal in zip(self.crafts, goals):
            c.uav.step(goal, self.dt_s)
        w.targets.step(self.dt_s)
        self.k += 1
        if self.k >= self.n_frames:
            self.finishing = True
            self._restart_wait()
            self._finish()
            return
        for c in self.crafts:
            c.sample()
        self.truth = self.crafts[0].truth
        self.targets = w.targets.truth()
        self._publish_frame()

    def _finish(self) -> None:
        """End the run once every consumer has acknowledged the last frame (at once if none waits)."""
        if self.exit_code is not None or (self.gated and not self.acks.all_acked()):
            return
        wall = time.monotonic() - self.t_start
        suspended = self.waiting.suspended_s if self.waiting is not None else 0.0
        away = f"; {suspended:.1f} s suspended" if suspended > 0.0 else ""
        held = f"; held {self.holds} times for acknowledgements, {self.held_s:.2f} s in all" if self.gated else ""
        self.get_logger().info(f"done: {self.n_frames} frames in {wall:.2f} s wall "
                               f"({self.n_frames / max(wall, 1e-9):.0f} frames/s{away}){held}")
        self.exit_code = node_runner.EXIT_OK

    def _ack_callback(self, topic: str) -> Any:
        def on_ack(msg: Header) -> None:
            key = self.drops.convert(topic, stamp_ns, msg.stamp)
            if key is None:
                return
            refused = self.acks.ack(topic, key)
            if refused is not None:
                self.drops.drop(topic, f"acknowledges {time_ns_to_s(key):.3f} s ({refused})", refused)
            elif self.exit_code is None and self.finishing:
                self._finish()
            elif self.exit_code is None and self.held and self.acks.may_send():
                self._publish_frame()
        return on_ack

    def _on_parameter(self, name: str, value: Any) -> None:
        if name == STALL_TIMEOUT_S.name:
            self.stall_timeout_s = value  # read by the next stall check

    def _try_step(self) -> None:
        if self.mode == "lockstep" and self.exit_code is None and (frame := self.replies.pop_at(self.expect_ns)) is not None:
            self._advance([frame[c.goal_stream] for c in self.crafts])

    def _reply(self, topic: str, stream: str, msg: PointStamped) -> tuple[int, np.ndarray] | None:
        """A reply decoded, checked and within the stamp rules, else dropped, counted and None.

        Lockstep: stamped exactly the frame in flight, the first valid one kept.  Real time: not
        after the frame in flight, and newer than the last one taken.
        """
        got = self.drops.convert(topic, stamped_point_from_msg, msg)
        if got is None or self.drops.convert(topic, pl.check_point, got[1]) is None:
            return None
        key = got[0]
        if self.mode == "lockstep":
            if key < self.expect_ns:
                self.drops.drop(topic, f"stamped {time_ns_to_s(key):.3f} s, before the frame in flight", STALE)
                return None
            if not self.replies.put(stream, key, got[1], self.expect_ns):  # future stamp or duplicate
                return None
        elif key > self.expect_ns:
            self.drops.drop(topic, f"stamped {time_ns_to_s(key):.3f} s, after the frame in flight", FUTURE)
            return None
        elif key <= self.last_seen_ns.get(topic, -1):
            self.drops.drop(topic, f"stamped {time_ns_to_s(key):.3f} s, not after the last reply", STALE)
            return None
        self.last_seen_ns[topic] = key
        return got

    def _on_goal(self, craft: _Craft, msg: PointStamped) -> None:
        got = self._reply(craft.endpoints["t_goal"], craft.goal_stream, msg)
        if got is not None:
            craft.latest_goal = got[1]
            self._try_step()

    def _on_poi(self, craft: _Craft, msg: PointStamped) -> None:
        if self._reply(craft.endpoints["t_poi"], craft.poi_stream, msg) is not None:
            self._try_step()

    def _on_tick(self) -> None:
        if self.exit_code is None:
            self._advance([c.latest_goal for c in self.crafts])

    def stall_limit_s(self) -> float:
        """How long a missing reply may take: ``stall_timeout_s``, but at least
        ``startup_timeout_s`` until every aircraft has sent its first reply (frame 0 is still
        start-up: the world matched its own peers, each aircraft's nodes may still be matching
        theirs)."""
        if all(c.endpoints["t_goal"] in self.last_seen_ns or c.endpoints["t_poi"] in self.last_seen_ns
               for c in self.crafts):
            return self.stall_timeout_s
        return max(self.stall_timeout_s, self.startup_timeout_s)

    def _check_stall(self) -> None:
        if self.exit_code is not None or self.waiting is None:
            return
        waited = self.waiting.waited(time.monotonic())  # a suspension of this process is not waiting
        limit = self.stall_limit_s()
        if waited <= limit:
            return
        within = f"within {limit:g} s"
        if self.held or self.finishing:
            need = self.acks.required_ns if self.held else self.expect_ns
            assert need is not None
            what = (f"frame {self.k} is held until frame {self.k - self.acks.window} (t = {time_ns_to_s(need):.3f} s) "
                    "is acknowledged" if self.held else "the last frame answered, not acknowledged")
            lagging = [f"{t} ({self._seen(self.acks.acked[t])}) [node {self._names(self.ack_peers[t])}]"
                       for t in self.acks.lagging(need)]
            text = f"{what}; no acknowledgement {within} on {', '.join(lagging)}"
            t_s = self.truth.t_s if self.held else time_ns_to_s(self.expect_ns)
        else:
            key = self.expect_ns
            missing = []
            for topic, stream in ((c.endpoints[t], st) for c in self.crafts
                                  for t, st in (("t_goal", c.goal_stream), ("t_poi", c.poi_stream))):
                if not self.replies.has(key, stream):
                    who = sorted({i.node_name for i in self.get_publishers_info_by_topic(topic)})
                    missing.append(f"{topic} ({self._seen(self.last_seen_ns.get(topic, -1))}) "
                                   + (f"[publisher: node {self._names(who)}]" if who else "[no publisher]"))
            text = f"no reply stamped {time_ns_to_s(key):.3f} s {within} on {', '.join(missing)}"
            t_s = time_ns_to_s(key)
        # the messages dropped (foreign publishers are logged when seen: they are not messages)
        lost = {t: {r: n for r, n in c.items() if r != ns.FOREIGN_PUBLISHER} for t, c in self.drops.summary().items()}
        lost = {t: c for t, c in lost.items() if c}
        dropped = f"; dropped: {json.dumps(lost, sort_keys=True)}" if lost else ""
        text = f"stall at frame {min(self.k, self.n_frames - 1)} (t = {t_s:.3f} s): {text}{dropped}"
        self.get_logger().error(text)
        print(f"world: {text}", file=sys.stderr, flush=True)
        self.exit_code = node_runner.EXIT_STALL

    @staticmethod
    def _seen(last_ns: int) -> str:
        return "nothing received yet" if last_ns < 0 else f"last received stamped {time_ns_to_s(last_ns):.3f} s"

    @staticmethod
    def _names(names: Any) -> str:
        return ", ".join(f"'{n}'" for n in names) if not isinstance(names, int) else f"({names} expected)"


def main(args: list[str] | None = None) -> int:
    """Run the ``world`` node until the run ends; returns the process exit code."""
    return node_runner.run_node(WorldNode, args, sim_time=False, name="world")


if __name__ == "__main__":
    raise SystemExit(main())
