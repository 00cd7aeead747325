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
    ``header.stamp`` for a MarkerArray (:func:`stamp_ns_from_cdr`); a message with no stamp
    gets the receive time the caller passes.

Reading (:func:`iter_raw`, :func:`iter_messages`, :func:`read_run`)
    A closed bag is read with rosbags' ``AnyReader``; a bag without ``metadata.yaml`` (its
    recorder was killed) is read from its ``.mcap`` with the ``mcap`` package's linear reader,
    up to the last complete record.  :func:`read_run` aligns one UAV's streams by header stamp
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
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Nodetype

from uav_msgs_py import topics
from uav_msgs_py.geometry import frames
from uav_msgs_py.geometry.states import TargetTruth, TrackArrays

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
# Stamps straight from CDR bytes
# ============================================================================================

_TIME = "builtin_interfaces/msg/Time"
_HEADER_AT_START = "start"       # a Time at body offset 0 (header.stamp, Clock.clock)
_HEADER_IN_FIRST_ELEMENT = "seq"  # a sequence whose elements start with a Time (MarkerArray)


def _starts_with_time(store: Typestore, msgtype: str, depth: int = 0) -> bool:
    if msgtype == _TIME:
        return True
    if depth > 8 or msgtype not in store.fielddefs:
        return False
    fields = store.fielddefs[msgtype][1]
    if not fields:
        return False
    kind, detail = fields[0][1]
    return kind == Nodetype.NAME and _starts_with_time(store, str(detail), depth + 1)


@lru_cache(maxsize=None)
def _stamp_location(msgtype: str) -> str | None:
    store = typestore()
    if _starts_with_time(store, msgtype):
        return _HEADER_AT_START
    fields = store.fielddefs.get(msgtype, (None, []))[1]
    if fields:
        kind, detail = fields[0][1]
        if kind == Nodetype.SEQUENCE:
            (elem_kind, elem_type), _bound = cast("tuple[tuple[int, str], int]", detail)
            if elem_kind == Nodetype.NAME and _starts_with_time(store, str(elem_type)):
                return _HEADER_IN_FIRST_ELEMENT
    return None


def stamp_ns_from_cdr(msgtype: str, data: bytes | memoryview) -> int | None:
    """The stamp a serialised message carries, in integer nanoseconds, without deserialising.

    In CDR (XCDR1, what ROS 2 Jazzy writes) the 4-byte encapsulation header is followed by the
    body; a message whose first field is a ``builtin_interfaces/Time`` (directly or as the
    first field of ``std_msgs/Header``) has ``int32 sec, uint32 nanosec`` at body offset 0, and
    a message whose first field is a sequence of such messages (MarkerArray) has the sequence
    length at body offset 0 and the first element's stamp at body offset 4.

    Args:
        msgtype: the ROS 2 type, ``pkg/msg/Name``.
        data: the CDR bytes.

    Returns:
        ``sec * 1e9 + nanosec``, or ``None`` when the type carries no stamp, the sequence is
        empty, the encapsulation is not plain little/big-endian CDR, or the stamp is invalid
        (negative seconds, nanoseconds outside ``[0, 1e9)``).
    """
    where = _stamp_location(msgtype)
    if where is None or len(data) < 12:
        return None
    kind = bytes(data[:2])
    if kind == b"\x00\x01":
        fmt = "<iI"
    elif kind == b"\x00\x00":
        fmt = ">iI"
    else:
        return None
    offset = 4
    if where == _HEADER_IN_FIRST_ELEMENT:
        (count,) = struct.unpack_from(fmt[0] + "I", data, 4)
        if count == 0 or len(data) < 16:
            return None
        offset = 8
    sec, nanosec = struct.unpack_from(fmt, data, offset)
    if sec < 0 or nanosec >= _NS_PER_S:
        return None
    return sec * _NS_PER_S + nanosec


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
    _check_bag_dir(p)
    wanted = None if topic_names is None else set(topic_names)
    if is_closed(p):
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
    _check_bag_dir(p)
    if is_closed(p):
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
    """``custom_data`` of a closed bag's ``metadata.yaml`` (empty when absent)."""
    meta = Path(path) / "metadata.yaml"
    if not meta.is_file():
        return {}
    import yaml

    doc = yaml.safe_load(meta.read_text()) or {}
    data = (doc.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
    return {str(k): str(v) for k, v in data.items()}


# ============================================================================================
# Decoding rosbags message objects (same field names as the ROS messages)
# ============================================================================================

#: PointField datatype -> numpy type code (sensor_msgs/PointField constants).
POINTFIELD_CODES: dict[int, str] = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}

_ENU_STATE = ("x", "y", "vx", "vy", "range")
#: The covariance of a tracks cloud: one float64 field ``cov`` with count 25 (row major over
#: ``_ENU_STATE``); bags recorded before it was one field have 25 named ``cov_<row>_<col>``.
_TRACK_COV = "cov"
_TRACK_COV_LEGACY = tuple(f"cov_{a}_{b}" for a in _ENU_STATE for b in _ENU_STATE)


def stamp_ns(header: Any) -> int:
    """Integer nanoseconds of a ``std_msgs/Header`` (or of a ``builtin_interfaces/Time``)."""
    st = getattr(header, "stamp", header)
    return int(st.sec) * _NS_PER_S + int(st.nanosec)


def cloud_to_array(msg: Any) -> np.ndarray:
    """A PointCloud2 -> a packed little-endian numpy structured array, by its own field list.

    Reads any layout (offsets, padding, byte order) with ``np.frombuffer`` at the fields'
    offsets and returns a copy with the fields packed in the order of ``msg.fields``; a field
    with ``count = c > 1`` becomes a sub-array field of shape ``(c,)``.

    Raises:
        BagError: on an unknown datatype, a field with ``count < 1``, a field beyond
            ``point_step``, padded rows or too little data.
    """
    n = int(msg.height) * int(msg.width)
    step = int(msg.point_step)
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        code = POINTFIELD_CODES.get(int(f.datatype))
        count = int(f.count)
        if code is None or count < 1:
            raise BagError(f"PointCloud2 field {f.name!r}: datatype {f.datatype} count {f.count} "
                           "not supported (the 8 PointField types, count >= 1)")
        if int(f.offset) + np.dtype(code).itemsize * count > step:
            raise BagError(f"PointCloud2 field {f.name!r}: offset {f.offset} beyond point_step {step}")
        names.append(str(f.name))
        formats.append(np.dtype(order + code) if count == 1 else np.dtype((order + code, (count,))))
        offsets.append(int(f.offset))
    packed = np.dtype([(nm, _little_endian(fmt)) for nm, fmt in zip(names, formats)])
    if n == 0:
        return np.empty(0, packed)
    if int(msg.row_step) != step * int(msg.width):
        raise BagError(f"PointCloud2 row_step {msg.row_step} != point_step * width: padded rows "
                       "are not supported")
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size < n * step:
        raise BagError(f"PointCloud2 data: {data.size} bytes for {n} points of {step} bytes")
    raw = np.frombuffer(data.tobytes() if not data.flags.c_contiguous else data, dtype=np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": step}), count=n)
    out = np.empty(n, packed)
    for nm in names:
        out[nm] = raw[nm]
    return out


def _little_endian(dt: np.dtype) -> np.dtype:
    if dt.subdtype is None:
        return np.dtype("<" + dt.str[1:])
    base, shape = dt.subdtype
    return np.dtype(("<" + base.str[1:], shape))


def _columns(points: np.ndarray, names: Iterable[str], what: str) -> FloatArray:
    missing = [nm for nm in names if points.dtype.names is None or nm not in points.dtype.names]
    if missing:
        raise BagError(f"{what}: PointCloud2 lacks field(s) {missing}")
    return np.stack([points[nm].astype(np.float64) for nm in names], axis=-1) if len(points) else \
        np.empty((0, len(list(names))))


def decode_tracks(msg: Any) -> TrackArrays:
    """``/<uav>/tracks`` -> :class:`TrackArrays` in NED (the inverse of ``tracks_to_msg``; exact)."""
    pts = cloud_to_array(msg)
    n = len(pts)
    ids = pts["id"].astype(np.int64) if n else np.empty(0, np.int64)
    x_enu = _columns(pts, _ENU_STATE, "tracks")
    fields: Mapping[str, Any] = pts.dtype.fields or {}
    if _TRACK_COV in fields:
        if fields[_TRACK_COV][0].shape != (25,):
            raise BagError(f"tracks: PointCloud2 field 'cov' has shape {fields[_TRACK_COV][0].shape}, "
                           "expected count 25")
        cov = pts[_TRACK_COV].astype(np.float64).reshape(n, 5, 5)
    else:  # a bag recorded with the 25 named fields
        cov = _columns(pts, _TRACK_COV_LEGACY, "tracks").reshape(n, 5, 5)
    last_seen = pts["last_seen"].astype(np.float64) if n else np.empty(0)
    return TrackArrays(t_s=stamp_ns(msg.header) / _NS_PER_S, ids=ids,
                       x=frames.target_state_enu_to_ned(x_enu) if n else np.empty((0, 5)),
                       P=frames.target_cov_enu_to_ned(cov) if n else np.empty((0, 5, 5)),
                       last_seen_s=last_seen)


def decode_targets(msg: Any) -> TargetTruth:
    """``/world/targets`` -> :class:`TargetTruth` in NED (exact)."""
    pts = cloud_to_array(msg)
    n = len(pts)
    ids = pts["id"].astype(np.int64) if n else np.empty(0, np.int64)
    p = _columns(pts, ("x", "y"), "targets")
    v = _columns(pts, ("vx", "vy"), "targets")
    return TargetTruth(t_s=stamp_ns(msg.header) / _NS_PER_S, ids=ids,
                       p_ne_m=frames.enu_to_ned(p) if n else np.empty((0, 2)),
                       v_ne_mps=frames.enu_to_ned(v) if n else np.empty((0, 2)))


def decode_detection_ids(msg: Any) -> NDArray[np.int64]:
    """The target ids of a ``/<uav>/camera/detections`` cloud (empty when nothing was seen)."""
    pts = cloud_to_array(msg)
    return pts["id"].astype(np.int64) if len(pts) else np.empty(0, np.int64)


def decode_odometry_position(msg: Any) -> FloatArray:
    """The NED position (3,) of a ``nav_msgs/Odometry`` (ENU on the wire; exact)."""
    p = msg.pose.pose.position
    return frames.enu_to_ned(np.array([p.x, p.y, p.z], dtype=np.float64))


def decode_point(msg: Any) -> FloatArray:
    """The NED point (3,) of a ``geometry_msgs/PointStamped`` in ``map`` (exact)."""
    p = msg.point
    return frames.enu_to_ned(np.array([p.x, p.y, p.z], dtype=np.float64))


def decode_gimbal_usable(msg: Any) -> bool:
    """The usable flag of ``/<uav>/gimbal/joint_states``: effort 1.0 (or no effort) is usable."""
    effort = list(msg.effort)
    names = list(msg.name)
    if not effort:
        return True
    flags = [effort[i] for i, nm in enumerate(names) if nm in topics.GIMBAL_JOINTS and i < len(effort)]
    return bool(flags) and all(f == 1.0 for f in flags)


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
    "targets": decode_targets,
    "tracks": decode_tracks,
    "truth": decode_odometry_position,
    "nav": decode_odometry_position,
    "detections": decode_detection_ids,
    "gimbal": decode_gimbal_usable,
    "poi": decode_point,
    "goal": decode_point,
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
                  nav_ned_m=nav, counts=counts, unmatched=unmatched, metadata=meta)
