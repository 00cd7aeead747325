"""Tables, summaries and figures of Monte Carlo results, from plain rows and numpy arrays.

Everything here works on data, not on the simulator: a *row* is one (planner, run, target)
record with the columns of :data:`RESULT_COLUMNS` (what ``results.csv`` holds), and the figures
take per-frame numpy arrays.  The Monte Carlo experiment (:mod:`uav_geoloc_sim.experiment`)
builds the rows from :class:`~uav_geoloc_sim.pipeline.RunResult` objects; a bag analyser can
build the same rows from recorded tracks and truth with :func:`target_rows_from_arrays` and reuse
every table and figure function unchanged.

Statistics
----------
* A run's error for one target is its mean over the run's frames (``mean_abs_error_*``); a
  run's *overall* error is the mean over its targets (every target has the same frames), the
  quantity of the paper's Table 2.
* Confidence intervals are 95 % t-intervals over runs of those per-run means
  (``mean +- t(0.975, runs - 1) s / sqrt(runs)``); with one run they are undefined (NaN in
  Python, ``null`` in JSON, ``n/a`` in tables).
* The paired difference of planner B against the reference planner A (the first one named) is
  the t-interval of the per-run differences ``B - A``: every run index gives both planners the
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

FloatArray = NDArray[np.float64]

#: The columns of ``results.csv``, one row per (planner, run, target), in this order.
RESULT_COLUMNS: tuple[str, ...] = (
    "planner", "run", "seed", "target_id", "mean_abs_error_north_m", "mean_abs_error_east_m",
    "rmse_m", "frames_detected", "held_20m_fraction", "longest_unseen_s",
)
_INT_COLUMNS = frozenset({"run", "seed", "target_id", "frames_detected"})
_STR_COLUMNS = frozenset({"planner"})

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
_PAPER_LABEL = {"method1": "Method 1", "method2": "Method 2"}
_AXES = (("north", "mean_abs_error_north_m"), ("east", "mean_abs_error_east_m"))


# --------------------------------------------------------------------------- rows and files

def target_rows_from_arrays(planner: str, run: int, seed: int, ids: Sequence[int] | NDArray[np.int64],
                            est_ne_m: FloatArray, true_ne_m: FloatArray,
                            detected: NDArray[np.bool_], frame_period_s: float) -> list[dict[str, Any]]:
    """The result rows of one run from its per-frame arrays (what a bag analyser has).

    Parameters
    ----------
    planner, run, seed
        Copied into every row.
    ids
        Target ids, shape (n,), in the order of the arrays' second axis.
    est_ne_m, true_ne_m
        Estimated and true north/east positions, shape (F, n, 2), metres.
    detected
        Whether each target had a usable detection in each frame, shape (F, n).
    frame_period_s
        The frame period, for :func:`longest_unseen_s`.

    Returns
    -------
    list of dict
        One row per target with the keys of :data:`RESULT_COLUMNS`; the error columns equal
        :meth:`RunResult.per_target` of the same run.
    """
    d = np.asarray(est_ne_m, dtype=float) - np.asarray(true_ne_m, dtype=float)
    if d.ndim != 3 or d.shape[2] != 2:
        raise ValueError(f"est_ne_m and true_ne_m must have shape (F, n, 2), got {d.shape}")
    det = np.asarray(detected, dtype=bool)
    if det.shape != d.shape[:2] or len(ids) != d.shape[1]:
        raise ValueError(f"detected must have shape {d.shape[:2]} and ids {d.shape[1]} entries, "
                         f"got {det.shape} and {len(ids)}")
    sq = d[..., 0] ** 2 + d[..., 1] ** 2
    mean_abs = np.abs(d).mean(axis=0) if d.shape[0] else np.zeros((d.shape[1], 2))
    rmse = np.sqrt(sq.mean(axis=0)) if d.shape[0] else np.zeros(d.shape[1])
    held = (sq < 400.0).mean(axis=0) if d.shape[0] else np.zeros(d.shape[1])
    unseen = longest_unseen_s(det, frame_period_s)
    return [
        {"planner": planner, "run": int(run), "seed": int(seed), "target_id": int(i),
         "mean_abs_error_north_m": float(mean_abs[k, 0]), "mean_abs_error_east_m": float(mean_abs[k, 1]),
         "rmse_m": float(rmse[k]), "frames_detected": int(det[:, k].sum()),
         "held_20m_fraction": float(held[k]), "longest_unseen_s": float(unseen[k])}
        for k, i in enumerate(ids)
    ]


def longest_unseen_s(detected: NDArray[np.bool_], frame_period_s: float) -> FloatArray:
    """Per target, the longest stretch of consecutive frames without a usable detection.

    Parameters
    ----------
    detected
        Shape (F, n): whether target k was detected (with a usable gimbal) in frame f.
    frame_period_s
        The frame period Ts; the result is a number of frames times Ts.

    Returns
    -------
    numpy.ndarray
        Shape (n,), seconds.  A stretch may start at the first frame or end at the last one; a
        target never seen gives ``F * Ts``.
    """
    det = np.asarray(detected, dtype=bool)
    if det.ndim != 2:
        raise ValueError(f"detected must have shape (frames, targets), got {det.shape}")
    F, n = det.shape
    out = np.zeros(n)
    for k in range(n):  # once per target per run, not a per-frame path
        seen = np.flatnonzero(det[:, k])
        edges = np.concatenate(([-1], seen, [F]))
        out[k] = float(np.max(np.diff(edges) - 1)) * frame_period_s
    return np.round(out, 9)  # frames x Ts, without the 47.800000000000004 of binary rounding


def write_results_csv(path: str | Path, rows: Iterable[Mapping[str, Any]]) -> None:
    """Write rows with exactly the columns of :data:`RESULT_COLUMNS` (floats at full precision)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(RESULT_COLUMNS), extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({c: (repr(float(r[c])) if c not in _INT_COLUMNS | _STR_COLUMNS else r[c])
                        for c in RESULT_COLUMNS})


def read_results_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read a ``results.csv`` back into typed rows (ints, floats, the planner as str)."""
    with Path(path).open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for r in rows:
        out.append({c: (r[c] if c in _STR_COLUMNS else int(r[c]) if c in _INT_COLUMNS else float(r[c]))
                    for c in RESULT_COLUMNS if c in r})
    return out


# --------------------------------------------------------------------------- statistics

def t_ci95(values: Sequence[float] | FloatArray) -> tuple[float, float, float]:
    """Mean and 95 % t-interval of ``values`` (independent per-run numbers).

    Returns
    -------
    tuple of float
        ``(mean, low, high)``; the bounds are NaN for fewer than two values.
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if x.size < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return m, m - half, m + half


def _planner_rows(rows: Sequence[Mapping[str, Any]], planner: str) -> list[Mapping[str, Any]]:
    return [r for r in rows if r["planner"] == planner]


def per_run_matrix(rows: Sequence[Mapping[str, Any]], planner: str, column: str
                   ) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]:
    """One column of one planner's rows as a (runs, targets) matrix.

    Returns
    -------
    tuple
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


def summarize(rows: Sequence[Mapping[str, Any]], planners: Sequence[str], *, scenario: str, runs: int,
              duration_s: float, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``summary.json`` document of an experiment, from its rows.

    Parameters
    ----------
    rows
        Result rows (:data:`RESULT_COLUMNS`) of every planner.
    planners
        Planner names in report order; the first is the reference A of the paired differences.
    scenario, runs, duration_s
        Copied into the document.
    extra
        More top-level keys (seed, timing, ...), merged in last.

    Returns
    -------
    dict
        ``{"scenario", "runs", "duration_s", "planners": {NAME: {"overall": {...}, "ci95":
        {"north_m", "east_m"}, "per_target": [...]}}, "paired_differences": {...}}``.
        ``overall`` holds the means over runs of the per-run overall errors, the pooled RMSE
        (root of the mean square over every run, target and frame) and the held-under-20 m
        fraction over all frames; ``per_target`` the same per target id with its own ``ci95``.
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
        mn, lo_n, hi_n = t_ci95(north.mean(axis=1))
        me, lo_e, hi_e = t_ci95(east.mean(axis=1))
        per_target = []
        for k, tid in enumerate(ids):
            tn, tln, thn = t_ci95(north[:, k])
            te, tle, the = t_ci95(east[:, k])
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
    if target_id is None:
        return vb[ib].mean(axis=1) - va[ia].mean(axis=1)
    ka, kb = np.flatnonzero(ids_a == target_id), np.flatnonzero(ids_b == target_id)
    if ka.size == 0 or kb.size == 0:
        return np.zeros(0)
    return vb[ib, kb[0]] - va[ia, ka[0]]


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
                    notes: Sequence[str] = ()) -> str:
    """The paper's Tables 1 and 2 for our rows, with 95 % CIs and the paper's numbers beside.

    Parameters
    ----------
    rows
        Result rows (:data:`RESULT_COLUMNS`).
    planners
        Planner names in report order; the first is the reference A, each other one is B in
        ``B - A`` and in the difference % ``100 (A - B) / A``.  Planners named ``method1`` and
        ``method2`` get the paper's Method 1 / Method 2 rows beside them; with other names the
        paper's rows are listed for reference.
    scenario, runs, duration_s, seed
        For the heading.
    title
        Overrides the heading's first line.
    notes
        More lines for the notes section.

    Returns
    -------
    str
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
                 + ". Cells: mean over runs [95 % CI, t-distribution over the per-run means].")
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
            cells = [_fmt(*t_ci95(m[:, k])) for k in range(pids.size)]
            cells += [""] * (n_ids - len(cells))
            cells.append(_fmt(*t_ci95(m.mean(axis=1))))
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
            mean, lo, hi = t_ci95(m.mean(axis=1))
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
    lines.append("- RMSE is pooled over all runs, targets and frames; \"held under 20 m\" counts frames with a "
                 "horizontal error below 20 m; \"longest time unseen\" is the longest stretch without a usable "
                 "detection (a target never seen counts the whole run).")
    lines.extend(f"- {n}" for n in notes)
    lines.append("")
    return "\n".join(lines)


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


# --------------------------------------------------------------------------- figures

_STYLES = ("-", "--", ":", "-.")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_errors(path: str | Path, t_s: FloatArray, err_ne_by_planner: Mapping[str, FloatArray], *,
                target_id: int, seen_by_planner: Mapping[str, NDArray[np.bool_]] | None = None,
                title: str | None = None) -> None:
    """One target's geolocation error against time, north and east, every planner (Figs 3-7).

    Parameters
    ----------
    path
        The PNG to write.
    t_s
        Frame times, shape (F,).
    err_ne_by_planner
        Per planner, estimate minus truth in north and east, shape (F, 2), metres.
    target_id
        For the title.
    seen_by_planner
        Optional per planner, shape (F,): frames with a usable detection, drawn as a strip of
        ticks under the curves.
    title
        Overrides the title.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, constrained_layout=True)
    for ax, j, axis in ((axes[0], 0, "north"), (axes[1], 1, "east")):
        _error_axis(ax, t_s, {p: e[:, j] for p, e in err_ne_by_planner.items()}, seen_by_planner)
        ax.set_ylabel(f"{axis} error (m)")
    axes[1].set_xlabel("time (s)")
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(title or f"Target {target_id}: geolocation error (estimate - truth)")
    _save(fig, path)


def plot_errors_grid(path: str | Path, t_s: FloatArray, err_ne_by_planner: Mapping[str, FloatArray],
                     ids: Sequence[int] | NDArray[np.int64], *,
                     seen_by_planner: Mapping[str, NDArray[np.bool_]] | None = None,
                     title: str | None = None) -> None:
    """Every target's error against time in one figure: a row per target, north and east columns.

    Parameters
    ----------
    path, t_s, title
        As :func:`plot_errors`.
    err_ne_by_planner
        Per planner, estimate minus truth, shape (F, n, 2), metres.
    ids
        Target ids, shape (n,).
    seen_by_planner
        Optional per planner, shape (F, n).
    """
    plt = _pyplot()
    n = len(ids)
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.9 * n + 1.0), sharex=True, squeeze=False,
                             constrained_layout=True)
    for k, tid in enumerate(ids):
        for j, axis in enumerate(("north", "east")):
            ax = axes[k, j]
            seen = {p: s[:, k] for p, s in seen_by_planner.items()} if seen_by_planner else None
            _error_axis(ax, t_s, {p: e[:, k, j] for p, e in err_ne_by_planner.items()}, seen)
            ax.set_ylabel(f"id {int(tid)} {axis} (m)", fontsize=8)
            ax.tick_params(labelsize=7)
    for j in range(2):
        axes[-1, j].set_xlabel("time (s)")
    axes[0, 0].legend(loc="best", fontsize=7)
    fig.suptitle(title or "Geolocation error (estimate - truth) per target")
    _save(fig, path)


def _error_axis(ax: Any, t_s: FloatArray, err_by_planner: Mapping[str, FloatArray],
                seen_by_planner: Mapping[str, NDArray[np.bool_]] | None) -> None:
    lines = []
    for i, (p, e) in enumerate(err_by_planner.items()):
        (ln,) = ax.plot(t_s, e, _STYLES[i % len(_STYLES)], lw=1.2, label=p)
        lines.append(ln)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.grid(True, alpha=0.3)
    if seen_by_planner:
        lo, hi = ax.get_ylim()
        span = hi - lo
        ax.set_ylim(lo - 0.12 * span * len(seen_by_planner), hi)
        for i, s in enumerate(seen_by_planner.values()):
            y = lo - 0.12 * span * (i + 0.5)
            tt = np.asarray(t_s)[np.asarray(s, dtype=bool)]
            color = lines[i].get_color() if i < len(lines) else "k"
            ax.plot(tt, np.full(tt.shape, y), "|", ms=6, mew=1.3, color=color, alpha=0.9)


def plot_trajectories(path: str | Path, targets_ne_m: FloatArray, uav_ne_by_planner: Mapping[str, FloatArray],
                      ids: Sequence[int] | NDArray[np.int64], *,
                      est_ne_by_planner: Mapping[str, FloatArray] | None = None,
                      title: str | None = None) -> None:
    """Target and UAV trajectories of one run, a panel per planner (Fig. 8).

    Parameters
    ----------
    path
        The PNG to write.
    targets_ne_m
        True target positions, shape (F, n, 2) (north, east), metres; identical for every
        planner of one run index.
    uav_ne_by_planner
        Per planner, the UAV's true north/east path, shape (F, 2).
    ids
        Target ids, shape (n,).
    est_ne_by_planner
        Optional per planner, the estimated target positions, shape (F, n, 2), drawn dotted.
    title
        Overrides the title.
    """
    plt = _pyplot()
    names = list(uav_ne_by_planner)
    fig, axes = plt.subplots(1, len(names), figsize=(5.6 * len(names), 5.6), squeeze=False,
                             constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    tg = np.asarray(targets_ne_m, dtype=float)
    all_e = [tg[..., 1].ravel()] + [np.asarray(u)[:, 1] for u in uav_ne_by_planner.values()]
    all_n = [tg[..., 0].ravel()] + [np.asarray(u)[:, 0] for u in uav_ne_by_planner.values()]
    e_lim = (float(np.min(np.concatenate(all_e))), float(np.max(np.concatenate(all_e))))
    n_lim = (float(np.min(np.concatenate(all_n))), float(np.max(np.concatenate(all_n))))
    pad = 0.05 * max(e_lim[1] - e_lim[0], n_lim[1] - n_lim[0], 1.0)
    for ax, p in zip(axes[0], names):
        for k, tid in enumerate(ids):
            c = colors[(k + 1) % len(colors)]
            ax.plot(tg[:, k, 1], tg[:, k, 0], "-", color=c, lw=1.5, label=f"target {int(tid)}")
            ax.plot(tg[0, k, 1], tg[0, k, 0], "o", color=c, ms=5)
            if est_ne_by_planner is not None and p in est_ne_by_planner:
                est = np.asarray(est_ne_by_planner[p])
                ax.plot(est[:, k, 1], est[:, k, 0], ":", color=c, lw=0.9, alpha=0.8)
        u = np.asarray(uav_ne_by_planner[p])
        ax.plot(u[:, 1], u[:, 0], "-", color="k", lw=1.0, label="UAV")
        ax.plot(u[0, 1], u[0, 0], "^", color="k", ms=7)
        ax.set_xlim(e_lim[0] - pad, e_lim[1] + pad)
        ax.set_ylim(n_lim[0] - pad, n_lim[1] + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_title(f"{p}")
    axes[0, 0].legend(loc="best", fontsize=7)
    note = " (dotted: estimates)" if est_ne_by_planner is not None else ""
    fig.suptitle((title or "Target and UAV trajectories") + "; circles/triangle: start" + note)
    _save(fig, path)


def _save(fig: Any, path: str | Path) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
