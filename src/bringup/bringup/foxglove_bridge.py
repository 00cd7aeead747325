"""Serve the running graph over the Foxglove WebSocket protocol: the live 3-D view.

    python -m bringup.foxglove_bridge [--host 127.0.0.1] [--port 8765] [--uav uav0 ...]

(``python -m bringup.run_all --foxglove [PORT]`` starts it with the graph.)  One rclpy node
with a raw subscription (the callback gets the CDR bytes, nothing is deserialised) to every
topic of the topic table (:func:`uav_msgs_py.graph.graph_topics_multi`: the graph's data,
``/tf`` and ``/tf_static``, the markers and the detections' ground points), each with the QoS
its publishers offer.  Every topic is one channel of a ``foxglove-sdk`` WebSocket server,
advertised at start-up with its ROS 2 schema: schema name the interface type
(``sensor_msgs/msg/PointCloud2``), schema encoding ``ros2msg`` and the concatenated message
definition from rosbags' Jazzy typestore (what a rosbag2 MCAP file stores), message encoding
``cdr``.  Each message is passed on as received, its log time the stamp it carries (sim time)
or else the node's sim clock, so Foxglove's time line is the simulation's.

Latched topics (``/tf_static``, the cues, the camera info) are published once, before a viewer
connects: the bridge keeps the last message of each and sends it again when a client
subscribes to its channel.

Protocol with a parent process (``bringup.run_all``): prints ``foxglove bridge ready: ws://HOST:PORT
(N channels)`` (flushed) once the server listens and every subscription exists; SIGTERM or
SIGINT stops the server and the node; the process ends with ``os._exit`` (Fast DDS teardown can
hang at interpreter exit, DESIGN.md).  Exit codes: 0, 2 for bad options, 1 when the server
cannot start (e.g. the port is taken).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

from bringup import supervisor
from bringup.recorder import _teardown, message_class
from uav_msgs_py import graph
from uav_msgs_py.wire.cdr import stamp_ns_from_cdr

#: Printed once the server listens and every subscription exists.
READY_LINE = "foxglove bridge ready"
#: The default port of Foxglove's WebSocket connections.
DEFAULT_PORT = 8765
#: Schema and message encodings of every channel.
SCHEMA_ENCODING, MESSAGE_ENCODING = "ros2msg", "cdr"


@cache
def schema_text(msgtype: str) -> str:
    """The ``ros2msg`` schema of an interface: its definition and those of every type it uses,
    as rosbags writes them into a rosbag2 MCAP file.

    Raises:
        KeyError: for a type the Jazzy typestore does not know.
    """
    from uav_geoloc_sim.bag import typestore

    return typestore().generate_msgdef(msgtype, ros_version=2)[0]


@dataclass(frozen=True)
class ChannelSpec:
    """One channel of the bridge: a topic of the table.

    Attributes:
        topic: the absolute topic name (the channel's topic).
        msgtype: the interface type (the channel's schema name).
        latched: the topic is transient local: its last message is sent to every new subscriber.
    """

    topic: str
    msgtype: str
    latched: bool

    @property
    def schema(self) -> str:
        """The ``ros2msg`` schema text (:func:`schema_text`)."""
        return schema_text(self.msgtype)


def channel_specs(uavs: Sequence[str]) -> list[ChannelSpec]:
    """The channels of a team's graph, in the table's order (global topics once, then per UAV).

    Raises:
        ValueError: for a UAV name that is not a ROS name token.
    """
    return [ChannelSpec(name, row.msgtype, row.qos == "latched") for name, row in graph.topic_names(uavs)]


class Bridge:
    """Foxglove channels fed by raw ROS subscriptions (see the module docstring).

    Args:
        node: the rclpy node to subscribe on.
        specs: the channels to serve.
        context: the ``foxglove.Context`` the channels log into (the server's).
    """

    def __init__(self, node: Any, specs: Sequence[ChannelSpec], context: Any) -> None:
        import foxglove

        from uav_msgs_py import qos

        self.node = node
        self.clock = node.get_clock()
        self.channels: dict[str, Any] = {}
        self.by_id: dict[int, ChannelSpec] = {}
        self.latched: dict[str, tuple[bytes, int]] = {}
        self.replay: set[str] = set()
        self.lock = threading.Lock()
        self.counts: dict[str, int] = {}
        for spec in specs:
            ch = foxglove.Channel(spec.topic, message_encoding=MESSAGE_ENCODING, context=context,
                                  schema=foxglove.Schema(name=spec.msgtype, encoding=SCHEMA_ENCODING,
                                                         data=spec.schema.encode()))
            self.channels[spec.topic] = ch
            self.by_id[ch.id()] = spec
            self.counts[spec.topic] = 0
        for spec in specs:
            profile = qos.qos_for_topic(spec.topic)
            node.create_subscription(message_class(spec.msgtype), spec.topic, self._callback(spec), profile,
                                     raw=True)

    def _callback(self, spec: ChannelSpec) -> Any:
        channel = self.channels[spec.topic]

        def on_message(data: bytes) -> None:
            stamp = stamp_ns_from_cdr(spec.msgtype, data)
            log_time = stamp if stamp is not None else self.clock.now().nanoseconds
            if spec.latched:
                with self.lock:
                    self.latched[spec.topic] = (data, log_time)
            channel.log(data, log_time=log_time)
            self.counts[spec.topic] += 1

        return on_message

    def on_subscribe(self, channel_id: int) -> None:
        """A client subscribed to a channel: its latched message goes out again (:meth:`flush`)."""
        spec = self.by_id.get(channel_id)
        if spec is not None and spec.latched:
            with self.lock:
                self.replay.add(spec.topic)

    def flush(self) -> None:
        """Send the last message of every latched channel a client subscribed to since the last call."""
        with self.lock:  # a latched topic with no message yet: its first one goes to everyone anyway
            todo = [(t, self.latched[t]) for t in self.replay if t in self.latched]
            self.replay.clear()
        for topic, (data, log_time) in todo:
            self.channels[topic].log(data, log_time=log_time)


def _listener(bridge: list[Bridge]) -> Any:
    """The server's callbacks (``foxglove.websocket.ServerListener``): a subscription is handed
    to ``bridge[0]`` once it exists (replay of latched data); every other event is ignored."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            if bridge:
                bridge[0].on_subscribe(int(channel.id))

    return Listener()


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``python -m bringup.foxglove_bridge``."""
    ap = argparse.ArgumentParser(prog="python -m bringup.foxglove_bridge", description=__doc__.split("\n")[0])
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=DEFAULT_PORT,
                    help=f"port to listen on (default {DEFAULT_PORT}; 0: any free port, printed)")
    ap.add_argument("--uav", action="append", default=None, metavar="NAME",
                    help=f"UAV namespace to serve (repeatable; default {graph.DEFAULT_UAV})")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Serve until SIGTERM or SIGINT (see the module docstring); returns the exit code."""
    with supervisor.signals_interrupt():
        try:
            return _serve(argv)
        except supervisor.SignalInterruptError:
            return 0


def _serve(argv: list[str] | None) -> int:
    from rclpy.utilities import remove_ros_args

    raw_argv = sys.argv if argv is None else ["foxglove_bridge", *argv]
    args = build_parser().parse_args(remove_ros_args(raw_argv)[1:])
    try:
        if not 0 <= args.port <= 65535:
            raise ValueError(f"--port must be in 0..65535, got {args.port}")
        specs = channel_specs(args.uav or [graph.DEFAULT_UAV])
    except ValueError as exc:
        print(f"foxglove_bridge: error: {exc}", file=sys.stderr, flush=True)
        return 2

    import foxglove
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from uav_msgs_py.node_runner import make_executor

    context = rclpy.Context()
    fox = foxglove.Context()
    bridges: list[Bridge] = []
    server = node = executor = None
    try:
        try:
            server = foxglove.start_server(name="uav-geoloc", host=args.host, port=args.port, context=fox,
                                           server_listener=_listener(bridges))
        except Exception as exc:  # noqa: BLE001 - the port is taken, the address is wrong ...
            print(f"foxglove_bridge: error: cannot serve on {args.host}:{args.port}: {exc}", file=sys.stderr,
                  flush=True)
            return 1
        rclpy.init(args=raw_argv, context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("foxglove_bridge", context=context,
                                 parameter_overrides=[Parameter("use_sim_time", value=True)])
        bridge = Bridge(node, specs, fox)
        bridges.append(bridge)
        executor = make_executor(context)
        executor.add_node(node)
        print(f"{READY_LINE}: ws://{args.host}:{server.port} ({len(specs)} channels)", flush=True)
        while context.ok():
            executor.spin_once(timeout_sec=0.1)
            bridge.flush()
    finally:
        if server is not None:
            server.stop()
        if bridges:
            print(f"foxglove bridge closed: {sum(bridges[0].counts.values())} messages passed on", flush=True)
        _teardown(context, node, executor)
    return 0


def console_main() -> None:
    """Entry point of ``python -m bringup.foxglove_bridge``: :func:`main`, then ``os._exit`` with
    its code (no interpreter finalisation: Fast DDS teardown can hang at exit)."""
    code = 1
    try:
        code = main()
    except SystemExit as exc:  # argparse: --help or a bad option
        code = exc.code if isinstance(exc.code, int) else 2
    except Exception:  # noqa: BLE001 - reported, then the exit code says it
        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


if __name__ == "__main__":
    console_main()
