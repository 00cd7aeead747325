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
changes nothing in the run they shadow; the two oracles of a run share one sensor (the in-range
oracle's detections are the every-frame oracle's, thinned).

A team's oracles (:class:`TeamOracles`) do the same with one oracle camera per aircraft (its own
navigation solution, so its own GPS drift, and its own oracle streams), fused by one
:class:`~uav_tracker.fusion.TeamTracker` (the central filter a perfect link gives every aircraft).

A third yardstick is not a floor of the measurements but of the decisions' knowledge:
**clairvoyant decisions** (:func:`truth_view`, :func:`clairvoyant_policy`).  The policy's gimbal
manager and path planner see the tracks with their means replaced by the targets' true position
and velocity (the tracker's covariance and last-seen times kept, so a look is valued as the
policy values it), while the tracker still only uses the camera's measurements and is scored
as usual.  ``holdall``'s manager is given the truth as its search belief (a target is where it
is, not somewhere among its particles).  The gap between a policy and its clairvoyant self is
what searching costs; the gap between the clairvoyant policy and the oracles is what one
schedule of looks (a camera that holds a few targets at a time and is blind while it slews)
costs against measuring everything.  It is a yardstick, not a policy one could fly.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_geoloc_sim.components import Cues, make_track_bank
from uav_geoloc_sim.scenario import Scenario
from uav_geoloc_sim.scoring import ORACLE_NAMES, RecordBuilder, RunRecord
from uav_msgs_py.geometry.camera import (
    CameraModel,
    los_camera_from_pixels,
    pixels_from_camera_point,
)
from uav_msgs_py.geometry.ground import ground_offsets_ned
from uav_msgs_py.geometry.rotations import (
    R_camera_to_inertial,
    R_inertial_to_body,
    R_inertial_to_camera,
    gimbal_angles_from_los_body,
)
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth, TrackArrays
from uav_planner.holdall import DwellingManager
from uav_planner.policy import AircraftPolicy, Policy
from uav_tracker.ekf_config import without_negative_info
from uav_tracker.fusion import Measurement, TeamTracker

FloatArray = NDArray[np.float64]

#: The suffix of a run's planner name when its decisions were clairvoyant (:func:`truth_view`).
CLAIRVOYANT_SUFFIX = "@truth"

#: The spawn keys of the oracles' pixel and encoder streams under ``SeedSequence([seed, run])``,
#: far beyond those of :data:`uav_geoloc_sim.streams.COMPONENTS` (so never one of theirs).
ORACLE_STREAM_KEYS = (1000, 1001)


def oracle_streams(seed: int, run: int, uav_index: int = 0) -> tuple[np.random.Generator, np.random.Generator]:
    """The oracles' ``(pixel, encoder)`` generators of ``(seed, run)``, independent of the run's own.

    Aircraft 0's are the one-UAV oracle's; aircraft ``k >= 1`` of a team has its own, one level
    further down (spawn key ``(key, k)``).
    """
    extra = () if uav_index == 0 else (int(uav_index),)
    return tuple(np.random.default_rng(np.random.SeedSequence([int(seed), int(run)], spawn_key=(k, *extra)))
                 for k in ORACLE_STREAM_KEYS)  # type: ignore[return-value]


class OracleSensor:
    """A camera aimed exactly at each target in every frame, with the real pixel and encoder noise.

    Args:
        camera: the camera model (focal length, range, pixel noise).
        encoder_sigma_rad: 1-sigma noise of the encoder reading of each gimbal angle.
        pixel_rng, encoder_rng: the oracle's random streams (:func:`oracle_streams`).
    """

    def __init__(self, camera: CameraModel, encoder_sigma_rad: float, pixel_rng: np.random.Generator,
                 encoder_rng: np.random.Generator) -> None:
        self.camera = camera
        self.encoder_sigma_rad = encoder_sigma_rad
        self.pixel_rng = pixel_rng
        self.encoder_rng = encoder_rng

    def observe(self, truth: NavState, nav: NavState,
                targets: TargetTruth) -> tuple[Detections, GimbalState, NDArray[np.bool_]]:
        """Every target's detection, batched, and which targets are within the camera's range.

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
            ``(detections, gimbal, in_range)``: the detections (every target below the horizon,
            in practice every target), the always usable gimbal state, and for each detection
            whether its true slant range is within the camera's range.
        """
        n, cam, t = targets.ids.shape[0], self.camera, truth.t_s
        enc = self.encoder_sigma_rad * self.encoder_rng.standard_normal((n, 2))
        eps = cam.pixel_sigma_px * self.pixel_rng.standard_normal((n, 2))
        los_true = ground_offsets_ned(targets.p_ne_m, truth.p_ned_m)
        az, el = gimbal_angles_from_los_body(los_true @ R_inertial_to_body(
            truth.roll_rad, truth.pitch_rad, truth.yaw_rad).T)
        R_c_i = R_camera_to_inertial(nav.roll_rad, nav.pitch_rad, nav.yaw_rad, az + enc[:, 0], el + enc[:, 1])
        los_ned = np.einsum("nij,nj->ni", R_c_i, los_camera_from_pixels(eps, cam.focal_px))
        down_b = R_inertial_to_body(nav.roll_rad, nav.pitch_rad, nav.yaw_rad) @ np.array([0.0, 0.0, 1.0])
        az_v, el_v = gimbal_angles_from_los_body(down_b)
        p_virtual = los_ned @ R_inertial_to_camera(nav.roll_rad, nav.pitch_rad, nav.yaw_rad, az_v, el_v).T
        front = p_virtual[:, 2] > 0.0  # in front of the virtual camera: every line below the horizon
        in_range = np.linalg.norm(los_true[front], axis=1) <= cam.range_m
        gimbal = GimbalState(t, float(az_v), float(el_v), True)
        dets = Detections(t, targets.ids[front], pixels_from_camera_point(p_virtual[front], cam.focal_px))
        return dets, gimbal, in_range


class Oracles:
    """Both oracles of one run: one sensor, a tracker (the policy's options) and a record each.

    The every-frame oracle takes every detection of :meth:`OracleSensor.observe`, the in-range
    oracle those within range: the same draws, thinned.

    Args:
        scenario: the run's scenario.
        seed, run: the run's identity (the oracle's streams, :func:`oracle_streams`).
        cues: the run's initial cues (the tracks start where the run's tracks start).
        nav0: the navigation solution at the first frame.
        tracker_options: the policy's tracker options.
    """

    def __init__(self, scenario: Scenario, seed: int, run: int, cues: Cues, nav0: NavState,
                 tracker_options: dict[str, Any] | None) -> None:
        self.sensor = OracleSensor(scenario.camera.model(), math.radians(scenario.navigation.gimbal_encoder_sigma_deg),
                                   *oracle_streams(seed, run))
        self.banks = {name: make_track_bank(scenario, cues, nav0, tracker_options) for name in ORACLE_NAMES}
        self.scored = {name: RecordBuilder(self.banks[name].ids, scenario.dt_s) for name in ORACLE_NAMES}

    def step(self, truth: NavState, nav: NavState, targets: TargetTruth) -> None:
        """One frame of both oracles: detect, predict to the frame time, update, score."""
        dets, gimbal, in_range = self.sensor.observe(truth, nav, targets)
        for name in ORACLE_NAMES:
            d = _oracle_detections(name, dets, in_range)
            bank = self.banks[name]
            bank.predict_to(truth.t_s, nav)
            bank.update(d, nav, gimbal)
            self.scored[name].add_decoded(truth.t_s, bank.arrays(), targets, d.ids, True)

    def records(self) -> dict[str, RunRecord]:
        """Each oracle's record so far (sums only), by name."""
        return {name: b.record() for name, b in self.scored.items()}


def _oracle_detections(name: str, dets: Detections, in_range: NDArray[np.bool_]) -> Detections:
    """The oracle ``name``'s share of an oracle sensor's detections (all, or those in range)."""
    return dets if name == "every_frame" else Detections(dets.t_s, dets.ids[in_range], dets.eps_px[in_range])


class TeamOracles:
    """Both oracles of a team run: one oracle camera per aircraft, one central filter each.

    Every aircraft's oracle camera (:class:`OracleSensor`, the aircraft's own camera model and
    oracle streams) detects every target every frame from that aircraft's true pose; the
    tracker reads each detection with that aircraft's navigation solution (so with its own GPS
    drift).  A :class:`~uav_tracker.fusion.TeamTracker` per oracle applies every aircraft's
    detections of the frame (the central filter a perfect link gives every aircraft), anchored
    on aircraft 0.  The in-range oracle keeps each aircraft's detections within its camera's
    slant range.  Like the one-UAV oracle it applies no negative information (the policy's
    ``negative_info_*`` options are dropped); it estimates the GPS biases when the policy's tracker
    does (``estimate_gps_bias``).  With one aircraft it is the one-UAV oracle of :class:`Oracles`.

    Args:
        scenario: the run's (team) scenario.
        seed, run: the run's identity (the oracle streams of every aircraft).
        cues: the run's initial cues.
        navs0: every aircraft's navigation solution at the first frame.
        tracker_options: the policy's tracker options.
    """

    def __init__(self, scenario: Scenario, seed: int, run: int, cues: Cues, navs0: Sequence[NavState],
                 tracker_options: dict[str, Any] | None) -> None:
        n = scenario.n_uavs
        views = [scenario.for_uav(k) for k in range(n)]
        self.sensors = [OracleSensor(v.camera.model(), math.radians(v.navigation.gimbal_encoder_sigma_deg),
                                     *oracle_streams(seed, run, k)) for k, v in enumerate(views)]
        # no misses, as the one-UAV oracle's bank (it sees every target it can: nothing to rule out)
        options = without_negative_info(tracker_options or {})
        self.trackers = {name: TeamTracker(make_track_bank(views[0], cues, navs0[0], options), 0,
                                           reanchor=n > 1) for name in ORACLE_NAMES}
        self.scored = {name: RecordBuilder(cues.ids, scenario.dt_s) for name in ORACLE_NAMES}
        self.frame = 0

    def step(self, truths: Sequence[NavState], navs: Sequence[NavState], targets: TargetTruth) -> None:
        """One frame of both oracles: every aircraft detects, each central filter applies them all, score."""
        seen = [sensor.observe(tr, nav, targets) for sensor, tr, nav in zip(self.sensors, truths, navs)]
        for name in ORACLE_NAMES:
            ms = [Measurement(self.frame, k, _oracle_detections(name, d, r), navs[k], g)
                  for k, (d, g, r) in enumerate(seen)]
            tracks = self.trackers[name].step(self.frame, navs[0], ms[0], ms[1:])
            ids = np.unique(np.concatenate([m.detections.ids for m in ms]))
            self.scored[name].add_decoded(truths[0].t_s, tracks, targets, ids, True)
        self.frame += 1

    def records(self) -> dict[str, RunRecord]:
        """Each oracle's record so far (sums only), by name."""
        return {name: b.record() for name, b in self.scored.items()}


def truth_view(tracks: TrackArrays, targets: TargetTruth) -> TrackArrays:
    """The tracks as clairvoyant decisions see them: means at the truth, covariance and last-seen kept.

    Args:
        tracks: the tracker's estimates (every id among ``targets.ids``).
        targets: the targets' true states.

    Returns:
        A copy of ``tracks`` whose position and velocity are the targets' true ones (``L`` kept).
    """
    missing = np.setdiff1d(tracks.ids, targets.ids)
    if missing.size:
        raise ValueError(f"truth_view: tracks {missing.tolist()} have no true target")
    order = np.argsort(targets.ids, kind="stable")
    rows = order[np.searchsorted(targets.ids, tracks.ids, sorter=order)]
    x = tracks.x.copy()
    x[:, :2] = targets.p_ne_m[rows]
    x[:, 2:4] = targets.v_ne_mps[rows]
    return TrackArrays(tracks.t_s, tracks.ids, x, tracks.P, tracks.last_seen_s)


class ClairvoyantManager(DwellingManager):
    """``holdall``'s gimbal manager whose search belief is the truth (see the module docstring).

    Given :func:`truth_view` tracks, its hypotheses are each target's (true) mean, counted as
    held by a pose exactly when it lies in the pose's footprint; the search (particles, misses,
    the exhausted discount) is off.  Everything else (the look value, the look floor, pair
    poses, the slew cost, smooth following) is the manager's own.
    """

    def __init__(self, manager: DwellingManager) -> None:
        super().__init__(manager.ctx, dataclasses.replace(manager.cfg, use_search=False))

    def _spread(self, pts: FloatArray, P_ne: FloatArray) -> FloatArray:
        return pts[:, :, None, :]


def clairvoyant_policy(policy: Policy) -> Policy:
    """``policy`` with clairvoyant decisions: ``holdall``'s manager searches nothing (see above).

    Fed :func:`truth_view` tracks, any policy decides on the truth; a :class:`DwellingManager`
    is replaced by its :class:`ClairvoyantManager`.
    """
    if isinstance(policy.manager, DwellingManager):
        return dataclasses.replace(policy, manager=ClairvoyantManager(policy.manager))
    return policy


def clairvoyant_aircraft(aircraft: AircraftPolicy) -> AircraftPolicy:
    """A team aircraft's decisions made clairvoyant: its one-UAV policy (solo or ``team-holdall``)
    passed through :func:`clairvoyant_policy`; any other aircraft policy only gets the truth view."""
    inner = getattr(aircraft, "policy", None)
    if isinstance(inner, Policy):
        aircraft.policy = clairvoyant_policy(inner)  # type: ignore[attr-defined]
    return aircraft
