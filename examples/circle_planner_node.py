"""A path planner of your own: circle the origin at 150 m (run with ``run_all --no-planner``).

The contract: subscribe ``/<uav>/tracks`` (+ ``/<uav>/nav``), publish one ``/<uav>/goal`` per
tracks message, stamped like it.    python examples/circle_planner_node.py
The names are relative to the node's namespace, ``/uav0`` unless remapped: a team's UAV
``uav1`` (``run_all --scenario team2 --no-planner uav1``) is
``python examples/circle_planner_node.py --ros-args -r __ns:=/uav1``.
"""
import math

import rclpy
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from uav_msgs_py import topics
from uav_msgs_py.node_support import wait_for_matches
from uav_msgs_py.qos import DATA_QOS
from uav_msgs_py.wire.readers import nav_from_msg, time_from_msg
from uav_msgs_py.wire.writers import point_to_msg

RADIUS_M, LEAD_RAD = 150.0, 0.6


class CirclePlanner(Node):
    """Sends a goal on the 150 m circle round the origin, a little ahead of the UAV, per tracks message."""

    def __init__(self) -> None:
        super().__init__("circle_planner", namespace=topics.uav_namespace())  # -r __ns:=/uav1 moves it
        self.nav = None
        self.pub = self.create_publisher(PointStamped, topics.GOAL, DATA_QOS)
        self.create_subscription(Odometry, topics.NAV, self.on_nav, DATA_QOS)
        self.create_subscription(PointCloud2, topics.TRACKS, self.on_tracks, DATA_QOS)

    def on_nav(self, msg: Odometry) -> None:
        """Keeps the latest navigation solution."""
        self.nav = nav_from_msg(msg)

    def on_tracks(self, msg: PointCloud2) -> None:
        """One goal per tracks message, stamped like it (the lockstep world waits for it)."""
        n, e = (0.0, 0.0) if self.nav is None else self.nav.p_ned_m[:2]
        bearing = math.atan2(e, n) + LEAD_RAD  # a point ahead on the circle: fly round it
        goal = [RADIUS_M * math.cos(bearing), RADIUS_M * math.sin(bearing), 0.0]
        self.pub.publish(point_to_msg(goal, time_from_msg(msg.header.stamp)))


def main() -> None:
    """Runs the node until Ctrl-C or the graph's shutdown."""
    rclpy.init()
    node = CirclePlanner()
    try:
        # a goal sent before the world's subscription has matched this publisher is lost (and the
        # lockstep world then waits for it): wait for the world by name, as the graph's planner does
        wait_for_matches({node.pub.topic_name: (node.pub, ("world",))}, timeout_s=600.0, node=node)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == "__main__":
    main()
