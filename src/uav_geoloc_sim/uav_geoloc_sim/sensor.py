"""The camera-gimbal sensor: gimbal commands and dynamics (6)-(7), FOV and range, pixel noise.

Per frame, :meth:`CameraGimbal.observe` looks at the targets with the gimbal's current pose
and returns the noisy pixel detections and the encoder reading; :meth:`CameraGimbal.command`
takes a new point of interest; :meth:`CameraGimbal.step` integrates the gimbal to the next frame.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from uav_geoloc_sim.scenario import GimbalConfig
from uav_msgs_py.geometry.camera import CameraModel, pixels_from_camera_point, seen_in_view
from uav_msgs_py.geometry.pointing import is_pose_change, pose_change_threshold_rad
from uav_msgs_py.geometry.rotations import (
    R_inertial_to_body,
    R_inertial_to_camera,
    gimbal_angles_from_los_body,
)
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth

FloatArray = NDArray[np.float64]


def gimbal_command_angles(poi_ned_m: FloatArray, truth: NavState) -> tuple[float, float]:
    """Eqs. (5) and (7): the azimuth and elevation that point the optical axis at a ground point.

    The desired line of sight is the vector from the UAV to the point, rotated into the body
    frame (the gimbal controller uses the platform attitude); (7) turns it into angles.

    Args:
        poi_ned_m: the point of interest in NED, shape (3,).
        truth: the UAV's position and attitude.

    Returns:
        ``(azimuth_rad, elevation_rad)``.
    """
    los_i = np.asarray(poi_ned_m, dtype=float) - truth.p_ned_m
    los_b = R_inertial_to_body(truth.roll_rad, truth.pitch_rad, truth.yaw_rad) @ los_i
    az, el = gimbal_angles_from_los_body(los_b)
    return float(az), float(el)


def gimbal_p_control(alpha: float, alpha_c: float, gain_per_s: float, dt_s: float, wrap: bool) -> float:
    """Eq. (6): ``alpha_dot = u = k (alpha_c - alpha)`` integrated over ``dt_s``.

    A first-order P loop has the exact solution ``alpha_c + (alpha - alpha_c) exp(-k dt)``;
    we use it (the limit of ever finer Euler sub-steps, and stable for any ``k dt``).

    Args:
        alpha: the current angle, radians.
        alpha_c: the commanded angle, radians.
        gain_per_s: the loop gain k, 1/s.
        dt_s: the time step, s.
        wrap: take the shortest way round (for the azimuth).

    Returns:
        The angle after ``dt_s``, radians.
    """
    err = alpha_c - alpha
    if wrap:
        err = (err + math.pi) % (2.0 * math.pi) - math.pi
    return alpha + err * (1.0 - math.exp(-gain_per_s * dt_s))


def optical_axis_inertial(truth: NavState, azimuth: float, elevation: float) -> FloatArray:
    """The optical axis (camera z = gimbal x) in NED for a gimbal pose: the last row of ``R_i^c``.

    Args:
        truth: the UAV's attitude (its position is not used).
        azimuth, elevation: gimbal angles of Eq. (1), radians.

    Returns:
        The unit optical axis in NED, shape (3,).
    """
    axis_ned: FloatArray = R_inertial_to_camera(truth.roll_rad, truth.pitch_rad, truth.yaw_rad, azimuth, elevation)[2]
    return axis_ned


class CameraGimbal:
    """A gimbaled camera with a limited FOV and range, with the 2 s pose change of DESIGN.md.

    A new point of interest whose line of sight is more than ``slew_threshold_fov_fraction`` of
    the FOV away from the previous point of interest (at start-up: from the optical axis),
    seen from the UAV, starts a pose change (:func:`uav_msgs_py.geometry.pointing.is_pose_change`):
    for ``slew_time_s`` the frames are unusable (no detections).  Smaller re-aims (following a
    target) are free.

    Args:
        camera: the camera model.
        cfg: the gimbal's loop gain and pose-change rule.
        encoder_sigma_rad: 1-sigma noise of the encoder reading of each angle.
        pixel_rng: the random stream of the pixel noise.
        encoder_rng: the random stream of the encoder noise.
    """

    def __init__(self, camera: CameraModel, cfg: GimbalConfig, encoder_sigma_rad: float,
                 pixel_rng: np.random.Generator, encoder_rng: np.random.Generator) -> None:
        self.camera = camera
        self.cfg = cfg
        self.encoder_sigma_rad = encoder_sigma_rad
        self.pixel_rng = pixel_rng
        self.encoder_rng = encoder_rng
        self.azimuth_rad = 0.0
        self.elevation_rad = math.pi / 2.0  # straight down in level flight
        self.poi_ned_m: FloatArray | None = None
        self.busy_until_s = -math.inf
        self._threshold_rad = pose_change_threshold_rad(camera.fov_rad, cfg.slew_threshold_fov_fraction)

    def usable(self, t_s: float) -> bool:
        """Whether a frame taken at ``t_s`` is usable (no pose change under way)."""
        return t_s >= self.busy_until_s - 1e-9

    def command(self, poi_ned_m: FloatArray | None, truth: NavState) -> bool:
        """Take a new point of interest at ``truth.t_s``; True when it starts a pose change.

        The move is the angle, seen from the UAV, between the new point and the point the
        gimbal was following (at start-up: the optical axis).

        Args:
            poi_ned_m: the new point of interest in NED, shape (3,); None keeps the current one.
            truth: the UAV's true state at the time of the command.

        Returns:
            True when the command starts a pose change.
        """
        if poi_ned_m is None:
            return False
        poi = np.asarray(poi_ned_m, dtype=float)
        prev = self.poi_ned_m
        self.poi_ned_m = poi
        if prev is None:
            old = optical_axis_inertial(truth, self.azimuth_rad, self.elevation_rad)
        else:
            old = prev - truth.p_ned_m
        if is_pose_change(poi - truth.p_ned_m, old, self._threshold_rad):
            self.busy_until_s = truth.t_s + self.cfg.slew_time_s
            return True
        return False

    def step(self, truth: NavState, dt_s: float) -> None:
        """Integrate the gimbal from ``truth.t_s`` for ``dt_s`` toward the point of interest.

        Args:
            truth: the UAV's true state at the start of the step.
            dt_s: the step, s.
        """
        if self.poi_ned_m is None:
            return
        az_c, el_c = gimbal_command_angles(self.poi_ned_m, truth)
        k = self.cfg.gain_per_s
        self.azimuth_rad = gimbal_p_control(self.azimuth_rad, az_c, k, dt_s, wrap=True)
        self.elevation_rad = gimbal_p_control(self.elevation_rad, el_c, k, dt_s, wrap=False)

    def observe(self, truth: NavState, targets: TargetTruth) -> tuple[Detections, GimbalState]:
        """Detections of the targets in view (with pixel noise) and the encoder reading.

        Args:
            truth: the UAV's true state at the frame time.
            targets: the targets' true positions.

        Returns:
            ``(detections, gimbal)``: no detections while a pose change is under way (the
            gimbal state then says ``usable=False``).
        """
        t = truth.t_s
        usable = self.usable(t)
        e_az, e_el = self.encoder_rng.standard_normal(2).tolist()
        sigma = self.encoder_sigma_rad
        gimbal = GimbalState(t, self.azimuth_rad + float(sigma * e_az), self.elevation_rad + float(sigma * e_el), usable)
        if not usable or targets.ids.shape[0] == 0:
            return Detections(t, np.zeros(0, dtype=np.int64), np.zeros((0, 2))), gimbal
        R_i_c = R_inertial_to_camera(truth.roll_rad, truth.pitch_rad, truth.yaw_rad,
                                     self.azimuth_rad, self.elevation_rad)
        # camera coordinates of the targets: R_i^c (p_target - p_uav), p_target on the ground
        p_cam = targets.p_ne_m @ R_i_c[:, :2].T
        p_cam -= R_i_c @ truth.p_ned_m
        seen = seen_in_view(p_cam, self.camera)
        if seen is None:  # most frames: no target in view (no pixel noise drawn either way)
            return Detections(t, targets.ids[:0].copy(), np.zeros((0, 2))), gimbal
        eps = pixels_from_camera_point(p_cam[seen], self.camera.focal_px)
        eps = eps + self.camera.pixel_sigma_px * self.pixel_rng.standard_normal(eps.shape)
        return Detections(t, targets.ids[seen], eps), gimbal
