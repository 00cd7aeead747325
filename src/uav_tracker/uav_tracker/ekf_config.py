"""The EKF's configuration (:class:`EkfConfig`, every field a ROS parameter ``ekf.*``) and the
turn model's equivalent velocity noise (:func:`turn_velocity_density`).

The filter's equations are in :mod:`uav_tracker.ekf`; this module holds what parametrises them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.params import ros_param

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class EkfConfig:
    """Noise model of the filter.

    Attributes:
        q_velocity: process noise spectral density on each velocity component, (m/s)^2/s
            (``uav_geoloc_sim.components.ekf_config`` adds the targets' turns to the scenario's
            value: :func:`turn_velocity_density`).
        q_range: process noise spectral density on L, m^2/s (not used with the consider bias:
            the range is then derived from the geometry).
        gps_sigma_ned_m: GPS noise per axis (north, east, down) in R, m: the Gauss-Markov driving
            sigma; the slow drift of the GPS error is ``gps_bias_sigma_ned_m``'s.
        attitude_sigma_rad: roll, pitch, yaw noise, rad.
        los_sigma_rad: isotropic line-of-sight angle noise of the camera-gimbal (encoder and
            pixel noise combined), rad.
        floor_sigma_m: isotropic noise floor of the measured point, m: what the model leaves
            out (terrain that is not flat, a target's centroid above the ground).  It keeps R
            positive definite where every other noise is zero (angle noise says nothing along
            the line of sight).
        maneuver_nis_gate: None for the paper's EKF.  Otherwise a measurement whose normalised
            innovation squared exceeds this gate (chi-square, 3 dof) is taken as evidence of an
            unseen maneuver: before the update, the track's velocity covariance is reset to
            ``maneuver_velocity_sigma_mps^2 I`` (cross terms dropped) and its position
            covariance grows by the innovation, so the filter follows the turn instead of
            averaging it away.  With the consider bias (a 2-D ground-point innovation) the gate
            applies at the same tail probability (:func:`~uav_tracker.consider.chi2_3_gate_as_2`).
            Departs from the paper (used by the ``holdall`` policy).
        maneuver_velocity_sigma_mps: the velocity uncertainty after a detected maneuver.
        unseen_velocity_decay_s: None for the paper's EKF.  Otherwise the predicted velocity of
            a track that has not been measured for more than ``unseen_decay_after_s`` decays as
            ``v <- v exp(-dt / tau)``: a target that turns by +-90 deg at random times has the
            expected velocity ``v0 P(no turn yet)``, so the mean position of a long-unseen
            target stops running away along its last heading.  The decay is the transition of
            a first-order Gauss-Markov velocity and applies to P as well (``P <- D P D``,
            ``D = diag(1, 1, rho, rho, 1)``); with ``q_velocity`` matched to the turns
            (``2 sigma_v^2 / tau``) the velocity variance levels off instead of growing without
            bound.  Departs from the paper (used by the ``holdall`` policy).
        unseen_decay_after_s: the time unseen after which the decay applies.
        area_half_width_m: None for the paper's EKF.  Otherwise the known square the targets
            stay in: a prediction that reaches its edge moving outward turns back, as targets
            do (the velocity component and its covariance terms change sign).  Departs from
            the paper (used by the ``holdall`` policy).
        gps_bias_sigma_ned_m: all zero for the paper's EKF.  Otherwise the steady sigma per axis
            (north, east, down) of the Gauss-Markov GPS error, carried as consider states on the
            ground-point measurement with the range from the geometry (see the module
            docstring): P then includes the navigation error common to all tracks.
        gps_bias_tau_s: the Gauss-Markov time constant of that error, s; None: a constant bias.
        estimate_gps_bias: False for the consider filter (the bias's estimate stays 0).  True: a
            team's tracker (:class:`uav_tracker.fusion.TeamTracker` of two or more aircraft)
            estimates every aircraft's bias from the tracks (:mod:`uav_tracker.bias_estimate`);
            needs ``gps_bias_sigma_ned_m``; one aircraft alone ignores it.  Departs from the
            paper (the team policy ``team-holdall+lookahead2+soft5+pest+bias``).
        negative_info_p_detect: None for the paper's EKF.  Otherwise a usable frame without a
            detection of a track moves the track out of the camera's footprint, with this
            per-frame detection probability inside it (:mod:`uav_tracker.negative_info`; the bank
            needs the camera model).  Departs from the paper (``holdall``, the ``holdall-v3+neginfo``
            policies and the team policies ``team-holdall...+neginfo1``).
        negative_info_fov_scale: the FOV of the footprint those misses rule out, as a fraction
            of the camera's (a margin for the pointing's and attitude's errors).
        particle_estimate_count: 0 for the paper's EKF.  Otherwise the bank also keeps this many
            particles per track (:class:`uav_tracker.particles.ParticleEstimate`: drawn from the
            EKF's estimate when the track is measured, moved by the targets' turn model, weighted
            down inside the measured footprint of usable frames without a detection), and a
            track unseen for longer than ``particle_estimate_after_s`` is published with the
            particles' mean (and, with ``particle_estimate_covariance``, covariance) instead of
            the EKF's (the EKF's own state is kept).
            Needs the camera model; a team's tracker steps it over every camera frame it
            applies on time (:mod:`uav_tracker.fusion`).  Departs from the paper
            (``holdall``).
        particle_estimate_after_s: how long a track is unseen before its particle estimate is
            published.
        particle_estimate_covariance: publish the particles' covariance with their mean (the
            position/velocity block, its cross terms with the range entry zero); False: the
            mean only, with the EKF's covariance.
        particle_estimate_p_detect: the detection probability of a particle inside a usable
            frame's footprint.
        particle_estimate_fov_scale: the FOV of that footprint, as a fraction of the camera's.
        particle_estimate_seed: the seed of the particles' random generator (a run repeats).
        target_turn_angle_rad: the targets' turn angle (either sign) the particles assume
            (``uav_geoloc_sim.components.ekf_config`` sets the scenario's).
        target_turn_interval_s: the targets' mean interval between turns, s (likewise).
    """

    # ROS parameters ``ekf.<name>`` (uav_tracker.params); the ranges are physical bounds: a
    # noise sigma up to 100 m or 0.5 rad (29 deg) is already far beyond any working sensor.
    q_velocity: float = field(metadata=ros_param(
        "q_velocity", "process noise density on each velocity", "(m/s)^2/s", 0.0, 100.0))
    q_range: float = field(metadata=ros_param(
        "q_range", "process noise density on the range state L", "m^2/s", 0.0, 1.0e4))
    gps_sigma_ned_m: tuple[float, float, float] = field(metadata=ros_param(
        "gps_sigma_ned_m", "white GPS noise per axis north, east, down", "m", 0.0, 100.0, length=3))
    attitude_sigma_rad: tuple[float, float, float] = field(metadata=ros_param(
        "attitude_sigma_rad", "roll, pitch, yaw noise", "rad", 0.0, 0.5, length=3))
    los_sigma_rad: float = field(metadata=ros_param(
        "los_sigma_rad", "isotropic line-of-sight noise (pixel + encoder)", "rad", 0.0, 0.5))
    floor_sigma_m: float = field(metadata=ros_param(
        "floor_sigma_m", "isotropic noise floor of the measured point (keeps R positive definite)",
        "m", 1.0e-6, 100.0))
    maneuver_nis_gate: float | None = field(default=None, metadata=ros_param(
        "maneuver_nis_gate", "NIS above which a detection resets the velocity covariance "
        "(maneuver; chi-square, 3 dof)", "", 0.0, 1.0e4, optional=True))
    maneuver_velocity_sigma_mps: float = field(default=5.0, metadata=ros_param(
        "maneuver_velocity_sigma_mps", "velocity sigma after a detected maneuver", "m/s", 0.0, 100.0))
    area_half_width_m: float | None = field(default=None, metadata=ros_param(
        "area_half_width_m", "half width of the known square the targets stay in (predictions "
        "turn back at its edges)", "m", 0.0, 1.0e5, optional=True))
    unseen_velocity_decay_s: float | None = field(default=None, metadata=ros_param(
        "unseen_velocity_decay_s", "time constant of the expected-velocity decay of unseen tracks",
        "s", 0.0, 3600.0, optional=True))
    unseen_decay_after_s: float = field(default=0.0, metadata=ros_param(
        "unseen_decay_after_s", "how long a track is unseen before its velocity decays", "s", 0.0, 3600.0))
    gps_bias_sigma_ned_m: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata=ros_param(
        "gps_bias_sigma_ned_m", "steady sigma of the Gauss-Markov GPS bias per axis north, east, down, "
        "carried as consider states (all zero: not modelled, the paper's EKF)", "m", 0.0, 100.0, length=3))
    gps_bias_tau_s: float | None = field(default=None, metadata=ros_param(
        "gps_bias_tau_s", "time constant of the Gauss-Markov GPS bias (off: a constant bias)", "s",
        1.0e-3, 1.0e6, optional=True))
    estimate_gps_bias: bool = field(default=False, metadata=ros_param(
        "estimate_gps_bias", "a team's tracker estimates every aircraft's GPS bias from the tracks (false: "
        "the bias is considered, never estimated; needs gps_bias_sigma_ned_m)"))
    negative_info_p_detect: float | None = field(default=None, metadata=ros_param(
        "negative_info_p_detect", "detection probability inside the footprint of a usable frame's miss "
        "(off: no negative information, the paper's EKF)", "", 0.001, 0.999, optional=True))
    negative_info_fov_scale: float = field(default=0.8, metadata=ros_param(
        "negative_info_fov_scale", "FOV of the footprint a miss rules out, as a fraction of the camera's",
        "", 0.05, 1.0))
    particle_estimate_count: int = field(default=0, metadata=ros_param(
        "particle_estimate_count", "particles per track of the particle estimate published for long-unseen "
        "tracks (0: off, the paper's EKF)", "", 0, 100000))
    particle_estimate_after_s: float = field(default=2.0, metadata=ros_param(
        "particle_estimate_after_s", "how long a track is unseen before its particle estimate is published",
        "s", 0.0, 3600.0))
    particle_estimate_covariance: bool = field(default=False, metadata=ros_param(
        "particle_estimate_covariance", "publish the particles' covariance with their mean (false: the mean "
        "with the EKF's covariance)"))
    particle_estimate_p_detect: float = field(default=0.97, metadata=ros_param(
        "particle_estimate_p_detect", "detection probability of a particle inside a usable frame's footprint",
        "", 0.001, 0.999))
    particle_estimate_fov_scale: float = field(default=0.8, metadata=ros_param(
        "particle_estimate_fov_scale", "FOV of the particles' miss footprint, as a fraction of the camera's",
        "", 0.05, 1.0))
    particle_estimate_seed: int = field(default=0, metadata=ros_param(
        "particle_estimate_seed", "seed of the particle estimate's random generator (32-bit)", "", 0, 2**32 - 1))
    target_turn_angle_rad: float = field(default=math.pi / 2, metadata=ros_param(
        "target_turn_angle_rad", "the targets' turn angle the particle estimate assumes", "rad", 0.0, math.pi))
    target_turn_interval_s: float = field(default=30.0, metadata=ros_param(
        "target_turn_interval_s", "the targets' mean interval between turns the particle estimate assumes",
        "s", 1.0e-3, 1.0e6))

    @cached_property
    def gps_bias_var_ned_m2(self) -> FloatArray | None:
        """Steady variances of the consider GPS bias per axis (the diagonal of ``P_bb``), or None."""
        if self.gps_bias_sigma_ned_m is None:
            return None
        var = np.asarray(self.gps_bias_sigma_ned_m, dtype=float) ** 2
        return var if np.any(var > 0.0) else None

    @cached_property
    def gps_bias_cov(self) -> FloatArray:
        """``P_bb`` (3, 3): zeros without the consider model.

        A planner that predicts the value of a look from the 5x5 P alone (no ``P_xb``) may add it
        to R: the bias then counts as an independent error of that look, a conservative stand-in
        for the consider update (a look cannot take the position below the bias).
        """
        var = self.gps_bias_var_ned_m2
        return np.zeros((3, 3)) if var is None else np.diag(var)

    def gps_bias_decay(self, dt_s: float) -> float:
        """``a(dt) = exp(-dt / tau)`` of the consider bias (1 for a constant bias)."""
        return 1.0 if self.gps_bias_tau_s is None else math.exp(-dt_s / self.gps_bias_tau_s)

    @cached_property
    def R_white(self) -> FloatArray:
        """The part of R that does not depend on the geometry: GPS white noise and the floor."""
        return np.diag(np.asarray(self.gps_sigma_ned_m) ** 2 + self.floor_sigma_m**2)

    @cached_property
    def attitude_var_rad2(self) -> FloatArray | None:
        """Roll, pitch, yaw variances, or None when all are zero."""
        var = np.asarray(self.attitude_sigma_rad, dtype=float) ** 2
        return var if np.any(var > 0.0) else None

    def Q(self) -> FloatArray:
        """Continuous process noise density of Eq. (11): ``diag(0, 0, q_v, q_v, q_L)``."""
        return np.diag([0.0, 0.0, self.q_velocity, self.q_velocity, self.q_range])


def turn_velocity_density(speed_mps: float, turn_angle_deg: float, mean_interval_s: float) -> float:
    """The white velocity noise density per axis equivalent to random turns, (m/s)^2/s.

    A turn by ``+-theta`` at speed ``v`` changes the velocity by ``|dv|^2 = 2 v^2 (1 - cos theta)``,
    half of it per axis, once every ``mean_interval_s`` on average.  A white density ``q`` grows
    the velocity variance per axis by ``q`` per second, so ``q = v^2 (1 - cos theta) / T_mean``
    matches the rate at which the turns make a held velocity wrong.

    Args:
        speed_mps: the targets' speed.
        turn_angle_deg: the turn angle theta (either sign).
        mean_interval_s: the mean time between turns (positive).

    Returns:
        The density ``q``.
    """
    return speed_mps**2 * (1.0 - math.cos(math.radians(turn_angle_deg))) / mean_interval_s


def without_negative_info(options: Mapping[str, Any]) -> dict[str, Any]:
    """Tracker options (fields of :class:`EkfConfig`) less the negative information's
    (``negative_info_*``, and the particle estimate's ``particle_estimate_*``, whose misses are
    negative information too): for a tracker that never looks through the camera (a no-camera
    yardstick, an oracle that sees every target)."""
    return {k: v for k, v in options.items() if not k.startswith(("negative_info_", "particle_estimate_"))}
