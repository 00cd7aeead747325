"""Bags: writing (uav_geoloc_sim.bag.BagWriter, bringup.recorder) and reading back without ROS.

The analysis tests need no rclpy.init: messages are built with uav_msgs_py.wire.writers and
serialised with rclpy.serialization (the CDR bytes a raw subscription delivers), then written
with rosbags' Writer.  The recorder tests start ``python -m bringup.recorder`` in its own
ROS_DOMAIN_ID and publish to it from a private rclpy Context; every wait is bounded and every
child is killed in teardown.
"""

from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from uav_geoloc_sim import bag as bagmod
from uav_geoloc_sim.bag import BagError, BagWriter, TopicSpec
from uav_geoloc_sim.pipeline import History, run_pipeline
from uav_geoloc_sim.scenario import load_scenario
from uav_msgs_py import topics
from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth, TrackArrays
from uav_msgs_py.graph import TOPICS, graph_topics
from uav_msgs_py.wire.layouts import principal_point_px
from uav_msgs_py.wire.values import time_s_to_ns
from uav_msgs_py.wire.writers import (
    camera_info_to_msg,
    clock_to_msg,
    detections_to_msg,
    gimbal_to_msg,
    header,
    nav_to_msg,
    point_to_msg,
    targets_to_msg,
    tracks_to_msg,
)

ROOT = Path(__file__).resolve().parents[1]
UAV = "uav0"
DURATION_S = 5.0


# ==== a bag from an in-process run ============================================================


@pytest.fixture(scope="module")
def history() -> History:
    res = run_pipeline(load_scenario("paper"), seed=3, duration_s=DURATION_S, record=True)
    assert res.history is not None
    return res.history


def _types() -> dict[str, str]:
    return {name: msgtype for name, msgtype, _ in graph_topics(UAV)}


def history_messages(h: History, uav: str = UAV) -> list[tuple[str, int, bytes]]:
    """The messages the graph would publish for a recorded history: ``(topic, stamp_ns, cdr)``."""
    out = []
    cx, cy = principal_point_px(640, 640)
    n = h.ids.shape[0]
    for k, t in enumerate(h.t_s.tolist()):
        t_ns = time_s_to_ns(t)
        P = np.zeros((n, 5, 5))
        P[:, range(5), range(5)] = h.P_diag[k]
        msgs = {
            topics.CLOCK_TOPIC: clock_to_msg(t),
            topics.WORLD_TARGETS_TOPIC: targets_to_msg(
                TargetTruth(t, h.ids, h.p_true_ne_m[k], np.zeros((n, 2)))),
            topics.tracks_topic(uav): tracks_to_msg(
                TrackArrays(t, h.ids, h.x_est[k], P, np.full(n, -np.inf))),
            topics.truth_topic(uav): nav_to_msg(
                NavState(t, h.uav_ned_m[k], np.zeros(3), 0.0, 0.0, 0.0),
                child_frame_id=topics.base_link_frame(uav)),
            topics.detections_topic(uav): detections_to_msg(
                Detections(t, h.ids[h.detected[k]], np.zeros((int(h.detected[k].sum()), 2))),
                frame_id=topics.camera_optical_frame(uav), cx_px=cx, cy_px=cy),
            topics.gimbal_joint_states_topic(uav): gimbal_to_msg(GimbalState(t, 0.0, -1.0, True)),
            topics.point_of_interest_topic(uav): point_to_msg(h.poi_ned_m[k], t),
            topics.goal_topic(uav): point_to_msg(h.goal_ned_m[k], t),
        }
        out += [(topic, t_ns, serialize_message(m)) for topic, m in msgs.items()]
    return out


def write_with_rosbags(path: Path, messages: list[tuple[str, int, bytes]]) -> None:
    """A bag written with rosbags' Writer directly (version 9, MCAP, Jazzy typestore)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = _types()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.set_custom_data("planner", "baseline")
        w.set_custom_data("scenario", "paper")
        w.set_custom_data("seed", "3")
        conns = {}
        for topic, t_ns, data in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, types[topic], typestore=store)
            w.write(conns[topic], t_ns, data)


@pytest.fixture(scope="module")
def recorded(history: History, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    msgs = history_messages(history)
    path = tmp_path_factory.mktemp("bags") / "run"
    write_with_rosbags(path, msgs)
    return path, msgs


def _assert_equals_history(run: bagmod.BagRun, h: History) -> None:
    np.testing.assert_array_equal(run.stamps_ns, [time_s_to_ns(t) for t in h.t_s])
    np.testing.assert_allclose(run.t_s, h.t_s, rtol=0, atol=1e-12)  # ns / 1e9 vs k * dt: last bit
    np.testing.assert_array_equal(run.ids, h.ids)
    for name in ("x_est", "P_diag", "p_true_ne_m", "detected", "uav_ned_m", "poi_ned_m", "goal_ned_m"):
        np.testing.assert_array_equal(getattr(run, name), getattr(h, name), err_msg=name)


def test_read_run_equals_history_exactly(recorded: tuple[Path, list], history: History) -> None:
    path, msgs = recorded
    run = bagmod.read_run(path, UAV)
    assert run.frames == history.t_s.shape[0]
    _assert_equals_history(run, history)
    assert run.usable.all()
    assert run.unmatched[topics.tracks_topic(UAV)] == 0
    assert run.metadata["planner"] == "baseline"
    np.testing.assert_allclose(run.frame_period_s, 0.1, rtol=1e-12)
    assert np.isneginf(run.last_seen_s).all()


def test_history_view_is_a_pipeline_history(recorded: tuple[Path, list], history: History) -> None:
    h2 = bagmod.read_run(recorded[0], UAV).history()
    assert isinstance(h2, History)
    np.testing.assert_array_equal(h2.x_est, history.x_est)


def test_bag_readable_by_anyreader_and_mcap(recorded: tuple[Path, list]) -> None:
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    path, msgs = recorded
    expected: dict[str, list[tuple[int, bytes]]] = {}
    for topic, t_ns, data in msgs:
        expected.setdefault(topic, []).append((t_ns, data))
    with AnyReader([path]) as reader:  # no default typestore: the msgdefs in the bag suffice
        got: dict[str, list[tuple[int, bytes]]] = {}
        for conn, t_ns, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t_ns, bytes(raw)))
            # serialize_message may append bytes rosbags' strict check refuses: see bag.deserialize
            bagmod.deserialize(raw, conn.msgtype)
    assert got == expected
    files = list(path.glob("*.mcap"))
    assert len(files) == 1
    with files[0].open("rb") as fh:
        r = make_reader(fh)
        summary = r.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == len(msgs)
        per_topic: dict[str, int] = {}
        for schema, channel, _message in r.iter_messages():
            assert schema is not None and schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            assert schema.name == _types()[channel.topic]
            per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
    assert per_topic == {t: len(v) for t, v in expected.items()}


def test_type_hashes_match_the_ros_wheels(recorded: tuple[Path, list]) -> None:
    """rosbags' Jazzy hashes equal the type description hashes the ROS wheels install."""
    import yaml

    meta = yaml.safe_load((recorded[0] / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    share = Path(sys.prefix) / "share"
    checked = 0
    for entry in meta["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        pkg, _, name = tm["type"].split("/")
        desc = share / pkg / "msg" / f"{name}.json"
        if not desc.is_file():
            continue
        want = json.loads(desc.read_text())["type_hashes"][0]["hash_string"]
        assert tm["type_description_hash"] == want, tm["type"]
        checked += 1
    assert checked >= 5


def test_analyze_writes_table_and_figures(recorded: tuple[Path, list], history: History,
                                          tmp_path: Path) -> None:
    from uav_geoloc_sim import analyze, report

    out = tmp_path / "analysis"
    assert analyze.main([str(recorded[0]), "--out", str(out)]) == 0
    table = (out / "table.md").read_text()
    assert "Table 1" in table and "Per target (this run)" in table and "`baseline`" in table
    for f in ("fig_errors.png", "fig_trajectories.png", *(f"fig_errors_target_{i}.png" for i in history.ids)):
        assert (out / f).stat().st_size > 1000, f
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = report.read_results_csv(out / "results.csv")
    want = report.target_rows_from_arrays("baseline", 0, 3, history.ids, history.x_est[:, :, :2],
                                          history.p_true_ne_m, history.detected, 0.1)
    assert [r["target_id"] for r in rows] == [int(i) for i in history.ids]
    for got, exp in zip(rows, want):
        for key in ("mean_abs_error_north_m", "mean_abs_error_east_m", "rmse_m", "held_20m_fraction",
                    "longest_unseen_s"):
            assert got[key] == pytest.approx(exp[key], rel=1e-12, abs=1e-12), key
        assert got["frames_detected"] == exp["frames_detected"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames_scored"] == history.t_s.shape[0]
    npz = np.load(out / "frames.npz")
    np.testing.assert_array_equal(npz["x_est"], history.x_est)


def test_a_bag_is_scored_to_the_pipelines_bits(recorded: tuple[Path, list], history: History) -> None:
    """Scoring a bag is the pipeline's scorer on the same record type: identical rows, every bit."""
    from uav_geoloc_sim import scoring

    rec = bagmod.read_run(recorded[0], UAV).record
    assert rec.scored.all() and rec.dropped_detections == 0
    assert scoring.result_rows(rec, "baseline", 0, 3) == scoring.result_rows(history, "baseline", 0, 3)


def test_analysis_imports_no_ros(recorded: tuple[Path, list], tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "from uav_geoloc_sim import analyze\n"
        f"assert analyze.main([{str(recorded[0])!r}, '--out', {str(tmp_path / 'a')!r}]) == 0\n"
        "ros = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'sensor_msgs', 'nav_msgs',\n"
        "       'geometry_msgs', 'rosgraph_msgs', 'visualization_msgs', 'uav_msgs_py.wire.writers',\n"
        "       'uav_msgs_py.qos')\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ros or m in ros)\n"
        "assert not bad, bad\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr


def test_analyze_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from uav_geoloc_sim import analyze

    assert analyze.main([str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "no bag at" in capsys.readouterr().err
    empty = tmp_path / "empty"
    with BagWriter(empty, [TopicSpec(topics.tracks_topic(UAV), "sensor_msgs/msg/PointCloud2")]):
        pass
    assert analyze.main([str(empty), "--out", str(tmp_path / "o")]) == 2
    assert "no frame has both" in capsys.readouterr().err


@pytest.mark.parametrize("damage", ["corrupt metadata.yaml", "cut .mcap"])
def test_analyze_salvages_a_damaged_bag_and_says_so(recorded: tuple[Path, list], history: History, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str], damage: str) -> None:
    """A corrupt metadata.yaml or an .mcap cut short ended in a traceback; now the readable
    messages are scored and one line says what happened."""
    from uav_geoloc_sim import analyze

    path, msgs = recorded
    bag = tmp_path / "bag"
    if damage == "corrupt metadata.yaml":
        shutil.copytree(path, bag)
        (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    else:  # closed by its writer, then cut a little after the first half's chunk
        w = BagWriter(bag, [TopicSpec(name, msgtype) for name, msgtype, _ in graph_topics(UAV)])
        half = len(msgs) // 2
        for i, (topic, t_ns, data) in enumerate(msgs):
            if i == half:
                w.checkpoint()
                cut = w.mcap_path.stat().st_size + 100
            w.write(topic, data, t_ns)
        w.close()
        w.mcap_path.write_bytes(w.mcap_path.read_bytes()[:cut])
    assert bagmod.salvage_reason(bag) is not None
    assert bagmod.custom_data(bag) == {} or damage == "cut .mcap"
    assert analyze.main([str(bag), "--out", str(tmp_path / "o"), "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert "AnyReader cannot open it" in err and "salvaged" in err and "Traceback" not in err
    run = bagmod.read_run(bag, UAV)
    assert run.salvaged and 0 < run.frames <= history.t_s.shape[0]
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["salvaged"] == run.salvaged
    if damage == "corrupt metadata.yaml":  # every message survives in the .mcap
        _assert_equals_history(run, history)


# ==== BagWriter and stamps ====================================================================


def _marker_array(stamps: list[float]) -> object:
    from visualization_msgs.msg import Marker, MarkerArray

    return MarkerArray(markers=[Marker(header=header(t, "map")) for t in stamps])


def test_read_run_refuses_a_gimbal_message_with_mixed_usable_flags(tmp_path: Path) -> None:
    """One rule for a malformed message, in a bag as on a topic: mixed flags raise, naming effort."""
    from sensor_msgs.msg import JointState

    t = 0.1
    bad = JointState(header=header(t, ""), name=list(topics.GIMBAL_JOINTS), position=[0.0, 0.0],
                     effort=[1.0, 0.0])
    msgs = [(topics.WORLD_TARGETS_TOPIC, targets_to_msg(TargetTruth(t, np.arange(1), np.ones((1, 2)),
                                                                           np.zeros((1, 2))))),
            (topics.tracks_topic(UAV), tracks_to_msg(TrackArrays(t, np.arange(1), np.ones((1, 5)),
                                                                    np.eye(5)[None], np.full(1, -np.inf)))),
            (topics.gimbal_joint_states_topic(UAV), bad)]
    path = tmp_path / "bag"
    write_with_rosbags(path, [(topic, time_s_to_ns(t), serialize_message(m)) for topic, m in msgs])
    with pytest.raises(MalformedMessageError, match="effort"):
        bagmod.read_run(path, UAV)


def test_bag_writer_logs_at_the_carried_stamp(recorded: tuple[Path, list], history: History,
                                              tmp_path: Path) -> None:
    path, msgs = recorded
    specs = [TopicSpec(name, msgtype) for name, msgtype, _ in graph_topics(UAV)]
    with BagWriter(tmp_path / "b", specs, custom_data={"planner": "baseline"}) as w:
        for topic, t_ns, data in msgs:
            assert w.write(topic, data, receive_time_ns=123) == t_ns
        w.write(topics.markers_topic(UAV), serialize_message(_marker_array([])), receive_time_ns=777)
    got = list(bagmod.iter_raw(tmp_path / "b"))
    assert sorted((t, ts, d) for t, _, ts, d in got if t != topics.markers_topic(UAV)) == sorted(msgs)
    assert [ts for t, _, ts, _ in got if t == topics.markers_topic(UAV)] == [777]
    counts = bagmod.topic_counts(tmp_path / "b")
    assert counts[topics.CLOCK_TOPIC] == history.t_s.shape[0]
    assert counts[graph_topics(UAV)[2][0]] == 0  # /world/cues: listed, empty
    _assert_equals_history(bagmod.read_run(tmp_path / "b", UAV), history)


def test_bag_writer_refuses_to_overwrite(tmp_path: Path) -> None:
    spec = [TopicSpec("/a", "rosgraph_msgs/msg/Clock")]
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(BagError, match="not an empty directory"):
        BagWriter(tmp_path / "full", spec)
    (tmp_path / "empty").mkdir()
    BagWriter(tmp_path / "empty", spec).close()
    assert bagmod.is_closed(tmp_path / "empty")
    with pytest.raises(BagError, match="not in the ROS2_JAZZY typestore"):
        BagWriter(tmp_path / "c", [TopicSpec("/a", "nope_msgs/msg/Nope")])
    with pytest.raises(BagError, match="listed twice"):
        BagWriter(tmp_path / "d", spec + spec)


def test_checkpoint_makes_a_killed_bag_salvageable(recorded: tuple[Path, list], tmp_path: Path) -> None:
    """A writer that dies after a checkpoint leaves the messages up to it readable."""
    _, msgs = recorded
    specs = [TopicSpec(name, msgtype) for name, msgtype, _ in graph_topics(UAV)]
    w = BagWriter(tmp_path / "live", specs)
    half = len(msgs) // 2
    for topic, _t_ns, data in msgs[:half]:
        w.write(topic, data, 0)
    w.checkpoint()
    for topic, _t_ns, data in msgs[half:]:
        w.write(topic, data, 0)  # pending in memory: lost with the process
    dead = tmp_path / "dead"
    dead.mkdir()
    blob = w.mcap_path.read_bytes()
    (dead / "dead.mcap").write_bytes(blob + b"\x05\x40\x00")  # plus a torn record
    w.close()
    assert not bagmod.is_closed(dead)
    got = [(t, ts, d) for t, _, ts, d in bagmod.iter_raw(dead)]
    assert sorted(got) == sorted(msgs[:half])


# ==== the recorder process ====================================================================


_leases: list = []


def _domain_id() -> int:
    """A domain id no other test process of this machine holds (a lock file, :mod:`bringup.domains`)."""
    from bringup import domains

    lease = domains.allocate(100, domains.MAX_DOMAIN_ID)
    _leases.append(lease)
    return lease.domain_id


class RecorderProcess:
    """``python -m bringup.recorder`` in a child process, its stdout read by a thread."""

    def __init__(self, out: Path, domain_id: int, *extra: str) -> None:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                   PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
        self.proc = subprocess.Popen([sys.executable, "-m", "bringup.recorder", "--out", str(out), *extra],
                                     cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.stdout: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.stdout.append(line.rstrip("\n"))
            self.lines.put(line.rstrip("\n"))

    def wait_line(self, prefix: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                if self.proc.poll() is not None:
                    self._reader.join(timeout=10.0)  # the process is gone: its last lines are read
                    if self.lines.empty():
                        break
                continue
            if line.startswith(prefix):
                return line
        err = self.proc.stderr.read() if self.proc.poll() is not None and self.proc.stderr else ""
        raise AssertionError(f"no line {prefix!r} from the recorder within {timeout_s} s; "
                             f"stdout {self.stdout}, stderr {err}")

    def stop(self, sig: int, timeout_s: float = 30.0) -> int:
        self.proc.send_signal(sig)
        return self.proc.wait(timeout=timeout_s)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream is not None:
                stream.close()


@pytest.fixture
def ros_node() -> Iterator:
    """A private Context with one node, a factory for its domain id, and its executor."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    for _ in range(5):  # a domain that a process outside the locks uses is skipped
        domain_id = _domain_id()
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain_id)
        node = rclpy.create_node("bag_test_publisher", context=ctx)
        if not _others_on_domain(node):
            break
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    else:
        raise AssertionError("every allocated domain had other nodes on it")
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        yield node, executor, domain_id
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def _others_on_domain(node, settle_s: float = 0.5) -> bool:
    """Whether any other node shows up on the node's domain within ``settle_s``."""
    deadline = time.monotonic() + settle_s
    while time.monotonic() < deadline:
        if len(node.get_node_names_and_namespaces()) > 1:
            return True
        time.sleep(0.02)
    return False


@pytest.fixture
def recorders() -> Iterator[list[RecorderProcess]]:
    procs: list[RecorderProcess] = []
    yield procs
    for p in procs:
        p.kill()


def _wait_matched(executor, pubs, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() >= 1 for p in pubs):
            return
        executor.spin_once(timeout_sec=0.05)
    raise AssertionError(f"recorder did not match {[p.topic_name for p in pubs if p.get_subscription_count() < 1]}")


def _publish_and_ack(pubs_msgs, timeout_s: float = 10.0) -> None:
    from rclpy.duration import Duration

    for pub, msgs in pubs_msgs:
        for m in msgs:
            pub.publish(m)
    for pub, _ in pubs_msgs:
        assert pub.wait_for_all_acked(Duration(seconds=timeout_s)), pub.topic_name


def _test_tracks(k: int) -> object:
    rng = np.random.default_rng(k)
    A = rng.normal(size=(3, 5, 5))
    return tracks_to_msg(TrackArrays(0.1 * k, np.arange(3), rng.normal(size=(3, 5)) * 100,
                                        A @ A.transpose(0, 2, 1) + np.eye(5), np.full(3, -np.inf)))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_recorder_records_and_closes_on_signal(sig: int, ros_node, recorders, tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo, PointCloud2
    from visualization_msgs.msg import MarkerArray

    from uav_msgs_py.graph import topic_qos

    node, executor, domain_id = ros_node
    pub = {t: node.create_publisher(cls, t, topic_qos(t)) for t, cls in (
        (topics.CLOCK_TOPIC, Clock), (topics.tracks_topic(UAV), PointCloud2),
        (topics.camera_info_topic(UAV), CameraInfo), (topics.markers_topic(UAV), MarkerArray))}
    # latched before the recorder exists: transient local must still deliver it
    info = camera_info_to_msg(width_px=640, height_px=640, focal_px=1194.0,
                                 frame_id=topics.camera_optical_frame(UAV))
    pub[topics.camera_info_topic(UAV)].publish(info)

    out = tmp_path / "rec"
    rec = RecorderProcess(out, domain_id)
    recorders.append(rec)
    rec.wait_line("recorder ready", timeout_s=30)
    _wait_matched(executor, list(pub.values()))
    tracks = [_test_tracks(k) for k in range(10)]
    clocks = [clock_to_msg(0.1 * k) for k in range(10)]
    markers = [_marker_array([]), _marker_array([0.5])]
    _publish_and_ack([(pub[topics.tracks_topic(UAV)], tracks), (pub[topics.markers_topic(UAV)], markers)])
    # the /clock writer keeps 50 ticks (qos.CLOCK_QOS), so ten in flight all reach the reliable
    # recorder: one wait for their acknowledgements (it takes up to the heartbeat period, 3 s)
    _publish_and_ack([(pub[topics.CLOCK_TOPIC], clocks)])
    # the camera_info sample reaches the recorder on matching: wait until it is acknowledged too
    from rclpy.duration import Duration

    assert pub[topics.camera_info_topic(UAV)].wait_for_all_acked(Duration(seconds=10))

    assert rec.stop(sig) == 0
    summary = rec.wait_line("recorder closed", timeout_s=5)
    assert "23 messages" in summary, summary
    assert bagmod.is_closed(out)
    counts = bagmod.topic_counts(out)
    assert counts[topics.tracks_topic(UAV)] == 10
    assert counts[topics.CLOCK_TOPIC] == 10
    assert counts[topics.camera_info_topic(UAV)] == 1
    assert counts[topics.markers_topic(UAV)] == 2
    assert counts[topics.WORLD_TARGETS_TOPIC] == 0
    # compare messages, not bytes: serialize_message leaves its padding bytes uninitialised
    got: dict[str, list] = {}
    classes = {topics.tracks_topic(UAV): PointCloud2, topics.CLOCK_TOPIC: Clock,
               topics.camera_info_topic(UAV): CameraInfo, topics.markers_topic(UAV): MarkerArray}
    for topic, _, t_ns, data in bagmod.iter_raw(out):
        got.setdefault(topic, []).append((t_ns, deserialize_message(data, classes[topic])))
    assert got[topics.tracks_topic(UAV)] == [(time_s_to_ns(0.1 * k), m) for k, m in enumerate(tracks)]
    assert got[topics.CLOCK_TOPIC] == [(time_s_to_ns(0.1 * k), m) for k, m in enumerate(clocks)]
    assert got[topics.camera_info_topic(UAV)] == [(0, info)]
    # the unstamped (empty) array is logged at the recorder's sim clock when it handles it, which
    # may be after some ticks (it then sorts after the stamped one); the stamped one at its stamp
    by_size = {len(m.markers): (t_ns, m) for t_ns, m in got[topics.markers_topic(UAV)]}
    assert {k: m for k, (_, m) in by_size.items()} == {0: markers[0], 1: markers[1]}
    assert by_size[1][0] == 500_000_000
    # bytes from a raw subscription are exact: rosbags' strict reader decodes every one
    from rosbags.highlevel import AnyReader

    with AnyReader([out]) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
    # the same bag through the mcap package's reader
    from mcap.reader import make_reader

    with (out / "rec.mcap").open("rb") as fh:
        assert sum(1 for _ in make_reader(fh).iter_messages()) == 23


def test_recorder_sigkill_leaves_checkpointed_messages(ros_node, recorders, tmp_path: Path) -> None:
    from sensor_msgs.msg import PointCloud2

    from uav_msgs_py.graph import topic_qos

    node, executor, domain_id = ros_node
    t = topics.tracks_topic(UAV)
    pub = node.create_publisher(PointCloud2, t, topic_qos(t))
    out = tmp_path / "killed"
    rec = RecorderProcess(out, domain_id, "--topics", t, "--checkpoint-s", "0.2")
    recorders.append(rec)
    rec.wait_line("recorder ready", timeout_s=30)
    _wait_matched(executor, [pub])
    tracks = [_test_tracks(k) for k in range(10)]
    _publish_and_ack([(pub, tracks)])
    deadline = time.monotonic() + 15.0
    n = 0
    while time.monotonic() < deadline:
        time.sleep(0.2)
        n = sum(1 for _ in bagmod.iter_raw(out))
        if n == 10:
            break
    assert n == 10, f"only {n} of 10 messages on disk after checkpoints"
    rec.proc.kill()
    rec.proc.wait(timeout=10)
    assert not bagmod.is_closed(out)
    got = [deserialize_message(d, PointCloud2) for _, _, _, d in bagmod.iter_raw(out)]
    assert got == tracks
    run_dir = tmp_path / "copy"
    shutil.copytree(out, run_dir)
    assert bagmod.topic_counts(run_dir) == {t: 10}


def test_recorder_rejects_bad_options(tmp_path: Path) -> None:
    from bringup import recorder

    with pytest.raises(ValueError, match="unknown topic"):
        recorder.select_topics([UAV], ["/nope"])
    assert [e[0] for e in recorder.select_topics([UAV], [topics.tracks_topic(UAV)])] == [
        topics.tracks_topic(UAV)]
    both = recorder.select_topics(["uav0", "uav1"], None)
    n_global = sum(1 for t in TOPICS if not t.per_uav)  # five, and two acknowledgements
    assert len(both) == len({e[0] for e in both}) == n_global + 2 * (len(topics.UAV_TOPICS) + len(topics.TEAM_TOPICS))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("")
    assert recorder.main(["--out", str(tmp_path / "full")]) == 2
    assert recorder.main(["--out", str(tmp_path / "x"), "--topics", "/nope"]) == 2


def test_graph_topics_cover_the_contract() -> None:
    entries = graph_topics(UAV)
    names = [e[0] for e in entries]
    assert names[:5] == [topics.CLOCK_TOPIC, topics.WORLD_TARGETS_TOPIC, "/world/cues", topics.TF_TOPIC,
                         topics.TF_STATIC_TOPIC]
    acks = ["/ack/evaluation", "/ack/recorder"]  # flow control (uav_msgs_py.graph.ACK_KEYS)
    assert names[5:7] == acks
    assert set(names[7:]) == {topics.uav_topic(r, UAV) for r in topics.UAV_TOPICS}
    from rclpy.qos import DurabilityPolicy

    latched = {e[0] for e in entries if e[2].durability == DurabilityPolicy.TRANSIENT_LOCAL}
    assert latched == {"/world/cues", topics.TF_STATIC_TOPIC, topics.camera_info_topic(UAV), *acks,
                       f"/{UAV}/ack/tf"}
    store = bagmod.typestore()
    assert all(e[1] in store.fielddefs for e in entries)
