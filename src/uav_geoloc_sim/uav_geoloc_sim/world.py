"""The world: moving ground targets, the UAV's kinematics (13)-(16), its navigation solution.

No ROS here: ``world_node`` wraps these objects, and the in-process pipeline calls them in the
same order.  Each object exposes ``step``/``sample`` methods that advance by one frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uav_geoloc_sim.scenario import NavigationConfig, TargetsConfig, UavConfig
from uav_msgs_py.geometry.states import NavState, TargetTruth

GRAVITY_MPS2 = 9.81
FloatArray = NDArray[np.float64]


def advance_time_s(t_s: float, dt_s: float) -> float:
    """``t + dt`` on the nanosecond grid of ROS time stamps.

    Simulation time is kept as the float nearest to a whole number of nanoseconds, the value a
    node gets back from a stamp: ``0.1 + 0.2`` is ``0.30000000000000004`` in floating point, a
    stamp says ``0.3``.  So the in-process pipeline and the node graph compare the same times
    (a threshold such as "unseen for more than 1 s" then flips on the same frame in both).
    """
    return round((t_s + dt_s) * 1e9) / 1e9


class TargetField:
    """Piecewise-linear ground targets, batched over targets.

    Targets start uniformly in the square ``|n|, |e| <= area_half_width_m`` with uniform random
    headings at constant speed.  Each turns by +-``turn_angle_deg`` (random sign) at random
    intervals drawn uniformly from ``[turn_interval_min_s, turn_interval_max_s]``, and reflects
    the velocity component that would take it out of the square (it turns back inward at the
    edges).  Turns happen at frame boundaries.
    """

    def __init__(self, cfg: TargetsConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        n = cfg.count
        a = cfg.area_half_width_m
        self.ids = np.arange(n, dtype=np.int64)
        self.p_ne_m = rng.uniform(-a, a, size=(n, 2))
        heading = rng.uniform(-math.pi, math.pi, size=n)
        self.v_ne_mps = cfg.speed_mps * np.stack([np.cos(heading), np.sin(heading)], axis=1)
        self.next_turn_s = self._draw_intervals(n)
        self._turn = math.radians(cfg.turn_angle_deg)
        self.t_s = 0.0

    def _draw_intervals(self, n: int) -> FloatArray:
        return self.rng.uniform(self.cfg.turn_interval_min_s, self.cfg.turn_interval_max_s, size=n)

    def truth(self) -> TargetTruth:
        """The targets now (copies: the caller may keep them)."""
        return TargetTruth(t_s=self.t_s, ids=self.ids, p_ne_m=self.p_ne_m.copy(), v_ne_mps=self.v_ne_mps.copy())

    def step(self, dt_s: float) -> None:
        """Advance every target by ``dt_s`` (straight lines; turns and edge reflections after)."""
        self.p_ne_m = self.p_ne_m + dt_s * self.v_ne_mps
        self.t_s = advance_time_s(self.t_s, dt_s)
        # turns and reflections are looked for only when one may be due: the earliest turn time
        # reached, a target at the edge (most frames neither; a NaN takes the full test, as before)
        if self.next_turn_s.size and not self.next_turn_s.min() > self.t_s + 1e-9:
            turning = self.next_turn_s <= self.t_s + 1e-9
            if turning.any():
                k = int(turning.sum())
                ang = self._turn * self.rng.choice((-1.0, 1.0), size=k)
                c, s = np.cos(ang), np.sin(ang)
                vn, ve = self.v_ne_mps[turning, 0], self.v_ne_mps[turning, 1]
                self.v_ne_mps[turning] = np.array([c * vn - s * ve, s * vn + c * ve]).T  # np.stack(..., axis=1)'s values
                self.next_turn_s[turning] = self.t_s + self._draw_intervals(k)
        a = self.cfg.area_half_width_m
        at_edge = np.abs(self.p_ne_m)
        if at_edge.size and not at_edge.max() < a:
            outward = (at_edge >= a) & (self.p_ne_m * self.v_ne_mps > 0.0)
            if outward.any():
                self.v_ne_mps = np.where(outward, -self.v_ne_mps, self.v_ne_mps)


@dataclass
class UavState:
    """Truth of the fixed-wing UAV: NED position, heading psi, roll phi (pitch is zero)."""

    p_n_m: float
    p_e_m: float
    p_d_m: float
    yaw_rad: float
    roll_rad: float


def course_command(p_n_m: float, p_e_m: float, goal_n_m: float, goal_e_m: float) -> float:
    """Eq. (16), read as the commanded course: ``psi_c = atan2(dE, dN)`` toward the goal.

    The paper writes the roll command as this bearing; DESIGN.md resolves it as the course
    command, from which :func:`roll_command` derives the roll command.
    """
    return math.atan2(goal_e_m - p_e_m, goal_n_m - p_n_m)


def roll_command(psi_c: float, psi: float, course_gain: float, bank_limit_rad: float) -> float:
    """``phi_c = sat(k (psi_c - psi))`` within the bank limit (the course loop before Eq. (15))."""
    err = (psi_c - psi + math.pi) % (2.0 * math.pi) - math.pi
    return max(-bank_limit_rad, min(bank_limit_rad, course_gain * err))


class UavKinematics:
    """Coordinated-turn kinematics at constant airspeed and altitude, Eqs. (13)-(15).

    ``p_dot = V_a [cos psi, sin psi, 0]`` (13), ``psi_dot = g tan(phi) / V_a`` (14),
    ``phi_dot = k_phi (phi_c - phi)`` (15), integrated with ``substeps`` Euler sub-steps per
    frame; the goal point sets the course command of Eq. (16) once per sub-step.
    """

    def __init__(self, cfg: UavConfig, rng: np.random.Generator, substeps: int, north_m: float = 0.0,
                 east_m: float = 0.0, heading_deg: float | None = None) -> None:
        """Start at ``(north_m, east_m)`` at the configured altitude, wings level.

        Args:
            cfg: the kinematics.
            rng: the aircraft's kinematics stream: the start heading is drawn from it,
                uniformly, when ``heading_deg`` is None (one draw either way, so the stream's
                later numbers do not depend on it).
            substeps: Euler sub-steps per frame.
            north_m, east_m: start position, NED metres (an aircraft of the ``uavs`` list).
            heading_deg: start heading from north, degrees; None draws it.
        """
        self.cfg = cfg
        self.substeps = substeps
        self._bank = math.radians(cfg.bank_limit_deg)
        drawn = float(rng.uniform(-math.pi, math.pi))
        yaw = drawn if heading_deg is None else math.radians(heading_deg)
        self.state = UavState(float(north_m), float(east_m), -cfg.altitude_m, yaw, 0.0)
        self.t_s = 0.0

    def truth(self) -> NavState:
        """The UAV's true state now (NED position, velocity, attitude)."""
        s, va = self.state, self.cfg.speed_mps
        v = np.array([va * math.cos(s.yaw_rad), va * math.sin(s.yaw_rad), 0.0])
        return NavState(self.t_s, np.array([s.p_n_m, s.p_e_m, s.p_d_m]), v, s.roll_rad, 0.0, s.yaw_rad)

    def step(self, goal_ned_m: FloatArray | None, dt_s: float) -> None:
        """Fly for ``dt_s`` toward ``goal_ned_m`` (or straight on with wings level when None).

        Each sub-step is :func:`course_command` and :func:`roll_command` written out
        (``substeps`` a frame, ten by default: the calls cost more than the arithmetic), the same operations in the
        same order (test_world_sensor checks it to the bit).
        """
        s, cfg = self.state, self.cfg
        h = dt_s / self.substeps
        va = cfg.speed_mps
        # the products of h the sub-steps start with ((h va) cos psi, ((h g) tan phi) / va, (h k_phi) (...))
        h_va, h_g, h_k = h * va, h * GRAVITY_MPS2, h * cfg.roll_gain_per_s
        k_c, bank, two_pi, pi = cfg.course_gain, self._bank, 2.0 * math.pi, math.pi
        pn, pe, psi, phi = s.p_n_m, s.p_e_m, s.yaw_rad, s.roll_rad
        cos, sin, tan, atan2 = math.cos, math.sin, math.tan, math.atan2
        if goal_ned_m is None:
            for _ in range(self.substeps):
                pn += h_va * cos(psi)
                pe += h_va * sin(psi)
                psi += h_g * tan(phi) / va
                phi += h_k * (0.0 - phi)
        else:
            gn, ge = float(goal_ned_m[0]), float(goal_ned_m[1])
            for _ in range(self.substeps):
                c = k_c * ((atan2(ge - pe, gn - pn) - psi + pi) % two_pi - pi)  # roll_command(course_command(...))
                c = c if c < bank else bank  # min(bank, c)
                phi_c = c if c > -bank else -bank  # max(-bank, ...)
                pn += h_va * cos(psi)
                pe += h_va * sin(psi)
                psi += h_g * tan(phi) / va
                phi += h_k * (phi_c - phi)
        psi = (psi + pi) % two_pi - pi
        self.state = UavState(pn, pe, s.p_d_m, psi, phi)
        self.t_s = advance_time_s(self.t_s, dt_s)


class NavigationSource:
    """The onboard navigation solution: truth plus GPS drift and attitude noise.

    GPS error is a first-order Gauss-Markov process per axis, ``nu <- exp(-T/tau) nu + eta``,
    ``eta ~ N(0, sigma^2)``, updated at ``gps_rate_hz`` and held in between (Beard and McLain
    Sec. 7.5); it starts from its stationary distribution.  Roll, pitch and yaw get white noise
    each frame.  Velocity is passed through (the filter uses it only for the range rate).
    """

    def __init__(self, cfg: NavigationConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        T = 1.0 / cfg.gps_rate_hz
        self._decay = math.exp(-T / cfg.gps_tau_s)
        self._sigma = np.array([cfg.gps_sigma_m, cfg.gps_sigma_m, cfg.gps_sigma_down_m])
        stationary = self._sigma / math.sqrt(max(1.0 - self._decay**2, 1e-300))
        self.gps_error_ned_m = rng.standard_normal(3) * stationary
        self._next_fix_s = T
        self._period_s = T
        self._att_sigma = np.radians([cfg.roll_sigma_deg, cfg.pitch_sigma_deg, cfg.yaw_sigma_deg])

    def sample(self, truth: NavState) -> NavState:
        """The navigation solution at ``truth.t_s`` (call once per frame, in time order)."""
        while truth.t_s >= self._next_fix_s - 1e-9:
            self.gps_error_ned_m = self._decay * self.gps_error_ned_m + self._sigma * self.rng.standard_normal(3)
            self._next_fix_s += self._period_s
        d_roll, d_pitch, d_yaw = (self._att_sigma * self.rng.standard_normal(3)).tolist()
        return NavState(
            truth.t_s,
            truth.p_ned_m + self.gps_error_ned_m,
            truth.v_ned_mps.copy(),
            truth.roll_rad + d_roll,
            truth.pitch_rad + d_pitch,
            (truth.yaw_rad + d_yaw + math.pi) % (2.0 * math.pi) - math.pi,
        )
