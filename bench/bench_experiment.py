"""Wall time of the Monte Carlo experiment, and what the local process pool buys.

``run()`` times a short experiment of the ``paper`` scenario (10 runs x 2 planners x 100 s) two
ways, in the same call:

* ``pool``: the default local process pool with 2 workers, writing every output (results.csv,
  summary.json, table.md and the sample-run figures), as ``python -m uav_geoloc_sim.experiment``
  does;
* ``in_process``: the same tasks with ``workers=1`` (no pool), without figures;
* ``in_process_no_oracle``: the same again without the oracles (``--no-oracle``), so that the
  share of the time the oracles take (two more trackers per run, :mod:`uav_geoloc_sim.oracle`)
  is measured; every experiment scores its runs against them by default.

From the pool run it extrapolates the full experiment (100 runs x 2 planners x 100 s): the
fixed part (validation, pool start, report and figures) plus ten times the running part.  The
target is under 60 s on 2 cores.  The planners are ``method1`` and ``method2`` when they are
registered, otherwise ``baseline`` and the same path planner loaded as ``module:Class``.
Both runs use ``keep_going`` so that a run that raises is counted (``failed_runs``), not fatal.
The pool's running time includes starting its workers, so the extrapolation is conservative.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from uav_geoloc_sim.experiment import ExperimentConfig, run_experiment
from uav_planner.policy import policy_names

RUNS, DURATION_S, WORKERS, FULL_RUNS, TARGET_S = 10, 100.0, 2, 100, 60.0


def _planners() -> tuple[str, ...]:
    names = policy_names()
    if "method1" in names and "method2" in names:
        return ("method1", "method2")
    return ("baseline", "uav_planner.policy:FlyToPoiPlanner")


def run() -> dict:
    """Time the short experiment on the pool and in process; extrapolate to 100 runs.

    Returns:
        ``{"planners", "runs", "duration_s", "cpu_count", "load_average_1min",
        "pool": {"workers", "total_wall_s", "run_wall_s", "report_wall_s", "runs_per_s"},
        "in_process": {"total_wall_s", "run_wall_s", "runs_per_s"},
        "in_process_no_oracle": {"total_wall_s", "run_wall_s", "runs_per_s"},
        "oracle_share_of_cpu"`` (1 - CPU without the oracles / CPU with them),
        ``"pool_speedup_vs_in_process"`` (in-process running time / pool running time),
        ``"extrapolated_100_runs_s"`` (from the measured wall times), ``"cpu_per_run_s",
        "extrapolated_100_runs_idle_s"`` (the simulations' CPU time spread over the workers, what
        2 idle cores would take: the wall times include any other load on the machine, reported
        as ``load_average_1min``), ``"failed_runs", "target_s", "meets_target"}`` (on the
        measured extrapolation).
    """
    planners = _planners()
    out: dict = {"planners": list(planners), "runs": RUNS, "duration_s": DURATION_S,
                 "cpu_count": os.cpu_count(), "load_average_1min": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory(prefix="bench_experiment_") as tmp:
        cfg = ExperimentConfig(scenario="paper", runs=RUNS, duration_s=DURATION_S, planners=planners,
                               workers=WORKERS, figures=True, keep_going=True)
        pool_res = run_experiment(cfg, Path(tmp) / "pool", progress=False)
        pool = pool_res.timing
        cfg1 = ExperimentConfig(scenario="paper", runs=RUNS, duration_s=DURATION_S, planners=planners,
                                workers=1, figures=False, keep_going=True)
        one = run_experiment(cfg1, Path(tmp) / "one", progress=False).timing
        cfg0 = ExperimentConfig(scenario="paper", runs=RUNS, duration_s=DURATION_S, planners=planners,
                                workers=1, figures=False, keep_going=True, oracle=False)
        zero = run_experiment(cfg0, Path(tmp) / "zero", progress=False).timing
    tasks = RUNS * len(planners)
    out["pool"] = {"workers": pool["workers"], "total_wall_s": pool["total_wall_s"],
                   "run_wall_s": pool["run_wall_s"], "report_wall_s": pool["report_wall_s"],
                   "runs_per_s": tasks / pool["run_wall_s"]}
    out["in_process"] = {"total_wall_s": one["total_wall_s"], "run_wall_s": one["run_wall_s"],
                         "runs_per_s": tasks / one["run_wall_s"]}
    out["in_process_no_oracle"] = {"total_wall_s": zero["total_wall_s"], "run_wall_s": zero["run_wall_s"],
                                   "runs_per_s": tasks / zero["run_wall_s"]}
    out["oracle_share_of_cpu"] = 1.0 - zero["sum_of_run_cpu_s"] / one["sum_of_run_cpu_s"]
    out["pool_speedup_vs_in_process"] = one["run_wall_s"] / pool["run_wall_s"]
    fixed = pool["total_wall_s"] - pool["run_wall_s"]
    out["extrapolated_100_runs_s"] = fixed + pool["run_wall_s"] * FULL_RUNS / RUNS
    # on a machine shared with other work the wall times above include their load; the CPU
    # time of the simulations does not, so this is the estimate for 2 idle cores
    cpu_per_run = pool["sum_of_run_cpu_s"] / tasks
    out["cpu_per_run_s"] = cpu_per_run
    out["extrapolated_100_runs_idle_s"] = fixed + cpu_per_run * tasks * FULL_RUNS / RUNS / pool["workers"]
    out["failed_runs"] = len(pool_res.summary["failed_runs"])
    out["target_s"] = TARGET_S
    out["meets_target"] = out["extrapolated_100_runs_s"] < TARGET_S
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
