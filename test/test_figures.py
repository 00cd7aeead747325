"""Figures: titles fit a one-panel figure, detection ticks sit outside the data axes."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from uav_geoloc_sim import figures  # noqa: E402


@pytest.fixture
def captured(monkeypatch):
    """Keep the figure that would be saved, and open, to inspect it."""
    figs = []

    def save(fig, path):
        fig.canvas.draw()
        figs.append(fig)

    monkeypatch.setattr(figures, "_save", save)
    yield figs
    for f in figs:
        plt.close(f)


def _inside(fig, artist) -> bool:
    bb = artist.get_window_extent(renderer=fig.canvas.get_renderer())
    fb = fig.bbox
    return bb.x0 >= fb.x0 - 1 and bb.x1 <= fb.x1 + 1 and bb.y1 <= fb.y1 + 1


def test_single_planner_trajectory_title_is_not_clipped(captured, tmp_path):
    f, n = 50, 2
    tg = np.cumsum(np.ones((f, n, 2)), axis=0)
    uav = np.cumsum(np.ones((f, 2)), axis=0)
    figures.plot_trajectories(tmp_path / "t.png", tg, {"method2": uav}, [0, 1], est_ne_by_planner={"method2": tg},
                              title="Run 0: target and UAV trajectories with a long title that used to be clipped")
    fig = captured[0]
    assert _inside(fig, fig._suptitle)


def test_detection_ticks_are_drawn_outside_the_data_axes(captured, tmp_path):
    t = np.arange(100) * 0.1
    err = {"a": np.random.default_rng(0).normal(size=(100, 2)), "b": np.zeros((100, 2))}
    seen = {"a": np.arange(100) % 3 == 0, "b": np.arange(100) % 5 == 0}
    figures.plot_errors(tmp_path / "e.png", t, err, target_id=0, seen_by_planner=seen)
    fig = captured[0]
    data_axes = [ax for ax in fig.axes if ax.get_ylabel().endswith("error (m)")]
    strips = [ax for ax in fig.axes if ax.get_ylabel() == "seen"]
    assert len(data_axes) == 2 and len(strips) == 2
    for ax in data_axes:
        assert all(ln.get_marker() != "|" for ln in ax.get_lines())
    for ax in strips:
        assert sum(ln.get_marker() == "|" for ln in ax.get_lines()) == 2
    assert _inside(fig, fig._suptitle)


def test_error_vs_time_draws_a_band_per_planner(captured, tmp_path):
    t = np.arange(10) * 0.1
    m = np.linspace(1.0, 2.0, 10)
    figures.plot_error_vs_time(tmp_path / "m.png", t, {"a": (m, m - 0.5, m + 0.5), "b": (m, m * np.nan, m * np.nan)},
                               runs=3)
    ax = captured[0].axes[0]
    assert len(ax.get_lines()) == 2 and len(ax.collections) == 1 and ax.get_ylim()[0] == 0.0
