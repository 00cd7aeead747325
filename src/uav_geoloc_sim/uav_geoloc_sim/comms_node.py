"""comms_node: the link between the aircraft of a team (:class:`uav_geoloc_sim.comms.CommsModel`).

Runs only in a graph of two or more UAVs (a team scenario's ``uavs``).  Subscribes, for every
aircraft ``<uav>`` of the scenario, ``/<uav>/truth`` (the positions the range gate uses),
``/<uav>/nav``, ``/<uav>/gimbal/joint_states`` and ``/<uav>/camera/detections``.  Once it holds
all of them stamped k (matched by stamp, any arrival order; k counts the frames from 0), it
steps the link as the team pipeline does (``CommsModel.step(k, truth positions, {detections:
each aircraft's measurement, nav, gimbal})``, the shared ``comms`` stream of
``make_team_streams(seed, run, n)``) and publishes, for every receiving aircraft, stamped k:

* ``/<uav>/comms/delivered``: the other aircraft's measurements the link delivered to it this
  frame (of frame k, or late ones), each with its sender's navigation solution and gimbal state
  (``uav_msgs_py.wire.layouts.MEASUREMENT_FIELDS``; a measurement without detections too, as
  one row of ``NO_DETECTION_ID``: its frame is a miss for the tracker's negative information);
  an empty cloud when nothing arrived, so the tracker can wait for it every frame;
* ``/<uav>/comms/navs``: every aircraft's latest navigation solution the receiver has heard
  (its own of frame k; another's planned start until heard), what ``known[k]`` is in
  ``run_team_pipeline`` (``uav_msgs_py.wire.layouts.TEAM_NAV_FIELDS``).

``link_down`` (a fault schedule, ``uav1:20-30``: :func:`uav_geoloc_sim.comms.parse_outages`)
takes a UAV's radio down in those windows of sim time, as ``run_team_pipeline(outages=...)``.

Inputs are decoded and checked as the tracker's (:mod:`uav_msgs_py.plausibility`); what is
dropped is counted (``drops: {...}`` at exit).

    python -m uav_geoloc_sim.comms_node --ros-args -p scenario:=team2 -p seed:=1
"""

from __future__ import annotations

from functools import partial
from typing import Any

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2

from uav_geoloc_sim.comms import CommsModel, heard_by, link_up_at, parse_outages
from uav_geoloc_sim.components import planned_start_nav
from uav_geoloc_sim.params import COMMS_SPECS, RUN_SPECS, load_run
from uav_geoloc_sim.streams import make_team_streams
from uav_msgs_py import node_runner, qos, topics
from uav_msgs_py import node_support as ns
from uav_msgs_py import plausibility as pl
from uav_msgs_py.geometry.states import NavState
from uav_msgs_py.wire.cdr import nav_from_cdr
from uav_msgs_py.wire.layouts import principal_point_px
from uav_msgs_py.wire.readers import detections_from_msg, gimbal_from_msg, stamp_ns
from uav_msgs_py.wire.values import time_ns_to_s
from uav_msgs_py.wire.writers import heard_navs_to_msg, measurements_to_msg


class CommsNode(Node):
    """The team's link in the graph (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("comms", **kwargs)
        s, self.seed, self.run = load_run(ns.declare_specs(self, RUN_SPECS))
        _, self.mode, self.startup_timeout_s, self.wait_subscribers = ns.declare_common(self)
        if not s.uavs or s.n_uavs < 2:
            raise ns.ParameterError(f"parameter 'scenario': {s.name!r} is not a team of two or more UAVs")
        self.scenario = s
        self.names = [a.name for a in s.aircraft]
        n = len(self.names)
        try:
            self.outages = parse_outages(ns.declare_specs(self, COMMS_SPECS)["link_down"], self.names)
        except ValueError as exc:
            raise ns.ParameterError(f"parameter 'link_down': {exc}") from None
        self.link = CommsModel(s.comms, n, make_team_streams(self.seed, self.run, n)[0]["comms"])
        self.known: list[list[NavState]] = [[planned_start_nav(s, j) for j in range(n)] for _ in range(n)]
        self.cameras = [s.for_uav(k).camera.model() for k in range(n)]
        self.frame = 0
        self.exit_code: int | None = None
        self.drops = ns.DropCounter(self)
        self.sync = ns.StampSync(tuple(f"{kind}:{u}" for u in self.names for kind in ("truth", "nav", "joint", "det")),
                                 max_lead_ns=ns.declare_stamp_lead(self, s.dt_s))
        self.pubs: list[tuple[str, Any, str, Any]] = []
        for u in self.names:
            t_del, t_navs = topics.delivered_topic(u), topics.heard_navs_topic(u)
            self.pubs.append((t_del, self.create_publisher(PointCloud2, t_del, qos.DATA_QOS),
                              t_navs, self.create_publisher(PointCloud2, t_navs, qos.DATA_QOS)))

    def wait_ready(self) -> None:
        """Block until every output topic has the subscribers the graph expects.

        Raises:
            GraphTimeoutError: not matched within the start-up timeout.
        """
        ws = self.wait_subscribers
        need = {t: (p, ws.get(t, 1)) for t_del, p_del, t_navs, p_navs in self.pubs
                for t, p in ((t_del, p_del), (t_navs, p_navs))}
        ns.wait_for_matches(need, timeout_s=self.startup_timeout_s, node=self)

    def start(self) -> None:
        """Subscribe to every aircraft's truth, navigation solution, gimbal and detections."""
        now = partial(ns.clock_ns, self)
        expected: dict[str, tuple[str, ...]] = {topics.CLOCK_TOPIC: ("world",)}
        for u, cam in zip(self.names, self.cameras):
            cx, cy = principal_point_px(cam.width_px, cam.height_px)
            inputs = (
                ("truth", Odometry, topics.truth_topic(u), nav_from_cdr, pl.check_nav, True, "world"),
                ("nav", Odometry, topics.nav_topic(u), nav_from_cdr, pl.check_nav, True, "world"),
                ("joint", JointState, topics.gimbal_joint_states_topic(u), _stamped_gimbal, pl.check_gimbal, False,
                 "sensor"),
                ("det", PointCloud2, topics.detections_topic(u), partial(_stamped_detections, cx=cx, cy=cy),
                 partial(pl.check_detections, width_px=cam.width_px, height_px=cam.height_px), False, "sensor"),
            )
            for kind, msg_type, topic, decode, check, raw, publisher in inputs:
                ns.subscribe_synced(self, self.drops, self.sync, f"{kind}:{u}", msg_type, topic, decode,
                                    self._advance, qos.DATA_QOS, raw=raw, check=check, now_ns=now)
                expected[topic] = (publisher,)
        self.foreign = ns.ForeignPublishers(self, self.drops, expected)

    def _advance(self) -> None:
        for key, f in self.sync.pop_ready():
            t_s = time_ns_to_s(key)
            frame = self.frame
            navs = [f[f"nav:{u}"] for u in self.names]
            gimbals = [f[f"joint:{u}"] for u in self.names]
            own = [(k, frame, f[f"det:{u}"], nav, g) for k, (u, nav, g) in enumerate(zip(self.names, navs, gimbals))]
            p = np.array([f[f"truth:{u}"].p_ned_m for u in self.names])
            heard = self.link.step(frame, p, {"detections": own, "nav": navs, "gimbal": gimbals},
                                   link_up_at(self.outages, len(self.names), t_s))
            for k, (_, pub_del, _, pub_navs) in enumerate(self.pubs):
                mine = heard_by(heard, k)
                known = self.known[k]
                known[k] = navs[k]
                for d in mine.get("nav", []):
                    if d.payload.t_s >= known[d.sender].t_s:
                        known[d.sender] = d.payload
                pub_del.publish(measurements_to_msg([d.payload for d in mine.get("detections", [])], t_s))
                pub_navs.publish(heard_navs_to_msg(known, t_s))
            self.frame += 1


def _stamped_gimbal(msg: JointState) -> tuple[int, Any]:
    return stamp_ns(msg.header.stamp), gimbal_from_msg(msg)


def _stamped_detections(msg: PointCloud2, cx: float, cy: float) -> tuple[int, Any]:
    return stamp_ns(msg.header.stamp), detections_from_msg(msg, cx_px=cx, cy_px=cy)


def main(args: list[str] | None = None) -> int:
    """Run the ``comms`` node until the run ends; returns the process exit code."""
    return node_runner.run_node(CommsNode, args, name="comms")


if __name__ == "__main__":
    raise SystemExit(main())
