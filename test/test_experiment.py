"""The Monte Carlo experiment: every output, identical results on every backend, bad options.

The planners are method1 and method2 when they are registered, otherwise ``baseline`` and the
same path planner loaded as ``package.module:Class`` (so the file runs before they land).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from uav_geoloc_sim import report, stats
from uav_geoloc_sim.experiment import ExperimentConfig, format_overall, main, make_tasks, validate
from uav_geoloc_sim.pipeline import run_pipeline
from uav_geoloc_sim.runs import run_task
from uav_geoloc_sim.scenario import load_scenario
from uav_planner.policy import policy_names

RUNS, DURATION = 3, 10.0


def _planners() -> list[str]:
    names = policy_names()
    if "method1" in names and "method2" in names:
        return ["method1", "method2"]
    return ["baseline", "uav_planner.policy:FlyToPoiPlanner"]


PLANNERS = _planners()
BASE_ARGS = ["--scenario", "paper", "--runs", str(RUNS), "--duration", str(DURATION), "--seed", "4",
             "--planners", *PLANNERS, "--no-progress"]


@pytest.fixture(scope="module")
def pool_out(tmp_path_factory):
    """One 3-run x 10 s experiment on the local process pool (workers=2), with figures."""
    out = tmp_path_factory.mktemp("pool")
    assert main([*BASE_ARGS, "--workers", "2", "--out", str(out), "--sample-run", "1"]) == 0
    return out


def test_writes_every_output_file_with_the_documented_keys(pool_out):
    n_targets = load_scenario("paper").targets.count
    for name in ["results.csv", "summary.json", "table.md", "fig_errors.png", "fig_trajectories.png",
                 "fig_error_vs_time.png",
                 *[f"fig_errors_target_{k}.png" for k in range(n_targets)]]:
        f = pool_out / name
        assert f.is_file() and f.stat().st_size > 0, name
        if name.endswith(".png"):
            assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    header = (pool_out / "results.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == report.RESULT_COLUMNS
    rows = report.read_results_csv(pool_out / "results.csv")
    assert len(rows) == RUNS * n_targets * len(PLANNERS)
    assert [(r["planner"], r["run"], r["target_id"]) for r in rows] == [
        (p, k, i) for p in PLANNERS for k in range(RUNS) for i in range(n_targets)]
    assert all(r["seed"] == 4 for r in rows)
    assert all(0.0 <= r["held_20m_fraction"] <= 1.0 and 0.0 <= r["longest_unseen_s"] <= DURATION for r in rows)

    s = json.loads((pool_out / "summary.json").read_text())
    assert {"scenario", "runs", "duration_s", "planners"} <= set(s)
    assert s["scenario"] == "paper" and s["runs"] == RUNS and s["duration_s"] == DURATION
    assert list(s["planners"]) == PLANNERS
    for d in s["planners"].values():
        assert set(d) == {"overall", "ci95", "per_target", "oracle"}
        assert set(d["overall"]) == {"mean_abs_error_north_m", "mean_abs_error_east_m", "rmse_m",
                                     "held_20m_fraction", "nees_pos_measured_mean", "nees_pos_all_mean",
                                     "blind_fraction", "floor_ratio", "floor_ratio_in_range"}
        for key in ("nees_pos_measured_mean", "nees_pos_all_mean", "blind_fraction", "floor_ratio"):
            assert math.isfinite(d["overall"][key]) and d["overall"][key] >= 0.0, key
        assert set(d["oracle"]) == {"every_frame", "in_range"}
        assert set(d["ci95"]) == {"north_m", "east_m"}
        lo, hi = d["ci95"]["north_m"]
        assert lo <= d["overall"]["mean_abs_error_north_m"] <= hi
        assert [t["id"] for t in d["per_target"]] == list(range(n_targets))
    assert s["identical_target_motion"] is True
    key = f"{PLANNERS[1]}-{PLANNERS[0]}"
    assert set(s["paired_differences"][key]) >= {"north_m", "east_m", "difference_pct_north",
                                                 "difference_pct_east"}

    md = (pool_out / "table.md").read_text()
    for text in ("Table 1", "Table 2", "925.7", "241.86", "67.4", "33.14", "no relation", "paired"):
        assert text in md


def test_summary_overall_is_the_mean_of_the_per_run_means(pool_out):
    rows = report.read_results_csv(pool_out / "results.csv")
    s = json.loads((pool_out / "summary.json").read_text())
    for p in PLANNERS:
        north = [np.mean([r["mean_abs_error_north_m"] for r in rows if r["planner"] == p and r["run"] == k])
                 for k in range(RUNS)]
        m, lo, hi = stats.bootstrap_ci95(north)
        assert s["planners"][p]["overall"]["mean_abs_error_north_m"] == pytest.approx(np.mean(north), rel=1e-12)
        assert s["planners"][p]["ci95"]["north_m"] == pytest.approx([lo, hi], rel=1e-12)


def test_rows_are_the_pipelines_numbers_and_the_array_route_agrees():
    """A row equals RunResult.per_target(); target_rows_from_arrays (the array route) is identical."""
    cfg = ExperimentConfig(runs=2, duration_s=DURATION, planners=tuple(PLANNERS), seed=4, sample_run=1)
    scen = validate(cfg)
    task = make_tasks(scen, cfg)[1]  # first planner, run 1 (the sample run: history kept)
    out = run_task(task)
    ref = run_pipeline(scen, 4, task.planner, run=1)
    for row, pt in zip(out.rows, ref.per_target()):
        for key in ("mean_abs_error_north_m", "mean_abs_error_east_m", "rmse_m", "frames_detected"):
            assert row[key] == pt[key]
    h = out.history
    assert h is not None
    again = report.target_rows_from_arrays(task.planner, 1, 4, h.ids, h.x_est[:, :, :2], h.p_true_ne_m,
                                           h.detected, scen.dt_s)
    assert all(set(a) == set(report.RESULT_COLUMNS) for a in again)
    assert again == out.rows  # the same scorer on the same record: every bit


def test_in_process_and_dask_give_the_pool_results_byte_for_byte(pool_out, tmp_path):
    distributed = pytest.importorskip("distributed")
    ref = (pool_out / "results.csv").read_bytes()
    assert main([*BASE_ARGS, "--workers", "1", "--out", str(tmp_path / "one"), "--no-figures"]) == 0
    assert (tmp_path / "one" / "results.csv").read_bytes() == ref
    assert (tmp_path / "one" / "runs.csv").read_bytes() == (pool_out / "runs.csv").read_bytes()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        assert main([*BASE_ARGS, "--out", str(tmp_path / "dask"), "--no-figures",
                     "--dask-scheduler", cluster.scheduler_address]) == 0
    assert (tmp_path / "dask" / "results.csv").read_bytes() == ref
    s = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert s["timing"]["backend"] == "dask"


@pytest.mark.parametrize("args,message", [
    (["--planners", "baseline", "no_such_planner"], "unknown planner 'no_such_planner'"),
    (["--planners", "no_such_module:Thing"], "cannot load planner"),
    (["--planners", "baseline", "baseline"], "more than once"),
    (["--runs", "0"], "--runs must be at least 1, got 0"),
    (["--workers", "0"], "--workers must be at least 1, got 0"),
    (["--duration", "0"], "--duration must be a positive number"),
    (["--duration", "-5"], "--duration must be a positive number"),
    (["--runs", "3", "--sample-run", "3"], "--sample-run must be a run index in [0, 2]"),
    (["--seed", "-1"], "--seed must be a non-negative integer"),
    (["--scenario", "nope"], "unknown scenario"),
])
def test_bad_options_are_refused_before_anything_runs(args, message, tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["--planners", "baseline", *args, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("error: ")
    assert not out.exists()


def test_t_interval_matches_the_t_table():
    m, lo, hi = stats.t_ci95([1.0, 2.0, 3.0])
    # t(0.975, 2) in closed form (Student t with 2 dof: t_p = (2p - 1) / sqrt(2 p (1 - p)))
    t975 = 0.95 / math.sqrt(2.0 * 0.975 * 0.025)
    half = t975 * 1.0 / math.sqrt(3.0)  # t * s / sqrt(n), s = 1
    assert (m, lo, hi) == pytest.approx((2.0, 2.0 - half, 2.0 + half), rel=1e-12)
    m1, lo1, hi1 = stats.t_ci95([5.0])
    assert m1 == 5.0 and math.isnan(lo1) and math.isnan(hi1)


def test_bootstrap_interval_of_a_non_negative_error_never_goes_negative():
    x = [1.0, 2.0, 1.5, 0.5, 200.0]  # one huge value: the t-interval goes below 0
    assert stats.t_ci95(x)[1] < 0.0
    m, lo, hi = stats.bootstrap_ci95(x)
    assert m == pytest.approx(np.mean(x)) and 0.0 <= min(x) <= lo <= m <= hi <= max(x)
    assert stats.bootstrap_ci95(x) == (m, lo, hi)  # seeded: deterministic
    m1, lo1, hi1 = stats.bootstrap_ci95([5.0])
    assert m1 == 5.0 and math.isnan(lo1) and math.isnan(hi1)


def test_tables_of_runs_shorter_than_the_papers_warn():
    rows = [{"planner": "A", "run": k, "seed": 1, "target_id": 0, "mean_abs_error_north_m": v,
             "mean_abs_error_east_m": v, "rmse_m": v, "frames_detected": 0, "held_20m_fraction": 0.0,
             "longest_unseen_s": 0.0} for k, v in enumerate([1.0, 2.0, 3.0])]
    short = report.format_table_md(rows, ["A"], scenario="paper", runs=3, duration_s=20.0)
    assert "runs of 20 s: the paper's numbers are for 100 s runs" in short
    assert "Warning" not in report.format_table_md(rows, ["A"], scenario="paper", runs=3, duration_s=100.0)


def test_every_run_keeps_its_per_frame_error_and_the_band_is_its_bootstrap():
    cfg = ExperimentConfig(runs=2, duration_s=DURATION, planners=tuple(PLANNERS), seed=4, sample_run=1)
    scen = validate(cfg)
    outs = [run_task(t) for t in make_tasks(scen, cfg) if t.planner == PLANNERS[0]]
    assert [o.history is None for o in outs] == [True, False]  # history only for the sample run
    h = outs[1].history
    assert h is not None
    want = np.linalg.norm(h.x_est[:, :, :2] - h.p_true_ne_m, axis=-1).mean(axis=1)
    assert outs[1].frame_error_m is not None and np.array_equal(outs[1].frame_error_m, want)
    x = np.stack([o.frame_error_m for o in outs if o.frame_error_m is not None])
    m, lo, hi = stats.bootstrap_band95(x)
    assert m == pytest.approx(x.mean(axis=0))
    ok = np.isfinite(lo)
    assert ok.any() and np.all(lo[ok] >= x.min(axis=0)[ok] - 1e-9) and np.all(hi[ok] <= x.max(axis=0)[ok] + 1e-9)
    col = stats.bootstrap_ci95(x[:, -1])
    assert (lo[-1], hi[-1]) == pytest.approx(col[1:], abs=1e-9)  # same resamples as the scalar interval


def test_paired_difference_and_difference_pct():
    rows = []
    for k, (a, b) in enumerate([(10.0, 4.0), (20.0, 10.0), (30.0, 16.0)]):
        for p, v in (("A", a), ("B", b)):
            rows.append({"planner": p, "run": k, "seed": 1, "target_id": 0, "mean_abs_error_north_m": v,
                         "mean_abs_error_east_m": v, "rmse_m": v, "frames_detected": 0,
                         "held_20m_fraction": 0.5 if p == "A" else 0.5 + 0.01 * (k + 1), "longest_unseen_s": 0.0})
    d = report.paired_overall_difference(rows, "A", "B", "mean_abs_error_north_m")
    assert d == pytest.approx([-6.0, -10.0, -14.0])
    s = report.summarize(rows, ["A", "B"], scenario="x", runs=3, duration_s=1.0)
    assert s["paired_differences"]["B-A"]["north_m"]["mean"] == pytest.approx(-10.0)
    assert s["paired_differences"]["B-A"]["difference_pct_north"] == pytest.approx(50.0)
    held = s["paired_differences"]["B-A"]["held_20m_points"]  # B holds 1, 2, 3 points more
    assert held["mean"] == pytest.approx(2.0) and held["runs"] == 3
    assert held["ci95"][0] < 2.0 < held["ci95"][1]
    assert "+2.0" in format_overall(s)
    assert report.difference_pct(241.86, 67.4) == pytest.approx(72.13, abs=0.01)  # the paper's 72 %


def _fail_on_run_1(planner):
    """A run_pipeline that raises for ``planner`` on run 1 (in-process runs only)."""
    from uav_geoloc_sim import runs

    real = runs.run_pipeline

    def fake(scenario, seed, name, run=0, **kw):
        if name == planner and run == 1:
            raise FloatingPointError("injected failure")
        return real(scenario, seed, name, run=run, **kw)

    return fake


def test_a_failing_run_stops_the_experiment_and_names_it(tmp_path, capsys, monkeypatch):
    from uav_geoloc_sim import runs

    monkeypatch.setattr(runs, "run_pipeline", _fail_on_run_1(PLANNERS[1]))
    out = tmp_path / "x"
    assert main([*BASE_ARGS, "--workers", "1", "--out", str(out), "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert f"planner '{PLANNERS[1]}', run 1, seed 4 failed: FloatingPointError: injected failure" in err
    assert "--run 1" in err and not (out / "results.csv").exists()


def test_keep_going_leaves_the_failed_run_out_for_every_planner(tmp_path, capsys, monkeypatch):
    from uav_geoloc_sim import runs

    monkeypatch.setattr(runs, "run_pipeline", _fail_on_run_1(PLANNERS[1]))
    out = tmp_path / "x"
    assert main([*BASE_ARGS, "--workers", "1", "--out", str(out), "--no-figures", "--keep-going"]) == 0
    assert "run 1 is left out for every planner" in capsys.readouterr().err
    rows = report.read_results_csv(out / "results.csv")
    assert {r["run"] for r in rows} == {0, 2}
    assert {r["planner"] for r in rows} == set(PLANNERS)
    s = json.loads((out / "summary.json").read_text())
    assert s["runs"] == 2 and s["runs_requested"] == RUNS and s["excluded_runs"] == [1]
    assert s["failed_runs"][0]["planner"] == PLANNERS[1] and s["failed_runs"][0]["run"] == 1
    assert "were left out" in (out / "table.md").read_text()


# --------------------------------------------------------------------------- the yardsticks and the floor

def test_none_policies_make_no_detection_and_keep_the_shadowed_tracker():
    from uav_geoloc_sim.components import planning_context
    from uav_planner.policy import make_policy

    s = load_scenario("paper")
    ctx = planning_context(s)
    for name, shadowed in (("none", "baseline"), ("none-holdall", "holdall")):
        p = make_policy(name, ctx)
        kept = {k: v for k, v in make_policy(shadowed, ctx).tracker_options.items()
                if not k.startswith(("negative_info_", "particle_estimate_"))}  # no camera, no misses
        assert not p.uses_camera and p.tracker_options == kept
        r = run_pipeline(s, 1, name, duration_s=10.0)
        assert r.sums.detected.sum() == 0 and r.rejected_detections == 0


def test_the_default_planners_include_the_no_camera_yardstick():
    from uav_geoloc_sim.experiment import DEFAULT_PLANNERS, build_parser, config_from_args

    assert "none" in DEFAULT_PLANNERS and ExperimentConfig().planners == DEFAULT_PLANNERS
    assert config_from_args(build_parser().parse_args([])).planners == DEFAULT_PLANNERS
    args = build_parser().parse_args(["--planners", "none,holdall", "method1"])
    assert config_from_args(args).planners == ("none", "holdall", "method1")


def test_a_small_experiment_with_none_and_holdall_reports_the_floor(tmp_path):
    out = tmp_path / "small"
    assert main(["--scenario", "paper", "--runs", "2", "--duration", "10", "--planners", "none,holdall",
                 "--workers", "1", "--no-figures", "--no-progress", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert list(s["planners"]) == ["none", "holdall"]
    for name, d in s["planners"].items():
        o = d["overall"]
        for key in ("nees_pos_all_mean", "blind_fraction", "floor_ratio", "floor_ratio_in_range"):
            assert math.isfinite(o[key]), (name, key)
        assert o["floor_ratio"] > 1.0  # no policy beats the oracle of its own runs
        ef = d["oracle"]["every_frame"]
        ratio = (o["mean_abs_error_north_m"] + o["mean_abs_error_east_m"]) / (
            ef["mean_abs_error_north_m"] + ef["mean_abs_error_east_m"])
        assert o["floor_ratio"] == pytest.approx(ratio)
    assert s["planners"]["none"]["overall"]["nees_pos_measured_mean"] is None  # nothing ever measured
    assert math.isfinite(s["planners"]["holdall"]["overall"]["nees_pos_measured_mean"])
    runs = report.read_run_rows_csv(out / "runs.csv")
    assert [(r["planner"], r["run"]) for r in runs] == [("none", 0), ("none", 1), ("holdall", 0), ("holdall", 1)]
    assert "x every-frame floor" in (out / "table.md").read_text()


def test_without_the_oracle_the_floor_is_undefined(tmp_path):
    out = tmp_path / "no_oracle"
    assert main(["--scenario", "paper", "--runs", "2", "--duration", "5", "--planners", "baseline",
                 "--workers", "1", "--no-figures", "--no-progress", "--no-oracle", "--out", str(out)]) == 0
    o = json.loads((out / "summary.json").read_text())["planners"]["baseline"]["overall"]
    assert o["floor_ratio"] is None and math.isfinite(o["nees_pos_measured_mean"])


@pytest.mark.parametrize("name", ["dense", "widecam", "slowgimbal"])
def test_the_generalisation_scenarios_load_and_run(name):
    s = load_scenario(name)
    assert s.name == name
    for planner in ("none", "holdall", "method2"):
        r = run_pipeline(s, 1, planner, duration_s=3.0, oracle=True)
        assert math.isfinite(r.overall()["rmse_m"]) and r.ids.size == s.targets.count


def test_holdall_takes_the_turn_model_from_the_scenario():
    from uav_geoloc_sim.components import planning_context
    from uav_planner.holdall_config import HoldAllConfig, turn_velocity_decay_s
    from uav_planner.policy import make_policy

    assert HoldAllConfig.for_context(planning_context(load_scenario("paper"))) == HoldAllConfig()
    dense = planning_context(load_scenario("dense"))  # turns every 10-20 s
    cfg = HoldAllConfig.for_context(dense)
    assert cfg.turn_rate_per_s == pytest.approx(1.0 / 15.0) and cfg.unseen_velocity_decay_s == pytest.approx(15.0)
    assert make_policy("holdall", dense).tracker_options["unseen_velocity_decay_s"] == pytest.approx(15.0)
    assert turn_velocity_decay_s(math.pi, 10.0) == pytest.approx(5.0)  # a reversal loses twice as fast
    assert turn_velocity_decay_s(0.0, 10.0) == 0.0  # no turn: no decay (the option is off)
    with pytest.raises(ValueError, match="planning context"):
        HoldAllConfig.for_context(dense, turn_rate_per_s=1.0)
