"""The in-process pipeline: runs 100 s of `paper`, finite errors, deterministic, JSON keys."""

import json
import math

import pytest

from uav_geoloc_sim.pipeline import main, run_pipeline
from uav_geoloc_sim.scenario import load_scenario


@pytest.fixture(scope="module")
def paper_run():
    return run_pipeline(load_scenario("paper"), seed=1, planner="baseline")


def test_runs_100s_of_paper_with_finite_errors(paper_run):
    assert paper_run.frames == 1000
    o = paper_run.overall()
    assert all(math.isfinite(v) and v >= 0 for v in o.values())
    assert len(paper_run.per_target()) == 5


def test_same_seed_same_numbers(paper_run):
    again = run_pipeline(load_scenario("paper"), seed=1, planner="baseline")
    assert again.overall() == paper_run.overall()
    assert again.per_target() == paper_run.per_target()
    other = run_pipeline(load_scenario("paper"), seed=2, planner="baseline")
    assert other.overall() != paper_run.overall()


def test_cli_writes_exactly_the_documented_keys(tmp_path, capsys):
    out = tmp_path / "out.json"
    assert main(["--scenario", "paper", "--seed", "1", "--duration", "10", "--planner", "baseline",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert set(d) == {"scenario", "seed", "planner", "duration_s", "frames", "frames_per_second",
                      "overall", "per_target"}
    assert set(d["overall"]) == {"mean_abs_error_north_m", "mean_abs_error_east_m", "rmse_m"}
    assert set(d["per_target"][0]) == {"id", "mean_abs_error_north_m", "mean_abs_error_east_m", "rmse_m",
                                       "frames_detected"}
    assert d["frames"] == 100 and d["scenario"] == "paper"
    assert "all" in capsys.readouterr().out


@pytest.mark.parametrize("args,message", [
    (["--scenario", "nope"], "unknown scenario"),
    (["--planner", "nope"], "unknown planner"),
    (["--duration", "-3"], "duration_s"),
    (["--seed", "-1"], "seed"),
])
def test_cli_refuses_bad_options(args, message, capsys):
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_recorded_history_matches_the_scores():
    r = run_pipeline(load_scenario("paper"), seed=3, duration_s=5.0, record=True)
    h = r.history
    assert h is not None and h.x_est.shape == (50, 5, 5)
    err_n = abs(h.x_est[:, :, 0] - h.p_true_ne_m[:, :, 0]).mean()
    assert err_n == pytest.approx(r.overall()["mean_abs_error_north_m"], rel=1e-12)
