"""The lockstep stepping rule of the graph, ROS-free: pair messages by stamp, hand out frames.

Every node of the graph matches its input streams by stamp (integer nanoseconds) and never by
arrival order across topics (DESIGN.md, "Stepping").  The rules, in one place:

* **Pairing**: a frame is complete when every stream has a value at the same stamp.
* **Order**: complete frames are handed out oldest first; a stamp at or before the last one
  handed out is *stale* and ignored.
* **Skipping**: handing out a stamp discards every older, incomplete one (real time skips a frame
  whose message was dropped; lockstep never has one, the world waits).
* **Duplicates**: a second value for the same stream and stamp is dropped (*first arrival
  wins*, :data:`DUPLICATE_RULE`).  The nodes decode and check every message before they put
  it, so the first *valid* message wins: a malformed or implausible copy never replaces it.
* **Lead**: with ``max_lead_ns`` set, a stamp more than that ahead of the caller's ``now_ns``
  (the node's clock), or more than that ahead of the last frame handed out, is dropped, so one
  message stamped far in the future can neither be paired nor move :attr:`StampSync.last_ns`,
  even when a foreign ``/clock`` publisher has moved the node's clock.
* **Bound**: at most ``max_pending`` stamps are held; a new stamp beyond that evicts the oldest
  pending one.

Every value the rules drop is reported to ``on_drop(stream, reason)`` with one of
:data:`DROP_REASONS`.  :class:`StampSync` implements the rules; the nodes only feed it decoded,
checked values and act on the frames it returns.

Flow control, for the consumers outside the lockstep loop (the TF node, run_all's evaluation,
the recorder): each acknowledges the stamp of the last frame it has completely handled
(:class:`FrameProgress` for a consumer of several streams), and the world publishes frame k only
once each has acknowledged frame k - :data:`DEFAULT_ACK_WINDOW` (:class:`AckGate`).  The world's
stall check leaves out the time the world itself was suspended (:class:`WaitClock`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from uav_msgs_py.params import ParamSpec

#: What a second value for the same stream and stamp does: it is dropped, the first is kept.
DUPLICATE_RULE = "first arrival wins"

#: Why the rules drop a value (the ``reason`` of ``on_drop``).
STALE = "stale"          # stamped at or before the last frame handed out
DUPLICATE = "duplicate"  # a second value for the same stream and stamp
FUTURE = "future stamp"  # stamped more than max_lead_ns ahead of the caller's clock
EVICTED = "evicted"      # held when max_pending newer stamps arrived
SKIPPED = "skipped"      # held at a stamp older than a frame handed out, never complete
DROP_REASONS = (STALE, DUPLICATE, FUTURE, EVICTED, SKIPPED)

#: ``on_drop(stream, reason)``: told of every value the rules drop.
DropHook = Callable[[str, str], None]

#: Stamps held at most by default (a frame is complete long before this many arrive).
DEFAULT_MAX_PENDING = 256

#: The lead rule's parameter, declared by every node but the world (whose replies may never
#: lead its own frame): how far an input's stamp may be ahead of the node's ``/clock``.  A
#: frame's messages arrive before its ``/clock`` tick, so a legitimate lead is a frame or two.
MAX_STAMP_LEAD = ParamSpec("max_stamp_lead_s", "double", 10.0,
                           "how far ahead of the node's /clock an input may be stamped (further: "
                           "dropped as a future stamp; at least MIN_LEAD_FRAMES frame periods)",
                           "s", 0.0, 1.0e6)

#: The lead rule never allows less than this many frame periods (where the node knows its period).
MIN_LEAD_FRAMES = 5


def lead_ns(max_stamp_lead_s: float, frame_period_s: float | None = None) -> int:
    """The lead bound, ns: ``max_stamp_lead_s``, at least :data:`MIN_LEAD_FRAMES` frame periods."""
    lead_s = max(max_stamp_lead_s, MIN_LEAD_FRAMES * (frame_period_s or 0.0))
    return int(round(lead_s * 1e9))


class StampSync:
    """Pair the messages of several streams by stamp and hand out complete frames in stamp order.

    Args:
        streams: the stream names; a frame is complete when each has a value.
        max_pending: the most stamps held at once (the oldest is evicted beyond it), at least 1.
        max_lead_ns: how far ahead of ``now_ns`` (:meth:`put`) a stamp may be, ns (None: no bound).
        on_drop: called as ``on_drop(stream, reason)`` for every value dropped by the rules
            (may be set later as the attribute :attr:`on_drop`).
        trust_clock: the caller's ``now_ns`` is its own (the world's frame in flight), not a
            ``/clock`` anyone may publish: the lead past the last frame handed out is then not
            checked.

    Raises:
        ValueError: for no streams, a repeated stream name, ``max_pending < 1`` or
            ``max_lead_ns < 0``.
    """

    def __init__(self, streams: Sequence[str], max_pending: int = DEFAULT_MAX_PENDING,
                 max_lead_ns: int | None = None, on_drop: DropHook | None = None,
                 trust_clock: bool = False) -> None:
        self.streams = tuple(streams)
        if not self.streams or len(set(self.streams)) != len(self.streams):
            raise ValueError(f"streams must be distinct names, at least one: {self.streams!r}")
        if max_pending < 1:
            raise ValueError(f"max_pending must be at least 1, got {max_pending}")
        if max_lead_ns is not None and max_lead_ns < 0:
            raise ValueError(f"max_lead_ns must be >= 0, got {max_lead_ns}")
        self.max_pending = max_pending
        self.max_lead_ns = max_lead_ns
        self.on_drop = on_drop
        self.trust_clock = trust_clock
        #: The stamp of the last frame handed out (-1 before the first).
        self.last_ns = -1
        self._pending: dict[int, dict[str, Any]] = {}

    def put(self, stream: str, stamp_ns: int, value: Any, now_ns: int | None = None) -> bool:
        """Hold ``value`` as ``stream``'s at ``stamp_ns``, unless a rule drops it.

        Args:
            stream: one of :attr:`streams`.
            stamp_ns: the message's stamp, ns.
            value: the decoded, checked message.
            now_ns: the caller's clock, ns, for the lead rule (None: not checked).

        Returns:
            True when the value is held; False when it is dropped (stale, a duplicate, or
            stamped too far ahead of ``now_ns``), which ``on_drop`` is told.

        Raises:
            KeyError: for a stream that is not one of :attr:`streams`.
        """
        if stream not in self.streams:
            raise KeyError(f"unknown stream {stream!r}; streams: {', '.join(self.streams)}")
        if stamp_ns <= self.last_ns:
            return self._dropped(stream, STALE)
        if self.max_lead_ns is not None and (
                (now_ns is not None and stamp_ns - now_ns > self.max_lead_ns)
                # ahead of the node's own progress too: a foreign /clock (rclpy cannot tell who
                # published it) must not let one far-future message through
                or (not self.trust_clock and self.last_ns >= 0 and stamp_ns - self.last_ns > self.max_lead_ns)):
            return self._dropped(stream, FUTURE)
        frame = self._pending.get(stamp_ns)
        if frame is None:
            if len(self._pending) >= self.max_pending:
                self._forget(min(self._pending), EVICTED)
            frame = self._pending[stamp_ns] = {}
        elif stream in frame:
            return self._dropped(stream, DUPLICATE)  # DUPLICATE_RULE: first arrival wins
        frame[stream] = value
        return True

    def _dropped(self, stream: str, reason: str) -> bool:
        if self.on_drop is not None:
            self.on_drop(stream, reason)
        return False

    def _forget(self, stamp_ns: int, reason: str | None) -> None:
        frame = self._pending.pop(stamp_ns)
        if reason is not None:
            for stream in frame:
                self._dropped(stream, reason)

    def _complete(self, stamp_ns: int) -> bool:
        return len(self._pending.get(stamp_ns, ())) == len(self.streams)

    def _hand_out(self, stamp_ns: int) -> tuple[int, dict[str, Any]]:
        frame = self._pending.pop(stamp_ns)
        self.last_ns = stamp_ns
        for old in [k for k in self._pending if k <= stamp_ns]:
            self._forget(old, SKIPPED)
        return stamp_ns, frame

    def pop_ready(self) -> list[tuple[int, dict[str, Any]]]:
        """Every complete frame newer than the last handed out, oldest first."""
        ready = sorted(s for s in self._pending if s > self.last_ns and self._complete(s))
        return [self._hand_out(s) for s in ready]

    def pop_next(self) -> tuple[int, dict[str, Any]] | None:
        """The oldest complete frame newer than the last handed out (or None); the rest wait."""
        ready = [s for s in self._pending if s > self.last_ns and self._complete(s)]
        return self._hand_out(min(ready)) if ready else None

    def pop_at(self, stamp_ns: int) -> dict[str, Any] | None:
        """The frame at exactly ``stamp_ns`` if it is complete (older ones are discarded), else None."""
        if stamp_ns <= self.last_ns or not self._complete(stamp_ns):
            return None
        return self._hand_out(stamp_ns)[1]

    def get(self, stamp_ns: int, stream: str) -> Any:
        """A pending value, or None."""
        return self._pending.get(stamp_ns, {}).get(stream)

    def has(self, stamp_ns: int, stream: str) -> bool:
        """Whether ``stream`` has a pending value at ``stamp_ns``."""
        return stream in self._pending.get(stamp_ns, {})

    def discard_through(self, stamp_ns: int) -> None:
        """Forget every pending stamp at or before ``stamp_ns`` (and treat them as stale from now).

        The caller consumed them (:meth:`get`), so ``on_drop`` is not told.
        """
        self.last_ns = max(self.last_ns, stamp_ns)
        for old in [k for k in self._pending if k <= stamp_ns]:
            self._forget(old, None)

    @property
    def pending(self) -> int:
        """How many stamps are held."""
        return len(self._pending)


# ============================================================================================
# Flow control: the consumers outside the lockstep loop acknowledge frames
# ============================================================================================

#: The world's window, frames: before it publishes frame k, every consumer that acknowledges
#: (:data:`uav_msgs_py.graph.ACK_KEYS`) must have acknowledged frame k - window.  A consumer then
#: never has more than about ``window`` frames outstanding, well below the depth of the writers'
#: and readers' queues (:data:`uav_msgs_py.qos.DATA_DEPTH`, 50 frames), so a KEEP_LAST queue can
#: never overwrite a frame it has not taken; and a consumer that keeps up (it handles a frame in
#: a fraction of the loop's period) is never waited for: the world waits only while a consumer
#: is more than ``window`` frames behind (descheduled, paused).
DEFAULT_ACK_WINDOW = 20


class AckGate:
    """The world's flow control: frame k goes out once every consumer has acknowledged frame k - window.

    A consumer acknowledges with the stamp of the last frame it has completely handled
    (cumulative: one acknowledgement covers every earlier frame).  The frames sent are
    recorded with :meth:`sent`; :meth:`may_send` tells whether the next one may go.

    Args:
        consumers: the consumers' names (the world uses their ack topics).
        window: how many frames a consumer may be behind, at least 1.

    Raises:
        ValueError: for ``window < 1`` or a repeated consumer.
    """

    def __init__(self, consumers: Sequence[str], window: int = DEFAULT_ACK_WINDOW) -> None:
        if window < 1:
            raise ValueError(f"window must be at least 1 frame, got {window}")
        if len(set(consumers)) != len(consumers):
            raise ValueError(f"consumers must be distinct: {tuple(consumers)!r}")
        self.window = window
        #: The stamp each consumer acknowledged last (-1: nothing yet).
        self.acked: dict[str, int] = dict.fromkeys(consumers, -1)
        self._sent: deque[int] = deque(maxlen=window)
        self._last_sent = -1

    def ack(self, consumer: str, stamp_ns: int) -> str | None:
        """Take ``consumer``'s acknowledgement of every frame up to ``stamp_ns``.

        Returns:
            None when taken; :data:`FUTURE` for a stamp after the last frame sent (no consumer
            can have handled it), :data:`STALE` for one not after the consumer's last (both
            ignored).

        Raises:
            KeyError: for a consumer that is not one of the gate's.
        """
        last = self.acked[consumer]
        if stamp_ns > self._last_sent:
            return FUTURE
        if stamp_ns <= last:
            return STALE
        self.acked[consumer] = stamp_ns
        return None

    def sent(self, stamp_ns: int) -> None:
        """Record that the frame stamped ``stamp_ns`` went out (stamps increase)."""
        self._sent.append(stamp_ns)
        self._last_sent = stamp_ns

    @property
    def required_ns(self) -> int | None:
        """The stamp every consumer must have acknowledged before the next frame goes (None:
        the first ``window`` frames need none)."""
        return self._sent[0] if len(self._sent) == self.window else None

    def lagging(self, stamp_ns: int | None = None) -> list[str]:
        """The consumers that have not acknowledged ``stamp_ns`` (default :attr:`required_ns`)."""
        need = self.required_ns if stamp_ns is None else stamp_ns
        return [] if need is None else [c for c, a in self.acked.items() if a < need]

    def may_send(self) -> bool:
        """Whether the next frame may go out now."""
        return not self.lagging()

    def all_acked(self) -> bool:
        """Whether every consumer has acknowledged the last frame sent (the run may end)."""
        return not self.lagging(self._last_sent)


class FrameProgress:
    """How far a consumer of several per-frame streams has got: the frame every stream has reached.

    For each stream the latest stamp handled (written, for the recorder) is kept; the progress
    is the smallest of them, -1 until every stream has one.  With ``max_lead_ns``, the lead rule
    of :class:`StampSync`: a stamp more than that ahead of its stream's latest, or a stream's
    first stamp more than that ahead of the caller's clock (``now_ns``), is not counted, so a
    copy stamped far in the future, the first of its stream too, acknowledges no frame nobody
    has handled (the message itself is still handled).  After the first, a stream's own latest
    is the reference: a consumer that catches up a backlog may read its frames before the
    ``/clock`` ticks that go with them.

    Args:
        streams: the streams (topics) the progress is over; none: the progress stays -1.
        max_lead_ns: how far ahead of its stream's latest (of the caller's clock, for the
            first) a stamp that counts may be, ns (None: any).
    """

    def __init__(self, streams: Sequence[str], max_lead_ns: int | None = None) -> None:
        self.latest: dict[str, int] = dict.fromkeys(streams, -1)
        self.max_lead_ns = max_lead_ns

    def handled(self, stream: str, stamp_ns: int, now_ns: int | None = None) -> int | None:
        """Note that ``stream`` has been handled up to ``stamp_ns``.

        Args:
            stream: the stream (topic) handled.
            stamp_ns: the stamp of the message handled, ns.
            now_ns: the caller's clock, ns, the lead rule's reference for a stream's first
                stamp (None: the first stamp is not bounded).

        Returns:
            The new progress when it moved, else None (also for a stream not followed).
        """
        last = self.latest.get(stream)
        if last is None or stamp_ns <= last:
            return None
        ref = last if last >= 0 else now_ns  # the first stamp: the caller's clock
        if self.max_lead_ns is not None and ref is not None and stamp_ns - ref > self.max_lead_ns:
            return None
        before = self.progress
        self.latest[stream] = stamp_ns
        now = self.progress
        return now if now > before else None

    @property
    def progress(self) -> int:
        """The stamp every stream has reached (-1 before, or without streams)."""
        return min(self.latest.values(), default=-1)


#: A gap between two of the stall checks longer than this many check periods is the process
#: itself not running (SIGSTOP, a suspended machine, a starved CPU), not a peer being late.
SUSPENDED_PERIODS = 4.0


class WaitClock:
    """Wall time spent waiting for peers, without the time this process itself did not run.

    The stall check calls :meth:`waited` every ``period_s``; when two calls are far further
    apart than that (:data:`SUSPENDED_PERIODS`), the process was suspended (SIGSTOP and SIGCONT)
    or starved, and the gap is not counted: the replies it could not read meanwhile are in its
    queue, and the executor hands them over after this check, so counting it would report a
    stall that is none.

    Args:
        period_s: the check period, s (> 0).
        now_s: the current wall time (monotonic), s.
    """

    def __init__(self, period_s: float, now_s: float) -> None:
        if period_s <= 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.period_s = period_s
        self.since_s = now_s
        self._last_check_s = now_s
        #: Wall seconds not counted (the process was not running), over the whole run.
        self.suspended_s = 0.0

    def restart(self, now_s: float) -> None:
        """Start a new wait (a frame was published, or held)."""
        self.since_s = now_s

    def waited(self, now_s: float) -> float:
        """The seconds waited so far, the gaps of a suspended process left out (the check)."""
        gap = now_s - self._last_check_s
        self._last_check_s = now_s
        if gap > SUSPENDED_PERIODS * self.period_s:
            credit = gap - self.period_s
            self.since_s = min(now_s, self.since_s + credit)
            self.suspended_s += credit
        return now_s - self.since_s
