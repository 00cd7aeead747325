"""Start the whole node graph, each node its own process, run one scenario, print the summary.

    python -m bringup.run_all --scenario paper --seed 1 --planner method2 --duration 100 \\
        [--mode lockstep|realtime] [--no-planner] [--record DIR] [--summary-json FILE] \\
        [--domain-id N] [--stall-timeout S] [--foxglove [PORT]]

Validates every option, the scenario and the planner before anything starts (exit code 2 and
a message otherwise); picks a DDS domain (random in 1..232 unless ``--domain-id``, localhost
discovery); starts the recorder (``--record DIR``) and the graph's nodes, each its own process
with a log file (:mod:`bringup.supervisor`), every publisher waiting for the subscribers the
topic table counts (:func:`uav_msgs_py.graph.wait_counts`); scores every frame in process
(:mod:`bringup.evaluation`); ends when the world ends or any child exits (SIGTERM, then
SIGKILL; the recorder last, it closes its bag), or on Ctrl-C.  Exit code 0 with the
Table-1-style summary (and ``--summary-json``, the keys of ``uav_geoloc_sim.pipeline --json``),
1 with a message naming the node that died or the topic that stalled, 130 after Ctrl-C.

``--no-planner`` starts no path planner: the goal is left to a node of your own (in lockstep
the world still waits for a goal stamped like each frame), see ``examples/circle_planner_node.py``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import random
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from bringup import supervisor
from bringup.evaluation import Evaluation
from bringup.launch import FOXGLOVE, RECORDER, Plan, node_commands
from uav_geoloc_sim.pipeline import format_table
from uav_geoloc_sim.scenario import ScenarioError, load_scenario
from uav_msgs_py import topics
from uav_planner.policy import PolicyError, make_policy, policy_names

#: Exit codes.
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: Seconds between SIGTERM and SIGKILL for a graph node (Fast DDS rarely hangs at exit).
GRACE_S = 3.0
#: ... and for the recorder, which closes its bag first.
RECORDER_GRACE_S = 10.0
#: How long the recorder may take to print its ready line.
RECORDER_READY_S = 30.0
#: After the world ends: how long to wait for the evaluation to receive the last frames.
DRAIN_S = 5.0
#: Highest usable ROS_DOMAIN_ID (DESIGN.md: 233 and above fail).
MAX_DOMAIN_ID = 232

class UsageError(ValueError):
    """A bad option, scenario or planner: exit code 2, before anything starts."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m bringup.run_all", description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper", help="scenario name (paper, ideal) or YAML path")
    ap.add_argument("--seed", type=int, default=1, help="scenario seed of the random streams")
    ap.add_argument("--run", type=int, default=0, help="run index (Monte Carlo stream)")
    ap.add_argument("--planner", default="baseline",
                    help="policy: registered name or package.module:Class (the gimbal manager "
                         "comes from it even with --no-planner)")
    ap.add_argument("--no-planner", action="store_true",
                    help="start no path planner: /<uav>/goal comes from a node of your own")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's)")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--realtime-factor", type=float, default=1.0,
                    help="realtime mode: sim seconds per wall second (default 1)")
    ap.add_argument("--uav", default="uav0", help="UAV namespace token")
    ap.add_argument("--record", type=Path, default=None, metavar="DIR", help="record a bag into DIR")
    ap.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                    help="serve the graph live over the Foxglove WebSocket protocol on ws://localhost:PORT "
                         "(default 8765; 0: any free port); see README.md, 'Live 3-D view'")
    ap.add_argument("--summary-json", type=Path, default=None, metavar="FILE",
                    help="write the summary (the pipeline's --json keys) here")
    ap.add_argument("--domain-id", type=int, default=None,
                    help=f"ROS_DOMAIN_ID (default: random in 1..{MAX_DOMAIN_ID})")
    ap.add_argument("--stall-timeout", type=float, default=10.0,
                    help="lockstep: wall seconds without a reply before the run stops (default 10)")
    ap.add_argument("--startup-timeout", type=float, default=60.0,
                    help="wall seconds for the graph to match before frame 0 (default 60)")
    ap.add_argument("--log-dir", type=Path, default=None,
                    help="keep every node's log here (default: a temporary directory, kept on failure)")
    ap.add_argument("--no-markers", action="store_true", help="the tracker publishes no markers")
    # debug: per-frame estimates for comparisons with run_pipeline(record=True)
    ap.add_argument("--dump-npz", type=Path, default=None, help=argparse.SUPPRESS)
    return ap


def validate(args: argparse.Namespace) -> Plan:
    """Check every option, load the scenario and build the policy once.

    Raises:
        UsageError: naming the option and what is wrong with it.
    """
    from uav_geoloc_sim.components import planning_context

    try:
        s = load_scenario(args.scenario)
        if args.duration is not None:
            s = s.with_duration(args.duration)
    except ScenarioError as exc:
        raise UsageError(f"--scenario: {exc}") from None
    if args.seed < 0 or args.run < 0:
        raise UsageError(f"--seed and --run must be non-negative integers, got {args.seed}, {args.run}")
    if args.planner not in policy_names() and ":" not in args.planner:
        raise UsageError(f"--planner: unknown planner {args.planner!r}; known: {', '.join(policy_names())}, "
                         "or package.module:Class")
    try:
        tracker_options = make_policy(args.planner, planning_context(s)).tracker_options
    except PolicyError as exc:
        raise UsageError(f"--planner: {exc}") from None
    except Exception as exc:  # a user's class that fails to construct
        raise UsageError(f"--planner: {args.planner!r} cannot be built: {type(exc).__name__}: {exc}") from None
    try:
        topics.check_uav(args.uav)
    except ValueError as exc:
        raise UsageError(f"--uav: {exc}") from None
    for opt, value, top, unit in (("--stall-timeout", args.stall_timeout, "86400", " s"),
                                  ("--startup-timeout", args.startup_timeout, "3600", " s"),
                                  ("--realtime-factor", args.realtime_factor, "1e4", "")):
        if not 0 < value <= float(top):
            raise UsageError(f"{opt} must be in (0, {top}]{unit}, got {value}")
    if args.domain_id is None:
        domain = random.SystemRandom().randint(1, MAX_DOMAIN_ID)
    elif 0 <= args.domain_id <= MAX_DOMAIN_ID:
        domain = args.domain_id
    else:
        raise UsageError(f"--domain-id must be in 0..{MAX_DOMAIN_ID}, got {args.domain_id}")
    if args.record is not None:
        if importlib.util.find_spec(RECORDER[1]) is None:
            raise UsageError(f"--record: the recorder ({RECORDER[1]}) is not installed")
        if args.record.exists() and (not args.record.is_dir() or any(args.record.iterdir())):
            raise UsageError(f"--record: {str(args.record)!r} exists and is not an empty directory")
    if args.foxglove is not None and not 0 <= args.foxglove <= 65535:
        raise UsageError(f"--foxglove must be a port in 0..65535, got {args.foxglove}")
    for opt, path in (("--summary-json", args.summary_json), ("--dump-npz", args.dump_npz)):
        if path is not None and path.exists() and path.is_dir():
            raise UsageError(f"{opt}: {str(path)!r} is a directory")
    label = f"{args.planner} (manager) + external planner" if args.no_planner else args.planner
    plan = Plan(args, s, domain, label, dict(tracker_options))
    plan.nodes = node_commands(plan)
    return plan


def _status(text: str) -> None:
    print(f"run_all: {text}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run one scenario on the node graph (see the module docstring); returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        plan = validate(args)
    except UsageError as exc:
        print(f"run_all: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    keep_logs = args.log_dir is not None
    log_dir = args.log_dir if keep_logs else Path(tempfile.mkdtemp(prefix="uav_run_all_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    os.environ["ROS_DOMAIN_ID"] = str(plan.domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    s = plan.scenario
    _status(f"{s.name}, seed {args.seed}, planner {plan.planner_label}, {s.duration_s:g} s ({s.n_frames} frames), "
            f"{args.mode}; ROS_DOMAIN_ID={plan.domain_id}; logs in {log_dir}")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=plan.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    evaluation = Evaluation(s, args.uav, context, record=args.dump_npz is not None)
    evaluation.spin_in_background()
    code, failure = EXIT_FAILED, None
    with supervisor.signals_interrupt():
        try:
            code, failure = _run(plan, evaluation, log_dir)
        except supervisor.Interrupted as exc:
            code, failure = EXIT_INTERRUPTED, f"interrupted ({exc}); stopping every node"
        finally:
            evaluation.close()
            with contextlib.suppress(Exception):  # best effort at exit
                rclpy.shutdown(context=context)

    result = evaluation.result(args.seed, args.run, plan.planner_label)
    if args.dump_npz is not None and evaluation.frames:
        evaluation.dump(args.dump_npz)
    if code == EXIT_OK:
        print(format_table(result), flush=True)
        if args.summary_json is not None:
            args.summary_json.parent.mkdir(parents=True, exist_ok=True)
            args.summary_json.write_text(json.dumps(result.to_json_dict(), indent=2) + "\n")
        if args.record is not None:
            _status(f"bag: {args.record}")
        if not keep_logs:
            shutil.rmtree(log_dir)
        return EXIT_OK
    if code == EXIT_INTERRUPTED:
        _status(f"{failure} (after {evaluation.frames} frames); logs in {log_dir}")
        return code
    _status(f"error after {evaluation.frames} of {s.n_frames} frames: {failure}")
    _status(f"logs in {log_dir}")
    return EXIT_FAILED


def _run(plan: Plan, evaluation: Evaluation, log_dir: Path) -> tuple[int, str | None]:
    """Start every child, watch the run, stop every child: ``(exit code, failure or None)``."""
    from tqdm import tqdm

    from bringup.foxglove_bridge import READY_LINE as FOXGLOVE_READY
    from bringup.recorder import READY_LINE

    args, s = plan.args, plan.scenario
    bar: Any = None
    sup = supervisor.Supervisor(supervisor.child_env(plan.domain_id), log_dir, grace_s=GRACE_S,
                                last_grace_s=RECORDER_GRACE_S)
    try:
        with sup:
            for name, cmd in plan.nodes:
                rec = name == RECORDER[0]
                line = {RECORDER[0]: READY_LINE, FOXGLOVE[0]: FOXGLOVE_READY}.get(name)
                child = sup.start(name, cmd, ready=(line, RECORDER_READY_S) if line else None, stop_last=rec)
                _status(f"started {name} (pid {child.proc.pid})")
                if name == FOXGLOVE[0]:
                    url = child.log_path.read_text(errors="replace").split(FOXGLOVE_READY + ": ")[1].split()[0]
                    _status(f"live view: open Foxglove, connect to {url} (layout: docs/foxglove/layout.json)")
            if args.no_planner:
                _status(f"--no-planner: waiting for your node to publish {topics.goal_topic(args.uav)}")
            bar = tqdm(total=s.n_frames, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=False)
            world = next(c for c in sup.children if c.name == "world")

            def on_frames(n: int) -> None:
                if bar.n == 0:
                    bar.clear()
                    _status("graph matched, stepping")
                bar.update(n)

            end = supervisor.watch(world, sup.all, lambda: evaluation.frames, s.n_frames, on_frames=on_frames,
                                   drain_s=DRAIN_S, idle_timeout_s=args.startup_timeout + args.stall_timeout + 30.0)
            bar.close()
            if end is None:
                return EXIT_OK, None
            failure = supervisor.describe_end(end, world)  # while the children (and logs) are still open
            if args.no_planner and evaluation.frames == 0 and isinstance(end, supervisor.Child) and end is not world:
                failure += (f"\n  (--no-planner: is your planner node running, in ROS_DOMAIN_ID={plan.domain_id}"
                            f" with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, subscribed to "
                            f"{topics.tracks_topic(args.uav)}?)")
            return EXIT_FAILED, failure
    except supervisor.ChildFailed as exc:
        return EXIT_FAILED, str(exc)
    finally:
        if bar is not None:
            bar.close()
        for c in sup.last:
            if c.proc.returncode not in (0, None):
                _status(f"the {c.name} {c.describe_exit()}; see {c.log_path}")


if __name__ == "__main__":
    sys.exit(main())
