"""The PointCloud2 codec: field lists <-> numpy structured arrays (no ROS import).

Layout (what :func:`encode_points` writes and a strict :func:`decode_points` requires):
``height = 1``, ``width = n``, little endian, fields packed in the listed order with no
padding (``point_step`` = sum of field sizes; a field with ``count = c`` is ``c`` consecutive
values, a numpy sub-array field of shape ``(c,)``), ``is_dense = True``; the data is the
structured array's bytes, so the round trip is exact.  An empty cloud (``width = 0``) still
carries its fields.

Decoding reads any object with the PointCloud2 attribute shape: an rclpy message (``data`` an
``array.array('B')``, ``fields`` sensor_msgs PointField objects) or a rosbags message (``data``
a numpy ``uint8`` array, ``fields`` rosbags PointField objects): each field is read by its
``name``, ``offset``, ``datatype`` and ``count``.
"""

from __future__ import annotations

import operator
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.wire.values import FloatArray, require_finite

#: A PointCloud2 field list: ``(name, numpy type code)`` pairs, e.g. ``(('id', 'i4'), ('x', 'f8'))``,
#: or ``(name, code, count)`` triples for a field of ``count`` consecutive values (PointField
#: ``count``), e.g. ``('cov', 'f8', 25)``; a pair has count 1.
Fields = tuple[tuple[str, str] | tuple[str, str, int], ...]

#: numpy type code -> PointField datatype (the constants of sensor_msgs/PointField).
DATATYPE: dict[str, int] = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8}
#: PointField datatype -> numpy type code.
CODE: dict[int, str] = {v: k for k, v in DATATYPE.items()}
_FIELD_KEY = operator.attrgetter("name", "offset", "datatype", "count")

#: Signature of one field: ``(name, offset, datatype, count)``.
Signature = tuple[tuple[str, int, int, int], ...]


@dataclass(frozen=True)
class CloudLayout:
    """The packed layout of a field list (cached per field list and byte order).

    Attributes:
        fields: the field list.
        dtype: the packed numpy structured dtype (explicit byte order).
        point_step: bytes per point.
        signature: ``(name, offset, datatype, count)`` per field, what a reader compares.
    """

    fields: Fields
    dtype: np.dtype
    point_step: int
    signature: Signature

    def offset(self, name: str) -> int:
        """Byte offset of a field."""
        fields = self.dtype.fields
        assert fields is not None  # a structured dtype by construction
        return int(fields[name][1])


def _field_count(field: tuple[str, str] | tuple[str, str, int]) -> int:
    return int(field[2]) if len(field) > 2 else 1


@cache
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
    offsets, formats, signature = [], [], []
    offset = 0
    for field in fields:
        name, code, count = field[0], field[1], _field_count(field)
        if code not in DATATYPE:
            raise ValueError(
                f"field {name!r}: unsupported type code {code!r}; use one of {sorted(DATATYPE)}"
            )
        if count < 1:
            raise ValueError(f"field {name!r}: count must be >= 1, got {count}")
        dt = np.dtype(order + code) if count == 1 else np.dtype((order + code, (count,)))
        offsets.append(offset)
        formats.append(dt)
        signature.append((name, offset, DATATYPE[code], count))
        offset += dt.itemsize
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": offset})
    return CloudLayout(tuple(fields), dtype, offset, tuple(signature))


def fields_of(dtype: np.dtype) -> Fields:
    """The field list of a numpy structured dtype (in its field order); a 1-D sub-array field
    of shape ``(count,)`` becomes ``(name, code, count)``.

    Raises:
        ValueError: for a dtype that is not structured or has a sub-array of more than 1-D.
    """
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


def fields_of_cloud(msg: Any) -> Fields:
    """The field list a cloud declares (its own ``fields``, in order).

    Raises:
        MalformedMessageError: on a datatype that is not one of the 8 PointField types or a
            count < 1.
    """
    out: list[tuple[str, str] | tuple[str, str, int]] = []
    for f in msg.fields:
        code = CODE.get(int(f.datatype))
        count = int(f.count)
        if code is None or count < 1:
            raise MalformedMessageError(
                f"PointCloud2 field {f.name!r}: datatype {f.datatype} count {f.count} not "
                "supported (the 8 PointField types, count >= 1)"
            )
        out.append((str(f.name), code) if count == 1 else (str(f.name), code, count))
    return tuple(out)


# The PointField objects a writer made for a layout: a cloud that carries these very objects
# (the writer's own message, in-process) is checked by identity instead of by value.
# Keyed by the id of the cached layout (layouts live as long as the process).
_KNOWN_FIELD_OBJECTS: dict[int, tuple[object, ...]] = {}


def remember_field_objects(layout: CloudLayout, objects: Sequence[object]) -> None:
    """Record the (shared, read-only) PointField objects a writer puts in every cloud of
    ``layout`` (one returned by :func:`cloud_layout`); :func:`check_cloud` then accepts them
    by identity."""
    _KNOWN_FIELD_OBJECTS[id(cloud_layout(layout.fields))] = tuple(objects)


def _float_field_names(layout: CloudLayout) -> list[str]:
    return [f[0] for f in layout.fields if f[1][0] == "f"]


def check_points_finite(
    points: np.ndarray, layout: CloudLayout, allow_nonfinite: Collection[str] = ()
) -> None:
    """Raise naming the first float field of ``points`` (not in ``allow_nonfinite``) that holds
    a non-finite value."""
    for name in _float_field_names(layout):
        if name not in allow_nonfinite:
            require_finite(f"field {name!r}", points[name])


def _signature_error(want: Signature, got: list[tuple[str, int, int, int]]) -> MalformedMessageError:
    for w, have in zip(want, got + [None] * len(want)):
        if w != have:
            return MalformedMessageError(
                f"PointCloud2 fields: expected field (name, offset, datatype, count) = "
                f"{w}, got {have}; expected layout {[s[0] for s in want]}"
            )
    extra = [g[0] for g in got[len(want):]]
    return MalformedMessageError(f"PointCloud2 fields: unexpected extra field(s) {extra}")


def check_cloud(
    msg: Any, fields: Fields, strict: bool = True, also: Collection[Signature] = ()
) -> tuple[CloudLayout, int]:
    """Validate a cloud against a field list; return the layout to read it with and n.

    Args:
        msg: the cloud (rclpy or rosbags message).
        fields: the expected field list.
        strict: require exactly the packed layout of :func:`cloud_layout` (fields in order,
            offsets, ``point_step``).  With ``strict=False`` any cloud that has the fields (right
            datatype and count) at any offsets is read, extra fields and padding ignored.
        also: other field signatures accepted as the same bytes (strict only; e.g. an older
            naming of the same packed layout).

    Raises:
        MalformedMessageError: on a wrong field layout, ``point_step``, ``row_step`` or data
            length.
    """
    layout = cloud_layout(fields, bool(msg.is_bigendian))
    n = int(msg.height) * int(msg.width)
    msg_fields = msg.fields
    known = _KNOWN_FIELD_OBJECTS.get(id(layout)) if strict else None
    if (
        known is not None
        and len(msg_fields) == len(known)
        and all(a is b for a, b in zip(msg_fields, known))
    ):
        got = list(layout.signature)  # fast path: the very PointField objects of the writer
    else:
        got = list(map(_FIELD_KEY, msg_fields))
    by_name: dict[str, tuple[str, int, int, int]] = {}
    if strict:
        if got != list(layout.signature) and tuple(got) not in also:
            raise _signature_error(layout.signature, got)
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
            size = np.dtype(CODE[datatype]).itemsize * count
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
        layout = CloudLayout(layout.fields, dtype, int(msg.point_step), ())
    return layout, n


def decode_points(
    msg: Any,
    fields: Fields | None = None,
    *,
    allow_nonfinite: Collection[str] = (),
    strict: bool = True,
) -> np.ndarray:
    """A PointCloud2 (rclpy or rosbags message) -> numpy structured array (a copy owning its data).

    Args:
        msg: the cloud.
        fields: the expected field list; ``None``: the cloud's own field list
            (:func:`fields_of_cloud`), read at its offsets (``strict=False`` implied).
        allow_nonfinite: float fields allowed to hold NaN/inf.
        strict: see :func:`check_cloud`.

    Returns:
        Shape (n,) with dtype ``cloud_layout(fields).dtype`` (little endian; big-endian data is
        byte-swapped), ``n = height * width``.

    Raises:
        MalformedMessageError: on a wrong field layout, ``point_step``, ``row_step`` or data
            length, or a non-finite value in a float field not in ``allow_nonfinite``.
    """
    if fields is None:
        fields, strict = fields_of_cloud(msg), False
    layout, n = check_cloud(msg, fields, strict)
    out_layout = cloud_layout(fields)
    out_dtype = out_layout.dtype
    if n == 0:
        return np.empty(0, out_dtype)
    raw = np.frombuffer(msg.data, dtype=layout.dtype, count=n)
    if raw.dtype == out_dtype:
        points = raw.copy()
    else:
        points = np.empty(n, out_dtype)
        for name in out_dtype.names or ():
            points[name] = raw[name]
    check_points_finite(points, out_layout, allow_nonfinite)
    return points


def encode_points(
    points: np.ndarray, fields: Fields | None = None, *, allow_nonfinite: Collection[str] = ()
) -> tuple[CloudLayout, np.ndarray]:
    """A numpy structured array -> its packed layout and contiguous little-endian points.

    Args:
        points: structured array, shape (n,).
        fields: the field list to write (default: that of ``points.dtype``); the array's fields
            are converted to it when the dtype differs (byte order, padding, types).
        allow_nonfinite: float fields allowed to hold NaN/inf (default: none).

    Returns:
        ``(layout, packed)``: ``packed.tobytes()`` is the cloud's ``data``.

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
    check_points_finite(points, layout, allow_nonfinite)
    return layout, np.ascontiguousarray(points)


# ============================================================================================
# The ``(id int32, k x float64)`` layouts of this graph, read and written as two views
# ============================================================================================


def id_f8_grid(n: int, nf: int) -> tuple[NDArray[np.int32], FloatArray]:
    """A packed ``(id int32, nf x float64)`` record buffer: the int32 grid and its float view.

    The grid has shape (n, 1 + 2 nf); column 0 is the id, columns 1: seen as float64 are the
    ``nf`` float fields (unaligned by 4 bytes, which numpy handles).
    """
    grid = np.empty((n, 1 + 2 * nf), dtype="<i4")
    return grid, grid[:, 1:].view("<f8")


def id_f8_read(msg: Any, n: int, nf: int) -> tuple[NDArray[np.int64], FloatArray]:
    """Ids (n,) and float fields (n, nf) of a validated ``(id int32, nf x float64)`` cloud.

    The float fields are a read-only view of ``msg.data`` (a message delivered in-process is
    shared by its subscribers: an in-place edit raises instead of changing the others' input).
    """
    order = ">" if msg.is_bigendian else "<"
    grid = np.frombuffer(msg.data, dtype=order + "i4").reshape(n, 1 + 2 * nf)
    grid.flags.writeable = False  # over an array.array (an in-process message) frombuffer's view is writable
    ids = grid[:, 0].astype(np.int64)
    values = grid[:, 1:].view(order + "f8")
    if msg.is_bigendian:
        values = values.astype(np.float64)  # native byte order for everything downstream
    return ids, values
