"""Random streams: one generator per component, from (scenario seed, run index).

Every entry point (the in-process pipeline, the node graph, the Monte Carlo runner) draws its
numbers from ``numpy.random.SeedSequence([seed, run]).spawn(len(COMPONENTS))`` in the fixed
order of :data:`COMPONENTS`, so the same seed gives the same numbers wherever it runs, and a
component draws the same numbers whatever the others do (the methods compared in an experiment
see identical target motion).
"""

from __future__ import annotations

import numpy as np

#: The fixed order of the spawned streams. Append new components at the end only.
COMPONENTS: tuple[str, ...] = ("targets", "uav", "pixels", "navigation", "encoder", "cue")


def make_streams(seed: int, run: int = 0) -> dict[str, np.random.Generator]:
    """One independent ``Generator`` per component name of :data:`COMPONENTS`."""
    if seed < 0 or run < 0:
        raise ValueError(f"seed and run must be non-negative integers, got seed={seed}, run={run}")
    children = np.random.SeedSequence([int(seed), int(run)]).spawn(len(COMPONENTS))
    return {name: np.random.default_rng(ss) for name, ss in zip(COMPONENTS, children)}
