"""What every node of the graph shares: declared parameters, stamp matching, dropped messages,
waiting for matched endpoints, and the executor loop with its exit codes.

The cores never see any of this; the ``*_node.py`` modules use it to stay thin.

Start-up protocol (README.md, "The node graph"): a node creates its publishers and the
subscriptions that close a feedback loop (the world's ``goal``/``point_of_interest``, the
sensor's ``point_of_interest``) in ``__init__``; :func:`wait_for_matches` then waits until each
publisher has matched the number of subscribers the launcher expects (``wait_subscribers``
parameter); only then does the node create its remaining input subscriptions (``start``).  So an
upstream publisher that sees a downstream node's input subscription knows that everything
further downstream is matched too, and the world, the root, steps only when the whole graph is.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Protocol, TypeVar

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from uav_msgs_py.errors import MalformedMessageError

T = TypeVar("T")

#: Exit codes of the nodes (run_all maps them to messages).
EXIT_OK = 0
EXIT_BAD_PARAMETER = 2
EXIT_STALL = 3
EXIT_GRAPH_TIMEOUT = 4

#: Seconds a node may spend in its ROS teardown before it exits anyway.
TEARDOWN_WATCHDOG_S = 5.0

#: Lockstep or real time (DESIGN.md, "Stepping").
MODES = ("lockstep", "realtime")


class GraphTimeoutError(RuntimeError):
    """The graph did not match within the start-up timeout; the message names the topics."""


class ParameterError(ValueError):
    """A declared parameter has a value the node cannot use; the message names it."""


# ============================================================================================
# Parameters with descriptors
# ============================================================================================


def _descriptor(description: str, *, read_only: bool = True, **kwargs: Any) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=read_only, **kwargs)


def declare_float(node: Node, name: str, default: float, description: str,
                  lo: float = -math.inf, hi: float = math.inf) -> float:
    """Declare a double parameter with its range (inclusive) and return its value."""
    rng = FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)
    value = node.declare_parameter(
        name, float(default),
        _descriptor(f"{description} [{lo:g}, {hi:g}]", floating_point_range=[rng])).value
    v = float(value)
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ParameterError(f"parameter {name!r}: {value!r} is not a finite number in [{lo:g}, {hi:g}]")
    return v


def declare_int(node: Node, name: str, default: int, description: str,
                lo: int = -(2**31), hi: int = 2**31 - 1) -> int:
    """Declare an integer parameter with its range (inclusive) and return its value."""
    rng = IntegerRange(from_value=int(lo), to_value=int(hi), step=1)
    value = node.declare_parameter(
        name, int(default), _descriptor(f"{description} [{lo}, {hi}]", integer_range=[rng])).value
    return int(value)


def declare_str(node: Node, name: str, default: str, description: str,
                choices: Sequence[str] | None = None) -> str:
    """Declare a string parameter (optionally one of ``choices``) and return its value."""
    extra = f" (one of: {', '.join(choices)})" if choices else ""
    value = str(node.declare_parameter(
        name, default, _descriptor(description + extra,
                                   additional_constraints=extra.strip(" ()"))).value)
    if choices and value not in choices:
        raise ParameterError(f"parameter {name!r}: {value!r} is not one of {', '.join(choices)}")
    return value


def declare_bool(node: Node, name: str, default: bool, description: str) -> bool:
    """Declare a boolean parameter and return its value."""
    return bool(node.declare_parameter(name, bool(default), _descriptor(description)).value)


def declare_float_array(node: Node, name: str, default: Sequence[float], description: str,
                        length: int | None = None, lo: float = -math.inf) -> tuple[float, ...]:
    """Declare a double-array parameter (``length`` values, each >= ``lo``) and return it."""
    value = node.declare_parameter(
        name, [float(v) for v in default],
        _descriptor(description + (f" ({length} values >= {lo:g})" if length else ""),
                    additional_constraints=f"{length} values >= {lo:g}" if length else ""))
    out = tuple(float(v) for v in value.value)
    if length is not None and len(out) != length:
        raise ParameterError(f"parameter {name!r}: expected {length} values, got {list(out)}")
    if not all(math.isfinite(v) and v >= lo for v in out):
        raise ParameterError(f"parameter {name!r}: every value must be finite and >= {lo:g}, got {list(out)}")
    return out


def declare_common(node: Node) -> tuple[str, str, float, dict[str, int]]:
    """The parameters every node of the graph has: ``uav``, ``mode``, ``startup_timeout_s``,
    ``wait_subscribers``.  Returns them in that order (the last parsed)."""
    from uav_msgs_py.topics import DEFAULT_UAV, check_uav

    uav = declare_str(node, "uav", DEFAULT_UAV, "UAV namespace token (topics /<uav>/...)")
    try:
        check_uav(uav)
    except ValueError as exc:
        raise ParameterError(f"parameter 'uav': {exc}") from None
    mode = declare_str(node, "mode", "lockstep", "stepping: lockstep (wait for replies) or "
                       "realtime (wall-clock frames, latest commands)", MODES)
    timeout = declare_float(node, "startup_timeout_s", 60.0,
                            "wall-clock seconds to wait for matched endpoints at start-up", 0.0, 3600.0)
    spec = declare_str(node, "wait_subscribers", "",
                       "start-up: comma-separated 'topic=count' pairs, the matched subscribers "
                       "each publisher waits for before this node subscribes to its inputs "
                       "(default: 1 per data publisher)")
    return uav, mode, timeout, parse_wait_spec(spec)


def parse_wait_spec(spec: str | Iterable[str]) -> dict[str, int]:
    """``'/uav0/tracks=3,/uav0/nav=2'`` (or a list of items) -> ``{'/uav0/tracks': 3, ...}``.

    Raises:
        ParameterError: on an item that is not ``topic=count`` with a count >= 0.
    """
    items = [i.strip() for i in spec.split(",") if i.strip()] if isinstance(spec, str) else list(spec)
    out: dict[str, int] = {}
    for item in items:
        topic, sep, count = item.rpartition("=")
        if not sep or not topic.startswith("/") or not count.isdigit():
            raise ParameterError(f"parameter 'wait_subscribers': {item!r} is not '/topic=count'")
        out[topic] = int(count)
    return out


def format_wait_spec(counts: dict[str, int]) -> str:
    """Inverse of :func:`parse_wait_spec`."""
    return ",".join(f"{t}={n}" for t, n in sorted(counts.items()))


# ============================================================================================
# Matching at start-up
# ============================================================================================


class _CountsSubscribers(Protocol):
    def get_subscription_count(self) -> int: ...


class _CountsPublishers(Protocol):
    def get_publisher_count(self) -> int: ...


def wait_for_matches(publishers: Mapping[str, tuple[_CountsSubscribers, int]],
                     subscriptions: Mapping[str, tuple[_CountsPublishers, int]] | None = None,
                     timeout_s: float = 60.0, poll_s: float = 0.01,
                     ok: Callable[[], bool] = rclpy.ok) -> float:
    """Block until every publisher has matched its count of subscribers (and every subscription
    its count of publishers); returns the seconds waited.  Discovery runs in DDS threads, so no
    spinning is needed here.

    Raises:
        GraphTimeoutError: after ``timeout_s``, naming each topic that is short and by how much.
    """
    subscriptions = subscriptions or {}
    t0 = time.monotonic()
    while True:
        short = [f"{t}: {p.get_subscription_count()}/{n} subscribers"
                 for t, (p, n) in publishers.items() if p.get_subscription_count() < n]
        short += [f"{t}: {s.get_publisher_count()}/{n} publishers"
                  for t, (s, n) in subscriptions.items() if s.get_publisher_count() < n]
        waited = time.monotonic() - t0
        if not short:
            return waited
        if waited > timeout_s or not ok():
            raise GraphTimeoutError(f"graph not matched after {waited:.1f} s: " + "; ".join(short))
        time.sleep(poll_s)


# ============================================================================================
# Malformed messages: dropped, counted, logged (throttled)
# ============================================================================================


class DropCounter:
    """Convert a message or drop it: a :class:`MalformedMessageError` is counted per topic and
    logged (at most every ``throttle_s``), and ``None`` is returned; nothing else is caught."""

    def __init__(self, node: Node, throttle_s: float = 5.0) -> None:
        self.node = node
        self.counts: Counter[str] = Counter()
        self.throttle_s = throttle_s
        self._last_log = -math.inf

    def convert(self, topic: str, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T | None:
        try:
            return fn(*args, **kwargs)
        except MalformedMessageError as exc:
            self.drop(topic, str(exc))
            return None

    def drop(self, topic: str, why: str) -> None:
        self.counts[topic] += 1
        now = time.monotonic()
        if now - self._last_log >= self.throttle_s:
            self._last_log = now
            total = ", ".join(f"{t}: {n}" for t, n in sorted(self.counts.items()))
            self.node.get_logger().warning(f"dropped a malformed message on {topic}: {why} "
                                           f"(dropped so far: {total})")

    @property
    def total(self) -> int:
        return sum(self.counts.values())


# ============================================================================================
# Matching streams by stamp
# ============================================================================================


def subscribe_synced(node: Node, drops: DropCounter, sync: StampSync, stream: str, msg_type: Any,
                     topic: str, decode: Callable[[Any], tuple[int, Any]], on_frame: Callable[[], None],
                     qos_profile: Any, raw: bool = False) -> Any:
    """Subscribe ``topic``: decode each message to ``(stamp_ns, value)`` (a malformed one is
    dropped and counted by ``drops``, never passed on), put it into ``sync`` as ``stream`` and
    call ``on_frame`` (which pops the complete frames).  ``raw`` hands ``decode`` the CDR bytes."""

    def callback(msg: Any) -> None:
        got = drops.convert(topic, decode, msg)
        if got is not None:
            sync.put(stream, got[0], got[1])
            on_frame()

    return node.create_subscription(msg_type, topic, callback, qos_profile, raw=raw)



class StampSync:
    """Pair the messages of several streams by stamp (integer ns) and hand out complete frames
    in stamp order.  Never assumes any ordering across topics.

    A stamp at or before the last handed-out one is stale and ignored; handing out a stamp
    discards older incomplete ones (real time skips a frame whose message was dropped; lockstep
    never has one, the world waits).  At most ``max_pending`` stamps are held.
    """

    def __init__(self, streams: Sequence[str], max_pending: int = 256) -> None:
        self.streams = tuple(streams)
        self.max_pending = max_pending
        self.last_ns = -1
        self._pending: dict[int, dict[str, Any]] = {}

    def put(self, stream: str, stamp_ns: int, value: Any) -> None:
        if stamp_ns <= self.last_ns:
            return
        frame = self._pending.get(stamp_ns)
        if frame is None:
            if len(self._pending) >= self.max_pending:
                del self._pending[min(self._pending)]
            frame = self._pending[stamp_ns] = {}
        frame[stream] = value

    def pop_ready(self) -> list[tuple[int, dict[str, Any]]]:
        """Every complete frame newer than the last handed out, oldest first."""
        n = len(self.streams)
        ready = sorted(s for s, f in self._pending.items() if len(f) == n)
        out = []
        for s in ready:
            if s <= self.last_ns:
                continue
            out.append((s, self._pending.pop(s)))
            self.last_ns = s
        if out:
            for s in [s for s in self._pending if s <= self.last_ns]:
                del self._pending[s]
        return out

    def pop_next(self) -> tuple[int, dict[str, Any]] | None:
        """The oldest complete frame newer than the last handed out (or None); the rest wait."""
        n = len(self.streams)
        ready = [s for s, f in self._pending.items() if len(f) == n and s > self.last_ns]
        if not ready:
            return None
        s = min(ready)
        frame = self._pending.pop(s)
        self.last_ns = s
        for old in [k for k in self._pending if k <= s]:
            del self._pending[old]
        return s, frame

    def get(self, stamp_ns: int, stream: str) -> Any:
        """A pending value, or None."""
        return self._pending.get(stamp_ns, {}).get(stream)


# ============================================================================================
# Executor, main loop, exit codes
# ============================================================================================


def make_executor(context: rclpy.context.Context | None = None) -> Any:
    """``rclpy.experimental.EventsExecutor`` when it works (2.5x the loop rate of the
    SingleThreadedExecutor as separate processes, DESIGN.md), else the SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    except Exception:  # noqa: BLE001 - any failure: fall back to the portable executor
        return SingleThreadedExecutor(context=context)


def steady_clock() -> Clock:
    """A wall clock for timers that must run even when sim time stands still."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def with_sim_time(args: Sequence[str] | None) -> list[str]:
    """``args`` (default ``sys.argv``) with ``use_sim_time:=true`` as a default: a later
    ``-p use_sim_time:=false`` on the command line still wins."""
    argv = list(sys.argv if args is None else args)
    return argv[:1] + ["--ros-args", "-p", "use_sim_time:=true", "--"] + argv[1:]


class GraphNode(Protocol):
    exit_code: int | None

    def wait_ready(self) -> None: ...

    def start(self) -> None: ...

    def destroy_node(self) -> None: ...

    def get_logger(self) -> Any: ...


def run_node(factory: Callable[[], GraphNode], args: Sequence[str] | None, *, sim_time: bool = True,
             name: str = "node") -> int:
    """``main()`` of every node: init, build, wait for the graph, start, spin until done.

    Returns the exit code: 0, or :data:`EXIT_BAD_PARAMETER` (a bad parameter, message on
    stderr), :data:`EXIT_GRAPH_TIMEOUT` (start-up matching timed out), or the node's own
    ``exit_code`` (the world's :data:`EXIT_STALL`).  SIGINT and SIGTERM end the node cleanly.
    """
    rclpy.init(args=with_sim_time(args) if sim_time else (list(sys.argv) if args is None else list(args)))
    node: GraphNode | None = None
    code = EXIT_OK
    executor = None
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        node.wait_ready()
        node.start()
        profile_dir = os.environ.get("UAV_NODE_PROFILE")  # debugging: cProfile of the loop
        profiler = None
        if profile_dir:
            import cProfile

            profiler = cProfile.Profile()
            profiler.enable()
        try:
            while rclpy.ok() and node.exit_code is None:
                executor.spin_once(timeout_sec=0.25)
        finally:
            if profiler is not None and profile_dir:
                profiler.disable()
                profiler.dump_stats(os.path.join(profile_dir, f"{name}.prof"))
        code = node.exit_code or EXIT_OK
    except (ParameterError, ParameterException, ValueError) as exc:
        if node is not None:
            raise
        print(f"{name}: error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_BAD_PARAMETER
    except GraphTimeoutError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_GRAPH_TIMEOUT
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_OK if node is None or node.exit_code is None else node.exit_code
    finally:
        # Fast DDS rarely hangs in participant teardown (DESIGN.md): never let that hold the exit
        watchdog = threading.Timer(TEARDOWN_WATCHDOG_S, _hard_exit, args=(code,))
        watchdog.daemon = True
        watchdog.start()
        if executor is not None:
            try:
                executor.shutdown()
            except Exception:  # noqa: BLE001 - best effort at exit
                pass
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        watchdog.cancel()
    return code


def _hard_exit(code: int) -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
