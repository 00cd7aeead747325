"""Exceptions of :mod:`uav_msgs_py`: specific types a caller can catch and act on."""

from __future__ import annotations


class UavMsgsError(Exception):
    """Base class of every error raised by :mod:`uav_msgs_py`."""


class MalformedMessageError(UavMsgsError, ValueError):
    """A message (or a value about to become one) breaks the layout or value contract.

    Raised by every ``*_to_msg`` / ``*_from_msg`` conversion in :mod:`uav_msgs_py.wire`:
    wrong PointCloud2 field layout, ``point_step`` or data length mismatch, wrong shapes,
    NaN or infinite values, unexpected frame ids or joint names.  The message names the field.
    It is a :class:`ValueError`, so generic handlers keep working.
    """
