"""The link between aircraft: which message of one UAV another hears, and when.

A UAV hears another's detections, navigation solution and gimbal state only through this
model (the scenario's ``comms`` section, :class:`uav_geoloc_sim.scenario.CommsConfig`).  Each
frame, for every message kind of :data:`MESSAGE_KINDS` and every ordered pair of aircraft
(sender ``i``, receiver ``j != i``):

1. **range gate** (:func:`link_in_range`): the pair is linked when the 3-D distance of the two
   aircraft at the sending frame is at most ``range_m``;
2. **drop** (:func:`delivery_mask`): one uniform draw ``u`` per kind and pair; the message
   survives when ``u >= drop_probability`` (so it is lost with that probability, independently
   of every other message);
3. **latency**: a surviving message is heard ``latency_frames`` frames after it was sent (a
   FIFO queue: the latency is the same for every message, so order is kept).

The draws are one ``(K, n, n)`` block per frame whatever is sent, so whether the link would
lose a message depends only on the seed and the frame, never on the traffic: two policies
compared on the same seed see the same link.  A UAV's own messages never pass through the
link.  An aircraft whose radio is down (``link_up`` false, e.g. a fault schedule) neither sends
nor hears.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_geoloc_sim.scenario import CommsConfig

BoolArray = NDArray[np.bool_]

#: The message kinds one aircraft relays to the others, in the order of the draws.
MESSAGE_KINDS: tuple[str, ...] = ("detections", "nav", "gimbal")


class Delivery(NamedTuple):
    """One message heard by one aircraft (a named tuple: several are made every frame).

    Attributes:
        sent_frame: the frame it was sent in (its measurements are of that frame).
        kind: one of the model's message kinds.
        sender, receiver: team indices of the two aircraft.
        payload: the message, as the sender gave it (not copied).
    """

    sent_frame: int
    kind: str
    sender: int
    receiver: int
    payload: Any


def link_in_range(p_ned_m: ArrayLike, range_m: float) -> BoolArray:
    """The range gate: which ordered pairs of aircraft are within link range, (n, 3) -> (n, n).

    Args:
        p_ned_m: the aircraft's positions, NED metres, shape (n, 3).
        range_m: the link range, metres (``inf``: unlimited).

    Returns:
        ``in_range[i, j]``: ``|p_i - p_j| <= range_m`` for ``i != j``; the diagonal is False
        (an aircraft does not message itself).
    """
    p = np.asarray(p_ned_m, dtype=float)
    n = p.shape[0]
    if math.isinf(range_m):
        out = np.ones((n, n), dtype=bool)
    else:
        diff = p[:, None, :] - p[None, :, :]
        out = np.einsum("ijk,ijk->ij", diff, diff) <= float(range_m) ** 2
    np.fill_diagonal(out, False)
    return out


def delivery_mask(in_range: BoolArray, u: NDArray[np.float64], drop_probability: float,
                  link_up: BoolArray | None = None) -> BoolArray:
    """Which messages survive the frame: in range, not dropped, both radios up, (K, n, n).

    Args:
        in_range: the range gate of :func:`link_in_range`, shape (n, n).
        u: uniform draws in [0, 1), shape (K, n, n) (one per kind and ordered pair).
        drop_probability: probability of losing each message.
        link_up: whether each aircraft's radio works, shape (n,) (``None``: all).

    Returns:
        ``ok[k, i, j]``: the message of kind k from i reaches j.
    """
    ok = in_range[None, :, :] & (u >= drop_probability)
    if link_up is not None:
        up = np.asarray(link_up, dtype=bool)
        ok &= (up[:, None] & up[None, :])[None, :, :]
    return ok


class CommsModel:
    """The simulated link of a team: range gate, drops and latency, seeded (module docstring).

    Args:
        cfg: range, drop probability and latency (the scenario's ``comms``).
        n_uavs: how many aircraft (at least 1).
        rng: the link's generator (``make_team_streams(...)[0]["comms"]``).
        kinds: the message kinds, in the order of the draws.

    Raises:
        ValueError: for fewer than one aircraft or no message kind.

    Attributes:
        stats: counts of messages ``sent`` (offered to another aircraft), ``delivered``,
            ``dropped`` (lost to the draw or a radio down) and ``out_of_range``.
    """

    def __init__(self, cfg: CommsConfig, n_uavs: int, rng: np.random.Generator,
                 kinds: Sequence[str] = MESSAGE_KINDS) -> None:
        if n_uavs < 1:
            raise ValueError(f"a link needs at least one aircraft, got n_uavs={n_uavs}")
        if not kinds:
            raise ValueError("a link needs at least one message kind")
        self.cfg = cfg
        self.n_uavs = int(n_uavs)
        self.kinds = tuple(kinds)
        self.rng = rng
        self.stats = {"sent": 0, "delivered": 0, "dropped": 0, "out_of_range": 0}
        self._queue: deque[tuple[int, Delivery]] = deque()
        self._last_frame: int | None = None
        self._kind_set = frozenset(self.kinds)
        # every other aircraft of each sender, and whether the link delivers every message sent
        # whatever its draws (unlimited range, no drop: ``u >= 0`` for every u in [0, 1))
        self._others = [[j for j in range(self.n_uavs) if j != i] for i in range(self.n_uavs)]
        self._perfect = math.isinf(cfg.range_m) and cfg.drop_probability <= 0.0

    @property
    def pending(self) -> int:
        """Messages sent and not yet delivered (in flight for the latency)."""
        return len(self._queue)

    def step(self, frame: int, p_ned_m: ArrayLike, outgoing: Mapping[str, Sequence[Any]],
             link_up: ArrayLike | None = None) -> list[Delivery]:
        """Send this frame's messages and return every message heard this frame.

        Call once per frame, frames increasing.  The draws of the frame are taken whatever is
        sent (module docstring).

        Args:
            frame: the frame index.
            p_ned_m: the aircraft's positions this frame, NED metres, shape (n, 3).
            outgoing: for each kind, one entry per sender: its message, or ``None`` when it
                sends none this frame; a kind left out sends nothing.
            link_up: whether each aircraft's radio works this frame, shape (n,) (``None``: all).

        Returns:
            The deliveries due this frame (sent ``latency_frames`` frames ago), in the order
            sent: by frame, kind, sender, receiver.

        Raises:
            ValueError: for a frame not after the previous one, a kind the model does not
                know, or shapes that do not match the team.
        """
        if self._last_frame is not None and frame <= self._last_frame:
            raise ValueError(f"comms frames must increase: frame {frame} after {self._last_frame}")
        self._last_frame = int(frame)
        n = self.n_uavs
        p = np.asarray(p_ned_m, dtype=float)
        if p.shape != (n, 3):
            raise ValueError(f"positions must have shape ({n}, 3), got {p.shape}")
        if not self._kind_set.issuperset(outgoing):
            unknown = set(outgoing) - self._kind_set
            raise ValueError(f"unknown message kinds {sorted(unknown)}; the link carries {self.kinds}")
        u = self.rng.random((len(self.kinds), n, n))
        up = None if link_up is None else np.asarray(link_up, dtype=bool)
        # a perfect link with every radio up: every message reaches every other aircraft (the
        # masks below would be all true off the diagonal), so they are not built
        perfect = self._perfect and up is None
        in_range_l: list[list[bool]] = []
        ok_l: list[list[list[bool]]] = []
        if not perfect:
            in_range = link_in_range(p, self.cfg.range_m)
            ok = delivery_mask(in_range, u, self.cfg.drop_probability, up)
            in_range_l, ok_l = in_range.tolist(), ok.tolist()  # Python lists: cheaper to read one by one
        sent_frame = int(frame)
        due = sent_frame + self.cfg.latency_frames
        # due now with nothing in flight (no latency): heard at once, in the order sent
        out: list[Delivery] = []
        now: list[Delivery] | None = out if due <= sent_frame and not self._queue else None
        queue = self._queue
        sent = out_of_range = dropped = 0
        for k, kind in enumerate(self.kinds):
            msgs = outgoing.get(kind)
            if msgs is None:
                continue
            if len(msgs) != n:
                raise ValueError(f"outgoing[{kind!r}] needs one entry per aircraft ({n}), got {len(msgs)}")
            for i, payload in enumerate(msgs):
                if payload is None:
                    continue
                if perfect:
                    others = self._others[i]
                    sent += len(others)
                    if now is not None:
                        now += [Delivery(sent_frame, kind, i, j, payload) for j in others]
                    else:
                        queue += [(due, Delivery(sent_frame, kind, i, j, payload)) for j in others]
                    continue
                in_range_i, ok_i = in_range_l[i], ok_l[k][i]
                for j in range(n):
                    if j == i:
                        continue
                    sent += 1
                    if not in_range_i[j]:
                        out_of_range += 1
                    elif not ok_i[j]:
                        dropped += 1
                    elif now is not None:
                        now.append(Delivery(sent_frame, kind, i, j, payload))
                    else:
                        queue.append((due, Delivery(sent_frame, kind, i, j, payload)))
        stats = self.stats
        stats["sent"] += sent
        stats["out_of_range"] += out_of_range
        stats["dropped"] += dropped
        while self._queue and self._queue[0][0] <= frame:
            out.append(self._queue.popleft()[1])
        stats["delivered"] += len(out)
        return out


def heard_by(deliveries: Sequence[Delivery], receiver: int) -> dict[str, list[Delivery]]:
    """The deliveries one aircraft hears, by kind (each list in the order sent).

    Args:
        deliveries: what :meth:`CommsModel.step` returned.
        receiver: the aircraft's team index.

    Returns:
        ``{kind: [Delivery, ...]}`` for the kinds it heard anything of.
    """
    return heard_by_each(deliveries, receiver + 1)[receiver] if receiver >= 0 else {}


def heard_by_each(deliveries: Sequence[Delivery], n_uavs: int) -> list[dict[str, list[Delivery]]]:
    """:func:`heard_by` of every aircraft ``0 .. n_uavs - 1``, in one pass over the deliveries.

    Args:
        deliveries: what :meth:`CommsModel.step` returned.
        n_uavs: how many aircraft (a delivery to another index is nobody's here).

    Returns:
        Per aircraft, ``{kind: [Delivery, ...]}`` for the kinds it heard anything of.
    """
    out: list[dict[str, list[Delivery]]] = [{} for _ in range(n_uavs)]
    for d in deliveries:
        if 0 <= d.receiver < n_uavs:
            out[d.receiver].setdefault(d.kind, []).append(d)
    return out


#: One outage of an aircraft's radio: its team index and the sim-time window ``[start_s, end_s)``.
Outage = tuple[int, float, float]


def parse_outages(spec: str | Sequence[str], names: Sequence[str]) -> list[Outage]:
    """A fault schedule ``'uav1:10-20,uav0:30-35'`` (or a list of items) -> outages by team index.

    Args:
        spec: comma-separated ``<uav>:<start_s>-<end_s>`` items (sim seconds, start < end).
        names: the team's UAV tokens, by team index.

    Returns:
        ``[(index, start_s, end_s), ...]`` in the given order.

    Raises:
        ValueError: naming the item that is not ``uav:start-end`` with a known UAV and start < end,
            or for any item when the team is one UAV (it has no link: run_all and the pipeline
            refuse ``--link-down`` so).
    """
    items = [i.strip() for i in spec.split(",") if i.strip()] if isinstance(spec, str) else list(spec)
    if items and len(names) < 2:
        raise ValueError("the run has no link (a team of two or more UAVs has)")
    out: list[Outage] = []
    for item in items:
        uav, sep, window = item.partition(":")
        start, dash, end = window.partition("-")
        try:
            t0, t1 = float(start), float(end)
        except ValueError:
            t0 = t1 = math.nan
        if not sep or not dash or uav not in names or not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
            raise ValueError(f"link outage {item!r} is not '<uav>:<start_s>-<end_s>' with a UAV of {list(names)} "
                             "and start < end")
        out.append((list(names).index(uav), t0, t1))
    return out


def link_up_at(outages: Sequence[Outage], n_uavs: int, t_s: float) -> BoolArray | None:
    """Whether each aircraft's radio works at ``t_s`` under ``outages`` (None: every one, no outage).

    Args:
        outages: from :func:`parse_outages`.
        n_uavs: the team's size.
        t_s: the frame time, s.

    Returns:
        ``(n,)`` bools, False for an aircraft inside one of its outage windows ``[start, end)``.
    """
    if not outages:
        return None
    up = np.ones(n_uavs, dtype=bool)
    for k, t0, t1 in outages:
        if t0 <= t_s < t1:
            up[k] = False
    return up
