"""The in-process pipeline and the batched EKF: speed and memory.

Figures (each measured in this run):

* ``pipeline_fps``: frames per second of ``run_pipeline`` on ``paper`` (100 s, best of 3), and
  ``realtime_factor`` = fps / 10 Hz; target at least 5,000 fps (500x real time).
* ``team3_fps``: frames per second of ``run_team_pipeline`` on ``team3`` (three aircraft, each its
  own sensor, team tracker and decisions), per policy (:data:`TEAM_POLICIES`: ``none``, the
  floor: the world, the sensors, the link, the trackers predicting and the scoring, no camera
  and no decision; ``method2`` per aircraft, ``team-holdall``, the best team policy before this
  release's and the best team policy, whose trackers estimate the GPS biases),
  :data:`TEAM_DURATION_S` after a short
  warm-up, best of 3; issue 11's goal
  is at least 1,000 fps.  ``team3_fps_cpu`` is the same in frames per CPU-second of the process
  (``time.process_time``: what other work on a shared machine takes away counts less), and
  ``team3_fps_cpu_over_target`` its ratio to the goal (above 1: met).
* ``ekf_1000_ms``: one batched predict + update over 1,000 targets, ms per frame (target < 2 ms),
  beside ``ekf_1000_loop_ms``, the same filters run one target at a time (the batched/loop
  ratio is what batching buys).
* ``peak_rss_mb``: peak RSS of a fresh process running 100 s of ``paper`` (target < 300 MB).
* ``flat_memory``: RSS of a 1,000-target run sampled over 10,000 frames without history: the
  growth between the 2,000th and the last frame (target: flat, a few MB at most).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from typing import Any

import numpy as np

from uav_geoloc_sim.components import ekf_config
from uav_geoloc_sim.pipeline import run_pipeline, run_team_pipeline
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState
from uav_tracker.track_bank import TrackBank
from uav_tracker.tracks import initial_state


def _pipeline_fps() -> float:
    s = load_scenario("paper")
    best = 0.0
    for _ in range(3):
        r = run_pipeline(s, seed=1, planner="baseline")
        best = max(best, r.frames / r.wall_s)
    return best


#: The team runs' length, s (and their warm-up's).
TEAM_DURATION_S = 30.0
TEAM_WARMUP_S = 3.0
#: The floor (``none``), ``method2`` per aircraft, ``team-holdall`` and the best team policies
#: (README, "A team of UAVs").
TEAM_POLICIES = ("none", "method2", "team-holdall", "team-holdall+lookahead2+soft5+pest",
                 "team-holdall+lookahead2+soft5+pest+bias")
#: Issue 11's goal for the in-process team3 run, frames per second.
TEAM_FPS_TARGET = 1000


def _team_fps(planner: str) -> tuple[float, float]:
    """Frames per wall second and per CPU-second of the team3 run of ``planner``, each the best of 3."""
    s = load_scenario("team3")
    run_team_pipeline(s, 1, planner=planner, duration_s=TEAM_WARMUP_S)
    best, best_cpu = 0.0, 0.0
    for _ in range(3):
        c0 = time.process_time()
        r = run_team_pipeline(s, 1, planner=planner, duration_s=TEAM_DURATION_S)
        cpu = time.process_time() - c0
        best = max(best, r.frames / r.wall_s)
        best_cpu = max(best_cpu, r.frames / cpu if cpu > 0.0 else math.inf)
    return best, best_cpu


def _bank(n: int, rng: np.random.Generator) -> tuple[TrackBank, NavState]:
    s = load_scenario("paper")
    nav = NavState(0.0, np.array([0.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.1, 0.0, 0.3)
    x, P = initial_state(rng.uniform(-100, 100, (n, 2)), rng.normal(0, 3, (n, 2)), 20.0, 2.0, nav.p_ned_m)
    return TrackBank(np.arange(n), x, P, 0.0, ekf_config(s), 1194.0), nav


def _ekf_ms(n: int, frames: int, one_at_a_time: bool) -> float:
    rng = np.random.default_rng(0)
    eps = rng.uniform(-200, 200, (n, 2))
    gim = GimbalState(0.0, 0.2, 1.1, True)
    if one_at_a_time:
        banks = [_bank(1, np.random.default_rng(i)) for i in range(n)]
        t0 = time.perf_counter()
        for k in range(1, frames + 1):
            for i, (b, nav) in enumerate(banks):
                b.predict_to(0.1 * k, nav)
                b.update(Detections(0.1 * k, np.array([0]), eps[i:i + 1]), nav, gim)
        return (time.perf_counter() - t0) / frames * 1e3
    bank, nav = _bank(n, rng)
    ids = np.arange(n)
    t0 = time.perf_counter()
    for k in range(1, frames + 1):
        bank.predict_to(0.1 * k, nav)
        bank.update(Detections(0.1 * k, ids, eps), nav, gim)
    return (time.perf_counter() - t0) / frames * 1e3


# VmHWM, not ru_maxrss: the child is forked from this (large) process and ru_maxrss keeps the
# parent's peak across exec; the high-water mark of the new address space does not
_RSS_CHILD = r"""
import json
from uav_geoloc_sim.pipeline import run_pipeline, run_team_pipeline
from uav_geoloc_sim.scenario import load_scenario
run_pipeline(load_scenario("paper"), seed=1, planner="baseline", record=True)
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM:")][0].split()[1]
print(json.dumps({"peak_rss_mb": int(hwm) / 1024}))
"""

_FLAT_CHILD = r"""
import dataclasses, json, psutil
from uav_geoloc_sim import pipeline, scoring
from uav_geoloc_sim.scenario import load_scenario
s = load_scenario("paper")
s = dataclasses.replace(s, targets=dataclasses.replace(s.targets, count=1000))
samples = []
proc = psutil.Process()
orig = scoring.ErrorSums.add
def add(self, *a):
    orig(self, *a)
    if self.frames % 1000 == 0:
        samples.append((self.frames, proc.memory_info().rss / 2**20))
scoring.ErrorSums.add = add
pipeline.run_pipeline(s, seed=1, planner="baseline", duration_s=1000.0)
print(json.dumps(samples))
"""


def _child(code: str) -> Any:
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def run() -> dict:
    """Measure the pipeline's speed and memory and the batched EKF (see the module docstring).

    Returns:
        The figures by name, with their targets.
    """
    fps = _pipeline_fps()
    team_runs = {p: _team_fps(p) for p in TEAM_POLICIES}
    batched = _ekf_ms(1000, 50, one_at_a_time=False)
    loop = _ekf_ms(1000, 3, one_at_a_time=True)
    rss = _child(_RSS_CHILD)
    samples = _child(_FLAT_CHILD)
    growth = samples[-1][1] - samples[1][1]
    return {
        "pipeline_fps": round(fps, 1),
        "realtime_factor": round(fps / 10.0, 1),
        "pipeline_fps_target": 5000,
        "team3_fps": {p: round(w, 1) for p, (w, _) in team_runs.items()},
        "team3_fps_cpu": {p: round(c, 1) for p, (_, c) in team_runs.items()},
        "team3_fps_target": TEAM_FPS_TARGET,
        "team3_fps_cpu_over_target": {p: round(c / TEAM_FPS_TARGET, 2) for p, (_, c) in team_runs.items()},
        "ekf_1000_ms": round(batched, 3),
        "ekf_1000_ms_target": 2.0,
        "ekf_1000_loop_ms": round(loop, 2),
        "ekf_batched_speedup": round(loop / batched, 1),
        "peak_rss_mb": round(rss["peak_rss_mb"], 1),
        "peak_rss_mb_target": 300,
        "flat_memory_rss_mb": [[f, round(m, 1)] for f, m in samples],
        "flat_memory_growth_mb_2000_to_10000": round(growth, 1),
        "flat": bool(math.isfinite(growth) and growth < 5.0),
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
