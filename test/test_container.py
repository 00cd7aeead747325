"""bringup.container and ``run_all --processes``: the command line, the process layouts, several
nodes in one process (waits that need each other, the first failure's code, drops per node)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from bringup import container, run_all, supervisor
from bringup.launch import CONTAINER, GRAPH_NODES, RECORDER

ROOT = Path(__file__).resolve().parent.parent
_leases: list[Any] = []


def _plan(*argv: str) -> run_all.Plan:
    return run_all.validate(run_all.build_parser().parse_args(["--duration", "1", "--domain-id", "5", *argv]))


def test_components_round_trip_through_the_command_line() -> None:
    comps = [container.Component("tracker", "uav_tracker.tracker_node:TrackerNode",
                                 ("--ros-args", "-r", "__node:=tracker", "-p", "uav:=uav0")),
             container.Component("tf", "uav_geoloc_sim.tf_node:TfNode")]
    assert container.parse_components(container.component_argv(comps)) == comps
    for bad in ([], ["tracker"], ["--node", "tracker"], ["--node", "a", "no_colon"],
                ["--node", "a", "m:A", "--node", "a", "m:B"]):
        with pytest.raises(container.ContainerUsageError):
            container.parse_components(bad)
    with pytest.raises(container.ContainerUsageError, match="cannot load"):
        container.load_class("uav_tracker.tracker_node:NoSuchNode")
    assert container.load_class("uav_tracker.tracker_node:TrackerNode").__name__ == "TrackerNode"


def test_per_node_is_the_default_and_each_node_is_its_own_process() -> None:
    plan = _plan()
    assert [(p.name, p.argv, p.members) for p in plan.processes] == [(n, a, ()) for n, a in plan.nodes]


@pytest.mark.parametrize(("layout", "groups"), [
    ("per-uav", {"uav0": ("path_planner", "gimbal_manager", "tracker", "sensor", "tf"), "world": ()}),
    ("one", {CONTAINER: tuple(n for n, _ in GRAPH_NODES)}),
])
def test_a_container_holds_the_nodes_with_their_own_arguments(tmp_path: Path, layout: str,
                                                              groups: dict[str, tuple[str, ...]]) -> None:
    plan = _plan("--processes", layout, "--record", str(tmp_path / "bag"))
    assert [p.name for p in plan.processes] == [RECORDER[0], *groups]
    per_node = dict(plan.nodes)
    for p in plan.processes[1:]:
        assert p.members == groups[p.name]
        if not p.members:
            assert p.argv == per_node[p.name]
            continue
        assert p.argv[1:3] == ["-m", "bringup.container"]
        comps = container.parse_components(p.argv[3:])
        assert tuple(c.name for c in comps) == p.members
        for c in comps:  # the same module and ROS arguments as the node's own process
            assert per_node[c.name][2] == c.target.split(":")[0]
            assert list(c.ros_args) == per_node[c.name][3:]


def test_a_containers_log_names_each_nodes_drops_and_the_failed_node(tmp_path: Path) -> None:
    log = tmp_path / "container.log"
    log.write_text('[INFO] [1.0] [tracker]: started\ntracker: drops: {"/uav0/nav": {"stale": 2}}\n'
                   "tf: drops: {}\nin-process node 'tracker' exited with code 5\n")
    assert container.member_drops(log.read_text(), "tracker") == {"/uav0/nav": {"stale": 2}}
    assert container.member_drops(log.read_text(), "tf") == {}
    assert container.member_drops(log.read_text(), "world") is None
    proc = subprocess.Popen([sys.executable, "-c", "raise SystemExit(5)"])
    proc.wait()
    child = supervisor.Child(CONTAINER, proc, log, open(log, "ab"), members=("tracker", "tf"))  # noqa: SIM115
    try:
        assert child.failure().startswith(f"node 'tracker' exited with code 5 (in process '{CONTAINER}')")
        assert supervisor.main_failure(child) == f"node 'tracker' exited with code 5 (in process '{CONTAINER}')"
    finally:
        child.log.close()


def _domain() -> int:
    from bringup import domains

    lease = domains.allocate(1, domains.MAX_DOMAIN_ID)
    _leases.append(lease)
    return lease.domain_id


#: Two nodes like the graph's: "up" (the world) publishes /ping and waits for the subscriber
#: "down" creates in its start(); "down" publishes /pong and waits for "up"'s, made in up's
#: __init__ (a feedback loop).  Built up first, starting them one by one in that order would wait
#: forever.  "down" ends the process with code 3 once it has a ping; "up" drops one message.
_NODES = textwrap.dedent('''
    import sys
    from rclpy.node import Node
    from std_msgs.msg import Int32
    from uav_msgs_py import node_runner
    from uav_msgs_py import node_support as ns

    class Up(Node):
        def __init__(self, **kw):
            super().__init__("up", **kw)
            self.exit_code = None
            self.drops = ns.DropCounter(self)
            self.pub = self.create_publisher(Int32, "/ping", 10)
            self.create_subscription(Int32, "/pong", lambda m: None, 10)
        def wait_ready(self):
            ns.wait_for_matches({"/ping": (self.pub, 1)}, timeout_s=30.0)
        def start(self):
            self.drops.drop("/pong", "a test", "stale")
            self.create_timer(0.05, lambda: self.pub.publish(Int32(data=1)))

    class Down(Node):
        def __init__(self, **kw):
            super().__init__("down", **kw)
            self.exit_code = None
            self.drops = ns.DropCounter(self)
            self.pub = self.create_publisher(Int32, "/pong", 10)
        def wait_ready(self):
            ns.wait_for_matches({"/pong": (self.pub, 1)}, timeout_s=30.0)
        def start(self):
            self.create_subscription(Int32, "/ping", self.on_ping, 10)
        def on_ping(self, msg):
            self.exit_code = 3

    sys.exit(node_runner.run_nodes([("up", Up), ("down", Down)], [sys.argv[0]], sim_time=False))
''')


def _run_script(code: str) -> subprocess.CompletedProcess[str]:
    """``python -c code`` on a domain of its own."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(_domain()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=120)


def test_nodes_that_wait_for_each_other_start_in_one_process_and_the_first_failure_ends_it() -> None:
    p = _run_script(_NODES)
    assert p.returncode == 3, p.stderr
    assert "in-process node 'down' exited with code 3" in p.stderr
    assert container.member_drops(p.stdout, "up") == {"/pong": {"stale": 1}}
    assert container.member_drops(p.stdout, "down") == {}


def test_a_callback_that_raises_names_its_node_and_ends_the_process() -> None:
    """A node's callback raises: the process ends with a traceback, code 1 and the member line
    naming that node and the exception (the node whose method raised, not the node that ran first)."""
    nodes = _NODES.replace("    def on_ping(self, msg):\n        self.exit_code = 3\n",
                           "    def on_ping(self, msg):\n        self.check(msg)\n"
                           "    def check(self, msg):\n        raise RuntimeError('ping not wanted')\n")
    assert nodes != _NODES
    p = _run_script(nodes)
    assert p.returncode == 1, p.stderr
    assert "Traceback" in p.stderr
    assert "in-process node 'down' exited with code 1: RuntimeError: ping not wanted" in p.stderr
    assert container.member_drops(p.stdout, "up") == {"/pong": {"stale": 1}}


def test_a_bad_parameter_names_the_node_inside_the_container() -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=str(_domain()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    p = subprocess.run([sys.executable, "-m", "bringup.container", "--node", "tf", "uav_geoloc_sim.tf_node:TfNode",
                        "--node", "tracker", "uav_tracker.tracker_node:TrackerNode", "--ros-args", "-p", "mode:=fast"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "tracker: error:" in p.stderr and "in-process node 'tracker' exited with code 2" in p.stderr


def test_the_executor_is_chosen_by_name_or_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from uav_msgs_py import node_runner

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        monkeypatch.delenv(node_runner.EXECUTOR_ENV, raising=False)
        assert type(node_runner.make_executor(ctx)).__name__ == "EventsExecutor"  # the default
        assert isinstance(node_runner.make_executor(ctx, "single"), SingleThreadedExecutor)
        monkeypatch.setenv(node_runner.EXECUTOR_ENV, "single")
        assert isinstance(node_runner.make_executor(ctx), SingleThreadedExecutor)
        assert type(node_runner.make_executor(ctx, "events")).__name__ == "EventsExecutor"
        monkeypatch.setenv(node_runner.EXECUTOR_ENV, "multi")
        with pytest.raises(ValueError, match="UAV_EXECUTOR must be one of events, single"):
            node_runner.make_executor(ctx)
    finally:
        rclpy.shutdown(context=ctx)
