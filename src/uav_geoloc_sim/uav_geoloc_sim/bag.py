"""Bags of the graph without ROS: write CDR messages to rosbag2/MCAP, read them back as numpy.

This module imports no rclpy and no message package: it works on serialised CDR bytes (what a
raw subscription delivers) and on the message objects rosbags deserialises (other classes than
rclpy's, same field names), with the ROS 2 Jazzy typestore of rosbags.

Writing (:class:`BagWriter`, used by ``bringup.recorder``)
    A rosbag2 bag, format version 9, MCAP storage: ``DIR/metadata.yaml`` and ``DIR/DIR.mcap``
    with the message definitions and RIHS01 type hashes of the Jazzy typestore (the hashes are
    those of the ROS wheels' type descriptions).  Messages stream to disk: rosbags keeps one
    MCAP chunk (at most 1 MiB) in memory, and :meth:`BagWriter.checkpoint` closes the pending
    chunk and flushes it, so a recorder that checkpoints every second and is then SIGKILLed
    leaves a file whose complete chunks are still readable (:func:`iter_raw` salvages them).
    Each message is stamped (MCAP log time) with the stamp it carries, sim time in this graph:
    ``header.stamp`` for stamped types, ``clock`` for rosgraph_msgs/Clock, the first marker's
    ``header.stamp`` for a MarkerArray (:func:`uav_msgs_py.wire.cdr.stamp_ns_from_cdr`); a
    message with no stamp gets the receive time the caller passes.

Reading (:func:`iter_raw`, :func:`iter_messages`, :func:`read_run`)
    A closed bag is read with rosbags' ``AnyReader``; a bag without ``metadata.yaml`` (its
    recorder was killed), or one that ``AnyReader`` cannot open (a corrupt ``metadata.yaml``,
    an ``.mcap`` cut short: :func:`salvage_reason` says why), is read from its ``.mcap`` with
    the ``mcap`` package's linear reader, up to the last complete record.  :func:`read_run` aligns one UAV's streams by header stamp
    into per-frame numpy arrays in the cores' frames (NED) and the scorer's record
    (:class:`uav_geoloc_sim.scoring.RunRecord`).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Collection, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from uav_msgs_py import topics
from uav_msgs_py.geometry.states import TargetTruth, TrackArrays
from uav_msgs_py.wire import readers, values
from uav_msgs_py.wire.cdr import stamp_ns_from_cdr

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

    from uav_geoloc_sim.scoring import RunRecord

FloatArray = NDArray[np.float64]

#: The typestore of every bag of this project.
STORE = Stores.ROS2_JAZZY

#: rosbag2 format version written (the newest; what Jazzy's ``ros2 bag`` writes).
BAG_VERSION: Literal[9] = 9

_NS_PER_S = 1_000_000_000


class BagError(Exception):
    """A bag cannot be written or read as asked; the message says what to change."""


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The rosbags typestore of ROS 2 Jazzy (cached)."""
    return get_typestore(STORE)


# ============================================================================================
# Writing
# ============================================================================================


@dataclass(frozen=True)
class TopicSpec:
    """One topic of a bag: its name, ROS 2 type and the QoS its publishers offer.

    ``offered_qos`` goes into ``metadata.yaml`` and the MCAP channel (``ros2 bag play`` offers
    it again on replay, which matters for latched topics).
    """

    name: str
    msgtype: str
    offered_qos: tuple[Qos, ...] = ()


class BagWriter:
    """Stream CDR messages into a new rosbag2 bag in MCAP storage (rosbags' ``Writer``).

    Every topic gets its connection when the writer opens, so ``ros2 bag info`` lists topics
    that carried no message too.  Use as a context manager, or call :meth:`close` (idempotent)
    in a ``finally``.

    Args:
        path: the bag directory to create (``DIR/metadata.yaml``, ``DIR/DIR.mcap``).  An
            existing empty directory is replaced; anything else there is refused.
        topic_specs: the topics to record.
        custom_data: string pairs for ``metadata.yaml``'s ``custom_data`` (scenario, seed, ...).

    Raises:
        BagError: when the directory exists and is not empty, a type is not in the Jazzy
            typestore, or a topic is listed twice.
    """

    def __init__(self, path: str | Path, topic_specs: Iterable[TopicSpec],
                 custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        specs = list(topic_specs)
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise BagError(f"topics listed twice: {sorted({n for n in names if names.count(n) > 1})}")
        store = typestore()
        unknown = sorted({s.msgtype for s in specs if s.msgtype not in store.fielddefs})
        if unknown:
            raise BagError(f"message types not in the {STORE.name} typestore: {unknown}")
        if self.path.exists():
            if self.path.is_dir() and not any(self.path.iterdir()):
                self.path.rmdir()
            else:
                raise BagError(f"{self.path} exists and is not an empty directory; "
                               "choose a new bag directory (a bag is never overwritten)")
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(str(key), str(value))
        self._writer.open()
        self._conns = {}
        self._types: dict[str, str] = {}
        try:
            for s in specs:
                self._conns[s.name] = self._writer.add_connection(
                    s.name, s.msgtype, typestore=store, offered_qos_profiles=list(s.offered_qos))
                self._types[s.name] = s.msgtype
        except Exception:
            self._writer.close()
            raise
        self.counts: dict[str, int] = dict.fromkeys(names, 0)
        self.closed = False

    @property
    def mcap_path(self) -> Path:
        """The ``.mcap`` file inside the bag directory."""
        return self.path / f"{self.path.name}.mcap"

    def write(self, topic: str, data: bytes | memoryview, receive_time_ns: int) -> int:
        """Append one serialised message; returns the timestamp (ns) it was logged with.

        Raises:
            BagError: for a topic the bag was not opened with, or after :meth:`close`.
        """
        if self.closed:
            raise BagError(f"bag {self.path} is closed")
        conn = self._conns.get(topic)
        if conn is None:
            raise BagError(f"topic {topic!r} is not in bag {self.path}; known: {sorted(self._conns)}")
        stamp = stamp_ns_from_cdr(self._types[topic], data)
        t_ns = int(receive_time_ns) if stamp is None else stamp
        self._writer.write(conn, t_ns, data)
        self.counts[topic] += 1
        return t_ns

    def checkpoint(self) -> None:
        """Put everything written so far on disk: close the pending MCAP chunk and flush.

        After a checkpoint, a process killed without :meth:`close` leaves a ``.mcap`` whose
        messages up to the checkpoint are readable with :func:`iter_raw` (no summary, no
        ``metadata.yaml``).  Cheap (one chunk record); the recorder calls it about once a second.
        """
        storage = getattr(self._writer, "storage", None)
        if self.closed or storage is None:
            return
        chunk = getattr(storage, "chunk", None)
        close_chunk = getattr(storage, "close_chunk", None)
        if chunk is not None and close_chunk is not None and chunk.bio.tell():
            close_chunk()
        bio = getattr(storage, "bio", None)
        if bio is not None:
            bio.flush()

    def close(self) -> dict[str, int]:
        """Write the MCAP summary and ``metadata.yaml`` (idempotent); returns messages per topic."""
        if not self.closed:
            self.closed = True
            self._writer.close()
        return dict(self.counts)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ============================================================================================
# Reading raw messages
# ============================================================================================


def _check_bag_dir(path: Path) -> None:
    if not path.exists():
        raise BagError(f"no bag at {path}")
    if not path.is_dir():
        raise BagError(f"{path} is not a bag directory (a rosbag2 bag is a directory)")


def _mcap_files(path: Path) -> list[Path]:
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise BagError(f"{path} holds neither metadata.yaml nor a .mcap file")
    return files


def is_closed(path: str | Path) -> bool:
    """True when the bag was closed by its writer (``metadata.yaml`` present)."""
    return (Path(path) / "metadata.yaml").is_file()


def salvage_reason(path: str | Path) -> str | None:
    """Why a bag must be salvaged from its ``.mcap`` rather than read whole, or None when
    rosbags' ``AnyReader`` opens it.

    Args:
        path: the bag directory.

    Returns:
        ``'no metadata.yaml (its recorder did not close it)'``, ``'AnyReader cannot open it:
        ...'`` (a corrupt ``metadata.yaml``, an ``.mcap`` cut short), or None.

    Raises:
        BagError: when ``path`` is not a bag directory.
    """
    p = Path(path)
    _check_bag_dir(p)
    if not is_closed(p):
        return "no metadata.yaml (its recorder did not close it)"
    from rosbags.highlevel import AnyReader

    try:
        with AnyReader([p], default_typestore=typestore()):
            return None
    except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds for a damaged bag
        text = " ".join(str(exc).split())
        return f"AnyReader cannot open it: {type(exc).__name__}: {text[:200]}"


def iter_raw(path: str | Path, topic_names: Collection[str] | None = None
             ) -> Iterator[tuple[str, str, int, bytes]]:
    """Every message of a bag as ``(topic, type, timestamp_ns, cdr_bytes)``, in time order.

    A closed bag is read with rosbags' ``AnyReader``; a bag without ``metadata.yaml`` (its
    writer was killed) is read linearly from its ``.mcap`` files up to the last complete
    record, then sorted by timestamp.

    Args:
        path: the bag directory.
        topic_names: only these topics (``None``: all).

    Raises:
        BagError: when ``path`` is not a bag.
    """
    p = Path(path)
    wanted = None if topic_names is None else set(topic_names)
    if salvage_reason(p) is None:
        from rosbags.highlevel import AnyReader

        with AnyReader([p], default_typestore=typestore()) as reader:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            if not conns:
                return
            for conn, t_ns, raw in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, int(t_ns), bytes(raw)
        return
    salvaged: list[tuple[str, str, int, bytes]] = []
    for f in _mcap_files(p):
        salvaged.extend(_salvage_mcap(f, wanted))
    salvaged.sort(key=lambda m: m[2])
    yield from salvaged


def _salvage_mcap(path: Path, wanted: set[str] | None) -> list[tuple[str, str, int, bytes]]:
    """The complete messages of an MCAP file that may lack its summary or be cut short."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    out: list[tuple[str, str, int, bytes]] = []
    with path.open("rb") as fh:
        reader = NonSeekingReader(fh)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if wanted is not None and channel.topic not in wanted:
                    continue
                msgtype = schema.name if schema is not None else ""
                out.append((channel.topic, msgtype, int(message.log_time), bytes(message.data)))
        except (McapError, EOFError, struct.error, ValueError):
            pass  # the file ends inside a record: keep what was complete
    return out


def deserialize(raw: bytes | memoryview, msgtype: str) -> Any:
    """CDR bytes -> a rosbags message object of the Jazzy typestore, tolerating trailing bytes.

    ``rosbags`` refuses a buffer longer than the message plus 3 bytes of padding.  Bytes from
    a raw subscription are exact, but ``rclpy.serialization.serialize_message`` returns
    rmw_fastrtps' *estimated* size, up to 8 (uninitialised) bytes more than the message for
    types that end in an empty float64 sequence (JointState's ``velocity``/``effort``); such
    buffers are decoded up to the end of the message.

    Raises:
        BagError: when the bytes do not decode as ``msgtype``.
    """
    from rosbags.serde import SerdeError

    store = typestore()
    try:
        return store.deserialize_cdr(raw, msgtype)
    except SerdeError as exc:
        if "size mismatch" not in str(exc):
            raise BagError(f"cannot decode a {msgtype}: {exc}") from None
    msgdef = store.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if bytes(raw[1:2]) == b"\x01" else msgdef.deserialize_cdr_be
    message, _ = func(memoryview(raw)[4:], 0, msgdef.cls, store)
    return message


def iter_messages(path: str | Path, topic_names: Collection[str] | None = None
                  ) -> Iterator[tuple[str, int, Any]]:
    """Every message of a bag deserialised with the Jazzy typestore: ``(topic, t_ns, msg)``.

    The message objects are rosbags' classes: the field names of the ROS message, arrays as
    numpy (``PointCloud2.data`` is a ``uint8`` array).
    """
    for topic, msgtype, t_ns, raw in iter_raw(path, topic_names):
        yield topic, t_ns, deserialize(raw, msgtype)


def topic_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic in a bag (every topic of a closed bag, zeros included)."""
    p = Path(path)
    if salvage_reason(p) is None:
        from rosbags.highlevel import AnyReader

        with AnyReader([p], default_typestore=typestore()) as reader:
            counts: dict[str, int] = {}
            for c in reader.connections:
                counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
            return counts
    counts = {}
    for topic, _, _, _ in iter_raw(p):
        counts[topic] = counts.get(topic, 0) + 1
    return counts


def custom_data(path: str | Path) -> dict[str, str]:
    """``custom_data`` of a closed bag's ``metadata.yaml`` (empty when absent or unreadable)."""
    meta = Path(path) / "metadata.yaml"
    if not meta.is_file():
        return {}
    import yaml

    try:
        doc = yaml.safe_load(meta.read_text(errors="replace"))
    except yaml.YAMLError:
        return {}
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    data = info.get("custom_data") if isinstance(info, dict) else None
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


# ============================================================================================
# Decoding: the readers of uav_msgs_py.wire (the same for rclpy and rosbags messages)
# ============================================================================================


def stamp_ns(header: Any) -> int:
    """Integer nanoseconds of a ``std_msgs/Header``'s stamp (validated as the readers do).

    Raises:
        MalformedMessageError: on an invalid stamp (:func:`uav_msgs_py.wire.values.stamp_ns`).
    """
    return values.stamp_ns(header.stamp)


def _odometry_position(msg: Any) -> FloatArray:
    """The NED position (3,) of ``/<uav>/truth`` or ``/<uav>/nav`` (validated as a whole)."""
    return readers.nav_from_msg(msg).p_ned_m


def _point(msg: Any) -> FloatArray:
    """The NED point (3,) of a ``geometry_msgs/PointStamped`` in ``map``."""
    return readers.point_from_msg(msg)[1]


def _gimbal_usable(msg: Any) -> bool:
    """The usable flag of ``/<uav>/gimbal/joint_states``."""
    return readers.gimbal_from_msg(msg).usable


# ============================================================================================
# One UAV's run, aligned by stamp
# ============================================================================================


@dataclass
class BagRun:
    """One UAV's recorded run, aligned by header stamp: its :class:`RunRecord` and the rest.

    A frame is a stamp that has both a ``/<uav>/tracks`` and a ``/world/targets`` message; the
    other streams fill in at the same stamp (NaN, or ``False``, where a stream has no message).
    Every frame goes through the scorer's :class:`~uav_geoloc_sim.scoring.RecordBuilder`, the
    same as the pipeline's frames: ``record`` is what the pipeline builds with ``record=True``
    and is scored by the same functions; a frame in which a target lacks a track or truth is
    kept (NaN there) but not scored (``record.scored``).

    Attributes:
        record: the per-frame record (targets ordered by id, the ids of ``/world/targets``):
            ``t_s`` (``stamp_ns / 1e9``), ``x_est``, ``P_diag``, ``p_true_ne_m``,
            ``detected``, ``usable`` (True where no joint_states), ``uav_ned_m`` (from
            ``/<uav>/truth``), ``poi_ned_m``, ``goal_ned_m``; read through the properties of
            the same names.
        stamps_ns: frame stamps (F,), integer nanoseconds.
        P: full track covariances (F, n, 5, 5).
        last_seen_s: each track's last measurement time (F, n).
        v_true_ne_mps: true target velocities (F, n, 2).
        nav_ned_m: the navigation solution's position (F, 3), from ``/<uav>/nav``.
        counts: messages per topic read (the topics of :func:`run_topics`).
        unmatched: messages of the aligned streams whose stamp is not a frame, per topic.
        metadata: the bag's ``custom_data``.
        salvaged: why the bag was salvaged from its ``.mcap`` (:func:`salvage_reason`), or
            ``''`` for a bag read whole.
    """

    record: RunRecord
    stamps_ns: NDArray[np.int64]
    P: FloatArray
    last_seen_s: FloatArray
    v_true_ne_mps: FloatArray
    nav_ned_m: FloatArray
    counts: dict[str, int] = field(default_factory=dict)
    unmatched: dict[str, int] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)
    salvaged: str = ""

    @property
    def frames(self) -> int:
        """Frames read (scored or not)."""
        return int(self.stamps_ns.shape[0])

    @property
    def frame_period_s(self) -> float:
        """The median spacing of the frame stamps (NaN with fewer than two frames)."""
        return _median_period_s(self.stamps_ns)

    t_s = property(lambda self: self.record.t_s, doc="Frame times (F,).")
    ids = property(lambda self: self.record.ids, doc="Target ids (n,), sorted.")
    x_est = property(lambda self: self.record.x_est, doc="Track states (F, n, 5).")
    P_diag = property(lambda self: self.record.P_diag, doc="Track variances (F, n, 5).")
    p_true_ne_m = property(lambda self: self.record.p_true_ne_m, doc="True target north/east (F, n, 2).")
    detected = property(lambda self: self.record.detected, doc="Detected in a usable frame (F, n).")
    usable = property(lambda self: self.record.usable, doc="The gimbal's usable flag (F,).")
    uav_ned_m = property(lambda self: self.record.uav_ned_m, doc="The UAV's true position (F, 3).")
    poi_ned_m = property(lambda self: self.record.poi_ned_m, doc="The point of interest (F, 3).")
    goal_ned_m = property(lambda self: self.record.goal_ned_m, doc="The planner's goal (F, 3).")

    def history(self) -> RunRecord:
        """The run's :class:`~uav_geoloc_sim.scoring.RunRecord` (``pipeline.History``)."""
        return self.record


def _median_period_s(stamps_ns: NDArray[np.int64]) -> float:
    if stamps_ns.shape[0] < 2:
        return math.nan
    return float(np.median(np.diff(stamps_ns))) / _NS_PER_S


def run_topics(uav: str = topics.DEFAULT_UAV) -> dict[str, str]:
    """The topics :func:`read_run` reads, by role: ``{'tracks': '/uav0/tracks', ...}``."""
    return {
        "targets": topics.WORLD_TARGETS_TOPIC,
        "tracks": topics.tracks_topic(uav),
        "truth": topics.truth_topic(uav),
        "nav": topics.nav_topic(uav),
        "detections": topics.detections_topic(uav),
        "gimbal": topics.gimbal_joint_states_topic(uav),
        "poi": topics.point_of_interest_topic(uav),
        "goal": topics.goal_topic(uav),
    }


_DECODERS: dict[str, Any] = {
    "targets": readers.targets_from_msg,
    "tracks": readers.tracks_from_msg,
    "truth": _odometry_position,
    "nav": _odometry_position,
    "detections": readers.detection_ids_from_msg,
    "gimbal": _gimbal_usable,
    "poi": _point,
    "goal": _point,
}


def read_run(path: str | Path, uav: str = topics.DEFAULT_UAV) -> BagRun:
    """Read one UAV's run from a bag into per-frame arrays and its record (see :class:`BagRun`).

    Args:
        path: the bag directory (closed, or salvaged when its recorder was killed).
        uav: the UAV namespace token.

    Returns:
        The run; its record's frame period is the median stamp spacing, else the bag's
        ``dt_s`` custom data, else 0.1 s.

    Raises:
        BagError: when the bag has no frame with both tracks and targets, or a cloud lacks a
            field the layout needs.
    """
    from uav_geoloc_sim.scoring import RecordBuilder

    roles = run_topics(uav)
    salvaged = salvage_reason(path) or ""
    by_topic = {v: k for k, v in roles.items()}
    streams: dict[str, dict[int, Any]] = {k: {} for k in roles}
    counts: dict[str, int] = {}
    for topic, msgtype, t_ns, raw in iter_raw(path, set(roles.values())):
        role = by_topic[topic]
        counts[topic] = counts.get(topic, 0) + 1
        msg = deserialize(raw, msgtype)
        key = stamp_ns(msg.header) if hasattr(msg, "header") else t_ns
        streams[role][key] = _DECODERS[role](msg)
    stamps = np.array(sorted(set(streams["tracks"]) & set(streams["targets"])), dtype=np.int64)
    if stamps.size == 0:
        raise BagError(f"{path}: no frame has both {roles['tracks']} ({len(streams['tracks'])} messages) "
                       f"and {roles['targets']} ({len(streams['targets'])} messages) at one stamp; "
                       f"was uav {uav!r} recorded?")
    meta = custom_data(path)
    frame_set = set(stamps.tolist())
    unmatched = {roles[r]: sum(1 for s in streams[r] if s not in frame_set) for r in roles}
    ids = np.array(sorted({int(i) for s in stamps for i in streams["targets"][int(s)].ids}), dtype=np.int64)
    F, n = stamps.size, ids.size
    period = _median_period_s(stamps)
    if not math.isfinite(period):
        try:
            period = float(meta.get("dt_s", 0.1))
        except ValueError:
            period = 0.1
    builder = RecordBuilder(ids, period, keep=True)
    nan = math.nan
    P = np.full((F, n, 5, 5), nan)
    last_seen = np.full((F, n), nan)
    v_true = np.full((F, n, 2), nan)
    nav = np.full((F, 3), nan)
    no_detections = np.zeros(0, dtype=np.int64)
    for f, s in enumerate(stamps.tolist()):
        tg: TargetTruth = streams["targets"][s]
        v_true[f, np.searchsorted(ids, tg.ids)] = tg.v_ne_mps
        tr: TrackArrays = streams["tracks"][s]
        known = np.isin(tr.ids, ids)
        k = np.searchsorted(ids, tr.ids[known])
        P[f, k] = tr.P[known]
        last_seen[f, k] = tr.last_seen_s[known]
        if s in streams["nav"]:
            nav[f] = streams["nav"][s]
        builder.add_decoded(s / _NS_PER_S, tr, tg, streams["detections"].get(s, no_detections),
                            usable=streams["gimbal"].get(s, True), uav_ned_m=streams["truth"].get(s),
                            poi_ned_m=streams["poi"].get(s), goal_ned_m=streams["goal"].get(s))
    return BagRun(record=builder.record(), stamps_ns=stamps, P=P, last_seen_s=last_seen, v_true_ne_mps=v_true,
                  nav_ned_m=nav, counts=counts, unmatched=unmatched, metadata=meta, salvaged=salvaged)
