"""run_all's options: the parser and every check made before anything starts (exit code 2).

:func:`validate` checks each option, the scenario and the planner, and probes every output path
(:func:`check_writable`) so a bad value is one line before any work; it returns the
:class:`~bringup.launch.Plan` of the run.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import Any

from bringup import domains
from bringup.launch import PROCESS_LAYOUTS, RECORDER, Plan, group_processes, node_commands
from uav_geoloc_sim import outputs
from uav_geoloc_sim.scenario import Scenario, ScenarioError, load_scenario
from uav_msgs_py import topics
from uav_planner.policy import (
    PolicyError,
    make_aircraft_policy,
    make_policy,
    policy_names,
    team_policy_names,
)

#: Highest usable ROS_DOMAIN_ID (DESIGN.md: 233 and above fail).
MAX_DOMAIN_ID = domains.MAX_DOMAIN_ID
#: The first line of run_all's help.
DESCRIPTION = ("Start the whole node graph (each node its own process, one per UAV, or all in one), run one "
               "scenario, print the summary.")


class UsageError(ValueError):
    """A bad option, scenario or planner: exit code 2, before anything starts."""


def build_parser() -> argparse.ArgumentParser:
    """run_all's command line (every option, with its default and help)."""
    ap = argparse.ArgumentParser(prog="python -m bringup.run_all", description=DESCRIPTION)
    ap.add_argument("--scenario", default="paper", help="scenario name (paper, ideal) or YAML path")
    ap.add_argument("--seed", type=int, default=1, help="scenario seed of the random streams")
    ap.add_argument("--run", type=int, default=0, help="run index (Monte Carlo stream)")
    ap.add_argument("--planner", default="baseline",
                    help="policy: registered name or package.module:Class (the gimbal manager "
                         "comes from it even with --no-planner)")
    ap.add_argument("--no-planner", nargs="?", const="", default=None, metavar="UAV[,UAV...]",
                    help="start no path planner: /<uav>/goal comes from a node of your own (in a team: "
                         "of the UAVs named, e.g. --no-planner uav1; every UAV without a name)")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's)")
    ap.add_argument("--link-down", default="", metavar="UAV:START-END[,...]",
                    help="a team's radio outages, sim seconds (e.g. uav1:20-30): that UAV neither sends nor hears")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--realtime-factor", type=float, default=1.0,
                    help="realtime mode: sim seconds per wall second (default 1)")
    ap.add_argument("--uav", default=None,
                    help="UAV namespace token of a one-UAV scenario (default uav0; a scenario with a 'uavs' "
                         "section names its aircraft itself)")
    ap.add_argument("--record", type=Path, default=None, metavar="DIR", help="record a bag into DIR")
    ap.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                    help="serve the graph live over the Foxglove WebSocket protocol on ws://localhost:PORT "
                         "(default 8765; 0: any free port); see README.md, 'Live 3-D view'")
    ap.add_argument("--summary-json", type=Path, default=None, metavar="FILE",
                    help="write the summary (the pipeline's --json keys) here")
    ap.add_argument("--domain-id", type=int, default=None,
                    help=f"ROS_DOMAIN_ID (default: a free one in 1..{MAX_DOMAIN_ID}, lock files)")
    ap.add_argument("--stall-timeout", type=float, default=10.0,
                    help="lockstep: wall seconds without a reply before the run stops (default 10)")
    ap.add_argument("--startup-timeout", type=float, default=60.0,
                    help="wall seconds for the graph to match before frame 0 (default 60)")
    ap.add_argument("--log-dir", type=Path, default=None,
                    help="keep every node's log here (default: a temporary directory, kept on failure)")
    ap.add_argument("--processes", choices=PROCESS_LAYOUTS, default="per-node",
                    help="per-node: every node its own process (default); per-uav: the world its own, each UAV's "
                         "nodes one process; one: every node in one process on one executor (bringup.container)")
    ap.add_argument("--no-markers", action="store_true", help="the tracker publishes no markers")
    # debug: per-frame estimates for comparisons with run_pipeline(record=True)
    ap.add_argument("--dump-npz", type=Path, default=None, help=argparse.SUPPRESS)
    return ap


def validate(args: argparse.Namespace) -> Plan:
    """Check every option, load the scenario and build the policy once.

    Raises:
        UsageError: naming the option and what is wrong with it.
    """
    from uav_geoloc_sim.components import planning_context, team_planning_contexts

    try:
        s = load_scenario(args.scenario)
        if args.duration is not None:
            s = s.with_duration(args.duration)
    except ScenarioError as exc:
        raise UsageError(f"--scenario: {exc}") from None
    from uav_msgs_py.node_runner import executor_kind

    try:
        executor_kind()  # every node of the run reads it: refuse a bad one before anything starts
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    from uav_geoloc_sim.params import RUN_SPECS

    ranges = {spec.name: spec for spec in RUN_SPECS}
    for opt, value in (("--seed", args.seed), ("--run", args.run)):
        spec = ranges[opt[2:]]
        assert spec.lo is not None and spec.hi is not None
        if not spec.lo <= value <= spec.hi:
            raise UsageError(f"{opt} must be an integer in {int(spec.lo)}..{int(spec.hi)}, got {value}")
    if args.planner not in policy_names() and ":" not in args.planner:
        raise UsageError(f"--planner: unknown planner {args.planner!r}; known: {', '.join(policy_names())}, "
                         "or package.module:Class")
    team = bool(s.uavs) or args.planner in team_policy_names()
    try:
        if team:  # every aircraft's policy is built by its nodes; aircraft 0's says what the run needs
            policy: Any = make_aircraft_policy(args.planner, team_planning_contexts(s), 0)
        else:
            policy = make_policy(args.planner, planning_context(s))
        tracker_options, uses_camera = policy.tracker_options, policy.uses_camera
    except PolicyError as exc:
        raise UsageError(f"--planner: {exc}") from None
    except Exception as exc:  # a user's class that fails to construct
        raise UsageError(f"--planner: {args.planner!r} cannot be built: {type(exc).__name__}: {exc}") from None
    uavs = run_uavs(s, args.uav)
    args.uav = uavs[0]
    external: tuple[str, ...] = ()
    if args.no_planner is not None:
        external = tuple(uavs) if args.no_planner == "" else tuple(u.strip() for u in args.no_planner.split(","))
        unknown = [u for u in external if u not in uavs]
        if unknown:
            raise UsageError(f"--no-planner: no UAV {', '.join(unknown)} in this run; its UAVs: {', '.join(uavs)}")
    args.no_planner = bool(external)
    if args.link_down:
        from uav_geoloc_sim.comms import parse_outages

        try:
            parse_outages(args.link_down, uavs)
        except ValueError as exc:
            raise UsageError(f"--link-down: {exc}") from None
    for opt, value, top, unit in (("--stall-timeout", args.stall_timeout, "86400", " s"),
                                  ("--startup-timeout", args.startup_timeout, "3600", " s"),
                                  ("--realtime-factor", args.realtime_factor, "1e4", "")):
        if not 0 < value <= float(top):
            raise UsageError(f"{opt} must be in (0, {top}]{unit}, got {value}")
    if args.domain_id is not None and not 0 <= args.domain_id <= MAX_DOMAIN_ID:
        raise UsageError(f"--domain-id must be in 0..{MAX_DOMAIN_ID}, got {args.domain_id}")
    if args.record is not None:
        if importlib.util.find_spec(RECORDER[1]) is None:
            raise UsageError(f"--record: the recorder ({RECORDER[1]}) is not installed")
        if args.record.exists() and (not args.record.is_dir() or any(args.record.iterdir())):
            raise UsageError(f"--record: {str(args.record)!r} exists and is not an empty directory")
        check_writable("--record", args.record, directory=True)
    if args.log_dir is not None:
        check_writable("--log-dir", args.log_dir, directory=True)
    if args.foxglove is not None and not 0 <= args.foxglove <= 65535:
        raise UsageError(f"--foxglove must be a port in 0..65535, got {args.foxglove}")
    for opt, path in (("--summary-json", args.summary_json), ("--dump-npz", args.dump_npz)):
        if path is not None:
            check_writable(opt, path, directory=False)
    label = f"{args.planner} (manager) + external planner" if args.no_planner else args.planner
    if team and external and len(external) < len(uavs):
        label = f"{args.planner} (external planner on {', '.join(external)})"
    plan = Plan(args, s, args.domain_id, label, dict(tracker_options), uses_camera=uses_camera, uavs=uavs,
                team=team, external_planners=external)
    plan.nodes = node_commands(plan)
    plan.processes = group_processes(plan.nodes, args.processes, args.uav)
    return plan


def run_uavs(s: Scenario, uav: str | None) -> list[str]:
    """The UAV namespace tokens of a run: the aircraft a ``uavs`` section names, else ``--uav``.

    One UAV without a ``uavs`` section flies as ``--uav`` (default ``uav0``) with any policy, a
    team policy too, so its nodes and the evaluation use the same namespace.

    Raises:
        UsageError: for a bad token, or a ``--uav`` that a scenario naming its aircraft does not fly.
    """
    if uav is not None:
        try:
            topics.check_uav(uav)
        except ValueError as exc:
            raise UsageError(f"--uav: {exc}") from None
    if not s.uavs:
        return [uav or topics.DEFAULT_UAV]
    names = [a.name for a in s.aircraft]
    if uav is not None and uav not in names:
        raise UsageError(f"--uav: scenario {s.name!r} names its aircraft ({', '.join(names)}) in its 'uavs' "
                         f"section; {uav!r} is not one of them (leave --uav out)")
    return names


def check_writable(opt: str, path: Path, *, directory: bool) -> None:
    """:func:`uav_geoloc_sim.outputs.check_writable`, refusing with a :class:`UsageError`."""
    try:
        outputs.check_writable(opt, path, directory=directory)
    except outputs.OutputPathError as exc:
        raise UsageError(str(exc)) from None
