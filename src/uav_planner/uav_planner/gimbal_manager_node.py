"""gimbal_manager_node: where the camera looks, the manager half of a policy (``--planner``).

Subscribes ``/<uav>/tracks`` and ``/<uav>/nav``; publishes ``/<uav>/gimbal/point_of_interest``
(``map``), one per tracks message, stamped like it: ``poi_k = manager.choose(tracks_k, nav_k,
t_k)``, the in-process pipeline's call.  The policy is ``make_policy(planner, ctx).manager``
with ``planner`` a registered name (``baseline``, ``method1``, ``method2``, ...) or
``package.module:Class``; the :class:`~uav_planner.policy.PlanningContext` is built from
parameters (``camera.*``, ``ekf.*`` and the platform values; run_all fills them from the
scenario), so this package never reads a scenario file.

The manager and the path planner of a policy run in two processes: a policy whose planner
reads its manager's state in memory cannot be split this way (none of the registered ones
does; their only coupling is the point of interest, which travels on the topic).

    python -m uav_planner.gimbal_manager_node --ros-args -p planner:=method2
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from uav_msgs_py import conversions as cv
from uav_msgs_py import node_support as ns
from uav_msgs_py import qos, topics
from uav_msgs_py.geometry.camera import CameraModel

from uav_planner.policy import PlanningContext, Policy, PolicyError, make_policy
from uav_tracker.tracker_node import declare_ekf_config


#: Descriptions and defaults (the ``paper`` scenario) of the platform values of a PlanningContext.
_CONTEXT_PARAMETERS: dict[str, tuple[str, float]] = {
    "uav_speed_mps": ("airspeed V_a, m/s", 13.0),
    "altitude_m": ("flight altitude above the ground, m", 100.0),
    "decision_period_s": ("gimbal re-decision period, s", 1.0),
    "slew_time_s": ("how long a gimbal pose change blinds the camera, s", 2.0),
    "slew_threshold_rad": ("re-aim angle above which a move is a pose change, rad", 0.25 * math.radians(30.0)),
    "frame_period_s": ("sensor frame period Ts, s", 0.1),
    "area_half_width_m": ("half width of the square operating area centred on the origin, m", 250.0),
}


def _optional(f: dataclasses.Field[Any]) -> bool:
    return f.default is None


def declare_planning_context(node: Node) -> PlanningContext:
    """Declare the parameters of a :class:`PlanningContext` (defaults: the ``paper`` scenario).

    ``camera.*`` and ``ekf.*`` build its camera model and noise model; every other field of
    the dataclass is one double parameter of the same name.  A field that may be ``None``
    (unknown) takes a negative value for ``None``.
    """
    f = ns.declare_float
    camera = CameraModel(
        fov_rad=f(node, "camera.fov_rad", math.radians(30.0), "full field of view, rad", 1e-6, math.pi - 1e-6),
        width_px=ns.declare_int(node, "camera.width_px", 640, "image width, px", 1),
        height_px=ns.declare_int(node, "camera.height_px", 640, "image height, px", 1),
        range_m=f(node, "camera.range_m", 250.0, "largest slant range of a detection, m", 1e-6),
        pixel_sigma_px=f(node, "camera.pixel_sigma_px", 2.0, "1-sigma pixel noise, px", 0.0),
    )
    values: dict[str, Any] = {"camera": camera, "ekf": declare_ekf_config(node)}
    for fld in dataclasses.fields(PlanningContext):
        if fld.name in values:
            continue
        desc, default = _CONTEXT_PARAMETERS.get(fld.name, (f"PlanningContext.{fld.name} (uav_planner.policy)", 0.0))
        if _optional(fld):
            v = f(node, fld.name, default, desc + "; negative: unknown (None)", -1.0)
            values[fld.name] = None if v < 0.0 else v
        else:
            values[fld.name] = f(node, fld.name, default, desc, 0.0)
    return PlanningContext(**values)


def declare_policy(node: Node) -> Policy:
    """The ``planner`` parameter and the context parameters: the policy they name.

    Raises:
        ns.ParameterError: for an unknown planner or one that cannot be loaded.
    """
    name = ns.declare_str(node, "planner", "baseline",
                          "policy: a registered name (baseline, method1, method2, ...) or package.module:Class")
    ctx = declare_planning_context(node)
    try:
        return make_policy(name, ctx)
    except PolicyError as exc:
        raise ns.ParameterError(f"parameter 'planner': {exc}") from None


class GimbalManagerNode(Node):
    """The gimbal manager of one UAV (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("gimbal_manager", **kwargs)
        self.policy = declare_policy(self)
        self.manager = self.policy.manager
        self.uav, self.mode, self.startup_timeout_s, self.wait_subscribers = ns.declare_common(self)
        self.exit_code: int | None = None
        self.drops = ns.DropCounter(self)
        self.sync = ns.StampSync(("tracks", "nav"))
        self.t_poi = topics.point_of_interest_topic(self.uav)
        self.pub_poi = self.create_publisher(PointStamped, self.t_poi, qos.DATA_QOS)

    def wait_ready(self) -> None:
        n = self.wait_subscribers.get(self.t_poi, 1)
        ns.wait_for_matches({self.t_poi: (self.pub_poi, n)}, timeout_s=self.startup_timeout_s)

    def start(self) -> None:
        self.t_tracks, self.t_nav = topics.tracks_topic(self.uav), topics.nav_topic(self.uav)
        ns.subscribe_synced(self, self.drops, self.sync, "tracks", PointCloud2, self.t_tracks,
                            cv.stamped_tracks_from_msg, self._advance, qos.DATA_QOS)
        # raw: decoded straight from the CDR, as nav_from_msg would (~5x faster)
        ns.subscribe_synced(self, self.drops, self.sync, "nav", Odometry, self.t_nav, cv.nav_from_cdr,
                            self._advance, qos.DATA_QOS, raw=True)

    def _advance(self) -> None:
        for key, f in self.sync.pop_ready():
            t_s = cv.time_ns_to_s(key)
            poi = self.manager.choose(f["tracks"], f["nav"], t_s)
            self.pub_poi.publish(cv.point_to_msg(poi, t_s))


def main(args: list[str] | None = None) -> int:
    return ns.run_node(GimbalManagerNode, args, name="gimbal_manager")


if __name__ == "__main__":
    raise SystemExit(main())
