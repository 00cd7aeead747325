"""Per-frame cost of the tracks conversion (TrackArrays <-> PointCloud2), in microseconds.

``run()`` times, for 5 tracks (the paper's scenario) and 1000 tracks (a scale-out check):

* ``to_msg``: :func:`uav_msgs_py.wire.writers.tracks_to_msg` (validation, NED -> ENU, pack);
* ``from_msg``: :func:`uav_msgs_py.wire.readers.tracks_from_msg` (validation, unpack, ENU -> NED)
  of the message just built (its PointFields are the cached ones: the layout check is a
  pointer comparison), ``from_received_msg`` of the same message after CDR (a subscriber's
  copy: every PointField is compared by value), and ``from_rosbags_msg`` of the rosbags
  message of the same bytes (what a bag reader decodes: numpy data, rosbags PointFields);
* ``cdr``: ``rclpy.serialization`` serialise + deserialise of the cloud, what the middleware
  adds on a real topic (for scale; not part of the conversion);
* ``round_trip``: ``to_msg + from_received_msg``, the conversion cost of one edge;
* ``bytes``: the cloud's payload size.

Each figure is the best of several repeats of a timed loop (the least-disturbed measurement),
in microseconds per call.  No rclpy.init is needed.
"""

from __future__ import annotations

import timeit
from collections.abc import Callable
from functools import partial

import numpy as np

from uav_msgs_py.geometry.states import TrackArrays
from uav_msgs_py.wire.readers import tracks_from_msg
from uav_msgs_py.wire.writers import tracks_to_msg

SIZES = (5, 1000)


def _tracks(n: int, seed: int = 0) -> TrackArrays:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 5, 5))
    return TrackArrays(
        t_s=12.3,
        ids=np.arange(n, dtype=np.int64),
        x=rng.normal(size=(n, 5)) * 100.0,
        P=A @ A.transpose(0, 2, 1) + np.eye(5),
        last_seen_s=rng.uniform(0.0, 12.3, n),
    )


def _best_us(func: Callable[[], object], budget_s: float = 0.02, repeat: int = 5) -> float:
    """Best-of-``repeat`` time per call in microseconds; each repeat runs about ``budget_s``."""
    timer = timeit.Timer(func)
    per_call_s = timer.timeit(number=20) / 20  # calibration (also warms caches)
    number = max(1, int(budget_s / max(per_call_s, 1e-9)))
    return min(timer.repeat(repeat=repeat, number=number)) / number * 1e6


def _cdr_round_trip(msg: object) -> object:
    from rclpy.serialization import deserialize_message, serialize_message

    return deserialize_message(serialize_message(msg), type(msg))


def _rosbags_copy(msg: object) -> object:
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(serialize_message(msg), "sensor_msgs/msg/PointCloud2")


def run() -> dict:
    """Time the tracks conversions for 5 and 1000 tracks.

    Returns:
        ``{"tracks_5": {...}, "tracks_1000": {...}}``, each with ``to_msg_us``,
        ``from_msg_us``, ``from_received_msg_us``, ``from_rosbags_msg_us``, ``round_trip_us``, ``cdr_us`` and
        ``bytes``; plus ``"exact"``: True
        when every benchmarked round trip returned bit-identical arrays.
    """
    out: dict = {}
    exact = True
    for n in SIZES:
        tracks = _tracks(n)
        msg = tracks_to_msg(tracks)
        back = tracks_from_msg(msg)
        exact &= bool(np.array_equal(back.x, tracks.x) and np.array_equal(back.P, tracks.P))
        to_us = _best_us(partial(tracks_to_msg, tracks))
        from_us = _best_us(partial(tracks_from_msg, msg))
        received = _cdr_round_trip(msg)  # new PointField objects, as a subscriber sees them
        from_rx_us = _best_us(partial(tracks_from_msg, received))
        from_bag_us = _best_us(partial(tracks_from_msg, _rosbags_copy(msg)))
        cdr_us = _best_us(partial(_cdr_round_trip, msg))
        out[f"tracks_{n}"] = {
            "n": n,
            "to_msg_us": round(to_us, 1),
            "from_msg_us": round(from_us, 1),
            "from_received_msg_us": round(from_rx_us, 1),
            "from_rosbags_msg_us": round(from_bag_us, 1),
            "round_trip_us": round(to_us + from_rx_us, 1),
            "cdr_us": round(cdr_us, 1),
            "bytes": len(msg.data),
        }
    out["exact"] = exact
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
