"""The paper's two decision layers, registered by name (imported by :mod:`uav_planner.policy`).

* ``method1``: the DWG (17) + MPC (18) gimbal manager with the crude planner that flies toward
  where the gimbal points (the paper's "Method 1").
* ``method2``: the same manager with the two-step path planner of Eqs. (19)-(23) ("Method 2").

Importing this module also makes :class:`~uav_planner.dwg_mpc.DwgMpcManager` the manager that a
user's ``--planner package.module:Class`` path planner is paired with.
"""

from __future__ import annotations

from uav_planner.dwg_mpc import DwgMpcManager
from uav_planner.paths import Method2Planner
from uav_planner.policy import (
    FlyToPoiPlanner,
    PlanningContext,
    Policy,
    register,
    set_default_manager,
)


@register("method1")
def method1(ctx: PlanningContext) -> Policy:
    """DWG + MPC gimbal manager, Eqs. (17)-(18); the UAV flies toward the point of interest."""
    return Policy("method1", DwgMpcManager(ctx), FlyToPoiPlanner(ctx))


@register("method2")
def method2(ctx: PlanningContext) -> Policy:
    """DWG + MPC gimbal manager, Eqs. (17)-(18); the two-step path planner, Eqs. (19)-(23)."""
    return Policy("method2", DwgMpcManager(ctx), Method2Planner(ctx))


set_default_manager(DwgMpcManager)
