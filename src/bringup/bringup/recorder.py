"""Record every topic of the graph into a rosbag2 bag (MCAP storage), as ``ros2 bag record`` would.

    python -m bringup.recorder --out DIR [--uav uav0 [--uav uav1 ...]] [--topics T [T ...]]
        [--meta KEY=VALUE ...] [--checkpoint-s 1.0] [--ack TOPIC [TOPIC ...]]

One rclpy node with a raw subscription (``raw=True``: the callback gets the CDR bytes, nothing
is deserialised) to every topic of :func:`uav_msgs_py.graph.graph_topics_multi`, each with the QoS
its publishers offer (reliability and durability: reliable; transient local for the latched
topics) but a KEEP_ALL reader history, feeding a :class:`uav_geoloc_sim.bag.BagWriter`: rosbag2
format 9, MCAP, message definitions and type hashes from rosbags' Jazzy typestore.  Messages
are logged at the stamp they carry (sim time), the node's clock (``use_sim_time``) otherwise.

Why KEEP_ALL: the recorder takes about 9,000 messages/s (``bench/bench_bag.py``), less than a
fast lockstep graph can publish, and the graph never waits for it.  Fast DDS receives into the
reader history on its own threads; with KEEP_LAST a backlog beyond the depth is overwritten
(a 10,000-frame burst lost 52 % at depth 1000), with KEEP_ALL the backlog waits in memory
and nothing is lost (the same burst: 0 lost, +16 MB while catching up).  History is not part
of QoS matching, so this changes nothing for the publishers (all KEEP_LAST: never blocked).

Flow control (``--ack``, what run_all passes: :func:`uav_msgs_py.graph.acked_topics`): after
each message written the recorder notes the stamp it carries on its topic, and publishes on
``/ack/recorder`` (:class:`uav_msgs_py.node_support.FrameAck`) the stamp every one of the
``--ack`` topics has reached (:class:`uav_msgs_py.stepping.FrameProgress`); the lockstep world
keeps within a window of it (:class:`uav_msgs_py.stepping.AckGate`), so even a paused recorder
loses no frame: the run waits for it.

Protocol with a parent process (``bringup.run_all``):

* prints ``recorder ready`` on stdout (flushed) once every subscription exists;
* SIGTERM or SIGINT sets a flag; the executor loop ends within ~0.1 s, drains what the
  middleware already delivered (bounded, :data:`DRAIN_S`), closes the bag (MCAP summary and
  ``metadata.yaml``) and prints one summary line ``recorder closed DIR: N messages ...``, then
  ``drops: {}`` (the line every node prints at shutdown, :mod:`bringup.drops`);
* a signal during start-up, before the handlers exist, ends
  the process before the bag directory is created: there is never a half-opened bag;
* every ``--checkpoint-s`` seconds the pending MCAP chunk is written and flushed, so even a
  SIGKILL leaves the messages up to the last checkpoint readable
  (:func:`uav_geoloc_sim.bag.iter_raw` salvages a bag without ``metadata.yaml``);
* the bag is closed before the ROS teardown, and the process ends with ``os._exit`` after it
  (Fast DDS teardown can hang at interpreter exit, DESIGN.md): a parent's SIGKILL after its
  grace period can then never cost a bag.

Exit codes: 0 after a clean close, 2 for bad options (unknown topic, bag directory not new).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Sequence
from types import FrameType
from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from uav_geoloc_sim.bag import BagError, BagWriter, TopicSpec
from uav_msgs_py import topics as topic_names
from uav_msgs_py.graph import graph_topics_multi

#: After the stop signal: keep taking already-delivered messages for at most this long.
DRAIN_S = 1.0
#: After the bag is closed: leave even if the ROS teardown hangs.
TEARDOWN_WATCHDOG_S = 5.0

READY_LINE = "recorder ready"


def qos_to_rosbags(profile: Any) -> Qos:
    """An rclpy ``QoSProfile`` as rosbags' ``Qos`` (what ``metadata.yaml`` stores)."""

    def t(d: Any) -> QosTime:
        ns = int(d.nanoseconds)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=t(profile.deadline),
        lifespan=t(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=t(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Name``."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def select_topics(uavs: Sequence[str], wanted: Sequence[str] | None) -> list[tuple[str, str, Any]]:
    """The graph's ``(topic, type, QoS)`` of the UAVs, restricted to ``wanted`` when given.

    Raises:
        ValueError: for a topic that is not in the graph (the message lists the known ones).
    """
    entries = graph_topics_multi(uavs)
    if not wanted:
        return entries
    known = {e[0]: e for e in entries}
    unknown = [t for t in wanted if t not in known]
    if unknown:
        raise ValueError(f"unknown topic(s) {unknown}; the graph of {list(uavs)} has: "
                         + ", ".join(known))
    return [known[t] for t in dict.fromkeys(wanted)]


class Recorder:
    """The recording node: raw subscriptions writing into a :class:`BagWriter`."""

    def __init__(self, node: Any, writer: BagWriter, entries: Sequence[tuple[str, str, Any]],
                 acked: Sequence[str] = ()) -> None:
        from rclpy.qos import HistoryPolicy, QoSProfile

        from uav_msgs_py.graph import RECORDER, ack_topic
        from uav_msgs_py.node_support import FrameAck
        from uav_msgs_py.stepping import MAX_STAMP_LEAD, FrameProgress, lead_ns

        self.node = node
        self.writer = writer
        # a copy stamped far ahead of its topic's frames is written, but acknowledges nothing
        self.progress = FrameProgress(acked, lead_ns(float(MAX_STAMP_LEAD.default)))
        self.ack = FrameAck(node, ack_topic(RECORDER)) if acked else None
        self.subscriptions = []
        self.first_wall: float | None = None
        self.last_wall: float | None = None
        for topic, msgtype, profile in entries:
            sub_qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=0,
                                 reliability=profile.reliability, durability=profile.durability)
            self.subscriptions.append(node.create_subscription(
                message_class(msgtype), topic, self._callback(topic), sub_qos, raw=True))

    def _callback(self, topic: str) -> Any:
        writer, clock, progress, ack = self.writer, self.node.get_clock(), self.progress, self.ack

        def on_message(data: bytes) -> None:
            now = time.perf_counter()
            if self.first_wall is None:
                self.first_wall = now
            self.last_wall = now
            clock_ns = clock.now().nanoseconds  # sim time: the lead rule's reference
            moved = progress.handled(topic, writer.write(topic, data, clock_ns), clock_ns)
            if moved is not None and ack is not None:
                ack.handled(moved)

        return on_message

    @property
    def total(self) -> int:
        """Messages written so far, over every topic."""
        return sum(self.writer.counts.values())


def summary_line(writer: BagWriter, recorder: Recorder | None) -> str:
    """``recorder closed DIR: N messages on M topics in T s (R msg/s): /topic n, ...``."""
    counts = writer.counts
    total = sum(counts.values())
    span = 0.0
    if recorder is not None and recorder.first_wall is not None and recorder.last_wall is not None:
        span = recorder.last_wall - recorder.first_wall
    rate = f"{total / span:.0f} msg/s" if span > 0 else "n/a msg/s"
    per_topic = ", ".join(f"{t} {c}" for t, c in counts.items())
    return (f"recorder closed {writer.path}: {total} messages on {sum(1 for c in counts.values() if c)} "
            f"of {len(counts)} topics in {span:.3f} s ({rate}): {per_topic}")


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``python -m bringup.recorder``."""
    ap = argparse.ArgumentParser(prog="python -m bringup.recorder", description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="bag directory to create (must not exist, or be empty)")
    ap.add_argument("--uav", action="append", default=None, metavar="NAME",
                    help=f"UAV namespace to record (repeatable; default {topic_names.DEFAULT_UAV})")
    ap.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                    help="record only these topics of the graph (default: all)")
    ap.add_argument("--meta", action="append", default=[], metavar="KEY=VALUE",
                    help="store KEY=VALUE in metadata.yaml custom_data (scenario, seed, planner ...)")
    ap.add_argument("--checkpoint-s", type=float, default=1.0,
                    help="write the pending MCAP chunk to disk this often (wall seconds; 0: never)")
    ap.add_argument("--ack", nargs="+", default=[], metavar="TOPIC",
                    help="acknowledge on /ack/recorder the stamp every one of these recorded topics has reached "
                         "(flow control with the lockstep world; default: no acknowledgements)")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Record until SIGTERM or SIGINT (see the module docstring); returns the exit code."""
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    # first of all: a signal from now on closes the bag instead of killing the process
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        return _record(argv, stop)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _record(argv: list[str] | None, stop: threading.Event) -> int:
    from rclpy.utilities import remove_ros_args

    raw_argv = sys.argv if argv is None else ["recorder", *argv]
    args = build_parser().parse_args(remove_ros_args(raw_argv)[1:])
    uavs = args.uav or [topic_names.DEFAULT_UAV]
    try:
        for u in uavs:
            topic_names.check_uav(u)
        entries = select_topics(uavs, args.topics)
        not_recorded = sorted(set(args.ack) - {e[0] for e in entries})
        if not_recorded:
            raise ValueError(f"--ack: topic(s) {not_recorded} are not recorded")
        meta = {}
        for kv in args.meta:
            key, sep, value = kv.partition("=")
            if not sep or not key:
                raise ValueError(f"--meta expects KEY=VALUE, got {kv!r}")
            meta[key] = value
        if args.checkpoint_s < 0:
            raise ValueError(f"--checkpoint-s must be >= 0, got {args.checkpoint_s}")
        specs = [TopicSpec(t, m, (qos_to_rosbags(q),)) for t, m, q in entries]
        writer = BagWriter(args.out, specs, custom_data={"uavs": ",".join(uavs), **meta})
    except (ValueError, BagError) as exc:
        print(f"recorder: error: {exc}", file=sys.stderr, flush=True)
        return 2

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    recorder: Recorder | None = None
    node = executor = None
    try:
        rclpy.init(args=raw_argv, context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("recorder", context=context,
                                 parameter_overrides=[Parameter("use_sim_time", value=True)])
        recorder = Recorder(node, writer, entries, args.ack)
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        print(READY_LINE, flush=True)
        next_checkpoint = time.monotonic() + args.checkpoint_s
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.1)
            if args.checkpoint_s and time.monotonic() >= next_checkpoint:
                writer.checkpoint()
                next_checkpoint = time.monotonic() + args.checkpoint_s
        deadline = time.monotonic() + DRAIN_S
        while context.ok() and time.monotonic() < deadline:
            before = recorder.total
            executor.spin_once(timeout_sec=0.05)
            if recorder.total == before:
                break
    finally:
        writer.close()
        print(summary_line(writer, recorder), flush=True)
        # the nodes' shutdown line (bringup.drops): the recorder writes every message it receives;
        # messages that never reached it are found by run_all in the bag's counts
        print("drops: {}", flush=True)
        _teardown(context, node, executor)
    return 0


def _teardown(context: Any, node: Any, executor: Any) -> None:
    """Destroy the node and shut the context down; never block the exit for long."""
    import rclpy

    watchdog = threading.Timer(TEARDOWN_WATCHDOG_S, os._exit, args=(0,))
    watchdog.daemon = True
    watchdog.start()
    try:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
    except Exception as exc:  # the bag is closed already: report, do not fail the exit code
        print(f"recorder: teardown: {exc!r}", file=sys.stderr, flush=True)
    finally:
        watchdog.cancel()


def console_main() -> None:
    """Entry point of ``python -m bringup.recorder`` and the ``recorder`` console script.

    Runs :func:`main` and ends the process with ``os._exit`` (no interpreter finalisation:
    the bag is closed already, and Fast DDS teardown can hang at exit).
    """
    try:
        code = main()
    except SystemExit as exc:  # argparse
        code = exc.code if isinstance(exc.code, int) else 2
    except BaseException:
        traceback.print_exc()
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    console_main()
