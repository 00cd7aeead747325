"""run_all's in-process evaluation: scores every frame of the graph as the pipeline does.

A node on the caller's rclpy context subscribes ``targets``, ``tracks`` and ``detections`` (and
the ``truth`` with ``record=True``) of one UAV, pairs the messages by stamp
(:class:`uav_msgs_py.stepping.StampSync`) and adds each frame to a
:class:`uav_geoloc_sim.scoring.RecordBuilder`, the record and scorer the pipeline uses.  It is
not in the lockstep loop: it acknowledges each frame scored on ``/ack/evaluation``
(:class:`uav_msgs_py.node_support.FrameAck`), and the lockstep world keeps within a window of
it (:class:`uav_msgs_py.stepping.AckGate`).

A team (``uavs``: two or more) is scored as ``run_team_pipeline`` scores it: every UAV's
tracks and detections of the frame, the team's estimate
(:func:`uav_geoloc_sim.team_scoring.team_frame`) against truth with the detections of every
camera, and each UAV's tracker alone (``per_uav``; the truth, with ``record=True``, is the
first UAV's).
"""

from __future__ import annotations

import contextlib
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from uav_geoloc_sim.pipeline import RunResult
from uav_geoloc_sim.scenario import Scenario
from uav_geoloc_sim.scoring import RecordBuilder
from uav_geoloc_sim.team_scoring import team_frame
from uav_msgs_py.wire.readers import stamp_ns

#: History depth of the evaluation's subscriptions (and its stamp buffer), frames.
EVAL_DEPTH = 1000


class Evaluation:
    """Scores every frame as the pipeline does: tracks against truth, detections per target.

    Built on a private rclpy context; :meth:`spin_in_background` runs its executor in a thread.
    """

    def __init__(self, scenario: Scenario, uav: str, context: Any, *, record: bool = False,
                 uavs: list[str] | None = None) -> None:
        from geometry_msgs.msg import PointStamped  # noqa: F401 - message types load here
        from nav_msgs.msg import Odometry
        from rclpy.node import Node
        from sensor_msgs.msg import PointCloud2

        from uav_msgs_py import graph, qos, topics
        from uav_msgs_py.node_runner import make_executor
        from uav_msgs_py.node_support import DropCounter, FrameAck
        from uav_msgs_py.stepping import StampSync
        from uav_msgs_py.wire.layouts import principal_point_px
        from uav_msgs_py.wire.readers import (
            detection_ids_from_msg,
            detections_from_msg,
            nav_from_msg,
            targets_from_msg,
            tracks_from_msg,
        )

        s = scenario
        self.scenario = s
        self.n_frames = s.n_frames
        self.record = record
        cam = s.camera.model()
        self.cx, self.cy = principal_point_px(cam.width_px, cam.height_px)
        self.node = Node("run_all_eval", context=context)
        self.drops = DropCounter(self.node)
        # no joint_states: the sensor reports detections only in usable frames, so the
        # pipeline's ``detected[dets.ids] = gimbal.usable`` is ``detected[dets.ids] = True``
        self.uavs = list(uavs) if uavs and len(uavs) > 1 else []  # a team's UAVs (two or more)
        u = self.uavs[0] if self.uavs else uav
        kinds = ("tracks", "detections", "truth") if self.record else ("tracks", "detections")
        per_uav = [f"{kind}:{v}" for v in self.uavs for kind in kinds]
        streams = ["targets", *(per_uav or ["tracks", "detections"] + (["truth"] if self.record else []))]
        # a stamp further past the last frame scored than the subscriptions' depth is refused (a
        # foreign copy stamped 1e6 s must not make every real frame stale); the evaluation is not in
        # the lockstep loop and may lag, so the bound is its queue, not the nodes' stamp lead
        self.sync = StampSync(streams, max_pending=EVAL_DEPTH, max_lead_ns=int(round(EVAL_DEPTH * s.dt_s * 1e9)))
        # the known targets are the scenario's (the world numbers them 0..n-1), never the wire's
        self.builder = RecordBuilder(np.arange(s.targets.count, dtype=np.int64), s.dt_s, keep=self.record)
        self.builders = [RecordBuilder(np.arange(s.targets.count, dtype=np.int64), s.dt_s, keep=self.record)
                         for _ in self.uavs]
        self.frames = 0  # frames received (a frame missing a target's track is counted, not scored)
        self.first_wall: float | None = None
        self.last_wall: float | None = None
        self.topics = {"targets": topics.WORLD_TARGETS_TOPIC, "tracks": topics.tracks_topic(u),
                       "detections": topics.detections_topic(u), "truth": topics.truth_topic(u)}
        ids = (PointCloud2, detection_ids_from_msg)  # a team's cameras may differ: ids only
        conv = {"targets": (PointCloud2, targets_from_msg), "tracks": (PointCloud2, tracks_from_msg),
                "detections": (PointCloud2, lambda m: detections_from_msg(m, cx_px=self.cx, cy_px=self.cy).ids),
                "truth": (Odometry, nav_from_msg)}
        for v in self.uavs:
            self.topics.update({f"tracks:{v}": topics.tracks_topic(v), f"detections:{v}": topics.detections_topic(v),
                                f"truth:{v}": topics.truth_topic(v)})
            conv.update({f"tracks:{v}": conv["tracks"], f"detections:{v}": ids, f"truth:{v}": conv["truth"]})
        for stream in streams:
            msg_type, fn = conv[stream]
            # deeper than the publishers' history: a busy machine may delay this thread a while
            self.node.create_subscription(msg_type, self.topics[stream], self._callback(stream, fn),
                                          qos.data_qos(EVAL_DEPTH))
        self.ack = FrameAck(self.node, graph.ack_topic(graph.EVALUATION, uav))
        self.executor = make_executor(context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _callback(self, stream: str, fn: Any) -> Any:
        topic = self.topics[stream]

        def cb(msg: Any) -> None:
            value = self.drops.convert(topic, fn, msg)
            if value is not None:
                self.sync.put(stream, stamp_ns(msg.header.stamp), value)
                self._advance()
        return cb

    def _advance(self) -> None:
        for _, f in self.sync.pop_ready():
            if self.first_wall is None:
                self.first_wall = time.perf_counter()
            if self.uavs:
                per = [(f[f"tracks:{v}"], f[f"detections:{v}"], f.get(f"truth:{v}")) for v in self.uavs]
                for b, (tr, det_ids, truth) in zip(self.builders, per):
                    b.add_decoded(tr.t_s, tr, f["targets"], det_ids, uav_ned_m=None if truth is None else truth.p_ned_m)
                # no joint_states: detections come only in usable frames (every gimbal usable)
                tracks, seen, _ = team_frame([tr for tr, _, _ in per], [d for _, d, _ in per])
                truth = per[0][2]
                self.builder.add_decoded(tracks.t_s, tracks, f["targets"], seen,
                                         uav_ned_m=None if truth is None else truth.p_ned_m)
            else:
                truth = f.get("truth")
                uav_ned_m = None if truth is None else truth.p_ned_m
                tracks = f["tracks"]
                # no joint_states: the sensor publishes detections only in usable frames
                self.builder.add_decoded(tracks.t_s, tracks, f["targets"], f["detections"], uav_ned_m=uav_ned_m)
            self.frames += 1
            self.last_wall = time.perf_counter()
        self.ack.handled(self.sync.last_ns)

    def spin_in_background(self) -> None:
        """Spin the node's executor in a daemon thread until :meth:`stop`."""
        def loop() -> None:
            while not self._stop.is_set():
                try:
                    self.executor.spin_once(timeout_sec=0.05)
                except Exception:  # noqa: BLE001 - context shut down under us
                    if self._stop.is_set():
                        return
                    raise
        self._thread = threading.Thread(target=loop, name="run_all_eval", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the spinning thread (the node and the context stay: the caller owns them)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def close(self) -> None:
        """Stop spinning and destroy the node (the context is the caller's to shut down)."""
        self.stop()
        with contextlib.suppress(Exception):  # the context may be shut down already
            self.node.destroy_node()

    @property
    def wall_s(self) -> float:
        """Wall time from the first frame to the last (the first frame's time is counted once)."""
        if self.first_wall is None or self.last_wall is None or self.frames < 2:
            return 0.0
        return (self.last_wall - self.first_wall) * self.frames / (self.frames - 1)

    def result(self, seed: int, run: int, planner_label: str) -> RunResult:
        """The run's :class:`RunResult` (errors per target, frames, wall time) so far."""
        s = self.scenario
        out = RunResult.from_record(s.name, seed, run, planner_label, s.duration_s, self.frames, self.wall_s,
                                    self.builder.record())
        out.per_uav = [RunResult.from_record(s.name, seed, run, v, s.duration_s, self.frames, self.wall_s, b.record())
                       for v, b in zip(self.uavs, self.builders)]
        return out

    def dump(self, path: Path) -> None:
        """Write the per-frame records (``record=True``) and the track ids to an ``.npz``."""
        r = self.builder.record()
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, t_s=r.t_s, ids=r.ids, x_est=r.x_est, P_diag=r.P_diag, p_true_ne_m=r.p_true_ne_m,
                 detected=r.detected, uav_ned_m=r.uav_ned_m)
