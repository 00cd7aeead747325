"""Analyse a recorded run without ROS: the experiment's table and figures, from a bag.

    python -m uav_geoloc_sim.analyze DIR --out OUT [--uav uav0] [--planner NAME] \
        [--scenario NAME] [--seed N] [--run K]

A bag of a team (``/<uav>/tracks`` of two or more UAVs) without ``--uav`` is reported for the
team in ``OUT`` (:func:`team_run`: per frame and target, the track of the UAV most certain of
it, detected when any camera detected it, as ``run_team_pipeline`` scores the team) and for
each UAV alone in ``OUT/<uav>/``.

Reads the bag ``DIR`` (written by ``python -m bringup.run_all --record DIR`` or
``python -m bringup.recorder``) with rosbags only: no rclpy, no message package is imported
(:mod:`uav_geoloc_sim.bag`).  ``/world/targets``, ``/<uav>/tracks``, ``/<uav>/truth``,
detections, gimbal, point of interest and goal are aligned by header stamp into per-frame
arrays, and the run is scored exactly as a Monte Carlo run: the same record, the same scorer
(:mod:`uav_geoloc_sim.scoring`).

Outputs in ``OUT``:

* ``table.md``: the experiment's Tables 1 and 2 for this one run (no CIs with one run), then a
  per-target table: mean |error| north and east, RMSE, fraction of frames held under 20 m,
  frames detected, longest time unseen;
* ``results.csv`` and ``summary.json``: the experiment's formats (one planner, one run);
* ``fig_errors_target_<id>.png``, ``fig_errors.png``, ``fig_trajectories.png``: the experiment's
  sample-run figures (:func:`uav_geoloc_sim.experiment.plot_sample_run`);
* ``frames.npz``: every aligned array (:class:`uav_geoloc_sim.bag.BagRun`).

The planner, scenario, seed and run index come from the bag's ``custom_data`` when the
recorder was given them (``--meta planner=method2 ...``); the options override them.
A frame is scored when every target has both a track estimate and truth at its stamp.
A bag whose recorder was killed, whose ``metadata.yaml`` is corrupt or whose ``.mcap`` is cut
short is salvaged (every complete message of the ``.mcap``), scored, and said so: one line on
stderr, a note in ``table.md`` and ``salvaged`` in ``summary.json``.
Exit code 2, with a message, when the bag cannot be read or holds no frame.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uav_geoloc_sim import report, scoring
from uav_geoloc_sim.bag import BagError, BagRun, read_run, topic_counts
from uav_msgs_py import graph, topics
from uav_msgs_py.geometry.states import TrackArrays

#: The ``--uav`` label of a team's analysis.
TEAM = "team"


@dataclass
class Analysis:
    """What :func:`analyze` produced.

    Attributes:
        run: the aligned arrays read from the bag.
        rows: one :data:`~uav_geoloc_sim.report.RESULT_COLUMNS` row per target.
        summary: the ``summary.json`` document.
        scored: which frames were scored (F,).
        files: every file written.
    """

    run: BagRun
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    scored: np.ndarray
    files: list[Path] = field(default_factory=list)


def _meta_int(meta: dict[str, str], key: str, default: int) -> int:
    try:
        return int(meta[key])
    except (KeyError, ValueError):
        return default


def per_target_table_md(rows: list[dict[str, Any]]) -> str:
    """A markdown table of one run's rows: one line per target, then the mean of targets."""
    lines = ["## Per target (this run)", "",
             "| target | mean abs error N (m) | mean abs error E (m) | RMSE (m) | held under 20 m (%) "
             "| frames detected | longest unseen (s) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['target_id']} | {r['mean_abs_error_north_m']:.2f} | "
                     f"{r['mean_abs_error_east_m']:.2f} | {r['rmse_m']:.2f} | "
                     f"{100 * r['held_20m_fraction']:.1f} | {r['frames_detected']} | "
                     f"{r['longest_unseen_s']:.1f} |")
    if rows:
        def mean(key: str) -> float:
            return float(np.mean([r[key] for r in rows]))

        rmse = float(np.sqrt(np.mean([r["rmse_m"] ** 2 for r in rows])))
        lines.append(f"| all | {mean('mean_abs_error_north_m'):.2f} | {mean('mean_abs_error_east_m'):.2f} | "
                     f"{rmse:.2f} | {100 * mean('held_20m_fraction'):.1f} | {mean('frames_detected'):.0f} | "
                     f"{mean('longest_unseen_s'):.1f} |")
    lines.append("")
    return "\n".join(lines)


def bag_uavs(path: str | Path) -> list[str]:
    """The UAV namespace tokens whose ``/<uav>/tracks`` the bag holds, sorted.

    Raises:
        BagError: when the bag cannot be read.
    """
    found = set()
    for name in topic_counts(path):
        row = graph.lookup(name)
        if row is not None and row.key == "tracks":
            found.add(name.split("/")[1])
    return sorted(found)


def team_run(runs: list[BagRun]) -> BagRun:
    """The team's run from every UAV's: the frames all of them hold, each target's track from the
    UAV whose horizontal covariance trace is smallest, detected when any UAV's camera detected it
    (:func:`uav_geoloc_sim.team_scoring.team_frame`, as the pipeline and run_all score a team); truth, nav, point of interest and goal are the
    first UAV's.

    Raises:
        BagError: when the UAVs share no frame.
    """
    from uav_geoloc_sim.scoring import RecordBuilder
    from uav_geoloc_sim.team_scoring import team_frame

    r0 = runs[0]
    common = sorted(set.intersection(*(set(r.stamps_ns.tolist()) for r in runs)))
    if not common:
        raise BagError("the UAVs of the bag share no frame")
    rows = [{int(st): i for i, st in enumerate(r.stamps_ns.tolist())} for r in runs]
    ids = r0.ids
    builder = RecordBuilder(ids, r0.record.frame_period_s, keep=True)
    F, n = len(common), ids.size
    P, seen = np.full((F, n, 5, 5), np.nan), np.full((F, n), np.nan)
    pick = [rows[0][st] for st in common]
    for f, st in enumerate(common):
        at = [row[st] for row in rows]
        t = st / 1e9
        # a bag's ``detected`` holds detections in usable frames only: every gimbal counts as usable
        est, detected, _ = team_frame([TrackArrays(t, ids, r.x_est[i], r.P[i], r.last_seen_s[i])
                                       for r, i in zip(runs, at)], [ids[r.detected[i]] for r, i in zip(runs, at)])
        P[f], seen[f] = est.P, est.last_seen_s
        i0 = at[0]
        builder.add_frame(t, track_ids=ids, x=est.x, P=est.P, target_ids=ids, p_true_ne_m=r0.p_true_ne_m[i0],
                          detection_ids=detected, uav_ned_m=r0.uav_ned_m[i0], poi_ned_m=r0.poi_ned_m[i0],
                          goal_ned_m=r0.goal_ned_m[i0])
    counts = {t: c for r in runs for t, c in r.counts.items()}
    unmatched = {t: c for r in runs for t, c in r.unmatched.items()}
    return BagRun(record=builder.record(), stamps_ns=np.array(common, dtype=np.int64), P=P, last_seen_s=seen,
                  v_true_ne_mps=r0.v_true_ne_mps[pick], nav_ned_m=r0.nav_ned_m[pick], counts=counts,
                  unmatched=unmatched, metadata=r0.metadata, salvaged=r0.salvaged)


def analyze(bag_dir: str | Path, out_dir: str | Path, *, uav: str = topics.DEFAULT_UAV,
            planner: str | None = None, scenario: str | None = None, seed: int | None = None,
            run_index: int | None = None, figures: bool = True) -> Analysis:
    """Score a recorded run and write the experiment's table, files and figures.

    Args:
        bag_dir: the bag directory.
        out_dir: where to write (created).
        uav: the UAV namespace whose tracks are scored, or :data:`TEAM`: every UAV of the bag
            as a team (:func:`team_run`).
        planner, scenario, seed, run_index: labels; default from the bag's ``custom_data``
            (``planner``, ``scenario``, ``seed``, ``run``), else ``graph``, ``unknown``, 0, 0.
        figures: draw the PNGs.

    Raises:
        BagError: when the bag cannot be read or no frame can be scored.
    """
    bag = team_run([read_run(bag_dir, u) for u in bag_uavs(bag_dir)]) if uav == TEAM else read_run(bag_dir, uav)
    meta = bag.metadata
    planner = planner or meta.get("planner", "graph")
    scenario = scenario or meta.get("scenario", "unknown")
    seed = _meta_int(meta, "seed", 0) if seed is None else seed
    run_index = _meta_int(meta, "run", 0) if run_index is None else run_index

    rec = bag.record
    scored = rec.scored
    if not scored.any():
        raise BagError(f"{bag_dir}: none of {bag.frames} frames has a track estimate for every target")
    period = rec.frame_period_s
    duration_s = float(rec.frames) * period
    rows = scoring.result_rows(rec, planner, run_index, seed)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "results.csv", out / "summary.json", out / "table.md", out / "frames.npz"]
    report.write_results_csv(files[0], rows)
    summary = report.summarize(rows, [planner], scenario=scenario, runs=1, duration_s=duration_s, extra={
        "bag": str(bag_dir), "uav": uav, "seed": seed, "run": run_index, "frames": bag.frames,
        "frames_scored": rec.frames, "frame_period_s": period, "messages": bag.counts,
        "unmatched_messages": bag.unmatched, "custom_data": meta, "salvaged": bag.salvaged,
    })
    report.write_summary_json(files[1], summary)
    table = report.format_table_md(rows, [planner], scenario=scenario, runs=1, duration_s=duration_s,
                                   seed=seed, title=f"Bag analysis: {Path(bag_dir).name}, {uav}")
    skipped = rec.skipped_frames
    note = (f"\nRecorded frames: {bag.frames} (stamps with both tracks and targets); scored: "
            f"{rec.frames}" + (f"; {skipped} skipped for a missing track or truth" if skipped else "")
            + (f"; {rec.dropped_detections} detections of unknown target ids dropped"
               if rec.dropped_detections else "")
            + f"; frame period {period:g} s.\n"
            + (f"Salvaged from the .mcap ({bag.salvaged}): scored what was readable.\n" if bag.salvaged else "")
            + "\n")
    files[2].write_text(table + note + per_target_table_md(rows))
    np.savez_compressed(files[3], t_s=bag.t_s, stamps_ns=bag.stamps_ns, ids=bag.ids, x_est=bag.x_est,
                        P=bag.P, P_diag=bag.P_diag, last_seen_s=bag.last_seen_s,
                        p_true_ne_m=bag.p_true_ne_m, v_true_ne_mps=bag.v_true_ne_mps,
                        detected=bag.detected, usable=bag.usable, uav_ned_m=bag.uav_ned_m,
                        nav_ned_m=bag.nav_ned_m, poi_ned_m=bag.poi_ned_m, goal_ned_m=bag.goal_ned_m,
                        scored=scored)
    if figures:
        from uav_geoloc_sim.experiment import plot_sample_run
        from uav_geoloc_sim.runs import RunOutcome

        outcome = RunOutcome(planner=planner, run=run_index, seed=seed, rows=rows, truth_digest="",
                             wall_s=0.0, history=rec)
        files += plot_sample_run(out, [outcome], run_index)
    return Analysis(run=bag, rows=rows, summary=summary, scored=scored, files=files)


def main(argv: list[str] | None = None) -> int:
    """Read a bag, score it and write the report to ``--out``.

    Args:
        argv: command-line arguments; None: ``sys.argv[1:]``.

    Returns:
        The process exit code.
    """
    ap = argparse.ArgumentParser(prog="python -m uav_geoloc_sim.analyze", description=__doc__.split("\n")[0])
    ap.add_argument("bag", type=Path, help="the bag directory")
    ap.add_argument("--out", type=Path, required=True, help="output directory")
    ap.add_argument("--uav", default=None, help="UAV namespace (default: the bag's one UAV; a team's bag: the "
                    f"team in OUT and each UAV in OUT/<uav>; '{TEAM}': the team only)")
    ap.add_argument("--planner", default=None, help="planner label (default: from the bag, else 'graph')")
    ap.add_argument("--scenario", default=None, help="scenario label (default: from the bag)")
    ap.add_argument("--seed", type=int, default=None, help="seed label (default: from the bag, else 0)")
    ap.add_argument("--run", type=int, default=None, help="run index label (default: from the bag, else 0)")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    args = ap.parse_args(argv)
    try:
        if args.uav is not None and args.uav != TEAM:
            topics.check_uav(args.uav)
        uavs = bag_uavs(args.bag) if args.uav is None else []
        jobs = ([(TEAM, args.out)] + [(u, args.out / u) for u in uavs] if len(uavs) > 1
                else [(args.uav or (uavs[0] if uavs else topics.DEFAULT_UAV), args.out)])
        results = [(u, analyze(args.bag, out, uav=u, planner=args.planner, scenario=args.scenario, seed=args.seed,
                               run_index=args.run, figures=not args.no_figures)) for u, out in jobs]
    except (BagError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for who, res in results:
        _print_result(args, who if len(results) > 1 else "", res)
    return 0


def _print_result(args: argparse.Namespace, who: str, res: Analysis) -> None:
    """The lines of one analysis (``who`` prefixes them in a team's report)."""
    lead = f"{who}: " if who else ""
    if res.run.salvaged:
        print(f"analyze: {args.bag}: {res.run.salvaged}; salvaged {sum(res.run.counts.values())} messages "
              f"from the .mcap and scored what was readable", file=sys.stderr)
    o = res.summary["planners"][res.rows[0]["planner"]]["overall"] if res.rows else {}
    print(f"{lead}{res.run.frames} frames ({int(res.scored.sum())} scored), {len(res.run.ids)} targets: "
          f"mean |error| N {o.get('mean_abs_error_north_m', float('nan')):.2f} m, "
          f"E {o.get('mean_abs_error_east_m', float('nan')):.2f} m, RMSE {o.get('rmse_m', float('nan')):.2f} m, "
          f"held under 20 m {100 * o.get('held_20m_fraction', float('nan')):.1f} %")
    out = res.files[0].parent if res.files else args.out
    print(f"{lead}wrote {len(res.files)} files to {out}: " + ", ".join(f.name for f in res.files))


if __name__ == "__main__":
    sys.exit(main())
