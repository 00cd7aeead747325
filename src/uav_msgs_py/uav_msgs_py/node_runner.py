"""The executor and main loop of the graph's nodes, and their exit codes.

Every ``*_node.py`` ``main()`` is :func:`run_node`; the component container
(:mod:`bringup.container`) runs several nodes in one process with :func:`run_nodes`.  Both
init rclpy (``use_sim_time`` defaulting to true, :func:`with_sim_time`), build the nodes, wait
for their peers (:meth:`GraphNode.wait_ready`), start them and spin one executor
(:func:`make_executor`) until a node sets its ``exit_code`` or a signal arrives.  At exit each
node's drop summary line (:class:`~uav_msgs_py.node_support.DropCounter`) is printed on stdout,
and a watchdog (:data:`TEARDOWN_WATCHDOG_S`) keeps a hanging ROS teardown from holding the exit.

The per-node ROS glue (parameters, start-up matching, dropped inputs, stamp-matched
subscriptions) is :mod:`uav_msgs_py.node_support`'s; this module builds on it, never the reverse.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from uav_msgs_py.node_support import DropCounter, ForeignPublishers, GraphTimeoutError
from uav_msgs_py.params import ParameterError

__all__ = ["DDS_POLL_S", "EXIT_BAD_OUTPUT", "EXIT_BAD_PARAMETER", "EXIT_CALLBACK", "EXIT_GRAPH_TIMEOUT", "EXIT_OK",
           "EXIT_STALL", "EXECUTORS", "EXECUTOR_ENV", "FLUSH_S",
           "MEMBER_FAILED", "TEARDOWN_WATCHDOG_S", "GraphNode", "executor_kind", "make_executor", "run_node", "run_nodes",
           "steady_clock", "with_sim_time"]

#: Exit codes of the nodes (run_all maps them to messages).
EXIT_OK = 0
EXIT_BAD_PARAMETER = 2
EXIT_STALL = 3
EXIT_GRAPH_TIMEOUT = 4
EXIT_BAD_OUTPUT = 5  # a planner returned a goal or point of interest it must not (PlannerOutputError)

#: Seconds a node may spend in its ROS teardown before it exits anyway.
TEARDOWN_WATCHDOG_S = 5.0
#: The executors :func:`make_executor` builds, and the environment variable that chooses one.
EXECUTORS = ("events", "single")
EXECUTOR_ENV = "UAV_EXECUTOR"
#: Seconds a process of several nodes that ended cleanly waits for its last messages to be acknowledged.
FLUSH_S = 3.0
#: While the deliveries inside a process of several nodes keep its loop busy, the executor looks
#: at DDS's events (other processes' messages, timers) at most this often, s: a look with nothing
#: to do costs about as much as a dozen deliveries.  Once the process's own deliveries run out,
#: the loop waits on DDS and serves its events at once.
DDS_POLL_S = 0.02




def executor_kind(kind: str | None = None) -> str:
    """The executor :func:`make_executor` builds: ``kind``, else :data:`EXECUTOR_ENV` from the
    environment, else ``events``.

    Raises:
        ValueError: naming :data:`EXECUTOR_ENV` for a kind not in :data:`EXECUTORS`.
    """
    kind = kind or os.environ.get(EXECUTOR_ENV) or "events"
    if kind not in EXECUTORS:
        raise ValueError(f"{EXECUTOR_ENV} must be one of {', '.join(EXECUTORS)}, got {kind!r}")
    return kind


def make_executor(context: rclpy.context.Context | None = None, kind: str | None = None) -> Any:
    """The graph's executor (:func:`executor_kind`): ``events``, ``rclpy.experimental.EventsExecutor``
    (falling back, with a warning on stderr, to the SingleThreadedExecutor when it cannot be
    built), or ``single``, the SingleThreadedExecutor.

    Raises:
        ValueError: for another ``kind``.
    """
    if executor_kind(kind) == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor(context=context)
        except Exception as exc:  # noqa: BLE001 - any failure: fall back to the portable executor
            print(f"warning: the events executor could not be built ({exc}); using the "
                  f"SingleThreadedExecutor", file=sys.stderr, flush=True)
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
    """What :func:`run_node` and :func:`run_nodes` need of a node of the graph."""

    #: Set when the node wants the process to end (its exit code).
    exit_code: int | None

    def wait_ready(self) -> None:
        """Block until the node's peers are matched (before it subscribes to its inputs)."""

    def start(self) -> None:
        """Subscribe to the inputs and begin the node's work."""

    def destroy_node(self) -> None:
        """Release the node's endpoints."""

    def get_logger(self) -> Any:
        """The node's logger."""


def run_node(factory: Callable[[], GraphNode], args: Sequence[str] | None, *, sim_time: bool = True,
             name: str = "node") -> int:
    """``main()`` of every node: init, build, wait for the graph, start, spin until done.

    Returns the exit code: 0, or :data:`EXIT_BAD_PARAMETER` (a bad parameter, message on
    stderr), :data:`EXIT_GRAPH_TIMEOUT` (start-up matching timed out), or the node's own
    ``exit_code`` (the world's :data:`EXIT_STALL`, a planner's :data:`EXIT_BAD_OUTPUT`).
    SIGINT and SIGTERM end the node cleanly.  At exit a node that has a :class:`DropCounter`
    as ``drops`` prints its :meth:`DropCounter.summary_line` on stdout (``drops: {...}``).
    """
    return run_nodes([(name, factory)], args, sim_time=sim_time)


#: The line a process of several nodes (:func:`run_nodes`) prints on stderr when one of them
#: ends it with a failure (followed by ``: <exception>`` when a callback of the node raised);
#: run_all's supervisor reads it to name the node.
MEMBER_FAILED = "in-process node '{name}' exited with code {code}"
#: The exit code of a process of several nodes when a node's callback raised (a traceback's code).
EXIT_CALLBACK = 1


def run_nodes(factories: Sequence[tuple[str, Callable[[], GraphNode]]], args: Sequence[str] | None, *,
              sim_time: bool = True) -> int:
    """:func:`run_node` for several nodes in one process on one executor (a component container).

    The nodes are built in order (a bad parameter ends the process before any waits), then each
    waits for its peers and starts: one node in this thread, several concurrently, one thread
    each (a node's peers may be its neighbours in this process, whose input subscriptions exist
    only once they started; starts are serialised).  The executor spins every node until one of
    them ends (its ``exit_code``) or a signal arrives.  Several nodes: each one's drop summary
    line is prefixed by its name (``tracker: drops: {...}``), their messages to each other go
    through the process's :class:`uav_msgs_py.intra.IntraBus` (not serialised; on DDS only for
    subscribers in other processes; ``UAV_INTRA=0`` turns it off), a failure ends the process with
    the failing node's code and the :data:`MEMBER_FAILED` line on stderr (a callback that raises:
    its traceback, :data:`EXIT_CALLBACK`, and the line naming the node whose method is the
    innermost in the traceback, with the exception), and a clean end first waits (:data:`FLUSH_S` at most) until the subscribers acknowledged every reliable message.

    Args:
        factories: ``(node name, factory)`` pairs, in build order.
        args: rclpy's arguments (default ``sys.argv``).
        sim_time: default ``use_sim_time`` to true for every node (:func:`with_sim_time`).

    Returns:
        The exit code of the first node that failed (in build order when several end together),
        else :data:`EXIT_OK`; the codes are :func:`run_node`'s.
    """
    from uav_msgs_py import intra

    local = len(factories) > 1 and intra.configure_dds()  # before rclpy starts Fast DDS
    if len(factories) == 1:
        intra.unset_dds()  # a single node never runs with the profile (a child that inherited it)
    rclpy.init(args=with_sim_time(args) if sim_time else (list(sys.argv) if args is None else list(args)))
    context = rclpy.get_default_context()
    bus = None
    nodes: list[tuple[str, GraphNode]] = []
    where = [factories[0][0] if factories else "node"]  # the node an exception belongs to
    building = True
    code = EXIT_OK
    reason = ""  # what a node's callback raised
    executor = None
    try:
        if len(factories) > 1:  # the nodes must hear each other: through a bus, or through DDS
            bus = intra.attach(context, local)
        executor_kind()  # a bad UAV_EXECUTOR is a usage error, not a node's traceback
        for name, factory in factories:
            where[0] = name
            nodes.append((name, factory()))
        building = False
        executor = make_executor()
        for _, node in nodes:
            executor.add_node(node)
        _start_all(nodes, where)
        where[0] = ""  # from here on a failure is a node's exit_code (or a callback's traceback, which names it)
        profile_dir = os.environ.get("UAV_NODE_PROFILE")  # debugging: cProfile of the loop
        profiler = None
        if profile_dir:
            import cProfile

            profiler = cProfile.Profile()
            profiler.enable()
        try:
            poll_at = 0.0
            while rclpy.ok() and all(node.exit_code is None for _, node in nodes):
                if bus is not None and bus.spin_some():  # the process's own deliveries; DDS's in between
                    now = time.monotonic()
                    if now >= poll_at:
                        poll_at = now + DDS_POLL_S
                        executor.spin_once(timeout_sec=0)
                else:
                    executor.spin_once(timeout_sec=0.25)
        except ExternalShutdownException:
            raise
        except Exception as exc:
            if len(nodes) == 1:
                raise  # the traceback ends the node's own process, which names it
            where[0], code = _owner(exc, nodes), EXIT_CALLBACK
            traceback.print_exc()
            reason = f"{type(exc).__name__}: {exc}"
        finally:
            if profiler is not None and profile_dir:
                profiler.disable()
                profiler.dump_stats(os.path.join(profile_dir, f"{'+'.join(n for n, _ in factories)}.prof"))
        if code == EXIT_OK:
            code = _first_code(nodes, where)
        if len(nodes) > 1 and code == EXIT_OK:
            _flush(nodes, FLUSH_S)
    except (ParameterError, ParameterException, ValueError) as exc:
        if not building:
            if len(factories) > 1:
                code = EXIT_CALLBACK  # the traceback's exit code, for the MEMBER_FAILED line
            raise
        print(f"{where[0]}: error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_BAD_PARAMETER
    except intra.LocalEndpointsIgnoredError as exc:  # the process's, no node's
        print(f"error: {exc}", file=sys.stderr, flush=True)
        where[0] = ""
        code = EXIT_GRAPH_TIMEOUT
    except GraphTimeoutError as exc:
        print(f"{where[0]}: error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_GRAPH_TIMEOUT
    except (KeyboardInterrupt, ExternalShutdownException):
        code = _first_code(nodes, where)
    finally:
        several = len(factories) > 1
        for name, node in nodes:
            foreign = getattr(node, "foreign", None)
            if isinstance(foreign, ForeignPublishers):
                with contextlib.suppress(Exception):  # the context may be shut down already
                    foreign.check()  # a last look: who else published on the node's inputs
            drops = getattr(node, "drops", None)
            if isinstance(drops, DropCounter):  # one machine-readable line, read by run_all
                print(f"{name}: {drops.summary_line()}" if several else drops.summary_line(), flush=True)
        if several and code != EXIT_OK and where[0]:
            print(MEMBER_FAILED.format(name=where[0], code=code) + (f": {reason}" if reason else ""),
                  file=sys.stderr, flush=True)
        # Fast DDS rarely hangs in participant teardown (DESIGN.md): never let that hold the exit
        watchdog = threading.Timer(TEARDOWN_WATCHDOG_S, _hard_exit, args=(code,))
        watchdog.daemon = True
        watchdog.start()
        if executor is not None:
            with contextlib.suppress(Exception):  # best effort at exit
                executor.shutdown()
        for _, node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        if bus is not None:
            intra.uninstall()
        watchdog.cancel()
    return code


def _owner(exc: BaseException, nodes: Sequence[tuple[str, GraphNode]]) -> str:
    """The name of the node whose method is the innermost of ``exc``'s traceback (the node whose
    callback raised), else every node's name joined by ``+``."""
    by_id = {id(node): name for name, node in nodes}
    owner = ""
    tb = exc.__traceback__
    while tb is not None:
        owner = by_id.get(id(tb.tb_frame.f_locals.get("self")), owner)
        tb = tb.tb_next
    return owner or "+".join(name for name, _ in nodes)


def _flush(nodes: Sequence[tuple[str, GraphNode]], timeout_s: float) -> None:
    """Wait (at most ``timeout_s`` in all) until every reliable publisher of ``nodes`` has its
    messages acknowledged by its subscribers: a process of several nodes that ends with its
    last frame must not take the others' last messages down with it (a node of its own process
    lives on until run_all stops it)."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    for _, node in nodes:
        for pub in getattr(node, "publishers", ()):
            left = deadline - time.monotonic()
            if left <= 0:
                return
            with contextlib.suppress(Exception):  # best effort at exit
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))


def _first_code(nodes: Sequence[tuple[str, GraphNode]], where: list[str]) -> int:
    """The exit code of the first node (in order) that failed, its name into ``where[0]``; else
    :data:`EXIT_OK` (also when a node ended cleanly)."""
    for name, node in nodes:
        if node.exit_code:
            where[0] = name
            return node.exit_code
    return EXIT_OK


def _start_all(nodes: Sequence[tuple[str, GraphNode]], where: list[str]) -> None:
    """``wait_ready()`` then ``start()`` of every node: in this thread for one node, else one
    thread each, the starts serialised.  The first failure is re-raised here (its node's name
    into ``where[0]``) after the context is shut down, so that the other waits end too."""
    if len(nodes) == 1:
        where[0] = nodes[0][0]
        nodes[0][1].wait_ready()
        nodes[0][1].start()
        return
    lock = threading.Lock()
    errors: list[tuple[str, BaseException]] = []

    def ready(name: str, node: GraphNode) -> None:
        try:
            node.wait_ready()
            with lock:
                if not errors:
                    node.start()
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            with lock:
                errors.append((name, exc))
            rclpy.try_shutdown()  # every other wait ends (rclpy.ok() is False)

    threads = [threading.Thread(target=ready, args=(n, node), name=f"ready-{n}", daemon=True) for n, node in nodes]
    for t in threads:
        t.start()
    for t in threads:
        while t.is_alive():
            t.join(timeout=0.1)
    if errors:
        where[0], exc = errors[0]
        raise exc


def _hard_exit(code: int) -> None:
    """End the process at once with ``code`` (the teardown watchdog), stdout and stderr flushed."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
