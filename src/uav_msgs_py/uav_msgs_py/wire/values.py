"""Time arithmetic and value checks shared by the wire readers and writers (no ROS import).

Every check raises :class:`~uav_msgs_py.errors.MalformedMessageError` naming the field.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.errors import MalformedMessageError

FloatArray = NDArray[np.float64]

NS_PER_S = 1_000_000_000
_INT32_MAX = 2**31 - 1


# ============================================================================================
# Time
# ============================================================================================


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
    return t_ns / NS_PER_S


def sec_nanosec(t_s: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a ``builtin_interfaces/Time`` for a time in seconds.

    Raises:
        MalformedMessageError: for NaN, inf, a negative time or one beyond int32 seconds.
    """
    sec, nanosec = divmod(time_s_to_ns(t_s), NS_PER_S)
    if sec > _INT32_MAX:
        raise MalformedMessageError(f"stamp: {t_s!r} s does not fit builtin_interfaces/Time")
    return sec, nanosec


def stamp_ns_of(sec: int, nanosec: int) -> int:
    """Integer nanoseconds of a stamp's ``(sec, nanosec)``.

    Raises:
        MalformedMessageError: when ``nanosec`` is not in ``[0, 1e9)`` or ``sec`` is negative.
    """
    if not 0 <= nanosec < NS_PER_S:
        raise MalformedMessageError(f"stamp.nanosec: must be in [0, 1e9), got {nanosec}")
    if sec < 0:
        raise MalformedMessageError(f"stamp.sec: must be >= 0, got {sec}")
    return int(sec) * NS_PER_S + int(nanosec)


def stamp_ns(stamp: Any) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``: the key to match lockstep stamps.

    Raises:
        MalformedMessageError: when ``nanosec`` is not in ``[0, 1e9)`` or ``sec`` is negative.
    """
    sec, nanosec = stamp.sec, stamp.nanosec
    if 0 <= nanosec < NS_PER_S and sec >= 0:
        return int(sec) * NS_PER_S + int(nanosec)
    return stamp_ns_of(sec, nanosec)  # raises


def time_from_msg(stamp: Any) -> float:
    """Seconds of a ``builtin_interfaces/Time`` (inverse of ``time_to_msg``).

    Raises:
        MalformedMessageError: see :func:`stamp_ns`.
    """
    return stamp_ns(stamp) / NS_PER_S


def check_frame(what: str, frame_id: str, expected: str | None) -> None:
    """Raise unless ``frame_id`` is ``expected`` (``None``: anything goes)."""
    if expected is not None and frame_id != expected:
        raise MalformedMessageError(f"{what}: expected frame {expected!r}, got {frame_id!r}")


# ============================================================================================
# Values
# ============================================================================================


def float_array(
    name: str, value: ArrayLike, shape: tuple[int, ...], finite: bool = True
) -> FloatArray:
    """``value`` as float64 of exactly ``shape`` (-1 = any length), all finite unless told; a
    read-only view when it is ``value``'s own memory (a message's array: the subscribers of a
    message delivered in-process share it), else a new array.

    Raises:
        MalformedMessageError: on a value that is not a float array of that shape, or a
            non-finite entry (when ``finite``).
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MalformedMessageError(f"{name}: not a float array ({exc})") from None
    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("n" if s == -1 else str(s) for s in shape) + ")"
        raise MalformedMessageError(f"{name}: expected shape {want}, got {arr.shape}")
    if finite:
        require_finite(name, arr)
    if arr is value or arr.base is not None:  # value's memory: never written through this array
        arr = arr.view()
        arr.flags.writeable = False
    return arr


def require_finite(name: str, arr: NDArray[np.floating]) -> None:
    """Raise naming the first non-finite entry of ``arr``."""
    if arr.size and not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))
        raise MalformedMessageError(
            f"{name}: {len(bad)} non-finite value(s), first at index {tuple(int(i) for i in bad[0])}"
        )


def require_finite_columns(
    what: str, values: FloatArray, names: tuple[str, ...], ok: NDArray[np.bool_] | None = None
) -> None:
    """Raise naming the first field (column) of ``values`` (n, k) that holds a non-finite value."""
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


def ids_int32(name: str, ids: ArrayLike, n: int | None = None) -> NDArray[np.int32]:
    """Integer ids (n,) as int32.

    Raises:
        MalformedMessageError: on a wrong shape, non-integer ids or ids beyond int32.
    """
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


def scalar(name: str, value: float) -> float:
    """A finite float.

    Raises:
        MalformedMessageError: on NaN or inf.
    """
    v = float(value)
    if not math.isfinite(v):
        raise MalformedMessageError(f"{name}: non-finite value {value!r}")
    return v


def vec3(name: str, value: ArrayLike) -> tuple[float, float, float]:
    """A finite 3-vector as three floats: :func:`float_array` without numpy on the good path
    (a float64 array of shape (3,), or a list/tuple of 3 numbers); errors exactly as it.

    Raises:
        MalformedMessageError: on a wrong shape or a non-finite value.
    """
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (3,):
        a, b, c = value.tolist()
    elif isinstance(value, (list, tuple)) and len(value) == 3:
        try:
            a, b, c = (float(v) for v in value)
        except (TypeError, ValueError):
            a = b = c = math.nan
    else:
        a, b, c = float_array(name, value, (3,)).tolist()
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        float_array(name, value, (3,))  # raises, naming the shape or the first bad index
        raise MalformedMessageError(f"{name}: non-finite value in {value!r}")  # pragma: no cover
    return a, b, c


def finite_fields(name: str, a: float, b: float, c: float) -> None:
    """Raise (as :func:`float_array` would) unless the three message fields are finite."""
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        float_array(name, [a, b, c], (3,))


def sigmas(name: str, value: ArrayLike) -> FloatArray:
    """1-sigma values (3,) from a scalar (every axis) or a 3-vector, all finite and >= 0.

    Raises:
        MalformedMessageError: on a wrong shape, a non-finite or a negative sigma.
    """
    arr = np.asarray(value, dtype=np.float64)
    s = float_array(name, np.full(3, arr) if arr.ndim == 0 else arr, (3,))
    if (s < 0).any():
        raise MalformedMessageError(f"{name}: sigmas must be >= 0, got {s}")
    return s


def sigmas3(name: str, value: ArrayLike) -> tuple[float, float, float]:
    """:func:`sigmas` as three floats (no numpy for a float, an int or a float64 (3,) array).

    Raises:
        MalformedMessageError: as :func:`sigmas`.
    """
    if type(value) is float or type(value) is int:
        s = float(value)
        if math.isfinite(s) and s >= 0.0:
            return s, s, s
    elif type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (3,):
        a, b, c = value.tolist()
        if math.isfinite(a + b + c) and a >= 0.0 and b >= 0.0 and c >= 0.0:
            return a, b, c
    a, b, c = sigmas(name, value).tolist()
    return a, b, c
