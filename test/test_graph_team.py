"""The node graph with a team: two UAVs in their namespaces, the comms node, lockstep over both.

Whole-graph tests start ``python -m bringup.run_all --scenario team2`` in their own domain with
bounded waits (the process tree is killed in teardown whatever happens); the reference is the
in-process ``run_team_pipeline`` of the same seed.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import test_graph as graph_tests

from uav_msgs_py import graph

DURATION_S = 5.0
FRAMES = 50


#: run_all children killed in teardown (test_graph's fixture).
procs = graph_tests.procs


def _reference(planner: str = "team-holdall", scenario: str = "team2") -> Any:
    from uav_geoloc_sim.pipeline import run_team_pipeline
    from uav_geoloc_sim.scenario import load_scenario

    ref = run_team_pipeline(load_scenario(scenario), 1, planner, duration_s=DURATION_S, record=True)
    assert ref.history is not None
    return ref


def _assert_equal_to_pipeline(summary: Path, npz: Path, ref: Any) -> None:
    got = json.loads(summary.read_text())
    want = ref.to_json_dict()
    assert set(got) == set(want) | {"drops"}
    assert got["drops"] == {}, "a clean run drops nothing"
    assert got["frames"] == want["frames"] == FRAMES
    for g, w in zip(got["per_target"], want["per_target"]):
        assert g["id"] == w["id"] and g["frames_detected"] == w["frames_detected"]
        for k in ("mean_abs_error_north_m", "mean_abs_error_east_m", "rmse_m"):
            assert g[k] == pytest.approx(w[k], abs=1e-6)
    assert [u["uav"] for u in got["per_uav"]] == [u["uav"] for u in want["per_uav"]]
    assert len(got["per_uav"]) >= 2
    for g, w in zip(got["per_uav"], want["per_uav"]):
        for k, v in w["overall"].items():
            assert g["overall"][k] == pytest.approx(v, abs=1e-6)
    frames = np.load(npz)
    np.testing.assert_allclose(frames["x_est"], ref.history.x_est, rtol=0, atol=1e-9)
    np.testing.assert_allclose(frames["P_diag"], ref.history.P_diag, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(frames["detected"], ref.history.detected)
    np.testing.assert_allclose(frames["uav_ned_m"], ref.history.uav_ned_m, rtol=0, atol=1e-9)


def test_a_team_graph_has_the_comms_topics_and_a_one_uav_graph_none() -> None:
    team = [name for name, _ in graph.topic_names(["uav0", "uav1"])]
    assert "/uav1/comms/delivered" in team and "/uav0/comms/navs" in team
    assert not any("/comms/" in name for name, _ in graph.topic_names(["uav0"]))
    roles = graph.run_roles(planner=True, external_planner=False, recorder=False, eval_truth=False, comms=True)
    waits = graph.wait_peers(roles, ["uav0", "uav1"])
    assert waits["comms"]["/uav1/comms/delivered"] == ("tracker",)
    assert "comms" in waits["sensor"]["/uav1/camera/detections"]


def test_team_commands_put_each_uavs_nodes_in_its_namespace() -> None:
    from bringup.options import build_parser, validate

    plan = validate(build_parser().parse_args(["--scenario", "team2", "--planner", "team-holdall",
                                               "--duration", "2", "--no-planner", "uav1"]))
    names = [name for name, _ in plan.nodes]
    assert "uav1.path_planner" not in names and "uav0.path_planner" in names
    assert names[-2:] == ["comms", "world"]
    argv = dict(plan.nodes)["uav1.tracker"]
    assert "__ns:=/uav1" in argv and "team.index:=1" in argv and not any(a.startswith("uav:=") for a in argv)
    assert plan.external_planners == ("uav1",)


@pytest.mark.parametrize("processes", ["per-node", "per-uav", "one"])
def test_the_team_graph_equals_the_team_pipeline(procs: list[Any], tmp_path: Path, processes: str) -> None:
    """5 s of team2, seed 1, team-holdall: the team's and each UAV's estimates equal
    run_team_pipeline's frame by frame (1e-9), in each process layout."""
    summary, npz, out = tmp_path / "summary.json", tmp_path / "frames.npz", tmp_path / "bag"
    record = ["--record", str(out)] if processes == "per-node" else []
    p = graph_tests._run_all(procs, "--scenario", "team2", "--seed", "1", "--planner", "team-holdall",
                             "--duration", str(DURATION_S), "--summary-json", str(summary), "--dump-npz", str(npz),
                             "--processes", processes, *record)
    assert p.wait(300.0) == 0, p.stderr
    ref = _reference()
    _assert_equal_to_pipeline(summary, npz, ref)
    assert "scenario team2, seed 1" in p.out
    if record:
        _assert_the_bag_holds_the_team(out, tmp_path / "analysis", ref)


@pytest.mark.parametrize(("scenario", "planner"), [("team3", "team-holdall"), ("team2", "team"),
                                                   ("team2", "team-holdall+lookahead2+soft5+pest+bias")])
def test_three_uavs_and_the_joint_policy_equal_the_pipeline(procs: list[Any], tmp_path: Path, scenario: str,
                                                            planner: str) -> None:
    """Three aircraft; ``team``, whose plan reads its joint choice (the planner node re-runs it);
    and trackers that estimate every aircraft's GPS bias (the tracker node's
    ``ekf.estimate_gps_bias``).  A policy per aircraft with the tracker's negative information:
    :func:`test_a_uav_whose_link_drops_the_graph_equals_the_pipeline`."""
    summary, npz = tmp_path / "summary.json", tmp_path / "frames.npz"
    p = graph_tests._run_all(procs, "--scenario", scenario, "--seed", "1", "--planner", planner,
                             "--duration", str(DURATION_S), "--summary-json", str(summary), "--dump-npz", str(npz))
    assert p.wait(300.0) == 0, p.stderr
    _assert_equal_to_pipeline(summary, npz, _reference(planner, scenario))


def test_a_team_policy_flies_one_uav_under_its_uav_option(procs: list[Any], tmp_path: Path) -> None:
    """paper (one UAV) with team-holdall and ``--uav uav4``: the nodes and the evaluation meet on
    /uav4 (they once ran as uav0 and start-up timed out) and score as run_team_pipeline."""
    from uav_geoloc_sim.pipeline import run_team_pipeline
    from uav_geoloc_sim.scenario import load_scenario

    summary = tmp_path / "summary.json"
    p = graph_tests._run_all(procs, "--scenario", "paper", "--seed", "1", "--planner", "team-holdall", "--uav",
                             "uav4", "--duration", "1", "--processes", "one", "--summary-json", str(summary))
    assert p.wait(300.0) == 0, p.stderr
    got = json.loads(summary.read_text())
    want = run_team_pipeline(load_scenario("paper"), 1, "team-holdall", duration_s=1.0).to_json_dict()
    assert got["frames"] == want["frames"] == 10
    for g, w in zip(got["per_target"], want["per_target"], strict=True):
        assert g["rmse_m"] == pytest.approx(w["rmse_m"], abs=1e-6)


def _assert_the_bag_holds_the_team(out: Path, analysis: Path, ref: Any) -> None:
    """Every UAV's topics once per frame; ``analyze`` reports the team and each UAV as the pipeline."""
    from uav_geoloc_sim import analyze, bag

    counts = bag.topic_counts(out)
    for u in ("uav0", "uav1"):
        for rel in ("tracks", "goal", "comms/delivered", "comms/navs", "camera/detections"):
            assert counts[f"/{u}/{rel}"] == FRAMES, (u, rel)
    assert analyze.main([str(out), "--out", str(analysis), "--no-figures"]) == 0
    team = json.loads((analysis / "summary.json").read_text())
    got = team["planners"]["team-holdall"]["overall"]
    for k, v in ref.to_json_dict()["overall"].items():
        assert got[k] == pytest.approx(v, abs=1e-6), k
    np.testing.assert_allclose(np.load(analysis / "frames.npz")["x_est"], ref.history.x_est, rtol=0, atol=1e-9)
    for r in ref.per_uav:
        mine = json.loads((analysis / r.planner / "summary.json").read_text())["planners"]["team-holdall"]["overall"]
        for k, v in r.overall().items():
            assert mine[k] == pytest.approx(v, abs=1e-6), (r.planner, k)


def test_a_planner_of_your_own_flies_one_uav_of_the_team(procs: list[Any], tmp_path: Path) -> None:
    """``--no-planner uav1`` and examples/circle_planner_node.py remapped to ``/uav1``: the run
    completes, uav1 circles the origin while uav0 keeps its own planner."""
    import sys

    from uav_geoloc_sim import bag

    d = graph_tests._domain()
    planner = graph_tests._Proc([sys.executable, str(graph_tests.ROOT / "examples" / "circle_planner_node.py"),
                                 "--ros-args", "-r", "__ns:=/uav1"], graph_tests._env(d))
    procs.append(planner)
    summary, out = tmp_path / "summary.json", tmp_path / "bag"
    p = graph_tests._run_all(procs, "--scenario", "team2", "--planner", "team-holdall", "--no-planner", "uav1",
                             "--duration", "40", "--summary-json", str(summary), "--record", str(out), domain=d)
    assert p.wait(300.0) == 0, p.stderr
    assert json.loads(summary.read_text())["frames"] == 400
    run = bag.read_run(out, uav="uav1")
    r = np.hypot(*run.uav_ned_m[:, :2].T)
    assert r[-100:].max() < 220.0  # on (or turning onto) the 150 m circle, not flying straight out
    assert planner.proc.poll() is None  # the user's node is the user's: run_all leaves it running


def _uav_child(p: Any, module: str, uav: str) -> Any:
    """The one child process of run_all ``p`` running ``module`` in ``/uav``'s namespace."""
    import psutil

    found = [c for c in psutil.Process(p.proc.pid).children()
             if module in " ".join(c.cmdline()) and f"__ns:=/{uav}" in c.cmdline()]
    assert len(found) == 1, (module, uav)
    return found[0]


def test_killing_one_uavs_tracker_stops_the_team_run_naming_it(procs: list[Any], tmp_path: Path) -> None:
    """A UAV's node killed mid-run: run_all names it, exits non-zero, and the bag stays readable."""

    from uav_geoloc_sim import analyze, bag

    out = tmp_path / "bag"
    # no stall can end this run in time: only the tracker's death is noticed (no wall-clock limit)
    p = graph_tests._run_all(procs, "--scenario", "team2", "--planner", "team-holdall", "--duration", "600",
                             "--record", str(out), "--stall-timeout", "3600")
    assert p.wait_for("graph matched, stepping", 180.0), p.stderr
    _uav_child(p, "uav_tracker.tracker_node", "uav1").kill()
    assert p.wait(180.0) != 0
    assert "node 'uav1.tracker'" in p.stderr and "SIGKILL" in p.stderr
    assert bag.is_closed(out), "the recorder must close the bag when a node dies"
    assert bag.topic_counts(out)["/uav0/tracks"] > 0
    assert analyze.main([str(out), "--out", str(tmp_path / "analysis"), "--no-figures"]) == 0


def test_link_outages_parse_and_take_a_radio_down() -> None:
    from uav_geoloc_sim.comms import link_up_at, parse_outages

    out = parse_outages("uav1:1-3, uav0:4.5-5", ["uav0", "uav1"])
    assert out == [(1, 1.0, 3.0), (0, 4.5, 5.0)]
    assert link_up_at(out, 2, 0.9) is not None and link_up_at(out, 2, 0.9).all()  # type: ignore[union-attr]
    assert link_up_at(out, 2, 1.0).tolist() == [True, False]  # type: ignore[union-attr]
    assert link_up_at(out, 2, 3.0).tolist() == [True, True]  # type: ignore[union-attr]
    assert link_up_at([], 2, 1.0) is None
    for bad in ("uav2:1-3", "uav1:3-1", "uav1:1", "uav1-1-3"):
        with pytest.raises(ValueError, match="link outage"):
            parse_outages(bad, ["uav0", "uav1"])


@pytest.mark.parametrize("planner", ["holdall", "team-holdall"])
def test_a_uav_whose_link_drops_the_graph_equals_the_pipeline(procs: list[Any], tmp_path: Path, planner: str) -> None:
    """``--link-down uav1:1-3`` on team2 with uav1's camera range 180 m: nothing hangs, the others
    go on tracking, and the graph is still run_team_pipeline with the same outage, frame by frame.
    ``holdall`` per aircraft: each tracker node takes the misses of its own and of every delivered
    frame (those without a detection too) at the sender's camera range (``team.camera_ranges_m``),
    as in process; ``team-holdall``: the team policy's planner nodes with the navigation solutions
    the outage leaves them.  (One run for each: each graph start costs seconds of ``make test``.)"""
    from uav_geoloc_sim.comms import parse_outages
    from uav_geoloc_sim.pipeline import run_team_pipeline
    from uav_geoloc_sim.scenario import load_scenario

    text = (Path(__file__).resolve().parent.parent / "src/uav_geoloc_sim/uav_geoloc_sim/scenarios/team2.yaml").read_text()
    assert text.count("    east_m: 125.0 ") == 1
    scenario = tmp_path / "team2_ranges.yaml"
    scenario.write_text(text.replace("    east_m: 125.0 ", "    camera: {range_m: 180.0}\n    east_m: 125.0 "))
    assert [a.camera.range_m for a in load_scenario(scenario).aircraft] == [250.0, 180.0]
    summary, npz = tmp_path / "summary.json", tmp_path / "frames.npz"
    p = graph_tests._run_all(procs, "--scenario", str(scenario), "--seed", "1", "--planner", planner,
                             "--duration", str(DURATION_S), "--summary-json", str(summary), "--dump-npz", str(npz),
                             "--link-down", "uav1:1-3")
    assert p.wait(300.0) == 0, p.stderr
    outages = parse_outages("uav1:1-3", ["uav0", "uav1"])
    ref = run_team_pipeline(load_scenario(scenario), 1, planner, duration_s=DURATION_S, record=True,
                            outages=outages)
    assert ref.comms["dropped"] > 0
    _assert_equal_to_pipeline(summary, npz, ref)


def test_the_links_messages_round_trip_exactly_and_refuse_a_bad_layout() -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2

    from uav_msgs_py.errors import MalformedMessageError
    from uav_msgs_py.geometry.states import Detections, GimbalState, NavState
    from uav_msgs_py.wire.readers import heard_navs_from_msg, measurements_from_msg
    from uav_msgs_py.wire.writers import detections_to_msg, heard_navs_to_msg, measurements_to_msg

    rng = np.random.default_rng(5)
    nav = NavState(1.5, rng.normal(size=3) * 100, rng.normal(size=3), 0.01, -0.02, 2.9)
    det = Detections(1.5, np.array([4, 1]), rng.normal(size=(2, 2)) * 50)
    gim = GimbalState(1.5, 0.3, -1.1, True)
    none = Detections(1.5, np.zeros(0, dtype=np.int64), np.zeros((0, 2)))
    msg = measurements_to_msg([(1, 15, det, nav, gim), (0, 15, none, nav, gim)], 1.5)
    key, got = measurements_from_msg(deserialize_message(serialize_message(msg), PointCloud2))
    # a measurement without detections is delivered too (one row of id -1): its frame is a miss
    assert key == 1_500_000_000 and len(got) == 2 and msg.width == 3
    sender, frame, d, n, g = got[0]
    assert (sender, frame, g) == (1, 15, gim)
    assert np.array_equal(d.ids, det.ids) and np.array_equal(d.eps_px, det.eps_px)
    assert np.array_equal(n.p_ned_m, nav.p_ned_m) and (n.roll_rad, n.yaw_rad) == (nav.roll_rad, nav.yaw_rad)
    sender, frame, d, n, g = got[1]
    assert (sender, frame, g, d.ids.shape, d.eps_px.shape) == (0, 15, gim, (0,), (0, 2))
    assert np.array_equal(n.p_ned_m, nav.p_ned_m)
    key, navs = heard_navs_from_msg(heard_navs_to_msg([nav, nav], 1.5))
    assert len(navs) == 2 and np.array_equal(navs[1].v_ned_mps, nav.v_ned_mps)
    with pytest.raises(MalformedMessageError):
        measurements_from_msg(heard_navs_to_msg([nav], 1.5))
    with pytest.raises(MalformedMessageError, match="target ids must be >= 0"):  # a hostile id
        measurements_from_msg(measurements_to_msg([(1, 15, Detections(1.5, np.array([-2]), np.zeros((1, 2))),
                                                    nav, gim)], 1.5))
    with pytest.raises(MalformedMessageError, match="beside detections"):  # -1 among real rows
        measurements_from_msg(measurements_to_msg([(1, 15, Detections(1.5, np.array([3, -1]), np.zeros((2, 2))),
                                                    nav, gim)], 1.5))
    with pytest.raises(MalformedMessageError):
        heard_navs_from_msg(detections_to_msg(det, frame_id="x", cx_px=0.0, cy_px=0.0))


def test_a_uavs_planner_that_stops_answering_is_named(procs: list[Any], tmp_path: Path) -> None:
    """uav1's path planner frozen (SIGSTOP) mid-run: the world's stall names /uav1/goal and run_all
    the node that stopped answering; the run ends non-zero and the bag is readable."""
    import signal

    from uav_geoloc_sim import bag

    out = tmp_path / "bag"
    p = graph_tests._run_all(procs, "--scenario", "team2", "--planner", "team-holdall", "--duration", "600",
                             "--record", str(out), "--stall-timeout", "5")
    assert p.wait_for("graph matched, stepping", 180.0), p.stderr
    _uav_child(p, "uav_planner.path_planner_node", "uav1").send_signal(signal.SIGSTOP)
    assert p.wait(180.0) != 0
    assert "/uav1/goal" in p.stderr and "node 'uav1.path_planner' (/uav1/goal)" in p.stderr, p.stderr
    assert bag.is_closed(out)
    assert bag.topic_counts(out)["/uav1/tracks"] > 0
