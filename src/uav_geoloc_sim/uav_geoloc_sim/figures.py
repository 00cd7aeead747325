"""Figures of one run's per-frame arrays: errors against time and trajectories (Figs 3-8).

The experiment (:func:`uav_geoloc_sim.experiment.plot_sample_run`) and the bag analyser draw
these from a :class:`~uav_geoloc_sim.scoring.RunRecord`; the functions take plain arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_STYLES = ("-", "--", ":", "-.")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_errors(path: str | Path, t_s: FloatArray, err_ne_by_planner: Mapping[str, FloatArray], *,
                target_id: int, seen_by_planner: Mapping[str, NDArray[np.bool_]] | None = None,
                title: str | None = None) -> None:
    """One target's geolocation error against time, north and east, every planner (Figs 3-7).

    Args:
        path: The PNG to write.
        t_s: Frame times, shape (F,).
        err_ne_by_planner: Per planner, estimate minus truth in north and east, shape (F, 2),
            metres.
        target_id: For the title.
        seen_by_planner: Optional per planner, shape (F,): frames with a usable detection, drawn as
            ticks in a strip of their own under each data axes (not over the curves).
        title: Overrides the title.
    """
    plt = _pyplot()
    strip = _strip_ratio(seen_by_planner)
    ratios = [1.0, strip] * 2 if strip else [1.0, 1.0]
    fig, axes = plt.subplots(len(ratios), 1, figsize=(8, 5.5 + (1.0 if strip else 0.0)), sharex=True,
                             constrained_layout=True, gridspec_kw={"height_ratios": ratios})
    step = 2 if strip else 1
    for i, (j, axis) in enumerate(((0, "north"), (1, "east"))):
        ax = axes[i * step]
        lines = _error_axis(ax, t_s, {p: e[:, j] for p, e in err_ne_by_planner.items()})
        if strip and seen_by_planner:
            _detection_strip(axes[i * step + 1], t_s, seen_by_planner, lines)
        ax.set_ylabel(f"{axis} error (m)")
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(loc="best", fontsize=8)
    _suptitle(fig, title or f"Target {target_id}: geolocation error (estimate - truth)")
    _save(fig, path)


def plot_errors_grid(path: str | Path, t_s: FloatArray, err_ne_by_planner: Mapping[str, FloatArray],
                     ids: Sequence[int] | NDArray[np.int64], *,
                     seen_by_planner: Mapping[str, NDArray[np.bool_]] | None = None,
                     title: str | None = None) -> None:
    """Every target's error against time in one figure: a row per target, north and east columns.

    Args:
        path, t_s, title: As :func:`plot_errors`.
        err_ne_by_planner: Per planner, estimate minus truth, shape (F, n, 2), metres.
        ids: Target ids, shape (n,).
        seen_by_planner: Optional per planner, shape (F, n).
    """
    plt = _pyplot()
    n = len(ids)
    strip = _strip_ratio(seen_by_planner)
    ratios = [1.0, strip] * n if strip else [1.0] * n
    step = 2 if strip else 1
    fig, axes = plt.subplots(len(ratios), 2, figsize=(11, (1.9 + (0.4 if strip else 0.0)) * n + 1.0), sharex=True,
                             squeeze=False, constrained_layout=True, gridspec_kw={"height_ratios": ratios})
    for k, tid in enumerate(ids):
        for j, axis in enumerate(("north", "east")):
            ax = axes[k * step, j]
            lines = _error_axis(ax, t_s, {p: e[:, k, j] for p, e in err_ne_by_planner.items()})
            if strip and seen_by_planner:
                _detection_strip(axes[k * step + 1, j], t_s, {p: s[:, k] for p, s in seen_by_planner.items()},
                                 lines, fontsize=6)
            ax.set_ylabel(f"id {int(tid)} {axis} (m)", fontsize=8)
            ax.tick_params(labelsize=7)
    for j in range(2):
        axes[-1, j].set_xlabel("time (s)")
    axes[0, 0].legend(loc="best", fontsize=7)
    _suptitle(fig, title or "Geolocation error (estimate - truth) per target")
    _save(fig, path)


def plot_error_vs_time(path: str | Path, t_s: FloatArray,
                       band_by_planner: Mapping[str, tuple[FloatArray, FloatArray, FloatArray]], *,
                       runs: int, title: str | None = None) -> None:
    """The Monte Carlo figure: mean error against time over all runs with its band, per planner.

    Args:
        path: The PNG to write.
        t_s: Frame times, shape (F,).
        band_by_planner: Per planner ``(mean, low, high)``, each shape (F,), metres: the mean over
            runs of the per-frame error and its 95 % band (NaN bounds: no band drawn).
        runs: The number of runs, for the title.
        title: Overrides the title.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(1, 1, figsize=(8, 4.5), constrained_layout=True)
    for i, (p, (m, lo, hi)) in enumerate(band_by_planner.items()):
        (ln,) = ax.plot(t_s, m, _STYLES[i % len(_STYLES)], lw=1.4, label=p)
        if np.any(np.isfinite(lo)):
            ax.fill_between(t_s, lo, hi, color=ln.get_color(), alpha=0.2, lw=0)
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("horizontal error (m), mean over targets")
    ax.legend(loc="best", fontsize=8)
    _suptitle(fig, title or f"Mean geolocation error over {runs} runs; bands: 95 % bootstrap of the mean")
    _save(fig, path)


def _suptitle(fig: Any, text: str) -> None:
    """A figure title wrapped to the figure's width, so a narrow (one-panel) figure does not clip it."""
    import textwrap

    width = max(30, int(fig.get_figwidth() * 11))
    fig.suptitle(textwrap.fill(text, width=width))


def _error_axis(ax: Any, t_s: FloatArray, err_by_planner: Mapping[str, FloatArray]) -> list[Any]:
    lines = []
    for i, (p, e) in enumerate(err_by_planner.items()):
        (ln,) = ax.plot(t_s, e, _STYLES[i % len(_STYLES)], lw=1.2, label=p)
        lines.append(ln)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.grid(True, alpha=0.3)
    return lines


def _strip_ratio(seen_by_planner: Mapping[str, Any] | None) -> float:
    """The height of a detection strip relative to its data axes (0: no strip)."""
    return 0.08 + 0.07 * len(seen_by_planner) if seen_by_planner else 0.0


def _detection_strip(ax: Any, t_s: FloatArray, seen_by_planner: Mapping[str, NDArray[np.bool_]],
                     lines: Sequence[Any], fontsize: int = 7) -> None:
    """Detected frames as ticks, a row per planner, in their own axes under the data axes."""
    names = list(seen_by_planner)
    for i, s in enumerate(seen_by_planner.values()):
        tt = np.asarray(t_s)[np.asarray(s, dtype=bool)]
        color = lines[i].get_color() if i < len(lines) else "k"
        ax.plot(tt, np.full(tt.shape, float(i)), "|", ms=5, mew=1.2, color=color, alpha=0.9)
    ax.set_ylim(len(names) - 0.5, -0.5)
    ax.set_yticks(range(len(names)))
    ax.set_yticklabels(names, fontsize=fontsize)
    ax.tick_params(axis="y", length=0)
    ax.set_ylabel("seen", fontsize=fontsize)
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)


def plot_trajectories(path: str | Path, targets_ne_m: FloatArray, uav_ne_by_planner: Mapping[str, FloatArray],
                      ids: Sequence[int] | NDArray[np.int64], *,
                      est_ne_by_planner: Mapping[str, FloatArray] | None = None,
                      title: str | None = None) -> None:
    """Target and UAV trajectories of one run, a panel per planner (Fig. 8).

    Args:
        path: The PNG to write.
        targets_ne_m: True target positions, shape (F, n, 2) (north, east), metres; identical for
            every planner of one run index.
        uav_ne_by_planner: Per planner, the UAV's true north/east path, shape (F, 2).
        ids: Target ids, shape (n,).
        est_ne_by_planner: Optional per planner, the estimated target positions, shape (F, n, 2),
            drawn dotted.
        title: Overrides the title.
    """
    plt = _pyplot()
    names = list(uav_ne_by_planner)
    fig, axes, colors = _panels(plt, len(names))
    tg = np.asarray(targets_ne_m, dtype=float)
    all_e = [tg[..., 1].ravel()] + [np.asarray(u)[:, 1] for u in uav_ne_by_planner.values()]
    all_n = [tg[..., 0].ravel()] + [np.asarray(u)[:, 0] for u in uav_ne_by_planner.values()]
    e_lim = (float(np.min(np.concatenate(all_e))), float(np.max(np.concatenate(all_e))))
    n_lim = (float(np.min(np.concatenate(all_n))), float(np.max(np.concatenate(all_n))))
    pad = 0.05 * max(e_lim[1] - e_lim[0], n_lim[1] - n_lim[0], 1.0)
    for ax, p in zip(axes[0], names):
        for k, tid in enumerate(ids):
            c = colors[(k + 1) % len(colors)]
            ax.plot(tg[:, k, 1], tg[:, k, 0], "-", color=c, lw=1.5, label=f"target {int(tid)}")
            ax.plot(tg[0, k, 1], tg[0, k, 0], "o", color=c, ms=5)
            if est_ne_by_planner is not None and p in est_ne_by_planner:
                est = np.asarray(est_ne_by_planner[p])
                ax.plot(est[:, k, 1], est[:, k, 0], ":", color=c, lw=0.9, alpha=0.8)
        u = np.asarray(uav_ne_by_planner[p])
        ax.plot(u[:, 1], u[:, 0], "-", color="k", lw=1.0, label="UAV")
        ax.plot(u[0, 1], u[0, 0], "^", color="k", ms=7)
        ax.set_xlim(e_lim[0] - pad, e_lim[1] + pad)
        ax.set_ylim(n_lim[0] - pad, n_lim[1] + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_title(f"{p}")
    axes[0, 0].legend(loc="best", fontsize=7)
    note = " (dotted: estimates)" if est_ne_by_planner is not None else ""
    _suptitle(fig, (title or "Target and UAV trajectories") + "; circles/triangle: start" + note)
    _save(fig, path)


def _panels(plt: Any, n: int) -> tuple[Any, Any, list[str]]:
    """One row of ``n`` square map panels, and the colour cycle."""
    fig, axes = plt.subplots(1, n, figsize=(5.6 * n, 5.6), squeeze=False, constrained_layout=True)
    return fig, axes, plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _save(fig: Any, path: str | Path) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)


def plot_team(path: str | Path, targets_ne_m: FloatArray,
              team_by_planner: Mapping[str, Mapping[str, tuple[FloatArray, FloatArray]]],
              ids: Sequence[int] | NDArray[np.int64], *, half_fov_rad: float | None = None,
              footprint_every: int = 100, title: str | None = None) -> None:
    """A team's run: the targets' and every aircraft's paths and camera footprints, a panel per planner.

    Args:
        path: the PNG to write.
        targets_ne_m: true target positions, (F, n, 2), metres.
        team_by_planner: per planner, per aircraft name, its true position and its point of
            interest, NED, each (F, 3).
        ids: target ids (n,).
        half_fov_rad: the camera's half field of view; with it, every ``footprint_every`` frames
            each aircraft's footprint is drawn as the disc the FOV covers at the slant range to
            its point of interest (:func:`uav_msgs_py.geometry.camera.footprint_radius_m`'s
            small-angle measure), centred on that point.
        footprint_every: frames between two drawn footprints.
        title: overrides the title.
    """
    plt = _pyplot()
    names = list(team_by_planner)
    fig, axes, colors = _panels(plt, len(names))
    tg = np.asarray(targets_ne_m, dtype=float)
    for ax, p in zip(axes[0], names):
        for k, tid in enumerate(ids):
            ax.plot(tg[:, k, 1], tg[:, k, 0], "-", color="0.6", lw=1.2)
            ax.plot(tg[0, k, 1], tg[0, k, 0], "o", color="0.6", ms=4)
            ax.annotate(str(int(tid)), (tg[0, k, 1], tg[0, k, 0]), fontsize=7, color="0.4")
        for j, (name, (uav, poi)) in enumerate(team_by_planner[p].items()):
            c = colors[j % len(colors)]
            u, q = np.asarray(uav, dtype=float), np.asarray(poi, dtype=float)
            ax.plot(u[:, 1], u[:, 0], "-", color=c, lw=1.2, label=name)
            ax.plot(u[0, 1], u[0, 0], "^", color=c, ms=7)
            if half_fov_rad is not None:
                for f in range(0, u.shape[0], max(int(footprint_every), 1)):
                    if not np.all(np.isfinite(q[f])):
                        continue
                    r = float(np.linalg.norm(u[f] - q[f])) * math.tan(half_fov_rad)
                    ax.add_patch(plt.Circle((q[f, 1], q[f, 0]), r, color=c, alpha=0.15, lw=0))
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.set_title(p)
        ax.legend(loc="best", fontsize=7)
    _suptitle(fig, (title or "The team's trajectories") + "; grey: targets; triangles: start; discs: footprints")
    _save(fig, path)
