"""Consistency of the track bank on ``paper``: NEES of the 2-D position and NIS over seeded runs.

The GPS Gauss-Markov error (north, east and down) is carried as consider states
(``EkfConfig.gps_bias_sigma_ned_m``, set by ``components.ekf_config``, with the ground-point
measurement of ``uav_tracker.consider``) and the target turns as the velocity noise density
``uav_tracker.ekf_config.turn_velocity_density``, so P must describe the real error, that bias and the
unseen turns included.  Each run's time-averaged NEES counts as one chi-square(2)
sample (a conservative band: the time average varies less than one sample), and the mean over
runs must lie in the two-sided 95% band of ``chi2(2 R) / R``; the filter without the consider
states fails the same band on the same runs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any
from unittest import mock

import numpy as np
import pytest
from scipy.stats import chi2

from uav_geoloc_sim import components, pipeline
from uav_geoloc_sim.scenario import load_scenario

RUNS = 6
DURATION_S = 40.0
RECENT_S = 1.0


@dataclass
class Consistency:
    """Time-averaged NEES (tracks measured within ``RECENT_S``, and all) and NIS of one run."""

    nees_measured: float
    nees_all: float
    nis: float
    nis_dof: int
    n_measured: int


@contextmanager
def _recording_banks(store: list[Any]) -> Iterator[None]:
    """Patch the pipeline's bank factory so every bank snapshot (x, P, last seen) is kept."""
    make = pipeline.make_track_bank

    def wrapped(*args: Any, **kwargs: Any) -> Any:
        bank = make(*args, **kwargs)
        arrays = bank.arrays
        frames: list[Any] = []

        def recording() -> Any:
            tr = arrays()
            frames.append(tr)
            return tr

        bank.arrays = recording
        store.append((bank, frames))
        return bank

    with mock.patch.object(pipeline, "make_track_bank", wrapped):
        yield


def run_consistency(scenario: str, seed: int, planner: str, run: int, duration_s: float) -> Consistency:
    """One pipeline run scored for consistency against truth (NIS: NaN without consider states)."""
    store: list[Any] = []
    with _recording_banks(store):
        res = pipeline.run_pipeline(load_scenario(scenario), seed, planner, run=run, duration_s=duration_s,
                                    record=True)
    bank, frames = store[0]
    assert res.history is not None
    p_true = res.history.p_true_ne_m
    x = np.stack([f.x for f in frames])
    P = np.stack([f.P for f in frames])
    t = np.array([f.t_s for f in frames])
    seen = np.stack([f.last_seen_s for f in frames])
    e = x[:, :, :2] - p_true
    nees = np.einsum("fni,fnij,fnj->fn", e, np.linalg.inv(P[:, :, :2, :2]), e)
    recent = t[:, None] - seen <= RECENT_S + 1e-9
    n_meas = int(recent.sum())
    nis = bank.nis_sum / bank.nis_count if bank.nis_count else float("nan")
    return Consistency(float(nees[recent].mean()) if n_meas else float("nan"), float(nees.mean()), nis,
                       bank.nis_dof, n_meas)


def _band(dof: int, runs: int) -> tuple[float, float]:
    return chi2.ppf(0.025, dof * runs) / runs, chi2.ppf(0.975, dof * runs) / runs


@pytest.fixture(scope="module", params=["method1", "method2", "holdall"])
def paper_runs(request: pytest.FixtureRequest) -> list[Consistency]:
    return [run_consistency("paper", 1, request.param, r, DURATION_S) for r in range(RUNS)]


def test_nees_of_recently_measured_tracks_lies_in_the_95_percent_band(paper_runs: list[Consistency]) -> None:
    lo, hi = _band(2, RUNS)
    assert all(c.n_measured > 0 for c in paper_runs)
    mean = np.mean([c.nees_measured for c in paper_runs])
    assert lo <= mean <= hi, (mean, lo, hi)


def test_nees_of_all_tracks_lies_in_the_95_percent_band(paper_runs: list[Consistency]) -> None:
    lo, hi = _band(2, RUNS)
    mean = np.mean([c.nees_all for c in paper_runs])
    assert lo <= mean <= hi, (mean, lo, hi)


def test_nis_lies_in_the_95_percent_band(paper_runs: list[Consistency]) -> None:
    dof = paper_runs[0].nis_dof
    assert dof == 2  # the ground point
    lo, hi = _band(dof, RUNS)
    mean = np.mean([c.nis for c in paper_runs])
    assert lo <= mean <= hi, (mean, lo, hi)


def test_without_the_consider_bias_the_same_runs_fail_the_band(monkeypatch: pytest.MonkeyPatch) -> None:
    make = components.ekf_config
    monkeypatch.setattr(components, "ekf_config",
                        lambda s: dataclasses.replace(make(s), gps_bias_sigma_ned_m=(0.0, 0.0, 0.0)))
    runs = [run_consistency("paper", 1, "method1", r, DURATION_S) for r in range(RUNS)]
    assert np.mean([c.nees_measured for c in runs]) > _band(2, RUNS)[1]
