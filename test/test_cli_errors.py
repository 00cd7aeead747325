"""The pipeline and the experiment refuse bad options in one line, before any work (issue: hostile input)."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import pytest

from uav_geoloc_sim import experiment, pipeline


class _RaisesInInit:
    def __init__(self, ctx: object) -> None:
        raise RuntimeError("boom in init")


@pytest.fixture
def bad_planner(monkeypatch: pytest.MonkeyPatch) -> str:
    mod = types.ModuleType("bad_planner_mod")
    mod.Bad = _RaisesInInit  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "bad_planner_mod", mod)
    return "bad_planner_mod:Bad"


def _one_line_error(capsys: pytest.CaptureFixture[str], rc: int, match: str) -> None:
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert "\n" not in err and err.startswith("error: ") and match in err, err


@pytest.mark.parametrize(("argv", "match"), [
    (["--run", "-1"], "--run must be an integer in 0..1000000, got -1"),
    (["--seed", str(2**40)], "--seed must be an integer in 0..4294967295"),
    (["--json", "/proc/no/such.json"], "--json: cannot write"),
    (["--duration", "0.01"], "shorter than one frame"),
    # one UAV has no link, as run_all says (test_launch)
    (["--link-down", "uav0:0.2-0.5"], "--link-down: the run has no link (a team of two or more UAVs has)"),
    (["--scenario", "team2", "--uavs", "1", "--link-down", "uav0:0.2-0.5"], "--link-down: the run has no link"),
])
def test_the_pipeline_refuses_bad_options_in_one_line(capsys: pytest.CaptureFixture[str], argv: list[str],
                                                      match: str) -> None:
    _one_line_error(capsys, pipeline.main(["--duration", "1", *argv]), match)


def test_the_pipeline_refuses_a_planner_that_raises_in_init(capsys: pytest.CaptureFixture[str],
                                                            bad_planner: str) -> None:
    rc = pipeline.main(["--duration", "1", "--planner", bad_planner])
    _one_line_error(capsys, rc, "cannot be built: RuntimeError: boom in init")


def test_the_experiment_refuses_a_planner_that_raises_in_init(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                                              bad_planner: str) -> None:
    rc = experiment.main(["--runs", "1", "--duration", "1", "--planners", bad_planner, "--out", str(tmp_path / "o"),
                          "--no-progress"])
    _one_line_error(capsys, rc, "cannot be built: RuntimeError: boom in init")
    assert not (tmp_path / "o").exists()


def test_the_experiment_refuses_an_unwritable_output_before_any_run(capsys: pytest.CaptureFixture[str]) -> None:
    rc = experiment.main(["--runs", "1", "--duration", "1", "--planners", "baseline", "--out", "/proc/no/such",
                          "--no-progress"])
    _one_line_error(capsys, rc, "--out: cannot write")
