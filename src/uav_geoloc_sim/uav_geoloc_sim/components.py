"""Build every core of one run from a scenario, seed and run index, the same way everywhere.

The in-process pipeline, the node graph's nodes and the Monte Carlo runner all call these
functions, so that they draw the same random numbers (see :mod:`uav_geoloc_sim.streams`) and
configure the same filters and policies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_geoloc_sim.scenario import Scenario
from uav_geoloc_sim.sensor import CameraGimbal
from uav_geoloc_sim.streams import make_streams, make_team_streams
from uav_geoloc_sim.world import NavigationSource, TargetField, UavKinematics
from uav_msgs_py.geometry.pointing import pose_change_threshold_rad
from uav_msgs_py.geometry.states import NavState, TargetTruth
from uav_msgs_py.params import ParameterError
from uav_planner.policy import PlanningContext
from uav_tracker.consider import gauss_markov_steady_sigma
from uav_tracker.ekf_config import EkfConfig, turn_velocity_density
from uav_tracker.measurement import camera_los_sigma_rad
from uav_tracker.track_bank import TrackBank
from uav_tracker.tracks import bank_from_cues

FloatArray = NDArray[np.float64]


def ekf_config(s: Scenario) -> EkfConfig:
    """The filter's noise model from the scenario's noise values (R from the noise model)."""
    nav, cam = s.navigation, s.camera.model()
    gm_n = gauss_markov_steady_sigma(nav.gps_sigma_m, 1.0 / nav.gps_rate_hz, nav.gps_tau_s)
    gm_d = gauss_markov_steady_sigma(nav.gps_sigma_down_m, 1.0 / nav.gps_rate_hz, nav.gps_tau_s)
    return EkfConfig(
        # the scenario's q_velocity plus the white density equivalent to its targets' turns
        q_velocity=s.tracker.q_velocity + turn_velocity_density(
            s.targets.speed_mps, s.targets.turn_angle_deg,
            0.5 * (s.targets.turn_interval_min_s + s.targets.turn_interval_max_s)),
        q_range=s.tracker.q_range,
        gps_sigma_ned_m=(nav.gps_sigma_m, nav.gps_sigma_m, nav.gps_sigma_down_m),
        attitude_sigma_rad=(math.radians(nav.roll_sigma_deg), math.radians(nav.pitch_sigma_deg),
                            math.radians(nav.yaw_sigma_deg)),
        los_sigma_rad=camera_los_sigma_rad(cam.pixel_sigma_px, cam.focal_px,
                                           math.radians(nav.gimbal_encoder_sigma_deg)),
        floor_sigma_m=s.tracker.measurement_floor_m,
        # the Gauss-Markov GPS error as consider states (the tracker then measures the ground
        # point and derives the range from the geometry: docs/consistent-filter.md)
        gps_bias_sigma_ned_m=(gm_n, gm_n, gm_d),
        gps_bias_tau_s=nav.gps_tau_s,
        # the targets' turn model (the particle estimate's prior; planning_context's too)
        target_turn_angle_rad=s.targets.turn_angle_deg / 180.0 * math.pi,
        target_turn_interval_s=0.5 * (s.targets.turn_interval_min_s + s.targets.turn_interval_max_s),
    )


def planning_context(s: Scenario) -> PlanningContext:
    """The planning context of the scenario's aircraft: camera, filter, platform, decision rate."""
    cam, ekf = s.camera.model(), ekf_config(s)
    return PlanningContext(
        camera=cam,
        ekf=ekf,
        uav_speed_mps=s.uav.speed_mps,
        altitude_m=s.uav.altitude_m,
        decision_period_s=s.decision.period_s,
        slew_time_s=s.gimbal.slew_time_s,
        slew_threshold_rad=pose_change_threshold_rad(cam.fov_rad, s.gimbal.slew_threshold_fov_fraction),
        frame_period_s=s.dt_s,
        area_half_width_m=s.targets.area_half_width_m,
        target_turn_angle_rad=ekf.target_turn_angle_rad,
        target_turn_interval_s=ekf.target_turn_interval_s,
    )


@dataclass(frozen=True)
class Cues:
    """The initial cue of every target: where the tracks start (ids, positions, velocities)."""

    ids: NDArray[np.int64]
    p_ne_m: FloatArray
    v_ne_mps: FloatArray
    sigma_p_m: float
    sigma_v_mps: float


def make_cues(s: Scenario, truth: TargetTruth, rng: np.random.Generator) -> Cues:
    """Each track starts at truth + N(0, sigma_p) in position and + N(0, sigma_v) in velocity."""
    sp, sv = s.tracker.cue_position_sigma_m, s.tracker.cue_velocity_sigma_mps
    n = truth.ids.shape[0]
    return Cues(truth.ids.copy(), truth.p_ne_m + sp * rng.standard_normal((n, 2)),
                truth.v_ne_mps + sv * rng.standard_normal((n, 2)), sp, sv)


def make_track_bank(s: Scenario, cues: Cues, nav0: NavState,
                    tracker_options: dict[str, Any] | None = None) -> TrackBank:
    """One EKF per cued target, with P0 matching the cue and L from the geometry
    (:func:`uav_tracker.tracks.bank_from_cues`, as the tracker node).

    ``tracker_options`` (a policy's :attr:`~uav_planner.policy.Policy.tracker_options`) override
    fields of the scenario's :class:`EkfConfig`.
    """
    cfg = dataclasses.replace(ekf_config(s), **(tracker_options or {}))
    camera = s.camera.model()
    return bank_from_cues(cues.ids, cues.p_ne_m, cues.v_ne_mps, cues.sigma_p_m, cues.sigma_v_mps, nav0,
                          cfg, camera.focal_px, camera)


@dataclass
class World:
    """The simulated world of one run: targets, UAV truth, navigation solution."""

    targets: TargetField
    uav: UavKinematics
    navigation: NavigationSource


def make_world(s: Scenario, seed: int, run: int = 0) -> tuple[World, dict[str, np.random.Generator]]:
    """The world of one run (targets, the UAV, its navigation) and the run's random streams."""
    rngs = make_streams(seed, run)
    world = World(TargetField(s.targets, rngs["targets"]), UavKinematics(s.uav, rngs["uav"], s.substeps),
                  NavigationSource(s.navigation, rngs["navigation"]))
    return world, rngs


def make_sensor(s: Scenario, rngs: dict[str, np.random.Generator]) -> CameraGimbal:
    """The camera-gimbal of the scenario, drawing from the run's pixel and encoder streams."""
    return CameraGimbal(s.camera.model(), s.gimbal, math.radians(s.navigation.gimbal_encoder_sigma_deg),
                        rngs["pixels"], rngs["encoder"])


@dataclass
class Aircraft:
    """One aircraft's cores of a team run (its own random streams, :mod:`uav_geoloc_sim.streams`).

    Attributes:
        name: its namespace token.
        scenario: the scenario as it sees it (:meth:`Scenario.for_uav`).
        uav: its kinematics, started at its ``uavs`` entry's position and heading.
        navigation: its navigation solution.
        sensor: its camera and gimbal.
    """

    name: str
    scenario: Scenario
    uav: UavKinematics
    navigation: NavigationSource
    sensor: CameraGimbal


def make_aircraft(s: Scenario, k: int, rngs: dict[str, np.random.Generator]) -> Aircraft:
    """Aircraft ``k`` of the scenario from its streams (``make_uav_streams(seed, run, k)``)."""
    a, sk = s.aircraft[k], s.for_uav(k)
    uav = UavKinematics(sk.uav, rngs["uav"], s.substeps, a.north_m, a.east_m, a.heading_deg)
    return Aircraft(a.name, sk, uav, NavigationSource(sk.navigation, rngs["navigation"]), make_sensor(sk, rngs))


def make_team(s: Scenario, seed: int, run: int = 0
              ) -> tuple[TargetField, list[Aircraft], dict[str, np.random.Generator]]:
    """The targets and every aircraft of a team run, and the shared streams (``cue``, ``comms``).

    The targets and the cue draw from the same streams as a one-UAV run of the same seed and
    run, so every team size sees the same target motion and cues.
    """
    shared, per_uav = make_team_streams(seed, run, s.n_uavs)
    team = [make_aircraft(s, k, per_uav[k]) for k in range(s.n_uavs)]
    return TargetField(s.targets, shared["targets"]), team, shared


def aircraft_named(s: Scenario, seed: int, run: int, name: str) -> Aircraft:
    """The aircraft ``name`` of a team run, built as :func:`make_team` builds it (its own streams).

    Raises:
        ParameterError: when the scenario flies no aircraft of that name.
    """
    names = [a.name for a in s.aircraft]
    if name not in names:
        raise ParameterError(f"parameter 'uav': the scenario {s.name!r} flies {', '.join(names)}, not {name!r}")
    k = names.index(name)
    return make_aircraft(s, k, make_team_streams(seed, run, s.n_uavs)[1][k])


def team_planning_contexts(s: Scenario) -> list[PlanningContext]:
    """Every aircraft's planning context, by team index."""
    return [planning_context(s.for_uav(k)) for k in range(s.n_uavs)]


def planned_start_nav(s: Scenario, k: int) -> NavState:
    """Aircraft k's navigation as a team mate knows it before hearing from it: its planned start.

    The ``uavs`` entry's position at the configured altitude, its heading (0 when drawn per
    run) and airspeed, wings level, at time 0.
    """
    a = s.aircraft[k]
    yaw = 0.0 if a.heading_deg is None else math.radians(a.heading_deg)
    v = a.uav.speed_mps * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    return NavState(0.0, np.array([a.north_m, a.east_m, -a.uav.altitude_m]), v, 0.0, 0.0, yaw)
