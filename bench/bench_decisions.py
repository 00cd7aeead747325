"""Cost of one decision of the paper's decision layer, in milliseconds.

``run()`` times, for 5 targets (the paper's scenario) and 100 targets (a scale-out check):

* ``dwg_mpc_<n>_ms``: one :class:`uav_planner.dwg_mpc.DwgMpcManager` decision (``choose`` at a
  decision time: DWG (17), candidates, batched FOV test, MPC criterion (18));
* ``method2_<n>_ms``: one :class:`uav_planner.paths.Method2Planner` plan (``plan`` at a plan
  time: the two-step cost (19)-(23) over every ordered pair);

each the median over repeats of single calls timed with ``time.perf_counter`` (every call is a
full decision: the clock handed to the policy advances by one decision period per call).  The
targets the design sets are returned beside them (``*_limit_ms``) with ``*_ok`` flags.

Tracks are synthetic but shaped like the tracker's: positions uniform in the ``paper`` block,
covariances from :func:`uav_tracker.ekf.initial_state` (the range state correlated with the
position) scaled per track, so the FOV test, the DWG and the pair costs see realistic spreads.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_planner.dwg_mpc import DwgMpcManager
from uav_planner.paths import Method2Planner
from uav_planner.policy import PlanningContext
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.tracks import initial_state

SIZES = (5, 100)
LIMITS_MS = {"dwg_mpc_5": 1.0, "dwg_mpc_100": 20.0, "method2_5": 20.0, "method2_100": 20.0}


def _context() -> PlanningContext:
    """The ``paper`` scenario's values (built here so the benchmark needs no scenario file)."""
    cam = CameraModel(math.radians(30.0), 640, 640, 250.0, 2.0)
    ekf = EkfConfig(0.1, 1.0, (0.21, 0.21, 0.40), (math.radians(1.0), math.radians(1.0), math.radians(2.0)),
                    math.hypot(2.0 / cam.focal_px, math.radians(0.5)), 0.1)
    return PlanningContext(cam, ekf, 13.0, 100.0, 1.0, 2.0, 0.25 * cam.fov_rad, 0.1)


def _scene(n: int, seed: int = 0) -> tuple[TrackArrays, NavState]:
    rng = np.random.default_rng(seed)
    nav = NavState(0.0, np.array([20.0, -30.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.05, 0.01, 0.3)
    p = rng.uniform(-250.0, 250.0, (n, 2))
    v = rng.normal(0.0, 5.0, (n, 2))
    x, P = initial_state(p, v, 20.0, 2.0, nav.p_ned_m)
    P *= rng.uniform(0.05, 3.0, n)[:, None, None]
    return TrackArrays(0.0, np.arange(n, dtype=np.int64), x, P, np.full(n, -np.inf)), nav


def _median_ms(call: Callable[[float], object], repeats: int) -> float:
    """Median wall time of ``repeats`` single calls ``call(t)``, t advancing a decision period."""
    call(0.0)  # warm-up (first decisions allocate)
    times = []
    for k in range(1, repeats + 1):
        t0 = time.perf_counter()
        call(float(k))
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def _choose(manager: DwgMpcManager, tracks: TrackArrays, nav: NavState, t_s: float) -> object:
    return manager.choose(tracks, nav, t_s)


def _plan(planner: Method2Planner, tracks: TrackArrays, nav: NavState, poi: np.ndarray, t_s: float) -> object:
    return planner.plan(tracks, nav, poi, t_s)


def run() -> dict:
    """Time one gimbal-manager decision and one Method-2 plan for 5 and 100 targets.

    Returns:
        A flat dict: ``dwg_mpc_5_ms``, ``dwg_mpc_100_ms``, ``method2_5_ms``, ``method2_100_ms``
        (medians, ms), each with its ``*_limit_ms`` and ``*_ok``, and ``repeats``.
    """
    ctx = _context()
    out: dict = {}
    repeats = 300
    for n in SIZES:
        tracks, nav = _scene(n)
        manager = DwgMpcManager(ctx)
        planner = Method2Planner(ctx)
        poi = np.array([0.0, 0.0, 0.0])
        out[f"dwg_mpc_{n}_ms"] = _median_ms(partial(_choose, manager, tracks, nav), repeats)
        out[f"method2_{n}_ms"] = _median_ms(partial(_plan, planner, tracks, nav, poi), repeats)
        assert manager.stats["decisions"] == repeats + 1 and planner.stats["plans"] == repeats + 1
    for key, limit in LIMITS_MS.items():
        out[f"{key}_ms"] = round(out[f"{key}_ms"], 4)
        out[f"{key}_limit_ms"] = limit
        out[f"{key}_ok"] = out[f"{key}_ms"] < limit
    out["repeats"] = repeats
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
