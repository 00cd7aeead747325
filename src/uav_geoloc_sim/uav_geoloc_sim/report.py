"""Tables and summaries of Monte Carlo results, from plain rows.

Everything here works on data, not on the simulator: a *row* is one (planner, run, target)
record with the columns of :data:`RESULT_COLUMNS` (what ``results.csv`` holds).  Rows are made
by :func:`uav_geoloc_sim.scoring.result_rows` from a run's record, in the Monte Carlo
experiment (:mod:`uav_geoloc_sim.experiment`) and in the bag analyser alike; the figures are in
:mod:`uav_geoloc_sim.figures`.

Statistics
----------
* A run's error for one target is its mean over the run's frames (``mean_abs_error_*``); a
  run's *overall* error is the mean over its targets (every target has the same frames), the
  quantity of the paper's Table 2.
* Confidence intervals of errors (non-negative numbers) are 95 % percentile bootstrap
  intervals of the mean over runs of those per-run means (:func:`bootstrap_ci95`:
  :data:`BOOTSTRAP_RESAMPLES` resamples of the runs with replacement, a fixed-seed numpy
  Generator, so the same rows give the same interval); they lie inside the range of the data,
  so they never go negative.  With one run they are undefined (NaN in Python, ``null`` in
  JSON, ``n/a`` in tables).
* The paired difference of planner B against the reference planner A (the first one named) is
  the 95 % t-interval (``mean +- t(0.975, runs - 1) s / sqrt(runs)``, :func:`t_ci95`) of the
  per-run differences ``B - A``, which may be negative: every run index gives both planners the
  same target motion, so the pairing removes the run-to-run spread of the scenario itself.
* The difference % is ``100 (A - B) / A`` on the means over runs, the paper's "Difference (%)"
  (how much smaller B's error is than A's; the paper's A is Method 1 and B is Method 2).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_geoloc_sim import scoring
from uav_geoloc_sim.stats import BOOTSTRAP_RESAMPLES, bootstrap_ci95, t_ci95

FloatArray = NDArray[np.float64]

#: The columns of ``results.csv``, one row per (planner, run, target), in this order.
RESULT_COLUMNS: tuple[str, ...] = (
    "planner", "run", "seed", "target_id", "mean_abs_error_north_m", "mean_abs_error_east_m",
    "rmse_m", "frames_detected", "held_20m_fraction", "longest_unseen_s",
)
_INT_COLUMNS = frozenset({"run", "seed", "target_id", "frames_detected"})
_STR_COLUMNS = frozenset({"planner"})

#: The columns of ``runs.csv``, one row per (planner, run), in this order
#: (:func:`uav_geoloc_sim.scoring.run_row`): frames and blind frames (gimbal mid pose change),
#: the 2-D position NEES sums and their frames (tracks measured within the last second, every
#: track), and each oracle's overall north / east error and held-under-20 m share.
RUN_COLUMNS: tuple[str, ...] = (
    "planner", "run", "seed", "frames", "blind_frames", "nees_pos_measured_sum", "nees_pos_measured_frames",
    "nees_pos_all_sum", "nees_pos_all_frames",
    *(f"{o}_{k}" for o in scoring.ORACLE_NAMES for k in ("north_m", "east_m", "held_20m_fraction")),
)
_RUN_INT_COLUMNS = frozenset({"run", "seed", "frames", "blind_frames", "nees_pos_measured_frames",
                              "nees_pos_all_frames"})

#: The paper's Table 1 (Farmani, Sun, Pack 2014): mean |error| per target (targets 1-5), m.
PAPER_TABLE1: dict[str, dict[str, tuple[float, ...]]] = {
    "method2": {"north": (22.4, 21.1, 37.7, 65.9, 190.0), "east": (25.2, 17.0, 33.2, 47.8, 42.5)},
    "method1": {"north": (37.4, 24.6, 130.3, 91.3, 925.7), "east": (37.4, 23.0, 103.0, 66.1, 90.2)},
}
#: The paper's Table 2: overall mean |error| (m) and its printed difference (%).
PAPER_TABLE2: dict[str, dict[str, float]] = {
    "method2": {"north": 67.4, "east": 33.14},
    "method1": {"north": 241.86, "east": 63.94},
    "difference_pct": {"north": 72.0, "east": 51.0},
}
#: The length of the paper's runs (s); tables of shorter runs say so.
PAPER_DURATION_S = 100.0
_PAPER_LABEL = {"method1": "Method 1", "method2": "Method 2"}
_AXES = (("north", "mean_abs_error_north_m"), ("east", "mean_abs_error_east_m"))


# --------------------------------------------------------------------------- rows and files

def target_rows_from_arrays(planner: str, run: int, seed: int, ids: Sequence[int] | NDArray[np.int64],
                            est_ne_m: FloatArray, true_ne_m: FloatArray,
                            detected: NDArray[np.bool_], frame_period_s: float) -> list[dict[str, Any]]:
    """The result rows of one run from per-frame arrays aligned to ``ids``.

    The arrays are scored as a :class:`~uav_geoloc_sim.scoring.RunRecord`
    (:func:`~uav_geoloc_sim.scoring.record_from_arrays`, then
    :func:`~uav_geoloc_sim.scoring.result_rows`), exactly as the pipeline scores its frames.

    Args:
        planner, run, seed: Copied into every row.
        ids: Target ids, shape (n,), in the order of the arrays' second axis.
        est_ne_m, true_ne_m: Estimated and true north/east positions, shape (F, n, 2), metres.
        detected: Whether each target had a usable detection in each frame, shape (F, n).
        frame_period_s: The frame period, for the longest time unseen.

    Returns:
        One row per target with the keys of :data:`RESULT_COLUMNS`.
    """
    record = scoring.record_from_arrays(ids, est_ne_m, true_ne_m, detected, frame_period_s)
    return scoring.result_rows(record, planner, run, seed)


def _write_csv(path: str | Path, rows: Iterable[Mapping[str, Any]], columns: Sequence[str],
               ints: frozenset[str]) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({c: (repr(float(r[c])) if c not in ints | _STR_COLUMNS else r[c]) for c in columns})


def _read_csv(path: str | Path, columns: Sequence[str], ints: frozenset[str]) -> list[dict[str, Any]]:
    with Path(path).open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [{c: (r[c] if c in _STR_COLUMNS else int(r[c]) if c in ints else float(r[c])) for c in columns if c in r}
            for r in rows]


def write_results_csv(path: str | Path, rows: Iterable[Mapping[str, Any]]) -> None:
    """Write rows with exactly the columns of :data:`RESULT_COLUMNS` (floats at full precision)."""
    _write_csv(path, rows, RESULT_COLUMNS, _INT_COLUMNS)


def read_results_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read a ``results.csv`` back into typed rows (ints, floats, the planner as str)."""
    return _read_csv(path, RESULT_COLUMNS, _INT_COLUMNS)


def write_run_rows_csv(path: str | Path, rows: Iterable[Mapping[str, Any]]) -> None:
    """Write run rows with exactly the columns of :data:`RUN_COLUMNS` (floats at full precision)."""
    _write_csv(path, rows, RUN_COLUMNS, _RUN_INT_COLUMNS)


def read_run_rows_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read a ``runs.csv`` back into typed rows."""
    return _read_csv(path, RUN_COLUMNS, _RUN_INT_COLUMNS)


# --------------------------------------------------------------------------- statistics


def _planner_rows(rows: Sequence[Mapping[str, Any]], planner: str) -> list[Mapping[str, Any]]:
    return [r for r in rows if r["planner"] == planner]


def per_run_matrix(rows: Sequence[Mapping[str, Any]], planner: str, column: str
                   ) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]:
    """One column of one planner's rows as a (runs, targets) matrix.

    Returns:
        ``(runs, target_ids, values)`` with sorted run indices, sorted target ids and
        ``values[i, k]`` the row of ``runs[i]`` and ``target_ids[k]`` (NaN where absent).
    """
    pr = _planner_rows(rows, planner)
    runs = np.array(sorted({int(r["run"]) for r in pr}), dtype=np.int64)
    ids = np.array(sorted({int(r["target_id"]) for r in pr}), dtype=np.int64)
    ri = {int(v): i for i, v in enumerate(runs)}
    ki = {int(v): k for k, v in enumerate(ids)}
    m = np.full((runs.size, ids.size), math.nan)
    for r in pr:
        m[ri[int(r["run"])], ki[int(r["target_id"])]] = float(r[column])
    return runs, ids, m


def _ci_list(lo: float, hi: float) -> list[float | None]:
    return [_json_num(lo), _json_num(hi)]


def _json_num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _ratio(a: float, b: float) -> float:
    return a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.nan


def run_measures(rows: Sequence[Mapping[str, Any]], run_rows: Sequence[Mapping[str, Any]],
                 planner: str) -> tuple[dict[str, float], dict[str, Any]]:
    """A planner's whole-run measures over its runs: consistency, blind time and the floor.

    Args:
        rows: Result rows (:data:`RESULT_COLUMNS`), for the planner's per-run errors.
        run_rows: Run rows (:data:`RUN_COLUMNS`).
        planner: The planner.

    Returns:
        ``(overall, oracle)``.  ``overall``: ``nees_pos_measured_mean`` and
        ``nees_pos_all_mean`` (2-D position NEES pooled over the target-frames of tracks
        detected within the last second, and of every track), ``blind_fraction`` (frames with
        the gimbal mid pose change), ``floor_ratio`` (the mean of the north and east errors over
        the every-frame oracle's, means over the same runs) and ``floor_ratio_in_range`` (the
        same against the in-range oracle); NaN where undefined.  ``oracle``: per oracle name its
        ``mean_abs_error_north_m``, ``mean_abs_error_east_m``, ``held_20m_fraction`` and
        ``ci95``.
    """
    pr = sorted((r for r in run_rows if r["planner"] == planner), key=lambda r: int(r["run"]))

    def total(key: str) -> float:
        return float(sum(float(r[key]) for r in pr))

    overall = {"nees_pos_measured_mean": _ratio(total("nees_pos_measured_sum"), total("nees_pos_measured_frames")),
               "nees_pos_all_mean": _ratio(total("nees_pos_all_sum"), total("nees_pos_all_frames")),
               "blind_fraction": _ratio(total("blind_frames"), total("frames"))}
    runs, _, north = per_run_matrix(rows, planner, "mean_abs_error_north_m")
    _, _, east = per_run_matrix(rows, planner, "mean_abs_error_east_m")
    own = dict(zip(runs.tolist(), (0.5 * (north.mean(axis=1) + east.mean(axis=1))).tolist()))
    oracle: dict[str, Any] = {}
    for name, key in zip(scoring.ORACLE_NAMES, ("floor_ratio", "floor_ratio_in_range")):
        on = np.array([float(r[f"{name}_north_m"]) for r in pr])
        oe = np.array([float(r[f"{name}_east_m"]) for r in pr])
        oh = np.array([float(r[f"{name}_held_20m_fraction"]) for r in pr])
        ok = np.isfinite(on) & np.isfinite(oe) & np.array([int(r["run"]) in own for r in pr], dtype=bool)
        mine = np.array([own[int(r["run"])] for r, k in zip(pr, ok) if k])
        overall[key] = _ratio(float(mine.mean()), float(0.5 * (on[ok] + oe[ok]).mean())) if ok.any() else math.nan
        n_m, n_lo, n_hi = bootstrap_ci95(on[ok])
        e_m, e_lo, e_hi = bootstrap_ci95(oe[ok])
        oracle[name] = {"mean_abs_error_north_m": n_m, "mean_abs_error_east_m": e_m,
                        "held_20m_fraction": float(oh[ok].mean()) if ok.any() else math.nan,
                        "ci95": {"north_m": _ci_list(n_lo, n_hi), "east_m": _ci_list(e_lo, e_hi)}}
    return overall, oracle


def summarize(rows: Sequence[Mapping[str, Any]], planners: Sequence[str], *, scenario: str, runs: int,
              duration_s: float, extra: Mapping[str, Any] | None = None,
              run_rows: Sequence[Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """The ``summary.json`` document of an experiment, from its rows.

    Args:
        rows: Result rows (:data:`RESULT_COLUMNS`) of every planner.
        planners: Planner names in report order; the first is the reference A of the paired differences.
        scenario, runs, duration_s: Copied into the document.
        extra: More top-level keys (seed, timing, ...), merged in last.
        run_rows: Run rows (:data:`RUN_COLUMNS`) of every planner, when there are any.

    Returns:
        ``{"scenario", "runs", "duration_s", "planners": {NAME: {"overall": {...}, "ci95":
        {"north_m", "east_m"}, "per_target": [...]}}, "paired_differences": {...}}``.
        ``overall`` holds the means over runs of the per-run overall errors, the pooled RMSE
        (root of the mean square over every run, target and frame) and the held-under-20 m
        fraction over all frames; ``per_target`` the same per target id with its own ``ci95``.
        With ``run_rows``, ``overall`` also holds the measures of :func:`run_measures`
        (``nees_pos_measured_mean``, ``nees_pos_all_mean``, ``blind_fraction``,
        ``floor_ratio``, ``floor_ratio_in_range``) and each planner an ``oracle`` entry (the
        errors of the oracles of its runs).
    """
    doc: dict[str, Any] = {"scenario": scenario, "runs": int(runs), "duration_s": float(duration_s),
                           "planners": {}}
    for name in planners:
        _, ids, north = per_run_matrix(rows, name, "mean_abs_error_north_m")
        _, _, east = per_run_matrix(rows, name, "mean_abs_error_east_m")
        _, _, rmse = per_run_matrix(rows, name, "rmse_m")
        _, _, held = per_run_matrix(rows, name, "held_20m_fraction")
        _, _, det = per_run_matrix(rows, name, "frames_detected")
        _, _, unseen = per_run_matrix(rows, name, "longest_unseen_s")
        mn, lo_n, hi_n = bootstrap_ci95(north.mean(axis=1))
        me, lo_e, hi_e = bootstrap_ci95(east.mean(axis=1))
        per_target = []
        for k, tid in enumerate(ids):
            tn, tln, thn = bootstrap_ci95(north[:, k])
            te, tle, the = bootstrap_ci95(east[:, k])
            per_target.append({
                "id": int(tid), "mean_abs_error_north_m": tn, "mean_abs_error_east_m": te,
                "rmse_m": float(np.sqrt(np.mean(rmse[:, k] ** 2))),
                "held_20m_fraction": float(np.mean(held[:, k])),
                "frames_detected": float(np.mean(det[:, k])),
                "longest_unseen_s": float(np.mean(unseen[:, k])),
                "ci95": {"north_m": _ci_list(tln, thn), "east_m": _ci_list(tle, the)},
            })
        doc["planners"][name] = {
            "overall": {"mean_abs_error_north_m": mn, "mean_abs_error_east_m": me,
                        "rmse_m": float(np.sqrt(np.mean(rmse ** 2))),
                        "held_20m_fraction": float(np.mean(held))},
            "ci95": {"north_m": _ci_list(lo_n, hi_n), "east_m": _ci_list(lo_e, hi_e)},
            "per_target": per_target,
        }
        if run_rows is not None:
            more, oracle = run_measures(rows, run_rows, name)
            doc["planners"][name]["overall"].update(more)
            doc["planners"][name]["oracle"] = oracle
    doc["paired_differences"] = {}
    for b in planners[1:]:
        a = planners[0]
        entry: dict[str, Any] = {"reference": a, "planner": b}
        for axis, col in _AXES:
            d = paired_overall_difference(rows, a, b, col)
            m, lo, hi = t_ci95(d)
            ma = doc["planners"][a]["overall"][col]
            entry[f"{axis}_m"] = {"mean": _json_num(m), "ci95": _ci_list(lo, hi), "runs": int(d.size)}
            entry[f"difference_pct_{axis}"] = _json_num(difference_pct(ma, doc["planners"][b]["overall"][col]))
        held = 100.0 * paired_overall_difference(rows, a, b, "held_20m_fraction")  # percentage points
        m, lo, hi = t_ci95(held)
        entry["held_20m_points"] = {"mean": _json_num(m), "ci95": _ci_list(lo, hi), "runs": int(held.size)}
        doc["paired_differences"][f"{b}-{a}"] = entry
    if extra:
        doc.update(extra)
    return doc


def paired_overall_difference(rows: Sequence[Mapping[str, Any]], a: str, b: str, column: str,
                              target_id: int | None = None) -> FloatArray:
    """Per-run ``B - A`` of a column (the overall mean over targets, or one target's value).

    Only runs present for both planners are paired.
    """
    runs_a, ids_a, va = per_run_matrix(rows, a, column)
    runs_b, ids_b, vb = per_run_matrix(rows, b, column)
    common = np.intersect1d(runs_a, runs_b)
    ia, ib = np.searchsorted(runs_a, common), np.searchsorted(runs_b, common)
    diff: FloatArray
    if target_id is None:
        diff = vb[ib].mean(axis=1) - va[ia].mean(axis=1)
        return diff
    ka, kb = np.flatnonzero(ids_a == target_id), np.flatnonzero(ids_b == target_id)
    if ka.size == 0 or kb.size == 0:
        return np.zeros(0)
    diff = vb[ib, kb[0]] - va[ia, ka[0]]
    return diff


def difference_pct(a: float, b: float) -> float:
    """The paper's difference %: ``100 (a - b) / a`` (positive when b's error is smaller)."""
    return 100.0 * (a - b) / a if a != 0 and math.isfinite(a) and math.isfinite(b) else math.nan


def write_summary_json(path: str | Path, summary: Mapping[str, Any]) -> None:
    """Write a summary document as indented JSON (non-finite numbers as ``null``)."""

    def clean(o: Any) -> Any:
        if isinstance(o, float):
            return o if math.isfinite(o) else None
        if isinstance(o, Mapping):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        return o

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(clean(summary), indent=2, allow_nan=False) + "\n")


# --------------------------------------------------------------------------- the markdown table

def _fmt(m: float, lo: float = math.nan, hi: float = math.nan, digits: int = 1) -> str:
    if not math.isfinite(m):
        return "n/a"
    if math.isfinite(lo) and math.isfinite(hi):
        return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"
    return f"{m:.{digits}f}"


def _paper_num(v: float) -> str:
    return f"{v:g}"


def format_table_md(rows: Sequence[Mapping[str, Any]], planners: Sequence[str], *, scenario: str,
                    runs: int, duration_s: float, seed: int | None = None, title: str | None = None,
                    notes: Sequence[str] = (), run_rows: Sequence[Mapping[str, Any]] | None = None) -> str:
    """The paper's Tables 1 and 2 for our rows, with 95 % CIs and the paper's numbers beside.

    Args:
        rows: Result rows (:data:`RESULT_COLUMNS`).
        planners: Planner names in report order; the first is the reference A, each other one is B in
            ``B - A`` and in the difference % ``100 (A - B) / A``.  Planners named ``method1`` and
            ``method2`` get the paper's Method 1 / Method 2 rows beside them; with other names the
            paper's rows are listed for reference.
        scenario, runs, duration_s, seed: For the heading.
        title: Overrides the heading's first line.
        notes: More lines for the notes section.
        run_rows: Run rows (:data:`RUN_COLUMNS`): with them, a section of each planner's error against the
            floor of its own runs, its NEES and its blind share (:func:`format_floor_table`).

    Returns:
        Markdown text (headings, pipe tables, notes).
    """
    n_ids = max((len(per_run_matrix(rows, p, "rmse_m")[1]) for p in planners), default=0)
    ids = per_run_matrix(rows, planners[0], "rmse_m")[1] if planners else np.zeros(0, dtype=np.int64)
    a = planners[0] if planners else ""
    lines: list[str] = []
    lines.append(f"# {title or 'Monte Carlo experiment'}")
    seed_s = f", seed {seed}" if seed is not None else ""
    lines.append("")
    lines.append(f"Scenario `{scenario}`, {runs} runs of {duration_s:g} s{seed_s}; planners "
                 + ", ".join(f"`{p}`" for p in planners)
                 + ". Cells: mean over runs [95 % CI]: errors with a percentile bootstrap of the mean over "
                 f"runs ({BOOTSTRAP_RESAMPLES} resamples, fixed seed; never below 0), paired differences "
                 "B - A with a t-interval over the per-run differences (may be negative).")
    lines.append("")
    if duration_s < PAPER_DURATION_S:
        lines.append(f"> **Warning: runs of {duration_s:g} s: the paper's numbers are for {PAPER_DURATION_S:g} s "
                     "runs**; errors of shorter runs are not comparable with them.")
        lines.append("")

    # ---- Table 1
    lines.append("## Table 1: mean target geolocation error per target (m)")
    lines.append("")
    head = ["axis", "row"] + [f"id {int(i)} / paper T{k + 1}" if k < 5 else f"id {int(i)}"
                              for k, i in enumerate(ids)]
    head += ["mean of targets"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    named_paper = [p for p in planners if p in PAPER_TABLE1]
    for axis, col in _AXES:
        for p in planners:
            _, pids, m = per_run_matrix(rows, p, col)
            cells = [_fmt(*bootstrap_ci95(m[:, k])) for k in range(pids.size)]
            cells += [""] * (n_ids - len(cells))
            cells.append(_fmt(*bootstrap_ci95(m.mean(axis=1))))
            lines.append(f"| {axis} | `{p}` (ours) | " + " | ".join(cells) + " |")
            if p in PAPER_TABLE1:
                lines.append(_paper_row1(axis, p, n_ids))
        for b in planners[1:]:
            cells = []
            for tid in ids:
                cells.append(_fmt(*t_ci95(paired_overall_difference(rows, a, b, col, int(tid)))))
            cells += [""] * (n_ids - len(cells))
            cells.append(_fmt(*t_ci95(paired_overall_difference(rows, a, b, col))))
            lines.append(f"| {axis} | `{b}` - `{a}` paired (ours) | " + " | ".join(cells) + " |")
        if "method1" in named_paper and "method2" in named_paper:
            pd = [m2 - m1 for m1, m2 in zip(PAPER_TABLE1["method1"][axis], PAPER_TABLE1["method2"][axis])]
            cells = [_paper_num(round(v, 2)) for v in pd][:n_ids] + [""] * max(n_ids - 5, 0)
            cells.append(_paper_num(round(float(np.mean(pd)), 2)))
            lines.append(f"| {axis} | Method 2 - Method 1 (paper) | " + " | ".join(cells) + " |")
        if not named_paper:
            for key in ("method1", "method2"):
                lines.append(_paper_row1(axis, key, n_ids))
    lines.append("")

    # ---- Table 2
    lines.append("## Table 2: overall mean target geolocation error (m)")
    lines.append("")
    lines.append("| axis | planner | ours: mean [95 % CI] | paper | ours: difference (%) | paper: difference (%) |")
    lines.append("|---|---|---|---|---|---|")
    means: dict[tuple[str, str], float] = {}
    for axis, col in _AXES:
        for p in planners:
            _, _, m = per_run_matrix(rows, p, col)
            mean, lo, hi = bootstrap_ci95(m.mean(axis=1))
            means[(p, axis)] = mean
            paper = _paper_num(PAPER_TABLE2[p][axis]) if p in PAPER_TABLE2 and p != "difference_pct" else ""
            diff = ""
            paper_diff = ""
            if p != a and planners:
                diff = _fmt(difference_pct(means[(a, axis)], mean), digits=0)
                if p == "method2" and a == "method1":
                    paper_diff = _paper_num(PAPER_TABLE2["difference_pct"][axis])
            lines.append(f"| {axis} | `{p}` (ours) | {_fmt(mean, lo, hi)} | {paper} | {diff} | {paper_diff} |")
        for b in planners[1:]:
            d = paired_overall_difference(rows, a, b, col)
            lines.append(f"| {axis} | `{b}` - `{a}` paired (ours) | {_fmt(*t_ci95(d))} | | | |")
        if not named_paper:
            for key in ("method1", "method2"):
                pdiff = _paper_num(PAPER_TABLE2["difference_pct"][axis]) if key == "method2" else ""
                lines.append(f"| {axis} | {_PAPER_LABEL[key]} (paper) | | "
                             f"{_paper_num(PAPER_TABLE2[key][axis])} | | {pdiff} |")
    lines.append("")

    # ---- more than the paper reports
    lines.append("## Other measures (ours)")
    lines.append("")
    lines.append("| planner | RMSE (m, pooled) | held under 20 m (% of frames) | frames detected per target "
                 "(mean) | longest time unseen per target (s, mean) |")
    lines.append("|---|---|---|---|---|")
    for p in planners:
        _, _, rmse = per_run_matrix(rows, p, "rmse_m")
        _, _, held = per_run_matrix(rows, p, "held_20m_fraction")
        _, _, det = per_run_matrix(rows, p, "frames_detected")
        _, _, uns = per_run_matrix(rows, p, "longest_unseen_s")
        lines.append(f"| `{p}` | {float(np.sqrt(np.mean(rmse ** 2))):.1f} | {100 * float(np.mean(held)):.1f} | "
                     f"{float(np.mean(det)):.0f} | {float(np.mean(uns)):.1f} |")
    lines.append("")

    # ---- the floor
    if run_rows is not None:
        doc = summarize(rows, planners, scenario=scenario, runs=runs, duration_s=duration_s, run_rows=run_rows)
        lines.append("## The floor, the filter's consistency and the blind share (ours)")
        lines.append("")
        lines.extend(format_floor_table(doc))
        lines.append("")

    # ---- notes
    lines.append("## Notes")
    lines.append("")
    lines.append("- Targets in our runs are ordered by id (0, 1, ...), which has no relation to the paper's "
                 "target numbering: the paper's targets 1-5 are printed in the same columns only to put the "
                 "numbers side by side. Compare per-target spreads and the means of targets, not columns.")
    lines.append("- A run's overall error is the mean over its targets of the mean over frames of |estimate - "
                 "truth| per axis (the paper's Table 2 equals the mean of its Table 1 rows).")
    lines.append(f"- Paired rows: per-run differences `B - A` against the first planner (`{a}`); every run index "
                 "gives every planner the same target motion and initial conditions. A CI that excludes 0 "
                 "means the planners differ at the 5 % level.")
    lines.append(f"- Difference (%) = 100 (A - B) / A with A = `{a}`: how much smaller B's error is than A's, "
                 "the paper's convention (A = Method 1, B = Method 2). Recomputed from the paper's own Table 2 "
                 "it is 72 % north and 48 % east; the paper prints 51 % east.")
    lines.append(f"- 95 % CIs of errors: percentile bootstrap of the mean over runs ({BOOTSTRAP_RESAMPLES} "
                 "resamples of the runs, fixed-seed numpy Generator, so deterministic); they stay inside the "
                 "range of the per-run errors and never go below 0. Paired differences `B - A` use the "
                 "t-interval of the per-run differences, which may be negative.")
    lines.append("- RMSE is pooled over all runs, targets and frames; \"held under 20 m\" counts frames with a "
                 "horizontal error below 20 m; \"longest time unseen\" is the longest stretch without a usable "
                 "detection (a target never seen counts the whole run).")
    lines.extend(f"- {n}" for n in notes)
    lines.append("")
    return "\n".join(lines)


def format_floor_table(summary: Mapping[str, Any]) -> list[str]:
    """Each planner's error against the oracles of its own runs, its NEES and blind share (Markdown).

    Args:
        summary: A :func:`summarize` document made with run rows.

    Returns:
        The table's lines and a line saying what the columns are.
    """
    def f(v: Any, fmt: str = ".1f") -> str:
        return "n/a" if v is None or not math.isfinite(float(v)) else format(float(v), fmt)

    lines = ["| planner | error N / E m | every-frame floor N / E m | x every-frame floor | in-range floor N / E m "
             "| x in-range floor | NEES, measured within 1 s | NEES, all tracks | blind frames |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, d in summary["planners"].items():
        o, orc = d["overall"], d.get("oracle", {})
        ef, ir = orc.get("every_frame", {}), orc.get("in_range", {})
        lines.append(
            f"| `{name}` | {f(o['mean_abs_error_north_m'])} / {f(o['mean_abs_error_east_m'])} | "
            f"{f(ef.get('mean_abs_error_north_m'))} / {f(ef.get('mean_abs_error_east_m'))} | "
            f"{f(o.get('floor_ratio'), '.2f')} | "
            f"{f(ir.get('mean_abs_error_north_m'))} / {f(ir.get('mean_abs_error_east_m'))} | "
            f"{f(o.get('floor_ratio_in_range'), '.2f')} | {f(o.get('nees_pos_measured_mean'))} | "
            f"{f(o.get('nees_pos_all_mean'))} | {f(100 * o['blind_fraction'] if 'blind_fraction' in o else None, '.0f')}% |")
    lines += ["", "Floors: the oracles of each planner's own runs (same seeds, same UAV path, same tracker options; "
              "every target detected every frame, or every target within the camera's slant range, with the "
              "real pixel, encoder, attitude and GPS noise). x floor: the mean of the north and east errors over "
              "the oracle's. NEES: the 2-D position NEES pooled over target-frames (a consistent filter averages "
              "2). Blind: frames with the gimbal mid pose change."]
    return lines


def _paper_row1(axis: str, key: str, n_ids: int) -> str:
    vals = PAPER_TABLE1[key][axis]
    cells = [_paper_num(v) for v in vals][:n_ids] + [""] * max(n_ids - 5, 0)
    cells.append(_paper_num(round(float(np.mean(vals)), 2)))
    return f"| {axis} | {_PAPER_LABEL[key]} (paper) | " + " | ".join(cells) + " |"


def write_table_md(path: str | Path, rows: Sequence[Mapping[str, Any]], planners: Sequence[str],
                   **kwargs: Any) -> None:
    """Write :func:`format_table_md` to ``path`` (keyword arguments as there)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(format_table_md(rows, planners, **kwargs))
