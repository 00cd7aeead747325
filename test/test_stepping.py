"""The stepping rule (uav_msgs_py.stepping): pairing by stamp, order, skipping, duplicates, bound."""

from __future__ import annotations

from typing import Any

import pytest

from uav_msgs_py.stepping import (
    DROP_REASONS,
    DUPLICATE,
    DUPLICATE_RULE,
    EVICTED,
    FUTURE,
    MIN_LEAD_FRAMES,
    SKIPPED,
    STALE,
    StampSync,
    lead_ns,
)

# each case: the puts (stream, stamp, value) in arrival order, then the frames pop_ready hands out
CASES: dict[str, tuple[list[tuple[str, int, Any]], list[tuple[int, dict[str, Any]]]]] = {
    "in order": ([("a", 1, "a1"), ("b", 1, "b1"), ("a", 2, "a2"), ("b", 2, "b2")],
                 [(1, {"a": "a1", "b": "b1"}), (2, {"a": "a2", "b": "b2"})]),
    "streams in any order": ([("b", 1, "b1"), ("a", 1, "a1")], [(1, {"a": "a1", "b": "b1"})]),
    "stamps out of order": ([("a", 2, "a2"), ("b", 2, "b2"), ("a", 1, "a1"), ("b", 1, "b1")],
                            [(2, {"a": "a2", "b": "b2"})]),  # 1 arrives after 2 was handed out: stale
    "later frame complete first": ([("a", 1, "a1"), ("a", 2, "a2"), ("b", 2, "b2"), ("b", 1, "b1")],
                                   [(2, {"a": "a2", "b": "b2"})]),  # handing out 2 skips incomplete 1
    "a stream missing": ([("a", 1, "a1"), ("a", 2, "a2")], []),
    "duplicate: first arrival wins": ([("a", 1, "first"), ("a", 1, "second"), ("b", 1, "b1")],
                                      [(1, {"a": "first", "b": "b1"})]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_pop_ready_hands_out_complete_frames_by_the_rule(case: str) -> None:
    puts, expected = CASES[case]
    s = StampSync(("a", "b"))
    out = []
    for stream, stamp, value in puts:
        s.put(stream, stamp, value)
        out += s.pop_ready()
    assert out == expected


def test_duplicate_rule_is_named() -> None:
    assert DUPLICATE_RULE == "first arrival wins"


def _recording(streams: tuple[str, ...] = ("a", "b"), **kw: Any) -> tuple[StampSync, list[tuple[str, str]]]:
    got: list[tuple[str, str]] = []
    return StampSync(streams, on_drop=lambda stream, reason: got.append((stream, reason)), **kw), got


def test_a_duplicate_never_replaces_the_first_value_and_is_reported() -> None:
    """Issue 10, 1: a second (e.g. NaN) copy stamped like the frame in flight is dropped, not kept."""
    s, got = _recording()
    assert s.put("a", 1, "good")
    assert not s.put("a", 1, "nan copy")
    assert s.put("b", 1, "b1")
    assert s.pop_ready() == [(1, {"a": "good", "b": "b1"})]
    assert got == [("a", DUPLICATE)]


def test_a_stamp_far_ahead_of_the_clock_is_dropped_and_never_moves_time() -> None:
    """Issue 10, 2: a frame stamped 1e6 s on every stream is refused; the real frames still flow."""
    s, got = _recording(max_lead_ns=1_000)
    far = 10**15
    assert not s.put("a", far, "x", now_ns=0) and not s.put("b", far, "y", now_ns=0)
    assert s.pop_ready() == [] and s.last_ns == -1 and s.pending == 0
    assert s.put("a", 1_000, "a1", now_ns=0)  # exactly the lead: accepted
    assert s.put("b", 1_000, "b1", now_ns=0)
    assert s.pop_ready() == [(1_000, {"a": "a1", "b": "b1"})]
    assert got == [("a", FUTURE), ("b", FUTURE)]
    assert not s.put("a", far, "late", now_ns=None)  # no clock given: the lead past the last frame still holds


def test_every_rule_reports_what_it_drops() -> None:
    s, got = _recording(max_pending=2)
    s.put("a", 1, "a1")
    s.put("a", 2, "a2")
    s.put("a", 3, "a3")   # evicts 1
    s.put("b", 3, "b3")   # 3 complete: handing it out skips 2
    assert s.pop_ready() == [(3, {"a": "a3", "b": "b3"})]
    s.put("b", 3, "again")  # stale now
    assert got == [("a", EVICTED), ("a", SKIPPED), ("b", STALE)]
    assert {r for _, r in got} <= set(DROP_REASONS)


def test_discard_through_is_the_callers_own_and_not_reported() -> None:
    s, got = _recording(("poi",))
    s.put("poi", 1, "p1")
    s.discard_through(1)
    assert got == []


def test_the_lead_bound_is_at_least_a_few_frames() -> None:
    assert lead_ns(10.0) == 10**10
    assert lead_ns(0.5, frame_period_s=2.0) == MIN_LEAD_FRAMES * 2 * 10**9
    with pytest.raises(ValueError):
        StampSync(("a",), max_lead_ns=-1)


def test_stale_stamps_are_refused_and_say_so() -> None:
    s = StampSync(("a",))
    assert s.put("a", 5, 1)
    assert s.pop_ready() == [(5, {"a": 1})]
    assert not s.put("a", 5, 2) and not s.put("a", 4, 2)
    assert s.put("a", 6, 3) and s.pending == 1


def test_max_pending_evicts_the_oldest_stamp() -> None:
    s = StampSync(("a", "b"), max_pending=2)
    s.put("a", 1, "a1")
    s.put("a", 2, "a2")
    s.put("a", 3, "a3")  # evicts 1
    assert s.pending == 2 and s.get(1, "a") is None and s.get(2, "a") == "a2"
    s.put("b", 1, "b1")  # 1 is back as a new stamp, evicting 2
    assert s.get(2, "a") is None
    assert s.pop_ready() == []  # 1 has b only now, 3 has a only
    s.put("b", 3, "b3")
    assert s.pop_ready() == [(3, {"a": "a3", "b": "b3"})]
    assert s.pending == 0  # 1 was older than the frame handed out


def test_pop_next_hands_out_one_frame_at_a_time() -> None:
    s = StampSync(("a", "b"))
    for k in (3, 4):
        s.put("a", k, f"a{k}")
        s.put("b", k, f"b{k}")
    assert s.pop_next() == (3, {"a": "a3", "b": "b3"})
    assert s.pop_next() == (4, {"a": "a4", "b": "b4"})
    assert s.pop_next() is None


def test_pop_at_waits_for_exactly_that_stamp() -> None:
    """The world's rule: frame k advances only on the replies stamped k."""
    s = StampSync(("goal", "poi"))
    s.put("goal", 1, "g1")
    s.put("poi", 2, True)
    s.put("goal", 2, "g2")
    assert s.pop_at(1) is None  # 1 is incomplete; a complete 2 does not stand in for it
    assert s.has(1, "goal") and not s.has(1, "poi")
    s.put("poi", 1, True)
    assert s.pop_at(1) == {"goal": "g1", "poi": True}
    assert s.pop_at(2) == {"goal": "g2", "poi": True}
    assert s.pop_at(2) is None and s.last_ns == 2


def test_discard_through_forgets_and_makes_older_stale() -> None:
    s = StampSync(("poi",))
    s.put("poi", 1, "p1")
    s.put("poi", 3, "p3")
    s.discard_through(2)
    assert not s.has(1, "poi") and s.has(3, "poi")
    assert not s.put("poi", 2, "late")


@pytest.mark.parametrize(("streams", "max_pending"), [((), 4), (("a", "a"), 4), (("a",), 0)])
def test_bad_construction_is_refused(streams: tuple[str, ...], max_pending: int) -> None:
    with pytest.raises(ValueError):
        StampSync(streams, max_pending)


def test_an_unknown_stream_is_refused() -> None:
    with pytest.raises(KeyError, match="unknown stream"):
        StampSync(("a",)).put("b", 1, None)


def test_a_far_future_stamp_is_dropped_relative_to_the_last_frame_even_with_a_poisoned_clock() -> None:
    """A foreign /clock may move the node's clock (rclpy cannot tell who published it): the lead
    rule also holds against the node's own progress, so the real frames keep stepping."""
    drops: list[tuple[str, str]] = []
    sync = StampSync(("a",), max_lead_ns=10, on_drop=lambda s, r: drops.append((s, r)))
    assert sync.put("a", 1, "k1", now_ns=1) and [k for k, _ in sync.pop_ready()] == [1]
    poisoned_now = 10**15  # the clock moved by a foreign /clock
    assert not sync.put("a", 10**15, "bad", now_ns=poisoned_now)
    assert drops == [("a", "future stamp")]
    assert sync.put("a", 2, "k2", now_ns=poisoned_now) and [k for k, _ in sync.pop_ready()] == [2]


# ==== flow control: AckGate, FrameProgress, WaitClock ==========================================


def test_the_gate_holds_frame_k_until_every_consumer_acknowledged_frame_k_minus_window() -> None:
    from uav_msgs_py.stepping import AckGate

    gate = AckGate(("tf", "rec"), window=3)
    for k in range(3):  # the first window frames need no acknowledgement
        assert gate.may_send() and gate.required_ns is None
        gate.sent(k * 100)
    assert gate.required_ns == 0 and gate.lagging() == ["tf", "rec"] and not gate.may_send()
    assert gate.ack("tf", 0) is None and gate.lagging() == ["rec"]
    assert gate.ack("rec", 200) is None and gate.may_send()  # cumulative: 200 covers 0
    gate.sent(300)
    assert gate.required_ns == 100 and gate.lagging() == ["tf"]
    assert gate.ack("tf", 100) is None and gate.may_send()
    assert not gate.all_acked() and gate.lagging(300) == ["tf", "rec"]
    assert gate.ack("tf", 300) is None and gate.ack("rec", 300) is None and gate.all_acked()


def test_the_gate_refuses_acknowledgements_of_frames_not_sent_and_stale_ones() -> None:
    from uav_msgs_py.stepping import AckGate

    gate = AckGate(("tf",), window=1)
    assert gate.ack("tf", 0) == FUTURE  # nothing sent yet
    gate.sent(0)
    assert gate.ack("tf", 10**15) == FUTURE and gate.acked["tf"] == -1  # a forged 1e6 s moves nothing
    assert gate.ack("tf", 0) is None and gate.ack("tf", 0) == STALE
    with pytest.raises(KeyError):
        gate.ack("someone", 0)
    with pytest.raises(ValueError, match="window"):
        AckGate(("tf",), window=0)
    with pytest.raises(ValueError, match="distinct"):
        AckGate(("tf", "tf"))
    assert AckGate((), window=2).all_acked()  # nobody to wait for


def test_frame_progress_is_the_frame_every_stream_has_reached() -> None:
    from uav_msgs_py.stepping import FrameProgress

    p = FrameProgress(("/a", "/b"))
    assert p.progress == -1
    assert p.handled("/a", 0) is None and p.handled("/b", 0) == 0
    assert p.handled("/a", 2) is None and p.handled("/b", 1) == 1  # /a ahead: /b decides
    assert p.handled("/b", 1) is None and p.handled("/b", 0) is None  # not forward
    assert p.handled("/other", 9) is None and p.progress == 1  # a stream not followed
    assert p.handled("/b", 5) == 2
    assert FrameProgress(()).handled("/a", 1) is None


def test_the_wait_clock_leaves_out_a_suspension_of_its_own_process() -> None:
    from uav_msgs_py.stepping import SUSPENDED_PERIODS, WaitClock

    w = WaitClock(0.5, now_s=100.0)
    assert w.waited(100.5) == pytest.approx(0.5) and w.waited(101.0) == pytest.approx(1.0)
    # SIGSTOP at 101.0, SIGCONT at 131.0: the next check comes 30 s late; only one period counts
    assert w.waited(131.0) == pytest.approx(1.5) and w.suspended_s == pytest.approx(29.5)
    assert w.waited(131.5) == pytest.approx(2.0)  # from here on the wait is counted again
    w.restart(132.0)
    assert w.waited(132.4) == pytest.approx(0.4)
    late = 132.4 + SUSPENDED_PERIODS * 0.5  # exactly the limit: a late check, still counted
    assert w.waited(late) == pytest.approx(late - 132.0)
    with pytest.raises(ValueError, match="period_s"):
        WaitClock(0.0, 0.0)


def test_a_far_future_stamp_moves_no_progress() -> None:
    from uav_msgs_py.stepping import FrameProgress

    p = FrameProgress(("/a", "/b"), max_lead_ns=1000)
    assert p.handled("/a", 10**15) is None and p.latest["/a"] == 10**15  # no clock: the first one is not bounded
    p = FrameProgress(("/a", "/b"), max_lead_ns=1000)  # with the caller's clock, the first stamp is bounded too
    assert p.handled("/a", 10**15, now_ns=0) is None and p.latest["/a"] == -1
    assert p.handled("/a", 1000, now_ns=0) is None and p.handled("/b", 500, now_ns=0) == 500
    # then the stream's own latest: a backlog read before its /clock ticks still counts
    assert p.handled("/b", 1500, now_ns=0) == 1000 and p.handled("/b", 2600, now_ns=0) is None
    p = FrameProgress(("/a", "/b"), max_lead_ns=1000)
    assert p.handled("/a", 0) is None and p.handled("/b", 0) == 0
    assert p.handled("/a", 10**15) is None and p.latest["/a"] == 0  # a copy stamped 1e6 s ahead: not counted
    assert p.handled("/a", 1000) is None and p.handled("/b", 900) == 900
