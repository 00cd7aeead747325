"""One `holdall` decision (gimbal manager + path planner) for 5 and 50 targets, and its pipeline.

Figures (medians over repeated frames, measured in this run):

* ``decision_ms_5`` / ``decision_ms_50``: ``manager.choose`` + ``planner.plan`` per frame, with
  every target unseen for 5-20 s (full hypothesis sets, miss evidence every frame, a new
  focus chosen every few frames, no slew or cached plan skipping the work: the worst frame,
  every frame); targets: under 2 ms and 20 ms.
* ``method1_decision_ms_5``: the paper's manager on the same tracks, for scale.
* ``pipeline_fps_holdall`` beside ``pipeline_fps_method1``: frames per second of 100 s of
  `paper` (best of 2), and their ratio; target: holdall above 2,000 frames/s (which
  ``holdall-v2`` meets and ``holdall``'s 300 particles miss: the README's benchmark table).
* ``decision_ms_5_v2`` and ``pipeline_fps_holdall_v2``: the same for ``holdall-v2`` (100 particles
  per target instead of 300), and ``holdall_over_v2_fps``.
* ``pipeline_fps_holdall_v3`` and ``holdall_over_v3_fps``: the pipeline of ``holdall-v3`` (the
  same decisions' code without the tracker's negative information and particle estimate).
* ``pipeline_fps_holdall_v4`` and ``holdall_over_v4_fps``: the pipeline of ``holdall-v4`` (the
  previous release's ``holdall``: ``holdall`` without the tracker's particle estimate), so the
  ratio is the particle estimate's cost.
"""

from __future__ import annotations

import json
import time

import numpy as np

from uav_geoloc_sim.components import planning_context
from uav_geoloc_sim.pipeline import run_pipeline
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_planner.policy import make_policy


def _tracks(n: int, t: float, rng: np.random.Generator) -> TrackArrays:
    p = rng.uniform(-200, 200, (n, 2))
    v = rng.normal(0, 3.5, (n, 2))
    x = np.column_stack([p, v, np.full(n, 160.0)])
    sig = rng.uniform(5, 40, n)
    P = np.zeros((n, 5, 5))
    P[:, 0, 0] = P[:, 1, 1] = sig**2
    P[:, 2, 2] = P[:, 3, 3] = 1.0
    P[:, 4, 4] = 25.0
    return TrackArrays(t, np.arange(n), x, P, t - rng.uniform(5, 20, n))


def _decision_ms(planner: str, n: int, frames: int = 60) -> float:
    ctx = planning_context(load_scenario("paper"))
    policy = make_policy(planner, ctx)
    rng = np.random.default_rng(n)
    base = _tracks(n, 0.0, rng)
    times = []
    for k in range(frames):
        t = 30.0 + 0.1 * k
        tracks = TrackArrays(t, base.ids, base.x, base.P, base.last_seen_s + 30.0)
        nav = NavState(t, np.array([10.0, -5.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.2, 0.0, 0.5)
        # a full decision every frame: no slew holds the command, no cached plan
        if hasattr(policy.manager, "blind_until_s"):
            policy.manager.blind_until_s = -np.inf
        if hasattr(policy.planner, "_next_plan_s"):
            policy.planner._next_plan_s = -np.inf
        t0 = time.perf_counter()
        poi = policy.manager.choose(tracks, nav, t)
        policy.planner.plan(tracks, nav, poi, t)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def _fps(planner: str) -> float:
    s = load_scenario("paper")
    return max(r.frames / r.wall_s for r in (run_pipeline(s, 1, planner) for _ in range(2)))


def run() -> dict:
    """Measure the ``holdall`` decision time and pipeline speed beside ``method1`` (see the module docstring).

    Returns:
        The figures by name, with their targets.
    """
    d5, d50 = _decision_ms("holdall", 5), _decision_ms("holdall", 50)
    m5, v5 = _decision_ms("method1", 5), _decision_ms("holdall-v2", 5)
    fps_h, fps_m, fps_v, fps_3, fps_4 = (_fps(p) for p in ("holdall", "method1", "holdall-v2", "holdall-v3",
                                                            "holdall-v4"))
    return {
        "decision_ms_5": round(d5, 3), "decision_ms_5_target": 2.0,
        "decision_ms_50": round(d50, 3), "decision_ms_50_target": 20.0,
        "method1_decision_ms_5": round(m5, 3),
        "pipeline_fps_holdall": round(fps_h, 1), "pipeline_fps_holdall_target": 2000,
        "pipeline_fps_method1": round(fps_m, 1),
        "holdall_over_method1_fps": round(fps_h / fps_m, 3),
        "decision_ms_5_v2": round(v5, 3), "pipeline_fps_holdall_v2": round(fps_v, 1),
        "holdall_over_v2_fps": round(fps_h / fps_v, 3),
        "pipeline_fps_holdall_v3": round(fps_3, 1), "holdall_over_v3_fps": round(fps_h / fps_3, 3),
        "pipeline_fps_holdall_v4": round(fps_4, 1), "holdall_over_v4_fps": round(fps_h / fps_4, 3),
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
