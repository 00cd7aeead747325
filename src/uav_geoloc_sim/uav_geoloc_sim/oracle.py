"""The floor of a run: oracles that detect every target every frame along the run's own path.

An oracle is a second tracker in the same run: the same targets, the same cues, the same UAV
path and navigation solution (GPS drift and attitude noise included), the same tracker options
as the policy's, but a sensor that points a camera exactly at every target in every frame.  Its
error is the measurement floor of that run: what no gimbal schedule can beat, because it is
what the noise leaves when every frame measures every target.

* ``every_frame``: every target detected in every frame, whatever its distance;
* ``in_range``: only the targets within the camera's slant range, in any direction.

Each detection carries the real noise: the pixel noise of the camera, the gimbal encoder's noise
on the reading of the pose aimed at the target, and (in the tracker, from the navigation
solution) the attitude and GPS errors.  The camera's pointing itself is perfect (the target is
on the optical axis before the pixel noise).  All targets are measured in one batched tracker
update: each target's noisy line of sight is expressed as the pixel at which it appears in one
virtual camera looking straight down (NED) from the navigation attitude, and that camera's pose
is the frame's gimbal reading, so the tracker reconstructs exactly the line of sight of the
target's own aimed camera (:meth:`OracleSensor.observe`).

The oracles draw their noise from streams of their own (:func:`oracle_streams`), so running them
changes nothing in the run they shadow; the two oracles of a run draw the same numbers (the
in-range oracle's detections are the every-frame oracle's, thinned).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.camera import CameraModel, los_camera_from_pixels, pixels_from_camera_point
from uav_msgs_py.geometry.rotations import R_camera_to_inertial, R_inertial_to_body, R_inertial_to_camera
from uav_msgs_py.geometry.rotations import gimbal_angles_from_los_body
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth

from uav_geoloc_sim.components import Cues, make_track_bank
from uav_geoloc_sim.scenario import Scenario
from uav_geoloc_sim.scoring import ORACLE_NAMES, RecordBuilder, RunRecord

FloatArray = NDArray[np.float64]

#: The spawn keys of the oracles' pixel and encoder streams under ``SeedSequence([seed, run])``,
#: far beyond those of :data:`uav_geoloc_sim.streams.COMPONENTS` (so never one of theirs).
ORACLE_STREAM_KEYS = (1000, 1001)


def oracle_streams(seed: int, run: int) -> tuple[np.random.Generator, np.random.Generator]:
    """The oracles' ``(pixel, encoder)`` generators of ``(seed, run)``, independent of the run's own."""
    return tuple(np.random.default_rng(np.random.SeedSequence([int(seed), int(run)], spawn_key=(k,)))
                 for k in ORACLE_STREAM_KEYS)  # type: ignore[return-value]


class OracleSensor:
    """A camera aimed exactly at each target in every frame, with the real pixel and encoder noise.

    Args:
        camera: the camera model (focal length, range, pixel noise).
        encoder_sigma_rad: 1-sigma noise of the encoder reading of each gimbal angle.
        pixel_rng, encoder_rng: the oracle's random streams (:func:`oracle_streams`).
        in_range_only: detect only the targets within the camera's slant range.
    """

    def __init__(self, camera: CameraModel, encoder_sigma_rad: float, pixel_rng: np.random.Generator,
                 encoder_rng: np.random.Generator, in_range_only: bool = False) -> None:
        self.camera = camera
        self.encoder_sigma_rad = encoder_sigma_rad
        self.pixel_rng = pixel_rng
        self.encoder_rng = encoder_rng
        self.in_range_only = in_range_only

    def observe(self, truth: NavState, nav: NavState, targets: TargetTruth) -> tuple[Detections, GimbalState]:
        """Every target's detection (every one in range with ``in_range_only``), batched.

        Per target, the gimbal is aimed along the true line of sight from the true attitude; the
        tracker would read that pose with encoder noise and the target at the pixel noise off the
        image centre, and rebuild the line of sight with the navigation attitude.  That line of
        sight is returned as the pixel of one virtual camera (pointing straight down from the
        navigation attitude) whose pose is the returned gimbal state.

        Args:
            truth: the UAV's true state (position and attitude).
            nav: the navigation solution the tracker uses at this frame.
            targets: the targets' true positions (on the ground).

        Returns:
            ``(detections, gimbal)``; the gimbal is always usable.
        """
        n, cam, t = targets.ids.shape[0], self.camera, truth.t_s
        # the draws do not depend on which targets are detected: both oracles see the same noise
        enc = self.encoder_sigma_rad * self.encoder_rng.standard_normal((n, 2))
        eps = cam.pixel_sigma_px * self.pixel_rng.standard_normal((n, 2))
        los_true = np.column_stack([targets.p_ne_m - truth.p_ned_m[:2], np.full(n, -truth.p_ned_m[2])])
        az, el = gimbal_angles_from_los_body(los_true @ R_inertial_to_body(
            truth.roll_rad, truth.pitch_rad, truth.yaw_rad).T)
        R_c_i = R_camera_to_inertial(nav.roll_rad, nav.pitch_rad, nav.yaw_rad, az + enc[:, 0], el + enc[:, 1])
        los_ned = np.einsum("nij,nj->ni", R_c_i, los_camera_from_pixels(eps, cam.focal_px))
        down_b = R_inertial_to_body(nav.roll_rad, nav.pitch_rad, nav.yaw_rad) @ np.array([0.0, 0.0, 1.0])
        az_v, el_v = gimbal_angles_from_los_body(down_b)
        p_virtual = los_ned @ R_inertial_to_camera(nav.roll_rad, nav.pitch_rad, nav.yaw_rad, az_v, el_v).T
        keep = p_virtual[:, 2] > 0.0  # in front of the virtual camera: every line below the horizon
        if self.in_range_only:
            keep &= np.linalg.norm(los_true, axis=1) <= cam.range_m
        gimbal = GimbalState(t, float(az_v), float(el_v), True)
        return Detections(t, targets.ids[keep], pixels_from_camera_point(p_virtual[keep], cam.focal_px)), gimbal


class Oracle:
    """One oracle of a run: its sensor, its tracker (the policy's options) and its scored record.

    Args:
        name: one of :data:`~uav_geoloc_sim.scoring.ORACLE_NAMES`.
        scenario: the run's scenario.
        cues: the run's initial cues (the tracks start where the run's tracks start).
        nav0: the navigation solution at the first frame.
        tracker_options: the policy's tracker options.
        streams: the oracle's ``(pixel, encoder)`` generators; give both oracles of a run
            generators of the same streams (:func:`oracle_streams`).

    Raises:
        ValueError: for an unknown oracle name.
    """

    def __init__(self, name: str, scenario: Scenario, cues: Cues, nav0: NavState,
                 tracker_options: dict[str, Any] | None,
                 streams: tuple[np.random.Generator, np.random.Generator]) -> None:
        if name not in ORACLE_NAMES:
            raise ValueError(f"unknown oracle {name!r}; known: {', '.join(ORACLE_NAMES)}")
        self.name = name
        self.sensor = OracleSensor(scenario.camera.model(), math.radians(scenario.navigation.gimbal_encoder_sigma_deg),
                                   streams[0], streams[1], in_range_only=(name == "in_range"))
        self.bank = make_track_bank(scenario, cues, nav0, tracker_options)
        self.scored = RecordBuilder(self.bank.ids, scenario.dt_s)

    def step(self, truth: NavState, nav: NavState, targets: TargetTruth) -> None:
        """One frame: detect, predict to the frame time, update, score."""
        dets, gimbal = self.sensor.observe(truth, nav, targets)
        self.bank.predict_to(truth.t_s, nav)
        self.bank.update(dets, nav, gimbal)
        self.scored.add_decoded(truth.t_s, self.bank.arrays(), targets, dets.ids, True)

    def record(self) -> RunRecord:
        """The oracle's record so far (sums only)."""
        return self.scored.record()


def make_oracles(scenario: Scenario, seed: int, run: int, cues: Cues, nav0: NavState,
                 tracker_options: dict[str, Any] | None) -> list[Oracle]:
    """Both oracles of run ``(seed, run)``, each drawing the same numbers (:func:`oracle_streams`)."""
    return [Oracle(name, scenario, cues, nav0, tracker_options, oracle_streams(seed, run)) for name in ORACLE_NAMES]
