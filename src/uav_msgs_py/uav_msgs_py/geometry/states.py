"""Plain numpy state containers shared by every core (NED frame, SI units).

These are the values that cross the graph: the simulator produces them, the tracker and the
planners consume them, and :mod:`uav_msgs_py.wire` turns them into ROS messages at the
edge.  They import nothing from ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Index of each component of a target state ``[x_n, x_e, v_n, v_e, L]`` (paper, Eq. (10)).
XN, XE, VN, VE, LR = 0, 1, 2, 3, 4
STATE_DIM = 5


def ids_key(ids: NDArray[np.integer]) -> bytes:
    """A track id array as a cache key: its dtype (a fixed-length code) and its bytes, so equal
    keys are equal arrays of one dtype (and equal bytes of another dtype are another key)."""
    return ids.dtype.str.encode() + ids.tobytes()


def bits_key(a: NDArray[Any]) -> tuple[str, tuple[int, ...], bytes]:
    """An array as a cache key: its dtype, shape and bytes, equal for two arrays equal to the bit."""
    return a.dtype.str, a.shape, a.tobytes()


@dataclass(frozen=True)
class NavState:
    """What the UAV believes (or, for truth, what is) about itself at time ``t_s``.

    Attributes:
        t_s: time in seconds.
        p_ned_m: position ``[p_n, p_e, p_d]`` in metres (``p_d`` is negative in flight).
        v_ned_mps: velocity in m/s.
        roll_rad, pitch_rad, yaw_rad: attitude (phi, theta, psi) of the body frame, Eq. (9).
    """

    t_s: float
    p_ned_m: NDArray[np.float64]
    v_ned_mps: NDArray[np.float64]
    roll_rad: float
    pitch_rad: float
    yaw_rad: float


@dataclass(frozen=True)
class GimbalState:
    """Gimbal joint angles relative to the body frame, Eq. (1), and whether it is slewing.

    ``usable`` is False while a pose change is under way (DESIGN.md: a 2 s move); frames taken
    then carry no detections.
    """

    t_s: float
    azimuth_rad: float
    elevation_rad: float
    usable: bool = True


@dataclass(frozen=True)
class Detections:
    """Pixel detections of one frame: target ids and image coordinates (eps_x, eps_y).

    Pixel coordinates are measured from the image centre, Eq. (3): ``eps_x`` along the
    camera's x axis, ``eps_y`` along its y axis, in pixels.
    """

    t_s: float
    ids: NDArray[np.int64]
    eps_px: NDArray[np.float64]  # shape (n, 2)


@dataclass(frozen=True)
class TrackArrays:
    """Every track of one frame, batched: the tracker's output and the planners' input.

    Attributes:
        t_s: time of the estimates.
        ids: target ids, shape (n,).
        x: states ``[x_n, x_e, v_n, v_e, L]``, shape (n, 5), metres and m/s, NED.
        P: covariances, shape (n, 5, 5).
        last_seen_s: time of each track's last measurement update (``-inf`` when never).
    """

    t_s: float
    ids: NDArray[np.int64]
    x: NDArray[np.float64]
    P: NDArray[np.float64]
    last_seen_s: NDArray[np.float64]

    @property
    def n(self) -> int:
        """Number of tracks."""
        return int(self.ids.shape[0])

    @property
    def p_ne_m(self) -> NDArray[np.float64]:
        """Horizontal positions, shape (n, 2)."""
        return self.x[:, XN : XE + 1]

    @property
    def P_ne(self) -> NDArray[np.float64]:
        """Horizontal position covariances, shape (n, 2, 2)."""
        return self.P[:, XN : XE + 1, XN : XE + 1]


@dataclass(frozen=True)
class TargetTruth:
    """Ground truth of every target: ids (n,), positions (n, 2) and velocities (n, 2), NED."""

    t_s: float
    ids: NDArray[np.int64]
    p_ne_m: NDArray[np.float64]
    v_ne_mps: NDArray[np.float64]
