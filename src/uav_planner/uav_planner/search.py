"""``holdall``'s search belief: where a target unseen since its last fix may be, batched over targets.

* :class:`ParticleBelief` (:mod:`uav_tracker.particles`, imported here): weighted samples per
  target moved as the scenario's targets move (any
  number of turns at the scenario's rate, reflection at the area's edges); usable frames without
  a detection lower the weight of the samples they covered (negative information).
* :class:`SearchBelief` (with :func:`turn_hypotheses`): the first release's mixture of the
  straight prediction and two lines of one-turn hypotheses (``search_particles=0``).

Both are used by :class:`uav_planner.holdall.DwellingManager` through ``anchor``, ``hypotheses``,
``posterior`` and ``record_miss``; their settings are :class:`uav_planner.holdall_config.HoldAllConfig`'s.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.states import TrackArrays
from uav_tracker.particles import ParticleBelief

if TYPE_CHECKING:
    from uav_planner.holdall_config import HoldAllConfig

FloatArray = NDArray[np.float64]


def turn_hypotheses(p0_ne_m: FloatArray, v0_ne_mps: FloatArray, unseen_s: FloatArray, turn_angle_rad: float,
                    step_s: float, turn_rate_per_s: float, n_times: int) -> tuple[FloatArray, FloatArray]:
    """Where targets last seen at ``p0`` moving at ``v0`` may be ``unseen_s`` later, batched.

    Hypothesis 0 goes straight on (the EKF's prediction).  Hypotheses ``1 + 2j`` and ``2 + 2j``
    turn left and right by ``turn_angle_rad`` at ``tau_j = j * step_s`` (``j < n_times``):
    ``p = p0 + v0 tau_j + R(+-angle) v0 (unseen - tau_j)``.  Prior weights follow a Poisson
    turn process of rate ``lambda``: ``exp(-lambda unseen)`` for straight, the rest split evenly
    over the turn times up to ``unseen`` (zero beyond), each side half.  One turn at most:
    targets turn every 20-40 s.  The hypotheses are not folded back at the area's edges, as
    the tracker's prediction is (docs/design-notes.md says why).

    Args:
        p0_ne_m, v0_ne_mps: anchors, shape (n, 2).
        unseen_s: time since each anchor, shape (n,).

    Returns:
        ``(points (n, 1 + 2 n_times, 2), prior weights (n, 1 + 2 n_times))``, rows summing to one.
    """
    u = np.asarray(unseen_s, dtype=float)
    tau = step_s * np.arange(n_times)
    n, M = u.shape[0], 1 + 2 * n_times
    c, s = math.cos(turn_angle_rad), math.sin(turn_angle_rad)
    rot_l = np.array([[c, -s], [s, c]])
    pts = np.empty((n, M, 2))
    pts[:, 0] = p0_ne_m + v0_ne_mps * u[:, None]
    base = p0_ne_m[:, None, :] + tau[None, :, None] * v0_ne_mps[:, None, :]  # (n, J, 2)
    rest = np.maximum(u[:, None] - tau[None, :], 0.0)[:, :, None]  # (n, J, 1)
    pts[:, 1::2] = base + rest * (v0_ne_mps @ rot_l.T)[:, None, :]
    pts[:, 2::2] = base + rest * (v0_ne_mps @ rot_l)[:, None, :]
    valid = tau[None, :] <= u[:, None]  # (n, J)
    w = np.zeros((n, M))
    w[:, 0] = np.exp(-turn_rate_per_s * u)
    k = np.maximum(valid.sum(axis=1), 1)
    share = np.where(valid, ((1.0 - w[:, 0]) / (2 * k))[:, None], 0.0)
    w[:, 1::2] = share
    w[:, 2::2] = share
    return pts, w / w.sum(axis=1, keepdims=True)


class SearchBelief:
    """The search state of every target, batched: anchors (last measured states) and miss evidence.

    ``log_miss[i, m]`` accumulates ``log(1 - p_d * f)`` for every usable frame in which a fraction
    ``f`` of hypothesis ``m`` of target ``i`` lay inside the FOV and the target was not detected
    (negative information).  A hypothesis keeps its index as the unseen time grows (its turn time
    is fixed relative to the anchor), so the evidence stays attached to it.
    """

    def __init__(self, ids: NDArray[np.int64], cfg: HoldAllConfig) -> None:
        self.ids = ids.copy()
        self.cfg = cfg
        n = ids.shape[0]
        self.n_times = int(math.floor(cfg.max_unseen_s / cfg.hypothesis_step_s)) + 1
        self.t0_s = np.zeros(n)
        self.p0_ne_m = np.zeros((n, 2))
        self.v0_ne_mps = np.zeros((n, 2))
        self.log_miss = np.zeros((n, 1 + 2 * self.n_times))
        self.anchored = np.zeros(n, dtype=bool)

    def anchor(self, rows: NDArray[np.bool_], tracks: TrackArrays, t_s: float) -> None:
        """Re-anchor ``rows`` at their current estimates (measured now, or seen for the first time)."""
        self.t0_s[rows] = t_s
        self.p0_ne_m[rows] = tracks.x[rows, :2]
        self.v0_ne_mps[rows] = tracks.x[rows, 2:4]
        self.log_miss[rows] = 0.0
        self.anchored |= rows

    def hypotheses(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        """Points (n, M, 2) and posterior weights (n, M) (prior x miss evidence), rows normalised.

        With ``extend_hypotheses`` the points keep moving after ``max_unseen_s`` (only the turn
        times stop there): a frozen hypothesis is a place the target has long left, and searching
        it only burns the hypothesis' mass (docs/design-notes.md: what it is worth).
        """
        unseen = t_s - self.t0_s
        if not self.cfg.extend_hypotheses:
            unseen = np.minimum(unseen, self.cfg.max_unseen_s)
        pts, self._prior = turn_hypotheses(self.p0_ne_m, self.v0_ne_mps, unseen, self.cfg.turn_angle_rad,
                                           self.cfg.hypothesis_step_s, self.cfg.turn_rate_per_s, self.n_times)
        return pts, self.posterior()

    def posterior(self) -> FloatArray:
        """The weights of the last :meth:`hypotheses` call's points under the current evidence."""
        w = self._prior * np.exp(self.log_miss)
        total = w.sum(axis=1, keepdims=True)
        self.mass = total[:, 0]  # prior mass left after the misses: search exhausted when ~0
        return np.where(total > 0.0, w / np.where(total > 0.0, total, 1.0), self._prior)

    def record_miss(self, rows: NDArray[np.bool_], inside_fraction: FloatArray) -> None:
        """Negative information for ``rows`` (not detected in a usable frame), fractions (n, M)."""
        self.log_miss[rows] += np.log1p(-self.cfg.p_detect * inside_fraction[rows])


__all__ = ["ParticleBelief", "SearchBelief", "turn_hypotheses"]
