"""Start the whole node graph (each node its own process, one per UAV, or all in one), run one
scenario, print the summary.

    python -m bringup.run_all --scenario paper --seed 1 --planner method2 --duration 100 \\
        [--mode lockstep|realtime] [--no-planner] [--record DIR] [--summary-json FILE] \\
        [--domain-id N] [--stall-timeout S] [--foxglove [PORT]] [--processes per-node|per-uav|one]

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

``--processes`` (:func:`bringup.launch.group_processes`): ``per-node`` (default) starts every
node as its own process; ``per-uav`` the world as one and the UAV's nodes as another;
``one`` every graph node in one process on one executor (:mod:`bringup.container`, as a ROS
component container would).  The results are the same in all three; a container is one child
of the supervisor, and a failure names the node inside it.

``--no-planner`` starts no path planner: the goal is left to a node of your own (in lockstep
the world still waits for a goal stamped like each frame), see ``examples/circle_planner_node.py``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
from pathlib import Path
from typing import Any

from bringup import domains, supervisor
from bringup import drops as drop_report
from bringup.evaluation import Evaluation
from bringup.graph_check import DomainBusyError, open_domain
from bringup.launch import FOXGLOVE, RECORDER, Plan, run_roles_of
from bringup.options import UsageError, build_parser, validate
from bringup.outcome import bag_losses, collect_drops, name_stalled_nodes
from uav_geoloc_sim.pipeline import format_table
from uav_msgs_py import graph, topics

__all__ = ["UsageError", "bag_losses", "build_parser", "main", "name_stalled_nodes", "validate"]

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

    s = plan.scenario
    code, failure, keep_logs = EXIT_FAILED, None, args.log_dir is not None
    with supervisor.signals_interrupt() as guard:
        try:
            context, evaluation, lease = open_domain(plan)
        except DomainBusyError as exc:
            print(f"run_all: error: {exc}", file=sys.stderr, flush=True)
            return EXIT_FAILED
        except supervisor.SignalInterruptError as exc:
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
        except supervisor.SignalInterruptError as exc:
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
            lost = bag_losses(args.record, plan.uavs or args.uav, s.n_frames)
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
                            recorder=args.record is not None, eval_truth=args.dump_npz is not None,
                            comms=len(plan.uavs) > 1)
    bar: Any = None
    sup = supervisor.Supervisor(supervisor.child_env(plan.domain_id), log_dir, grace_s=GRACE_S,
                                last_grace_s=RECORDER_GRACE_S)
    try:
        with sup:
            for process in plan.processes:
                name = process.name
                rec = name == RECORDER[0]
                line = {RECORDER[0]: READY_LINE, FOXGLOVE[0]: FOXGLOVE_READY}.get(name)
                child = sup.start(name, process.argv, ready=(line, RECORDER_READY_S) if line else None,
                                  stop_last=rec, members=process.members)
                children.append(child)
                _status(f"started {name} (pid {child.proc.pid})")
                if name == FOXGLOVE[0]:
                    url = child.log_path.read_text(errors="replace").split(FOXGLOVE_READY + ": ")[1].split()[0]
                    _status(f"live view: open Foxglove, connect to {url} (layout: docs/foxglove/layout.json)")
            for u in plan.external_planners:
                _status(f"--no-planner: waiting for your node to publish {topics.goal_topic(u)}")
            bar = tqdm(total=s.n_frames, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=False)
            world = next(c for c in sup.children if c.name == "world" or "world" in c.members)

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
            failure = name_stalled_nodes(supervisor.describe_end(end, world), roles,  # logs still open
                                         team=len(plan.uavs) > 1, roles_of=run_roles_of(plan))
            if args.no_planner and evaluation.frames == 0 and isinstance(end, supervisor.Child) and end is not world:
                failure += (f"\n  (--no-planner: is your planner node running, in ROS_DOMAIN_ID={plan.domain_id}"
                            f" with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, subscribed to "
                            f"{', '.join(topics.tracks_topic(u) for u in plan.external_planners)}?)")
            guard.shield()
            return EXIT_FAILED, failure
    except supervisor.ChildFailedError as exc:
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
