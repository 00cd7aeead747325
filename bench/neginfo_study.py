"""Study of the tracker's negative information on a policy's own runs: shadow track banks.

Each run flies the policy (``holdall-v3`` by default: ``holdall`` without the negative information) exactly as :func:`uav_geoloc_sim.pipeline.run_pipeline`
does; beside its tracker, shadow banks with ``negative_info_p_detect`` / ``negative_info_fov_scale``
settings take the same detections, navigation and gimbal states and add
:meth:`uav_tracker.track_bank.TrackBank.miss_update`.  The decisions are the policy's on its own
tracker, so the shadows' errors differ from its own by the filter alone (open loop: a policy
deciding on a shadow bank would look elsewhere).  Prints the paired differences (shadow minus
the policy's tracker) of the mean absolute error north / east, the held-under-20 m share and the
NEES, and the CPU time of the misses against the whole frame.

    python -m bench.neginfo_study --seeds 7 11 13 --runs 20 --settings 0.5:0.8 0.9:0.8 --json out.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from uav_geoloc_sim.components import (
    make_cues,
    make_sensor,
    make_track_bank,
    make_world,
    planning_context,
)
from uav_geoloc_sim.scenario import load_scenario
from uav_geoloc_sim.scoring import RecordBuilder, held_fraction, overall
from uav_msgs_py.geometry.states import TrackArrays
from uav_planner.policy import check_goal, check_pointing, make_policy
from uav_planner.search import ParticleBelief
from uav_tracker.track_bank import TrackBank


def particle_view(tracks: TrackArrays, manager: Any, t_s: float, unseen_s: float = 1.0) -> TrackArrays:
    """``tracks`` with the position of every track unseen for more than ``unseen_s`` replaced by
    the weighted mean of the manager's search particles (the offline study's yardstick); the
    tracks themselves when the manager keeps no particles."""
    b = getattr(manager, "belief", None)
    if not isinstance(b, ParticleBelief):
        return tracks
    mean = np.einsum("nk,nkj->nj", b.w, b.p)
    x = tracks.x.copy()
    old = t_s - tracks.last_seen_s > unseen_s
    x[old, :2] = mean[old]
    return dataclasses.replace(tracks, x=x)


def run_one(scenario: str, seed: int, run: int, planner: str,
            settings: list[tuple[float, float]]) -> tuple[list[dict[str, float]], float, float]:
    """One run of ``planner`` with a shadow bank per setting (and the particle-mean view).

    Returns:
        ``(rows, frame_s, miss_s)``: per bank (the policy's first, then each setting, then the
        policy's tracks with :func:`particle_view`) its overall errors, held share and NEES sums;
        the CPU seconds of the frames and of the shadows' misses.
    """
    s = load_scenario(scenario)
    policy = make_policy(planner, planning_context(s))
    world, rngs = make_world(s, seed, run)
    sensor = make_sensor(s, rngs)
    truth_uav = world.uav.truth()
    targets = world.targets.truth()
    nav = world.navigation.sample(truth_uav)
    cues = make_cues(s, targets, rngs["cue"])
    banks: list[TrackBank] = [make_track_bank(s, cues, nav, policy.tracker_options)]
    for pd, scale in settings:
        opts = {**policy.tracker_options, "negative_info_p_detect": pd, "negative_info_fov_scale": scale}
        banks.append(make_track_bank(s, cues, nav, opts))
    scored = [RecordBuilder(b.ids, s.dt_s) for b in [*banks, banks[0]]]
    frame_s = miss_s = 0.0
    for k in range(s.n_frames):
        if k > 0:
            truth_uav = world.uav.truth()
            targets = world.targets.truth()
            nav = world.navigation.sample(truth_uav)
        t = truth_uav.t_s
        dets, gimbal = sensor.observe(truth_uav, targets)
        c0 = time.process_time()
        for j, bank in enumerate(banks):
            bank.predict_to(t, nav)
            bank.update(dets, nav, gimbal)
            c1 = time.process_time()
            bank.miss_update(dets, nav, gimbal)  # nothing unless the bank's option is on (the policy's may be)
            if j > 0:
                miss_s += time.process_time() - c1
        tracks = banks[0].arrays()
        poi = check_pointing(policy.manager.choose(tracks, nav, t))
        goal = check_goal(policy.planner.plan(tracks, nav, poi, t))
        frame_s += time.process_time() - c0
        views = [b.arrays() for b in banks] + [particle_view(tracks, policy.manager, t)]
        for v, r in zip(views, scored):
            r.add_decoded(t, v, targets, dets.ids, gimbal.usable, truth_uav.p_ned_m, poi, goal)
        sensor.command(poi, truth_uav)
        sensor.step(truth_uav, s.dt_s)
        world.uav.step(goal, s.dt_s)
        world.targets.step(s.dt_s)
    rows = []
    for r in scored:
        rec = r.record()
        o, sums = overall(rec), rec.sums
        rows.append({"north_m": o["mean_abs_error_north_m"], "east_m": o["mean_abs_error_east_m"],
                     "held": held_fraction(rec), "nees_all_sum": float(sums.nees_all.sum()),
                     "nees_all_frames": float(sums.nees_all_frames.sum()),
                     "nees_meas_sum": float(sums.nees_measured.sum()),
                     "nees_meas_frames": float(sums.nees_measured_frames.sum())})
    return rows, frame_s, miss_s


def _ci(d: np.ndarray) -> tuple[float, float, float]:
    m = float(d.mean())
    h = 1.96 * float(d.std(ddof=1)) / np.sqrt(d.size) if d.size > 1 else float("nan")
    return m, m - h, m + h


def main(argv: list[str] | None = None) -> int:
    """Run the study; print its table (and ``--json``)."""
    ap = argparse.ArgumentParser(prog="python -m bench.neginfo_study", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--planner", default="holdall-v3")
    ap.add_argument("--seeds", type=int, nargs="+", default=[7, 11, 13])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--settings", nargs="+", default=["0.5:0.8", "0.9:0.8"], metavar="PD:SCALE")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    settings = [(float(a), float(b)) for a, b in (x.split(":") for x in args.settings)]
    names = [args.planner] + [f"neginfo pd {pd:g} fov x{sc:g}" for pd, sc in settings] + ["particle mean >1 s"]
    out: dict[str, Any] = {"planner": args.planner, "settings": args.settings, "seeds": {}}
    for seed in args.seeds:
        per_run = []
        frame_s = miss_s = 0.0
        for run in range(args.runs):
            rows, f_s, m_s = run_one(args.scenario, seed, run, args.planner, settings)
            per_run.append(rows)
            frame_s += f_s
            miss_s += m_s
        arr = {key: np.array([[r[j][key] for j in range(len(names))] for r in per_run])
               for key in per_run[0][0]}
        res: dict[str, Any] = {"frame_cpu_s": frame_s, "miss_cpu_s": miss_s, "banks": {}}
        print(f"seed {seed}, {args.runs} runs; misses {miss_s / max(len(settings), 1):.2f} s CPU per shadow bank "
              f"against {frame_s:.2f} s for the policy's frames (all banks included)")
        for j, name in enumerate(names):
            nees_all = arr["nees_all_sum"][:, j].sum() / arr["nees_all_frames"][:, j].sum()
            nees_meas = arr["nees_meas_sum"][:, j].sum() / arr["nees_meas_frames"][:, j].sum()
            b: dict[str, Any] = {"north_m": float(arr["north_m"][:, j].mean()), "east_m": float(arr["east_m"][:, j].mean()),
                                 "held": float(arr["held"][:, j].mean()), "nees_all": float(nees_all),
                                 "nees_measured": float(nees_meas)}
            line = (f"  {name:<24} N {b['north_m']:6.2f}  E {b['east_m']:6.2f}  held {100 * b['held']:5.1f}%  "
                    f"NEES all {nees_all:5.2f} measured {nees_meas:5.2f}")
            if j > 0:
                dn, de, dh = (_ci(arr[k][:, j] - arr[k][:, 0]) for k in ("north_m", "east_m", "held"))
                b["paired"] = {"north_m": dn, "east_m": de, "held_points": tuple(100 * v for v in dh)}
                line += (f"  | dN {dn[0]:+.2f} [{dn[1]:+.2f}, {dn[2]:+.2f}]  dE {de[0]:+.2f} [{de[1]:+.2f}, {de[2]:+.2f}]"
                         f"  dheld {100 * dh[0]:+.1f} [{100 * dh[1]:+.1f}, {100 * dh[2]:+.1f}] pts")
            res["banks"][name] = b
            print(line, flush=True)
        out["seeds"][str(seed)] = res
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
