"""bringup.evaluation: run_all's in-process scorer fed by a publisher on a private Context."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from ros_support import leased_context  # noqa: E402

from bringup.evaluation import Evaluation  # noqa: E402
from uav_geoloc_sim.scenario import load_scenario  # noqa: E402
from uav_msgs_py import qos, topics  # noqa: E402
from uav_msgs_py.geometry.states import Detections, TargetTruth, TrackArrays  # noqa: E402
from uav_msgs_py.wire.writers import detections_to_msg, targets_to_msg, tracks_to_msg  # noqa: E402

N_TARGETS = 5  # the paper scenario's targets (the evaluation knows them from the scenario)


@pytest.fixture
def context(monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with leased_context() as ctx:  # leased: no other test's or run_all's graph on it
        yield ctx


def _frame(k: int, rng: np.random.Generator) -> tuple[TargetTruth, TrackArrays, Detections]:
    t = 0.1 * k
    ids = np.arange(N_TARGETS, dtype=np.int64)
    p_true = rng.normal(size=(N_TARGETS, 2)) * 100.0
    x = np.zeros((N_TARGETS, 5))
    x[:, :2] = p_true + [3.0, -4.0]  # 5 m off for every target
    truth = TargetTruth(t, ids, p_true, np.zeros((N_TARGETS, 2)))
    tracks = TrackArrays(t, ids, x, np.tile(np.eye(5), (N_TARGETS, 1, 1)), np.full(N_TARGETS, t))
    det = Detections(t, ids[k % N_TARGETS :][:1], np.zeros((1, 2)))
    return truth, tracks, det


def test_every_published_frame_is_scored_and_dumped(context: Any, tmp_path: Path) -> None:
    from nav_msgs.msg import Odometry  # noqa: F401 - message types load before the node
    from sensor_msgs.msg import PointCloud2

    s = load_scenario("paper").with_duration(0.5)
    ev = Evaluation(s, "uav0", context, record=False)
    pub_node = rclpy.create_node("feeder", context=context)
    pubs = {name: pub_node.create_publisher(PointCloud2, name, qos.DATA_QOS)
            for name in (topics.WORLD_TARGETS_TOPIC, topics.tracks_topic("uav0"), topics.detections_topic("uav0"))}
    try:
        for _ in range(200):  # bounded: until the evaluation's subscriptions are matched
            if all(p.get_subscription_count() >= 1 for p in pubs.values()):
                break
            ev.executor.spin_once(timeout_sec=0.05)
        assert all(p.get_subscription_count() >= 1 for p in pubs.values())
        rng = np.random.default_rng(3)
        n_frames = 4
        for k in range(n_frames):
            truth, tracks, det = _frame(k, rng)
            pubs[topics.WORLD_TARGETS_TOPIC].publish(targets_to_msg(truth))
            pubs[topics.tracks_topic("uav0")].publish(tracks_to_msg(tracks))
            pubs[topics.detections_topic("uav0")].publish(
                detections_to_msg(det, frame_id=topics.camera_optical_frame("uav0"), cx_px=ev.cx, cy_px=ev.cy))
        for _ in range(400):  # bounded spinning, no sleeps
            if ev.frames == n_frames:
                break
            ev.executor.spin_once(timeout_sec=0.05)
        assert ev.frames == n_frames
        assert list(ev.builder.record().ids) == list(range(N_TARGETS))
        result = ev.result(1, 0, "baseline")
        assert result.frames == n_frames
        ev.dump(tmp_path / "eval.npz")
        assert np.load(tmp_path / "eval.npz")["ids"].tolist() == list(range(N_TARGETS))
    finally:
        pub_node.destroy_node()
        ev.close()
