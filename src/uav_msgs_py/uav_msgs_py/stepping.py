"""The lockstep stepping rule of the graph, ROS-free: pair messages by stamp, hand out frames.

Every node of the graph matches its input streams by stamp (integer nanoseconds) and never by
arrival order across topics (DESIGN.md, "Stepping").  The rules, in one place:

* **Pairing**: a frame is complete when every stream has a value at the same stamp.
* **Order**: complete frames are handed out oldest first; a stamp at or before the last one
  handed out is *stale* and ignored.
* **Skipping**: handing out a stamp discards every older, incomplete one (real time skips a frame
  whose message was dropped; lockstep never has one, the world waits).
* **Duplicates**: a second value for the same stream and stamp replaces the first (*last arrival
  wins*, :data:`DUPLICATE_RULE`).
* **Bound**: at most ``max_pending`` stamps are held; a new stamp beyond that evicts the oldest
  pending one.

:class:`StampSync` implements the rules; the nodes only feed it decoded values and act on the
frames it returns.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: What a second value for the same stream and stamp does: it replaces the first.
DUPLICATE_RULE = "last arrival wins"

#: Stamps held at most by default (a frame is complete long before this many arrive).
DEFAULT_MAX_PENDING = 256


class StampSync:
    """Pair the messages of several streams by stamp and hand out complete frames in stamp order.

    Args:
        streams: the stream names; a frame is complete when each has a value.
        max_pending: the most stamps held at once (the oldest is evicted beyond it), at least 1.

    Raises:
        ValueError: for no streams, a repeated stream name or ``max_pending < 1``.
    """

    def __init__(self, streams: Sequence[str], max_pending: int = DEFAULT_MAX_PENDING) -> None:
        self.streams = tuple(streams)
        if not self.streams or len(set(self.streams)) != len(self.streams):
            raise ValueError(f"streams must be distinct names, at least one: {self.streams!r}")
        if max_pending < 1:
            raise ValueError(f"max_pending must be at least 1, got {max_pending}")
        self.max_pending = max_pending
        #: The stamp of the last frame handed out (-1 before the first).
        self.last_ns = -1
        self._pending: dict[int, dict[str, Any]] = {}

    def put(self, stream: str, stamp_ns: int, value: Any) -> bool:
        """Hold ``value`` as ``stream``'s at ``stamp_ns``.

        Args:
            stream: one of :attr:`streams`.
            stamp_ns: the message's stamp, ns.
            value: the decoded message.

        Returns:
            False when the stamp is stale (at or before :attr:`last_ns`) and the value ignored.

        Raises:
            KeyError: for a stream that is not one of :attr:`streams`.
        """
        if stream not in self.streams:
            raise KeyError(f"unknown stream {stream!r}; streams: {', '.join(self.streams)}")
        if stamp_ns <= self.last_ns:
            return False
        frame = self._pending.get(stamp_ns)
        if frame is None:
            if len(self._pending) >= self.max_pending:
                del self._pending[min(self._pending)]
            frame = self._pending[stamp_ns] = {}
        frame[stream] = value  # DUPLICATE_RULE: last arrival wins
        return True

    def _complete(self, stamp_ns: int) -> bool:
        return len(self._pending.get(stamp_ns, ())) == len(self.streams)

    def _hand_out(self, stamp_ns: int) -> tuple[int, dict[str, Any]]:
        frame = self._pending.pop(stamp_ns)
        self.last_ns = stamp_ns
        for old in [k for k in self._pending if k <= stamp_ns]:
            del self._pending[old]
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
        """Forget every pending stamp at or before ``stamp_ns`` (and treat them as stale from now)."""
        self.last_ns = max(self.last_ns, stamp_ns)
        for old in [k for k in self._pending if k <= stamp_ns]:
            del self._pending[old]

    @property
    def pending(self) -> int:
        """How many stamps are held."""
        return len(self._pending)
