"""Start the whole node graph, each node its own process, run one scenario, print the summary.

    python -m bringup.run_all --scenario paper --seed 1 --planner method2 --duration 100 \\
        [--mode lockstep|realtime] [--no-planner] [--record DIR] [--summary-json FILE] \\
        [--domain-id N] [--stall-timeout S] [--foxglove [PORT]]

Validates every option, the scenario and the planner before anything starts (exit code 2 and
a message otherwise); picks a DDS domain (a free one in 1..232 unless ``--domain-id``, localhost
discovery); starts the recorder (``--record DIR``) and the graph's nodes, each its own process
with a log file (:mod:`bringup.supervisor`), every publisher waiting for the subscribers the
topic table counts (:func:`uav_msgs_py.graph.wait_counts`); scores every frame in process
(:mod:`bringup.evaluation`); ends when the world ends or any child exits (SIGTERM, then
SIGKILL; the recorder last, it closes its bag), or on Ctrl-C.  Exit code 0 with the
Table-1-style summary and every node's dropped messages (and ``--summary-json``, the keys of
``uav_geoloc_sim.pipeline --json`` plus ``drops``: ``{node: {topic: {reason: n}}}``), 1 with a
message naming the node that died or stopped answering (the stalled topic's publisher), also
when the bag of ``--record`` lacks frames of a per-frame topic (the summary is still printed)
or when another graph already runs on the domain; 130 after SIGINT, 143 after SIGTERM (a
second signal during the clean-up is noted, never obeyed: the bag still closes).

Before anything starts, every option is checked (exit code 2 and one line): the seed and run
against the world node's own parameter ranges, and each output path (``--record``,
``--summary-json``, ``--log-dir``, ``--dump-npz``) by writing a probe file where it will go.
Without ``--domain-id`` the domain is allocated through a lock file
(:mod:`bringup.domains`); either way run_all first watches the domain for
:data:`GRAPH_CHECK_S` and refuses one where another graph's nodes are.

``--no-planner`` starts no path planner: the goal is left to a node of your own (in lockstep
the world still waits for a goal stamped like each frame), see ``examples/circle_planner_node.py``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import re
import shutil
import signal
import sys
import tempfile
from pathlib import Path
from typing import Any

from bringup import domains, supervisor
from bringup import drops as drop_report
from bringup.evaluation import Evaluation
from bringup.launch import FOXGLOVE, GRAPH_NODES, RECORDER, Plan, node_commands
from uav_geoloc_sim.pipeline import format_table
from uav_geoloc_sim.scenario import ScenarioError, load_scenario
from uav_msgs_py import graph, topics
from uav_planner.policy import PolicyError, make_policy, policy_names

#: Exit codes (an interrupted run exits ``128 + signal``: 130 for SIGINT, 143 for SIGTERM).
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
MAX_DOMAIN_ID = domains.MAX_DOMAIN_ID
#: Wall seconds run_all watches a domain for another graph's nodes before it starts its own (node
#: names arrive through discovery, which can take seconds).
GRAPH_CHECK_S = 4.0
#: Domains tried when the allocated one turns out to hold another graph.
DOMAIN_ATTEMPTS = 5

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
                    help=f"ROS_DOMAIN_ID (default: a free one in 1..{MAX_DOMAIN_ID}, lock files)")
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
    try:
        policy = make_policy(args.planner, planning_context(s))
        tracker_options, uses_camera = policy.tracker_options, policy.uses_camera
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
    plan = Plan(args, s, args.domain_id, label, dict(tracker_options), uses_camera=uses_camera)
    plan.nodes = node_commands(plan)
    return plan


def check_writable(opt: str, path: Path, *, directory: bool) -> None:
    """Refuse an output path that cannot be written, before the run (a probe file is created and
    removed where the output will go: its directory, or the nearest existing parent).

    Args:
        opt: the option, for the message.
        path: the file or directory the run will write.
        directory: whether ``path`` is a directory (created by the run when missing).

    Raises:
        UsageError: when ``path`` (or a parent) is of the wrong kind or not writable.
    """
    if path.exists():
        if directory and not path.is_dir():
            raise UsageError(f"{opt}: {str(path)!r} exists and is not a directory")
        if not directory and path.is_dir():
            raise UsageError(f"{opt}: {str(path)!r} is a directory")
    where = path if directory and path.is_dir() else path.parent
    while not where.exists() and where != where.parent:
        where = where.parent
    if not where.is_dir():
        raise UsageError(f"{opt}: cannot create {str(path)!r}: {str(where)!r} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=where):
            pass
        if not directory and path.exists():
            with path.open("ab"):
                pass
    except OSError as exc:
        raise UsageError(f"{opt}: cannot write {str(path)!r}: {exc.strerror or exc}") from None


def _status(text: str) -> None:
    print(f"run_all: {text}", file=sys.stderr, flush=True)


def graph_node_names(plan: Plan) -> list[str]:
    """The node names of this run's graph (another graph on the domain would have them too)."""
    names = [name for name, _ in GRAPH_NODES if not (plan.args.no_planner and name == "path_planner")]
    return [*names, graph.node_name(graph.RECORDER), graph.node_name(graph.EVALUATION)]


def graph_topics_published(plan: Plan) -> list[str]:
    """The topics this run's graph publishes (someone else publishing one means another graph;
    with ``--no-planner`` the goal is your node's)."""
    goal = topics.goal_topic(plan.args.uav)
    return [name for name, _ in graph.topic_names([plan.args.uav]) if not (plan.args.no_planner and name == goal)]


class DomainBusy(RuntimeError):
    """Another graph's nodes are on the domain: the message is run_all's one line."""


def _open_domain(plan: Plan) -> tuple[Any, Evaluation, domains.DomainLease | None]:
    """Init rclpy on the run's domain, build the evaluation (subscribed from here on) and watch
    the domain for another graph's nodes; without ``--domain-id``, allocate a free domain and
    move on to another one when the allocated one is busy.

    Returns:
        ``(context, evaluation, lease or None)``; ``plan.domain_id`` is set.

    Raises:
        DomainBusy: when ``--domain-id`` names a domain with another graph on it (or no
            allocated domain was free of one).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from uav_msgs_py.discovery import wait_for_foreign_nodes

    args, busy = plan.args, set[int]()
    for _ in range(DOMAIN_ATTEMPTS):
        lease = None
        if args.domain_id is None:
            try:
                lease = domains.allocate(1, MAX_DOMAIN_ID, exclude=busy)
            except domains.NoFreeDomainError as exc:
                raise DomainBusy(str(exc)) from None
            plan.domain_id = lease.domain_id
        else:
            plan.domain_id = args.domain_id
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=plan.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        evaluation = Evaluation(plan.scenario, args.uav, context, record=args.dump_npz is not None)
        found = wait_for_foreign_nodes(evaluation.node, graph_node_names(plan), GRAPH_CHECK_S,
                                       topics=graph_topics_published(plan))
        if not found:
            return context, evaluation, lease
        evaluation.close()
        with contextlib.suppress(Exception):
            rclpy.shutdown(context=context)
        if lease is None:
            raise DomainBusy(f"ROS_DOMAIN_ID={plan.domain_id} already has a graph on it ("
                             f"{', '.join(found)}): another run_all? pick another --domain-id")
        lease.release()
        busy.add(plan.domain_id)
    raise DomainBusy(f"every allocated ROS_DOMAIN_ID ({', '.join(map(str, sorted(busy)))}) had another graph on it")


def main(argv: list[str] | None = None) -> int:
    """Run one scenario on the node graph (see the module docstring); returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        plan = validate(args)
    except UsageError as exc:
        print(f"run_all: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE

    import rclpy

    s = plan.scenario
    code, failure, keep_logs = EXIT_FAILED, None, args.log_dir is not None
    with supervisor.signals_interrupt() as guard:
        try:
            context, evaluation, lease = _open_domain(plan)
        except DomainBusy as exc:
            print(f"run_all: error: {exc}", file=sys.stderr, flush=True)
            return EXIT_FAILED
        except supervisor.Interrupted as exc:
            return 128 + exc.signum
        log_dir = args.log_dir if keep_logs else Path(tempfile.mkdtemp(prefix="uav_run_all_"))
        log_dir.mkdir(parents=True, exist_ok=True)
        os.environ["ROS_DOMAIN_ID"] = str(plan.domain_id)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        _status(f"{s.name}, seed {args.seed}, planner {plan.planner_label}, {s.duration_s:g} s ({s.n_frames} frames), "
                f"{args.mode}; ROS_DOMAIN_ID={plan.domain_id}; logs in {log_dir}")
        evaluation.spin_in_background()
        children: list[supervisor.Child] = []
        try:
            code, failure = _run(plan, evaluation, log_dir, guard, children)
        except supervisor.Interrupted as exc:
            code, failure = 128 + exc.signum, f"interrupted ({exc}); stopping every node"
        finally:
            guard.shield()
            evaluation.close()
            with contextlib.suppress(Exception):  # best effort at exit
                rclpy.shutdown(context=context)
            if lease is not None:
                lease.release()
    if guard.received is not None and code in (EXIT_OK, EXIT_FAILED) and failure is None:
        code, failure = 128 + guard.received, f"interrupted ({signal.Signals(guard.received).name}) while stopping"

    result = evaluation.result(args.seed, args.run, plan.planner_label)
    dropped, silent = collect_drops(children, evaluation)
    if args.dump_npz is not None and evaluation.frames:
        evaluation.dump(args.dump_npz)
    if code == EXIT_OK:
        print(format_table(result), flush=True)
        print(drop_report.format_drops(dropped, silent), flush=True)
        if args.summary_json is not None:
            args.summary_json.parent.mkdir(parents=True, exist_ok=True)
            doc = {**result.to_json_dict(), "drops": dropped}
            args.summary_json.write_text(json.dumps(doc, indent=2) + "\n")
        if args.record is not None:
            lost = bag_losses(args.record, args.uav, s.n_frames)
            if lost:
                code, failure = EXIT_FAILED, f"the bag {args.record} is incomplete: {lost}"
            else:
                _status(f"bag: {args.record}")
        if code == EXIT_OK:
            if drop_report.total(dropped):
                _status(f"messages were dropped; node logs kept in {log_dir}")
            elif not keep_logs:
                shutil.rmtree(log_dir)
            return EXIT_OK
    if code >= 128:
        _status(f"{failure} (after {evaluation.frames} frames); logs in {log_dir}")
        return code
    if drop_report.total(dropped):
        _status(drop_report.format_drops(dropped, silent))
    _status(f"error after {evaluation.frames} of {s.n_frames} frames: {failure}")
    _status(f"logs in {log_dir}")
    return EXIT_FAILED


def collect_drops(children: list[supervisor.Child], evaluation: Evaluation) -> tuple[drop_report.Drops, list[str]]:
    """Every node's dropped messages (``drops:`` line of its log) and the evaluation's own.

    Returns:
        ``({node: {topic: {reason: n}}}, nodes whose log has no drops line)``.
    """
    out: drop_report.Drops = {}
    silent = []
    for c in children:
        try:
            text = c.log_path.read_text(errors="replace")
        except OSError:
            text = ""
        got = drop_report.parse_drops(text)
        if got is None:
            silent.append(c.name)
        elif got:
            out[c.name] = got
    own = drop_report.from_counter(evaluation.drops.counts)
    if own:
        out["evaluation"] = own
    return out, silent


def bag_losses(path: Path, uav: str, n_frames: int) -> str:
    """What a recorded bag lacks: ``''`` when every per-frame topic holds one message per frame,
    else ``'/uav0/tracks 1908 of 3000, ...'`` (``/clock`` may hold the start-up tick too)."""
    from uav_geoloc_sim import bag

    try:
        counts = bag.topic_counts(path)
    except bag.BagError as exc:
        return f"cannot read it: {exc}"
    short = []
    for name, row in graph.topic_names([uav]):
        if row.per_frame and counts.get(name, 0) < n_frames:
            short.append(f"{name} {counts.get(name, 0)} of {n_frames}")
    return ", ".join(short) + (" frames" if short else "")


def name_stalled_nodes(failure: str, roles: dict[str, graph.Presence]) -> str:
    """A stall message with the node that stopped answering appended (the publisher of each
    topic the world names in it, from the topic table)."""
    if "stall at frame" not in failure:
        return failure
    named = []
    for topic in dict.fromkeys(_STALL_TOPIC_RE.findall(failure)):
        node = graph.publisher_node(topic, roles)
        if node is not None:
            named.append(f"node '{node}' ({topic})")
    return failure + (f"\n  stopped answering: {', '.join(named)}" if named else "")


_STALL_TOPIC_RE = re.compile(r"(/[A-Za-z0-9_/]+) \((?:nothing received yet|last received)")


def _run(plan: Plan, evaluation: Evaluation, log_dir: Path, guard: supervisor.SignalGuard,
         children: list[supervisor.Child]) -> tuple[int, str | None]:
    """Start every child, watch the run, stop every child: ``(exit code, failure or None)``.

    ``children`` receives every started child (their logs are read after the run)."""
    from tqdm import tqdm

    from bringup.foxglove_bridge import READY_LINE as FOXGLOVE_READY
    from bringup.recorder import READY_LINE

    args, s = plan.args, plan.scenario
    assert plan.domain_id is not None
    roles = graph.run_roles(planner=not args.no_planner, external_planner=args.no_planner,
                            recorder=args.record is not None, eval_truth=args.dump_npz is not None)
    bar: Any = None
    sup = supervisor.Supervisor(supervisor.child_env(plan.domain_id), log_dir, grace_s=GRACE_S,
                                last_grace_s=RECORDER_GRACE_S)
    try:
        with sup:
            for name, cmd in plan.nodes:
                rec = name == RECORDER[0]
                line = {RECORDER[0]: READY_LINE, FOXGLOVE[0]: FOXGLOVE_READY}.get(name)
                child = sup.start(name, cmd, ready=(line, RECORDER_READY_S) if line else None, stop_last=rec)
                children.append(child)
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
                guard.shield()
                return EXIT_OK, None
            failure = name_stalled_nodes(supervisor.describe_end(end, world), roles)  # logs still open
            if args.no_planner and evaluation.frames == 0 and isinstance(end, supervisor.Child) and end is not world:
                failure += (f"\n  (--no-planner: is your planner node running, in ROS_DOMAIN_ID={plan.domain_id}"
                            f" with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, subscribed to "
                            f"{topics.tracks_topic(args.uav)}?)")
            guard.shield()
            return EXIT_FAILED, failure
    except supervisor.ChildFailed as exc:
        return EXIT_FAILED, str(exc)
    finally:
        guard.shield()
        if bar is not None:
            bar.close()
        for c in sup.last:
            if c.proc.returncode not in (0, None):
                _status(f"the {c.name} {c.describe_exit()}; see {c.log_path}")


if __name__ == "__main__":
    sys.exit(main())
