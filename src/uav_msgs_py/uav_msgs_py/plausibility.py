"""Physical bounds of every value the graph's messages carry, ROS-free.

A message can be well formed (the layout, shapes and finiteness that :mod:`uav_msgs_py.wire`
checks) and still absurd: a navigation solution 1e300 m away reaches the filter and overflows its
covariance.  Each node therefore checks every decoded input against these bounds before it holds
it, and drops (and counts, :class:`~uav_msgs_py.node_support.DropCounter`, reason ``implausible``)
what lies outside.  The bounds are generous on purpose: they refuse what no small UAV, ground
target or camera of this project can produce, never a value a valid run can reach.

=========================  ===========================================================
bound                      applies to
=========================  ===========================================================
:data:`MAX_ABS_POSITION_M` every NED coordinate (UAV, targets, tracks, cues, goal, POI)
:data:`MAX_SPEED_MPS`      every speed (UAV, targets, tracks, cues)
:data:`MAX_ABS_ANGLE_RAD`  navigation roll, pitch, yaw
:data:`MAX_ABS_JOINT_RAD`  gimbal azimuth and elevation (joint angles, not wrapped)
:data:`MAX_VARIANCE`       every element of a track covariance, every cue sigma squared
:data:`PIXEL_MARGIN`       detections: ``|eps| <= PIXEL_MARGIN * image size`` per axis
=========================  ===========================================================

Every check returns its argument, so a node composes it with a decoder, and raises
:class:`ImplausibleValueError` naming the field, the bound and the offending value.
"""

from __future__ import annotations

import math
from typing import Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth, TrackArrays

__all__ = ["MAX_ABS_ANGLE_RAD", "MAX_ABS_JOINT_RAD", "MAX_ABS_POSITION_M", "MAX_SPEED_MPS", "MAX_VARIANCE", "PIXEL_MARGIN",
           "ImplausibleValueError", "check_cues", "check_detections", "check_gimbal", "check_nav",
           "check_point", "check_targets", "check_tracks"]

#: Largest absolute NED coordinate, m (1000 km from the origin of the local frame).
MAX_ABS_POSITION_M = 1.0e6
#: Largest speed, m/s (about Mach 3: far beyond any platform or ground target here).
MAX_SPEED_MPS = 1.0e3
#: Largest absolute attitude angle, rad (one full turn; the decoder's Euler angles lie inside it).
MAX_ABS_ANGLE_RAD = 2.0 * math.pi
#: Largest absolute gimbal joint angle, rad: the azimuth is not wrapped (it turns the shortest
#: way from where it is, so it winds up over a long run), hence many turns, not one.
MAX_ABS_JOINT_RAD = 1.0e6
#: Largest absolute element of a covariance, m^2 or (m/s)^2.  Not a physical bound: the
#: filter's own model lets a never-seen track's position variance grow as ``q t^3 / 3`` (above
#: 1e12 m^2 after 700 s of a 50-target Method 2 graph run), so the bound only refuses what no
#: run can produce (``q`` at most 100, ``t`` at most 1e7 s: below 1e23) and what overflows.
MAX_VARIANCE = 1.0e30
#: How far a detection may lie from the image centre, in image widths (x) and heights (y):
#: a real one lies within half an image of it, plus the pixel noise.
PIXEL_MARGIN = 1.0

FloatArray = NDArray[np.float64]
C = TypeVar("C", bound="_Cues")


class _Cues(Protocol):  # uav_msgs_py.wire.layouts.CueArrays, without importing the wire layer
    @property
    def ids(self) -> NDArray[np.int64]: ...
    @property
    def p_ne_m(self) -> FloatArray: ...
    @property
    def v_ne_mps(self) -> FloatArray: ...
    @property
    def sigma_p_m(self) -> FloatArray: ...
    @property
    def sigma_v_mps(self) -> FloatArray: ...


class ImplausibleValueError(MalformedMessageError):
    """A well-formed message carries a value outside the physical bounds of this module."""


def _bound(name: str, value: ArrayLike, limit: float, unit: str) -> None:
    a = np.abs(np.asarray(value, dtype=float))
    if a.size and not bool(np.all(a <= limit)):  # NaN fails too
        worst = float(np.nanmax(a)) if not np.all(np.isnan(a)) else math.nan
        raise ImplausibleValueError(f"{name}: |value| {worst:.6g} {unit} exceeds the bound {limit:g} {unit}")


def _speed(name: str, v: NDArray[np.float64]) -> None:
    _bound(name, np.linalg.norm(np.atleast_2d(v), axis=-1), MAX_SPEED_MPS, "m/s")


def _ids(name: str, ids: NDArray[np.int64]) -> None:
    if ids.size and int(np.min(ids)) < 0:
        raise ImplausibleValueError(f"{name}: target ids must be >= 0, got {int(np.min(ids))}")


def check_point(p_ned_m: FloatArray, name: str = "point") -> FloatArray:
    """A NED point (goal, point of interest) within :data:`MAX_ABS_POSITION_M`.

    Raises:
        ImplausibleValueError: for a coordinate beyond the bound.
    """
    _bound(name, p_ned_m, MAX_ABS_POSITION_M, "m")
    return p_ned_m


def check_nav(nav: NavState) -> NavState:
    """A navigation solution or truth: position, speed and attitude within bounds.

    Raises:
        ImplausibleValueError: naming the field beyond its bound.
    """
    _bound("nav position", nav.p_ned_m, MAX_ABS_POSITION_M, "m")
    _speed("nav speed", nav.v_ned_mps)
    _bound("nav attitude", (nav.roll_rad, nav.pitch_rad, nav.yaw_rad), MAX_ABS_ANGLE_RAD, "rad")
    return nav


def check_gimbal(gimbal: GimbalState) -> GimbalState:
    """Gimbal joint angles within :data:`MAX_ABS_JOINT_RAD`.

    Raises:
        ImplausibleValueError: for an angle beyond the bound.
    """
    _bound("gimbal angles", (gimbal.azimuth_rad, gimbal.elevation_rad), MAX_ABS_JOINT_RAD, "rad")
    return gimbal


def check_detections(det: Detections, width_px: int, height_px: int) -> Detections:
    """Detections near the image: ``|eps_x| <= PIXEL_MARGIN * width``, same for y and height;
    target ids >= 0.

    Raises:
        ImplausibleValueError: for a pixel coordinate far outside the image or a negative id.
    """
    _ids("detections", det.ids)
    if det.eps_px.size:
        _bound("detections eps_x", det.eps_px[:, 0], PIXEL_MARGIN * width_px, "px")
        _bound("detections eps_y", det.eps_px[:, 1], PIXEL_MARGIN * height_px, "px")
    return det


def check_targets(truth: TargetTruth) -> TargetTruth:
    """Target truth: positions and speeds within bounds, ids >= 0.

    Raises:
        ImplausibleValueError: naming the field beyond its bound.
    """
    _ids("targets", truth.ids)
    _bound("targets position", truth.p_ne_m, MAX_ABS_POSITION_M, "m")
    _speed("targets speed", truth.v_ne_mps)
    return truth


def check_tracks(tracks: TrackArrays) -> TrackArrays:
    """Tracks: positions (and ``L``), speeds and covariances within bounds, ids >= 0.

    Raises:
        ImplausibleValueError: naming the field beyond its bound.
    """
    _ids("tracks", tracks.ids)
    if tracks.n:
        _bound("tracks position", np.delete(tracks.x, [2, 3], axis=1), MAX_ABS_POSITION_M, "m")
        _speed("tracks speed", tracks.x[:, 2:4])
        _bound("tracks covariance", tracks.P, MAX_VARIANCE, "(SI unit)^2")
    return tracks


def check_cues(cues: C) -> C:
    """Cues (:class:`~uav_msgs_py.wire.layouts.CueArrays`): positions, speeds and sigmas within
    bounds, ids >= 0.

    Raises:
        ImplausibleValueError: naming the field beyond its bound.
    """
    _ids("cues", cues.ids)
    _bound("cues position", cues.p_ne_m, MAX_ABS_POSITION_M, "m")
    _speed("cues speed", cues.v_ne_mps)
    _bound("cues sigma_p", cues.sigma_p_m, MAX_ABS_POSITION_M, "m")
    _bound("cues sigma_v", cues.sigma_v_mps, MAX_SPEED_MPS, "m/s")
    return cues
