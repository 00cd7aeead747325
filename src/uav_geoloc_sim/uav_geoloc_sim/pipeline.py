"""The in-process pipeline: world -> sensor -> tracker -> decision -> world, one frame at a time.

It calls the same cores in the same order as the node graph does in lockstep, without ROS, so
it is the reference the graph is tested against and the engine of the Monte Carlo experiment.

    python -m uav_geoloc_sim.pipeline --scenario paper --seed 1 --duration 100 \
        --planner baseline --json out.json
    python -m uav_geoloc_sim.pipeline --scenario team3 --planner team-holdall [--uavs 2]

A scenario with a ``uavs`` section runs the team loop (:func:`run_team_pipeline`): every
aircraft its own sensor, tracker (:class:`uav_tracker.fusion.TeamTracker`, over its camera and
what the scenario's comms link delivers) and decisions; one aircraft without ``uavs`` runs
exactly as before teams.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_geoloc_sim import scoring
from uav_geoloc_sim.comms import CommsModel, Outage, heard_by_each, link_up_at
from uav_geoloc_sim.components import (
    make_cues,
    make_sensor,
    make_team,
    make_track_bank,
    make_world,
    planned_start_nav,
    planning_context,
    team_planning_contexts,
)
from uav_geoloc_sim.oracle import (
    CLAIRVOYANT_SUFFIX,
    Oracles,
    TeamOracles,
    clairvoyant_aircraft,
    clairvoyant_policy,
    truth_view,
)
from uav_geoloc_sim.scenario import Scenario, ScenarioError, load_scenario
from uav_geoloc_sim.scoring import ErrorSums, RecordBuilder, RunRecord, StackedBuilders
from uav_geoloc_sim.team_scoring import team_frame
from uav_msgs_py.geometry.states import Detections, TrackArrays
from uav_planner.policy import (
    PlannerOutputError,
    PolicyError,
    check_goal,
    check_pointing,
    make_aircraft_policy,
    make_policy,
    policy_names,
    team_policy_names,
)
from uav_tracker.fusion import Measurement, TeamTracker
from uav_tracker.team_step import step_team

FloatArray = NDArray[np.float64]


#: The per-frame record of a run (kept with ``record=True``); the name the figures and tests use.
History = RunRecord


@dataclass
class RunResult:
    """One run's identity, timing and score.

    Attributes:
        scenario, seed, run, planner, duration_s: what ran.
        frames: frames run.
        wall_s: wall time of the frames.
        ids: the known target ids (n,).
        sums: the running error sums of the scored frames (:mod:`uav_geoloc_sim.scoring`).
        history: the whole record, when its per-frame arrays were kept.
        rejected_detections: detections the track bank refused.
        dropped_detections: detection ids outside the known targets, dropped by the scorer.
        oracles: the records of the run's oracles by name (:mod:`uav_geoloc_sim.oracle`), when
            they ran.
        gps_errors_ned_m: a team run's aircraft's true GPS errors at its end (A, 3), by team index.
        bias_estimates: a team run whose trackers estimate the GPS biases
            (``EkfConfig.estimate_gps_bias``): every tracker's estimate at the end, ``(mean (3A,),
            covariance (3A, 3A))``; empty otherwise.
    """

    scenario: str
    seed: int
    run: int
    planner: str
    duration_s: float
    frames: int
    wall_s: float
    ids: NDArray[np.int64]
    sums: ErrorSums
    history: RunRecord | None = None
    rejected_detections: int = 0
    dropped_detections: int = 0
    oracles: dict[str, RunRecord] = field(default_factory=dict)
    per_uav: list[RunResult] = field(default_factory=list)
    comms: dict[str, int] = field(default_factory=dict)
    gps_errors_ned_m: list[list[float]] = field(default_factory=list)
    bias_estimates: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = field(default_factory=list)

    @classmethod
    def from_record(cls, scenario: str, seed: int, run: int, planner: str, duration_s: float, frames: int,
                    wall_s: float, record: RunRecord, rejected_detections: int = 0,
                    oracles: dict[str, RunRecord] | None = None) -> RunResult:
        """The result of a run scored into ``record`` (its history when its arrays were kept)."""
        return cls(scenario, seed, run, planner, duration_s, frames, wall_s, record.ids, record.sums,
                   record if record.kept else None, rejected_detections, record.dropped_detections,
                   dict(oracles or {}))

    def per_target(self) -> list[dict[str, Any]]:
        """:func:`uav_geoloc_sim.scoring.per_target`."""
        return scoring.per_target(self)

    def overall(self) -> dict[str, float]:
        """:func:`uav_geoloc_sim.scoring.overall`."""
        return scoring.overall(self)

    def held_20m_fraction(self) -> float:
        """:func:`uav_geoloc_sim.scoring.held_fraction`."""
        return scoring.held_fraction(self)

    def to_json_dict(self) -> dict[str, Any]:
        """Exactly the keys of the pipeline's ``--json`` (and ``run_all --summary-json``).

        A team's run adds ``per_uav`` (each aircraft's tracker scored alone, its ``uav`` name
        first) and ``comms`` (the link's message counts).
        """
        out = {
            "scenario": self.scenario, "seed": self.seed, "planner": self.planner,
            "duration_s": self.duration_s, "frames": self.frames,
            "frames_per_second": self.frames / self.wall_s if self.wall_s > 0 else float("inf"),
            "overall": self.overall(), "per_target": self.per_target(),
        }
        if self.per_uav:
            out["per_uav"] = [{"uav": r.planner, "overall": r.overall(), "held_20m_fraction": r.held_20m_fraction()}
                              for r in self.per_uav]
            out["comms"] = dict(self.comms)
        return out


def run_pipeline(scenario: Scenario, seed: int, planner: str = "baseline", run: int = 0,
                 duration_s: float | None = None, record: bool = False, oracle: bool = False,
                 clairvoyant: bool = False) -> RunResult:
    """Simulate one run in process and score every track against truth at every frame.

    A policy whose ``uses_camera`` is False gets no detection (the sensor still runs, so every
    random stream draws what it would draw otherwise).

    Args:
        scenario: the scenario (see :func:`load_scenario`).
        seed, run: select the random streams (:func:`uav_geoloc_sim.streams.make_streams`).
        planner: a registered policy name or ``package.module:Class``.
        duration_s: overrides the scenario's duration.
        record: keep the per-frame arrays of the :class:`~uav_geoloc_sim.scoring.RunRecord`
            (memory grows with frames x targets).
        oracle: also run the oracles along this run's path (:mod:`uav_geoloc_sim.oracle`);
            they change nothing in the run itself.
        clairvoyant: the yardstick of clairvoyant decisions (:func:`uav_geoloc_sim.oracle.truth_view`):
            the policy decides on the true target states, the tracker still on the camera.

    Returns:
        The run's :class:`RunResult`.  A scenario with a ``uavs`` section, or a team policy,
        runs :func:`run_team_pipeline`.
    """
    s = scenario if duration_s is None else scenario.with_duration(duration_s)
    if s.uavs or planner in team_policy_names():
        return run_team_pipeline(s, seed, planner, run, record=record, oracle=oracle, clairvoyant=clairvoyant)
    policy = make_policy(planner, planning_context(s))
    if clairvoyant:
        policy = clairvoyant_policy(policy)
    world, rngs = make_world(s, seed, run)
    sensor = make_sensor(s, rngs)
    dt, n_frames = s.dt_s, s.n_frames
    truth_uav = world.uav.truth()
    targets = world.targets.truth()
    nav = world.navigation.sample(truth_uav)
    cues = make_cues(s, targets, rngs["cue"])
    bank = make_track_bank(s, cues, nav, policy.tracker_options)
    scored = RecordBuilder(bank.ids, dt, keep=record)
    oracles = Oracles(s, seed, run, cues, nav, policy.tracker_options) if oracle else None
    no_detections = Detections(0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 2)))
    t0 = time.perf_counter()
    for k in range(n_frames):
        if k > 0:
            truth_uav = world.uav.truth()
            targets = world.targets.truth()
            nav = world.navigation.sample(truth_uav)
        t = truth_uav.t_s  # k Ts on the nanosecond grid, as a node reads it from a stamp
        dets, gimbal = sensor.observe(truth_uav, targets)
        if not policy.uses_camera:
            dets = no_detections
        if oracles is not None:
            oracles.step(truth_uav, nav, targets)
        bank.predict_to(t, nav)
        bank.update(dets, nav, gimbal)
        bank.miss_update(dets, nav, gimbal)  # the negative information and the particle estimate, if the tracker takes them
        tracks: TrackArrays = bank.arrays()
        seen_by_policy = truth_view(tracks, targets) if clairvoyant else tracks
        # the same checks as the graph's manager and planner nodes (a bad output is refused, named)
        poi = check_pointing(policy.manager.choose(seen_by_policy, nav, t))
        goal = check_goal(policy.planner.plan(seen_by_policy, nav, poi, t))
        scored.add_decoded(t, tracks, targets, dets.ids, gimbal.usable, truth_uav.p_ned_m, poi, goal)
        sensor.command(poi, truth_uav)
        sensor.step(truth_uav, dt)
        world.uav.step(goal, dt)
        world.targets.step(dt)
    wall = time.perf_counter() - t0
    return RunResult.from_record(s.name, seed, run, run_label(planner, clairvoyant), s.duration_s, n_frames, wall,
                                 scored.record(), bank.rejected, oracles.records() if oracles is not None else None)


def run_label(planner: str, clairvoyant: bool) -> str:
    """The planner name a run's result carries: ``planner@truth`` for clairvoyant decisions, so a
    truth-informed result is never reported as the planner's own."""
    return f"{planner}{CLAIRVOYANT_SUFFIX}" if clairvoyant else planner


def first_aircraft(scenario: Scenario, n: int) -> Scenario:
    """The scenario flown by its first ``n`` aircraft only (a team scenario stays a team one).

    Raises:
        ScenarioError: for ``n`` outside ``1 .. scenario.n_uavs``.
    """
    if not 1 <= n <= scenario.n_uavs:
        raise ScenarioError(f"the scenario {scenario.name!r} flies {scenario.n_uavs} aircraft; cannot fly {n}")
    out: Scenario = dataclasses.replace(scenario, uavs=scenario.aircraft[:n])
    return out


def run_team_pipeline(scenario: Scenario, seed: int, planner: str = "method2", run: int = 0,
                      duration_s: float | None = None, record: bool = False,
                      outages: list[Outage] | None = None, oracle: bool = False,
                      clairvoyant: bool = False) -> RunResult:
    """Simulate one run of a team in process: every aircraft its cores, tracker and decisions.

    Each frame: every aircraft observes with its camera; the link (:class:`CommsModel`,
    the scenario's ``comms``) carries each aircraft's detections (with its navigation solution
    and gimbal state of the frame: :class:`~uav_tracker.fusion.Measurement`), navigation
    solution and gimbal state to the others; each aircraft's
    :class:`~uav_tracker.fusion.TeamTracker` applies its own and the delivered measurements;
    each aircraft decides with its own tracks and the navs it has heard
    (:func:`~uav_planner.policy.make_aircraft_policy`).  Every aircraft's random streams are its
    own (:func:`~uav_geoloc_sim.streams.make_team_streams`).

    Args:
        scenario: the scenario (``uavs`` gives the team; without it one aircraft, ``uav0``).
        seed, run: select the random streams.
        planner: a team policy name, or any policy name flown solo by every aircraft.
        duration_s: overrides the scenario's duration.
        record: keep the per-frame arrays of every record.
        outages: radio outages (:func:`uav_geoloc_sim.comms.parse_outages`): an aircraft neither
            sends nor hears within its windows (the link's ``link_up``).
        oracle: also run the team's oracles (:class:`uav_geoloc_sim.oracle.TeamOracles`).
        clairvoyant: every aircraft decides on the true target states (as :func:`run_pipeline`).

    Returns:
        The team's :class:`RunResult`: scored on :func:`~uav_geoloc_sim.team_scoring.team_frame` (detections of
        every aircraft with a usable gimbal), with ``per_uav`` each aircraft's tracker scored
        alone (named by the aircraft) and ``comms`` the link's counts.
    """
    s = scenario if duration_s is None else scenario.with_duration(duration_s)
    n_uavs = s.n_uavs
    ctxs = team_planning_contexts(s)
    policies = [make_aircraft_policy(planner, ctxs, k) for k in range(n_uavs)]
    if clairvoyant:
        policies = [clairvoyant_aircraft(p) for p in policies]
    field_, team, shared = make_team(s, seed, run)
    link = CommsModel(s.comms, n_uavs, shared["comms"])
    dt, n_frames = s.dt_s, s.n_frames
    truths = [a.uav.truth() for a in team]
    targets = field_.truth()
    navs = [a.navigation.sample(tr) for a, tr in zip(team, truths)]
    cues = make_cues(s, targets, shared["cue"])
    ranges = [a.camera.range_m for a in s.aircraft]  # each aircraft's frames' misses at its camera's range
    trackers = [TeamTracker(make_track_bank(a.scenario, cues, nav, pol.tracker_options), k,
                            history_frames=s.comms.latency_frames, reanchor=n_uavs > 1, camera_ranges_m=ranges)
                for k, (a, nav, pol) in enumerate(zip(team, navs, policies))]
    known = [[navs[j] if j == k else planned_start_nav(s, j) for j in range(n_uavs)] for k in range(n_uavs)]
    builders = [RecordBuilder(cues.ids, dt, keep=record) for _ in range(n_uavs)]
    scored = RecordBuilder(cues.ids, dt, keep=record)
    scoring_frame = StackedBuilders(builders + [scored])  # every aircraft's record and the team's, one frame at a time
    oracles = TeamOracles(s, seed, run, cues, navs, policies[0].tracker_options) if oracle else None
    no_detections = Detections(0.0, np.zeros(0, dtype=np.int64), np.zeros((0, 2)))
    t0 = time.perf_counter()
    for frame in range(n_frames):
        if frame > 0:
            truths = [a.uav.truth() for a in team]
            targets = field_.truth()
            navs = [a.navigation.sample(tr) for a, tr in zip(team, truths)]
        t = truths[0].t_s
        own: list[Measurement] = []
        for k, (a, tr, nav, pol) in enumerate(zip(team, truths, navs, policies)):
            dets, gimbal = a.sensor.observe(tr, targets)
            own.append(Measurement(frame, k, dets if pol.uses_camera else no_detections, nav, gimbal))
        if oracles is not None:
            oracles.step(truths, navs, targets)
        heard = link.step(frame, np.array([tr.p_ned_m for tr in truths]),
                          {"detections": own, "nav": navs, "gimbal": [m.gimbal for m in own]},
                          link_up_at(outages or [], n_uavs, t))
        delivered = heard_by_each(heard, n_uavs)
        # every tracker's step (a measurement applied to all that got it at once), then the decisions
        tracks = step_team(trackers, frame, navs, own,
                           [[d.payload for d in mine.get("detections", [])] for mine in delivered])
        pois, goals = [], []
        for k, (tr_k, pol, mine) in enumerate(zip(tracks, policies, delivered)):
            known[k][k] = navs[k]
            for d in mine.get("nav", []):
                if d.payload.t_s >= known[k][d.sender].t_s:
                    known[k][d.sender] = d.payload
            seen_by_policy = truth_view(tr_k, targets) if clairvoyant else tr_k
            poi = check_pointing(pol.choose(seen_by_policy, known[k], t))
            goal = check_goal(pol.plan(seen_by_policy, known[k], poi, t))
            pois.append(poi)
            goals.append(goal)
        own_ids = [m.detections.ids for m in own]
        own_usable = [m.gimbal.usable for m in own]
        est, det_ids, usable = team_frame(tracks, own_ids, own_usable)
        scoring_frame.add_decoded(t, tracks + [est], targets, own_ids + [det_ids], own_usable + [usable],
                                  [tr.p_ned_m for tr in truths] + [truths[0].p_ned_m], pois + [pois[0]],
                                  goals + [goals[0]])
        for a, tr, poi, goal in zip(team, truths, pois, goals):
            a.sensor.command(poi, tr)
            a.sensor.step(tr, dt)
            a.uav.step(goal, dt)
        field_.step(dt)
    wall = time.perf_counter() - t0
    rejected = sum(tk.bank.rejected for tk in trackers)
    per_uav = [RunResult.from_record(s.name, seed, run, a.name, s.duration_s, n_frames, wall, b.record(),
                                     tk.bank.rejected) for a, b, tk in zip(team, builders, trackers)]
    out = RunResult.from_record(s.name, seed, run, run_label(planner, clairvoyant), s.duration_s, n_frames, wall,
                                scored.record(), rejected, oracles.records() if oracles is not None else None)
    out.per_uav = per_uav
    out.comms = dict(link.stats, stale=sum(tk.stale for tk in trackers))
    out.gps_errors_ned_m = [a.navigation.gps_error_ned_m.tolist() for a in team]
    out.bias_estimates = [(tk.bias.mean.copy(), tk.bias.cov.copy()) for tk in trackers if tk.bias is not None]
    return out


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
    """Command-line entry point: one run, its table (and ``--json``); returns the exit code."""
    ap = argparse.ArgumentParser(prog="python -m uav_geoloc_sim.pipeline", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper", help="scenario name (paper, ideal) or YAML path")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--run", type=int, default=0, help="run index (Monte Carlo stream)")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's)")
    ap.add_argument("--planner", default="baseline", help="policy name or package.module:Class")
    ap.add_argument("--json", type=Path, default=None, help="write the summary JSON here")
    ap.add_argument("--uavs", type=int, default=None, help="fly only the scenario's first N aircraft")
    ap.add_argument("--link-down", default="", metavar="UAV:START-END[,...]",
                    help="a team's radio outages, sim seconds (e.g. uav1:20-30): that UAV neither sends nor hears")
    args = ap.parse_args(argv)
    from uav_geoloc_sim.outputs import OutputPathError, check_writable
    from uav_geoloc_sim.params import RUN_SPECS

    try:
        # the same ranges as the world and sensor nodes' seed and run parameters
        for opt, value, spec in (("--seed", args.seed, RUN_SPECS[1]), ("--run", args.run, RUN_SPECS[2])):
            assert spec.lo is not None and spec.hi is not None
            if not spec.lo <= value <= spec.hi:
                raise ScenarioError(f"{opt} must be an integer in {int(spec.lo)}..{int(spec.hi)}, got {value}")
        if args.json is not None:
            check_writable("--json", args.json, directory=False)
        scenario = load_scenario(args.scenario)
        if args.duration is not None:
            scenario = scenario.with_duration(args.duration)
        if args.uavs is not None:
            scenario = first_aircraft(scenario, args.uavs)
        from uav_geoloc_sim.comms import parse_outages

        try:
            outages = parse_outages(args.link_down, [a.name for a in scenario.aircraft])
        except ValueError as exc:
            raise ScenarioError(f"--link-down: {exc}") from None
        known = policy_names() + team_policy_names()
        if args.planner not in known and ":" not in args.planner:
            raise PolicyError(f"unknown planner {args.planner!r}; known: {', '.join(sorted(known))}")
        try:  # a planner of your own that cannot be built: one line, before the run
            make_aircraft_policy(args.planner, team_planning_contexts(scenario), 0)
        except PolicyError:
            raise
        except Exception as exc:  # noqa: BLE001 - a user's class: any failure is a usage error
            raise PolicyError(f"--planner {args.planner!r} cannot be built: {type(exc).__name__}: {exc}") from None
    except (ScenarioError, PolicyError, OutputPathError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        if outages:
            result = run_team_pipeline(scenario, args.seed, args.planner, run=args.run, outages=outages)
        else:
            result = run_pipeline(scenario, args.seed, args.planner, run=args.run)
    except PlannerOutputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(format_table(result))
    for r in result.per_uav:
        o = r.overall()
        print(f"{r.planner:>6} {o['mean_abs_error_north_m']:>10.2f} {o['mean_abs_error_east_m']:>10.2f} "
              f"{o['rmse_m']:>8.2f}   held<20m {100 * r.held_20m_fraction():.1f}%  (its own tracker)")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result.to_json_dict(), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
