"""The particle estimate's frame step as it was before a team's estimates were stacked: the reference
the stacked path (:func:`uav_tracker.particles.step_estimates`) is compared with to the bit.

``ParticleEstimate.step_frames`` of b31204b, written out on a belief's state with the expressions
that commit had (its anchor, move, turn, reflection and miss weighing), so that a change shared
by the stacked path and the one-estimate path (``step_frames`` runs ``step_estimates`` of one)
fails the comparison.  Only the renewal intervals' draw (``_intervals``), the Cholesky factor
(and its ``_JITTER``), the footprint test (``footprint_inside``) and the systematic resampling
(``_resample``, whose body is that commit's less the effective sample size, below) are taken from
the code: a change in those is not caught here.

Not a test module (no ``test_`` prefix); test files import it by name (``test/`` is on the path).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry import linalg
from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.states import GimbalState, NavState, TrackArrays
from uav_tracker.negative_info import footprint_inside
from uav_tracker.particles import _JITTER, ParticleBelief, ParticleEstimate


def step_frames_as_before(e: ParticleEstimate, tracks: TrackArrays, redraw: NDArray[np.bool_],
                          no_miss: NDArray[np.bool_],
                          frames: Sequence[tuple[NDArray[np.bool_], NavState, GimbalState, CameraModel]]) -> None:
    """``e.step_frames(tracks, redraw, no_miss, frames)`` as b31204b stepped it."""
    b, t_s = e.belief, tracks.t_s
    _anchor(b, redraw | ~b.anchored, tracks, t_s)
    p = _hypotheses(b, t_s)
    for missed, nav, gimbal, camera in frames:
        unseen = missed & ~no_miss
        if gimbal.usable and unseen.any():
            inside = np.zeros(p.shape[:2])
            inside[unseen] = footprint_inside(p[unseen], nav, gimbal, camera)
            _record_miss(b, unseen, inside)
    e.t_s = t_s


def _anchor(b: ParticleBelief, rows: NDArray[np.bool_], tracks: TrackArrays, t_s: float) -> None:
    every = bool(rows.all())
    if math.isfinite(b.t_s):
        if every and t_s - b.t_s > 0.0:
            _move(b, t_s - b.t_s, draws_only=True)
        else:
            _hypotheses(b, t_s)
    flat = np.flatnonzero(rows)
    idx: slice | NDArray[np.int64] = slice(None) if every else flat
    r = int(flat.size)
    if r:
        K = b.p.shape[1]
        P = tracks.P[idx, :4, :4]
        L = linalg.cholesky(0.5 * (P + P.transpose(0, 2, 1)) + _JITTER)
        z = b.rng.standard_normal((r, K, 4))
        x = tracks.x[idx, None, :4] + np.einsum("rij,rkj->rki", L, z)
        b.p[idx], b.v[idx] = x[..., :2], x[..., 2:4]
        b.w[idx] = 1.0 / K
        b.mass[idx] = 1.0
    b.anchored |= rows
    b.t_s = t_s


def _hypotheses(b: ParticleBelief, t_s: float) -> np.ndarray:
    dt = t_s - b.t_s
    if dt > 0.0:
        _move(b, dt)
    b.t_s = t_s
    return b.p


def _move(b: ParticleBelief, dt: float, draws_only: bool = False) -> None:
    cfg = b.cfg
    if cfg.turn_interval_spread_s > 0.0:
        _move_renewal(b, dt, draws_only)
        return
    if not draws_only:
        b.p += dt * b.v
    turn = b.rng.random(b.w.shape) < 1.0 - math.exp(-cfg.turn_rate_per_s * dt)
    turns = int(np.count_nonzero(turn))
    if draws_only:
        if turns:
            b.rng.random(turns)
        return
    if turns:
        _turn(b, turn, np.where(b.rng.random(turns) < 0.5, -1.0, 1.0) * cfg.turn_angle_rad)
    _reflect(b)


def _move_renewal(b: ParticleBelief, dt: float, draws_only: bool) -> None:
    t1 = b.t_s + dt
    if b.next_turn_s is None:
        b.next_turn_s = b.t_s + b._intervals(b.w.shape)
    if not draws_only:
        b.p += dt * b.v
    turn = b.next_turn_s <= t1 + 1e-9
    if turn.any():
        k = int(turn.sum())
        b.next_turn_s[turn] += b._intervals((k,))
        ang = np.where(b.rng.random(k) < 0.5, -1.0, 1.0) * b.cfg.turn_angle_rad
        if not draws_only:
            _turn(b, turn, ang)
    if not draws_only:
        _reflect(b)


def _turn(b: ParticleBelief, turn: NDArray[np.bool_], ang: np.ndarray) -> None:
    c, s = np.cos(ang), np.sin(ang)
    idx = np.flatnonzero(turn)
    v = b.v.reshape(-1, 2)
    assert np.shares_memory(v, b.v)  # (b31204b rebound b.v to this view: the same numbers in place)
    vn, ve = v[idx, 0], v[idx, 1]
    v[idx, 0] = c * vn - s * ve
    v[idx, 1] = s * vn + c * ve


def _reflect(b: ParticleBelief) -> None:
    if b.area is not None:
        outward = np.abs(b.p) >= b.area
        if outward.any():
            outward &= b.p * b.v > 0.0
            np.negative(b.v, out=b.v, where=outward)


def _record_miss(b: ParticleBelief, rows: NDArray[np.bool_], inside_fraction: np.ndarray) -> None:
    lik = 1.0 - b.cfg.p_detect * inside_fraction[rows]
    w = b.w[rows] * lik
    total = w.sum(axis=1)
    b.mass[rows] *= total
    ok = total > 0.0
    b.w[rows] = np.where(ok[:, None], w / np.where(ok, total, 1.0)[:, None], b.w[rows])
    idx = np.flatnonzero(rows)
    ess = 1.0 / (b.w[idx] ** 2).sum(axis=1)
    b._resample(idx[ess < 0.25 * b.w.shape[1]])
