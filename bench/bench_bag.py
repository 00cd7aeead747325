"""Bag recording: recorder throughput and memory over a 10,000-frame stream of tracks + targets.

``run()`` measures, side by side on this machine:

* ``writer``: :class:`uav_geoloc_sim.bag.BagWriter` alone, in process (no DDS): messages/s of
  ``write`` for 10,000 frames x (tracks of 5 targets, targets of 5), stamps read from the CDR;
* ``recorder_burst`` and ``recorder_paced``: ``python -m bringup.recorder --topics
  /world/targets /uav0/tracks`` as a child process in its own ROS_DOMAIN_ID, fed by two
  publishers in this process (a private Context; the graph's QoS with a writer history that
  holds the whole stream, so nothing is lost on the publishing side) with the 10,000 frames
  pre-serialised: once as fast as the publisher can (``burst``: the recorder's capacity) and
  once paced at :data:`PACED_HZ` frames/s (a fast lockstep graph).  Reported: the recorder's
  own rate (messages over the span between its first and last message, from its summary
  line), messages lost (published minus recorded), and its RSS after 1,000 and after 10,000
  frames: streaming to disk keeps it flat while the recorder keeps up (``rss_growth_mb``);
  in a burst its KEEP_ALL readers hold the backlog in memory instead of dropping it;
* ``writer_vs_recorder``: bag writer rate / recorder burst rate (how little of the
  recorder's cost is the bag writer: the rest is DDS and the Python callback).

Every wait is bounded; the child is SIGTERMed (SIGKILLed after a grace period) in all cases.
"""

from __future__ import annotations

import os
import random
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

FRAMES = 10_000
N_TARGETS = 5
#: Frames per second of the paced run (the graph runs ~100-500 frames/s in lockstep).
PACED_HZ = 1000.0
RSS_AT = (1_000, FRAMES)
ROOT = Path(__file__).resolve().parents[1]


def _frame_msgs(k: int, rng: np.random.Generator) -> tuple[Any, Any]:
    from uav_msgs_py.geometry.states import TargetTruth, TrackArrays
    from uav_msgs_py.wire.writers import targets_to_msg, tracks_to_msg

    t = k * 0.1
    A = rng.normal(size=(N_TARGETS, 5, 5))
    ids = np.arange(N_TARGETS)
    tracks = TrackArrays(t, ids, rng.normal(size=(N_TARGETS, 5)) * 100.0,
                         A @ A.transpose(0, 2, 1) + np.eye(5), np.full(N_TARGETS, t))
    truth = TargetTruth(t, ids, rng.normal(size=(N_TARGETS, 2)) * 100.0, rng.normal(size=(N_TARGETS, 2)))
    return tracks_to_msg(tracks), targets_to_msg(truth)


def _bench_writer(tmp: Path) -> dict[str, Any]:
    from rclpy.serialization import serialize_message

    from uav_geoloc_sim.bag import BagWriter, TopicSpec
    from uav_msgs_py import topics

    rng = np.random.default_rng(0)
    pool = [tuple(serialize_message(m) for m in _frame_msgs(k, rng)) for k in range(100)]
    specs = [TopicSpec(topics.tracks_topic(), "sensor_msgs/msg/PointCloud2"),
             TopicSpec(topics.WORLD_TARGETS_TOPIC, "sensor_msgs/msg/PointCloud2")]
    w = BagWriter(tmp / "writer", specs)
    tr, tg = specs[0].name, specs[1].name
    t0 = time.perf_counter()
    for k in range(FRAMES):
        a, b = pool[k % len(pool)]
        w.write(tr, a, k)
        w.write(tg, b, k)
    w.close()
    dt = time.perf_counter() - t0
    return {"messages": 2 * FRAMES, "seconds": round(dt, 3), "messages_per_s": round(2 * FRAMES / dt),
            "bag_mb": round(w.mcap_path.stat().st_size / 2**20, 2)}


def _rss_mb(pid: int) -> float:
    import psutil

    return psutil.Process(pid).memory_info().rss / 2**20


def _frames_cdr(frames: int) -> list[tuple[bytes, bytes]]:
    """Every frame's (tracks, targets) as CDR bytes, stamped 0.1 s apart (built before timing)."""
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(1)
    out = []
    for k in range(frames):
        a, b = _frame_msgs(k, rng)
        out.append((serialize_message(a), serialize_message(b)))
    return out


def _bench_recorder(tmp: Path, frames_cdr: list[tuple[bytes, bytes]], rate_hz: float | None,
                    label: str) -> dict[str, Any]:
    """Stream every frame to a recorder child, as fast as possible (``rate_hz=None``) or paced."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import PointCloud2

    from uav_geoloc_sim.bag import topic_counts
    from uav_msgs_py import topics
    from uav_msgs_py.qos import DATA_QOS

    frames = len(frames_cdr)
    domain_id = random.randint(100, 232)
    out = tmp / label
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    tr, tg = topics.tracks_topic(), topics.WORLD_TARGETS_TOPIC
    proc = subprocess.Popen([sys.executable, "-m", "bringup.recorder", "--out", str(out), "--topics", tg, tr],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line.strip())
            if line.startswith("recorder ready"):
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("bench_bag_publisher", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    res: dict[str, Any] = {"frames": frames, "publish_rate_hz": rate_hz or "burst"}
    try:
        if not ready.wait(30.0):
            raise RuntimeError(f"recorder not ready within 30 s: {lines}")
        # the graph's QoS with a writer history that holds the whole stream: nothing is dropped
        # on the publishing side, so every loss is the recorder's
        qos = QoSProfile(history=DATA_QOS.history, depth=frames, reliability=DATA_QOS.reliability,
                         durability=DATA_QOS.durability)
        pubs = [node.create_publisher(PointCloud2, name, qos) for name in (tr, tg)]
        deadline = time.monotonic() + 20.0
        while not all(p.get_subscription_count() for p in pubs):
            if time.monotonic() > deadline:
                raise RuntimeError("recorder did not match the publishers within 20 s")
            ex.spin_once(timeout_sec=0.05)
        res["rss_idle_mb"] = round(_rss_mb(proc.pid), 1)
        period = 1.0 / rate_hz if rate_hz else 0.0
        t0 = time.perf_counter()
        for k, (a, b) in enumerate(frames_cdr, start=1):
            pubs[0].publish(a)
            pubs[1].publish(b)
            if period:
                lag = t0 + k * period - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
            if k in RSS_AT:
                res[f"rss_at_{k}_frames_mb"] = round(_rss_mb(proc.pid), 1)
        res["publish_s"] = round(time.perf_counter() - t0, 3)
        for p in pubs:  # one bounded wait (Fast DDS acknowledges at its heartbeat, ~3 s)
            p.wait_for_all_acked(Duration(seconds=15))
        time.sleep(0.3)
        res["rss_final_mb"] = round(_rss_mb(proc.pid), 1)
        res["rss_growth_mb"] = round(res[f"rss_at_{RSS_AT[-1]}_frames_mb"] - res[f"rss_at_{RSS_AT[0]}_frames_mb"], 1)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    time.sleep(0.1)
    summary = next((ln for ln in lines if ln.startswith("recorder closed")), "")
    m = re.search(r": (\d+) messages .* in ([\d.]+) s \((\d+) msg/s\)", summary)
    if m:
        res["recorded"] = int(m.group(1))
        res["recorder_span_s"] = float(m.group(2))
        res["recorder_messages_per_s"] = int(m.group(3))
    counts = topic_counts(out)
    res["lost"] = 2 * frames - sum(counts.values())
    res["bag_mb"] = round(sum(f.stat().st_size for f in out.glob("*.mcap")) / 2**20, 2)
    res["exit_code"] = proc.returncode
    return res


def run() -> dict[str, Any]:
    """Measure the bag writer alone and the recorder, burst and paced (see the module docstring).

    Returns:
        The figures by name.
    """
    frames_cdr = _frames_cdr(FRAMES)
    with tempfile.TemporaryDirectory(prefix="bench_bag_") as d:
        tmp = Path(d)
        writer = _bench_writer(tmp)
        burst = _bench_recorder(tmp, frames_cdr, None, "burst")
        paced = _bench_recorder(tmp, frames_cdr, PACED_HZ, "paced")
    out: dict[str, Any] = {"writer": writer, "recorder_burst": burst, "recorder_paced": paced}
    rate = burst.get("recorder_messages_per_s")
    if rate:
        out["writer_vs_recorder"] = round(writer["messages_per_s"] / rate, 1)
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
