"""Where the error comes from: an error budget of recorded runs, per planner.

    python -m uav_geoloc_sim.diagnose --scenario paper --planners none method1 method2 holdall \
        --runs 20 --seed 1 [--out FILE.md] [--no-oracle]
    python -m uav_geoloc_sim.diagnose --scenario team3 --uavs 1,2,3 --planners team-holdall holdall
    python -m uav_geoloc_sim.diagnose --scenario paper --planners holdall --clairvoyant

With ``--uavs`` every planner is flown by the scenario's first N aircraft for each N (rows
``planner@N``, the same seeds), scored on the team's estimate; a target is out of reach when it
is beyond every aircraft's reach.  A team's oracles measure with every aircraft's camera
(:class:`uav_geoloc_sim.oracle.TeamOracles`).  ``--clairvoyant`` adds, for every planner, a row
``planner@truth``: the same runs with the planner's decisions made on the true target states
(the tracker still on the camera; :func:`uav_geoloc_sim.oracle.truth_view`), the yardstick of
what better knowledge of where the targets are could buy.

For every target-frame of every run it asks: was the target detected, was it within the
camera's reach (horizontal distance at which the slant range equals the camera range), how long
had it been unseen; and it splits the mean error accordingly
(:func:`uav_geoloc_sim.budget.error_budget`).  Every run is also scored against its oracles
(:mod:`uav_geoloc_sim.oracle`), on the same seeds and along the same path, and a second table
gives each planner's error as a ratio to that floor, its NEES and its blind share
(:func:`uav_geoloc_sim.report.format_floor_table`, as in the experiment's table).  These are
the numbers behind the README's "Beyond the paper" section.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from uav_geoloc_sim import report, scoring
from uav_geoloc_sim.budget import ErrorBudget, time_unseen_s
from uav_geoloc_sim.budget import error_budget as budget
from uav_geoloc_sim.oracle import CLAIRVOYANT_SUFFIX
from uav_geoloc_sim.pipeline import first_aircraft, run_pipeline
from uav_geoloc_sim.scenario import Scenario, ScenarioError, load_scenario
from uav_planner.policy import PolicyError, policy_names

__all__ = ["ErrorBudget", "budget", "format_budgets", "format_yardsticks", "main", "reach_m", "time_unseen_s"]


def reach_m(s: Scenario) -> float:
    """Horizontal distance at which the slant range equals the camera range."""
    return math.sqrt(max(s.camera.range_m**2 - s.uav.altitude_m**2, 0.0))


def format_budgets(budgets: dict[str, ErrorBudget], runs: int, scenario: str) -> str:
    """The budgets as a Markdown table, one line per planner."""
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


def format_yardsticks(summary: dict[str, Any]) -> str:
    """Each planner's error and within-20 m share beside its oracles' (Markdown), from a summary.

    Args:
        summary: a :func:`uav_geoloc_sim.report.summarize` document made with run rows.
    """
    def cell(d: dict[str, Any]) -> str:
        n, e, h = (float(d.get(k, math.nan)) for k in ("mean_abs_error_north_m", "mean_abs_error_east_m",
                                                       "held_20m_fraction"))
        if math.isnan(n):
            return "n/a | n/a"
        return f"{n:.1f} / {e:.1f} | {100 * h:.1f}%"

    lines = ["| planner | error N / E m | within 20 m | every-frame oracle N / E m | within 20 m "
             "| in-range oracle N / E m | within 20 m |", "|---|---|---|---|---|---|---|"]
    for name, d in summary["planners"].items():
        orc = d.get("oracle", {})
        lines.append(f"| {name} | {cell(d['overall'])} | {cell(orc.get('every_frame', {}))} | "
                     f"{cell(orc.get('in_range', {}))} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit code (2 for bad options)."""
    ap = argparse.ArgumentParser(prog="python -m uav_geoloc_sim.diagnose", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--planners", nargs="+", default=["none", "method1", "method2", "holdall"])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--out", type=Path, default=None, help="also write the table (Markdown) here")
    ap.add_argument("--no-oracle", action="store_true", help="skip the oracles (no floor table)")
    ap.add_argument("--uavs", default="", metavar="N,N,...", help="fly the first N aircraft for each N")
    ap.add_argument("--clairvoyant", action="store_true",
                    help="also fly every planner with its decisions on the true target states (rows planner@truth)")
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
        sizes = [int(n) for n in args.uavs.split(",") if n.strip()]
        flown = [(p, s, p, False) for p in args.planners] if not sizes else \
            [(f"{p}@{n}", first_aircraft(s, n), p, False) for n in sizes for p in args.planners]
        if args.clairvoyant:
            flown = [row for f in flown for row in (f, (f"{f[0]}{CLAIRVOYANT_SUFFIX}", f[1], f[2], True))]
        oracle = not args.no_oracle
    except (ScenarioError, PolicyError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    budgets: dict[str, ErrorBudget] = {}
    rows: list[dict[str, object]] = []
    run_rows: list[dict[str, object]] = []
    for label, sc, p, truth in flown:
        hs, team_ne = [], []
        for r in range(args.runs):
            res = run_pipeline(sc, args.seed, p, run=r, record=True, oracle=oracle, clairvoyant=truth)
            assert res.history is not None  # record=True keeps it
            hs.append(res.history)
            team_ne.append(np.stack([u.history.uav_ned_m[:, :2] for u in res.per_uav if u.history is not None],
                                    axis=1) if res.per_uav else res.history.uav_ned_m[:, None, :2])
            rows += scoring.result_rows(res.history, label, r, args.seed)
            run_rows.append(scoring.run_row(res.history, label, r, args.seed, res.oracles))
        budgets[label] = budget(hs, reach_m(s), s.dt_s, team_ne)
    text = format_budgets(budgets, args.runs, s.name)
    doc = report.summarize(rows, [f[0] for f in flown], scenario=s.name, runs=args.runs, duration_s=s.duration_s,
                           run_rows=run_rows)
    if oracle:
        text += (f"\n\nThe floor on `{s.name}`, {args.runs} runs per planner.\n\n"
                 + "\n".join(report.format_floor_table(doc)))
    text += ("\n\nWithin 20 m: the share of target-frames with a horizontal error under 20 m (oracles n/a "
             "with --no-oracle).\n\n" + format_yardsticks(doc))
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
