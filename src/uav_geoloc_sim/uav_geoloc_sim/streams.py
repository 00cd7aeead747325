"""Random streams: one generator per component, from (scenario seed, run index).

Every entry point (the in-process pipeline, the node graph, the Monte Carlo runner) draws its
numbers from ``numpy.random.SeedSequence([seed, run]).spawn(len(COMPONENTS))`` in the fixed
order of :data:`COMPONENTS`, so the same seed gives the same numbers wherever it runs, and a
component draws the same numbers whatever the others do (the methods compared in an experiment
see identical target motion).

A team keeps that scheme and extends it without changing a single number of one UAV's run:

* the streams of :data:`COMPONENTS` are the targets', the cue's and **UAV 0's** (its
  :data:`UAV_COMPONENTS`), exactly as before teams;
* every other stream descends from one further child of the same root, the *team child*, at
  the fixed spawn index :data:`TEAM_SPAWN_INDEX` (far past any component appended later):
  its child 0 roots the team's shared streams (child j is :data:`TEAM_COMPONENTS` [j], the
  link's) and its child ``k >= 1`` roots UAV k, one child per name of :data:`UAV_COMPONENTS`
  in that order.

So adding an aircraft changes neither the targets' motion, nor the cue, nor any other
aircraft's streams.  A child is built from its spawn key (``SeedSequence(entropy,
spawn_key=...)``, the key ``spawn`` gives it), so no stream depends on what was spawned before.
"""

from __future__ import annotations

import numpy as np

#: The fixed order of the spawned streams. Append new components at the end only.
COMPONENTS: tuple[str, ...] = ("targets", "uav", "pixels", "navigation", "encoder", "cue")
#: The streams each aircraft has of its own: kinematics (start heading), pixel noise, navigation
#: (GPS drift and attitude noise) and gimbal encoder noise.  Append at the end only.
UAV_COMPONENTS: tuple[str, ...] = ("uav", "pixels", "navigation", "encoder")
#: The team's shared streams besides the targets' and the cue's (children of the team child).
TEAM_COMPONENTS: tuple[str, ...] = ("comms",)
#: Spawn index, under the ``[seed, run]`` root, of the child every team stream descends from.
TEAM_SPAWN_INDEX = 1024


def _check(seed: int, run: int) -> None:
    if seed < 0 or run < 0:
        raise ValueError(f"seed and run must be non-negative integers, got seed={seed}, run={run}")


def make_streams(seed: int, run: int = 0) -> dict[str, np.random.Generator]:
    """One independent ``Generator`` per component name of :data:`COMPONENTS`."""
    _check(seed, run)
    children = np.random.SeedSequence([int(seed), int(run)]).spawn(len(COMPONENTS))
    return {name: np.random.default_rng(ss) for name, ss in zip(COMPONENTS, children)}


def _team_child(seed: int, run: int, *key: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([int(seed), int(run)], spawn_key=(TEAM_SPAWN_INDEX, *key))


def make_uav_streams(seed: int, run: int, uav_index: int) -> dict[str, np.random.Generator]:
    """The streams of one aircraft, one ``Generator`` per name of :data:`UAV_COMPONENTS`.

    Args:
        seed, run: the scenario seed and the run index (non-negative).
        uav_index: the aircraft's place in the team (0 for the first).

    Returns:
        For ``uav_index == 0`` generators in the state :func:`make_streams` gives those names
        (the single-UAV numbers); for ``k >= 1`` the children of the team child's child ``k``.

    Raises:
        ValueError: for a negative seed, run or index.
    """
    _check(seed, run)
    if uav_index < 0:
        raise ValueError(f"uav_index must be a non-negative integer, got {uav_index}")
    if uav_index == 0:
        streams = make_streams(seed, run)
        return {name: streams[name] for name in UAV_COMPONENTS}
    children = _team_child(seed, run, int(uav_index)).spawn(len(UAV_COMPONENTS))
    return {name: np.random.default_rng(ss) for name, ss in zip(UAV_COMPONENTS, children)}


def make_team_streams(seed: int, run: int, n_uavs: int
                      ) -> tuple[dict[str, np.random.Generator], list[dict[str, np.random.Generator]]]:
    """Every stream of a team's run: the shared ones and each aircraft's.

    Args:
        seed, run: the scenario seed and the run index (non-negative).
        n_uavs: how many aircraft (at least 1).

    Returns:
        ``(shared, per_uav)``: ``shared`` holds ``targets`` and ``cue`` (as :func:`make_streams`)
        and the names of :data:`TEAM_COMPONENTS`; ``per_uav[k]`` is
        :func:`make_uav_streams(seed, run, k) <make_uav_streams>`.  With one UAV, ``shared`` and
        ``per_uav[0]`` together draw exactly the numbers of :func:`make_streams`.

    Raises:
        ValueError: for a negative seed or run, or fewer than one aircraft.
    """
    _check(seed, run)
    if n_uavs < 1:
        raise ValueError(f"a team has at least one aircraft, got n_uavs={n_uavs}")
    base = make_streams(seed, run)
    shared = {name: base[name] for name in COMPONENTS if name not in UAV_COMPONENTS}
    for j, name in enumerate(TEAM_COMPONENTS):
        # child 0 of the team child; its children 1.. are the aircraft's (j indexes below it)
        shared[name] = np.random.default_rng(_team_child(seed, run, 0, j))
    per_uav = [{name: base[name] for name in UAV_COMPONENTS}]
    per_uav += [make_uav_streams(seed, run, k) for k in range(1, n_uavs)]
    return shared, per_uav
