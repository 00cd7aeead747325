"""Several graph nodes in one process on one executor, as a ROS component container would.

    python -m bringup.container --node NAME PKG.MODULE:CLASS [--ros-args -r __node:=NAME -p ...] \\
        [--node NAME2 PKG.MODULE2:CLASS2 [--ros-args ...]] ...

Each ``--node`` is one component: its name, its class (a ``rclpy.node.Node`` subclass whose
constructor takes rclpy's ``Node`` keyword arguments) and that node's own ROS arguments, the
same ones its own process would take after ``python -m PKG.MODULE``; they reach the node as its
``cli_args`` and apply to it alone.  No global ``use_sim_time`` is set: each node says its own
(the world runs on the wall clock, the others on ``/clock``).  The nodes run through
:func:`uav_msgs_py.node_runner.run_nodes`: built in order, their start-up waits concurrent,
one executor; what one node publishes reaches the others in the process without DDS or
serialisation (:mod:`uav_msgs_py.intra`: the message object, in publishing order, with the
topic's QoS; DDS carries it only to subscribers in other processes; ``UAV_INTRA=0`` in the
environment turns this off).  The process exits with the first failing node's code (the line
:data:`uav_msgs_py.node_runner.MEMBER_FAILED` on stderr names it) and prints one
``NAME: drops: {...}`` line per node; every node's log lines carry its name.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

#: The option that opens each component on the command line.
NODE_OPTION = "--node"


@dataclass(frozen=True)
class Component:
    """One node of a container: its name, its class (``pkg.module:Class``) and its ROS arguments."""

    name: str
    target: str
    ros_args: tuple[str, ...] = ()


class ContainerUsageError(ValueError):
    """A container command line that does not parse, or a class that cannot be loaded."""


def component_argv(components: Sequence[Component]) -> list[str]:
    """The container's arguments for ``components`` (the inverse of :func:`parse_components`)."""
    out: list[str] = []
    for c in components:
        out += [NODE_OPTION, c.name, c.target, *c.ros_args]
    return out


def parse_components(argv: Sequence[str]) -> list[Component]:
    """``--node NAME pkg.module:Class [ros args...]`` repeated -> the components, in order.

    Raises:
        ContainerUsageError: without a component, or for a ``--node`` lacking its name or class.
    """
    argv = list(argv)
    if not argv or argv[0] != NODE_OPTION:
        raise ContainerUsageError(f"usage: python -m bringup.container {NODE_OPTION} NAME pkg.module:Class "
                                  f"[--ros-args ...] [{NODE_OPTION} ...]")
    out: list[Component] = []
    starts = [i for i, a in enumerate(argv) if a == NODE_OPTION] + [len(argv)]
    for i, j in zip(starts, starts[1:]):
        part = argv[i + 1:j]
        if len(part) < 2 or ":" not in part[1]:
            raise ContainerUsageError(f"{NODE_OPTION} needs NAME pkg.module:Class, got {' '.join(part)!r}")
        out.append(Component(part[0], part[1], tuple(part[2:])))
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        raise ContainerUsageError(f"node names must differ: {', '.join(names)}")
    return out


def member_drops(text: str, name: str) -> dict[str, dict[str, int]] | None:
    """Node ``name``'s drop counts from a container's log (its ``NAME: drops: {...}`` line), or
    None when the log has no such line (:func:`bringup.drops.parse_drops`)."""
    from bringup.drops import parse_drops

    prefix = f"{name}: "
    return parse_drops("\n".join(line for line in text.splitlines() if line.startswith(prefix)))


def load_class(target: str) -> Any:
    """The class of ``pkg.module:Class``.

    Raises:
        ContainerUsageError: when the module or the class does not exist.
    """
    module, _, cls = target.partition(":")
    try:
        return getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError) as exc:
        raise ContainerUsageError(f"cannot load {target!r}: {exc}") from None


def run_components(components: Sequence[Component]) -> int:
    """Run the components in this process (:func:`uav_msgs_py.node_runner.run_nodes`); the exit code.

    Raises:
        ContainerUsageError: when a class cannot be loaded (before rclpy starts).
    """
    from uav_msgs_py import node_runner

    classes = [load_class(c.target) for c in components]

    def factory(cls: Any, c: Component) -> Any:
        return lambda: cls(cli_args=list(c.ros_args))

    return node_runner.run_nodes([(c.name, factory(cls, c)) for cls, c in zip(classes, components)], [sys.argv[0]],
                                 sim_time=False)


def main(argv: list[str] | None = None) -> int:
    """``python -m bringup.container``: exit code 2 and one line for a bad command line."""
    try:
        return run_components(parse_components(sys.argv[1:] if argv is None else argv))
    except ContainerUsageError as exc:
        print(f"container: error: {exc}", file=sys.stderr, flush=True)
        return 2


if __name__ == "__main__":
    sys.exit(main())
