"""The DDS hop floor: a ring of minimal relay processes, the graph's executor, QoS and start-up.

    python -m bench.relay_node --index I --size N [--loops L]

Process 0 (the head) publishes ``/relay/r0`` stamped with the loop count and waits for the
same stamp on ``/relay/r<N>``; process ``i > 0`` republishes every ``/relay/r<i-1>`` message on
``/relay/r<i>`` (the last one on ``/relay/r<N>``).  So one loop is N hops, N processes, as one
lockstep frame of the graph is (world -> sensor -> tracker -> manager -> planner -> world),
without any of the graph's work.  The head prints one JSON line: ``{"loops_per_s": ...}``.
Messages are ``geometry_msgs/PointStamped`` with :data:`uav_msgs_py.qos.DATA_QOS`, the
graph's per-frame profile; the executor is :func:`uav_msgs_py.node_runner.make_executor`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.node import Node

from uav_msgs_py import qos
from uav_msgs_py.node_runner import make_executor
from uav_msgs_py.node_support import wait_for_matches


def main(argv: list[str] | None = None) -> int:
    """Run one process of the relay ring (the head prints the loops per second).

    Args:
        argv: command-line arguments (ROS arguments included); None: ``sys.argv``.

    Returns:
        The process exit code.
    """
    from rclpy.utilities import remove_ros_args

    raw = sys.argv if argv is None else ["relay_node", *argv]
    ap = argparse.ArgumentParser(prog="python -m bench.relay_node")
    ap.add_argument("--index", type=int, required=True)
    ap.add_argument("--size", type=int, required=True)
    ap.add_argument("--loops", type=int, default=2000)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args(remove_ros_args(raw)[1:])
    rclpy.init(args=raw)
    node = Node(f"relay{args.index}")
    head = args.index == 0
    sub_topic = f"/relay/r{args.size - 1 if head else args.index - 1}"
    pub = node.create_publisher(PointStamped, f"/relay/r{args.index}", qos.DATA_QOS)
    state = {"loop": 0, "t0": 0.0, "t1": 0.0}

    def on_msg(msg: PointStamped) -> None:
        if not head:
            pub.publish(msg)
            return
        if msg.header.stamp.sec != state["loop"]:
            return  # a duplicate of the start-up token
        state["loop"] += 1
        if state["loop"] == 100:  # warm-up done
            state["t0"] = time.perf_counter()
        if state["loop"] >= args.loops + 100:
            state["t1"] = time.perf_counter()
            return
        msg.header.stamp.sec = state["loop"]
        pub.publish(msg)

    sub = node.create_subscription(PointStamped, sub_topic, on_msg, qos.DATA_QOS)
    executor = make_executor()
    executor.add_node(node)
    try:
        wait_for_matches({pub.topic_name: (pub, 1)}, {sub.topic_name: (sub, 1)}, timeout_s=args.timeout)
        if head:
            # the first token may be lost while a relay further on is still matching: resend it
            # until it comes round (duplicates are ignored by stamp); the loop is timed after warm-up
            deadline = time.monotonic() + args.timeout
            sent = -1.0
            while not state["t1"] and time.monotonic() < deadline:
                if state["loop"] == 0 and time.monotonic() - sent > 1.0:
                    pub.publish(PointStamped())
                    sent = time.monotonic()
                executor.spin_once(timeout_sec=0.1)
            ok = bool(state["t1"])
            rate = args.loops / (state["t1"] - state["t0"]) if ok else 0.0
            print(json.dumps({"loops_per_s": rate, "ok": ok}), flush=True)
        else:
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.25)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
