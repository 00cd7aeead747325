"""Every target's EKF as one batched object, :class:`TrackBank`: predict each frame, update on detection.

The equations (10)-(12) and their row-wise steps live in :mod:`uav_tracker.ekf`, the
measurement model and R in :mod:`uav_tracker.measurement`; the bank holds the tracks' states and
covariances and applies those steps to the rows a frame concerns.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.ground import los_inertial
from uav_msgs_py.geometry.states import (
    STATE_DIM,
    Detections,
    GimbalState,
    NavState,
    TrackArrays,
)
from uav_tracker.consider import range_from_geometry
from uav_tracker.ekf import (
    SMALL_BATCH,
    consider_rows_update,
    geolocation_update,
    inflate_maneuvers,
    joseph_update,
    predict_rows,
)
from uav_tracker.ekf_config import EkfConfig
from uav_tracker.measurement import (
    euler_error_axes,
    los_range_m,
    measurement_covariance,
    measurement_model,
)
from uav_tracker.negative_info import miss_update, standard_samples
from uav_tracker.particles import EstimateFrame, MomentsMemo, ParticleEstimate, ParticleModel

FloatArray = NDArray[np.float64]


class UpdateGain(NamedTuple):
    """What one :meth:`TrackBank.update_gain` did.

    Attributes:
        rows: the bank rows it updated (r,), in the order of their detections.
        M: with the consider bias, ``I - K H`` of each row's ground-point update over the
            position and velocity rows (r, 4, 4); empty (0, 4, 4) without it.
        reset: the rows (of ``rows``) whose velocity covariance the maneuver gate reset before
            the update (r,); all False without the gate.
    """

    rows: NDArray[np.int64]
    M: FloatArray
    reset: NDArray[np.bool_]


_NO_GAIN = UpdateGain(np.zeros(0, dtype=np.int64), np.zeros((0, 4, 4)), np.zeros(0, dtype=bool))
_NO_LOS = np.zeros((0, 3))
#: Up to this many detections :meth:`TrackBank.select` takes its rows with Python lists.
_FEW_DETECTIONS = 16
#: The sample points of a track's position Gaussian for :meth:`TrackBank.miss_update`.
_MISS_SAMPLES = 100


def _at_range(camera: CameraModel, range_m: float | None) -> CameraModel:
    """``camera`` at another aircraft's camera range (None, or its own: ``camera`` itself)."""
    if range_m is None or range_m == camera.range_m:
        return camera
    return dataclasses.replace(camera, range_m=float(range_m))


class TrackBank:
    """Every target's EKF as one batched object: ``predict_to`` each frame, ``update`` on detection.

    Detections that cannot be used (an unknown id, a non-finite pixel, a line of sight above the
    horizon) are dropped and counted in :attr:`rejected`; they never reach the filter.

    With the consider GPS bias (``cfg.gps_bias_sigma_ned_m``), :attr:`P_xb` (n, 5, 3) holds each
    track's cross covariance with it and :attr:`P` stays the honest 5x5 error covariance of the
    target state (what :meth:`arrays` hands out).  :attr:`nis_sum` and :attr:`nis_count`
    accumulate the normalised innovation squared of the updates (3 dof), for consistency checks.

    With ``cfg.particle_estimate_count`` the bank also keeps a
    :class:`~uav_tracker.particles.ParticleEstimate` that :meth:`miss_update` steps (a team's
    tracker's once per frame over all its cameras: :func:`~uav_tracker.particles.step_estimates`
    of :meth:`estimate_frame`'s step, run by :meth:`TeamTracker.step_estimate
    <uav_tracker.fusion.TeamTracker.step_estimate>` or :func:`~uav_tracker.team_step.step_team`), and
    :meth:`arrays` hands out its mean (and covariance) for the tracks unseen longer than
    ``cfg.particle_estimate_after_s`` (the EKF's own state is not changed by it).
    """

    def __init__(self, ids: ArrayLike, x: FloatArray, P: FloatArray, t_s: float, cfg: EkfConfig,
                 focal_px: float, p_uav_ned_m: FloatArray | None = None, camera: CameraModel | None = None) -> None:
        """Build the bank.

        Args:
            ids: target ids (n,).
            x, P: initial states (n, 5) and covariances (n, 5, 5), e.g. from :func:`initial_state`.
            t_s: their time.
            cfg: the noise model.
            focal_px: the camera's focal length, px.
            p_uav_ned_m: the navigation solution's UAV position the initial ranges were computed
                from; with the consider bias it sets the initial ``P_xb``
                (:func:`initial_consider_cross`).  None: ``P_xb`` starts at zero.
            camera: the camera model, needed by the negative information
                (``cfg.negative_info_p_detect``) and the particle estimate
                (``cfg.particle_estimate_count``) only.

        Raises:
            ValueError: for the negative information or the particle estimate without a camera
                model, or with a detection probability outside (0, 1) or an FOV scale outside
                (0, 1]; for a negative particle count or a turn interval that is not positive.
        """
        self.ids = np.asarray(ids, dtype=np.int64)
        self.x = np.array(x, dtype=float)
        self.P = np.array(P, dtype=float)
        self.P_xb: FloatArray | None = None
        if cfg.gps_bias_var_ned_m2 is not None:
            self.P_xb = np.zeros((self.ids.shape[0], STATE_DIM, 3))
            if p_uav_ned_m is not None:
                range_from_geometry(self.x, self.P, self.P_xb, np.asarray(p_uav_ned_m, dtype=float),
                                    cfg.gps_bias_cov)
        self.nis_sum = 0.0
        self.nis_count = 0
        self.nis_dof = 2 if self.P_xb is not None else 3
        self.t_s = float(t_s)
        self.cfg = cfg
        self.focal_px = focal_px
        self.last_seen_s = np.full(self.ids.shape[0], -np.inf)
        self.rejected = 0
        self.maneuvers = 0
        self._Q = cfg.Q()
        self.misses = 0
        self._miss_camera: CameraModel | None = None
        if cfg.negative_info_p_detect is not None:
            if not 0.0 < cfg.negative_info_p_detect < 1.0:
                raise ValueError(f"negative_info_p_detect must be in (0, 1), got {cfg.negative_info_p_detect}")
            if not 0.0 < cfg.negative_info_fov_scale <= 1.0:
                raise ValueError(f"negative_info_fov_scale must be in (0, 1], got {cfg.negative_info_fov_scale}")
            if camera is None:
                raise ValueError("the negative information (negative_info_p_detect) needs the camera model")
            self._miss_camera = camera.with_fov_scale(cfg.negative_info_fov_scale)
            self._miss_samples = standard_samples(_MISS_SAMPLES)
        self._particles = self._particle_estimate(cfg, camera)
        self._sorted_ids = np.sort(self.ids)
        self._order = np.argsort(self.ids)
        known = np.unique(self.ids)
        self._row_of: dict[int, int] = dict(zip(known.tolist(), self._rows_of(known)[0].tolist()))

    def _particle_estimate(self, cfg: EkfConfig, camera: CameraModel | None) -> ParticleEstimate | None:
        """The particle estimate ``cfg.particle_estimate_count`` asks for (None: off), checked."""
        count = cfg.particle_estimate_count
        if count == 0:
            return None
        if count < 0:
            raise ValueError(f"particle_estimate_count must be >= 0, got {count}")
        if not 0.0 < cfg.particle_estimate_p_detect < 1.0:
            raise ValueError(f"particle_estimate_p_detect must be in (0, 1), got {cfg.particle_estimate_p_detect}")
        if not 0.0 < cfg.particle_estimate_fov_scale <= 1.0:
            raise ValueError(f"particle_estimate_fov_scale must be in (0, 1], got {cfg.particle_estimate_fov_scale}")
        if not cfg.target_turn_interval_s > 0.0:
            raise ValueError(f"target_turn_interval_s must be positive, got {cfg.target_turn_interval_s}")
        if camera is None:
            raise ValueError("the particle estimate (particle_estimate_count) needs the camera model")
        model = ParticleModel(search_particles=int(count), particle_seed=int(cfg.particle_estimate_seed),
                              turn_rate_per_s=1.0 / cfg.target_turn_interval_s,
                              turn_angle_rad=cfg.target_turn_angle_rad, p_detect=cfg.particle_estimate_p_detect)
        return ParticleEstimate(self.ids, model, cfg.area_half_width_m,
                                camera.with_fov_scale(cfg.particle_estimate_fov_scale))

    def arrays(self, publish: bool = True) -> TrackArrays:
        """A snapshot of every track (copies: the caller may keep it), with :meth:`publish_estimate`
        (``publish`` False: the EKF's, the particle estimate left to the caller)."""
        x, P = self.x.copy(), self.P.copy()
        if publish:
            self.publish_estimate(x, P)
        return TrackArrays(self.t_s, self.ids.copy(), x, P, self.last_seen_s.copy())

    def publish_estimate(self, x: FloatArray, P: FloatArray,
                         memo: MomentsMemo | None = None) -> None:
        """Put the particle estimate into copies ``x`` (n, 5) and ``P`` (n, 5, 5) of the bank's state, in place.

        With the particle estimate, the tracks unseen for longer than
        ``cfg.particle_estimate_after_s`` carry its mean (and covariance, with
        ``cfg.particle_estimate_covariance``)
        (:meth:`~uav_tracker.particles.ParticleEstimate.publish`) when it was stepped at the
        bank's time (:meth:`miss_update`, or :meth:`estimate_frame`'s step of this frame run by
        :func:`~uav_tracker.particles.step_estimates`); otherwise nothing changes (every track is
        the EKF's).  ``memo``: as :meth:`~uav_tracker.particles.ParticleEstimate.publish`'s (banks whose
        estimates share a belief take its moments once).
        """
        pe = self._particles
        if pe is not None and pe.t_s == self.t_s:
            pe.publish(x, P, self.t_s - self.last_seen_s > self.cfg.particle_estimate_after_s,
                       self.cfg.particle_estimate_covariance, memo)

    def predict_to(self, t_s: float, nav: NavState, derive_range: bool = True) -> None:
        """Eq. (11) from the bank's time to ``t_s`` (nothing to do when ``t_s`` is not later).

        Args:
            t_s: the time to predict to.
            nav: the navigation solution at ``t_s``.
            derive_range: with the consider bias, set the range entries from the geometry at
                ``nav`` (:func:`~uav_tracker.consider.range_from_geometry`).  False leaves them
                stale, for a caller that derives them itself before anyone reads them (the
                position and velocity rows never depend on them).
        """
        dt = t_s - self.t_s
        if dt <= 0.0:
            return
        x, P, P_xb = predict_rows(self.cfg, self._Q, self.x, self.P, self.P_xb, self.last_seen_s, t_s, dt,
                                  nav.p_ned_m, nav.v_ned_mps, derive_range)
        self.x, self.P, self.P_xb, self.t_s = x, P, P_xb, float(t_s)

    def _rows_of(self, ids: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        pos = np.minimum(self._sorted_ids.searchsorted(ids), self._sorted_ids.shape[0] - 1)
        return self._order[pos], self._sorted_ids[pos] == ids

    def update(self, detections: Detections, nav: NavState, gimbal: GimbalState) -> int:
        """Eq. (12) for every detected track; returns how many tracks were updated."""
        return int(self.update_gain(detections, nav, gimbal).rows.shape[0])

    def update_gain(self, detections: Detections, nav: NavState, gimbal: GimbalState,
                    derive_range: bool = True, los_ned: FloatArray | None = None) -> UpdateGain:
        """:meth:`update`, returning which rows it updated and, with the consider bias, its gain.

        Args:
            detections, nav, gimbal: as :meth:`update`.
            derive_range: as :meth:`predict_to`'s (the range entries of the updated rows).
            los_ned: the detections' unit lines of sight in NED, when the caller has them
                (``los_inertial`` of the detections with this bank's focal length): a
                measurement applied by several banks computes them once.

        Returns:
            The :class:`UpdateGain` of the update (``M`` empty without the consider bias).
        """
        rows, los, rejected = self.select(detections, nav, gimbal, los_ned)
        self.rejected += rejected
        if rows.shape[0] == 0:
            return _NO_GAIN
        x, P = self.x[rows], self.P[rows]
        if self.P_xb is not None:
            x, P, P_xb, nis, M, reset = consider_rows_update(self.cfg, x, P, self.P_xb[rows], nav, los)
            if derive_range:
                range_from_geometry(x, P, P_xb, nav.p_ned_m, self.cfg.gps_bias_cov)
            self.x[rows], self.P[rows], self.P_xb[rows] = x, P, P_xb
            self.note_update(rows, nis, reset, nav.t_s)
            return UpdateGain(rows, M, reset)
        n_ok = rows.shape[0]
        R = measurement_covariance(los_range_m(nav.p_ned_m, los), los, euler_error_axes(nav.roll_rad, nav.pitch_rad,
                                                                                      nav.yaw_rad), self.cfg)
        reset = np.zeros(n_ok, dtype=bool)
        if self.cfg.maneuver_nis_gate is not None:
            P, _, reset, _ = inflate_maneuvers(self.cfg, x, P, None, nav.p_ned_m, los, R, None)
            self.maneuvers += int(np.count_nonzero(reset))
        if n_ok <= SMALL_BATCH:  # few rows: fewer numpy calls beat fewer flops
            h, H = measurement_model(x, los)
            self.x[rows], self.P[rows] = joseph_update(x, P, nav.p_ned_m, h, H, R)
        else:
            self.x[rows], self.P[rows] = geolocation_update(x, P, nav.p_ned_m, los, R)
        self.last_seen_s[rows] = nav.t_s
        return UpdateGain(rows, _NO_GAIN.M, reset)

    @property
    def applies_misses(self) -> bool:
        """Whether :meth:`miss_update` does anything (``cfg.negative_info_p_detect`` is set)."""
        return self._miss_camera is not None

    def miss_update(self, detections: Detections, nav: NavState, gimbal: GimbalState,
                    cross: Sequence[FloatArray] = (), derive_range: bool = True, range_m: float | None = None,
                    estimate: bool = True) -> int:
        """Negative information of a frame: every track it did not detect moves out of the footprint.

        Nothing without ``cfg.negative_info_p_detect`` or a usable gimbal.  Otherwise the
        tracks without a detection in ``detections`` (any of their ids, used or rejected) get
        :func:`uav_tracker.negative_info.miss_update` with the footprint of ``nav`` and
        ``gimbal`` (with the consider bias, their cross covariances too and the range entries
        from the geometry).  Call it after :meth:`update` on the same frame.  With the particle
        estimate it then steps it (:meth:`~uav_tracker.particles.ParticleEstimate.step`, the rows
        measured in the frame re-drawn from the EKF), usable gimbal or not.

        Args:
            detections, nav, gimbal: the frame's, as :meth:`update`.
            cross: more cross covariances of the tracks (n, 5, b) with other consider biases (a
                team's other aircraft's GPS biases), changed in place.  The miss maps the
                errors, whatever bias they are correlated with, so each goes through the same
                map as :attr:`P_xb` (stacked beside it along the bias axis, one call).
            derive_range: as :meth:`predict_to`'s (the range entries of the changed rows; False
                leaves them for the caller to derive, as a team's tracker does after the frame).
            range_m: the slant range of the camera whose frame it is (another aircraft's, in a
                team); None: the bank's own camera's.
            estimate: step the particle estimate with this frame (False: a team's tracker steps
                it once after all of a frame's cameras, :meth:`estimate_frame`'s step run by
                :func:`~uav_tracker.particles.step_estimates`).

        Returns:
            How many tracks changed (counted in :attr:`misses` too).
        """
        own = [] if self.P_xb is None else [self.P_xb]
        n = self.miss_update_on(self.x, self.P, own + list(cross), detections, nav, gimbal,
                                derive_range and self.P_xb is not None, range_m)
        if self._particles is not None and estimate:
            ekf = TrackArrays(self.t_s, self.ids, self.x, self.P, self.last_seen_s)
            self._particles.step(ekf, self.last_seen_s >= nav.t_s, self._missed(detections), nav, gimbal)
        return n

    @property
    def keeps_estimate(self) -> bool:
        """Whether the bank keeps a particle estimate (``cfg.particle_estimate_count``)."""
        return self._particles is not None

    def estimate_frame(self, redraw: NDArray[np.bool_], no_miss: NDArray[np.bool_],
                       frames: Sequence[tuple[Detections, NavState, GimbalState, float | None]]
                       ) -> EstimateFrame | None:
        """The particle estimate's step with several cameras' frames of the bank's time (a team's tracker), to run.

        :meth:`~uav_tracker.particles.ParticleEstimate.step_frames`'s arguments
        (:func:`~uav_tracker.particles.step_estimates` runs it, with other trackers' at once):
        the ``redraw`` rows re-drawn from the EKF, every particle moved to the bank's time, then
        each frame's misses (the rows without a detection in it, less the ``no_miss`` ones)
        inside its camera's footprint: the estimate's camera (FOV scaled) at the frame's camera
        range.  None without the particle estimate.  The step holds the bank's own state
        (:attr:`x`, :attr:`P`, :attr:`last_seen_s`, not copies), read when it runs: nothing may
        change the bank before :func:`~uav_tracker.particles.step_estimates` takes it.

        Args:
            redraw: the rows to draw again from the EKF (n,).
            no_miss: the rows no frame's miss weights (n,): those measured since the last step
                (late measurements included), and any the caller drew from an EKF that took the
                frames' misses.
            frames: per camera frame applied at the bank's time, its detections, navigation
                solution, measured gimbal angles and camera range (None: the bank's camera's).
        """
        pe = self._particles
        if pe is None:
            return None
        cams = [(self._missed(detections), nav, gimbal, _at_range(pe.camera, range_m))
                for detections, nav, gimbal, range_m in frames]
        return EstimateFrame(pe, TrackArrays(self.t_s, self.ids, self.x, self.P, self.last_seen_s), redraw, no_miss,
                             cams)

    def _missed(self, detections: Detections) -> NDArray[np.bool_]:
        """The rows without a detection in ``detections`` (n,): a rejected detection is no miss."""
        missed: NDArray[np.bool_] = ~(self.ids[:, None] == detections.ids[None, :]).any(axis=1)  # np.isin's, cheaper
        return missed

    def miss_update_on(self, x: FloatArray, P: FloatArray, biases: Sequence[FloatArray], detections: Detections,
                       nav: NavState, gimbal: GimbalState, derive_range: bool = False,
                       range_m: float | None = None) -> int:
        """:meth:`miss_update` on arrays laid out as this bank's (its ids, noise model and camera).

        A team's stacked step (:func:`uav_tracker.team_step.step_team`) applies a tracker's
        misses to its rows of the stack: the same calls, on the same shapes, as the bank's own.

        Args:
            x, P: the tracks' states (n, 5) and covariances (n, 5, 5), in the bank's row order;
                changed in place.
            biases: the tracks' cross covariances (n, 5, b) with every consider bias, changed in
                place (stacked side by side for one call).
            detections, nav, gimbal: as :meth:`miss_update`.
            derive_range: derive the changed rows' range entries, ``biases[0]`` the
                navigation solution's bias (:func:`~uav_tracker.consider.range_from_geometry`).
            range_m: as :meth:`miss_update`.

        Returns:
            How many tracks changed (counted in :attr:`misses` too).
        """
        cam = self._miss_camera
        if cam is None or not gimbal.usable or self.ids.shape[0] == 0:
            return 0
        cam = _at_range(cam, range_m)
        rows = np.flatnonzero(self._missed(detections))
        if rows.shape[0] == 0:
            return 0
        assert self.cfg.negative_info_p_detect is not None
        P_xb = (None if not biases else biases[0][rows] if len(biases) == 1
                else np.concatenate([B[rows] for B in biases], axis=2))
        x1, P1, P_xb, changed = miss_update(x[rows], P[rows], P_xb, nav, gimbal, cam,
                                            self.cfg.negative_info_p_detect, self._miss_samples)
        if P_xb is not None:
            if derive_range:
                range_from_geometry(x1, P1, P_xb[:, :, :3], nav.p_ned_m, self.cfg.gps_bias_cov)
            start = 0
            for B in biases:
                w = B.shape[2]
                B[rows] = P_xb[:, :, start:start + w]
                start += w
        x[rows], P[rows] = x1, P1
        n = int(np.count_nonzero(changed))
        self.misses += n
        return n

    def select(self, detections: Detections, nav: NavState, gimbal: GimbalState, los_ned: FloatArray | None = None
               ) -> tuple[NDArray[np.int64], FloatArray, int]:
        """The rows a measurement updates, their detections' lines of sight, and how many it rejects.

        Unusable: an unknown id, a non-finite pixel (NaN propagates into the line of sight), a
        line of sight at or above the horizon, or a target seen twice in one frame (the first is
        kept); nothing is usable without detections, a usable gimbal or tracks.  Changes nothing.

        Args:
            detections, nav, gimbal, los_ned: as :meth:`update_gain`.

        Returns:
            ``(rows, los, rejected)``: the rows (r,) in the order of their detections, their unit
            lines of sight in NED (r, 3), the number of detections rejected.
        """
        m = detections.ids.shape[0]
        if m == 0 or not gimbal.usable or self.ids.shape[0] == 0:
            return _NO_GAIN.rows, _NO_LOS, 0
        if los_ned is None:
            los_ned = los_inertial(detections.eps_px, self.focal_px, nav.roll_rad, nav.pitch_rad, nav.yaw_rad,
                                   gimbal.azimuth_rad, gimbal.elevation_rad)
        los = los_ned
        if m <= _FEW_DETECTIONS:
            return self._select_few(detections.ids, los)
        rows, ok = self._rows_of(detections.ids)
        ok &= los[:, 2] > 0.0
        if m > 1 and len(set(rows[ok].tolist())) < int(np.count_nonzero(ok)):
            good = np.flatnonzero(ok)  # among the usable detections, the first of each target
            _, first = np.unique(rows[good], return_index=True)
            ok[:] = False
            ok[good[first]] = True
        n_ok = int(np.count_nonzero(ok))
        if n_ok == 0:
            return _NO_GAIN.rows, _NO_LOS, m
        if n_ok < m:
            rows, los = rows[ok], los[ok]
        return rows, los, m - n_ok

    def _select_few(self, ids: NDArray[np.int64], los: FloatArray) -> tuple[NDArray[np.int64], FloatArray, int]:
        """:meth:`select` of a few detections with Python lists (numpy's per-call cost is what counts).

        The same tests one detection at a time, in order: a known id, a line of sight below the
        horizon (a NaN fails it), and the first usable detection of each target; the same rows,
        lines of sight and count.
        """
        row_of = self._row_of
        rows: list[int] = []
        kept: list[int] = []
        for k, (i, down) in enumerate(zip(ids.tolist(), los[:, 2].tolist())):
            r = row_of.get(i)
            if r is None or not down > 0.0 or r in rows:
                continue
            rows.append(r)
            kept.append(k)
        m = ids.shape[0]
        if not rows:
            return _NO_GAIN.rows, _NO_LOS, m
        return np.array(rows, dtype=np.int64), los if len(rows) == m else los[kept], m - len(rows)

    def note_update(self, rows: NDArray[np.int64], nis: FloatArray, reset: NDArray[np.bool_], t_s: float) -> None:
        """Count a consider update of ``rows`` done outside the bank (its NIS, maneuvers, time seen).

        :meth:`update_gain` calls it; so does a caller that updated the rows' arrays itself with
        :func:`consider_rows_update` (several aircraft's banks at once).
        """
        self.nis_sum += float(nis.sum())
        self.nis_count += int(rows.shape[0])
        self.maneuvers += int(np.count_nonzero(reset))
        self.last_seen_s[rows] = t_s
