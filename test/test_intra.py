"""The intra-process bus (uav_msgs_py.intra): local delivery, DDS only for other processes, QoS.

The bus is tested on stand-ins of rclpy's endpoints (what it needs of them: ``publish``,
``get_subscription_count``, ``get_publisher_count``), then end to end in a subprocess: two nodes
of one context on the bus and a node of another context (another DDS participant, as another
process would be) subscribing the same topic.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_support import ROOT, child_env, domain_id
from std_msgs.msg import Header

from uav_msgs_py import intra, qos


class FakePublisher:
    """What the bus needs of an rclpy publisher; ``external`` DDS subscribers matched."""

    msg_type = Header

    def __init__(self, external: int = 0) -> None:
        self.external = external
        self.sent: list[Any] = []

    def publish(self, msg: Any) -> None:
        self.sent.append(msg)

    def get_subscription_count(self) -> int:
        return self.external


class FakeSubscription:
    def __init__(self, external: int = 0) -> None:
        self.external = external

    def get_publisher_count(self) -> int:
        return self.external


def _header(frame_id: str) -> Header:
    return Header(frame_id=frame_id)


def _pub(bus: intra.IntraBus, topic: str, profile: QoSProfile = qos.DATA_QOS, external: int = 0) -> FakePublisher:
    p = FakePublisher(external)
    bus.add_publisher(p, topic, profile)
    return p


def _sub(bus: intra.IntraBus, topic: str, got: list[Any], profile: QoSProfile = qos.DATA_QOS,
         raw: bool = False) -> FakeSubscription:
    s = FakeSubscription()
    bus.add_subscription(s, topic, got.append, profile, raw=raw)
    return s


def test_local_and_external_subscribers_both_get_it() -> None:
    bus = intra.IntraBus()
    pub = _pub(bus, "/t", external=1)
    got: list[Any] = []
    _sub(bus, "/t", got)
    msg = _header("a")
    pub.publish(msg)
    assert got == [] and bus.pending() == 1  # delivered in the executor's loop, not inside publish
    assert bus.spin_some() == 1
    assert got == [msg] and got[0] is msg  # the object itself: nothing serialised
    assert pub.sent == [msg]  # DDS has a subscriber in another process


def test_without_an_external_subscriber_nothing_goes_to_dds() -> None:
    bus = intra.IntraBus()
    pub = _pub(bus, "/t")
    got: list[Any] = []
    _sub(bus, "/t", got)
    for i in range(3):
        pub.publish(_header(str(i)))
    bus.spin_some()
    assert [m.frame_id for m in got] == ["0", "1", "2"] and pub.sent == []
    assert (bus.delivered, bus.sent_dds) == (3, 0)


def test_counts_add_the_process_endpoints() -> None:
    bus = intra.IntraBus()
    pub = _pub(bus, "/t", external=2)
    assert pub.get_subscription_count() == 2
    sub = _sub(bus, "/t", [])
    _sub(bus, "/t", [])
    _sub(bus, "/other", [])
    assert pub.get_subscription_count() == 4 and sub.get_publisher_count() == 1
    bus.remove(sub)
    assert pub.get_subscription_count() == 3


def test_delivery_is_first_in_first_out_across_topics_and_per_call() -> None:
    bus = intra.IntraBus()
    a, b = _pub(bus, "/a"), _pub(bus, "/b")
    order: list[str] = []
    bus.add_subscription(FakeSubscription(), "/a", lambda m: (order.append("a" + m.frame_id),
                                                              b.publish(_header(m.frame_id))), qos.DATA_QOS)
    bus.add_subscription(FakeSubscription(), "/b", lambda m: order.append("b" + m.frame_id), qos.DATA_QOS)
    a.publish(_header("1"))
    a.publish(_header("2"))
    assert bus.spin_some() == 2 and order == ["a1", "a2"]  # what a callback publishes waits for the next call
    assert bus.spin_some() == 2 and order == ["a1", "a2", "b1", "b2"]
    assert bus.spin_some() == 0


def test_keep_last_depth_one_keeps_the_newest_only() -> None:
    """As a DDS reader's history: a newer message evicts the one not handled yet."""
    bus = intra.IntraBus()
    pub = _pub(bus, "/t")
    one, all_ = [], []
    _sub(bus, "/t", one, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    _sub(bus, "/t", all_, QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL))
    for i in range(3):
        pub.publish(_header(str(i)))
    bus.spin_some()
    assert [m.frame_id for m in one] == ["2"]
    assert [m.frame_id for m in all_] == ["0", "1", "2"]


def test_transient_local_late_joiner_and_dds_always_written() -> None:
    bus = intra.IntraBus()
    pub = _pub(bus, "/latched", qos.LATCHED_QOS)
    pub.publish(_header("old"))
    pub.publish(_header("last"))
    assert len(pub.sent) == 2  # a late joiner outside the process gets it from DDS
    late, volatile = [], []
    _sub(bus, "/latched", late, qos.LATCHED_QOS)
    _sub(bus, "/latched", volatile, qos.DATA_QOS)
    bus.spin_some()
    assert [m.frame_id for m in late] == ["last"] and volatile == []


def test_incompatible_qos_does_not_match() -> None:
    bus = intra.IntraBus()
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = _pub(bus, "/t", best_effort)
    reliable, latched = [], []
    s1 = _sub(bus, "/t", reliable, qos.DATA_QOS)
    _sub(bus, "/t", latched, QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                        reliability=ReliabilityPolicy.BEST_EFFORT))
    pub.publish(_header("x"))
    bus.spin_some()
    assert reliable == [] and latched == [] and pub.get_subscription_count() == 0
    assert s1.get_publisher_count() == 0
    assert intra.compatible(qos.DATA_QOS, best_effort) and not intra.compatible(best_effort, qos.DATA_QOS)


def test_raw_subscription_gets_cdr_unless_it_takes_messages() -> None:
    from rclpy.serialization import deserialize_message

    bus = intra.IntraBus()
    pub = _pub(bus, "/t")
    cdr, objects = [], []
    _sub(bus, "/t", cdr, raw=True)
    bus.takes_messages(_sub(bus, "/t", objects, raw=True))
    msg = _header("r")
    pub.publish(msg)
    bus.spin_some()
    assert isinstance(cdr[0], bytes) and deserialize_message(cdr[0], Header) == msg
    assert objects == [msg] and objects[0] is msg


def test_publish_checks_the_type_as_rclpy_and_takes_cdr_bytes() -> None:
    """A message of another type raises rclpy's TypeError before anything is delivered; CDR bytes
    reach a local subscriber as the message they decode to, and DDS as the bytes."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    bus = intra.IntraBus()
    pub = _pub(bus, "/t", external=1)
    got: list[Any] = []
    _sub(bus, "/t", got)
    with pytest.raises(TypeError, match="Expected .*Header.*, got .*String"):
        pub.publish(String(data="x"))
    assert bus.pending() == 0 and pub.sent == []
    cdr = serialize_message(_header("c"))
    pub.publish(cdr)
    bus.spin_some()
    assert got == [_header("c")] and pub.sent == [cdr]


def test_configure_dds_only_for_fast_dds_without_a_user_profile(tmp_path: Path) -> None:
    env = {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    assert intra.configure_dds(env)
    assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).read_text() == intra.DDS_PROFILE
    assert not intra.configure_dds({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    assert not intra.configure_dds({"FASTRTPS_DEFAULT_PROFILES_FILE": str(tmp_path / "mine.xml")})
    assert not intra.configure_dds({intra.ENV: "0"})


def test_a_participant_that_matches_its_own_endpoints_gets_no_bus() -> None:
    """This process's Fast DDS was not told to ignore its own endpoints (no profile before its
    first rclpy.init): the probe sees the match, so run_nodes would make no bus (no duplicates)."""
    import rclpy

    with domain_id() as domain:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        try:
            assert not intra.ignores_local_endpoints(context)
        finally:
            rclpy.try_shutdown(context=context)


_END_TO_END = textwrap.dedent("""
    import json, time
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Header
    from uav_msgs_py import intra, qos

    assert intra.configure_dds()
    rclpy.init()
    assert intra.ignores_local_endpoints(rclpy.get_default_context())
    bus = intra.install(rclpy.get_default_context())
    other = Context()
    rclpy.init(context=other)  # another participant: what another process would be
    a, b = rclpy.create_node("intra_a"), rclpy.create_node("intra_b")
    ext = rclpy.create_node("intra_ext", context=other)
    local, outside = [], []
    pub = a.create_publisher(Header, "/intra_test", qos.DATA_QOS)
    b.create_subscription(Header, "/intra_test", lambda m: local.append(m.frame_id), qos.DATA_QOS)
    quiet = a.create_publisher(Header, "/intra_quiet", qos.DATA_QOS)
    b.create_subscription(Header, "/intra_quiet", lambda m: local.append(m.frame_id), qos.DATA_QOS)
    counts = [pub.get_subscription_count(), quiet.get_subscription_count()]
    ext.create_subscription(Header, "/intra_test", lambda m: outside.append(m.frame_id), qos.DATA_QOS)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    counts.append(pub.get_subscription_count())
    ex, ex_other = EventsExecutor(), EventsExecutor(context=other)
    ex.add_node(a); ex.add_node(b); ex_other.add_node(ext)
    for i in range(3):
        pub.publish(Header(frame_id=str(i)))
        quiet.publish(Header(frame_id="q" + str(i)))
    while (len(outside) < 3 or len(local) < 6) and time.monotonic() < deadline:
        bus.spin_some()
        ex.spin_once(timeout_sec=0.01)
        ex_other.spin_once(timeout_sec=0.01)
    t_end = time.monotonic() + 0.5  # any duplicate through DDS would arrive by now
    while time.monotonic() < t_end:
        bus.spin_some()
        ex.spin_once(timeout_sec=0.01)
    print(json.dumps({"counts": counts, "local": local, "outside": outside, "sent_dds": bus.sent_dds}))
    intra.uninstall()
    rclpy.try_shutdown(); rclpy.try_shutdown(context=other)
""")


def test_end_to_end_local_once_external_through_dds() -> None:
    with domain_id() as domain:
        env = child_env(domain)
        env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
        env.pop(intra.ENV, None)
        out = subprocess.run([sys.executable, "-c", _END_TO_END], cwd=ROOT, env=env, capture_output=True,
                             text=True, timeout=110)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["counts"][:2] == [1, 1] and got["counts"][2] == 2  # the local subscription counts, matched at once
    assert sorted(got["local"]) == ["0", "1", "2", "q0", "q1", "q2"]  # each once: no copy through DDS
    assert got["outside"] == ["0", "1", "2"]
    assert got["sent_dds"] == 3  # /intra_quiet has no subscriber outside the process


def test_configure_dds_takes_its_own_profile_variable_as_its_own(tmp_path: Path) -> None:
    """A second call (or a child that inherited the variable) still configures; :func:`intra.unset_dds`
    takes out only the module's own variable."""
    env = {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    assert intra.configure_dds(env) and intra.configure_dds(env)
    intra.unset_dds(env)
    assert env == {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    mine = {"FASTDDS_DEFAULT_PROFILES_FILE": str(tmp_path / "mine.xml")}
    intra.unset_dds(mine)
    assert mine == {"FASTDDS_DEFAULT_PROFILES_FILE": str(tmp_path / "mine.xml")}


_TWICE = textwrap.dedent("""
    import json, os, sys
    from rclpy.node import Node
    from std_msgs.msg import Header
    from uav_msgs_py import intra, node_runner, qos

    class Pair(Node):
        # node 'a' publishes until node 'b' hears it; both end then (a 60 s guard ends them with 9)
        heard = []
        def __init__(self, name):
            super().__init__(name)
            self.exit_code = None
        def wait_ready(self):
            pass
        def start(self):
            if self.get_name() == "a":
                pub = self.create_publisher(Header, "/twice", qos.DATA_QOS)
                self.create_timer(0.05, lambda: pub.publish(Header(frame_id="x")))
            else:
                self.create_subscription(Header, "/twice", lambda m: Pair.heard.append(m.frame_id), qos.DATA_QOS)
            self.create_timer(0.05, self.check, clock=node_runner.steady_clock())
            self.create_timer(60.0, lambda: setattr(self, "exit_code", 9), clock=node_runner.steady_clock())
        def check(self):
            if Pair.heard:
                self.exit_code = 0

    codes, envs = [], []
    for off in ("1", "1", "0"):
        os.environ[intra.ENV] = off
        Pair.heard = []
        codes.append(node_runner.run_nodes([("a", lambda: Pair("a")), ("b", lambda: Pair("b"))], ["x"],
                                           sim_time=False))
        envs.append(os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"))
    print(json.dumps({"codes": codes, "envs": envs}))
""")


def test_run_nodes_twice_in_one_process_and_without_a_bus_a_clear_error() -> None:
    """The second run_nodes of a process gets its bus again; the environment keeps no profile
    variable for child processes; and with the bus off (``UAV_INTRA=0``) in that process (its Fast
    DDS read the profile once: it still ignores the process's own endpoints), the start-up ends at
    once with an error naming the cause."""
    with domain_id() as domain:
        env = child_env(domain)
        env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
        out = subprocess.run([sys.executable, "-c", _TWICE], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=200)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["codes"] == [0, 0, 4], out.stderr[-2000:]
    assert got["envs"] == [None, None, None]
    assert "ignores its own endpoints" in out.stderr and "UAV_INTRA=0" in out.stderr
