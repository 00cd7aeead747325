"""Particle estimates that step alike share one belief: :func:`share_beliefs`, for :func:`~uav_tracker.particles.step_estimates`.

A team's trackers over a perfect link hold the same position/velocity estimates (the range
entries, anchored on each own aircraft, are never read by the particles), apply the same camera
frames in the same order and seed their estimates' generators alike, so every tracker's particle
estimate takes the same steps from the same state: the same numbers, three times.  Estimates
whose steps read the same inputs (:func:`same_inputs`, checked every step) and whose beliefs
hold the same state (:func:`same_state`, checked once, when they are first shared) then hold one
:class:`~uav_tracker.particles.ParticleBelief`, stepped once.  A belief stays shared only while
every estimate holding it steps with the same inputs in the same call: one that steps apart or
with other inputs (a lossy link, a late measurement, a tracker stepped alone) first takes its own
copy (:func:`own_copy`: arrays and generator state), so every estimate's numbers are always those
it would have stepped alone.  Nothing but :func:`~uav_tracker.particles.step_estimates` may change
a belief that ``holders`` says is shared.

Pure numpy, no ROS.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # (particles imports this module)
    from uav_tracker.particles import EstimateFrame, ParticleBelief


def same_bits(a: NDArray[np.generic], b: NDArray[np.generic]) -> bool:
    """Whether two arrays are equal to the bit (dtype, shape and bytes: -0.0 is not 0.0, a NaN equals itself)."""
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def same_state(a: ParticleBelief, b: ParticleBelief) -> bool:
    """Whether two beliefs hold the same state: every array to the bit; the settings, area, clock and
    generator state equal. The same steps then give both the same numbers."""
    if a.next_turn_s is None or b.next_turn_s is None:
        turns = a.next_turn_s is None and b.next_turn_s is None
    else:
        turns = same_bits(a.next_turn_s, b.next_turn_s)
    return (turns and a.cfg == b.cfg and a.area == b.area and a.t_s == b.t_s
            and all(same_bits(x, y) for x, y in ((a.ids, b.ids), (a.p, b.p), (a.v, b.v), (a.w, b.w),
                                                  (a.mass, b.mass), (a.anchored, b.anchored)))
            and a.rng.bit_generator.state == b.rng.bit_generator.state)


def same_inputs(a: EstimateFrame, b: EstimateFrame) -> bool:
    """Whether two steps read the same: the tracks' time (equal) and position/velocity block (to the
    bit: the only part of the tracks a step reads), the rows to redraw and to spare (to the bit), and
    the frames (their rows missed to the bit, the same navigation solution and gimbal state objects,
    equal cameras)."""
    ta, tb = a.tracks, b.tracks
    return (ta.t_s == tb.t_s and same_bits(a.redraw, b.redraw) and same_bits(a.no_miss, b.no_miss)
            and len(a.frames) == len(b.frames)
            and all(same_bits(m, m2) and nav is nav2 and gimbal is gimbal2 and camera == camera2
                    for (m, nav, gimbal, camera), (m2, nav2, gimbal2, camera2) in zip(a.frames, b.frames))
            and same_bits(ta.x[:, :4], tb.x[:, :4]) and same_bits(ta.P[:, :4, :4], tb.P[:, :4, :4]))


def own_copy(b: ParticleBelief) -> ParticleBelief:
    """A copy of a belief held by one estimate: its arrays, generator (its state), clock; no stack."""
    out = copy.copy(b)
    out.ids, out.p, out.v, out.w, out.mass, out.anchored = (b.ids.copy(), b.p.copy(), b.v.copy(), b.w.copy(),
                                                            b.mass.copy(), b.anchored.copy())
    out.next_turn_s = None if b.next_turn_s is None else b.next_turn_s.copy()
    out.rng = copy.deepcopy(b.rng)
    out.stack = None
    out.holders = 1
    return out


def share_beliefs(steps: Sequence[EstimateFrame]) -> tuple[list[EstimateFrame], list[EstimateFrame]]:
    """The steps to run, each on a belief of its own in this call, and the steps whose estimate holds
    the belief of an earlier one of them that reads the same inputs (set here; they are not run).

    A step whose inputs equal an earlier run step's, and whose belief is that step's (looked for
    first) or holds the same state, shares it (its own belief, if another, is left to its other
    holders).  Any other
    step whose belief is shared with an estimate that is not stepped here, or with a run step,
    takes its own copy first.  (The estimates are distinct: :func:`step_estimates` checks.)
    """
    held: dict[int, int] = {}  # per belief, the steps here that hold it
    for s in steps:
        held[id(s.estimate.belief)] = held.get(id(s.estimate.belief), 0) + 1
    # per belief, the estimates not stepped here that hold it: counted before any step leaves it
    outside = {id(s.estimate.belief): s.estimate.belief.holders - held[id(s.estimate.belief)] for s in steps}
    run: list[EstimateFrame] = []
    shared: list[EstimateFrame] = []
    for s in steps:
        e = s.estimate
        b = e.belief
        lead = next((r for r in run if r.estimate.belief is b and same_inputs(r, s)), None)
        if lead is None:
            lead = next((r for r in run if same_inputs(r, s) and same_state(r.estimate.belief, b)), None)
        if lead is not None:
            if lead.estimate.belief is not b:
                b.holders -= 1
                e.belief = lead.estimate.belief
                e.belief.holders += 1
            shared.append(s)
            continue
        if b.holders > 1 and (outside[id(b)] > 0 or any(r.estimate.belief is b for r in run)):
            b.holders -= 1
            e.belief = own_copy(b)
        run.append(s)
    return run, shared
