"""Simulation tasks of an experiment and where they run: in process, on a process pool or on Dask.

A :class:`RunTask` is one planner on one run index; :func:`run_task` simulates it and reduces it
to a :class:`RunOutcome` (result rows, a digest of the true target trajectories, maybe the
history).  Worker processes and Dask pickle :func:`run_task` by its module path, so it stays a
top-level function of this module.  :func:`execute` runs a list of tasks on the chosen backend
and sorts the outcomes, so the numbers do not depend on where the runs executed;
:func:`identical_target_motion` checks that every planner saw the same targets in each run.
Options are checked by :mod:`uav_geoloc_sim.experiment`, which builds the tasks.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uav_geoloc_sim import scoring
from uav_geoloc_sim.pipeline import first_aircraft, run_pipeline
from uav_geoloc_sim.scenario import Scenario
from uav_geoloc_sim.scoring import RunRecord

#: Between a planner name and an aircraft count in a run label (``team@2``: ``team`` flown by
#: the scenario's first 2 aircraft).
TEAM_SEPARATOR = "@"


def run_label(planner: str, n_uavs: int | None) -> str:
    """The label of a planner's runs: its name, or ``name@N`` when flown by the first N aircraft."""
    return planner if n_uavs is None else f"{planner}{TEAM_SEPARATOR}{int(n_uavs)}"


def split_label(label: str) -> tuple[str, int | None]:
    """The inverse of :func:`run_label`: ``(planner, n_uavs)``."""
    name, sep, n = label.rpartition(TEAM_SEPARATOR)
    return (name, int(n)) if sep and n.isdigit() else (label, None)


class BackendError(ValueError):
    """A backend cannot be used (dask.distributed missing, Dask scheduler unreachable)."""


class RunFailedError(RuntimeError):
    """One simulation raised; the message names the planner, run and seed and how to rerun it."""


@dataclass(frozen=True)
class RunTask:
    """One simulation to run: a planner on one run index (picklable, sent to workers)."""

    scenario: Scenario
    seed: int
    planner: str
    run: int
    keep_history: bool = False
    keep_going: bool = False
    oracle: bool = True


@dataclass
class RunOutcome:
    """What a worker sends back: the run's result rows, a truth digest, and maybe its history.

    Attributes:
        planner, run, seed: Which run this is.
        rows: One :data:`~uav_geoloc_sim.report.RESULT_COLUMNS` row per target, ordered by id.
        truth_digest: SHA-1 of the true target trajectories (equal across planners of one run index).
        wall_s: The simulation's own wall time.
        cpu_s: The worker process's CPU time for the simulation (independent of other load on the
            machine, unlike ``wall_s``).
        history: The per-frame record, only for the sample run (``None`` otherwise).
        error: With ``keep_going``: the failure message of a run that raised (its rows are empty).
        run_row: The run's :data:`~uav_geoloc_sim.report.RUN_COLUMNS` row (empty for a failed run).
        aircraft: A team's sample run: each aircraft's own record by aircraft name (empty otherwise).
        frame_error_m: Per frame, the mean over targets of the horizontal error ``|estimate - truth|`` (norm
            of north and east), shape (F,), metres; every run keeps it, for the Monte Carlo
            error-vs-time figure (``None`` for a failed run).
    """

    planner: str
    run: int
    seed: int
    rows: list[dict[str, Any]]
    truth_digest: str
    wall_s: float
    history: RunRecord | None = None
    error: str | None = None
    cpu_s: float = 0.0
    run_row: dict[str, Any] = field(default_factory=dict)
    aircraft: dict[str, RunRecord] = field(default_factory=dict)
    frame_error_m: np.ndarray | None = None



def run_task(task: RunTask) -> RunOutcome:
    """Simulate one task and reduce it to result rows (runs in a worker).

    The run is recorded (its cost is negligible) so that the truth digest can be computed; the
    history (and a team's per-aircraft records) is sent back only for the sample run.  A label
    ``planner@N`` (:func:`split_label`) flies the scenario's first N aircraft.
    """
    cpu0 = time.process_time()
    planner, n_uavs = split_label(task.planner)
    try:
        scenario = task.scenario if n_uavs is None else first_aircraft(task.scenario, n_uavs)
        r = run_pipeline(scenario, task.seed, planner, run=task.run, record=True, oracle=task.oracle)
    except Exception as exc:  # noqa: BLE001 - re-raised with the run's identity, picklable
        msg = (f"planner {task.planner!r}, run {task.run}, seed {task.seed} failed: {type(exc).__name__}: "
               f"{exc}; rerun it alone with: python -m uav_geoloc_sim.pipeline --scenario "
               f"{task.scenario.name} --planner {planner} --seed {task.seed} --run {task.run} "
               f"--duration {task.scenario.duration_s:g}" + ("" if n_uavs is None else f" --uavs {n_uavs}"))
        if task.keep_going:
            return RunOutcome(task.planner, task.run, task.seed, [], "", 0.0, None, error=msg)
        raise RunFailedError(msg) from exc
    h = r.history
    assert h is not None
    rows = scoring.result_rows(h, task.planner, task.run, task.seed)
    digest = hashlib.sha1(np.ascontiguousarray(h.p_true_ne_m).tobytes()).hexdigest()
    run_row = scoring.run_row(h, task.planner, task.run, task.seed, r.oracles)
    aircraft = {u.planner: u.history for u in r.per_uav if u.history is not None} if task.keep_history else {}
    horiz = np.linalg.norm(np.asarray(h.x_est[:, :, :2], dtype=float) - h.p_true_ne_m, axis=-1)
    frame_error = horiz.mean(axis=1) if horiz.shape[1] else np.full(horiz.shape[0], np.nan)
    return RunOutcome(task.planner, task.run, task.seed, rows, digest, r.wall_s,
                      h if task.keep_history else None, cpu_s=time.process_time() - cpu0, run_row=run_row,
                      aircraft=aircraft, frame_error_m=frame_error)


def _progress(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc="runs", unit="run", disable=not enabled, dynamic_ncols=True)


def _run_in_process(tasks: Sequence[RunTask], progress: bool) -> list[RunOutcome]:
    out = []
    with _progress(len(tasks), progress) as bar:
        for t in tasks:
            out.append(run_task(t))
            bar.update(1)
    return out


def _run_on_pool(tasks: Sequence[RunTask], workers: int, progress: bool) -> list[RunOutcome]:
    # forkserver, not fork: safe in a process that already runs threads (a Dask client, a test
    # runner); each worker imports the simulator once (about 0.3 s) and then takes task after task
    ctx = multiprocessing.get_context("forkserver")
    out = []
    with ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx) as pool:
        futures = [pool.submit(run_task, t) for t in tasks]
        try:
            with _progress(len(tasks), progress) as bar:
                for fut in as_completed(futures):
                    out.append(fut.result())
                    bar.update(1)
        except BaseException:
            for fut in futures:  # a failure or ^C: do not wait for the queued runs
                fut.cancel()
            raise
    return out


def _run_on_dask(tasks: Sequence[RunTask], address: str, progress: bool) -> list[RunOutcome]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_as_completed
    except ImportError as exc:  # pragma: no cover - pinned in requirements.txt
        raise BackendError(f"--dask-scheduler needs dask.distributed: {exc}") from exc
    try:
        client = Client(address, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise BackendError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from exc
    out = []
    try:
        futures = client.map(run_task, list(tasks), pure=False)
        try:
            with _progress(len(tasks), progress) as bar:
                for fut in dask_as_completed(futures, loop=client.loop):
                    out.append(fut.result())
                    bar.update(1)
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
    return out


def execute(tasks: Sequence[RunTask], labels: Sequence[str], workers: int, dask_scheduler: str | None = None,
            progress: bool = True) -> tuple[list[RunOutcome], str]:
    """Run the tasks on a backend and sort the outcomes by (label as ordered, run).

    Args:
        tasks: The simulations to run.
        labels: Every task's planner label, in the order the outcomes are sorted by.
        workers: Worker processes; 1 (or a single task) runs in this process.
        dask_scheduler: The address of a Dask scheduler to run on instead (``None``: local).
        progress: Show a tqdm progress bar on stderr.

    Returns:
        ``(outcomes, backend)`` with backend ``"in-process"``, ``"process-pool"`` or ``"dask"``.

    Raises:
        BackendError: dask.distributed is missing or the Dask scheduler cannot be reached.
        RunFailedError: A simulation raised (a task without ``keep_going``).
    """
    if dask_scheduler:
        outcomes, backend = _run_on_dask(tasks, dask_scheduler, progress), "dask"
    elif workers == 1 or len(tasks) == 1:
        outcomes, backend = _run_in_process(tasks, progress), "in-process"
    else:
        outcomes, backend = _run_on_pool(tasks, workers, progress), "process-pool"
    order = {p: i for i, p in enumerate(labels)}
    outcomes.sort(key=lambda o: (order[o.planner], o.run))
    return outcomes, backend


def identical_target_motion(outcomes: Iterable[RunOutcome]) -> bool:
    """True when, for every run index, every planner saw the same true target trajectories."""
    by_run: dict[int, set[str]] = {}
    for o in outcomes:
        by_run.setdefault(o.run, set()).add(o.truth_digest)
    return all(len(v) == 1 for v in by_run.values())
