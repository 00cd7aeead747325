"""Message <-> numpy conversions at the edge of every node (no rclpy node, no ``rclpy.init``).

Each stream of the graph has one pair of functions, ``*_to_msg`` and ``*_from_msg``.  The
numpy side is the cores' state types (:mod:`uav_msgs_py.geometry.states`: NED, FRD, seconds);
the message side is REP-103 (``map`` is ENU, ``base_link`` is FLU).  Every function validates
its input and raises :class:`~uav_msgs_py.errors.MalformedMessageError`, naming the field, on
a wrong shape, layout, frame id or a NaN/inf value, so bad input never reaches a filter.

Message layouts (the contract; the node writers and any foreign node depend on them):

* **time**: ``builtin_interfaces/Time`` from float seconds by integer nanoseconds,
  ``t_ns = round(t_s * 1e9)``; back as ``t_ns / 1e9`` (correctly rounded).  Times that are a
  whole number of nanoseconds (``t_s = k * Ts_ns / 1e9``) round-trip bit for bit; match
  lockstep stamps with :func:`stamp_ns` (integers), never with float equality.
* **PointCloud2** (generic, :func:`points_to_cloud` / :func:`cloud_to_points`): ``height = 1``,
  ``width = n``, little endian, fields packed in the listed order with no padding
  (``point_step`` = sum of field sizes; a field with ``count = c`` is ``c`` consecutive values,
  a numpy sub-array field of shape ``(c,)``), ``is_dense = True``; the data is the numpy
  structured array's bytes, so the round trip is exact.  An empty list is a cloud with ``width = 0``
  that still carries its fields.
* **tracks** (``/<uav>/tracks``, frame ``map``, stamp ``t_s``): :data:`TRACK_FIELDS` =
  ``id`` (int32), then float64 ``x, y, z, vx, vy, range, last_seen`` and ``cov``, one float64
  field with ``count = 25`` (offset 60): the full 5x5 covariance in the ENU order
  ``[x, y, vx, vy, range]``, row major (``cov[0] = P_xx, cov[1] = P_xy, ..., cov[24] =
  P_range_range``): 9 fields, point_step 260 bytes (one field rather than 25 named ones: a
  subscriber builds a ``PointField`` object per field of every message it receives).
  ``x = x_e``, ``y = x_n``, ``z = 0`` (flat ground), ``vx = v_e``, ``vy = v_n``,
  ``range = L`` (Eq. (10)), ``last_seen`` in seconds (``-inf`` when never measured; the only
  field allowed to be non-finite, and only ``-inf``).  All 25 entries rather than the 15 of
  the upper triangle: the round trip is then bit exact for any matrix the filter holds, even
  one that is asymmetric in its last bit, so the graph and the in-process pipeline compute
  with identical numbers.
* **targets** (``/world/targets``, frame ``map``): :data:`TARGET_FIELDS` = ``id`` (int32),
  float64 ``x, y, z, vx, vy`` (ENU; ``z = 0``).
* **detections** (``/<uav>/camera/detections``, frame ``<uav>/camera_optical``):
  :data:`DETECTION_FIELDS` = ``id`` (int32), float64 ``u, v``: standard image coordinates in
  pixels from the image's top-left corner, ``u = cx + eps_x``, ``v = cy + eps_y``, with the
  principal point ``(cx, cy)`` of CameraInfo's K (``(W/2, H/2)``, :func:`principal_point_px`);
  the paper's ``eps`` of Eq. (3) is measured from the centre.  (Adding ``cx`` costs the last
  bit or so: ~1e-13 px.)  No usable flag here: an empty cloud is "nothing seen", and whether
  the frame could see at all is the gimbal's ``usable`` flag in JointState, stamped alike.
* **nav / truth** (``nav_msgs/Odometry``): ``header.frame_id = 'map'``, ``child_frame_id =
  '<uav>/base_link'``; position ENU; orientation the quaternion of the FLU body w.r.t. ENU;
  ``twist.twist.linear`` is the velocity **in the child frame (FLU body)**, as the message
  definition and REP-105 say (rotated with the message's own quaternion, so reader and writer
  use one rotation); ``twist.twist.angular`` is zero (not carried).  ``pose.covariance``
  (6x6, row major over ``x, y, z, rot_x, rot_y, rot_z``) is diagonal: the NED position
  variances permuted to ENU, then the roll, pitch, yaw variances (equal in FRD/NED and
  FLU/ENU: the angles differ only by sign and offset).  ``twist.covariance``: the linear block
  is ``R^T diag(sigma_v_enu^2) R`` (the NED velocity variances rotated into the body frame),
  the angular block zero.  Truth carries zero covariance.
* **gimbal** (``/<uav>/gimbal/joint_states``): ``name = ['gimbal_azimuth',
  'gimbal_elevation']``, ``position = [azimuth_rad, elevation_rad]`` (Eq. (1), relative to the
  body), ``velocity = []``, ``effort = [u, u]`` with ``u = 1.0`` when the frame is usable and
  ``0.0`` during a pose change.  The reader finds joints by name; an empty effort means usable.
* **point of interest / goal** (``geometry_msgs/PointStamped``, frame ``map``): ENU point.
* **camera_info**: pinhole without distortion: ``distortion_model = 'plumb_bob'``,
  ``d = [0] * 5``, ``k = [f, 0, cx, 0, f, cy, 0, 0, 1]``, ``r = I``, ``p = [f, 0, cx, 0, 0, f,
  cy, 0, 0, 0, 1, 0]`` with ``cx = W/2``, ``cy = H/2``; frame ``<uav>/camera_optical``.
  CameraInfo has no range: ``range_m`` travels as a parameter (scenario file).
"""

from __future__ import annotations

import array
import math
import operator
import struct
from collections.abc import Collection
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from numpy.typing import ArrayLike, NDArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2, PointField
from std_msgs.msg import Header

from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry import frames
from uav_msgs_py.geometry.states import (
    Detections,
    GimbalState,
    NavState,
    TargetTruth,
    TrackArrays,
)
from uav_msgs_py.topics import GIMBAL_AZIMUTH_JOINT, GIMBAL_ELEVATION_JOINT, MAP_FRAME

FloatArray = NDArray[np.float64]

#: A PointCloud2 field list: ``(name, numpy type code)`` pairs, e.g. ``(('id', 'i4'), ('x', 'f8'))``,
#: or ``(name, code, count)`` triples for a field of ``count`` consecutive values (PointField
#: ``count``), e.g. ``('cov', 'f8', 25)``; a pair has count 1.
Fields = tuple[tuple[str, str] | tuple[str, str, int], ...]

# ============================================================================================
# Time
# ============================================================================================

_NS_PER_S = 1_000_000_000
_INT32_MAX = 2**31 - 1


def time_s_to_ns(t_s: float) -> int:
    """Float seconds to integer nanoseconds, ``round(t_s * 1e9)``.

    Raises:
        MalformedMessageError: for NaN, inf or a negative time.
    """
    t = float(t_s)
    if not math.isfinite(t) or t < 0.0:
        raise MalformedMessageError(f"stamp: time must be finite and >= 0 s, got {t_s!r}")
    return int(round(t * 1e9))


def time_ns_to_s(t_ns: int) -> float:
    """Integer nanoseconds to float seconds (correctly rounded ``t_ns / 1e9``)."""
    return t_ns / _NS_PER_S


def _sec_nanosec(t_s: float) -> tuple[int, int]:
    sec, nanosec = divmod(time_s_to_ns(t_s), _NS_PER_S)
    if sec > _INT32_MAX:
        raise MalformedMessageError(f"stamp: {t_s!r} s does not fit builtin_interfaces/Time")
    return sec, nanosec


def time_to_msg(t_s: float) -> Time:
    """``builtin_interfaces/Time`` of a time in seconds (integer nanosecond arithmetic).

    Raises:
        MalformedMessageError: for NaN, inf, a negative time or one beyond int32 seconds.
    """
    sec, nanosec = _sec_nanosec(t_s)
    return Time(sec=sec, nanosec=nanosec)


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``: the key to match lockstep stamps.

    Raises:
        MalformedMessageError: when ``nanosec`` is not in ``[0, 1e9)`` or ``sec`` is negative.
    """
    if not 0 <= stamp.nanosec < _NS_PER_S:
        raise MalformedMessageError(f"stamp.nanosec: must be in [0, 1e9), got {stamp.nanosec}")
    if stamp.sec < 0:
        raise MalformedMessageError(f"stamp.sec: must be >= 0, got {stamp.sec}")
    return stamp.sec * _NS_PER_S + stamp.nanosec


def time_from_msg(stamp: Time) -> float:
    """Seconds of a ``builtin_interfaces/Time`` (inverse of :func:`time_to_msg`).

    Raises:
        MalformedMessageError: see :func:`stamp_ns`.
    """
    return stamp_ns(stamp) / _NS_PER_S


def header(t_s: float, frame_id: str) -> Header:
    """``std_msgs/Header`` stamped ``t_s`` in ``frame_id``."""
    return Header(stamp=time_to_msg(t_s), frame_id=frame_id)


def clock_to_msg(t_s: float) -> Clock:
    """``rosgraph_msgs/Clock`` for ``/clock``."""
    return Clock(clock=time_to_msg(t_s))


def clock_from_msg(msg: Clock) -> float:
    """Seconds of a ``rosgraph_msgs/Clock``."""
    return time_from_msg(msg.clock)


def _check_frame(what: str, frame_id: str, expected: str | None) -> None:
    if expected is not None and frame_id != expected:
        raise MalformedMessageError(f"{what}: expected frame {expected!r}, got {frame_id!r}")


# ============================================================================================
# Validation helpers
# ============================================================================================


def _float_array(
    name: str, value: ArrayLike, shape: tuple[int, ...], finite: bool = True
) -> FloatArray:
    """``value`` as float64 of exactly ``shape`` (-1 = any length), all finite unless told."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MalformedMessageError(f"{name}: not a float array ({exc})") from None
    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("n" if s == -1 else str(s) for s in shape) + ")"
        raise MalformedMessageError(f"{name}: expected shape {want}, got {arr.shape}")
    if finite:
        _require_finite(name, arr)
    return arr


def _require_finite(name: str, arr: NDArray[np.floating]) -> None:
    if arr.size and not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))
        raise MalformedMessageError(
            f"{name}: {len(bad)} non-finite value(s), first at index {tuple(int(i) for i in bad[0])}"
        )


def _ids_int32(name: str, ids: ArrayLike, n: int | None = None) -> NDArray[np.int32]:
    arr = np.asarray(ids)
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        raise MalformedMessageError(
            f"{name}: expected shape ({'n' if n is None else n},), got {arr.shape}"
        )
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise MalformedMessageError(f"{name}: ids must be integers, got dtype {arr.dtype}")
    out = arr.astype(np.int32, copy=False)
    if out is not arr and (out != arr).any():
        raise MalformedMessageError(f"{name}: ids must fit int32")
    return out


def _scalar(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise MalformedMessageError(f"{name}: non-finite value {value!r}")
    return v


def _vec3(name: str, value: ArrayLike) -> tuple[float, float, float]:
    """A finite 3-vector as three floats: :func:`_float_array` without numpy on the good path
    (a float64 array of shape (3,), or a list/tuple of 3 numbers); errors exactly as it."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (3,):
        a, b, c = value.tolist()
    elif type(value) in (list, tuple) and len(value) == 3:  # type: ignore[arg-type]
        try:
            a, b, c = (float(v) for v in value)  # type: ignore[union-attr, arg-type]
        except (TypeError, ValueError):
            a = b = c = math.nan
    else:
        a, b, c = _float_array(name, value, (3,)).tolist()
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        _float_array(name, value, (3,))  # raises, naming the shape or the first bad index
        raise MalformedMessageError(f"{name}: non-finite value in {value!r}")  # pragma: no cover
    return a, b, c


def _finite_fields(name: str, a: float, b: float, c: float) -> None:
    """Raise (as :func:`_float_array` would) unless the three message fields are finite."""
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        _float_array(name, [a, b, c], (3,))


# ============================================================================================
# PointCloud2 <-> numpy structured arrays
# ============================================================================================

#: numpy type code -> PointField datatype.
_DATATYPE: dict[str, int] = {
    "i1": PointField.INT8,
    "u1": PointField.UINT8,
    "i2": PointField.INT16,
    "u2": PointField.UINT16,
    "i4": PointField.INT32,
    "u4": PointField.UINT32,
    "f4": PointField.FLOAT32,
    "f8": PointField.FLOAT64,
}
_CODE: dict[int, str] = {v: k for k, v in _DATATYPE.items()}
_FIELD_KEY = operator.attrgetter("name", "offset", "datatype", "count")


@dataclass(frozen=True)
class CloudLayout:
    """The packed layout of a field list (cached per field list and byte order).

    Attributes:
        fields: the ``(name, type code)`` pairs.
        dtype: the packed numpy structured dtype (explicit byte order).
        point_step: bytes per point.
        point_fields: the ``PointField`` messages, shared by every cloud built with this layout
            (treat them as read-only).
        signature: ``(name, offset, datatype, count)`` per field, what a reader compares.
    """

    fields: Fields
    dtype: np.dtype
    point_step: int
    point_fields: tuple[PointField, ...]
    signature: tuple[tuple[str, int, int, int], ...]

    def offset(self, name: str) -> int:
        """Byte offset of a field."""
        fields = self.dtype.fields
        assert fields is not None  # a structured dtype by construction
        return int(fields[name][1])


def _field_count(field: tuple[str, str] | tuple[str, str, int]) -> int:
    return int(field[2]) if len(field) > 2 else 1


@lru_cache(maxsize=None)
def cloud_layout(fields: Fields, big_endian: bool = False) -> CloudLayout:
    """The packed PointCloud2 layout of a field list, cached.

    Args:
        fields: ``(name, code)`` pairs or ``(name, code, count)`` triples, code one of
            ``i1 u1 i2 u2 i4 u4 f4 f8``; a field with ``count > 1`` is that many consecutive
            values (a numpy sub-array field of shape ``(count,)``).
        big_endian: byte order of the data (readers only; writers use little endian).

    Raises:
        ValueError: on an unknown type code, a duplicate or empty name, a count < 1.
    """
    names = [f[0] for f in fields]
    if len(set(names)) != len(names) or not all(names):
        raise ValueError(f"field names must be unique and non-empty: {names}")
    order = ">" if big_endian else "<"
    offsets, formats, signature, point_fields = [], [], [], []
    offset = 0
    for field in fields:
        name, code, count = field[0], field[1], _field_count(field)
        if code not in _DATATYPE:
            raise ValueError(
                f"field {name!r}: unsupported type code {code!r}; use one of {sorted(_DATATYPE)}"
            )
        if count < 1:
            raise ValueError(f"field {name!r}: count must be >= 1, got {count}")
        dt = np.dtype(order + code) if count == 1 else np.dtype((order + code, (count,)))
        offsets.append(offset)
        formats.append(dt)
        signature.append((name, offset, _DATATYPE[code], count))
        point_fields.append(
            PointField(name=name, offset=offset, datatype=_DATATYPE[code], count=count)
        )
        offset += dt.itemsize
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": offset})
    return CloudLayout(tuple(fields), dtype, offset, tuple(point_fields), tuple(signature))


def fields_of(dtype: np.dtype) -> Fields:
    """The field list of a numpy structured dtype (in its field order); a 1-D sub-array field
    of shape ``(count,)`` becomes ``(name, code, count)``."""
    fields = dtype.fields
    if dtype.names is None or fields is None:
        raise ValueError(f"not a structured dtype: {dtype}")
    out: list[tuple[str, str] | tuple[str, str, int]] = []
    for name in dtype.names:
        dt = fields[name][0]
        if dt.subdtype is None:
            out.append((name, dt.str[1:]))
        else:
            base, shape = dt.subdtype
            if len(shape) != 1:
                raise ValueError(f"field {name!r}: only 1-D sub-arrays map to a PointField count")
            out.append((name, base.str[1:], int(shape[0])))
    return tuple(out)


def _float_field_names(layout: CloudLayout) -> list[str]:
    return [f[0] for f in layout.fields if f[1][0] == "f"]


def _check_points_finite(
    points: np.ndarray, layout: CloudLayout, allow_nonfinite: Collection[str]
) -> None:
    for name in _float_field_names(layout):
        if name not in allow_nonfinite:
            _require_finite(f"field {name!r}", points[name])


def _cloud(
    payload: np.ndarray, n: int, layout: CloudLayout, t_s: float, frame_id: str
) -> PointCloud2:
    """Wrap the packed little-endian bytes of ``n`` points (a contiguous array) into a cloud."""
    data = array.array("B")
    if n:
        data.frombytes(payload.reshape(-1).view(np.uint8).data)
    msg = PointCloud2()
    stamp = msg.header.stamp
    stamp.sec, stamp.nanosec = _sec_nanosec(t_s)
    msg.header.frame_id = frame_id
    msg.height = 1
    msg.width = n
    msg.fields = list(layout.point_fields)
    msg.is_bigendian = False
    msg.point_step = layout.point_step
    msg.row_step = layout.point_step * n
    msg.data = data  # an array.array('B') is stored as is (the constructor would copy it)
    msg.is_dense = True
    return msg


def _id_f8_grid(n: int, nf: int) -> tuple[NDArray[np.int32], FloatArray]:
    """A packed ``(id int32, nf x float64)`` record buffer: the int32 grid and its float view.

    The grid has shape (n, 1 + 2 nf); column 0 is the id, columns 1: seen as float64 are the
    ``nf`` float fields (unaligned by 4 bytes, which numpy handles).
    """
    grid = np.empty((n, 1 + 2 * nf), dtype="<i4")
    return grid, grid[:, 1:].view("<f8")


def _id_f8_read(msg: PointCloud2, n: int, nf: int) -> tuple[NDArray[np.int64], FloatArray]:
    """Ids (n,) and float fields (n, nf) of a validated ``(id int32, nf x float64)`` cloud."""
    order = ">" if msg.is_bigendian else "<"
    grid = np.frombuffer(msg.data, dtype=order + "i4").reshape(n, 1 + 2 * nf)
    ids = grid[:, 0].astype(np.int64)
    values = grid[:, 1:].view(order + "f8")
    if msg.is_bigendian:
        values = values.astype(np.float64)  # native byte order for everything downstream
    return ids, values


def _require_finite_columns(
    what: str, values: FloatArray, names: tuple[str, ...], ok: NDArray[np.bool_] | None = None
) -> None:
    """Raise naming the first field (column) of ``values`` that holds a non-finite value."""
    if ok is None:
        ok = np.isfinite(values)
    if ok.all():
        return
    col_ok = ok.all(axis=0)
    col = int(np.argmin(col_ok))
    row = int(np.argmin(ok[:, col]))
    raise MalformedMessageError(
        f"{what} field {names[col]!r}: non-finite value {values[row, col]!r} at point {row}"
    )


def points_to_cloud(
    points: np.ndarray,
    *,
    t_s: float,
    frame_id: str,
    fields: Fields | None = None,
    allow_nonfinite: Collection[str] = (),
) -> PointCloud2:
    """A numpy structured array -> ``sensor_msgs/PointCloud2`` (exact; bytes copied once).

    Args:
        points: structured array, shape (n,).
        t_s: header stamp in seconds.
        frame_id: header frame.
        fields: the field list to write (default: that of ``points.dtype``); the array's fields
            are converted to it when the dtype differs (byte order, padding, types).
        allow_nonfinite: float fields allowed to hold NaN/inf (default: none).

    Returns:
        The cloud, laid out as :func:`cloud_layout` of the field list.

    Raises:
        MalformedMessageError: on a wrong shape, a missing field or a non-finite value.
    """
    if points.ndim != 1 or points.dtype.names is None:
        raise MalformedMessageError(
            f"points: expected a 1-D structured array, got {points.dtype} {points.shape}"
        )
    layout = cloud_layout(fields if fields is not None else fields_of(points.dtype))
    if points.dtype != layout.dtype:
        missing = [f[0] for f in layout.fields if f[0] not in points.dtype.names]
        if missing:
            raise MalformedMessageError(f"points: missing field(s) {missing}")
        buf = np.empty(points.shape[0], layout.dtype)
        for name in layout.dtype.names or ():
            buf[name] = points[name]
        points = buf
    _check_points_finite(points, layout, allow_nonfinite)
    return _cloud(np.ascontiguousarray(points), int(points.shape[0]), layout, t_s, frame_id)


def _check_cloud(msg: PointCloud2, fields: Fields, strict: bool) -> tuple[CloudLayout, int]:
    """Validate a cloud against a field list; return the layout to read it with and n."""
    layout = cloud_layout(fields, bool(msg.is_bigendian))
    n = int(msg.height) * int(msg.width)
    msg_fields = msg.fields
    if (
        strict
        and len(msg_fields) == len(layout.point_fields)
        and all(a is b for a, b in zip(msg_fields, layout.point_fields))
    ):
        got = list(layout.signature)  # fast path: the very PointField objects of the layout
    else:
        got = list(map(_FIELD_KEY, msg_fields))
    if strict:
        if got != list(layout.signature):
            for want, have in zip(layout.signature, got + [None] * len(layout.signature)):
                if want != have:
                    raise MalformedMessageError(
                        f"PointCloud2 fields: expected field (name, offset, datatype, count) = "
                        f"{want}, got {have}; expected layout {[s[0] for s in layout.signature]}"
                    )
            extra = [g[0] for g in got[len(layout.signature) :]]
            raise MalformedMessageError(f"PointCloud2 fields: unexpected extra field(s) {extra}")
        if msg.point_step != layout.point_step:
            raise MalformedMessageError(
                f"PointCloud2 point_step: expected {layout.point_step} bytes, got {msg.point_step}"
            )
    else:
        by_name = {g[0]: g for g in got}
        for name, _, datatype, count in layout.signature:
            have = by_name.get(name)
            if have is None:
                raise MalformedMessageError(f"PointCloud2 fields: missing field {name!r}")
            if have[2] != datatype or have[3] != count:
                raise MalformedMessageError(
                    f"PointCloud2 field {name!r}: expected datatype {datatype} count {count}, "
                    f"got datatype {have[2]} count {have[3]}"
                )
            size = np.dtype(_CODE[datatype]).itemsize * count
            if have[1] < 0 or have[1] + size > msg.point_step:
                raise MalformedMessageError(
                    f"PointCloud2 field {name!r}: offset {have[1]} outside point_step {msg.point_step}"
                )
    if msg.row_step != msg.point_step * msg.width:
        raise MalformedMessageError(
            f"PointCloud2 row_step: expected point_step * width = {msg.point_step * msg.width}, got {msg.row_step}"
        )
    if len(msg.data) != msg.row_step * msg.height:
        raise MalformedMessageError(
            f"PointCloud2 data: expected row_step * height = {msg.row_step * msg.height} bytes, got {len(msg.data)}"
        )
    if not strict:
        names = [f[0] for f in layout.fields]
        fields_by_name = layout.dtype.fields
        assert fields_by_name is not None
        dtype = np.dtype(
            {
                "names": names,
                "formats": [fields_by_name[name][0] for name in names],
                "offsets": [by_name[name][1] for name in names],
                "itemsize": int(msg.point_step),
            }
        )
        layout = CloudLayout(layout.fields, dtype, int(msg.point_step), (), ())
    return layout, n


def cloud_to_points(
    msg: PointCloud2,
    fields: Fields,
    *,
    allow_nonfinite: Collection[str] = (),
    strict: bool = True,
) -> np.ndarray:
    """``sensor_msgs/PointCloud2`` -> numpy structured array (exact; a copy owning its data).

    Args:
        msg: the cloud.
        fields: the expected field list.
        allow_nonfinite: float fields allowed to hold NaN/inf.
        strict: require exactly the packed layout of :func:`cloud_layout` (fields in order,
            offsets, ``point_step``), as every publisher of this graph writes it.  With
            ``strict=False`` any cloud that has the fields (right datatype, count 1) at any
            offsets is read, extra fields and padding ignored: for foreign publishers.

    Returns:
        Shape (n,) with dtype ``cloud_layout(fields).dtype`` (little endian; big-endian data is
        byte-swapped), ``n = height * width``.

    Raises:
        MalformedMessageError: on a wrong field layout, ``point_step``, ``row_step`` or data
            length, or a non-finite value in a float field not in ``allow_nonfinite``.
    """
    layout, n = _check_cloud(msg, fields, strict)
    out_dtype = cloud_layout(fields).dtype
    if n == 0:
        return np.empty(0, out_dtype)
    raw = np.frombuffer(msg.data, dtype=layout.dtype, count=n)
    if raw.dtype == out_dtype:
        points = raw.copy()
    else:
        points = np.empty(n, out_dtype)
        for name in out_dtype.names or ():
            points[name] = raw[name]
    _check_points_finite(points, cloud_layout(fields), allow_nonfinite)
    return points


# ============================================================================================
# Tracks
# ============================================================================================

_ENU_STATE_NAMES = ("x", "y", "vx", "vy", "range")

#: ``/<uav>/tracks`` fields: id, position/velocity ENU, range L, last_seen, then ``cov``: one
#: float64 field with ``count = 25``, the 5x5 covariance over ``[x, y, vx, vy, range]`` row major.
TRACK_FIELDS: Fields = (
    ("id", "i4"),
    ("x", "f8"),
    ("y", "f8"),
    ("z", "f8"),
    ("vx", "f8"),
    ("vy", "f8"),
    ("range", "f8"),
    ("last_seen", "f8"),
    ("cov", "f8", 25),
)

_TRACK_NFLOAT = 7 + 25  # 32 float64 after the int32 id
#: The name of each float column (the 25 of ``cov`` name their entry, ``cov[x, vy]``).
_TRACK_FLOAT_NAMES = tuple(f[0] for f in TRACK_FIELDS[1:-1]) + tuple(
    f"cov[{a}, {b}]" for a in _ENU_STATE_NAMES for b in _ENU_STATE_NAMES
)
_TRACK_LAYOUT = cloud_layout(TRACK_FIELDS)


def tracks_to_msg(tracks: TrackArrays, frame_id: str = MAP_FRAME) -> PointCloud2:
    """Every track of a frame -> ``PointCloud2`` with :data:`TRACK_FIELDS` (exact).

    Args:
        tracks: n tracks, NED, with covariances (n, 5, 5) and ``last_seen_s`` (n,).
        frame_id: the world frame (``map``).

    Returns:
        A cloud stamped ``tracks.t_s`` (see the module docstring for the layout).

    Raises:
        MalformedMessageError: on wrong shapes, ids that do not fit int32, non-finite states or
            covariances, or a ``last_seen_s`` that is NaN or ``+inf``.
    """
    ids = _ids_int32("tracks.ids", tracks.ids)
    n = ids.shape[0]
    x = _float_array("tracks.x", tracks.x, (n, 5))
    P = _float_array("tracks.P", tracks.P, (n, 5, 5))
    last_seen = _float_array("tracks.last_seen_s", tracks.last_seen_s, (n,), finite=False)
    if not (last_seen < np.inf).all():  # False for NaN and +inf; -inf (never seen) is allowed
        raise MalformedMessageError("tracks.last_seen_s: NaN or +inf (use -inf for never seen)")
    grid, f = _id_f8_grid(n, _TRACK_NFLOAT)
    if n:
        grid[:, 0] = ids
        x_enu = frames.target_state_ned_to_enu(x)
        f[:, 0:2] = x_enu[:, 0:2]
        f[:, 2] = 0.0
        f[:, 3:6] = x_enu[:, 2:5]
        f[:, 6] = last_seen
        f[:, 7:] = frames.target_cov_ned_to_enu(P).reshape(n, 25)
    return _cloud(grid, n, _TRACK_LAYOUT, tracks.t_s, frame_id)


def tracks_from_msg(msg: PointCloud2, expected_frame_id: str | None = MAP_FRAME) -> TrackArrays:
    """Inverse of :func:`tracks_to_msg` (exact).

    Args:
        msg: a cloud with exactly the :data:`TRACK_FIELDS` layout.
        expected_frame_id: the frame the header must name (None: not checked).

    Returns:
        The tracks in NED, ``t_s`` from the stamp; ``z`` is dropped.

    Raises:
        MalformedMessageError: on a wrong layout, a frame mismatch, a non-finite value, or a
            ``last_seen`` that is NaN or ``+inf``.
    """
    _check_frame("tracks header.frame_id", msg.header.frame_id, expected_frame_id)
    t_s = time_from_msg(msg.header.stamp)
    _, n = _check_cloud(msg, TRACK_FIELDS, strict=True)
    if n == 0:
        return TrackArrays(
            t_s, np.empty(0, np.int64), np.empty((0, 5)), np.empty((0, 5, 5)), np.empty(0)
        )
    ids, f = _id_f8_read(msg, n, _TRACK_NFLOAT)
    ok = np.isfinite(f)
    ok[:, 6] = f[:, 6] < np.inf  # last_seen: finite or -inf (never seen); not NaN, not +inf
    _require_finite_columns("tracks", f, _TRACK_FLOAT_NAMES, ok)
    values = np.concatenate([f[:, 0:2], f[:, 3:6]], axis=1)
    cov = f[:, 7:].reshape(n, 5, 5)
    return TrackArrays(
        t_s=t_s,
        ids=ids,
        x=frames.target_state_enu_to_ned(values),
        P=frames.target_cov_enu_to_ned(cov),
        last_seen_s=f[:, 6].astype(np.float64),
    )


# ============================================================================================
# Target truth
# ============================================================================================

#: ``/world/targets`` fields (ENU, ``z = 0``).
TARGET_FIELDS: Fields = (
    ("id", "i4"),
    ("x", "f8"),
    ("y", "f8"),
    ("z", "f8"),
    ("vx", "f8"),
    ("vy", "f8"),
)
_TARGET_FLOAT_NAMES = tuple(f[0] for f in TARGET_FIELDS[1:])


def targets_to_msg(truth: TargetTruth, frame_id: str = MAP_FRAME) -> PointCloud2:
    """Ground truth of every target -> ``PointCloud2`` with :data:`TARGET_FIELDS` (exact).

    Raises:
        MalformedMessageError: on wrong shapes, ids that do not fit int32, non-finite values.
    """
    ids = _ids_int32("truth.ids", truth.ids)
    n = ids.shape[0]
    p = _float_array("truth.p_ne_m", truth.p_ne_m, (n, 2))
    v = _float_array("truth.v_ne_mps", truth.v_ne_mps, (n, 2))
    grid, f = _id_f8_grid(n, 5)
    if n:
        grid[:, 0] = ids
        f[:, 0:2] = frames.ned_to_enu(p)
        f[:, 2] = 0.0
        f[:, 3:5] = frames.ned_to_enu(v)
    return _cloud(grid, n, cloud_layout(TARGET_FIELDS), truth.t_s, frame_id)


def targets_from_msg(msg: PointCloud2, expected_frame_id: str | None = MAP_FRAME) -> TargetTruth:
    """Inverse of :func:`targets_to_msg` (exact; ``z`` is dropped).

    Raises:
        MalformedMessageError: on a wrong layout, a frame mismatch or a non-finite value.
    """
    _check_frame("targets header.frame_id", msg.header.frame_id, expected_frame_id)
    t_s = time_from_msg(msg.header.stamp)
    _, n = _check_cloud(msg, TARGET_FIELDS, strict=True)
    if n == 0:
        return TargetTruth(t_s, np.empty(0, np.int64), np.empty((0, 2)), np.empty((0, 2)))
    ids, f = _id_f8_read(msg, n, 5)
    _require_finite_columns("targets", f, _TARGET_FLOAT_NAMES)
    return TargetTruth(
        t_s=t_s,
        ids=ids,
        p_ne_m=frames.enu_to_ned(f[:, 0:2]),
        v_ne_mps=frames.enu_to_ned(f[:, 3:5]),
    )


# ============================================================================================
# Detections
# ============================================================================================

#: ``/<uav>/camera/detections`` fields: pixel coordinates from the top-left corner.
DETECTION_FIELDS: Fields = (("id", "i4"), ("u", "f8"), ("v", "f8"))


def principal_point_px(width_px: int, height_px: int) -> tuple[float, float]:
    """The principal point ``(cx, cy) = (W/2, H/2)`` in pixels, as CameraInfo carries it."""
    return width_px / 2.0, height_px / 2.0


def detections_to_msg(det: Detections, *, frame_id: str, cx_px: float, cy_px: float) -> PointCloud2:
    """Pixel detections -> ``PointCloud2`` with :data:`DETECTION_FIELDS` (empty when none).

    Args:
        det: ids (n,) and ``eps_px`` (n, 2) measured from the image centre, Eq. (3).
        frame_id: the camera's optical frame (``<uav>/camera_optical``).
        cx_px, cy_px: principal point; ``u = cx + eps_x``, ``v = cy + eps_y``.

    Raises:
        MalformedMessageError: on wrong shapes, ids that do not fit int32, non-finite values.
    """
    ids = _ids_int32("detections.ids", det.ids)
    n = ids.shape[0]
    eps = _float_array("detections.eps_px", det.eps_px, (n, 2))
    cx, cy = _scalar("cx_px", cx_px), _scalar("cy_px", cy_px)
    grid, f = _id_f8_grid(n, 2)
    if n:
        grid[:, 0] = ids
        f[:, 0] = eps[:, 0] + cx
        f[:, 1] = eps[:, 1] + cy
    return _cloud(grid, n, cloud_layout(DETECTION_FIELDS), det.t_s, frame_id)


def detections_from_msg(
    msg: PointCloud2, *, cx_px: float, cy_px: float, expected_frame_id: str | None = None
) -> Detections:
    """Inverse of :func:`detections_to_msg` (exact up to the addition of the principal point).

    Args:
        msg: a cloud with exactly the :data:`DETECTION_FIELDS` layout.
        cx_px, cy_px: principal point (from CameraInfo, :func:`camera_info_from_msg`).
        expected_frame_id: the frame the header must name (None: not checked).

    Returns:
        ``Detections`` with ``eps_px = [u - cx, v - cy]``, shape (n, 2) (n may be 0).

    Raises:
        MalformedMessageError: on a wrong layout, a frame mismatch or a non-finite value.
    """
    _check_frame("detections header.frame_id", msg.header.frame_id, expected_frame_id)
    t_s = time_from_msg(msg.header.stamp)
    cx, cy = _scalar("cx_px", cx_px), _scalar("cy_px", cy_px)
    _, n = _check_cloud(msg, DETECTION_FIELDS, strict=True)
    if n == 0:
        return Detections(t_s=t_s, ids=np.empty(0, np.int64), eps_px=np.empty((0, 2)))
    ids, f = _id_f8_read(msg, n, 2)
    _require_finite_columns("detections", f, ("u", "v"))
    eps = np.empty((n, 2))
    eps[:, 0] = f[:, 0] - cx
    eps[:, 1] = f[:, 1] - cy
    return Detections(t_s=t_s, ids=ids, eps_px=eps)


# ============================================================================================
# Navigation solution and truth: nav_msgs/Odometry
# ============================================================================================


@dataclass(frozen=True)
class NavCovarianceNed:
    """The covariances an Odometry carries, back in the cores' frames.

    Attributes:
        P_p_ned: position covariance (3, 3) over ``[n, e, d]``, m^2.
        P_att: attitude covariance (3, 3) over ``[roll, pitch, yaw]``, rad^2.
        P_v_ned: velocity covariance (3, 3) over ``[v_n, v_e, v_d]``, (m/s)^2.
    """

    P_p_ned: FloatArray
    P_att: FloatArray
    P_v_ned: FloatArray


def _sigmas(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    s = _float_array(name, np.full(3, arr) if arr.ndim == 0 else arr, (3,))
    if (s < 0).any():
        raise MalformedMessageError(f"{name}: sigmas must be >= 0, got {s}")
    return s


def _sigmas3(name: str, value: ArrayLike) -> tuple[float, float, float]:
    """:func:`_sigmas` as three floats (no numpy for a float, an int or a float64 (3,) array)."""
    if type(value) is float or type(value) is int:
        s = float(value)
        if math.isfinite(s) and s >= 0.0:
            return s, s, s
    elif type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (3,):
        a, b, c = value.tolist()
        if math.isfinite(a + b + c) and a >= 0.0 and b >= 0.0 and c >= 0.0:
            return a, b, c
    a, b, c = _sigmas(name, value).tolist()
    return a, b, c


def nav_to_msg(
    nav: NavState,
    *,
    child_frame_id: str,
    sigma_p_ned_m: ArrayLike = 0.0,
    sigma_v_ned_mps: ArrayLike = 0.0,
    sigma_att_rad: ArrayLike = 0.0,
    frame_id: str = MAP_FRAME,
) -> Odometry:
    """A navigation solution (or the truth) -> ``nav_msgs/Odometry`` in ``map`` (ENU).

    Args:
        nav: NED position and velocity, ZYX Euler attitude of the FRD body.
        child_frame_id: the body frame, ``<uav>/base_link`` (:func:`uav_msgs_py.topics.base_link_frame`).
        sigma_p_ned_m: 1-sigma position error ``[n, e, d]`` (a scalar applies to all three).
        sigma_v_ned_mps: 1-sigma velocity error ``[n, e, d]``.
        sigma_att_rad: 1-sigma attitude error ``[roll, pitch, yaw]``.
        frame_id: the world frame.

    Returns:
        Position ENU, orientation FLU w.r.t. ENU, twist in the FLU body frame, covariances as
        in the module docstring.  Zero sigmas (the default, for truth) give zero covariance.

    Raises:
        MalformedMessageError: on wrong shapes, non-finite values or negative sigmas.
    """
    # one pose: floats and the math module (numpy's per-call overhead dwarfs 3-vectors)
    pn, pe, pd = _vec3("nav.p_ned_m", nav.p_ned_m)
    vn, ve, vd = _vec3("nav.v_ned_mps", nav.v_ned_mps)
    roll, pitch, yaw = _vec3("nav.roll/pitch/yaw_rad", [nav.roll_rad, nav.pitch_rad, nav.yaw_rad])
    spn, spe, spd = _sigmas3("sigma_p_ned_m", sigma_p_ned_m)
    svn, sve, svd = _sigmas3("sigma_v_ned_mps", sigma_v_ned_mps)
    sar, sap, say = _sigmas3("sigma_att_rad", sigma_att_rad)

    q = frames.euler_ned_to_quat_enu_scalar(roll, pitch, yaw)
    R = frames.quat_to_rotation_scalar(*q)  # R_flu_to_enu
    ex, ey, ez = ve, vn, -vd  # v_enu; the body velocity is R^T v_enu
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R

    msg = Odometry()
    hdr = msg.header
    hdr.stamp.sec, hdr.stamp.nanosec = _sec_nanosec(nav.t_s)
    hdr.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    pose = msg.pose.pose
    pos = pose.position
    pos.x, pos.y, pos.z = pe, pn, -pd
    o = pose.orientation
    o.x, o.y, o.z, o.w = q
    lin = msg.twist.twist.linear
    lin.x = r00 * ex + r10 * ey + r20 * ez
    lin.y = r01 * ex + r11 * ey + r21 * ez
    lin.z = r02 * ex + r12 * ey + r22 * ez

    # the covariances are zero-initialised numpy arrays of the message: fill them in place
    if spn or spe or spd or sar or sap or say:
        pc = msg.pose.covariance  # [n, e, d] -> [x = e, y = n, z], then roll, pitch, yaw
        pc[0], pc[7], pc[14] = spe * spe, spn * spn, spd * spd
        pc[21], pc[28], pc[35] = sar * sar, sap * sap, say * say
    if svn or sve or svd:
        # R^T diag(sigma_v_enu^2) R, symmetrised
        s2 = (sve * sve, svn * svn, svd * svd)
        P = [[sum(R[j][i] * s2[j] * R[j][k] for j in range(3)) for k in range(3)] for i in range(3)]
        tc = msg.twist.covariance
        for i in range(3):
            for k in range(3):
                tc[6 * i + k] = 0.5 * (P[i][k] + P[k][i])
    return msg


def _odometry_quat(msg: Odometry) -> FloatArray:
    o = msg.pose.pose.orientation
    q = _float_array("pose.pose.orientation", [o.x, o.y, o.z, o.w], (4,))
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-6:
        raise MalformedMessageError(
            f"pose.pose.orientation: quaternion norm must be 1, got {norm!r}"
        )
    return q


def nav_from_msg(
    msg: Odometry,
    *,
    expected_frame_id: str | None = MAP_FRAME,
    expected_child_frame_id: str | None = None,
) -> NavState:
    """Inverse of :func:`nav_to_msg`: position exact, attitude to ~1e-15 rad, velocity to
    ~1e-15 relative (it is rotated into the body frame and back).

    Args:
        msg: an Odometry in the ENU world frame with the twist in the FLU body frame.
        expected_frame_id: the frame ``header.frame_id`` must name (None: not checked).
        expected_child_frame_id: the frame ``child_frame_id`` must name (None: not checked).

    Raises:
        MalformedMessageError: on a frame mismatch, a non-finite value or a quaternion whose
            norm differs from 1 by more than 1e-6.
    """
    _check_frame("odometry header.frame_id", msg.header.frame_id, expected_frame_id)
    _check_frame("odometry child_frame_id", msg.child_frame_id, expected_child_frame_id)
    pose = msg.pose.pose
    pos, o, lin = pose.position, pose.orientation, msg.twist.twist.linear
    return _nav_state(
        time_from_msg(msg.header.stamp),
        (pos.x, pos.y, pos.z),
        (o.x, o.y, o.z, o.w),
        (lin.x, lin.y, lin.z),
    )


def _nav_state(
    t_s: float,
    p_enu: tuple[float, float, float],
    q: tuple[float, float, float, float],
    v_flu: tuple[float, float, float],
) -> NavState:
    """The validated NavState of an Odometry's values (:func:`nav_from_msg`, :func:`nav_from_cdr`)."""
    px, py, pz = p_enu
    _finite_fields("pose.pose.position", px, py, pz)
    qx, qy, qz, qw = q
    if not (math.isfinite(qx) and math.isfinite(qy) and math.isfinite(qz) and math.isfinite(qw)):
        _float_array("pose.pose.orientation", list(q), (4,))  # raises, naming the index
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(norm - 1.0) > 1e-6:
        raise MalformedMessageError(
            f"pose.pose.orientation: quaternion norm must be 1, got {norm!r}"
        )
    lx, ly, lz = v_flu
    _finite_fields("twist.twist.linear", lx, ly, lz)
    roll, pitch, yaw = frames.quat_enu_to_euler_ned_scalar(qx, qy, qz, qw)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = frames.quat_to_rotation_scalar(qx, qy, qz, qw)
    ve = r00 * lx + r01 * ly + r02 * lz  # v_enu = R_flu_to_enu v_flu
    vn = r10 * lx + r11 * ly + r12 * lz
    vu = r20 * lx + r21 * ly + r22 * lz
    return NavState(
        t_s=t_s,
        p_ned_m=np.array([py, px, -pz]),
        v_ned_mps=np.array([vn, ve, -vu]),
        roll_rad=roll,
        pitch_rad=pitch,
        yaw_rad=yaw,
    )


# The CDR (XCDR1) of nav_msgs/Odometry, as the middleware delivers it to a raw subscription:
# a 4-byte encapsulation header (0x0001 little endian, 0x0000 big endian), then, aligned
# relative to the end of that header, Header (int32 sec, uint32 nanosec, string frame_id),
# string child_frame_id, then 8-aligned float64: pose.position (3), pose.orientation (4),
# pose.covariance (36), twist.linear (3), twist.angular (3), twist.covariance (36).
_ODOM_DOUBLES = 3 + 4 + 36 + 3 + 3 + 36
_ODOM_LINEAR = 3 + 4 + 36  # index of twist.linear among the float64 values


def _cdr_string(buf: bytes, off: int, order: str, what: str) -> tuple[str, int]:
    """A CDR string at payload offset ``off`` (4-aligned length incl. the NUL, then the bytes)."""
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
    data: bytes,
    *,
    expected_frame_id: str | None = MAP_FRAME,
    expected_child_frame_id: str | None = None,
) -> tuple[int, NavState]:
    """:func:`nav_from_msg` of a serialised ``nav_msgs/Odometry`` (a ``raw=True`` subscription).

    The same values, checks and errors as :func:`nav_from_msg` of the deserialised message,
    without building the message's ~10 Python objects and two numpy arrays (~100 us).

    Returns:
        ``(stamp_ns, nav)``: the stamp in integer nanoseconds (:func:`stamp_ns`) and the state.

    Raises:
        MalformedMessageError: as :func:`nav_from_msg`, and on bytes that are not an Odometry's CDR.
    """
    buf = bytes(data)
    if len(buf) < 4 or buf[0] != 0 or buf[1] not in (0, 1):
        raise MalformedMessageError(f"odometry CDR: unknown encapsulation {buf[:2]!r}")
    order = "<" if buf[1] == 1 else ">"
    try:
        sec, nanosec = struct.unpack_from(order + "iI", buf, 4)
        frame_id, off = _cdr_string(buf, 8, order, "odometry header.frame_id")
        child, off = _cdr_string(buf, off, order, "odometry child_frame_id")
        off = (off + 7) & ~7
        v = struct.unpack_from(f"{order}{_ODOM_DOUBLES}d", buf, 4 + off)
    except struct.error as exc:
        raise MalformedMessageError(f"odometry CDR: truncated ({exc})") from None
    _check_frame("odometry header.frame_id", frame_id, expected_frame_id)
    _check_frame("odometry child_frame_id", child, expected_child_frame_id)
    key = stamp_ns(Time(sec=sec, nanosec=nanosec)) if sec >= 0 and nanosec < _NS_PER_S else None
    if key is None:
        stamp_ns(Time(sec=max(sec, 0), nanosec=nanosec))  # raises: nanosec out of range
        raise MalformedMessageError(f"stamp.sec: must be >= 0, got {sec}")
    i = _ODOM_LINEAR
    return key, _nav_state(key / _NS_PER_S, (v[0], v[1], v[2]), (v[3], v[4], v[5], v[6]),
                           (v[i], v[i + 1], v[i + 2]))


def nav_covariance_from_msg(msg: Odometry) -> NavCovarianceNed:
    """The covariances of an Odometry back in NED / roll-pitch-yaw (see :class:`NavCovarianceNed`).

    Position and attitude blocks are exact; the velocity block is rotated back from the body
    frame (and symmetrised), so it matches the sigmas given to :func:`nav_to_msg` to ~1e-17.

    Raises:
        MalformedMessageError: when a covariance is not 36 finite values or the quaternion is bad.
    """
    pose_cov = _float_array("pose.covariance", msg.pose.covariance, (36,)).reshape(6, 6)
    twist_cov = _float_array("twist.covariance", msg.twist.covariance, (36,)).reshape(6, 6)
    R_flu_to_enu = frames.quat_to_rotation(_odometry_quat(msg))
    P_v_enu = R_flu_to_enu @ twist_cov[:3, :3] @ R_flu_to_enu.T
    return NavCovarianceNed(
        P_p_ned=frames.cov_enu_to_ned(pose_cov[:3, :3]),
        P_att=pose_cov[3:, 3:].copy(),
        P_v_ned=frames.cov_enu_to_ned(0.5 * (P_v_enu + P_v_enu.T)),
    )


# ============================================================================================
# Gimbal: sensor_msgs/JointState
# ============================================================================================


def gimbal_to_msg(gimbal: GimbalState, frame_id: str = "") -> JointState:
    """Gimbal angles and the usable flag -> ``sensor_msgs/JointState``.

    ``name = [gimbal_azimuth, gimbal_elevation]``, ``position = [az, el]`` (rad),
    ``velocity = []``, ``effort = [u, u]`` with ``u = 1.0`` usable, ``0.0`` during a pose change.

    Raises:
        MalformedMessageError: on a non-finite angle.
    """
    az = _scalar("gimbal.azimuth_rad", gimbal.azimuth_rad)
    el = _scalar("gimbal.elevation_rad", gimbal.elevation_rad)
    u = 1.0 if gimbal.usable else 0.0
    return JointState(
        header=header(gimbal.t_s, frame_id),
        name=[GIMBAL_AZIMUTH_JOINT, GIMBAL_ELEVATION_JOINT],
        position=[az, el],
        velocity=[],
        effort=[u, u],
    )


def gimbal_from_msg(msg: JointState) -> GimbalState:
    """Inverse of :func:`gimbal_to_msg` (exact); joints found by name, in any order.

    Raises:
        MalformedMessageError: when a gimbal joint is missing, the lengths of ``name``,
            ``position`` (and a non-empty ``effort``) differ, an angle is not finite, or the
            effort flags are not all 1.0 or all 0.0.
    """
    names = list(msg.name)
    if len(msg.position) != len(names):
        raise MalformedMessageError(
            f"joint_states position: {len(msg.position)} values for {len(names)} names"
        )
    effort = list(msg.effort)
    if effort and len(effort) != len(names):
        raise MalformedMessageError(
            f"joint_states effort: {len(effort)} values for {len(names)} names"
        )
    idx = {}
    for joint in (GIMBAL_AZIMUTH_JOINT, GIMBAL_ELEVATION_JOINT):
        if joint not in names:
            raise MalformedMessageError(f"joint_states name: missing joint {joint!r} (got {names})")
        idx[joint] = names.index(joint)
    az = _scalar(
        f"joint_states position[{GIMBAL_AZIMUTH_JOINT}]", msg.position[idx[GIMBAL_AZIMUTH_JOINT]]
    )
    el = _scalar(
        f"joint_states position[{GIMBAL_ELEVATION_JOINT}]",
        msg.position[idx[GIMBAL_ELEVATION_JOINT]],
    )
    usable = True
    if effort:
        flags = {effort[i] for i in idx.values()}
        if flags == {1.0}:
            usable = True
        elif flags == {0.0}:
            usable = False
        else:
            raise MalformedMessageError(
                f"joint_states effort: usable flag must be 1.0 or 0.0 on both gimbal joints, got {sorted(flags)}"
            )
    return GimbalState(
        t_s=time_from_msg(msg.header.stamp), azimuth_rad=az, elevation_rad=el, usable=usable
    )


# ============================================================================================
# Points: geometry_msgs/PointStamped
# ============================================================================================


def point_to_msg(p_ned_m: ArrayLike, t_s: float, frame_id: str = MAP_FRAME) -> PointStamped:
    """A NED point (3,) -> ``geometry_msgs/PointStamped`` in ``map`` (ENU; exact).

    Raises:
        MalformedMessageError: on a wrong shape or a non-finite value.
    """
    n, e, d = _vec3("p_ned_m", p_ned_m)
    msg = PointStamped()
    hdr = msg.header
    hdr.stamp.sec, hdr.stamp.nanosec = _sec_nanosec(t_s)
    hdr.frame_id = frame_id
    pt = msg.point
    pt.x, pt.y, pt.z = e, n, -d
    return msg


def point_from_msg(
    msg: PointStamped, expected_frame_id: str | None = MAP_FRAME
) -> tuple[float, FloatArray]:
    """Inverse of :func:`point_to_msg`: ``(t_s, p_ned_m)`` with ``p_ned_m`` shape (3,) (exact).

    Raises:
        MalformedMessageError: on a frame mismatch or a non-finite coordinate.
    """
    _check_frame("point header.frame_id", msg.header.frame_id, expected_frame_id)
    pt = msg.point
    x, y, z = pt.x, pt.y, pt.z
    _finite_fields("point", x, y, z)
    return time_from_msg(msg.header.stamp), np.array([y, x, -z])


def stamped_point_from_msg(msg: PointStamped) -> tuple[int, FloatArray]:
    """:func:`point_from_msg` keyed by the stamp in integer nanoseconds (for stamp matching)."""
    return stamp_ns(msg.header.stamp), point_from_msg(msg)[1]


def stamped_tracks_from_msg(msg: PointCloud2) -> tuple[int, TrackArrays]:
    """:func:`tracks_from_msg` keyed by the stamp in integer nanoseconds (for stamp matching)."""
    return stamp_ns(msg.header.stamp), tracks_from_msg(msg)


# ============================================================================================
# Camera: sensor_msgs/CameraInfo
# ============================================================================================


@dataclass(frozen=True)
class PinholeParams:
    """What a CameraInfo of this graph carries: a square-pixel pinhole without distortion.

    Attributes:
        width_px, height_px: image size.
        focal_px: focal length f in pixels (``fx = fy``).
        cx_px, cy_px: principal point (``W/2, H/2`` from :func:`camera_info_to_msg`).
        frame_id: the optical frame.
    """

    width_px: int
    height_px: int
    focal_px: float
    cx_px: float
    cy_px: float
    frame_id: str

    @property
    def fov_rad(self) -> float:
        """Full horizontal field of view, ``2 atan(W / (2 f))``."""
        return 2.0 * math.atan(self.width_px / (2.0 * self.focal_px))


def camera_info_to_msg(
    *,
    width_px: int,
    height_px: int,
    focal_px: float,
    frame_id: str,
    t_s: float = 0.0,
    fov_rad: float | None = None,
) -> CameraInfo:
    """A pinhole camera -> ``sensor_msgs/CameraInfo`` (no distortion, principal point centred).

    Args:
        width_px, height_px: image size (the camera config's fields).
        focal_px: focal length in pixels.
        frame_id: the optical frame (``<uav>/camera_optical``).
        t_s: stamp.
        fov_rad: when given, checked against ``focal_px``: ``(W/2) / tan(fov/2)`` must equal
            it within 1e-9 relative (catches a config whose f and FOV disagree).

    Raises:
        MalformedMessageError: on non-positive sizes or focal length, or an inconsistent FOV.
    """
    if int(width_px) != width_px or int(height_px) != height_px or width_px <= 0 or height_px <= 0:
        raise MalformedMessageError(
            f"width_px, height_px: positive integers required, got {width_px}, {height_px}"
        )
    f = _scalar("focal_px", focal_px)
    if f <= 0.0:
        raise MalformedMessageError(f"focal_px: must be > 0, got {focal_px}")
    if fov_rad is not None:
        f_fov = (width_px / 2.0) / math.tan(_scalar("fov_rad", fov_rad) / 2.0)
        if not math.isclose(f, f_fov, rel_tol=1e-9):
            raise MalformedMessageError(
                f"focal_px: {f} px disagrees with fov_rad {fov_rad} (f = {f_fov} px)"
            )
    cx, cy = principal_point_px(int(width_px), int(height_px))
    return CameraInfo(
        header=header(t_s, frame_id),
        width=int(width_px),
        height=int(height_px),
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=np.array([f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0]),
        r=np.eye(3).reshape(9),
        p=np.array([f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
    )


def camera_info_from_msg(msg: CameraInfo, expected_frame_id: str | None = None) -> PinholeParams:
    """Inverse of :func:`camera_info_to_msg`.

    Raises:
        MalformedMessageError: on a frame mismatch, non-positive sizes, non-finite or
            non-positive focal length, ``fx != fy``, a skew, or a non-zero distortion.
    """
    _check_frame("camera_info header.frame_id", msg.header.frame_id, expected_frame_id)
    if msg.width <= 0 or msg.height <= 0:
        raise MalformedMessageError(
            f"camera_info width, height: must be > 0, got {msg.width}, {msg.height}"
        )
    K = _float_array("camera_info k", msg.k, (9,)).reshape(3, 3)
    if K[0, 0] <= 0.0 or K[0, 0] != K[1, 1]:
        raise MalformedMessageError(
            f"camera_info k: need fx = fy > 0 (square pixels), got fx={K[0, 0]}, fy={K[1, 1]}"
        )
    if K[0, 1] != 0.0 or K[1, 0] != 0.0 or K[2, 0] != 0.0 or K[2, 1] != 0.0 or K[2, 2] != 1.0:
        raise MalformedMessageError(
            f"camera_info k: not a pinhole matrix without skew: {K.tolist()}"
        )
    d = _float_array("camera_info d", list(msg.d), (-1,))
    if (d != 0.0).any():
        raise MalformedMessageError(f"camera_info d: distortion is not supported, got {d.tolist()}")
    return PinholeParams(
        width_px=int(msg.width),
        height_px=int(msg.height),
        focal_px=float(K[0, 0]),
        cx_px=float(K[0, 2]),
        cy_px=float(K[1, 2]),
        frame_id=msg.header.frame_id,
    )


# ============================================================================================
# Initial cues: /world/cues (added with the node graph, issue 4)
# ============================================================================================

#: ``/world/cues`` fields (frame ``map``, ENU): where each track starts and how uncertain it is.
#: ``sigma_p`` (m) and ``sigma_v`` (m/s) are the 1-sigma cue errors per axis (P0, DESIGN.md).
CUE_FIELDS: Fields = (
    ("id", "i4"),
    ("x", "f8"),
    ("y", "f8"),
    ("vx", "f8"),
    ("vy", "f8"),
    ("sigma_p", "f8"),
    ("sigma_v", "f8"),
)
_CUE_FLOAT_NAMES = tuple(f[0] for f in CUE_FIELDS[1:])


@dataclass(frozen=True)
class CueArrays:
    """The initial cue of every target, NED: ids (n,), ``p_ne_m`` and ``v_ne_mps`` (n, 2),
    per-target 1-sigma errors ``sigma_p_m`` and ``sigma_v_mps`` (n,)."""

    t_s: float
    ids: NDArray[np.int64]
    p_ne_m: FloatArray
    v_ne_mps: FloatArray
    sigma_p_m: FloatArray
    sigma_v_mps: FloatArray


def cues_to_msg(
    ids: ArrayLike,
    p_ne_m: ArrayLike,
    v_ne_mps: ArrayLike,
    sigma_p_m: ArrayLike,
    sigma_v_mps: ArrayLike,
    *,
    t_s: float = 0.0,
    frame_id: str = MAP_FRAME,
) -> PointCloud2:
    """Initial cues -> ``PointCloud2`` with :data:`CUE_FIELDS` (exact).

    Args:
        ids: target ids (n,).
        p_ne_m, v_ne_mps: cued positions and velocities, NED horizontal, (n, 2).
        sigma_p_m, sigma_v_mps: 1-sigma errors, scalars (every target) or (n,), >= 0.
        t_s: stamp.

    Raises:
        MalformedMessageError: on wrong shapes, ids that do not fit int32, non-finite values
            or negative sigmas.
    """
    ids32 = _ids_int32("cues.ids", ids)
    n = ids32.shape[0]
    p = _float_array("cues.p_ne_m", p_ne_m, (n, 2))
    v = _float_array("cues.v_ne_mps", v_ne_mps, (n, 2))
    sp = _float_array("cues.sigma_p_m", np.broadcast_to(np.asarray(sigma_p_m, float), (n,)), (n,))
    sv = _float_array("cues.sigma_v_mps", np.broadcast_to(np.asarray(sigma_v_mps, float), (n,)), (n,))
    if (sp < 0).any() or (sv < 0).any():
        raise MalformedMessageError("cues.sigma_p_m / sigma_v_mps: sigmas must be >= 0")
    grid, f = _id_f8_grid(n, 6)
    if n:
        grid[:, 0] = ids32
        f[:, 0:2] = frames.ned_to_enu(p)
        f[:, 2:4] = frames.ned_to_enu(v)
        f[:, 4] = sp
        f[:, 5] = sv
    return _cloud(grid, n, cloud_layout(CUE_FIELDS), t_s, frame_id)


def cues_from_msg(msg: PointCloud2, expected_frame_id: str | None = MAP_FRAME) -> CueArrays:
    """Inverse of :func:`cues_to_msg` (exact).

    Raises:
        MalformedMessageError: on a wrong layout, a frame mismatch, a non-finite value or a
            negative sigma.
    """
    _check_frame("cues header.frame_id", msg.header.frame_id, expected_frame_id)
    t_s = time_from_msg(msg.header.stamp)
    _, n = _check_cloud(msg, CUE_FIELDS, strict=True)
    if n == 0:
        e = np.empty(0)
        return CueArrays(t_s, np.empty(0, np.int64), np.empty((0, 2)), np.empty((0, 2)), e, e.copy())
    ids, f = _id_f8_read(msg, n, 6)
    _require_finite_columns("cues", f, _CUE_FLOAT_NAMES)
    if (f[:, 4:6] < 0).any():
        raise MalformedMessageError("cues fields 'sigma_p', 'sigma_v': sigmas must be >= 0")
    return CueArrays(
        t_s=t_s,
        ids=ids,
        p_ne_m=frames.enu_to_ned(f[:, 0:2]),
        v_ne_mps=frames.enu_to_ned(f[:, 2:4]),
        sigma_p_m=f[:, 4].astype(np.float64),
        sigma_v_mps=f[:, 5].astype(np.float64),
    )
