"""Where the error comes from: an error budget of recorded runs, per planner.

    python -m uav_geoloc_sim.diagnose --scenario paper --planners method1 method2 holdall \
        --runs 20 --seed 1 [--out FILE.md]

For every target-frame of every run it asks: was the target detected, was it within the
camera's reach (horizontal distance at which the slant range equals the camera range), how long
had it been unseen; and it splits the mean error accordingly.  These are the numbers behind the
README's "Beyond the paper" section.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from uav_geoloc_sim.pipeline import History, run_pipeline
from uav_geoloc_sim.scenario import Scenario, ScenarioError, load_scenario
from uav_planner.policy import PolicyError, policy_names

FloatArray = NDArray[np.float64]
UNSEEN_LONG_S = 10.0


@dataclass(frozen=True)
class ErrorBudget:
    """Shares of target-frames and of the summed horizontal error, over runs.

    Attributes:
        mean_error_m: mean horizontal error.
        detected_frames: share of target-frames with a detection.
        out_of_reach_frames, out_of_reach_error: share of frames (and of the error) in which the
            target was beyond the camera's reach from the UAV.
        unseen_long_frames, unseen_long_error: the same for targets unseen for more than 10 s.
        median_error_detected_m: median error in the frames with a detection (the noise floor).
        longest_unseen_s: mean over targets of the longest time unseen in a run.
        never_seen_targets: share of targets never detected in a whole run.
    """

    mean_error_m: float
    detected_frames: float
    out_of_reach_frames: float
    out_of_reach_error: float
    unseen_long_frames: float
    unseen_long_error: float
    median_error_detected_m: float
    longest_unseen_s: float
    never_seen_targets: float


def time_unseen_s(detected: NDArray[np.bool_], dt_s: float) -> FloatArray:
    """Seconds since each target's last detection at every frame (since the start if none), (F, n)."""
    F = detected.shape[0]
    idx = np.where(detected, np.arange(F)[:, None], -1)
    last = np.maximum.accumulate(idx, axis=0)
    return np.where(last >= 0, np.arange(F)[:, None] - last, np.arange(F)[:, None] + 1) * dt_s


def budget(histories: list[History], reach_m: float, dt_s: float) -> ErrorBudget:
    """The :class:`ErrorBudget` of a set of runs."""
    err, det, out, long_, longest, never = [], [], [], [], [], []
    for h in histories:
        e = np.linalg.norm(h.x_est[:, :, :2] - h.p_true_ne_m, axis=2)
        d = np.linalg.norm(h.p_true_ne_m - h.uav_ned_m[:, None, :2], axis=2)
        unseen = time_unseen_s(h.detected, dt_s)
        err.append(e.ravel())
        det.append(h.detected.ravel())
        out.append((d > reach_m).ravel())
        long_.append((unseen > UNSEEN_LONG_S).ravel())
        longest.append(unseen.max(axis=0))
        never.append(~h.detected.any(axis=0))
    E, D, O, U = (np.concatenate(a) for a in (err, det, out, long_))
    total = max(float(E.sum()), 1e-12)
    return ErrorBudget(
        mean_error_m=float(E.mean()),
        detected_frames=float(D.mean()),
        out_of_reach_frames=float(O.mean()),
        out_of_reach_error=float(E[O].sum() / total),
        unseen_long_frames=float(U.mean()),
        unseen_long_error=float(E[U].sum() / total),
        median_error_detected_m=float(np.median(E[D])) if D.any() else math.nan,
        longest_unseen_s=float(np.concatenate(longest).mean()),
        never_seen_targets=float(np.concatenate(never).mean()),
    )


def reach_m(s: Scenario) -> float:
    """Horizontal distance at which the slant range equals the camera range."""
    return math.sqrt(max(s.camera.range_m**2 - s.uav.altitude_m**2, 0.0))


def format_budgets(budgets: dict[str, ErrorBudget], runs: int, scenario: str) -> str:
    lines = [f"Error budget on `{scenario}`, {runs} runs per planner (target-frames; 'error' = share of "
             "the summed horizontal error).", "",
             "| planner | mean error m | detected | out of reach: frames / error | unseen > 10 s: frames / error "
             "| median error when detected m | longest unseen s | never seen |",
             "|---|---|---|---|---|---|---|---|"]
    for name, b in budgets.items():
        lines.append(
            f"| {name} | {b.mean_error_m:.1f} | {100 * b.detected_frames:.1f}% | "
            f"{100 * b.out_of_reach_frames:.0f}% / {100 * b.out_of_reach_error:.0f}% | "
            f"{100 * b.unseen_long_frames:.0f}% / {100 * b.unseen_long_error:.0f}% | "
            f"{b.median_error_detected_m:.1f} | {b.longest_unseen_s:.1f} | {100 * b.never_seen_targets:.0f}% |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m uav_geoloc_sim.diagnose", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--planners", nargs="+", default=["method1", "method2", "holdall"])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--out", type=Path, default=None, help="also write the table (Markdown) here")
    args = ap.parse_args(argv)
    try:
        s = load_scenario(args.scenario)
        if args.duration is not None:
            s = s.with_duration(args.duration)
        if args.runs < 1:
            raise ScenarioError(f"--runs must be at least 1, got {args.runs}")
        unknown = [p for p in args.planners if p not in policy_names() and ":" not in p]
        if unknown:
            raise PolicyError(f"unknown planner {unknown[0]!r}; known: {', '.join(policy_names())}")
    except (ScenarioError, PolicyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    budgets = {}
    for p in args.planners:
        hs = [run_pipeline(s, args.seed, p, run=r, record=True).history for r in range(args.runs)]
        budgets[p] = budget([h for h in hs if h is not None], reach_m(s), s.dt_s)
    text = format_budgets(budgets, args.runs, s.name)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
