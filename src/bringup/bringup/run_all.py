"""Start the whole node graph, each node its own process, run one scenario, print the summary.

    python -m bringup.run_all --scenario paper --seed 1 --planner method2 --duration 100 \\
        [--mode lockstep|realtime] [--no-planner] [--record DIR] [--summary-json FILE] \\
        [--domain-id N] [--stall-timeout S]

What it does, in order:

1. Validates every option, the scenario and the planner (it builds the policy once) before
   anything starts: a bad option exits with code 2 and a message saying what is wrong.
2. Picks a DDS domain (random in 1..232 unless ``--domain-id``) with
   ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, so that two runs never hear each other.
3. Starts the recorder first when ``--record DIR`` is given (``python -m bringup.recorder``,
   waits for its ready line), then world, sensor, tracker, gimbal manager and path planner
   (``sys.executable -m <pkg>.<node> --ros-args -p ...``, parameters from the scenario via
   :mod:`uav_geoloc_sim.node_params`), each with its output in a log file.  Every node waits
   for its matched subscribers (counts computed here from the graph) before subscribing to its
   inputs; the world steps only when the whole graph is matched.
4. Evaluates in process: a small node subscribes ``/world/targets``, ``/<uav>/tracks`` and
   ``/<uav>/camera/detections`` and accumulates the errors per frame with
   :class:`uav_geoloc_sim.pipeline.ErrorAccumulator`, exactly as the pipeline does; a tqdm bar
   on stderr shows the frames.
5. Ends when the world ends (after ``--duration``) or any child exits: SIGTERM to every node,
   SIGKILL after a grace period, the recorder last (its bag is closed on SIGTERM).  Ctrl-C does
   the same.  Exit code 0, or 1 with a message naming the node that died or the topic that
   stalled (the world's stall error), or 130 after Ctrl-C.
6. Prints the Table-1-style summary (:func:`uav_geoloc_sim.pipeline.format_table`) and writes
   ``--summary-json`` with exactly the keys of ``python -m uav_geoloc_sim.pipeline --json``.

``--no-planner`` starts no path planner: ``/<uav>/goal`` is left to a node of your own (in
lockstep the world still waits for a goal stamped like each frame), see
``examples/circle_planner_node.py``.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib.util
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from uav_geoloc_sim.node_params import ekf_parameters, planning_parameters, ros_args
from uav_geoloc_sim.pipeline import ErrorAccumulator, RunResult, format_table
from uav_geoloc_sim.scenario import Scenario, ScenarioError, load_scenario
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
#: History depth of the evaluation's subscriptions (and its stamp buffer), frames.
EVAL_DEPTH = 1000
#: Highest usable ROS_DOMAIN_ID (DESIGN.md: 233 and above fail).
MAX_DOMAIN_ID = 232

#: The graph's nodes: (name, module), in start order.
GRAPH_NODES: tuple[tuple[str, str], ...] = (
    ("path_planner", "uav_planner.path_planner_node"),
    ("gimbal_manager", "uav_planner.gimbal_manager_node"),
    ("tracker", "uav_tracker.tracker_node"),
    ("sensor", "uav_geoloc_sim.sensor_node"),
    ("world", "uav_geoloc_sim.world_node"),
)
RECORDER = ("recorder", "bringup.recorder")


class UsageError(ValueError):
    """A bad option, scenario or planner: exit code 2, before anything starts."""


# ============================================================================================
# Options
# ============================================================================================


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


@dataclass
class Plan:
    """Everything validated: what to start and with which parameters."""

    args: argparse.Namespace
    scenario: Scenario
    domain_id: int
    planner_label: str
    tracker_options: dict[str, Any] = field(default_factory=dict)
    nodes: list[tuple[str, list[str]]] = field(default_factory=list)


def validate(args: argparse.Namespace) -> Plan:
    """Check every option, load the scenario and build the policy once.

    Raises:
        UsageError: naming the option and what is wrong with it.
    """
    from uav_geoloc_sim.components import planning_context
    from uav_msgs_py.topics import check_uav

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
        check_uav(args.uav)
    except ValueError as exc:
        raise UsageError(f"--uav: {exc}") from None
    if not 0 < args.stall_timeout <= 86400:
        raise UsageError(f"--stall-timeout must be in (0, 86400] s, got {args.stall_timeout}")
    if not 0 < args.startup_timeout <= 3600:
        raise UsageError(f"--startup-timeout must be in (0, 3600] s, got {args.startup_timeout}")
    if not 0 < args.realtime_factor <= 1e4:
        raise UsageError(f"--realtime-factor must be in (0, 1e4], got {args.realtime_factor}")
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
    for opt, path in (("--summary-json", args.summary_json), ("--dump-npz", args.dump_npz)):
        if path is not None and path.exists() and path.is_dir():
            raise UsageError(f"{opt}: {str(path)!r} is a directory")
    label = f"{args.planner} (manager) + external planner" if args.no_planner else args.planner
    plan = Plan(args, s, domain, label, dict(tracker_options))
    plan.nodes = node_commands(plan)
    return plan


# ============================================================================================
# The graph: who subscribes to what, and each node's command line
# ============================================================================================


def subscriber_counts(uav: str, *, planner: bool, external_planner: bool, recorder: bool,
                      eval_truth: bool) -> dict[str, dict[str, int]]:
    """For each node: the matched subscribers each of its publishers waits for at start-up.

    The counts list the graph's own consumers (DESIGN.md's topic table, plus run_all's
    evaluation and the recorder); a foreign planner (``--no-planner``) counts as a subscriber
    of ``tracks`` only, the contract's one required input.
    """
    from uav_msgs_py import topics as T

    r = int(recorder)
    targets, truth, nav = T.WORLD_TARGETS_TOPIC, T.truth_topic(uav), T.nav_topic(uav)
    joint, det = T.gimbal_joint_states_topic(uav), T.detections_topic(uav)
    tracks, poi, goal = T.tracks_topic(uav), T.point_of_interest_topic(uav), T.goal_topic(uav)
    return {
        "world": {targets: 2 + r, truth: 1 + int(eval_truth) + r, nav: 2 + int(planner) + r,
                  T.CLOCK_TOPIC: r},
        "sensor": {joint: 1 + r, det: 2 + r},
        "tracker": {tracks: 2 + int(planner or external_planner) + r},
        "gimbal_manager": {poi: 2 + int(planner) + r},
        "path_planner": {goal: 1 + r},
    }


def node_commands(plan: Plan) -> list[tuple[str, list[str]]]:
    """``(name, argv)`` of every child process, in start order (the recorder first)."""
    from uav_msgs_py.node_support import format_wait_spec

    a, s = plan.args, plan.scenario
    waits = subscriber_counts(a.uav, planner=not a.no_planner, external_planner=a.no_planner,
                              recorder=a.record is not None, eval_truth=a.dump_npz is not None)
    common = {"uav": a.uav, "mode": a.mode, "startup_timeout_s": float(a.startup_timeout)}
    run = {"scenario": str(a.scenario), "seed": int(a.seed), "run": int(a.run)}
    per_node: dict[str, dict[str, Any]] = {
        "world": {**run, "duration_s": float(s.duration_s), "stall_timeout_s": float(a.stall_timeout),
                  "realtime_factor": float(a.realtime_factor)},
        "sensor": dict(run),
        "tracker": {**ekf_parameters(s, plan.tracker_options),
                    "markers_every_n": 0 if a.no_markers else max(1, int(round(s.frame_rate_hz)))},
        "gimbal_manager": {"planner": a.planner, **planning_parameters(s)},
        "path_planner": {"planner": a.planner, **planning_parameters(s)},
    }
    out: list[tuple[str, list[str]]] = []
    if a.record is not None:
        meta = [f"scenario={s.name}", f"seed={a.seed}", f"run={a.run}", f"planner={plan.planner_label}",
                f"mode={a.mode}", f"duration_s={s.duration_s:g}"]
        out.append((RECORDER[0], [sys.executable, "-m", RECORDER[1], "--out", str(a.record), "--uav", a.uav]
                    + [x for m in meta for x in ("--meta", m)]))
    for name, module in GRAPH_NODES:
        if name == "path_planner" and a.no_planner:
            continue
        params = {**common, **per_node[name], "wait_subscribers": format_wait_spec(waits[name])}
        if name != "world":
            params["use_sim_time"] = True
        out.append((name, [sys.executable, "-m", module, "--ros-args", "-r", f"__node:={name}",
                           *ros_args(params)]))
    return out


# ============================================================================================
# Evaluation (in this process)
# ============================================================================================


class Evaluation:
    """Scores every frame as the pipeline does: tracks against truth, detections per target.

    Built on a private rclpy context; :meth:`spin_in_background` runs its executor in a thread.
    """

    def __init__(self, plan: Plan, context: Any) -> None:
        from geometry_msgs.msg import PointStamped  # noqa: F401 - message types load here
        from nav_msgs.msg import Odometry
        from rclpy.node import Node
        from sensor_msgs.msg import PointCloud2

        from uav_msgs_py import conversions as cv
        from uav_msgs_py import qos, topics
        from uav_msgs_py.node_support import DropCounter, StampSync, make_executor

        self.cv = cv
        a, s = plan.args, plan.scenario
        self.n_frames = s.n_frames
        self.record = a.dump_npz is not None
        cam = s.camera.model()
        self.cx, self.cy = cv.principal_point_px(cam.width_px, cam.height_px)
        self.node = Node("run_all_eval", context=context)
        self.drops = DropCounter(self.node)
        # no joint_states: the sensor reports detections only in usable frames, so the
        # pipeline's ``detected[dets.ids] = gimbal.usable`` is ``detected[dets.ids] = True``
        streams = ["targets", "tracks", "detections"] + (["truth"] if self.record else [])
        self.sync = StampSync(streams, max_pending=EVAL_DEPTH)
        self.acc: ErrorAccumulator | None = None
        self.ids: np.ndarray | None = None
        self.frames = 0
        self.first_wall: float | None = None
        self.last_wall: float | None = None
        self.hist: dict[str, list[Any]] = {"t_s": [], "x_est": [], "P_diag": [], "p_true_ne_m": [],
                                          "detected": [], "uav_ned_m": []}
        u = a.uav
        self.topics = {"targets": topics.WORLD_TARGETS_TOPIC, "tracks": topics.tracks_topic(u),
                       "detections": topics.detections_topic(u), "truth": topics.truth_topic(u)}
        conv = {"targets": (PointCloud2, cv.targets_from_msg), "tracks": (PointCloud2, cv.tracks_from_msg),
                "detections": (PointCloud2, lambda m: cv.detections_from_msg(m, cx_px=self.cx, cy_px=self.cy)),
                "truth": (Odometry, cv.nav_from_msg)}
        for stream in streams:
            msg_type, fn = conv[stream]
            # deeper than the publishers' history: a busy machine may delay this thread a while
            self.node.create_subscription(msg_type, self.topics[stream], self._callback(stream, fn),
                                          qos.data_qos(EVAL_DEPTH))
        self.executor = make_executor(context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _callback(self, stream: str, fn: Any) -> Any:
        topic = self.topics[stream]

        def cb(msg: Any) -> None:
            value = self.drops.convert(topic, fn, msg)
            if value is not None:
                self.sync.put(stream, self.cv.stamp_ns(msg.header.stamp), value)
                self._advance()
        return cb

    def _advance(self) -> None:
        for _, f in self.sync.pop_ready():
            tracks, targets, det = f["tracks"], f["targets"], f["detections"]
            if self.acc is None:
                self.acc = ErrorAccumulator(tracks.n)
                self.ids = tracks.ids.copy()
                self.first_wall = time.perf_counter()
            detected = np.zeros(tracks.n, dtype=bool)
            detected[det.ids] = True  # ids are 0..n-1 in simulation, as in the pipeline
            self.acc.add(tracks.x[:, :2], targets.p_ne_m, detected)
            self.frames += 1
            self.last_wall = time.perf_counter()
            if self.record:
                h = self.hist
                h["t_s"].append(tracks.t_s)
                h["x_est"].append(tracks.x.copy())
                h["P_diag"].append(np.diagonal(tracks.P, axis1=1, axis2=2).copy())
                h["p_true_ne_m"].append(targets.p_ne_m.copy())
                h["detected"].append(detected)
                h["uav_ned_m"].append(f["truth"].p_ned_m.copy())

    def spin_in_background(self) -> None:
        def loop() -> None:
            while not self._stop.is_set():
                try:
                    self.executor.spin_once(timeout_sec=0.05)
                except Exception:  # noqa: BLE001 - context shut down under us
                    if self._stop.is_set():
                        return
                    raise
        self._thread = threading.Thread(target=loop, name="run_all_eval", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    @property
    def wall_s(self) -> float:
        """Wall time from the first frame to the last (the first frame's time is counted once)."""
        if self.first_wall is None or self.last_wall is None or self.frames < 2:
            return 0.0
        return (self.last_wall - self.first_wall) * self.frames / (self.frames - 1)

    def result(self, plan: Plan) -> RunResult:
        s = plan.scenario
        acc = self.acc if self.acc is not None else ErrorAccumulator(0)
        ids = self.ids if self.ids is not None else np.zeros(0, dtype=np.int64)
        return RunResult(s.name, plan.args.seed, plan.args.run, plan.planner_label, s.duration_s, self.frames,
                         self.wall_s, ids, acc)

    def dump(self, path: Path) -> None:
        arrays: dict[str, Any] = {k: np.asarray(v) for k, v in self.hist.items()}
        arrays["ids"] = self.ids if self.ids is not None else np.zeros(0, dtype=np.int64)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **arrays)


# ============================================================================================
# Children
# ============================================================================================


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when run_all dies (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


@dataclass
class Child:
    name: str
    proc: subprocess.Popen[bytes]
    log_path: Path
    log: IO[bytes]

    def tail(self, n: int = 15) -> str:
        self.log.flush()
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            lines = []
        return "\n".join("    " + line for line in lines[-n:]) if lines else "    (empty)"

    def describe_exit(self) -> str:
        rc = self.proc.returncode
        if rc is None:
            return "is running"
        if rc < 0:
            try:
                return f"was killed by {signal.Signals(-rc).name}"
            except ValueError:
                return f"was killed by signal {-rc}"
        return f"exited with code {rc}"


def child_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update({
        "ROS_DOMAIN_ID": str(domain_id),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "RMW_IMPLEMENTATION": env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"),
        "PYTHONUNBUFFERED": "1",
        "RCUTILS_COLORIZED_OUTPUT": "0",
    })
    root = str(Path(__file__).resolve().parent.parent)  # so that `-m bringup.recorder` imports
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def start_child(name: str, argv: list[str], env: dict[str, str], log_dir: Path) -> Child:
    path = log_dir / f"{name}.log"
    log = open(path, "wb")
    proc = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True, preexec_fn=_die_with_parent)
    return Child(name, proc, path, log)


def stop_children(children: list[Child], grace_s: float) -> None:
    """SIGTERM every running child, SIGKILL whatever is left after ``grace_s``; never blocks longer."""
    for c in children:
        if c.proc.poll() is None:
            try:
                c.proc.send_signal(signal.SIGTERM)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace_s
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.proc.kill()
    for c in children:
        try:
            c.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            pass
        c.log.close()


# ============================================================================================
# main
# ============================================================================================


class _Interrupted(Exception):
    pass


def _raise_interrupted(signum: int, frame: Any) -> None:
    raise _Interrupted(signal.Signals(signum).name)


def _status(text: str) -> None:
    print(f"run_all: {text}", file=sys.stderr, flush=True)


def _wait_for_line(child: Child, line: str, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if line in child.log_path.read_text(errors="replace"):
                return True
        except OSError:
            pass
        if child.proc.poll() is not None:
            return False
        time.sleep(0.05)
    return False


def _world_failure(world: Child) -> str:
    """The world's own words about why it ended (a stall names the topic)."""
    text = world.log_path.read_text(errors="replace") if world.log_path.exists() else ""
    for line in reversed(text.splitlines()):
        if line.startswith("world: ") or "stall at frame" in line or "graph not matched" in line:
            return line.removeprefix("world: ")
    return f"the world {world.describe_exit()}"


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        plan = validate(args)
    except UsageError as exc:
        print(f"run_all: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from tqdm import tqdm

    keep_logs = args.log_dir is not None
    log_dir = args.log_dir if keep_logs else Path(tempfile.mkdtemp(prefix="uav_run_all_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    env = child_env(plan.domain_id)
    os.environ["ROS_DOMAIN_ID"] = str(plan.domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    s = plan.scenario
    _status(f"{s.name}, seed {args.seed}, planner {plan.planner_label}, {s.duration_s:g} s ({s.n_frames} frames), "
            f"{args.mode}; ROS_DOMAIN_ID={plan.domain_id}; logs in {log_dir}")

    previous = {sig: signal.signal(sig, _raise_interrupted) for sig in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=plan.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    evaluation = Evaluation(plan, context)
    evaluation.spin_in_background()
    recorder: Child | None = None
    nodes: list[Child] = []
    code = EXIT_FAILED
    failure: str | None = None
    bar = None
    try:
        for name, cmd in plan.nodes:
            child = start_child(name, cmd, env, log_dir)
            if name == RECORDER[0]:
                recorder = child
                from bringup.recorder import READY_LINE
                if not _wait_for_line(child, READY_LINE, RECORDER_READY_S):
                    raise RuntimeError(f"node 'recorder' {child.describe_exit()} before it was ready:\n"
                                       f"{child.tail()}")
            else:
                nodes.append(child)
            _status(f"started {name} (pid {child.proc.pid})")
        if args.no_planner:
            _status(f"--no-planner: waiting for your node to publish /{args.uav}/goal")
        bar = tqdm(total=s.n_frames, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=False)
        world = next(c for c in nodes if c.name == "world")
        announced = False
        idle_since = time.monotonic()
        last_frames = 0
        watchdog_s = args.startup_timeout + args.stall_timeout + 30.0
        while True:
            frames = evaluation.frames
            if frames != last_frames:
                if not announced:
                    bar.clear()
                    _status("graph matched, stepping")
                    announced = True
                bar.update(frames - last_frames)
                last_frames, idle_since = frames, time.monotonic()
            dead = [c for c in nodes + ([recorder] if recorder else []) if c.proc.poll() is not None]
            if world in dead and world.proc.returncode == 0:
                deadline = time.monotonic() + DRAIN_S
                while evaluation.frames < s.n_frames and time.monotonic() < deadline:
                    time.sleep(0.01)
                bar.update(evaluation.frames - last_frames)
                others = [c for c in dead if c is not world]
                if others:
                    c = others[0]
                    failure = f"node '{c.name}' {c.describe_exit()}; last lines of {c.log_path}:\n{c.tail()}"
                elif evaluation.frames < s.n_frames:
                    failure = (f"the world finished but the evaluation received only {evaluation.frames} of "
                               f"{s.n_frames} frames")
                else:
                    code = EXIT_OK
                break
            if world in dead:
                failure = f"{_world_failure(world)}\n  (world log {world.log_path})"
                break
            if dead:
                c = dead[0]
                failure = f"node '{c.name}' {c.describe_exit()}; last lines of {c.log_path}:\n{c.tail()}"
                if args.no_planner and evaluation.frames == 0:
                    failure += (f"\n  (--no-planner: is your planner node running, in ROS_DOMAIN_ID={plan.domain_id}"
                                f" with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, subscribed to /{args.uav}/tracks?)")
                break
            if time.monotonic() - idle_since > watchdog_s:
                failure = f"no frame for {watchdog_s:.0f} s and no node reported why"
                break
            time.sleep(0.02)
    except _Interrupted as exc:
        failure = f"interrupted ({exc}); stopping every node"
        code = EXIT_INTERRUPTED
    except RuntimeError as exc:
        failure = str(exc)
    finally:
        if bar is not None:
            bar.close()
        stop_children(nodes, GRACE_S)
        if recorder is not None:
            stop_children([recorder], RECORDER_GRACE_S)
            if recorder.proc.returncode not in (0, None):
                _status(f"the recorder {recorder.describe_exit()}; see {recorder.log_path}")
        evaluation.stop()
        try:
            evaluation.node.destroy_node()
            rclpy.shutdown(context=context)
        except Exception:  # noqa: BLE001 - best effort at exit
            pass
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    result = evaluation.result(plan)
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
            for p in log_dir.iterdir():
                p.unlink()
            log_dir.rmdir()
        return EXIT_OK
    if code == EXIT_INTERRUPTED:
        _status(f"{failure} (after {evaluation.frames} frames); logs in {log_dir}")
        return code
    _status(f"error after {evaluation.frames} of {s.n_frames} frames: {failure}")
    _status(f"logs in {log_dir}")
    return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
