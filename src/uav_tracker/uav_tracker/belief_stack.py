"""Particle beliefs stacked for one move of all their particles: :func:`stack_of`, for :func:`~uav_tracker.particles.step_estimates`.

The stacked beliefs hold views of the stack, kept for the next call while they hold them (the
same memory, so the same numbers: nothing copied each frame).

Pure numpy, no ROS.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # (particles imports this module)
    from uav_tracker.particles import ParticleBelief

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BeliefStack:
    """Beliefs' ``p``, ``v``, ``w`` and ``mass`` stacked (T, ...), and the views of them each belief was left holding."""

    beliefs: tuple[ParticleBelief, ...]
    arrays: tuple[FloatArray, FloatArray, FloatArray, FloatArray]
    views: tuple[tuple[FloatArray, FloatArray, FloatArray, FloatArray], ...]


def stack_of(beliefs: Sequence[ParticleBelief]) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The beliefs' ``p``, ``v``, ``w``, ``mass`` stacked, every belief then holding views of them.

    The last call's stack again when every belief still holds the views it left (the same
    memory, so the same numbers: nothing is copied); otherwise a new stack.
    """
    kept = beliefs[0].stack
    if kept is not None and kept.beliefs == tuple(beliefs) and all(
            b.p is vp and b.v is vv and b.w is vw and b.mass is vm
            for b, (vp, vv, vw, vm) in zip(beliefs, kept.views)):
        return kept.arrays
    # (a belief of an older stack left out of this one keeps holding views of that stack's arrays, and
    # its ``stack`` the whole of them: kept alive until it is stacked again or its arrays replaced)
    p, v, w, mass = (np.stack(a) for a in zip(*[(b.p, b.v, b.w, b.mass) for b in beliefs]))
    views = []
    for i, b in enumerate(beliefs):
        b.p, b.v, b.w, b.mass = p[i], v[i], w[i], mass[i]
        views.append((b.p, b.v, b.w, b.mass))
    stack = BeliefStack(tuple(beliefs), (p, v, w, mass), tuple(views))
    for b in beliefs:
        b.stack = stack
    return stack.arrays
