"""The topic table (uav_msgs_py.graph): consistency, QoS, recorder list and start-up waits.

The references below are the values the graph used before the table existed (topics.py,
qos.py, graph.py and run_all.subscriber_counts), written out once here so that the table is
checked against them for every combination of run_all's options, plus the TF node's rows
(``/tf``, ``/tf_static``, ``camera/detections_ground``; it subscribes truth, nav, camera_info,
joint_states and detections).
"""

from __future__ import annotations

import itertools
import re

import pytest

from uav_msgs_py import graph, qos, topics


def old_subscriber_counts(uav: str, *, planner: bool, external_planner: bool, recorder: bool,
                          eval_truth: bool) -> dict[str, dict[str, int]]:
    """run_all.subscriber_counts as it was hard-coded before the table, with the TF node (+1)."""
    r = int(recorder)
    ns = f"/{uav}"
    return {
        "world": {"/world/targets": 2 + r, f"{ns}/truth": 1 + 1 + int(eval_truth) + r,
                  f"{ns}/nav": 2 + 1 + int(planner) + r, "/clock": r},
        "sensor": {f"{ns}/gimbal/joint_states": 1 + 1 + r, f"{ns}/camera/detections": 2 + 1 + r},
        "tracker": {f"{ns}/tracks": 2 + int(planner or external_planner) + r},
        "gimbal_manager": {f"{ns}/gimbal/point_of_interest": 2 + int(planner) + r},
        "path_planner": {f"{ns}/goal": 1 + r},
        "tf": {"/tf": r, f"{ns}/camera/detections_ground": r},
    }


OLD_TOPICS = ["/clock", "/world/targets", "/world/cues", "/tf", "/tf_static", "truth", "nav",
              "camera/camera_info", "gimbal/joint_states", "camera/detections", "camera/detections_ground",
              "tracks", "gimbal/point_of_interest", "goal", "markers"]
N_GLOBAL = 5
OLD_TYPES = ["rosgraph_msgs/msg/Clock", "sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/PointCloud2",
             "tf2_msgs/msg/TFMessage", "tf2_msgs/msg/TFMessage",
             "nav_msgs/msg/Odometry", "nav_msgs/msg/Odometry", "sensor_msgs/msg/CameraInfo",
             "sensor_msgs/msg/JointState", "sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/PointCloud2",
             "sensor_msgs/msg/PointCloud2", "geometry_msgs/msg/PointStamped", "geometry_msgs/msg/PointStamped",
             "visualization_msgs/msg/MarkerArray"]


#: The flow-control rows (the acknowledgements), added after the references above.
ACK_ROWS = frozenset(graph.ACK_KEYS.values())
ACK_NAMES = ("/ack/evaluation", "/ack/recorder", "/{uav}/ack/tf")


def data_rows() -> list[graph.Topic]:
    """The rows of the table but the acknowledgements."""
    return [t for t in graph.TOPICS if t.key not in ACK_ROWS]


def old_profile(name: str) -> object:
    """graph.topic_qos as it was: clock, latched camera_info and cues, markers, data otherwise
    (and the acknowledgements latched)."""
    if name == "/clock":
        return qos.CLOCK_QOS
    if name in ("/world/cues", "/tf_static") or name.endswith("/camera/camera_info") or "/ack/" in name:
        return qos.LATCHED_QOS
    if name.endswith("/markers"):
        return qos.MARKER_QOS
    return qos.DATA_QOS


def test_every_role_exists_and_every_row_is_well_formed() -> None:
    keys = [t.key for t in graph.TOPICS]
    assert len(set(keys)) == len(keys) and set(graph.BY_KEY) == set(keys)
    assert len({t.name for t in graph.TOPICS}) == len(graph.TOPICS)
    for t in graph.TOPICS:
        own_ack = t.key == graph.ACK_KEYS[graph.RECORDER]  # the recorder records its own acknowledgements
        assert t.publisher in graph.ROLES and (t.publisher != graph.RECORDER or own_ack)
        roles = [s.role for s in t.subscribers]
        assert set(roles) <= set(graph.ROLES), t.key
        assert len(set(roles)) == len(roles) and roles[-1] == graph.RECORDER, t.key
        assert t.publisher not in roles[:-1] and (t.publisher != graph.RECORDER or own_ack), t.key
        assert re.fullmatch(r"[a-z][a-z0-9_]*/msg/[A-Z][A-Za-z0-9]*", t.msgtype), t.msgtype
        assert t.qos in ("data", "latched", "clock", "marker")
        assert t.per_uav == (not t.name.startswith("/"))
        # a per-frame stream is one the lockstep loop waits for: never latched or markers
        assert not (t.per_frame and t.qos in ("latched", "marker")), t.key


def test_names_and_types_equal_the_old_tables() -> None:
    one_uav = [t for t in data_rows() if not t.team]  # a team adds the comms node's rows
    assert [t.name for t in one_uav] == OLD_TOPICS
    assert [t.msgtype for t in one_uav] == OLD_TYPES
    assert (*OLD_TOPICS[N_GLOBAL:], "ack/tf") == topics.UAV_TOPICS
    assert topics.tracks_topic("uav3") == "/uav3/tracks"
    assert topics.camera_info_topic() == "/uav0/camera/camera_info"
    assert topics.WORLD_CUES_TOPIC == "/world/cues" and topics.CLOCK_TOPIC == "/clock"


@pytest.mark.parametrize("uav", ["uav0", "uav1", "scout_7"])
def test_qos_of_every_topic_equals_the_old_profiles(uav: str) -> None:
    entries = graph.graph_topics(uav)
    assert len(entries) == len([t for t in graph.TOPICS if not t.team])
    for name, _, profile in entries:
        assert profile == old_profile(name), name
        assert qos.qos_for_topic(name) == old_profile(name), name
        assert graph.topic_qos(name) == old_profile(name), name
    assert qos.qos_for_topic("/somebody/else") == qos.DATA_QOS
    assert graph.lookup("/somebody/else") is None and graph.lookup("/a/b/tracks") is None


def test_the_recorder_list_of_a_team_has_the_global_topics_once() -> None:
    team = graph.graph_topics_multi(["uav0", "uav1", "uav0"])
    names = [n for n, _, _ in team]
    acks = [f.format(uav=u) for f in ACK_NAMES for u in ("uav0", "uav1")]
    assert set(acks) <= set(names) and len(names) == len(set(names))
    names = [n for n in names if n not in acks]
    assert names[:N_GLOBAL] == OLD_TOPICS[:N_GLOBAL]
    assert names[N_GLOBAL:] == [f"/{u}/{rel}" for u in ("uav0", "uav1")
                                for rel in (*OLD_TOPICS[N_GLOBAL:], *topics.TEAM_TOPICS)]
    with pytest.raises(ValueError, match="UAV namespace"):
        graph.graph_topics_multi(["uav0", "bad/name"])


@pytest.mark.parametrize(("planner", "external_planner", "recorder", "eval_truth"),
                         list(itertools.product([False, True], repeat=4)))
@pytest.mark.parametrize("uav", ["uav0", "uav2"])
def test_wait_counts_equal_the_old_hard_coded_counts(uav: str, planner: bool, external_planner: bool,
                                                     recorder: bool, eval_truth: bool) -> None:
    opts = dict(planner=planner, external_planner=external_planner, recorder=recorder, eval_truth=eval_truth)
    old = old_subscriber_counts(uav, **opts)
    new = graph.wait_counts(graph.run_roles(**opts), [uav])
    if not planner:  # no path planner node is started: nothing of it waits
        assert "path_planner" not in new
        del old["path_planner"]
    assert new == old


def test_wait_counts_of_a_team_are_per_uav() -> None:
    roles = graph.run_roles(planner=True, external_planner=False, recorder=True, eval_truth=False)
    both = graph.wait_counts(roles, ["uav0", "uav1"])
    assert both["tracker"] == {"/uav0/tracks": 4, "/uav1/tracks": 4}
    assert both["world"]["/world/targets"] == 3 and both["world"]["/clock"] == 1


def test_subscribers_of_a_reduced_role_are_the_minimal_ones() -> None:
    nav = graph.BY_KEY["nav"]
    assert graph.subscribers_of(nav, {"tracker": "full", "path_planner": "reduced"}) == ["tracker"]
    assert graph.subscribers_of(nav, {"tracker": "full", "path_planner": "full"}) == ["tracker",
                                                                                      "path_planner"]


def test_the_acknowledging_consumers_follow_the_run() -> None:
    """The world waits for the acknowledgements of the consumers present; the recorder's covers
    every per-frame topic whose publisher runs."""
    from uav_msgs_py import discovery

    full = graph.run_roles(planner=True, external_planner=False, recorder=True, eval_truth=False)
    assert graph.ack_peers(full) == {"/ack/evaluation": ("run_all_eval",), "/ack/recorder": ("recorder",),
                                     "/uav0/ack/tf": ("tf",)}
    bare = graph.run_roles(planner=True, external_planner=False, recorder=False, eval_truth=False, tf=False)
    assert graph.ack_peers(bare, ["uav2"]) == {"/ack/evaluation": ("run_all_eval",)}
    assert graph.ack_topic(graph.TF, "uav2") == "/uav2/ack/tf"
    with pytest.raises(KeyError):
        graph.ack_topic(graph.TRACKER)
    spec = discovery.format_peer_spec(graph.ack_peers(full))
    assert discovery.parse_peer_spec(spec) == graph.ack_peers(full)
    covered = graph.acked_topics(full)
    assert covered == [n for n, t in graph.topic_names(["uav0"]) if t.per_frame]
    assert "/tf" not in graph.acked_topics(bare) and "/uav0/goal" in graph.acked_topics(bare)
    mine = graph.run_roles(planner=False, external_planner=True, recorder=True, eval_truth=False)
    assert "/uav0/goal" in graph.acked_topics(mine)  # a planner of your own answers every frame too
    no_planner = graph.run_roles(planner=False, external_planner=False, recorder=True, eval_truth=False)
    assert "/uav0/goal" not in graph.acked_topics(no_planner)
    assert not any(graph.BY_KEY[k].per_frame for k in ACK_ROWS)  # never waited for as data, never a bag loss


def test_the_ack_window_stays_below_the_queue_depth() -> None:
    from uav_geoloc_sim.params import WORLD_SPECS
    from uav_msgs_py.stepping import DEFAULT_ACK_WINDOW

    spec = next(s for s in WORLD_SPECS if s.name == "ack_window")
    assert spec.default == DEFAULT_ACK_WINDOW and spec.hi is not None
    assert 1 <= DEFAULT_ACK_WINDOW <= spec.hi < qos.DATA_DEPTH


def test_the_world_waits_for_its_replies_publishers_by_name() -> None:
    full = graph.run_roles(planner=True, external_planner=False, recorder=False, eval_truth=False)
    assert graph.publisher_peers(graph.WORLD, full) == {"/uav0/gimbal/point_of_interest": ("gimbal_manager",),
                                                        "/uav0/goal": ("path_planner",)}
    mine = graph.run_roles(planner=False, external_planner=True, recorder=False, eval_truth=False)
    assert graph.publisher_peers(graph.WORLD, mine, ["uav1"]) == {"/uav1/gimbal/point_of_interest": ("gimbal_manager",),
                                                                 "/uav1/goal": 1}  # yours: by count
