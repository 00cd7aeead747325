"""The in-process pipeline: world -> sensor -> tracker -> decision -> world, one frame at a time.

It calls the same cores in the same order as the node graph does in lockstep, without ROS, so
it is the reference the graph is tested against and the engine of the Monte Carlo experiment.

    python -m uav_geoloc_sim.pipeline --scenario paper --seed 1 --duration 100 \
        --planner baseline --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.states import TrackArrays

from uav_geoloc_sim.components import make_cues, make_sensor, make_track_bank, make_world, planning_context
from uav_geoloc_sim.scenario import Scenario, ScenarioError, load_scenario
from uav_planner.policy import PolicyError, make_policy, policy_names

FloatArray = NDArray[np.float64]


@dataclass
class History:
    """Per-frame records of one run (for figures and analysis), shape (frames, ...)."""

    t_s: FloatArray
    ids: NDArray[np.int64]
    x_est: FloatArray        # (F, n, 5) track states
    P_diag: FloatArray       # (F, n, 5) variances
    p_true_ne_m: FloatArray  # (F, n, 2)
    detected: NDArray[np.bool_]  # (F, n)
    uav_ned_m: FloatArray    # (F, 3) truth
    poi_ned_m: FloatArray    # (F, 3)
    goal_ned_m: FloatArray   # (F, 3)


@dataclass
class ErrorAccumulator:
    """Running sums of the estimation errors against truth, per target, over frames."""

    n: int
    frames: int = 0
    abs_n: FloatArray = field(init=False)
    abs_e: FloatArray = field(init=False)
    sq: FloatArray = field(init=False)
    held_20m: FloatArray = field(init=False)
    detected: NDArray[np.int64] = field(init=False)

    def __post_init__(self) -> None:
        self.abs_n = np.zeros(self.n)
        self.abs_e = np.zeros(self.n)
        self.sq = np.zeros(self.n)
        self.held_20m = np.zeros(self.n)
        self.detected = np.zeros(self.n, dtype=np.int64)

    def add(self, est_ne: FloatArray, true_ne: FloatArray, detected: NDArray[np.bool_]) -> None:
        d = est_ne - true_ne
        self.abs_n += np.abs(d[:, 0])
        self.abs_e += np.abs(d[:, 1])
        sq = d[:, 0] ** 2 + d[:, 1] ** 2
        self.sq += sq
        self.held_20m += sq < 400.0
        self.detected += detected
        self.frames += 1


@dataclass
class RunResult:
    scenario: str
    seed: int
    run: int
    planner: str
    duration_s: float
    frames: int
    wall_s: float
    ids: NDArray[np.int64]
    errors: ErrorAccumulator
    history: History | None = None
    rejected_detections: int = 0

    def per_target(self) -> list[dict[str, Any]]:
        e, f = self.errors, max(self.errors.frames, 1)
        return [
            {"id": int(i), "mean_abs_error_north_m": float(e.abs_n[k] / f),
             "mean_abs_error_east_m": float(e.abs_e[k] / f), "rmse_m": float(np.sqrt(e.sq[k] / f)),
             "frames_detected": int(e.detected[k])}
            for k, i in enumerate(self.ids)
        ]

    def overall(self) -> dict[str, float]:
        e, f = self.errors, max(self.errors.frames, 1) * max(len(self.ids), 1)
        return {"mean_abs_error_north_m": float(e.abs_n.sum() / f),
                "mean_abs_error_east_m": float(e.abs_e.sum() / f),
                "rmse_m": float(np.sqrt(e.sq.sum() / f))}

    def held_20m_fraction(self) -> float:
        e = self.errors
        return float(e.held_20m.sum() / max(e.frames * len(self.ids), 1))

    def per_target_held_20m(self) -> list[float]:
        """Per target (in the order of ``ids``): the fraction of frames its error was under 20 m."""
        e, f = self.errors, max(self.errors.frames, 1)
        return [float(h / f) for h in e.held_20m]

    def to_json_dict(self) -> dict[str, Any]:
        """Exactly the keys of the pipeline's ``--json`` (and ``run_all --summary-json``)."""
        return {
            "scenario": self.scenario, "seed": self.seed, "planner": self.planner,
            "duration_s": self.duration_s, "frames": self.frames,
            "frames_per_second": self.frames / self.wall_s if self.wall_s > 0 else float("inf"),
            "overall": self.overall(), "per_target": self.per_target(),
        }


def run_pipeline(scenario: Scenario, seed: int, planner: str = "baseline", run: int = 0,
                 duration_s: float | None = None, record: bool = False) -> RunResult:
    """Simulate one run in process and score every track against truth at every frame.

    Args:
        scenario: the scenario (see :func:`load_scenario`).
        seed, run: select the random streams (:func:`uav_geoloc_sim.streams.make_streams`).
        planner: a registered policy name or ``package.module:Class``.
        duration_s: overrides the scenario's duration.
        record: keep the per-frame :class:`History` (memory grows with frames x targets).
    """
    s = scenario if duration_s is None else scenario.with_duration(duration_s)
    policy = make_policy(planner, planning_context(s))
    world, rngs = make_world(s, seed, run)
    sensor = make_sensor(s, rngs)
    dt, n_frames = s.dt_s, s.n_frames
    truth_uav = world.uav.truth()
    targets = world.targets.truth()
    nav = world.navigation.sample(truth_uav)
    bank = make_track_bank(s, make_cues(s, targets, rngs["cue"]), nav, policy.tracker_options)
    n = bank.ids.shape[0]
    acc = ErrorAccumulator(n)
    hist = _empty_history(n_frames, bank.ids) if record else None
    detected = np.zeros(n, dtype=bool)
    t0 = time.perf_counter()
    for k in range(n_frames):
        if k > 0:
            truth_uav = world.uav.truth()
            targets = world.targets.truth()
            nav = world.navigation.sample(truth_uav)
        t = truth_uav.t_s  # k Ts on the nanosecond grid, as a node reads it from a stamp
        dets, gimbal = sensor.observe(truth_uav, targets)
        bank.predict_to(t, nav)
        bank.update(dets, nav, gimbal)
        tracks: TrackArrays = bank.arrays()
        poi = policy.manager.choose(tracks, nav, t)
        goal = policy.planner.plan(tracks, nav, poi, t)
        detected[:] = False
        detected[dets.ids] = gimbal.usable  # ids are 0..n-1 in simulation
        acc.add(tracks.x[:, :2], targets.p_ne_m, detected)
        if hist is not None:
            _record(hist, k, t, tracks, targets.p_ne_m, detected, truth_uav.p_ned_m, poi, goal)
        sensor.command(poi, truth_uav)
        sensor.step(truth_uav, dt)
        world.uav.step(goal, dt)
        world.targets.step(dt)
    wall = time.perf_counter() - t0
    return RunResult(s.name, seed, run, planner, s.duration_s, n_frames, wall, bank.ids.copy(), acc, hist,
                     bank.rejected)


def _empty_history(n_frames: int, ids: NDArray[np.int64]) -> History:
    n = ids.shape[0]
    return History(np.zeros(n_frames), ids.copy(), np.zeros((n_frames, n, 5)), np.zeros((n_frames, n, 5)),
                   np.zeros((n_frames, n, 2)), np.zeros((n_frames, n), dtype=bool), np.zeros((n_frames, 3)),
                   np.zeros((n_frames, 3)), np.zeros((n_frames, 3)))


def _record(h: History, k: int, t: float, tracks: TrackArrays, p_true: FloatArray, detected: NDArray[np.bool_],
            uav: FloatArray, poi: FloatArray, goal: FloatArray) -> None:
    h.t_s[k] = t
    h.x_est[k] = tracks.x
    h.P_diag[k] = np.diagonal(tracks.P, axis1=1, axis2=2)
    h.p_true_ne_m[k] = p_true
    h.detected[k] = detected
    h.uav_ned_m[k] = uav
    h.poi_ned_m[k] = poi
    h.goal_ned_m[k] = goal


def format_table(result: RunResult) -> str:
    """A Table-1-style text table of one run's errors."""
    lines = [f"scenario {result.scenario}, seed {result.seed}, planner {result.planner}, "
             f"{result.duration_s:g} s, {result.frames} frames, {result.frames / max(result.wall_s, 1e-12):,.0f} frames/s",
             f"{'target':>6} {'|err N| m':>10} {'|err E| m':>10} {'RMSE m':>8} {'detected':>9}"]
    for row in result.per_target():
        lines.append(f"{row['id']:>6} {row['mean_abs_error_north_m']:>10.2f} {row['mean_abs_error_east_m']:>10.2f} "
                     f"{row['rmse_m']:>8.2f} {row['frames_detected']:>9d}")
    o = result.overall()
    lines.append(f"{'all':>6} {o['mean_abs_error_north_m']:>10.2f} {o['mean_abs_error_east_m']:>10.2f} "
                 f"{o['rmse_m']:>8.2f}   held<20m {100 * result.held_20m_fraction():.1f}%")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m uav_geoloc_sim.pipeline", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper", help="scenario name (paper, ideal) or YAML path")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--run", type=int, default=0, help="run index (Monte Carlo stream)")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's)")
    ap.add_argument("--planner", default="baseline", help="policy name or package.module:Class")
    ap.add_argument("--json", type=Path, default=None, help="write the summary JSON here")
    args = ap.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        if args.seed < 0:
            raise ScenarioError(f"--seed must be a non-negative integer, got {args.seed}")
        if args.duration is not None:
            scenario = scenario.with_duration(args.duration)
        if args.planner not in policy_names() and ":" not in args.planner:
            raise PolicyError(f"unknown planner {args.planner!r}; known: {', '.join(policy_names())}")
        result = run_pipeline(scenario, args.seed, args.planner, run=args.run)
    except (ScenarioError, PolicyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_table(result))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result.to_json_dict(), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
