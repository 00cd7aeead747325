"""The live 3-D view: ``bringup.run_all --foxglove`` serves the running graph over the Foxglove
WebSocket protocol.

A WebSocket client (the ``websockets`` package, as the Foxglove app speaks it) connects to a
real-time run, checks that every topic of the topic table is advertised with its ROS 2 schema,
subscribes to the tracks (and ``/tf_static``, latched before the client came) and decodes what
it receives; the same run is recorded, and each tracks message must be the tracker's, byte for
byte and decoded.  Every wait is bounded; the run is killed in teardown.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bringup import foxglove_bridge
from uav_geoloc_sim import bag as bagmod
from uav_msgs_py import graph, topics
from uav_msgs_py.wire import readers
from uav_msgs_py.wire.cdr import stamp_ns_from_cdr

UAV = "uav0"
#: The subprotocol of foxglove-sdk's server (the Foxglove app offers it).
SUBPROTOCOL = "foxglove.sdk.v1"
#: Binary opcode of a message the server sends to a subscription.
MESSAGE_DATA = 0x01
#: Wall-clock bounds of the waits (generous: two shared cores; none is an assertion on speed).
START_TIMEOUT_S, EVENT_TIMEOUT_S, END_TIMEOUT_S = 120.0, 60.0, 120.0
#: Tracks messages to compare.
N_TRACKS = 3


@pytest.fixture(scope="module")
def live_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A real-time run (frames at 10 Hz for a few seconds) with ``--foxglove 0 --record``."""
    out = tmp_path_factory.mktemp("foxglove")
    err = (out / "run_all.err").open("w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "bringup.run_all", "--scenario", "paper", "--seed", "1", "--duration", "6",
         "--mode", "realtime", "--foxglove", "0", "--record", str(out / "bag"), "--log-dir", str(out / "logs")],
        env=dict(os.environ, MPLBACKEND="Agg"), stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
    try:
        url = None
        deadline = time.monotonic() + START_TIMEOUT_S
        while url is None and time.monotonic() < deadline and proc.poll() is None:
            m = re.search(r"live view: open Foxglove, connect to (ws://\S+)", (out / "run_all.err").read_text())
            url = m.group(1) if m else None
            time.sleep(0.1)
        assert url is not None, (out / "run_all.err").read_text()[-3000:]
        yield {"url": url, "proc": proc, "bag": out / "bag", "err": out / "run_all.err"}
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
        err.close()


async def _session(url: str, wanted: list[str], n_each: dict[str, int]) -> tuple[dict[str, dict[str, Any]],
                                                                                   dict[str, list[tuple[int, bytes]]]]:
    """Connect, collect the advertised channels, subscribe to ``wanted`` and receive
    ``n_each[topic]`` messages of each: ``(channels by topic, [(log_time, payload)] by topic)``."""
    from websockets.asyncio.client import connect
    from websockets.typing import Subprotocol

    expected = {name for name, _ in graph.topic_names([UAV])}
    async with connect(url, subprotocols=[Subprotocol(SUBPROTOCOL)], max_size=None) as ws:
        channels: dict[str, dict[str, Any]] = {}
        server_info = None
        while not expected <= set(channels):
            frame = await asyncio.wait_for(ws.recv(), EVENT_TIMEOUT_S)
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    server_info = msg
                elif msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
        assert server_info is not None
        sub_topic = {i + 1: t for i, t in enumerate(wanted)}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": channels[t]["id"]} for i, t in sub_topic.items()]}))
        got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in wanted}
        while any(len(got[t]) < n for t, n in n_each.items()):
            frame = await asyncio.wait_for(ws.recv(), EVENT_TIMEOUT_S)
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                got[sub_topic[sub_id]].append((log_time, frame[13:]))
        return channels, got


def test_the_live_graph_is_served_and_tracks_decode_as_published(live_run: dict[str, Any]) -> None:
    tracks, static = topics.tracks_topic(UAV), topics.TF_STATIC_TOPIC
    channels, got = asyncio.run(_session(live_run["url"], [tracks, static], {tracks: N_TRACKS, static: 1}))

    # every topic of the table, with its ROS 2 schema (what a rosbag2 MCAP file stores)
    table = dict(graph.topic_names([UAV]))
    assert set(channels) == set(table)
    for topic, ch in channels.items():
        msgtype = table[topic].msgtype
        assert (ch["schemaName"], ch["schemaEncoding"], ch["encoding"]) == (msgtype, "ros2msg", "cdr"), topic
        assert ch["schema"] == foxglove_bridge.schema_text(msgtype), topic

    # /tf_static was published before the client subscribed: the bridge sends it again
    tf_static = bagmod.deserialize(got[static][0][1], graph.TF_MESSAGE)
    assert [(t.header.frame_id, t.child_frame_id) for t in tf_static.transforms] == [
        (topics.gimbal_frame(UAV), topics.camera_optical_frame(UAV))]

    proc = live_run["proc"]
    assert proc.wait(timeout=END_TIMEOUT_S) == 0, live_run["err"].read_text()[-3000:]
    recorded = {stamp_ns_from_cdr(graph.POINT_CLOUD2, raw): raw
                for _, _, _, raw in bagmod.iter_raw(live_run["bag"], [tracks])}
    for log_time, payload in got[tracks][:N_TRACKS]:
        stamp = stamp_ns_from_cdr(graph.POINT_CLOUD2, payload)
        assert log_time == stamp  # Foxglove's time line is sim time
        assert payload == recorded[stamp]  # what the tracker published, byte for byte
        live = readers.tracks_from_msg(bagmod.deserialize(payload, graph.POINT_CLOUD2))
        rec = readers.tracks_from_msg(bagmod.deserialize(recorded[stamp], graph.POINT_CLOUD2))
        assert live.t_s == rec.t_s and len(live.ids) > 0
        for a, b in ((live.ids, rec.ids), (live.x, rec.x), (live.P, rec.P), (live.last_seen_s, rec.last_seen_s)):
            np.testing.assert_array_equal(a, b)


def test_channel_specs_cover_the_table_with_latched_flags() -> None:
    specs = foxglove_bridge.channel_specs(["uav0", "uav1"])
    assert [s.topic for s in specs] == [n for n, _ in graph.topic_names(["uav0", "uav1"])]
    acks = {"/ack/evaluation", "/ack/recorder", "/uav0/ack/tf", "/uav1/ack/tf"}  # flow control, latched
    assert {s.topic for s in specs if s.latched} == {"/world/cues", "/tf_static", "/uav0/camera/camera_info",
                                                     "/uav1/camera/camera_info", *acks}
    assert foxglove_bridge.schema_text(graph.TF_MESSAGE).startswith("geometry_msgs/TransformStamped[] transforms")
    with pytest.raises(ValueError, match="UAV namespace"):
        foxglove_bridge.channel_specs(["bad/name"])


def test_bad_foxglove_options_are_usage_errors(tmp_path: Path) -> None:
    from bringup import run_all

    assert run_all.main(["--foxglove", "70000"]) == run_all.EXIT_USAGE
    assert foxglove_bridge.main(["--port", "-1"]) == 2


def test_the_shipped_layout_names_topics_and_frames_of_the_graph() -> None:
    """docs/foxglove/layout.json: every panel of the layout is configured, and every topic and
    frame it names exists (a renamed topic must not leave the scene silently empty)."""
    from uav_geoloc_sim import tf_tree

    layout = json.loads((Path(__file__).resolve().parents[1] / "docs" / "foxglove" / "layout.json").read_text())
    panels: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, str):
            panels.append(node)
        else:
            walk(node["first"])
            walk(node["second"])

    walk(layout["layout"])
    assert set(panels) == set(layout["configById"])
    names = {name for name, _ in graph.topic_names([UAV])}
    three_d = next(v for k, v in layout["configById"].items() if k.startswith("3D!"))
    assert set(three_d["topics"]) <= names
    assert {"/world/targets", topics.tracks_topic(UAV), topics.markers_topic(UAV),
            topics.detections_ground_topic(UAV)} <= {t for t, c in three_d["topics"].items() if c["visible"]}
    frames = {k.removeprefix("frame:") for k in three_d["transforms"]}
    assert frames <= tf_tree.frames_in_tree([UAV]) and three_d["followTf"] == topics.MAP_FRAME
    for cfg in layout["configById"].values():
        for path in [cfg.get("topicPath", "")] + [p["value"] for p in cfg.get("paths", [])]:
            if path:
                assert path.split(".")[0] in names, path
