"""Fast paths that read serialised messages (CDR, XCDR1) without deserialising them; no ROS.

In the CDR of ROS 2 Jazzy, a 4-byte encapsulation header (``00 01`` little endian, ``00 00``
big endian) is followed by the body, whose fields are aligned relative to the end of that
header.  :func:`nav_from_cdr` reads an Odometry's values straight from its bytes (a raw
subscription; :func:`pose_from_cdr` with its pose), :func:`cloud_from_cdr` a PointCloud2 as a light view the cloud readers take
like the message, :func:`stamp_ns_from_cdr` the stamp any stamped message carries (the
recorder's log time).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import TYPE_CHECKING, Any, TypeVar, cast

from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry.states import NavState
from uav_msgs_py.topics import MAP_FRAME
from uav_msgs_py.wire.readers import nav_state
from uav_msgs_py.wire.values import NS_PER_S, check_frame, stamp_ns_of

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

T = TypeVar("T")

# ============================================================================================
# nav_msgs/Odometry
# ============================================================================================

# Header (int32 sec, uint32 nanosec, string frame_id), string child_frame_id, then 8-aligned
# float64: pose.position (3), pose.orientation (4), pose.covariance (36), twist.linear (3),
# twist.angular (3), twist.covariance (36).
_ODOM_DOUBLES = 3 + 4 + 36 + 3 + 3 + 36
_ODOM_LINEAR = 3 + 4 + 36  # index of twist.linear among the float64 values


def _encapsulation(buf: bytes, what: str) -> str:
    """The struct byte order of a plain CDR buffer."""
    if len(buf) < 4 or buf[0] != 0 or buf[1] not in (0, 1):
        raise MalformedMessageError(f"{what} CDR: unknown encapsulation {buf[:2]!r}")
    return "<" if buf[1] == 1 else ">"


def _cdr_string(buf: bytes, off: int, order: str, what: str) -> tuple[str, int]:
    """A CDR string at body offset ``off`` (4-aligned length incl. the NUL, then the bytes)."""
    off = (off + 3) & ~3
    (n,) = struct.unpack_from(order + "I", buf, 4 + off)
    end = 4 + off + 4 + n
    if n < 1 or end > len(buf) or buf[end - 1] != 0:
        raise MalformedMessageError(f"{what}: malformed CDR string")
    try:
        return buf[4 + off + 4 : end - 1].decode("utf-8"), off + 4 + n
    except UnicodeDecodeError:
        raise MalformedMessageError(f"{what}: not UTF-8") from None


def nav_from_cdr(
    data: bytes | memoryview,
    *,
    expected_frame_id: str | None = MAP_FRAME,
    expected_child_frame_id: str | None = None,
) -> tuple[int, NavState]:
    """``nav_from_msg`` of a serialised ``nav_msgs/Odometry`` (a ``raw=True`` subscription).

    The same values, checks and errors as ``nav_from_msg`` of the deserialised message,
    without building the message's Python objects and numpy arrays.

    Returns:
        ``(stamp_ns, nav)``: the stamp in integer nanoseconds and the state.

    Raises:
        MalformedMessageError: as ``nav_from_msg``, and on bytes that are not an Odometry's CDR.
    """
    key, _, _, nav = pose_from_cdr(data, expected_frame_id=expected_frame_id,
                                   expected_child_frame_id=expected_child_frame_id)
    return key, nav


def pose_from_cdr(
    data: bytes | memoryview,
    *,
    expected_frame_id: str | None = MAP_FRAME,
    expected_child_frame_id: str | None = None,
) -> tuple[int, tuple[float, float, float], tuple[float, float, float, float], NavState]:
    """:func:`nav_from_cdr` with the pose as the message carries it.

    Returns:
        ``(stamp_ns, position (x, y, z), orientation (x, y, z, w), nav)``: the pose's values
        exactly as serialised (ENU, the body's quaternion), and the state.

    Raises:
        MalformedMessageError: as :func:`nav_from_cdr`.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):  # a message delivered in-process
        return _pose_from_message(data, expected_frame_id, expected_child_frame_id)
    buf = bytes(data)
    order = _encapsulation(buf, "odometry")
    try:
        sec, nanosec = struct.unpack_from(order + "iI", buf, 4)
        frame_id, off = _cdr_string(buf, 8, order, "odometry header.frame_id")
        child, off = _cdr_string(buf, off, order, "odometry child_frame_id")
        off = (off + 7) & ~7
        v = struct.unpack_from(f"{order}{_ODOM_DOUBLES}d", buf, 4 + off)
    except struct.error as exc:
        raise MalformedMessageError(f"odometry CDR: truncated ({exc})") from None
    check_frame("odometry header.frame_id", frame_id, expected_frame_id)
    check_frame("odometry child_frame_id", child, expected_child_frame_id)
    key = stamp_ns_of(sec, nanosec)
    i = _ODOM_LINEAR
    position, orientation = (v[0], v[1], v[2]), (v[3], v[4], v[5], v[6])
    return key, position, orientation, nav_state(key / NS_PER_S, position, orientation, (v[i], v[i + 1], v[i + 2]))


def _pose_from_message(msg: Any, expected_frame_id: str | None, expected_child_frame_id: str | None,
                       ) -> tuple[int, tuple[float, float, float], tuple[float, float, float, float], NavState]:
    """:func:`pose_from_cdr` of a ``nav_msgs/Odometry`` message object (one that
    :mod:`uav_msgs_py.intra` delivered without serialising it): the same values and checks."""
    try:
        stamp, pose, lin = msg.header.stamp, msg.pose.pose, msg.twist.twist.linear
        frame_id, child = msg.header.frame_id, msg.child_frame_id
        p, o = pose.position, pose.orientation
        position, orientation = (p.x, p.y, p.z), (o.x, o.y, o.z, o.w)
        v_flu = (lin.x, lin.y, lin.z)
    except AttributeError as exc:
        raise MalformedMessageError(f"odometry: not an Odometry ({exc})") from None
    check_frame("odometry header.frame_id", frame_id, expected_frame_id)
    check_frame("odometry child_frame_id", child, expected_child_frame_id)
    key = stamp_ns_of(stamp.sec, stamp.nanosec)
    return key, position, orientation, nav_state(key / NS_PER_S, position, orientation, v_flu)


# ============================================================================================
# sensor_msgs/PointCloud2
# ============================================================================================


@dataclass(slots=True)
class CdrStamp:
    """``builtin_interfaces/Time`` of a :class:`CdrCloud`."""

    sec: int
    nanosec: int


@dataclass(slots=True)
class CdrHeader:
    """``std_msgs/Header`` of a :class:`CdrCloud`."""

    stamp: CdrStamp
    frame_id: str


@dataclass(frozen=True, slots=True)
class CdrField:
    """``sensor_msgs/PointField`` of a :class:`CdrCloud` (shared by the clouds of a field list)."""

    name: str
    offset: int
    datatype: int
    count: int


@dataclass(slots=True)
class CdrCloud:
    """A ``sensor_msgs/PointCloud2`` read from its CDR: the message's attributes, the point
    data a view of the buffer; every cloud reader (``uav_msgs_py.wire.readers``) takes it as it
    takes the deserialised message."""

    header: CdrHeader
    height: int
    width: int
    fields: tuple[CdrField, ...]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: memoryview
    is_dense: bool


def _cdr_u32(buf: bytes, off: int, order: str) -> tuple[int, int]:
    """A uint32 at body offset ``off`` (4-aligned first) and the offset after it."""
    off = (off + 3) & ~3
    return cast("int", struct.unpack_from(order + "I", buf, 4 + off)[0]), off + 4


def _cdr_byte(buf: bytes, off: int) -> tuple[int, int]:
    """A byte (uint8, bool) at body offset ``off`` and the offset after it."""
    if 4 + off >= len(buf):
        raise struct.error("buffer too short")
    return buf[4 + off], off + 1


#: The field lists read last, per count of fields: (their CDR bytes, the fields). Clouds of a
#: topic carry the same field list every time; the bytes compared equal, it is not read again.
_FIELDS_SEEN: dict[tuple[str, int], tuple[bytes, tuple[CdrField, ...]]] = {}
#: At most this many field lists are kept (a hostile stream of ever new field counts would grow
#: the cache without bound): past it the cache starts again empty.
FIELDS_SEEN_MAX = 64


def _cdr_fields(buf: bytes, off: int, order: str, n_fields: int) -> tuple[tuple[CdrField, ...], int]:
    """``n_fields`` PointFields from the 4-aligned body offset ``off``; the offset after them."""
    seen = _FIELDS_SEEN.get((order, n_fields))
    if seen is not None and buf.startswith(seen[0], 4 + off):
        return seen[1], off + len(seen[0])
    start = off
    fields = []
    for _ in range(n_fields):
        name, off = _cdr_string(buf, off, order, "PointCloud2 field name")
        f_offset, off = _cdr_u32(buf, off, order)
        datatype, off = _cdr_byte(buf, off)
        count, off = _cdr_u32(buf, off, order)
        fields.append(CdrField(name, f_offset, datatype, count))
    out = tuple(fields)
    if len(_FIELDS_SEEN) >= FIELDS_SEEN_MAX:
        _FIELDS_SEEN.clear()
    _FIELDS_SEEN[(order, n_fields)] = (buf[4 + start : 4 + off], out)
    return out, off


def cloud_from_cdr(data: bytes | memoryview) -> CdrCloud:
    """A serialised ``sensor_msgs/PointCloud2`` (a ``raw=True`` subscription) as a :class:`CdrCloud`.

    Only the CDR is checked here (encapsulation, lengths inside the buffer, UTF-8 strings);
    the field layout, steps and data length are the readers' checks, as for a message.  A
    message object (one that :mod:`uav_msgs_py.intra` delivered without serialising it) is
    returned as it is: the cloud readers take it as they take a :class:`CdrCloud`.

    Raises:
        MalformedMessageError: on bytes that are not a PointCloud2's CDR.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        return cast(CdrCloud, data)
    buf = bytes(data)
    order = _encapsulation(buf, "PointCloud2")
    try:
        sec, nanosec = struct.unpack_from(order + "iI", buf, 4)
        frame_id, off = _cdr_string(buf, 8, order, "PointCloud2 header.frame_id")
        height, off = _cdr_u32(buf, off, order)
        width, off = _cdr_u32(buf, off, order)
        n_fields, off = _cdr_u32(buf, off, order)
        if n_fields > (len(buf) - 4 - off) // 13:  # a field is at least 13 bytes
            raise MalformedMessageError(f"PointCloud2 CDR: {n_fields} fields do not fit the buffer")
        fields, off = _cdr_fields(buf, off, order, n_fields)
        bigendian, off = _cdr_byte(buf, off)
        point_step, off = _cdr_u32(buf, off, order)
        row_step, off = _cdr_u32(buf, off, order)
        n_data, off = _cdr_u32(buf, off, order)
        if 4 + off + n_data > len(buf):
            raise MalformedMessageError(f"PointCloud2 CDR: {n_data} data bytes do not fit the buffer")
        points = memoryview(buf)[4 + off : 4 + off + n_data]
        dense, off = _cdr_byte(buf, off + n_data)
    except struct.error as exc:
        raise MalformedMessageError(f"PointCloud2 CDR: truncated ({exc})") from None
    return CdrCloud(CdrHeader(CdrStamp(sec, nanosec), frame_id), height, width, tuple(fields), bool(bigendian),
                    point_step, row_step, points, bool(dense))


def from_cloud_cdr(reader: Callable[[Any], T]) -> Callable[[bytes | memoryview], T]:
    """``reader`` (a cloud reader of the message) for a raw subscription: the CDR read by
    :func:`cloud_from_cdr`, then ``reader`` of the view."""

    def read(data: bytes | memoryview) -> T:
        return reader(cloud_from_cdr(data))

    return read


# ============================================================================================
# The stamp of any stamped message
# ============================================================================================

_TIME = "builtin_interfaces/msg/Time"
_AT_START = "start"  # a Time at body offset 0 (header.stamp, Clock.clock)
_IN_FIRST_ELEMENT = "seq"  # a sequence whose elements start with a Time (MarkerArray)


@lru_cache(maxsize=1)
def _typestore() -> Typestore:
    """The rosbags typestore of ROS 2 Jazzy, for the message definitions (imported on use)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _starts_with_time(store: Typestore, msgtype: str, depth: int = 0) -> bool:
    from rosbags.typesys.store import Nodetype

    if msgtype == _TIME:
        return True
    if depth > 8 or msgtype not in store.fielddefs:
        return False
    fields = store.fielddefs[msgtype][1]
    if not fields:
        return False
    kind, detail = fields[0][1]
    return kind == Nodetype.NAME and _starts_with_time(store, str(detail), depth + 1)


@cache
def _stamp_location(msgtype: str) -> str | None:
    from rosbags.typesys.store import Nodetype

    store = _typestore()
    if _starts_with_time(store, msgtype):
        return _AT_START
    fields = store.fielddefs.get(msgtype, (None, []))[1]
    if fields:
        kind, detail = fields[0][1]
        if kind == Nodetype.SEQUENCE:
            (elem_kind, elem_type), _bound = cast("tuple[tuple[int, str], int]", detail)
            if elem_kind == Nodetype.NAME and _starts_with_time(store, str(elem_type)):
                return _IN_FIRST_ELEMENT
    return None


def stamp_ns_from_cdr(msgtype: str, data: bytes | memoryview) -> int | None:
    """The stamp a serialised message carries, in integer nanoseconds, without deserialising.

    A message whose first field is a ``builtin_interfaces/Time`` (directly or as the first
    field of ``std_msgs/Header``) has ``int32 sec, uint32 nanosec`` at body offset 0; a message
    whose first field is a sequence of such messages (MarkerArray) has the sequence length at
    body offset 0 and the first element's stamp at body offset 4.  Where the stamp is comes
    from the type's definition in rosbags' ROS 2 Jazzy typestore.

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
    if where == _IN_FIRST_ELEMENT:
        (count,) = struct.unpack_from(fmt[0] + "I", data, 4)
        if count == 0 or len(data) < 16:
            return None
        offset = 8
    sec, nanosec = struct.unpack_from(fmt, data, offset)
    if sec < 0 or nanosec >= NS_PER_S:
        return None
    return int(sec) * NS_PER_S + int(nanosec)
