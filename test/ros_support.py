"""What ROS tests share: DDS domain ids without collision, a private Context with an executor,
bounded spinning, and the environment of a child process (run_all, a node).

Not a test module (no ``test_`` prefix); test files import it by name (``test/`` is on the path).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import rclpy
from rclpy.node import Node

from bringup import domains
from uav_msgs_py import node_runner

ROOT = Path(__file__).resolve().parent.parent
MAX_DOMAIN = domains.MAX_DOMAIN_ID


#: The id the last block of this process held: the next one differs, so a new graph never meets
#: the participants of the previous one while they shut down.
_LAST: set[int] = set()


@contextmanager
def domain_id() -> Iterator[int]:
    """A DDS domain id that no other process uses until the block ends: the lock files of
    :mod:`bringup.domains`, the same ones run_all takes, so a test and a run_all never share one."""
    lease = domains.allocate(1, MAX_DOMAIN, exclude=set(_LAST))
    _LAST.clear()
    _LAST.add(lease.domain_id)
    try:
        yield lease.domain_id
    finally:
        lease.release()


@contextmanager
def leased_context() -> Iterator[rclpy.Context]:
    """A private Context on a leased domain (:func:`domain_id`), shut down when the block ends."""
    with domain_id() as d:
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=d)
        try:
            yield ctx
        finally:
            rclpy.try_shutdown(context=ctx)


@contextmanager
def private_graph(domain: int) -> Iterator[tuple[rclpy.Context, Any, list[Node]]]:
    """A private Context on ``domain``, an executor on it, and a list of nodes destroyed (and
    the context shut down) when the block ends."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    ex = node_runner.make_executor(ctx)
    nodes: list[Node] = []
    try:
        yield ctx, ex, nodes
    finally:
        for n in nodes:
            n.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)


def spin_until(executor: Any, cond: Callable[[], bool], timeout_s: float = 30.0) -> bool:
    """Spin ``executor`` until ``cond()`` holds (True) or ``timeout_s`` passed (``cond()``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        executor.spin_once(timeout_sec=0.02)
    return cond()


def child_env(domain: int | None = None) -> dict[str, str]:
    """The environment of a child process: this one's, discovery on localhost, the checkout on
    ``PYTHONPATH`` and, when given, ``ROS_DOMAIN_ID``."""
    env = dict(os.environ)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    return env
