"""Issue 10 on run_all's side: peers by name, a second graph, losses never silent, one-line CLI
errors, signals.  Each test failed on the tree before the fix.

The first part needs no child process (validation, the signal guard, drop reports, the bag
check, domain leases, discovery on private contexts); the second starts ``bringup.run_all``
with bounded waits and no timed assertions (every wait is on an event: a line, an exit).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil
import pytest
import test_graph as graph_tests

from bringup import domains, drops, run_all, supervisor
from uav_msgs_py import graph

ROOT = Path(__file__).resolve().parent.parent
_leases: list[domains.DomainLease] = []


def _domain() -> int:
    """A domain id no other process of this machine allocated (held until the session ends)."""
    lease = domains.allocate(1, domains.MAX_DOMAIN_ID)
    _leases.append(lease)
    return lease.domain_id


def _validate(*argv: str) -> run_all.Plan:
    return run_all.validate(run_all.build_parser().parse_args(["--duration", "1", "--domain-id", "7", *argv]))


# ==== 7. CLI errors: one line, before any work ================================================


@pytest.mark.parametrize(("argv", "text"), [
    (("--seed", str(2**40)), "--seed must be an integer in 0..4294967295"),
    (("--seed", "-1"), "--seed must be an integer in 0.."),
    (("--run", "-1"), "--run must be an integer in 0..1000000"),
    (("--summary-json", "/proc/uav_summary.json"), "--summary-json: cannot write"),
    (("--dump-npz", "/proc/uav_frames.npz"), "--dump-npz: cannot write"),
    (("--log-dir", "/proc/uav_logs"), "--log-dir: cannot write"),
    (("--record", "/proc/uav_bag"), "--record: cannot write"),
])
def test_bad_values_and_unwritable_outputs_are_usage_errors(argv: tuple[str, ...], text: str) -> None:
    with pytest.raises(run_all.UsageError, match=text.replace(".", r"\.")):
        _validate(*argv)


def test_a_team_run_of_the_trackers_negative_information_gives_every_tracker_each_camera_range(tmp_path: Path) -> None:
    """The team's trackers apply it (holdall per aircraft, team-holdall+neginfo1), each sender's
    frames at the sender's camera range: a team whose ranges differ launches, every tracker with
    every aircraft's range (``team.camera_ranges_m``)."""
    for planner in ("holdall", "team-holdall+neginfo1"):
        assert _validate("--scenario", "team2", "--planner", planner).tracker_options["negative_info_p_detect"] == 0.1
    text = (ROOT / "src/uav_geoloc_sim/uav_geoloc_sim/scenarios/team2.yaml").read_text()
    assert text.count("    east_m: 125.0 ") == 1
    far = tmp_path / "team2_far.yaml"
    far.write_text(text.replace("    east_m: 125.0 ", "    camera: {range_m: 300.0}\n    east_m: 125.0 "))
    nodes = dict(_validate("--scenario", str(far), "--planner", "holdall").nodes)
    for uav in ("uav0", "uav1"):
        assert "team.camera_ranges_m:='[250.0,300.0]'" in nodes[f"{uav}.tracker"]


@pytest.mark.parametrize("opt", ["--summary-json", "--dump-npz", "--log-dir", "--record"])
def test_an_output_below_a_file_is_a_usage_error(tmp_path: Path, opt: str) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(run_all.UsageError, match=f"{opt}: cannot create .* is not a directory"):
        _validate(opt, str(blocker / "out"))


def test_writable_outputs_pass_and_nothing_is_created(tmp_path: Path) -> None:
    _validate("--summary-json", str(tmp_path / "new" / "s.json"), "--log-dir", str(tmp_path / "logs"),
              "--record", str(tmp_path / "bag"), "--dump-npz", str(tmp_path / "f.npz"))
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_planner_that_raises_in_init_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "bad_planner_mod.py").write_text(
        "class Bad:\n    def __init__(self, *a, **k):\n        raise RuntimeError('no weights file')\n")
    p = subprocess.run([sys.executable, "-m", "bringup.run_all", "--planner", "bad_planner_mod:Bad"],
                       cwd=ROOT, env=_env(extra_path=tmp_path), capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "no weights file" in lines[0] and "Traceback" not in p.stderr


def test_a_planner_that_raises_in_its_callback_is_named_in_one_process(tmp_path: Path) -> None:
    """``--processes one``: a path planner of the user's whose ``plan`` raises ends the run with a
    message naming the node and the exception (not the world's drop line)."""
    (tmp_path / "raising_planner_mod.py").write_text(
        "class Bad:\n    def __init__(self, *a, **k):\n        pass\n"
        "    def plan(self, tracks, nav, poi, t):\n        raise RuntimeError('planner broke')\n")
    p = subprocess.run([sys.executable, "-m", "bringup.run_all", "--planner", "raising_planner_mod:Bad",
                        "--duration", "5", "--processes", "one"],
                       cwd=ROOT, env=_env(extra_path=tmp_path), capture_output=True, text=True, timeout=300)
    assert p.returncode != 0
    assert "error after" in p.stderr and "path_planner" in p.stderr and "RuntimeError: planner broke" in p.stderr, \
        p.stderr[-3000:]


# ==== 9. signals ==============================================================================


def test_only_the_first_signal_raises_and_a_second_is_noted() -> None:
    with supervisor.signals_interrupt() as guard:
        with pytest.raises(supervisor.SignalInterruptError) as info:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler runs at the next bytecode; never reached
        assert info.value.signum == signal.SIGTERM and guard.received == signal.SIGTERM
        os.kill(os.getpid(), signal.SIGINT)  # during the clean-up: ignored
        os.kill(os.getpid(), signal.SIGINT)
    assert guard.received == signal.SIGTERM


def test_a_signal_after_shield_is_recorded_not_raised() -> None:
    with supervisor.signals_interrupt() as guard:
        guard.shield()
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(100):
            if guard.received is not None:
                break
            time.sleep(0.001)
    assert guard.received == signal.SIGINT


def test_a_stall_names_the_publisher_of_the_silent_topic() -> None:
    roles = graph.run_roles(planner=True, external_planner=False, recorder=False, eval_truth=False)
    text = ("stall at frame 12 (t = 1.200 s): no reply stamped 1.200 s within 10 s on "
            "/uav0/goal (last received stamped 1.100 s)")
    out = run_all.name_stalled_nodes(text, roles)
    assert out.startswith(text) and "stopped answering: node 'path_planner' (/uav0/goal)" in out
    mine = graph.run_roles(planner=False, external_planner=True, recorder=False, eval_truth=False)
    assert "node 'path_planner (yours)'" in run_all.name_stalled_nodes(text, mine)
    two = text.replace("/uav0/goal (last", "/uav0/goal (nothing received yet), /uav0/gimbal/point_of_interest (last")
    assert "node 'gimbal_manager' (/uav0/gimbal/point_of_interest)" in run_all.name_stalled_nodes(two, roles)
    assert run_all.name_stalled_nodes("node 'tracker' was killed by SIGKILL", roles) == \
        "node 'tracker' was killed by SIGKILL"
    # a team with a planner of your own on uav1 only: uav0's silent goal is our path planner's
    team_text = text.replace("/uav0/goal (last", "/uav0/goal (nothing received yet), /uav1/goal (last")
    roles_of = {"uav0": roles, "uav1": mine}
    out = run_all.name_stalled_nodes(team_text, mine, team=True, roles_of=roles_of)
    assert "node 'uav0.path_planner' (/uav0/goal)" in out and "node 'uav1.path_planner (yours)' (/uav1/goal)" in out


# ==== 4. drops and losses are reported ========================================================


def test_drop_lines_are_parsed_from_a_log_with_a_logger_prefix() -> None:
    log = ("[INFO] [1.0] [tracker]: started\n"
           '[INFO] [2.0] [tracker]: drops: {"/uav0/camera/detections": {"nan": 3, "duplicate": 0}, '
           '"/uav0/nav": {"future_stamp": 2}}\n')
    assert drops.parse_drops(log) == {"/uav0/camera/detections": {"nan": 3}, "/uav0/nav": {"future_stamp": 2}}
    assert drops.parse_drops("no such line\n") is None
    assert drops.parse_drops("drops: {}\n") == {}
    text = drops.format_drops({"tracker": {"/uav0/nav": {"future_stamp": 2}}}, ["world"])
    assert text.splitlines() == ["Dropped messages: 2 (no drop report from: world)",
                                 "  tracker: /uav0/nav: future_stamp 2"]
    assert drops.format_drops({}) == "Dropped messages: none"
    assert drops.from_counter({"/a": 2, "/b": 0}) == {"/a": {"malformed": 2}}


def test_a_bag_short_of_frames_is_reported(tmp_path: Path) -> None:
    from uav_geoloc_sim.bag import BagWriter, TopicSpec

    entries = graph.graph_topics("uav0")
    w = BagWriter(tmp_path / "bag", [TopicSpec(t, m) for t, m, _ in entries])
    w.close()
    lost = run_all.bag_losses(tmp_path / "bag", "uav0", 30)
    assert "/uav0/tracks 0 of 30" in lost and "/world/cues" not in lost and "/uav0/markers" not in lost
    assert run_all.bag_losses(tmp_path / "no_bag", "uav0", 30).startswith("cannot read it")


# ==== 3 and 10. domains, peers by name, a second graph ========================================


def test_domain_leases_never_collide_across_processes(tmp_path: Path) -> None:
    held = [domains.allocate(10, 13, directory=tmp_path) for _ in range(2)]
    code = ("import sys; from pathlib import Path; from bringup import domains; "
            f"ls = [domains.allocate(10, 13, directory=Path({str(tmp_path)!r})) for _ in range(2)]; "
            "print(*sorted(x.domain_id for x in ls)); "
            f"domains.allocate(10, 13, directory=Path({str(tmp_path)!r}))")
    p = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, timeout=60)
    others = {int(x) for x in p.stdout.split()}
    assert len(others) == 2 and not others & {h.domain_id for h in held}
    assert "NoFreeDomainError" in p.stderr  # all four held
    held[0].release()
    again = domains.allocate(10, 13, directory=tmp_path)  # the child's locks died with it
    assert 10 <= again.domain_id <= 13
    for lease in (*held, again):
        lease.release()


@pytest.fixture
def two_contexts(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Any, Any]]:
    import rclpy

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    d = _domain()
    ctxs = []
    for _ in range(2):
        c = rclpy.Context()
        rclpy.init(context=c, domain_id=d)
        ctxs.append(c)
    try:
        yield ctxs[0], ctxs[1]
    finally:
        for c in ctxs:
            rclpy.try_shutdown(context=c)


def test_a_viewer_satisfies_a_count_but_not_the_named_peers(two_contexts: tuple[Any, Any]) -> None:
    """The old wait (a count) is fooled by a viewer; the wait by names is not."""
    from rclpy.node import Node
    from sensor_msgs.msg import PointCloud2

    from uav_msgs_py import discovery, qos
    from uav_msgs_py.node_support import wait_for_matches

    ours, theirs = two_contexts
    tracker = Node("tracker", context=ours)
    viewer = Node("viewer", context=theirs)
    pub = tracker.create_publisher(PointCloud2, "/uav0/tracks", qos.DATA_QOS)
    viewer.create_subscription(PointCloud2, "/uav0/tracks", lambda m: None, qos.DATA_QOS)
    try:
        wait_for_matches({"/uav0/tracks": (pub, 1)}, timeout_s=30.0, ok=ours.ok)  # the count: the viewer will do
        with pytest.raises(discovery.PeersNotMatchedError, match="no subscriber from node.s. run_all_eval"):
            discovery.wait_for_peers(tracker, {"/uav0/tracks": (pub, ("run_all_eval",))}, timeout_s=0.5)
        evaluation = Node("run_all_eval", context=theirs)
        evaluation.create_subscription(PointCloud2, "/uav0/tracks", lambda m: None, qos.DATA_QOS)
        discovery.wait_for_peers(tracker, {"/uav0/tracks": (pub, ("run_all_eval",))}, timeout_s=30.0)
        assert pub.get_subscription_count() == 2
        evaluation.destroy_node()
    finally:
        tracker.destroy_node()
        viewer.destroy_node()


def test_peer_specs_round_trip_and_follow_the_table() -> None:
    from uav_msgs_py import discovery

    roles = graph.run_roles(planner=True, external_planner=False, recorder=True, eval_truth=False)
    peers, counts = graph.wait_peers(roles), graph.wait_counts(roles)
    assert {r: {t: len(n) for t, n in p.items()} for r, p in peers.items()} == counts
    assert peers["tracker"]["/uav0/tracks"] == ("gimbal_manager", "path_planner", "run_all_eval", "recorder")
    spec = discovery.format_peer_spec(peers["world"])
    assert discovery.parse_peer_spec(spec) == peers["world"]
    assert discovery.parse_peer_spec("/a=2,/b=x+y") == {"/a": 2, "/b": ("x", "y")}
    with pytest.raises(ValueError, match="not a node name"):
        discovery.parse_peer_spec("/a=x+")


def test_the_graph_nodes_of_another_run_are_found(two_contexts: tuple[Any, Any]) -> None:
    from rclpy.node import Node

    from uav_msgs_py import discovery

    ours, theirs = two_contexts
    me = Node("run_all_eval", context=ours)
    viewer = Node("viewer", context=theirs)
    try:
        names = ["world", "tracker", "run_all_eval"]
        assert discovery.wait_for_foreign_nodes(me, names, 0.5) == []  # a viewer is no graph
        world = Node("world", context=theirs)
        other_eval = Node("run_all_eval", context=theirs)
        assert discovery.wait_for_foreign_nodes(me, ["world"], 30.0) == ["world"]
        assert discovery.wait_for_foreign_nodes(me, ["run_all_eval"], 30.0) == ["run_all_eval"]
        world.destroy_node()
        other_eval.destroy_node()
    finally:
        me.destroy_node()
        viewer.destroy_node()


# ==== run_all end to end ======================================================================


def _env(domain: int | None = None, extra_path: Path | None = None) -> dict[str, str]:
    env = graph_tests._env(domain)
    if extra_path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(extra_path), env["PYTHONPATH"]])
    return env


class _RunAll(graph_tests._Proc):
    """``python -m bringup.run_all`` in its own session (test_graph's process helper)."""

    def __init__(self, *args: str, domain: int | None = None) -> None:
        pick = [] if domain is None else ["--domain-id", str(domain)]  # None: run_all allocates one
        super().__init__([sys.executable, "-m", "bringup.run_all", *pick, *args], _env())

    def child(self, module: str) -> psutil.Process:
        found = [c for c in psutil.Process(self.proc.pid).children() if module in " ".join(c.cmdline())]
        assert len(found) == 1, module
        return found[0]


def test_the_free_domain_used_longest_ago_is_taken_so_a_released_one_rests(tmp_path: Path) -> None:
    """A domain just given back may still carry its last graph's participants: every id of the
    range is used once before any is used again, and then the one given back first."""
    order = []
    for _ in range(4):
        lease = domains.allocate(10, 13, directory=tmp_path)
        order.append(lease.domain_id)
        lease.release()
    assert sorted(order) == [10, 11, 12, 13]
    again = domains.allocate(10, 13, directory=tmp_path)
    assert again.domain_id == order[0]
    again.release()
    then = domains.allocate(10, 13, directory=tmp_path)
    assert then.domain_id == order[1]
    then.release()


@pytest.fixture
def runs() -> Iterator[list[_RunAll]]:
    started: list[_RunAll] = []
    try:
        yield started
    finally:
        for r in started:
            r.kill()


def test_a_second_graph_on_the_domain_is_refused_in_one_line(runs: list[_RunAll],
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """A world (a node named ``world`` publishing ``/clock``) already on the domain: run_all
    starts nothing and says so."""
    import rclpy
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # as run_all's

    d = _domain()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=d)
    world = Node("world", context=ctx)
    world.create_publisher(Clock, "/clock", 1)
    try:
        r = _RunAll("--duration", "1", domain=d)
        runs.append(r)
        assert r.wait(120.0) == 1
    finally:
        world.destroy_node()
        rclpy.try_shutdown(context=ctx)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert f"ROS_DOMAIN_ID={d} already has a graph on it (" in lines[0]
    assert "publisher on /clock" in lines[0] or "world" in lines[0]


def test_sigterm_exits_143_and_more_signals_during_clean_up_do_not_abort(runs: list[_RunAll],
                                                                        tmp_path: Path) -> None:
    from uav_geoloc_sim import bag

    out = tmp_path / "bag"
    r = _RunAll("--duration", "600", "--record", str(out), "--stall-timeout", "600")
    runs.append(r)
    assert r.wait_for("graph matched, stepping", 120.0), r.stderr
    r.proc.send_signal(signal.SIGTERM)
    for _ in range(5):  # Ctrl-C again and again while the children stop and the bag closes
        time.sleep(0.05)
        if r.proc.poll() is None:
            r.proc.send_signal(signal.SIGINT)
    assert r.wait(120.0) == 143, r.stderr
    assert "Fatal Python error" not in r.stderr and "Traceback" not in r.stderr
    assert "interrupted (SIGTERM)" in r.stderr
    assert bag.is_closed(out)


def test_a_paused_recorder_is_a_reported_loss_not_a_silent_one(runs: list[_RunAll], tmp_path: Path) -> None:
    """The recorder SIGSTOPped while a real-time world runs (it waits for nobody): the bag lacks
    frames; run_all says which topics lack how many and exits 1 (it exited 0 with a partial bag
    before).  In lockstep the world waits for the recorder instead (test_flow.py)."""
    out, summary = tmp_path / "bag", tmp_path / "summary.json"
    r = _RunAll("--duration", "10", "--mode", "realtime", "--record", str(out), "--summary-json", str(summary))
    runs.append(r)
    assert r.wait_for("started world", 120.0), r.stderr
    recorder = r.child("bringup.recorder")
    world = r.child("uav_geoloc_sim.world_node")
    assert r.wait_for("graph matched, stepping", 120.0), r.stderr
    recorder.suspend()
    try:
        world.wait(timeout=300.0)  # all 100 frames published while the recorder sleeps
    finally:
        recorder.resume()
    assert r.wait(120.0) == 1, r.stderr
    assert f"the bag {out} is incomplete:" in r.stderr and " of 100" in r.stderr
    assert json.loads(summary.read_text())["frames"] == 100  # the run itself is complete and scored


def test_a_stall_names_the_node_that_stopped_answering(runs: list[_RunAll]) -> None:
    r = _RunAll("--duration", "600", "--stall-timeout", "5")
    runs.append(r)
    assert r.wait_for("started world", 120.0), r.stderr
    planner = r.child("uav_planner.path_planner_node")
    assert r.wait_for("graph matched, stepping", 120.0), r.stderr
    planner.suspend()
    assert r.wait(120.0) == 1, r.stderr
    assert "stall at frame" in r.stderr and "stopped answering: node 'path_planner' (/uav0/goal)" in r.stderr


@pytest.mark.skipif(not __import__("bringup.launch", fromlist=["x"]).waits_by_name(),
                    reason="the nodes wait for counts until uav_msgs_py.node_support waits by name (WAIT_BY_NAME)")
def test_a_viewer_on_the_domain_neither_stalls_nor_starts_the_run_early(runs: list[_RunAll], tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """Passive subscribers on the world's and the UAV's topics before run_all starts: every frame
    reaches the evaluation."""
    import rclpy

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from rclpy.node import Node

    from uav_msgs_py import qos

    d = _domain()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=d)
    viewer = Node("viewer", context=ctx)
    for name, msgtype, _ in graph.graph_topics("uav0"):
        viewer.create_subscription(supervisor_message_class(msgtype), name, lambda m: None,
                                   qos.qos_for_topic(name))
    summary = tmp_path / "summary.json"
    try:
        r = _RunAll("--duration", "5", "--summary-json", str(summary), domain=d)
        runs.append(r)
        assert r.wait(180.0) == 0, r.stderr
    finally:
        viewer.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert json.loads(summary.read_text())["frames"] == 50


def supervisor_message_class(msgtype: str) -> Any:
    from bringup.recorder import message_class

    return message_class(msgtype)
