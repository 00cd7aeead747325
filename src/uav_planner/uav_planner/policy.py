"""The decision layer's contract: gimbal managers, path planners, policies and their registry.

A *gimbal manager* chooses where the camera looks (a ground point of interest, NED); a *path
planner* chooses where the UAV flies (a goal point, NED).  A *policy* is one of each, selected
by one name: ``--planner NAME`` everywhere, or ``--planner package.module:Class`` for a user's
class (a :class:`Policy` factory, or a path planner that is paired with the default manager).

Both are policy objects in Stone Soup's sense: ``choose(tracks, nav, t)`` / ``plan(tracks, nav,
poi, t)``, fed the tracker's batched :class:`TrackArrays` and the navigation solution, free to
keep state between calls (the decision period, the target being followed).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from uav_msgs_py.geometry.camera import CameraModel
from uav_msgs_py.geometry.states import NavState, TrackArrays
from uav_msgs_py.params import ros_param
from uav_msgs_py.plausibility import MAX_ABS_POSITION_M
from uav_tracker.ekf_config import EkfConfig, without_negative_info

FloatArray = NDArray[np.float64]


class PolicyError(ValueError):
    """An unknown policy name, or a ``module:Class`` that cannot be loaded or used."""


class PlannerOutputError(ValueError):
    """A gimbal manager or path planner returned what it must not: not a finite NED point of
    shape (3,) within :data:`uav_msgs_py.plausibility.MAX_ABS_POSITION_M` of the origin."""


def _check_output(value: Any, what: str) -> FloatArray:
    try:
        p = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PlannerOutputError(f"{what}: not an array of numbers ({exc}): {value!r:.200}") from None
    if p.shape != (3,):
        raise PlannerOutputError(f"{what}: expected a NED point of shape (3,), got shape {p.shape}")
    coords = p.tolist()  # three numbers: the math module, without numpy's per-call cost
    n, e, d = coords
    if not (math.isfinite(n) and math.isfinite(e) and math.isfinite(d)):
        raise PlannerOutputError(f"{what}: non-finite coordinate in {coords}")
    if not (abs(n) <= MAX_ABS_POSITION_M and abs(e) <= MAX_ABS_POSITION_M and abs(d) <= MAX_ABS_POSITION_M):
        raise PlannerOutputError(f"{what}: coordinate beyond {MAX_ABS_POSITION_M:g} m in {coords}")
    return p


def check_pointing(poi_ned_m: Any) -> FloatArray:
    """What a gimbal manager's ``choose`` returned, checked: the pipeline and the graph's
    gimbal manager node call this on every point of interest (one rule for both).

    Returns:
        The point as a float array of shape (3,) (the same array when it already is one).

    Raises:
        PlannerOutputError: for a wrong shape, a non-finite or an absurdly far coordinate.
    """
    return _check_output(poi_ned_m, "gimbal manager point of interest")


def check_goal(goal_ned_m: Any) -> FloatArray:
    """What a path planner's ``plan`` returned, checked: the pipeline and the graph's path
    planner node call this on every goal (one rule for both).

    Returns:
        The goal as a float array of shape (3,) (the same array when it already is one).

    Raises:
        PlannerOutputError: for a wrong shape, a non-finite or an absurdly far coordinate.
    """
    return _check_output(goal_ned_m, "path planner goal")


@dataclass(frozen=True)
class PlanningContext:
    """What a decision maker knows of the platform (built from the scenario by the caller).

    Attributes:
        camera: the camera model (FOV, range, pixel noise).
        ekf: the tracker's noise model (for predicted covariances and information gains).
        uav_speed_mps: airspeed V_a (Eqs. (21), (23)).
        altitude_m: flight altitude above the ground plane.
        decision_period_s: how often the gimbal manager re-decides.
        slew_time_s: how long a gimbal pose change blinds the camera.
        slew_threshold_rad: the re-aim angle above which a move is a pose change.
        frame_period_s: the sensor's frame period Ts.
        area_half_width_m: the operating area (a square centred on the origin) the targets stay
            in, when known; None when not.
        target_turn_angle_rad: the turn the targets are assumed to make (+- this angle, random
            sign), the scenario's ``targets.turn_angle_deg``: a policy's prior of target motion.
        target_turn_interval_s: the mean time between two turns of a target, the mean of the
            scenario's ``targets.turn_interval_min_s`` and ``turn_interval_max_s``.
    """

    camera: CameraModel  # ROS parameters camera.* (uav_planner.params.CAMERA_SPECS)
    ekf: EkfConfig  # ROS parameters ekf.* (uav_tracker.params.EKF_SPECS)
    # the rest: one ROS parameter each (uav_planner.params), physical bounds of a small UAV
    uav_speed_mps: float = field(metadata=ros_param(
        "uav_speed_mps", "airspeed V_a", "m/s", 0.0, 100.0))
    altitude_m: float = field(metadata=ros_param(
        "altitude_m", "flight altitude above the ground", "m", 0.0, 1.0e4))
    decision_period_s: float = field(metadata=ros_param(
        "decision_period_s", "gimbal re-decision period", "s", 0.0, 3600.0))
    slew_time_s: float = field(metadata=ros_param(
        "slew_time_s", "how long a gimbal pose change blinds the camera", "s", 0.0, 60.0))
    slew_threshold_rad: float = field(metadata=ros_param(
        "slew_threshold_rad", "re-aim angle above which a move is a pose change", "rad", 0.0, math.pi))
    frame_period_s: float = field(metadata=ros_param(
        "frame_period_s", "sensor frame period Ts", "s", 1.0e-3, 10.0))
    area_half_width_m: float | None = field(default=None, metadata=ros_param(
        "area_half_width_m", "half width of the square operating area centred on the origin "
        "(off: unknown)", "m", 0.0, 1.0e5, optional=True))
    # the targets' turn model (the scenario's targets section); defaults: the paper scenario's
    target_turn_angle_rad: float = field(default=math.pi / 2, metadata=ros_param(
        "target_turn_angle_rad", "the turn targets make (+- this angle)", "rad", 0.0, math.pi))
    target_turn_interval_s: float = field(default=30.0, metadata=ros_param(
        "target_turn_interval_s", "mean time between two turns of a target", "s", 1.0e-3, 1.0e6))


class GimbalManager(Protocol):
    """The gimbal-manager half of a policy: where the camera looks."""

    def choose(self, tracks: TrackArrays, nav: NavState, t_s: float) -> FloatArray:
        """The ground point (NED, shape (3,)) the camera should look at now."""
        ...


class PathPlanner(Protocol):
    """The path-planner half of a policy: where the UAV flies."""

    def plan(self, tracks: TrackArrays, nav: NavState, poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        """The point (NED, shape (3,)) the UAV should fly toward now."""
        ...


@dataclass
class Policy:
    """One complete decision layer: a gimbal manager and a path planner under one name.

    ``tracker_options`` are :class:`~uav_tracker.ekf_config.EkfConfig` fields the policy needs set in
    the tracker (e.g. ``maneuver_nis_gate``); empty for the paper's EKF.  Whoever builds the
    tracker (the pipeline, ``run_all`` for the tracker node) applies them.  ``uses_camera``
    False means that no detection ever reaches the tracker (the ``none`` yardsticks); whoever
    runs the sensor honours it.
    """

    name: str
    manager: GimbalManager
    planner: PathPlanner
    tracker_options: dict[str, Any] = field(default_factory=dict)
    uses_camera: bool = True


def ground_point(p_ne_m: FloatArray) -> FloatArray:
    """A point on the ground plane (``d = 0``) in NED."""
    return np.array([float(p_ne_m[0]), float(p_ne_m[1]), 0.0])


class MostUncertainManager:
    """Baseline gimbal manager: look at the track with the largest horizontal covariance trace.

    Every ``decision_period_s`` it picks the track whose ``tr(P_ne)`` is largest; between
    decisions it follows that track's current estimate (small re-aims are free).
    """

    def __init__(self, ctx: PlanningContext) -> None:
        self.ctx = ctx
        self._target_id: int | None = None
        self._next_decision_s = -math.inf

    def choose(self, tracks: TrackArrays, nav: NavState, t_s: float) -> FloatArray:
        """The ground point of the most uncertain track (re-decided every decision period)."""
        if tracks.n == 0:
            return ground_point(nav.p_ned_m[:2])
        if t_s >= self._next_decision_s - 1e-9 or self._target_id not in tracks.ids:
            tr = tracks.P[:, 0, 0] + tracks.P[:, 1, 1]
            self._target_id = int(tracks.ids[int(np.argmax(tr))])
            self._next_decision_s = t_s + self.ctx.decision_period_s
        row = int(np.flatnonzero(tracks.ids == self._target_id)[0])
        return ground_point(tracks.p_ne_m[row])


class FlyToPoiPlanner:
    """Fly toward where the gimbal points (the crude planner of the paper's "Method 1")."""

    def __init__(self, ctx: PlanningContext) -> None:
        self.ctx = ctx

    def plan(self, tracks: TrackArrays, nav: NavState, poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        """Fly to where the camera points."""
        return np.asarray(poi_ned_m, dtype=float).copy()


PolicyFactory = Callable[[PlanningContext], Policy]
_REGISTRY: dict[str, PolicyFactory] = {}
_DEFAULT_MANAGER: list[Callable[[PlanningContext], GimbalManager]] = [MostUncertainManager]


def register(name: str) -> Callable[[PolicyFactory], PolicyFactory]:
    """Decorator: register a policy factory under ``name``."""

    def deco(factory: PolicyFactory) -> PolicyFactory:
        _REGISTRY[name] = factory
        return factory

    return deco


def set_default_manager(factory: Callable[[PlanningContext], GimbalManager]) -> None:
    """The manager paired with a user's planner class given as ``module:Class``."""
    _DEFAULT_MANAGER[0] = factory


@register("baseline")
def _baseline(ctx: PlanningContext) -> Policy:
    """Gimbal at the most uncertain track; the UAV flies toward it."""
    return Policy("baseline", MostUncertainManager(ctx), FlyToPoiPlanner(ctx))


def without_camera(name: str, shadowed: str) -> PolicyFactory:
    """A factory of the policy ``shadowed`` with the camera never used, registered as ``name``.

    The policy keeps the shadowed policy's manager, planner and tracker options, so its tracks
    are predicted from their cues exactly as the shadowed policy's tracker would (without the
    tracker's negative information and its particle estimate, whose particles are weighted by the
    same misses: both need a camera); its ``uses_camera`` is False, so no detection is made.
    """

    def factory(ctx: PlanningContext) -> Policy:
        p = make_policy(shadowed, ctx)
        # no camera, no misses: the tracker's negative information would rule out a footprint
        # nobody looked through
        return Policy(name, p.manager, p.planner, without_negative_info(p.tracker_options), uses_camera=False)

    return factory


# the no-camera yardsticks: ``none`` shadows baseline (the paper's EKF), ``none-holdall`` holdall (its
# tracker options less the negative information and the particle estimate: the same tracker as
# holdall-v4's without a camera)
register("none")(without_camera("none", "baseline"))
register("none-holdall")(without_camera("none-holdall", "holdall"))


class AircraftPolicy:
    """One aircraft's decision layer in a team: its point of interest and goal from its own tracks.

    ``navs`` is every aircraft's navigation solution by team index, as this aircraft knows it
    (its own, and the latest the link delivered of the others).  The in-process team loop
    builds one per aircraft with :func:`make_aircraft_policy`, as a per-aircraft node would.

    Attributes:
        name: the policy name.
        index: the aircraft's team index.
        tracker_options: as :attr:`Policy.tracker_options` (applied to the aircraft's tracker).
        uses_camera: as :attr:`Policy.uses_camera`.
        plan_needs_choose: whether :meth:`plan` reads what :meth:`choose` of the same frame
            left in memory (a path planner node of its own then calls ``choose`` first, so
            that its copy holds the same state as the manager's).
    """

    plan_needs_choose: bool = False

    def __init__(self, name: str, index: int, tracker_options: dict[str, Any] | None = None,
                 uses_camera: bool = True) -> None:
        self.name = name
        self.index = int(index)
        self.tracker_options = dict(tracker_options or {})
        self.uses_camera = uses_camera

    def choose(self, tracks: TrackArrays, navs: Sequence[NavState], t_s: float) -> FloatArray:
        """The ground point (NED, shape (3,)) this aircraft's camera should look at now."""
        raise NotImplementedError

    def plan(self, tracks: TrackArrays, navs: Sequence[NavState], poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        """The point (NED, shape (3,)) this aircraft should fly toward now."""
        raise NotImplementedError


class SoloAircraft(AircraftPolicy):
    """A one-UAV :class:`Policy` flown by one aircraft of a team: it ignores the others' navs.

    The uncoordinated baseline: every aircraft runs the policy on its own (shared) tracks.
    """

    def __init__(self, policy: Policy, index: int) -> None:
        super().__init__(policy.name, index, policy.tracker_options, policy.uses_camera)
        self.policy = policy

    def choose(self, tracks: TrackArrays, navs: Sequence[NavState], t_s: float) -> FloatArray:
        """This aircraft's point of interest, from its own single-UAV manager."""
        return self.policy.manager.choose(tracks, navs[self.index], t_s)

    def plan(self, tracks: TrackArrays, navs: Sequence[NavState], poi_ned_m: FloatArray, t_s: float) -> FloatArray:
        """This aircraft's goal, from its own single-UAV planner."""
        return self.policy.planner.plan(tracks, navs[self.index], poi_ned_m, t_s)


TeamPolicyFactory = Callable[[Sequence[PlanningContext], int], AircraftPolicy]
_TEAM_REGISTRY: dict[str, TeamPolicyFactory] = {}


def register_team(name: str) -> Callable[[TeamPolicyFactory], TeamPolicyFactory]:
    """Decorator: register a team policy factory ``(ctxs, index) -> AircraftPolicy`` under ``name``."""
    def deco(factory: TeamPolicyFactory) -> TeamPolicyFactory:
        _TEAM_REGISTRY[name] = factory
        return factory
    return deco


def team_policy_names() -> list[str]:
    """The names of the coordinated team policies (every other policy flies solo per aircraft)."""
    _load_builtin_policies()
    return sorted(_TEAM_REGISTRY)


def make_aircraft_policy(name: str, ctxs: Sequence[PlanningContext], index: int) -> AircraftPolicy:
    """Aircraft ``index``'s decision layer under the policy ``name``.

    A team policy (:func:`register_team`) is built from every aircraft's context; any other
    name (:func:`make_policy`) is the one-UAV policy built from the aircraft's own context and
    flown solo (:class:`SoloAircraft`).

    Raises:
        PolicyError: for an unknown name.
        IndexError: for an index outside the team.
    """
    _load_builtin_policies()
    if not 0 <= index < len(ctxs):
        raise IndexError(f"aircraft index {index} out of range: {len(ctxs)} contexts")
    if name in _TEAM_REGISTRY:
        return _TEAM_REGISTRY[name](ctxs, index)
    return SoloAircraft(make_policy(name, ctxs[index]), index)


def _load_builtin_policies() -> None:
    # modules that register more policies on import; absent ones are simply not there yet
    for mod in ("uav_planner.paper_policies", "uav_planner.holdall_variants", "uav_planner.team_policies"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


def policy_names() -> list[str]:
    """Every registered policy name."""
    _load_builtin_policies()
    return sorted(set(_REGISTRY) | set(_TEAM_REGISTRY))


def make_policy(name: str, ctx: PlanningContext) -> Policy:
    """Build the policy called ``name``, or load ``package.module:Class``.

    Raises:
        PolicyError: for an unknown name or a class that cannot be imported or used.
    """
    _load_builtin_policies()
    if name in _REGISTRY:
        return _REGISTRY[name](ctx)
    if ":" not in name:
        raise PolicyError(f"unknown planner {name!r}; known: {', '.join(sorted(_REGISTRY))}, "
                          "or package.module:Class")
    mod_name, _, cls_name = name.partition(":")
    try:
        cls = getattr(importlib.import_module(mod_name), cls_name)
    except (ImportError, AttributeError) as exc:
        raise PolicyError(f"cannot load planner {name!r}: {exc}") from exc
    obj = cls(ctx)
    if isinstance(obj, Policy):
        return obj
    if not callable(getattr(obj, "plan", None)):
        raise PolicyError(f"planner {name!r} is neither a Policy nor has a plan(tracks, nav, poi, t) method")
    return Policy(name, _DEFAULT_MANAGER[0](ctx), obj)
