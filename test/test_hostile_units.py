"""Hostile input, the ROS-free rules (issue 10, items 1, 2 and 8): physical bounds of every input,
the drop counter's summary line, and one check of a planner's output shared by graph and pipeline.

The graph side (injection into running nodes and into a run_all graph) is test_hostile_graph.py.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from uav_msgs_py import plausibility as pl
from uav_msgs_py.errors import MalformedMessageError
from uav_msgs_py.geometry.states import Detections, GimbalState, NavState, TargetTruth, TrackArrays
from uav_planner.policy import PlannerOutputError, check_goal, check_pointing

# ============================================================================================
# Plausibility: a well-formed but absurd value is refused, a real one never
# ============================================================================================


def _nav(p: Any = (0.0, 0.0, -100.0), v: Any = (13.0, 0.0, 0.0), att: Any = (0.05, 0.0, 0.3)) -> NavState:
    return NavState(1.0, np.array(p, dtype=float), np.array(v, dtype=float), *att)


def _tracks(x0: float = 30.0, v: float = 1.0, p_var: float = 400.0) -> TrackArrays:
    x = np.array([[x0, 0.0, v, 0.0, 100.0]])
    return TrackArrays(1.0, np.array([0]), x, np.eye(5)[None] * p_var, np.array([-math.inf]))


REFUSED: list[tuple[str, Any]] = [
    ("nav position 1e300", lambda: pl.check_nav(_nav(p=(1e300, 0.0, -100.0)))),
    ("nav position just beyond", lambda: pl.check_nav(_nav(p=(0.0, 1.000001e6, 0.0)))),
    ("nav speed", lambda: pl.check_nav(_nav(v=(900.0, 900.0, 0.0)))),
    ("nav attitude", lambda: pl.check_nav(_nav(att=(0.0, 7.0, 0.0)))),
    ("gimbal angle", lambda: pl.check_gimbal(GimbalState(1.0, 1e9, 0.0, True))),
    ("gimbal angle NaN", lambda: pl.check_gimbal(GimbalState(1.0, 0.0, math.nan, True))),
    ("pixel far outside", lambda: pl.check_detections(
        Detections(1.0, np.array([0]), np.array([[1e6, 0.0]])), 640, 480)),
    ("pixel y far outside", lambda: pl.check_detections(
        Detections(1.0, np.array([0]), np.array([[0.0, -481.0]])), 640, 480)),
    ("negative detection id", lambda: pl.check_detections(
        Detections(1.0, np.array([-1]), np.zeros((1, 2))), 640, 480)),
    ("targets position", lambda: pl.check_targets(
        TargetTruth(1.0, np.array([0]), np.array([[1e7, 0.0]]), np.zeros((1, 2))))),
    ("targets speed", lambda: pl.check_targets(
        TargetTruth(1.0, np.array([0]), np.zeros((1, 2)), np.array([[2e3, 0.0]])))),
    ("tracks position", lambda: pl.check_tracks(_tracks(x0=1e300))),
    ("tracks speed", lambda: pl.check_tracks(_tracks(v=1e4))),
    ("tracks covariance", lambda: pl.check_tracks(_tracks(p_var=1e200))),
    ("point", lambda: pl.check_point(np.array([0.0, 1e300, 0.0]))),
    ("point NaN", lambda: pl.check_point(np.array([0.0, np.nan, 0.0]))),
]


@pytest.mark.parametrize("case", [c[0] for c in REFUSED])
def test_values_beyond_the_physical_bounds_are_refused(case: str) -> None:
    fn = dict(REFUSED)[case]
    with pytest.raises(pl.ImplausibleValueError, match="bound|ids"):
        fn()


def test_an_implausible_value_is_a_malformed_message_for_every_handler() -> None:
    assert issubclass(pl.ImplausibleValueError, MalformedMessageError)


def test_real_values_pass_unchanged() -> None:
    nav = _nav(p=(-9.9e5, 9.9e5, -1e4), v=(999.0, 0.0, 0.0), att=(-math.pi, math.pi / 2, math.pi))
    assert pl.check_nav(nav) is nav
    g = GimbalState(1.0, -40 * math.pi, 2 * math.pi, False)  # the azimuth winds up: not wrapped
    assert pl.check_gimbal(g) is g
    det = Detections(1.0, np.array([0, 3]), np.array([[-330.0, 250.0], [319.5, -239.5]]))
    assert pl.check_detections(det, 640, 480) is det
    empty = Detections(1.0, np.empty(0, np.int64), np.empty((0, 2)))
    assert pl.check_detections(empty, 640, 480) is empty
    t = _tracks(x0=-5e5, v=-999.0, p_var=1e9)
    assert pl.check_tracks(t) is t
    p = np.array([1.0, 2.0, 0.0])
    assert pl.check_point(p) is p


def _checked(fn: Any, check: Any) -> Any:
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        out = fn(*args, **kwargs)
        check(out)
        return out
    return wrapped


def _wrap(obj: Any, method: str, check: Any) -> None:
    setattr(obj, method, _checked(getattr(obj, method), check))


def _planners() -> list[str]:
    from uav_planner.policy import policy_names

    return ["baseline"] + [p for p in ("method2", "holdall") if p in policy_names()]


@pytest.mark.parametrize("planner", _planners())
def test_every_value_a_real_run_puts_on_the_wire_is_inside_the_bounds(monkeypatch: pytest.MonkeyPatch,
                                                                     planner: str) -> None:
    """The bounds never refuse what a real run produces: every value the pipeline computes where
    the graph sends a message (nav and truth through the wire's quaternion, detections, gimbal,
    targets, cues, tracks, point of interest, goal) passes its check, every frame of 120 s."""
    from uav_geoloc_sim import pipeline
    from uav_geoloc_sim.scenario import load_scenario
    from uav_msgs_py.wire.readers import nav_from_msg
    from uav_msgs_py.wire.writers import nav_to_msg

    s = load_scenario("paper")
    cam = s.camera.model()
    seen: dict[str, int] = {}

    def count(name: str, check: Any) -> Any:
        def run(value: Any) -> None:
            check(value)
            seen[name] = seen.get(name, 0) + 1
        return run

    def nav_on_the_wire(nav: NavState) -> None:
        pl.check_nav(nav_from_msg(nav_to_msg(nav, child_frame_id="uav0/base_link")))

    def world(*args: Any) -> Any:
        w, rngs = make_world(*args)
        _wrap(w.navigation, "sample", count("nav", nav_on_the_wire))
        _wrap(w.uav, "truth", count("truth", nav_on_the_wire))
        _wrap(w.targets, "truth", count("targets", pl.check_targets))
        return w, rngs

    def sensor(*args: Any) -> Any:
        c = make_sensor(*args)
        _wrap(c, "observe", count("detections+gimbal", lambda out: (
            pl.check_detections(out[0], cam.width_px, cam.height_px), pl.check_gimbal(out[1]))))
        return c

    def bank(*args: Any) -> Any:
        b = make_track_bank(*args)
        _wrap(b, "arrays", count("tracks", pl.check_tracks))
        return b

    def policy(*args: Any) -> Any:
        p = make_policy(*args)
        _wrap(p.manager, "choose", count("poi", pl.check_point))
        _wrap(p.planner, "plan", count("goal", pl.check_point))
        return p

    make_world, make_sensor = pipeline.make_world, pipeline.make_sensor
    make_track_bank, make_policy = pipeline.make_track_bank, pipeline.make_policy
    monkeypatch.setattr(pipeline, "make_world", world)
    monkeypatch.setattr(pipeline, "make_sensor", sensor)
    monkeypatch.setattr(pipeline, "make_track_bank", bank)
    monkeypatch.setattr(pipeline, "make_policy", policy)
    monkeypatch.setattr(pipeline, "make_cues", _checked(pipeline.make_cues, count("cues", pl.check_cues)))
    r = pipeline.run_pipeline(s, 1, planner, duration_s=120.0)
    assert r.frames == 1200
    assert {k: n >= 1200 for k, n in seen.items() if k != "cues"} == dict.fromkeys(
        ("nav", "truth", "targets", "detections+gimbal", "tracks", "poi", "goal"), True)
    assert seen["cues"] == 1


# ============================================================================================
# Drop counter: per topic and reason, one machine-readable line
# ============================================================================================


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


class _FakeNode:
    def __init__(self) -> None:
        self.logger = _Logger()

    def get_logger(self) -> _Logger:
        return self.logger


def test_drops_are_counted_per_topic_and_reason_and_summed_up_in_one_json_line() -> None:
    from uav_msgs_py import node_support as ns
    from uav_msgs_py.stepping import DUPLICATE, StampSync

    node = _FakeNode()
    drops = ns.DropCounter(node)  # type: ignore[arg-type]

    def bad(_: Any) -> Any:
        raise MalformedMessageError("nav: non-finite value")

    assert drops.convert("/uav0/nav", bad, None) is None
    assert drops.convert("/uav0/nav", pl.check_point, np.array([1e300, 0.0, 0.0])) is None
    sync = StampSync(("det",))
    drops.attach(sync, "det", "/uav0/camera/detections")
    sync.put("det", 5, "first")
    sync.put("det", 5, "second")
    drops.drop("/uav0/goal", "publisher /intruder", ns.FOREIGN_PUBLISHER, message=False)
    line = drops.summary_line()
    assert line.startswith(ns.DROPS_PREFIX) and "\n" not in line
    assert json.loads(line[len(ns.DROPS_PREFIX):]) == {
        "/uav0/camera/detections": {DUPLICATE: 1},
        "/uav0/goal": {ns.FOREIGN_PUBLISHER: 1},
        "/uav0/nav": {ns.IMPLAUSIBLE: 1, ns.MALFORMED: 1},
    }
    assert drops.total == 3  # a foreign publisher is not a message
    assert node.logger.lines and "malformed" in node.logger.lines[0]  # the rest is throttled
    assert ns.DropCounter(node).summary_line() == "drops: {}"  # type: ignore[arg-type]


# ============================================================================================
# Planner output (issue 10, 8): one rule, used by the graph's nodes and the pipeline
# ============================================================================================


@pytest.mark.parametrize(("check", "value", "message"), [
    (check_goal, [np.nan, 0.0, 0.0], "path planner goal: non-finite"),
    (check_goal, np.zeros(2), r"shape \(3,\), got shape \(2,\)"),
    (check_goal, np.zeros((1, 3)), r"got shape \(1, 3\)"),
    (check_goal, "north", "not an array of numbers"),
    (check_goal, None, r"got shape \(\)"),
    (check_pointing, [0.0, math.inf, 0.0], "gimbal manager point of interest: non-finite"),
    (check_pointing, [0.0, 1e300, 0.0], "beyond"),
])
def test_bad_planner_output_is_refused_with_a_named_error(check: Any, value: Any, message: str) -> None:
    with pytest.raises(PlannerOutputError, match=message):
        check(value)


def test_good_planner_output_passes_as_the_same_array() -> None:
    p = np.array([10.0, -20.0, 0.0])
    assert check_goal(p) is p and check_pointing(p) is p
    assert np.array_equal(check_goal([1, 2, 3]), [1.0, 2.0, 3.0])


@pytest.mark.parametrize("planner", ["NanGoalPlanner", "WrongShapeGoalPlanner"])
def test_the_pipeline_refuses_bad_planner_output_as_the_graph_does(planner: str) -> None:
    """The in-process pipeline stops with the same named error as the graph's planner node."""
    from uav_geoloc_sim.pipeline import run_pipeline
    from uav_geoloc_sim.scenario import load_scenario

    with pytest.raises(PlannerOutputError, match="path planner goal"):
        run_pipeline(load_scenario("paper"), 1, f"test_hostile_graph:{planner}", duration_s=2.0)


def test_the_names_the_graph_tests_spell_out_are_the_librarys() -> None:
    import test_hostile_graph as g

    from uav_msgs_py import node_runner
    from uav_msgs_py import node_support as ns
    from uav_msgs_py import stepping as st

    assert (g.MALFORMED, g.IMPLAUSIBLE, g.FOREIGN_PUBLISHER) == (ns.MALFORMED, ns.IMPLAUSIBLE, ns.FOREIGN_PUBLISHER)
    assert (g.DUPLICATE, g.FUTURE, g.STALE) == (st.DUPLICATE, st.FUTURE, st.STALE)
    assert (g.DROPS_PREFIX, g.EXIT_BAD_OUTPUT) == (ns.DROPS_PREFIX, node_runner.EXIT_BAD_OUTPUT)
