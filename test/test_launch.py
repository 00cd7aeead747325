"""bringup.launch and run_all's validation: the command line of every child process."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import pytest

from bringup import run_all
from bringup.launch import GRAPH_NODES, RECORDER
from uav_msgs_py import graph
from uav_msgs_py.discovery import parse_peer_spec


def _plan(*argv: str) -> run_all.Plan:
    return run_all.validate(run_all.build_parser().parse_args(["--duration", "1", "--domain-id", "5", *argv]))


def _waits(cmd: list[str]) -> dict[str, Any]:
    spec = next(a for a in cmd if a.startswith("wait_subscribers:="))
    return parse_peer_spec(spec.split(":=", 1)[1].strip("'\"[]").replace("'", "").replace('"', "").split(","))


@pytest.mark.parametrize(("argv", "planner", "external", "recorder"), [
    ((), True, False, False),
    (("--no-planner",), False, True, False),
    (("--record", "BAG"), True, False, True),
])
def test_every_node_waits_for_the_peers_of_the_topic_table(tmp_path: Path, argv: tuple[str, ...], planner: bool,
                                                            external: bool, recorder: bool) -> None:
    argv = tuple(str(tmp_path / "bag") if a == "BAG" else a for a in argv)
    plan = _plan("--uav", "uav4", *argv)
    names = [n for n, _ in plan.nodes]
    expected = [n for n, _ in GRAPH_NODES if planner or n != "path_planner"]
    assert names == ([RECORDER[0]] if recorder else []) + expected
    roles = graph.run_roles(planner=planner, external_planner=external, recorder=recorder, eval_truth=False)
    # by node name (a passive viewer on the topic is not one of them), the same topics as the counts
    want = {r: {t: n or 0 for t, n in w.items()} for r, w in graph.wait_peers(roles, ["uav4"]).items()}
    if external:  # a planner of your own has a name we do not know: its topics are waited for by count
        want = {r: {t: len(n) if isinstance(n, tuple) and "path_planner" in n else n for t, n in w.items()}
                for r, w in want.items()}
    counts = graph.wait_counts(roles, ["uav4"])
    assert {r: {t: n if isinstance(n, int) else len(n) for t, n in w.items()} for r, w in want.items()} == counts
    for name, cmd in plan.nodes:
        if name != RECORDER[0]:
            assert _waits(cmd) == want[name], name
            assert cmd[cmd.index("-r") + 1] == f"__node:={name}"


def test_a_bad_executor_in_the_environment_is_a_usage_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("UAV_EXECUTOR", "multi")
    with pytest.raises(run_all.UsageError, match=r"^UAV_EXECUTOR must be one of events, single, got 'multi'$"):
        _plan()
    monkeypatch.setenv("UAV_EXECUTOR", "single")
    assert _plan().scenario.name == "paper"


def test_bad_options_are_usage_errors() -> None:
    with pytest.raises(run_all.UsageError, match="--uav"):
        _plan("--uav", "bad/name")
    with pytest.raises(run_all.UsageError, match=r"^--link-down: the run has no link \(a team of two or more UAVs has\)$"):
        _plan("--link-down", "uav0:0.2-0.5")
    with pytest.raises(run_all.UsageError, match=r"--stall-timeout must be in \(0, 86400\] s"):
        _plan("--stall-timeout", "0")
    with pytest.raises(run_all.UsageError, match=r"--realtime-factor must be in \(0, 1e4\], got"):
        _plan("--realtime-factor", "1e5")


@pytest.mark.parametrize("planner", ["baseline", "team-holdall"])
def test_one_uav_flies_as_its_uav_option_with_a_team_policy_too(planner: str) -> None:
    """``--uav uav4`` on paper: every node, the world and the evaluation's namespace are uav4,
    a team policy's nodes as well (they ran as uav0 while the evaluation subscribed /uav4)."""
    plan = _plan("--uav", "uav4", "--planner", planner)
    assert plan.uavs == ["uav4"] and plan.args.uav == "uav4"
    for name, cmd in plan.nodes:
        assert "uav:=uav4" in cmd and not any(a.startswith("__ns:=") for a in cmd), name


def test_a_scenario_naming_its_aircraft_refuses_another_uav(tmp_path: Path) -> None:
    plan = _plan("--scenario", "team2")
    assert plan.uavs == ["uav0", "uav1"] and plan.args.uav == "uav0"
    assert _plan("--scenario", "team2", "--uav", "uav1").uavs == ["uav0", "uav1"]
    with pytest.raises(run_all.UsageError, match=r"--uav: scenario 'team2' names its aircraft \(uav0, uav1\)"):
        _plan("--scenario", "team2", "--uav", "uav4")
    one = tmp_path / "one.yaml"  # one aircraft named by a 'uavs' section: it flies under its own name
    one.write_text((resources.files("uav_geoloc_sim") / "scenarios" / "paper.yaml").read_text()
                   + "uavs: [{name: solo}]\n")
    assert _plan("--scenario", str(one), "--planner", "team-holdall").uavs == ["solo"]
