"""Weighted samples of the scenario's target motion, batched over targets: :class:`ParticleBelief`.

Each target's particles (position, velocity) are drawn from its track's estimate and move as the
scenario's targets move (Poisson or renewal turns of the scenario's angle, reflection at the area's
edges); frames without a detection lower the weight of the particles they covered.  Two users:
``holdall``'s search belief (:mod:`uav_planner.search`, the manager's) and the tracker's particle
estimate of long-unseen targets (:class:`ParticleEstimate`, kept by
:class:`uav_tracker.track_bank.TrackBank` with ``particle_estimate_count``; a team's trackers'
estimates are stepped together, :func:`step_estimates`).
The settings are any object with :class:`ParticleConfig`'s attributes
(:class:`uav_planner.holdall_config.HoldAllConfig`, or :class:`ParticleModel`).

Pure numpy, no ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry import linalg
from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.states import GimbalState, NavState, TrackArrays
from uav_tracker.belief_stack import BeliefStack, stack_of
from uav_tracker.negative_info import footprint_inside
from uav_tracker.particle_share import share_beliefs

FloatArray = NDArray[np.float64]
MomentsMemo = dict[int, tuple[FloatArray, FloatArray | None]]  # per belief (by id): its particles' mean, covariance
_JITTER = 1e-9 * np.eye(4)  # added to a covariance before its Cholesky factor
_JITTER.flags.writeable = False


class ParticleConfig(Protocol):
    """The settings :class:`ParticleBelief` reads (read-only attributes)."""

    @property
    def search_particles(self) -> int:
        """Particles per target."""

    @property
    def particle_seed(self) -> int:
        """The seed of the particles' random generator."""

    @property
    def turn_rate_per_s(self) -> float:
        """The targets' prior turn rate (1 / mean interval)."""

    @property
    def turn_angle_rad(self) -> float:
        """The turn angle (either sign)."""

    @property
    def turn_interval_spread_s(self) -> float:
        """Renewal turns, intervals uniform on the mean +- this; 0: Poisson turns."""

    @property
    def p_detect(self) -> float:
        """The detection probability of a particle inside a usable frame's footprint."""

    @property
    def reseed_mass(self) -> float:
        """Redraw a search whose mass fell below this; 0: never."""

    @property
    def particle_roughen_m(self) -> float:
        """Position jitter after a resampling, m; 0: none."""


@dataclass(frozen=True)
class ParticleModel:
    """A plain :class:`ParticleConfig` (the tracker's particle estimate builds one from its options).

    Attributes: as :class:`ParticleConfig`'s.
    """

    search_particles: int
    particle_seed: int
    turn_rate_per_s: float
    turn_angle_rad: float
    p_detect: float
    turn_interval_spread_s: float = 0.0
    reseed_mass: float = 0.0
    particle_roughen_m: float = 0.0


class ParticleBelief:
    """The search state of every target as weighted samples of the scenario's target motion, batched.

    Each target carries ``K`` particles (position, velocity), drawn from its track's estimate and
    covariance when it is measured and moved, between measurements, as the scenario says targets
    move: straight lines, turns of +-``turn_angle`` (random sign) at the events of a Poisson
    process of rate ``turn_rate``, and reflection of the outward velocity component at the edges
    of the operating area.  Any number of turns and reflections is represented (the
    :class:`SearchBelief` of turn hypotheses holds one turn and no edges).  A usable frame in which
    a particle lay inside the FOV without a detection multiplies its weight by ``1 - p_d``
    (negative information); ``mass`` is the prior probability the misses left.  Resampled
    (systematic, per target) when the effective sample size falls under a quarter of ``K``.
    Options of the configuration, all off by default: turns at renewal times instead of the
    Poisson rate (``turn_interval_spread_s``, :meth:`_move_renewal`), a position jitter after a
    resampling (``particle_roughen_m``), and a redraw of a used-up search (:meth:`reseed`).
    The interface is :class:`SearchBelief`'s: the manager treats particles as hypotheses.
    The random draws come from a generator seeded by ``cfg.particle_seed``, so a run repeats.
    """

    def __init__(self, ids: NDArray[np.int64], cfg: ParticleConfig, area_half_width_m: float | None) -> None:
        self.ids = ids.copy()
        self.cfg = cfg
        n, K = ids.shape[0], cfg.search_particles
        self.area = area_half_width_m
        self.rng = np.random.default_rng(cfg.particle_seed)
        self.t_s = -math.inf
        self.p = np.zeros((n, K, 2))
        self.v = np.zeros((n, K, 2))
        self.w = np.full((n, K), 1.0 / K)
        self.mass = np.ones(n)
        self.anchored = np.zeros(n, dtype=bool)
        self.next_turn_s: FloatArray | None = None  # renewal turns: each particle's next turn time
        self.stack: BeliefStack | None = None  # the stack step_estimates last left this belief views of
        self.holders = 1  # the particle estimates holding it (step_estimates shares it: uav_tracker.particle_share)

    def _intervals(self, shape: tuple[int, ...]) -> FloatArray:
        """Renewal turn intervals, uniform on the mean interval +- ``cfg.turn_interval_spread_s``."""
        mean, half = 1.0 / self.cfg.turn_rate_per_s, self.cfg.turn_interval_spread_s
        out: FloatArray = self.rng.uniform(mean - half, mean + half, size=shape)
        return out

    def anchor(self, rows: NDArray[np.bool_], tracks: TrackArrays, t_s: float) -> None:
        """Draw ``rows``' particles from their tracks' position/velocity estimate and covariance.

        The belief's clock is first advanced to ``t_s`` (every other target's particles moved
        there, as :meth:`hypotheses` would), so that the redrawn particles, which are at
        ``t_s``, are not moved once more by the next :meth:`hypotheses` call of the same frame.
        """
        every = bool(rows.all())
        if math.isfinite(self.t_s):
            if every and t_s - self.t_s > 0.0:  # every particle is redrawn: only the move's draws matter
                self._move(t_s - self.t_s, draws_only=True)
            else:
                self.hypotheses(t_s)
        self._draw(rows, tracks, t_s)

    def _draw(self, rows: NDArray[np.bool_], tracks: TrackArrays, t_s: float) -> None:
        """:meth:`anchor`'s draw of ``rows``' particles from their tracks, the belief moved to ``t_s``
        (or about to be redrawn whole: then unmoved or moved, the same)."""
        # the rows redrawn: a run of neighbouring rows (all of them, or one) by a slice (views, not
        # fancy-indexed copies: the same numbers)
        flat = rows.nonzero()[0]
        r = int(flat.size)
        idx: slice | NDArray[np.intp] = flat
        if r and int(flat[-1]) - int(flat[0]) == r - 1:
            idx = slice(int(flat[0]), int(flat[0]) + r)
        if r:
            K = self.p.shape[1]
            P = tracks.P[idx, :4, :4]
            S = P + P.transpose(0, 2, 1)  # 0.5 (P + P^T) + jitter, in place
            S *= 0.5
            S += _JITTER
            L = linalg.cholesky(S)
            z = self.rng.standard_normal((r, K, 4))
            x = _factor_times(L, z)
            x += tracks.x[idx, None, :4]  # the mean plus the draws (the same sums)
            self.p[idx], self.v[idx] = x[..., :2], x[..., 2:4]
            self.w[idx] = 1.0 / K
            self.mass[idx] = 1.0
        self.anchored |= rows
        self.t_s = t_s

    def hypotheses(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        """Particles moved to ``t_s`` (n, K, 2) and their normalised weights (n, K)."""
        dt = t_s - self.t_s
        if dt > 0.0:
            self._move(dt)
        self.t_s = t_s
        return self.p, self.w

    def _move(self, dt: float, draws_only: bool = False) -> None:
        """Move every particle on by ``dt``; ``draws_only``: take the move's random draws alone (the
        generator then stands where the move leaves it), for particles about to be redrawn."""
        if self.cfg.turn_interval_spread_s > 0.0:
            self._move_renewal(dt, draws_only)
            return
        turn, ang = self._turn_draws(dt)
        if not draws_only:
            _move_on(self.p, self.v, dt, turn, ang, self.area)

    def _turn_draws(self, dt: float) -> tuple[NDArray[np.bool_], FloatArray]:
        """The Poisson move's random draws over ``dt``: which particles turn (n, K), and their angles in its order."""
        cfg = self.cfg
        turn = self.rng.random(self.w.shape) < 1.0 - math.exp(-cfg.turn_rate_per_s * dt)
        turns = int(np.count_nonzero(turn))
        if not turns:
            return turn, _NO_ANGLES
        ang: FloatArray = np.where(self.rng.random(turns) < 0.5, -1.0, 1.0) * cfg.turn_angle_rad
        return turn, ang

    def _move_renewal(self, dt: float, draws_only: bool) -> None:
        """:meth:`_move` with turns at each particle's own renewal times (``turn_interval_spread_s``).

        The scenario's targets turn after intervals drawn uniformly around the mean (not at a
        Poisson rate): no target turns twice within the shortest interval, and none before it
        from the run's start.  Each particle carries its next turn time (the first drawn one
        interval after the belief's first frame, taken as the start of every target's clock)
        through re-draws and resampling; when the move passes it the particle turns (random
        sign) and draws its next interval, at most one turn per particle and move (a move is
        a frame, far shorter than the shortest interval).  A belief built anew (the manager
        rebuilds it when the track ids change) starts every clock again: an approximation of
        the targets' own phases.  The move itself is the Poisson move's (:func:`_move_on`).
        """
        t1 = self.t_s + dt
        if self.next_turn_s is None:
            self.next_turn_s = self.t_s + self._intervals(self.w.shape)  # the belief's first frame: every clock's start
        turn = self.next_turn_s <= t1 + 1e-9
        k = int(np.count_nonzero(turn))
        ang: FloatArray = _NO_ANGLES
        if k:
            self.next_turn_s[turn] += self._intervals((k,))
            ang = np.where(self.rng.random(k) < 0.5, -1.0, 1.0) * self.cfg.turn_angle_rad
        if not draws_only:
            _move_on(self.p, self.v, dt, turn, ang, self.area)

    def posterior(self) -> FloatArray:
        """The current normalised weights (n, K)."""
        return self.w

    def record_miss(self, rows: NDArray[np.bool_], inside_fraction: FloatArray) -> None:
        """Negative information for ``rows`` (not detected in a usable frame), fractions (n, K)."""
        w = _weigh_misses(self.w, self.mass, rows, inside_fraction[rows], self.cfg.p_detect)
        self._resample(np.flatnonzero(rows)[_sparse(w)])

    def reseed(self, tracks: TrackArrays) -> NDArray[np.bool_]:
        """Redraw the particles of targets whose search is used up from their tracks' estimates.

        With ``cfg.reseed_mass > 0``: a target whose ``mass`` (the prior probability its misses
        left) fell below it is not where its particles are; they are drawn again from its
        track's current estimate and covariance (the tracker's prediction, whose covariance has
        grown with the time unseen), and its mass is set back to one (a new search).  Off
        (``0``): nothing changes.

        Returns:
            The rows redrawn (n,).
        """
        low = self.anchored & (self.mass < self.cfg.reseed_mass)
        if low.any():
            self.anchor(low, tracks, self.t_s)
        return low

    def _resample(self, low: NDArray[np.int64]) -> None:
        """Resample (systematic) the rows ``low``: those whose weights :func:`_sparse` found sparse."""
        K = self.w.shape[1]
        if low.size == 0:
            return
        c = np.cumsum(self.w[low], axis=1)
        c[:, -1] = 1.0
        u = (self.rng.random((low.size, 1)) + np.arange(K)[None, :]) / K
        # one searchsorted over rows offset by their index (every row's cumsum ends at 1)
        off = np.arange(low.size)[:, None]
        pick = np.searchsorted((c + off).ravel(), (u + off).ravel()).reshape(low.size, K) - off * K
        pick = np.clip(pick, 0, K - 1)
        rows = low[:, None]
        self.p[low], self.v[low] = self.p[rows, pick], self.v[rows, pick]
        if self.next_turn_s is not None:
            self.next_turn_s[low] = self.next_turn_s[rows, pick]
        self.w[low] = 1.0 / K
        if self.cfg.particle_roughen_m > 0.0:  # regularisation: copies of one particle spread apart
            self.p[low] += self.cfg.particle_roughen_m * self.rng.standard_normal(self.p[low].shape)


def _factor_times(L: FloatArray, z: FloatArray) -> FloatArray:
    """``np.einsum("rij,rkj->rki", L, z)``: each row's draws (r, K, 4) times its factor (r, 4, 4), row by row.

    The same sums (einsum adds each row's terms in the same order whatever the rows beside it),
    where einsum over several rows takes a slower loop than over one (two rows of 300 draws:
    49 -> 23 us).
    """
    if L.shape[0] == 1:
        one: FloatArray = np.einsum("rij,rkj->rki", L, z)
        return one
    out = np.empty(z.shape)
    for q in range(L.shape[0]):
        np.einsum("rij,rkj->rki", L[q:q + 1], z[q:q + 1], out=out[q:q + 1])
    return out


def _sparse(w: FloatArray) -> NDArray[np.bool_]:
    """Which rows of weights (r, K) have an effective sample size under a quarter of ``K`` (to resample)."""
    out: NDArray[np.bool_] = 1.0 / (w**2).sum(axis=1) < 0.25 * w.shape[1]
    return out


_NO_ANGLES = np.zeros(0)
_NO_ANGLES.flags.writeable = False


def _move_on(p: FloatArray, v: FloatArray, dt: float, turn: NDArray[np.bool_], ang: FloatArray,
             area: float | None) -> None:
    """Particles (..., 2) moved on by ``dt`` in place: straight, then turned, then reflected at the area's edges.

    Args:
        p, v: positions and velocities (..., 2), changed in place (``v`` C-contiguous).
        dt: the time step, s.
        turn: the particles that turn (...), and ``ang`` their angles (rad) in its order.
        area: the area's half width (None: no edges).
    """
    p += dt * v
    if ang.shape[0]:
        _rotate(v, turn, ang)
    _reflect_at(p, v, area)


def _rotate(v: FloatArray, turn: NDArray[np.bool_], ang: FloatArray) -> None:
    """Rotate the velocities ``v`` (..., 2, C-contiguous, changed in place) of the particles ``turn`` by ``ang``.

    Raises:
        ValueError: ``v`` is not C-contiguous (its flat view would be a copy, the rotation lost).
            The beliefs' velocities are C-contiguous (their own arrays, or rows of a stack); the
            belief's rotation before the stack (``_turn``) copied such an array and rebound it.
    """
    if not v.flags.c_contiguous:  # the flat view below would be a copy
        raise ValueError("the velocities must be C-contiguous")
    c, s = np.cos(ang), np.sin(ang)
    idx = np.flatnonzero(turn)  # the mask's particles in its order, found once
    flat = v.reshape(-1, 2)  # a view
    vn, ve = flat[idx, 0], flat[idx, 1]
    flat[idx, 0] = c * vn - s * ve
    flat[idx, 1] = s * vn + c * ve


def _reflect_at(p: FloatArray, v: FloatArray, area: float | None) -> None:
    """Reflect the outward velocity component (``v`` changed in place) of the particles at ``p`` at the area's edges."""
    if area is not None:
        outward = np.abs(p) >= area
        if outward.any():  # few particles are at an edge: the products only then
            outward &= p * v > 0.0
            np.negative(v, out=v, where=outward)


def _weigh_misses(w: FloatArray, mass: FloatArray, rows: NDArray[np.bool_],
                  inside: FloatArray | NDArray[np.bool_], p_detect: float) -> FloatArray:
    """Multiply the weights of ``rows`` by their particles' miss likelihood and normalise them, in place.

    Args:
        w: the weights (..., K), normalised per row; changed in place.
        mass: the rows' prior probability the misses left (...), changed in place.
        rows: the rows missed (...).
        inside: their particles' fraction inside the footprint (r, K), ``rows``' order (or
            whether each is inside).
        p_detect: the detection probability inside.

    Returns:
        The rows' new weights (r, K) (a row whose every particle was ruled out keeps its old ones).
    """
    lik = 1.0 - p_detect * inside
    before = w[rows]
    wr = before * lik
    total = wr.sum(axis=1)
    mass[rows] *= total
    ok = total > 0.0
    out: FloatArray
    if ok.all():  # (the where's below would pick these numbers)
        out = wr / total[:, None]
    else:
        out = np.where(ok[:, None], wr / np.where(ok, total, 1.0)[:, None], before)
    w[rows] = out
    return out


#: Added to the particles' covariance before it is published (keeps it positive definite when
#: resampled copies of one particle coincide).
_ESTIMATE_JITTER = 1e-6 * np.eye(4)
_ESTIMATE_JITTER.flags.writeable = False


class ParticleEstimate:
    """The tracker's particle estimate of every track, batched: a :class:`ParticleBelief` it steps each frame.

    :meth:`step` re-draws the particles of the tracks measured in the frame (and of those never
    drawn) from the EKF's position/velocity estimate and covariance, moves every other one to the
    frame's time by the belief's turn model and, when the gimbal is usable, weights the unseen
    tracks' particles down inside the frame's measured footprint
    (:func:`uav_tracker.negative_info.footprint_inside`, the camera given already FOV-scaled),
    resampling as the belief does.  :meth:`publish` takes the weighted particles' position/velocity
    mean (and covariance: symmetric, plus a small jitter) when a track needs them.

    Args:
        ids: the tracks' ids (n,), the bank's row order.
        model: the particles' settings.
        area_half_width_m: the square the targets stay in (reflection at its edges), or None.
        camera: the camera whose footprint the misses rule out (FOV scaled by the caller).
    """

    def __init__(self, ids: NDArray[np.int64], model: ParticleConfig, area_half_width_m: float | None,
                 camera: CameraModel) -> None:
        self.belief = ParticleBelief(ids, model, area_half_width_m)
        self.camera = camera
        self.t_s = -math.inf  # the time of the last step (nothing stepped yet)

    def step(self, tracks: TrackArrays, seen: NDArray[np.bool_], missed: NDArray[np.bool_], nav: NavState,
             gimbal: GimbalState) -> None:
        """One frame of one camera: anchor ``seen`` rows (and undrawn ones) on ``tracks``, move, weight the misses.

        Args:
            tracks: the EKF's tracks at the frame's time ``tracks.t_s`` (only ``x`` and ``P`` read).
            seen: the rows measured in the frame (n,).
            missed: the rows the frame has no detection of (n,): a row detected but not measured
                (its detection rejected) is neither re-drawn nor weighted down, only moved.
            nav, gimbal: the frame's navigation solution and measured gimbal angles.
        """
        self.step_frames(tracks, seen, seen, [(missed, nav, gimbal, self.camera)])

    def step_frames(self, tracks: TrackArrays, redraw: NDArray[np.bool_], no_miss: NDArray[np.bool_],
                    frames: Sequence[tuple[NDArray[np.bool_], NavState, GimbalState, CameraModel]]) -> None:
        """:meth:`step` with the misses of several cameras' frames of the same time (a team's tracker).

        The ``redraw`` rows (and undrawn ones) are re-drawn from ``tracks`` and every particle
        moved once; then each usable frame in turn weights the rows it missed (less the
        ``no_miss`` ones) down inside its own footprint (its aircraft's navigation solution,
        gimbal and camera), resampling as the belief does.

        Args:
            tracks: as :meth:`step`.
            redraw: the rows to draw again from ``tracks`` (n,): :meth:`step`'s ``seen``; a team's
                tracker's, the rows that left view (see :mod:`uav_tracker.fusion`).
            no_miss: the rows no frame's miss weights (n,): those measured (by any of the frames,
                or a late measurement applied since the last step), and a team's tracker's rows
                drawn from an EKF that already took the frames' misses.
            frames: per camera frame, the rows it has no detection of, its navigation solution,
                measured gimbal angles and camera (FOV scaled as :attr:`camera`; its own range).
        """
        step_estimates([EstimateFrame(self, tracks, redraw, no_miss, frames)])

    def publish(self, x: FloatArray, P: FloatArray, rows: NDArray[np.bool_], covariance: bool,
                memo: MomentsMemo | None = None) -> None:
        """Put the particle estimate of ``rows`` into tracks' ``x`` (n, 5) and ``P`` (n, 5, 5), in place.

        ``x[:, :4]`` of those rows becomes the weighted particles' mean; with ``covariance``,
        ``P[:, :4, :4]`` becomes their covariance and the cross terms between it and the range
        entry zero (so P stays positive definite), otherwise P is left as it is.  The range entry
        is kept.  The moments are taken here, from the belief as the last :meth:`step` left it
        (every track's, in one batch), and only when some track takes them.

        Args:
            x, P: the tracks' states and covariances to publish, changed in place.
            rows: the tracks that take the particle estimate (n,).
            covariance: also put the particles' covariance in.
            memo: every belief's moments taken so far (by ``id``), filled here: estimates that share
                a belief (:mod:`uav_tracker.particle_share`) take them once.  Only for calls between
                which no belief changes (the caller's).
        """
        if rows.any():
            b = self.belief
            mean, C = (None, None) if memo is None else memo.get(id(b), (None, None))
            if mean is None or (covariance and C is None):
                mean, C = self._moments(covariance)
                if memo is not None:
                    memo[id(b)] = (mean, C)
            x[rows, :4] = mean[rows]
            if not covariance:
                return
            assert C is not None
            P[rows, :4, :4] = C[rows]
            P[rows, :4, 4] = 0.0
            P[rows, 4, :4] = 0.0

    def _moments(self, covariance: bool) -> tuple[FloatArray, FloatArray | None]:
        """The weighted particles' mean (n, 4) of every track and, with ``covariance``, their
        covariance (symmetric, plus the jitter) (n, 4, 4)."""
        b = self.belief
        X = np.empty(b.p.shape[:2] + (4,))  # (n, K, 4): [p, v], column by column (long loops, not one per particle)
        for j in range(2):
            X[..., j], X[..., 2 + j] = b.p[..., j], b.v[..., j]
        mean: FloatArray = np.einsum("nk,nkd->nd", b.w, X)
        if not covariance:
            return mean, None
        d = X - mean[:, None, :]
        C = np.einsum("nk,nki,nkj->nij", b.w, d, d)
        return mean, 0.5 * (C + C.transpose(0, 2, 1)) + _ESTIMATE_JITTER


@dataclass(frozen=True)
class EstimateFrame:
    """One :meth:`ParticleEstimate.step_frames` call, its arguments held for :func:`step_estimates`.

    The arrays are held, not copied: ``tracks`` may be a bank's own state
    (:meth:`~uav_tracker.track_bank.TrackBank.estimate_frame`'s), read only when
    :func:`step_estimates` runs, so whatever holds them must not change before it does.
    """

    estimate: ParticleEstimate
    tracks: TrackArrays
    redraw: NDArray[np.bool_]
    no_miss: NDArray[np.bool_]
    frames: Sequence[tuple[NDArray[np.bool_], NavState, GimbalState, CameraModel]]


def step_estimates(steps: Sequence[EstimateFrame]) -> None:
    """Every :meth:`ParticleEstimate.step_frames` of ``steps`` (distinct estimates), their misses weighed together.

    The same numbers as ``[s.estimate.step_frames(s.tracks, s.redraw, s.no_miss, s.frames) for s in
    steps]``: the estimates of the same shape, detection probability, area, turn model (Poisson
    or renewal) and times (the step's and the belief's last) are stacked (their beliefs' arrays
    become views of the stack, kept for the next call while they hold them: :func:`~uav_tracker.belief_stack.stack_of`),
    moved in one move of all their particles (:func:`_move_on`: with Poisson turns, each belief's own turn
    draws; renewal turns, each belief's own move), each re-drawn by its own belief (its own random
    draws, after the move's, as :meth:`ParticleBelief.anchor` takes them; a belief redrawn whole
    is moved first, to no effect), and their frames taken in rounds, the r-th frame of each
    estimate in round r (so each estimate weighs its frames in its own order); the estimates whose
    r-th frame is the same camera frame (navigation solution, gimbal state and camera) test their
    particles against its footprint in one :func:`~uav_tracker.negative_info.footprint_inside` and
    weigh them in one :func:`_weigh_misses` (every row's numbers its own: elementwise, or reduced
    over its own particles), each then resampled by its own belief.  Estimates whose steps read
    the same inputs from the same state (a team's trackers over a perfect link) share one belief,
    stepped once (:func:`uav_tracker.particle_share.share_beliefs`).
    """
    assert len({id(s.estimate) for s in steps}) == len(steps), "an estimate stepped twice in one call"
    run, shared = share_beliefs(steps)
    stacks: dict[tuple[object, ...], list[EstimateFrame]] = {}
    for s in run:
        b = s.estimate.belief
        same = (b.w.shape, b.cfg.p_detect, s.tracks.t_s, b.t_s, b.area, b.cfg.turn_interval_spread_s <= 0.0)
        stacks.setdefault(same, []).append(s)
    for group in stacks.values():
        beliefs = [s.estimate.belief for s in group]
        b0, t_s = beliefs[0], group[0].tracks.t_s
        shape, p_detect, t0_s = b0.w.shape, b0.cfg.p_detect, b0.t_s
        moved = False
        if len(group) == 1:  # views of its own arrays, nothing copied
            b = beliefs[0]
            p, w, mass = b.p[None], b.w[None], b.mass[None]
        else:
            p, v, w, mass = stack_of(beliefs)
            dt = t_s - t0_s
            if b0.cfg.turn_interval_spread_s <= 0.0 and math.isfinite(t0_s) and dt > 0.0:  # one move of all
                draws = [b._turn_draws(dt) for b in beliefs]  # each belief's own
                _move_on(p, v, dt, np.stack([d[0] for d in draws]), np.concatenate([d[1] for d in draws]), b0.area)
                moved = True
        for s, b in zip(group, beliefs):
            if moved:
                b._draw(s.redraw | ~b.anchored, s.tracks, t_s)
            else:
                b.anchor(s.redraw | ~b.anchored, s.tracks, t_s)
        for r in range(max(len(s.frames) for s in group)):
            # per camera frame: its footprint's arguments, and its members (position in the group, rows missed)
            by_frame: dict[tuple[int, int, CameraModel],
                           tuple[tuple[NavState, GimbalState, CameraModel], list[tuple[int, NDArray[np.bool_]]]]] = {}
            for i, s in enumerate(group):
                if r >= len(s.frames):
                    continue
                missed, nav, gimbal, camera = s.frames[r]
                unseen = missed & ~s.no_miss
                if gimbal.usable and unseen.any():
                    key = (id(nav), id(gimbal), camera)
                    by_frame.setdefault(key, ((nav, gimbal, camera), []))[1].append((i, unseen))
            for cam, members in by_frame.values():
                rows: NDArray[np.bool_] = np.zeros((len(group), shape[0]), dtype=np.bool_)
                for i, unseen in members:
                    rows[i] = unseen
                inside = footprint_inside(p[rows], *cam)
                sparse = _sparse(_weigh_misses(w, mass, rows, inside, p_detect))
                if not sparse.any():
                    continue
                start = 0
                for i, unseen in members:  # each belief resamples its own (its own draws)
                    idx = np.flatnonzero(unseen)
                    beliefs[i]._resample(idx[sparse[start:start + idx.shape[0]]])
                    start += idx.shape[0]
        for s in group:
            s.estimate.t_s = t_s
    for s in shared:
        s.estimate.t_s = s.tracks.t_s
