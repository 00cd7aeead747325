"""The Monte Carlo experiment of the paper: many runs per planner, tables with CIs, figures.

    python -m uav_geoloc_sim.experiment --scenario paper --runs 100 --duration 100 \
        --planners method1 method2 none --workers 2 --out out/paper [--seed S] \
        [--dask-scheduler ADDRESS] [--sample-run K] [--keep-going] [--no-figures] [--no-oracle]

A team scenario (``team2``, ``team3``) takes ``--uavs 1,2,3``: every planner is flown by the
scenario's first N aircraft for each N, on the same seeds (so the same target motion: the
streams of :func:`uav_geoloc_sim.streams.make_team_streams`), its runs labelled ``planner@N``
side by side in the tables, with the paired differences against the first label::

    python -m uav_geoloc_sim.experiment --scenario team3 --uavs 1,2,3 \
        --planners team-holdall holdall --runs 20 --no-oracle --out out/team3

Team runs are scored on the team's estimate (:func:`uav_geoloc_sim.team_scoring.team_estimate`) and
against the team's oracles (:class:`uav_geoloc_sim.oracle.TeamOracles`: every aircraft's camera
on every target); the sample run adds ``fig_team.png`` (every aircraft's path and camera
footprints).

The default planners are ``method1 method2 none``: ``none`` (the camera never used, the paper's
tracker) is the no-camera yardstick of every table (``none-holdall`` is holdall's).  Every run
is also scored against its two oracles (:mod:`uav_geoloc_sim.oracle`: every target detected
every frame, and every target within range, along the run's own path with the run's seeds),
so each planner's error is reported as a ratio to the floor of its own runs (``--no-oracle``
skips them).

Run indices ``0 .. runs-1`` are simulated for every planner with the same ``(seed, run)``, so
every planner sees identical target motion, initial cues and sensor noise streams in run k
(:mod:`uav_geoloc_sim.streams`); the experiment checks this (a digest of each run's true target
trajectories must agree across planners) and records it as ``identical_target_motion``.

Where the runs execute does not change the numbers: in process (``--workers 1``), on a local
process pool (``--workers N``, the default 2), or on a Dask cluster (``--dask-scheduler
tcp://host:8786``; its workers need this project's packages installed).  Results are sorted by
(planner as named, run, target) before anything is written, so ``results.csv`` is identical
byte for byte whatever ran it.

Outputs in ``--out DIR`` (formats in :mod:`uav_geoloc_sim.report`):

* ``results.csv``: one row per (planner, run, target), columns
  :data:`~uav_geoloc_sim.report.RESULT_COLUMNS`;
* ``runs.csv``: one row per (planner, run), columns :data:`~uav_geoloc_sim.report.RUN_COLUMNS`
  (blind frames, NEES sums, the oracles' errors);
* ``summary.json``: overall and per-target means with 95 % CIs per planner, paired
  differences against the first planner, the check of identical target motion, timing;
* ``table.md``: the paper's Tables 1 and 2 with CIs, the paired difference and the paper's
  numbers beside ours;
* ``fig_error_vs_time.png``: every planner's mean horizontal error against time over all runs,
  with the 95 % bootstrap band of the mean at each frame;
* ``fig_errors_target_<id>.png`` (Figs 3-7 style, one per target), ``fig_errors.png`` (all
  targets) and ``fig_trajectories.png`` (Fig. 8 style) for the sample run ``--sample-run``.

Bad options are refused before anything runs: exit code 2 and a message on stderr.  A run that
raises stops the experiment with exit code 1 and a message naming the planner, run and seed and
the pipeline command that reproduces it; with ``--keep-going`` it is recorded instead
(``failed_runs`` in summary.json) and its run index is left out for every planner.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uav_geoloc_sim import figures, report, stats
from uav_geoloc_sim.components import planning_context, team_planning_contexts
from uav_geoloc_sim.outputs import OutputPathError, check_writable
from uav_geoloc_sim.runs import (
    BackendError,
    RunFailedError,
    RunOutcome,
    RunTask,
    execute,
    identical_target_motion,
    run_label,
)
from uav_geoloc_sim.scenario import Scenario, ScenarioError, load_scenario
from uav_planner.policy import PolicyError, make_aircraft_policy, make_policy, team_policy_names

#: The planners of an experiment that names none: the paper's two methods and the no-camera yardstick.
DEFAULT_PLANNERS: tuple[str, ...] = ("method1", "method2", "none")


class ExperimentError(ValueError):
    """An experiment option is not acceptable; the message names the option and what is allowed."""


@dataclass(frozen=True)
class ExperimentConfig:
    """The options of one experiment (checked by :func:`validate`).

    Attributes:
        scenario: A shipped scenario name or a YAML path.
        runs: Monte Carlo runs per planner (run indices ``0 .. runs-1``).
        duration_s: Seconds per run; ``None`` keeps the scenario's.
        planners: Registered policy names or ``package.module:Class``; the first is the reference of the
            paired differences.
        seed: The scenario seed of :func:`uav_geoloc_sim.streams.make_streams`.
        workers: Local processes; 1 runs in this process.  Ignored with ``dask_scheduler``.
        sample_run: The run index whose histories are drawn.
        dask_scheduler: A Dask scheduler address; ``None`` uses the local pool.
        figures: Draw the sample-run figures.
        keep_going: A run that raises is recorded and its run index is left out for every planner (so the
            pairing holds), instead of stopping the experiment.
        oracle: Score every run against its oracles (the floor ratios of the summary and tables).
            Team runs have none.
        uavs: Aircraft counts: every planner is flown by the scenario's first N aircraft for each N,
            on the same seeds (so on the same target motion), its runs labelled ``planner@N``
            (:func:`~uav_geoloc_sim.runs.run_label`) in the tables, counts outer, planners inner; empty: the scenario
            as it is, labels the planner names.
    """

    scenario: str = "paper"
    runs: int = 100
    duration_s: float | None = None
    planners: tuple[str, ...] = DEFAULT_PLANNERS
    seed: int = 1
    workers: int = 2
    sample_run: int = 0
    dask_scheduler: str | None = None
    figures: bool = True
    keep_going: bool = False
    oracle: bool = True
    uavs: tuple[int, ...] = ()

    @property
    def labels(self) -> tuple[str, ...]:
        """The run labels, in table order (the first is the reference of the paired differences)."""
        if not self.uavs:
            return self.planners
        return tuple(run_label(p, n) for n in self.uavs for p in self.planners)


@dataclass
class ExperimentResult:
    """Everything an experiment produced (also written to its output directory)."""

    config: ExperimentConfig
    scenario: Scenario
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    outcomes: list[RunOutcome]
    files: list[Path] = field(default_factory=list)
    timing: dict[str, Any] = field(default_factory=dict)


def validate(cfg: ExperimentConfig) -> Scenario:
    """Check every option and build the scenario, before anything runs.

    Returns:
        The scenario with the experiment's duration.

    Raises:
        ExperimentError: For a bad count, duration, seed, sample run, an unknown or duplicated planner, an
            unknown scenario; the message says what is allowed.
    """
    if cfg.runs < 1:
        raise ExperimentError(f"--runs must be at least 1, got {cfg.runs}")
    if cfg.workers < 1:
        raise ExperimentError(f"--workers must be at least 1, got {cfg.workers}")
    if cfg.duration_s is not None and not (math.isfinite(cfg.duration_s) and cfg.duration_s > 0):
        raise ExperimentError(f"--duration must be a positive number of seconds, got {cfg.duration_s:g}")
    if cfg.seed < 0:
        raise ExperimentError(f"--seed must be a non-negative integer, got {cfg.seed}")
    if not 0 <= cfg.sample_run < cfg.runs:
        raise ExperimentError(f"--sample-run must be a run index in [0, {cfg.runs - 1}], got {cfg.sample_run}")
    if not cfg.planners:
        raise ExperimentError("--planners needs at least one planner name")
    dup = sorted({p for p in cfg.planners if cfg.planners.count(p) > 1})
    if dup:
        raise ExperimentError(f"--planners names {', '.join(dup)} more than once; name each planner once")
    try:
        scenario = load_scenario(cfg.scenario)
        if cfg.duration_s is not None:
            scenario = scenario.with_duration(cfg.duration_s)
    except ScenarioError as exc:
        raise ExperimentError(str(exc)) from exc
    bad = [n for n in cfg.uavs if not 1 <= n <= scenario.n_uavs]
    if bad:
        raise ExperimentError(f"--uavs {','.join(map(str, bad))}: the scenario {scenario.name!r} flies "
                              f"1 to {scenario.n_uavs} aircraft")
    if len(set(cfg.uavs)) < len(cfg.uavs):
        raise ExperimentError("--uavs names an aircraft count more than once")
    ctx = planning_context(scenario)
    ctxs = team_planning_contexts(scenario)
    teams = set(team_policy_names())
    for p in cfg.planners:
        try:  # unknown names and unloadable module:Class fail here, not in a worker
            if p in teams or scenario.uavs:
                make_aircraft_policy(p, ctxs, 0)
            else:
                make_policy(p, ctx)
        except PolicyError as exc:
            raise ExperimentError(str(exc)) from exc
        except Exception as exc:  # noqa: BLE001 - a user's class that fails to construct: one line
            raise ExperimentError(f"--planners: {p!r} cannot be built: {type(exc).__name__}: {exc}") from None
    return scenario


def make_tasks(scenario: Scenario, cfg: ExperimentConfig) -> list[RunTask]:
    """Every (planner, run) task, planners in the given order, runs ascending."""
    return [RunTask(scenario, cfg.seed, p, k, keep_history=(k == cfg.sample_run), keep_going=cfg.keep_going,
                    oracle=cfg.oracle)
            for p in cfg.labels for k in range(cfg.runs)]



def write_outputs(out_dir: Path, cfg: ExperimentConfig, scenario: Scenario, outcomes: Sequence[RunOutcome],
                  extra: dict[str, Any]) -> tuple[list[dict[str, Any]], dict[str, Any], list[Path]]:
    """Write results.csv, runs.csv, summary.json, table.md and the sample-run figures.

    Returns:
        ``(rows, summary, files)``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = [r for o in outcomes for r in sorted(o.rows, key=lambda r: r["target_id"])]
    runs_used = len({o.run for o in outcomes})
    run_rows = [o.run_row for o in outcomes]
    files = [out_dir / "results.csv", out_dir / "summary.json", out_dir / "table.md", out_dir / "runs.csv"]
    report.write_results_csv(files[0], rows)
    report.write_run_rows_csv(files[3], run_rows)
    summary = report.summarize(rows, cfg.labels, scenario=scenario.name, runs=runs_used,
                               duration_s=scenario.duration_s, extra=extra, run_rows=run_rows)
    report.write_summary_json(files[1], summary)
    notes = []
    if extra.get("excluded_runs"):
        notes.append(f"{len(extra['excluded_runs'])} of {cfg.runs} run indices were left out for every planner "
                     f"because a run raised (--keep-going): {', '.join(map(str, extra['excluded_runs']))}; "
                     "see failed_runs in summary.json.")
    report.write_table_md(files[2], rows, cfg.labels, scenario=scenario.name, runs=runs_used,
                          duration_s=scenario.duration_s, seed=cfg.seed,
                          title=f"Monte Carlo experiment: {' vs '.join(cfg.labels)}", notes=notes,
                          run_rows=run_rows)
    if cfg.figures and cfg.sample_run in extra.get("excluded_runs", []):
        print(f"warning: the sample run {cfg.sample_run} failed; no figures drawn", file=sys.stderr)
    if cfg.figures:
        files += plot_error_vs_time(out_dir, outcomes, cfg.labels, scenario.dt_s)
    if cfg.figures and cfg.sample_run not in extra.get("excluded_runs", []):
        files += plot_sample_run(out_dir, [o for o in outcomes if o.history is not None], cfg.sample_run,
                                 scenario.camera.model().half_fov_rad)
    return rows, summary, files


def plot_error_vs_time(out_dir: Path, outcomes: Sequence[RunOutcome], labels: Sequence[str],
                       dt_s: float) -> list[Path]:
    """``fig_error_vs_time.png``: each planner's mean error against time over all its runs.

    The per-frame errors of every run (:attr:`~uav_geoloc_sim.runs.RunOutcome.frame_error_m`)
    are stacked per planner, (runs, frames), and reduced to the mean over runs and its 95 %
    percentile bootstrap band at each frame (:func:`uav_geoloc_sim.stats.bootstrap_band95`).

    Args:
        out_dir: Where the PNG goes.
        outcomes: The experiment's outcomes (failed runs already left out).
        labels: The planner labels, in legend order.
        dt_s: The frame period, for the time axis.

    Returns:
        The written path, or nothing when no run kept per-frame errors.
    """
    bands: dict[str, tuple[Any, Any, Any]] = {}
    runs = 0
    for p in labels:
        errs = [o.frame_error_m for o in outcomes if o.planner == p and o.frame_error_m is not None]
        if not errs:
            continue
        n = min(e.shape[0] for e in errs)
        bands[p] = stats.bootstrap_band95(np.stack([e[:n] for e in errs]))
        runs = max(runs, len(errs))
    if not bands:
        return []
    n = min(b[0].shape[0] for b in bands.values())
    hist = next((o.history for o in outcomes if o.history is not None and o.history.t_s.shape[0] >= n), None)
    t = np.asarray(hist.t_s[:n], dtype=float) if hist is not None else np.arange(1, n + 1) * dt_s
    f = out_dir / "fig_error_vs_time.png"
    figures.plot_error_vs_time(f, t, {p: (m[:n], lo[:n], hi[:n]) for p, (m, lo, hi) in bands.items()}, runs=runs)
    return [f]


def plot_sample_run(out_dir: Path, outcomes: Sequence[RunOutcome], run: int,
                    half_fov_rad: float | None = None) -> list[Path]:
    """The sample run's error-vs-time figures (one per target and one of all) and trajectories.

    For team runs also ``fig_team.png`` (:func:`uav_geoloc_sim.figures.plot_team`; footprints
    drawn when ``half_fov_rad`` is given).
    """
    hist = {o.planner: o.history for o in outcomes if o.history is not None}
    if not hist:
        return []
    first = next(iter(hist.values()))
    t, ids = first.t_s, first.ids
    err = {p: h.x_est[:, :, :2] - h.p_true_ne_m for p, h in hist.items()}
    seen = {p: h.detected for p, h in hist.items()}
    files = []
    for k, tid in enumerate(ids):
        f = out_dir / f"fig_errors_target_{int(tid)}.png"
        figures.plot_errors(f, t, {p: e[:, k, :] for p, e in err.items()}, target_id=int(tid),
                           seen_by_planner={p: s[:, k] for p, s in seen.items()},
                           title=f"Run {run}, target {int(tid)}: geolocation error (estimate - truth); "
                                 "ticks under each panel: frames detected")
        files.append(f)
    f = out_dir / "fig_errors.png"
    figures.plot_errors_grid(f, t, err, ids, seen_by_planner=seen,
                            title=f"Run {run}: geolocation error (estimate - truth) per target; "
                                  "ticks under each panel: frames detected")
    files.append(f)
    f = out_dir / "fig_trajectories.png"
    figures.plot_trajectories(f, first.p_true_ne_m, {p: h.uav_ned_m[:, :2] for p, h in hist.items()}, ids,
                             est_ne_by_planner={p: h.x_est[:, :, :2] for p, h in hist.items()},
                             title=f"Run {run}: target and UAV trajectories")
    files.append(f)
    teams = {o.planner: o.aircraft for o in outcomes if o.aircraft}
    if teams:
        f = out_dir / "fig_team.png"
        figures.plot_team(f, first.p_true_ne_m, {p: {name: (h.uav_ned_m, h.poi_ned_m) for name, h in team.items()}
                                                 for p, team in teams.items()},
                          ids, half_fov_rad=half_fov_rad,
                          title=f"Run {run}: the team's trajectories and camera footprints")
        files.append(f)
    return files


def run_experiment(cfg: ExperimentConfig, out_dir: str | Path, progress: bool = True) -> ExperimentResult:
    """Validate, run every (planner, run) task, and write every output file.

    Args:
        cfg: The options.
        out_dir: The output directory (created).
        progress: Show a tqdm progress bar on stderr.

    Raises:
        ExperimentError: For bad options (before anything runs) or an unreachable Dask scheduler.
        RunFailedError: When a simulation raises (the first failure; nothing is written), or with
            ``keep_going`` when no run index succeeded for every planner.
    """
    t0 = time.perf_counter()
    scenario = validate(cfg)
    try:  # an output directory that cannot be written is refused before any run
        check_writable("--out", Path(out_dir), directory=True)
    except OutputPathError as exc:
        raise ExperimentError(str(exc)) from None
    tasks = make_tasks(scenario, cfg)
    t1 = time.perf_counter()
    try:
        outcomes, backend = execute(tasks, cfg.labels, cfg.workers, cfg.dask_scheduler, progress)
    except BackendError as exc:
        raise ExperimentError(str(exc)) from exc
    t2 = time.perf_counter()
    failed = [o for o in outcomes if o.error is not None]
    excluded = sorted({o.run for o in failed})
    for o in failed:
        print(f"warning: {o.error}; run {o.run} is left out for every planner", file=sys.stderr)
    outcomes = [o for o in outcomes if o.run not in excluded]
    if not outcomes:
        raise RunFailedError(f"every run index failed for some planner; first failure: {failed[0].error}")
    same = identical_target_motion(outcomes)
    if not same:
        print("warning: planners saw different target motion in some run (streams not independent)",
              file=sys.stderr)
    timing = {"backend": backend, "workers": None if backend == "dask" else min(cfg.workers, len(tasks)),
              "tasks": len(tasks), "run_wall_s": t2 - t1, "sum_of_run_wall_s": sum(o.wall_s for o in outcomes),
              "sum_of_run_cpu_s": sum(o.cpu_s for o in outcomes)}
    extra = {"seed": cfg.seed, "planner_order": list(cfg.labels), "uavs": list(cfg.uavs), "sample_run": cfg.sample_run,
             "runs_requested": cfg.runs, "excluded_runs": excluded,
             "failed_runs": [{"planner": o.planner, "run": o.run, "seed": o.seed, "error": o.error}
                             for o in failed],
             "identical_target_motion": same, "timing": timing}
    rows, summary, files = write_outputs(Path(out_dir), cfg, scenario, outcomes, extra)
    t3 = time.perf_counter()
    timing.update(report_wall_s=t3 - t2, total_wall_s=t3 - t0)
    report.write_summary_json(Path(out_dir) / "summary.json", summary)  # with the final timing
    return ExperimentResult(cfg, scenario, rows, summary, outcomes, files, timing)


def format_overall(summary: dict[str, Any]) -> str:
    """A few lines for the terminal: each planner's overall errors with CIs."""

    def ci(v: list[float | None]) -> str:
        return "n/a" if v[0] is None or v[1] is None else f"[{v[0]:.1f}, {v[1]:.1f}]"

    def num(v: float | None, fmt: str) -> str:
        return "n/a" if v is None or not math.isfinite(v) else format(v, fmt)

    def held_points(h: dict[str, Any] | None) -> str:
        if h is None or h["mean"] is None:
            return f"{'n/a':>8}"
        return f"{h['mean']:>+7.1f} {ci(h['ci95'])}"

    lines = [f"{'planner':>12} {'north m':>8} {'95% CI':>16} {'east m':>8} {'95% CI':>16} {'held<20m':>8} "
             f"{'x floor':>7} {'NEES meas':>9} {'blind':>6}"]
    for p, d in summary["planners"].items():
        o = d["overall"]
        lines.append(f"{p:>12} {o['mean_abs_error_north_m']:>8.1f} {ci(d['ci95']['north_m']):>16} "
                     f"{o['mean_abs_error_east_m']:>8.1f} {ci(d['ci95']['east_m']):>16} "
                     f"{100 * o['held_20m_fraction']:>7.1f}% {num(o.get('floor_ratio'), '.2f'):>7} "
                     f"{num(o.get('nees_pos_measured_mean'), '.1f'):>9} "
                     f"{num(100 * o['blind_fraction'] if 'blind_fraction' in o else None, '.0f'):>5}%")
    for key, d in summary.get("paired_differences", {}).items():
        lines.append(f"{key:>12} {d['north_m']['mean']:>8.1f} {ci(d['north_m']['ci95']):>16} "
                     f"{d['east_m']['mean']:>8.1f} {ci(d['east_m']['ci95']):>16} "
                     f"{held_points(d.get('held_20m_points'))}   (paired; held<20m in points)")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m uav_geoloc_sim.experiment``."""
    ap = argparse.ArgumentParser(prog="python -m uav_geoloc_sim.experiment",
                                 description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--scenario", default="paper", help="scenario name (paper, ideal) or YAML path")
    ap.add_argument("--runs", type=int, default=100, help="Monte Carlo runs per planner (default 100)")
    ap.add_argument("--duration", type=float, default=None, help="seconds per run (default: the scenario's)")
    ap.add_argument("--planners", nargs="+", default=list(DEFAULT_PLANNERS),
                    help="policy names or package.module:Class; the first is the reference A of B - A "
                         "(default: method1 method2 none; none: the camera never used)")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes; 1 runs in process")
    ap.add_argument("--out", type=Path, default=Path("out/experiment"), help="output directory")
    ap.add_argument("--seed", type=int, default=1, help="scenario seed (default 1)")
    ap.add_argument("--dask-scheduler", default=None, metavar="ADDRESS",
                    help="run the tasks on this Dask scheduler (e.g. tcp://host:8786) instead of locally")
    ap.add_argument("--sample-run", type=int, default=0, metavar="K", help="run index drawn in the figures")
    ap.add_argument("--no-figures", action="store_true", help="skip the sample-run figures")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--no-oracle", action="store_true",
                    help="do not score the runs against their oracles (no floor ratios)")
    ap.add_argument("--uavs", default="", metavar="N,N,...",
                    help="fly every planner with the scenario's first N aircraft for each N (e.g. 1,2,3 on "
                         "team3), on the same seeds; labels planner@N")
    ap.add_argument("--keep-going", action="store_true",
                    help="record a run that raises and leave its run index out for every planner "
                         "(default: stop at the first failure, exit code 1)")
    return ap


def config_from_args(args: argparse.Namespace) -> ExperimentConfig:
    """The :class:`ExperimentConfig` of parsed command-line arguments."""
    planners = tuple(p for arg in args.planners for p in arg.split(",") if p)  # "none,holdall" too
    return ExperimentConfig(scenario=args.scenario, runs=args.runs, duration_s=args.duration,
                            planners=planners, seed=args.seed, workers=args.workers,
                            sample_run=args.sample_run, dask_scheduler=args.dask_scheduler,
                            figures=not args.no_figures, keep_going=args.keep_going, oracle=not args.no_oracle,
                            uavs=tuple(int(n) for n in str(args.uavs).split(",") if n.strip()))


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit code (2 for bad options)."""
    args = build_parser().parse_args(argv)
    cfg = config_from_args(args)
    try:
        res = run_experiment(cfg, args.out, progress=not args.no_progress)
    except ExperimentError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RunFailedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    tm = res.timing
    print(f"{res.scenario.name}: {cfg.runs} runs x {len(cfg.labels)} planners x {res.scenario.duration_s:g} s "
          f"on {tm['backend']}" + (f" ({tm['workers']} workers)" if tm["workers"] else "")
          + f": {tm['total_wall_s']:.1f} s wall ({tm['run_wall_s']:.1f} s running)")
    print(format_overall(res.summary))
    if not res.summary["identical_target_motion"]:
        print("warning: target motion differed between planners", file=sys.stderr)
    print(f"wrote {len(res.files)} files to {os.fspath(args.out)}")
    return 0


if __name__ == "__main__":
    # run the module's own importable copy, so that pickled task functions refer to
    # uav_geoloc_sim.experiment (importable in every worker), not to __main__
    from uav_geoloc_sim import experiment as _experiment

    sys.exit(_experiment.main())
