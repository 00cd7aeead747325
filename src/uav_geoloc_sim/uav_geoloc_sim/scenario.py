"""Scenario files: YAML in, frozen dataclasses out, every value checked before anything runs.

A scenario is named (``paper``, ``ideal``, ``team2``, ``team3``: the files shipped in
``uav_geoloc_sim/scenarios``) or given as a path.  Every key of the required sections is
required and every unknown key is refused, so a typo cannot silently fall back to a default;
each numeric value is checked against its allowed range and
the error names the key, the value (its ``repr`` cut to :data:`MAX_VALUE_REPR` characters) and
the range.  Every range is finite: the upper bounds are physical limits well past any sensible
value, so no value can overflow the filter or run forever.

Two sections are optional, and so is every key inside them (each has the documented default);
unknown keys are refused there too, so a misspelt key is still an error, never a default:

* ``uavs``: the team.  Left out, the scenario flies one aircraft, ``uav0``, exactly as ``uav``
  and ``camera`` say, from the origin with a random heading (what every scenario did before
  teams).  A count ``uavs: 3`` flies that many such aircraft (``uav0``, ``uav1``, ...), all from
  the origin.  A list gives one mapping per aircraft with any of ``name`` (default ``uav<k>``),
  ``north_m``, ``east_m`` (start, default 0), ``heading_deg`` (default: random, drawn from that
  aircraft's kinematics stream), any key of ``uav`` (e.g. ``altitude_m``; default: the ``uav``
  section's value) and a ``camera`` mapping with any key of ``camera`` (default: the ``camera``
  section's value).  See :class:`AircraftConfig`.
* ``comms``: the link between aircraft (:class:`CommsConfig`): ``range_m`` (default unlimited;
  ``null`` says unlimited too), ``drop_probability`` (default 0), ``latency_frames`` (default 0).

The YAML is read by a loader that refuses what a scenario never needs and a hostile file
uses: anchors and aliases (a 3 KB "billion laughs" file expands to gigabytes), duplicate keys
(the last would silently win), nesting deeper than :data:`MAX_YAML_DEPTH` and files larger
than :data:`MAX_FILE_BYTES`.
"""

from __future__ import annotations

import math
import reprlib
from dataclasses import MISSING, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from uav_msgs_py.geometry.camera import CameraModel

#: Longest run a scenario may ask for (s): 10^7 s, about 116 days; the world node uses it too.
MAX_DURATION_S = 1e7
#: Largest scenario file read (bytes).
MAX_FILE_BYTES = 1 << 20
#: Deepest nesting of YAML collections accepted (a scenario needs 2).
MAX_YAML_DEPTH = 20
#: Longest ``repr`` of a value quoted in an error message (characters).
MAX_VALUE_REPR = 60
#: Most aircraft a scenario may fly.
MAX_UAVS = 64


class ScenarioError(ValueError):
    """A scenario file or value is not acceptable; the message names the key and the range."""


_REPR = reprlib.Repr()  # Python 3.11: limits are attributes, not constructor arguments
_REPR.maxlevel = 2
_REPR.maxtuple = _REPR.maxlist = _REPR.maxarray = _REPR.maxdict = 4
_REPR.maxset = _REPR.maxfrozenset = _REPR.maxdeque = 4
_REPR.maxstring = _REPR.maxlong = _REPR.maxother = MAX_VALUE_REPR


def short_repr(value: Any) -> str:
    """The ``repr`` of ``value`` for an error message, bounded in length and in work.

    Args:
        value: anything parsed from YAML (possibly huge or deeply nested).

    Returns:
        At most about :data:`MAX_VALUE_REPR` characters; containers are cut after a few
        elements and two levels, so the cost does not grow with the value.
    """
    text = _REPR.repr(value)
    return text if len(text) <= MAX_VALUE_REPR else text[:MAX_VALUE_REPR - 3] + "..."


def _rng(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
         hi_open: bool = False, integer: bool = False, unit: str = "", default: Any = MISSING) -> Any:
    return field(default=default, metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open,
                                            "integer": integer, "unit": unit})


@dataclass(frozen=True)
class TargetsConfig:
    """Section ``targets``: how many targets, how they move and where (every key required)."""
    count: int = _rng(1, 10000, integer=True)
    speed_mps: float = _rng(0.0, 100.0, unit="m/s")
    turn_angle_deg: float = _rng(0.0, 180.0, unit="deg")
    turn_interval_min_s: float = _rng(0.0, 1e6, lo_open=True, unit="s")
    turn_interval_max_s: float = _rng(0.0, 1e6, lo_open=True, unit="s")
    area_half_width_m: float = _rng(0.0, 1e6, lo_open=True, unit="m")


@dataclass(frozen=True)
class UavConfig:
    """Section ``uav``: the aircraft's speed, altitude and the coordinated-turn autopilot of Eqs. (15)-(16)."""
    speed_mps: float = _rng(0.0, 100.0, lo_open=True, unit="m/s")
    altitude_m: float = _rng(0.0, 10000.0, lo_open=True, unit="m")
    bank_limit_deg: float = _rng(0.0, 90.0, lo_open=True, hi_open=True, unit="deg")
    roll_gain_per_s: float = _rng(0.0, 100.0, lo_open=True, unit="1/s")
    course_gain: float = _rng(0.0, 100.0, lo_open=True, unit="rad/rad")


@dataclass(frozen=True)
class CameraConfig:
    """Section ``camera``: the pinhole camera (field of view, image size, range, pixel noise)."""
    fov_deg: float = _rng(0.0, 180.0, lo_open=True, hi_open=True, unit="deg")
    width_px: int = _rng(1, 16384, integer=True, unit="px")
    height_px: int = _rng(1, 16384, integer=True, unit="px")
    range_m: float = _rng(1.0, 1e5, unit="m")
    pixel_sigma_px: float = _rng(0.0, 100.0, unit="px")

    def model(self) -> CameraModel:
        """The :class:`~uav_msgs_py.geometry.camera.CameraModel` these values describe."""
        return CameraModel(fov_rad=math.radians(self.fov_deg), width_px=self.width_px,
                           height_px=self.height_px, range_m=self.range_m,
                           pixel_sigma_px=self.pixel_sigma_px)


@dataclass(frozen=True)
class GimbalConfig:
    """Section ``gimbal``: the P loop of Eq. (6) and the blind time of a pose change."""
    gain_per_s: float = _rng(0.0, 1000.0, lo_open=True, unit="1/s")
    slew_time_s: float = _rng(0.0, 60.0, unit="s")
    slew_threshold_fov_fraction: float = _rng(0.0, 100.0, unit="")


@dataclass(frozen=True)
class NavigationConfig:
    """Section ``navigation``: GPS (Gauss-Markov) and attitude and encoder noise of the UAV's own state."""
    gps_sigma_m: float = _rng(0.0, 100.0, unit="m")
    gps_sigma_down_m: float = _rng(0.0, 100.0, unit="m")
    gps_tau_s: float = _rng(0.0, 1e6, lo_open=True, unit="s")
    gps_rate_hz: float = _rng(0.0, 1000.0, lo_open=True, unit="Hz")
    roll_sigma_deg: float = _rng(0.0, 90.0, unit="deg")
    pitch_sigma_deg: float = _rng(0.0, 90.0, unit="deg")
    yaw_sigma_deg: float = _rng(0.0, 180.0, unit="deg")
    gimbal_encoder_sigma_deg: float = _rng(0.0, 90.0, unit="deg")


@dataclass(frozen=True)
class TrackerConfig:
    """Section ``tracker``: the EKF's process noise, measurement floor and cue covariance."""
    q_velocity: float = _rng(0.0, 100.0, unit="(m/s)^2/s")
    q_range: float = _rng(0.0, 1e4, unit="m^2/s")
    measurement_floor_m: float = _rng(1e-6, 100.0, unit="m")
    cue_position_sigma_m: float = _rng(0.0, 1e5, lo_open=True, unit="m")
    cue_velocity_sigma_mps: float = _rng(0.0, 1000.0, lo_open=True, unit="m/s")


@dataclass(frozen=True)
class DecisionConfig:
    """Section ``decision``: how often the gimbal manager and path planner decide."""
    period_s: float = _rng(0.0, 3600.0, lo_open=True, unit="s")


@dataclass(frozen=True)
class CommsConfig:
    """The simulated link between aircraft: section ``comms``, optional, every key optional.

    Attributes:
        range_m: link range, the 3-D distance between two aircraft beyond which nothing is
            heard, m; ``inf`` (unlimited) when left out or ``null``.
        drop_probability: probability that one message of one aircraft to another is lost, per
            message per frame, independently.
        latency_frames: frames between sending and delivery (0: heard in the frame it is sent).
    """

    range_m: float = _rng(1.0, 1e7, unit="m", default=math.inf)
    drop_probability: float = _rng(0.0, 1.0, unit="", default=0.0)
    latency_frames: int = _rng(0, 10000, integer=True, unit="frames", default=0)

    @property
    def perfect(self) -> bool:
        """Whether every message arrives at once (unlimited range, no drops, no latency)."""
        return math.isinf(self.range_m) and self.drop_probability == 0.0 and self.latency_frames == 0


@dataclass(frozen=True)
class AircraftConfig:
    """One aircraft of the team (an entry of the ``uavs`` list, resolved against ``uav``/``camera``).

    Attributes:
        name: its namespace token (``uav0``: a letter, then letters, digits, ``_``).
        north_m, east_m: start position, NED metres (altitude is ``uav.altitude_m``).
        heading_deg: start heading, deg from north; ``None`` draws it uniformly from the
            aircraft's kinematics stream (as the single UAV always did).
        uav: its kinematics (the ``uav`` section with this aircraft's values applied).
        camera: its camera (the ``camera`` section with this aircraft's values applied).
    """

    name: str = "uav0"
    north_m: float = _rng(-1e6, 1e6, unit="m", default=0.0)
    east_m: float = _rng(-1e6, 1e6, unit="m", default=0.0)
    heading_deg: float | None = _rng(-180.0, 180.0, unit="deg", default=None)
    uav: UavConfig = field(default=None)  # type: ignore[assignment]
    camera: CameraConfig = field(default=None)  # type: ignore[assignment]


#: The keys of one ``uavs`` list entry besides the ``uav`` section's keys and ``camera``.
_AIRCRAFT_KEYS = ("name", "north_m", "east_m", "heading_deg")

_SECTIONS: dict[str, type] = {
    "targets": TargetsConfig,
    "uav": UavConfig,
    "camera": CameraConfig,
    "gimbal": GimbalConfig,
    "navigation": NavigationConfig,
    "tracker": TrackerConfig,
    "decision": DecisionConfig,
}


@dataclass(frozen=True)
class Scenario:
    """One complete scenario; see ``scenarios/paper.yaml`` for every value's source."""

    name: str
    duration_s: float = _rng(0.0, MAX_DURATION_S, lo_open=True, unit="s")
    frame_rate_hz: float = _rng(0.0, 1000.0, lo_open=True, unit="Hz")
    substeps: int = _rng(1, 1000, integer=True)
    targets: TargetsConfig = field(default=None)  # type: ignore[assignment]
    uav: UavConfig = field(default=None)  # type: ignore[assignment]
    camera: CameraConfig = field(default=None)  # type: ignore[assignment]
    gimbal: GimbalConfig = field(default=None)  # type: ignore[assignment]
    navigation: NavigationConfig = field(default=None)  # type: ignore[assignment]
    tracker: TrackerConfig = field(default=None)  # type: ignore[assignment]
    decision: DecisionConfig = field(default=None)  # type: ignore[assignment]
    #: The team as the file gives it; empty: one aircraft as ``uav`` and ``camera`` say (use
    #: :attr:`aircraft`, which resolves that).
    uavs: tuple[AircraftConfig, ...] = ()
    comms: CommsConfig = field(default_factory=CommsConfig)

    @property
    def aircraft(self) -> tuple[AircraftConfig, ...]:
        """Every aircraft of the run (at least one): ``uavs``, or ``uav0`` from ``uav``/``camera``."""
        return self.uavs or (AircraftConfig(uav=self.uav, camera=self.camera),)

    @property
    def n_uavs(self) -> int:
        """How many aircraft fly."""
        return len(self.aircraft)

    @property
    def uav_names(self) -> tuple[str, ...]:
        """The aircraft's namespace tokens, in team order (``('uav0',)`` for one UAV)."""
        return tuple(a.name for a in self.aircraft)

    def for_uav(self, k: int) -> Scenario:
        """The scenario as aircraft ``k`` sees it: its ``uav`` and ``camera``, itself the only aircraft.

        The builders of one aircraft's cores (:mod:`uav_geoloc_sim.components`) take this.

        Raises:
            IndexError: for ``k`` outside ``0 .. n_uavs - 1``.
        """
        team = self.aircraft
        if not 0 <= k < len(team):
            raise IndexError(f"aircraft index {k} out of range: the scenario flies {len(team)}")
        a = team[k]
        out: Scenario = _replace(self, uav=a.uav, camera=a.camera, uavs=(a,) if self.uavs else ())
        return out

    @property
    def dt_s(self) -> float:
        """The frame period Ts."""
        return 1.0 / self.frame_rate_hz

    @property
    def n_frames(self) -> int:
        """Frames of one run, ``round(duration_s * frame_rate_hz)`` (at least 1)."""
        return int(round(self.duration_s * self.frame_rate_hz))

    def with_duration(self, duration_s: float) -> Scenario:
        """The same scenario, run for another duration (checked like a file value)."""
        _check_number("duration_s", duration_s, _meta(Scenario, "duration_s"))
        out: Scenario = _replace(self, duration_s=float(duration_s))
        _check_consistency(out)
        return out


def _replace(obj: Any, **changes: Any) -> Any:
    import dataclasses

    return dataclasses.replace(obj, **changes)


def _meta(cls: type, name: str) -> dict[str, Any]:
    for f in fields(cls):
        if f.name == name:
            return dict(f.metadata)
    raise KeyError(name)


def _describe_range(m: dict[str, Any]) -> str:
    lo, hi = m["lo"], m["hi"]
    left = "(" if m["lo_open"] or lo is None else "["
    right = ")" if m["hi_open"] or hi is None else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    kind = "an integer" if m["integer"] else "a number"
    unit = f" {m['unit']}" if m["unit"] else ""
    return f"{kind} in {left}{lo_s}, {hi_s}{right}{unit}"


def _check_number(key: str, value: Any, m: dict[str, Any]) -> float | int:
    allowed = _describe_range(m)
    shown = short_repr(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"scenario key '{key}': value {shown} is not numeric; allowed: {allowed}")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond float range, e.g. 10**400
        v = math.inf
    if m["integer"] and math.isfinite(v) and not v.is_integer():
        raise ScenarioError(f"scenario key '{key}': value {shown} is not an integer; allowed: {allowed}")
    lo, hi = m["lo"], m["hi"]
    bad = (not math.isfinite(v)
           or (lo is not None and (v < lo or (m["lo_open"] and v == lo)))
           or (hi is not None and (v > hi or (m["hi_open"] and v == hi))))
    if bad:
        raise ScenarioError(f"scenario key '{key}': value {shown} is out of range; allowed: {allowed}")
    return int(v) if m["integer"] else v


def _build(cls: type, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ScenarioError(
            f"scenario key '{prefix.rstrip('.') or '<top>'}': expected a mapping, got {short_repr(data)}")
    names = [f.name for f in fields(cls)]
    _refuse_unknown(data, names, prefix)
    optional = _OPTIONAL_SECTIONS if cls is Scenario else ()
    missing = [n for n in names if n not in data and n not in optional]
    if missing:
        raise ScenarioError(f"scenario key '{prefix}{missing[0]}': missing (every key is required)")
    values: dict[str, Any] = {}
    for f in fields(cls):
        key = prefix + f.name
        if f.name in optional:
            continue  # built by _build_team once the required sections are
        if f.name in _SECTIONS and cls is Scenario:
            values[f.name] = _build(_SECTIONS[f.name], data[f.name], key + ".")
        elif f.name == "name":
            if not isinstance(data["name"], str) or not data["name"]:
                raise ScenarioError(
                    f"scenario key 'name': value {short_repr(data['name'])} is not a non-empty string")
            values["name"] = data["name"]
        else:
            values[f.name] = _check_number(key, data[f.name], dict(f.metadata))
    return cls(**values)


#: The sections a scenario may leave out (module docstring).
_OPTIONAL_SECTIONS = ("uavs", "comms")


def _refuse_unknown(data: dict[Any, Any], names: list[str], prefix: str) -> None:
    unknown = sorted((k for k in data if k not in names), key=str)
    if unknown:
        raise ScenarioError(
            f"scenario key '{prefix}{short_repr(unknown[0]).strip(chr(39))}': unknown key; allowed keys here: {', '.join(names)}")


def _build_partial(cls: type, data: Any, prefix: str, base: Any) -> Any:
    """``base`` (a section) with the keys ``data`` gives checked and applied; every key optional."""
    if not isinstance(data, dict):
        raise ScenarioError(
            f"scenario key '{prefix.rstrip('.')}': expected a mapping, got {short_repr(data)}")
    _refuse_unknown(data, [f.name for f in fields(cls)], prefix)
    changes = {f.name: _check_number(prefix + f.name, data[f.name], dict(f.metadata))
               for f in fields(cls) if f.name in data}
    return _replace(base, **changes)


def _build_comms(data: Any) -> CommsConfig:
    if data is None:
        return CommsConfig()
    if isinstance(data, dict) and "range_m" in data and data["range_m"] is None:
        data = {k: v for k, v in data.items() if k != "range_m"}  # null: unlimited, the default
    out: CommsConfig = _build_partial(CommsConfig, data, "comms.", CommsConfig())
    return out


#: The camera values every aircraft of a team must share: a receiving tracker turns a sender's
#: pixel offsets into lines of sight, and sets their noise, with its own camera model.
_SHARED_CAMERA_KEYS = ("fov_deg", "width_px", "height_px", "pixel_sigma_px")


def _build_aircraft(entry: Any, k: int, base_uav: UavConfig, base_camera: CameraConfig) -> AircraftConfig:
    prefix = f"uavs[{k}]."
    if not isinstance(entry, dict):
        raise ScenarioError(f"scenario key 'uavs[{k}]': expected a mapping, got {short_repr(entry)}")
    uav_keys = [f.name for f in fields(UavConfig)]
    _refuse_unknown(entry, [*_AIRCRAFT_KEYS, *uav_keys, "camera"], prefix)
    name = entry.get("name", f"uav{k}")
    if not isinstance(name, str):
        raise ScenarioError(f"scenario key '{prefix}name': value {short_repr(name)} is not a string")
    from uav_msgs_py.graph import check_uav

    try:
        check_uav(name)
    except ValueError as exc:
        raise ScenarioError(f"scenario key '{prefix}name': {exc}") from None
    start: dict[str, Any] = {}
    for n in ("north_m", "east_m", "heading_deg"):
        if n in entry and not (n == "heading_deg" and entry[n] is None):
            start[n] = _check_number(prefix + n, entry[n], _meta(AircraftConfig, n))
    uav = _build_partial(UavConfig, {n: entry[n] for n in uav_keys if n in entry}, prefix, base_uav)
    camera = _build_partial(CameraConfig, entry["camera"], prefix + "camera.", base_camera) \
        if "camera" in entry else base_camera
    return AircraftConfig(name=name, uav=uav, camera=camera, **start)


def _build_team(data: Any, base_uav: UavConfig, base_camera: CameraConfig) -> tuple[AircraftConfig, ...]:
    """The ``uavs`` section: absent (``()``), a count, or a list of aircraft (module docstring)."""
    if data is None:
        return ()
    meta = {"lo": 1, "hi": MAX_UAVS, "lo_open": False, "hi_open": False, "integer": True, "unit": "aircraft"}
    if not isinstance(data, list):
        count = _check_number("uavs", data, meta)
        return tuple(AircraftConfig(name=f"uav{k}", uav=base_uav, camera=base_camera) for k in range(int(count)))
    if not 1 <= len(data) <= MAX_UAVS:
        raise ScenarioError(f"scenario key 'uavs': a list of {len(data)} aircraft; allowed: 1 to {MAX_UAVS}")
    team = tuple(_build_aircraft(e, k, base_uav, base_camera) for k, e in enumerate(data))
    names = [a.name for a in team]
    for k, n in enumerate(names):
        if n in names[:k]:
            raise ScenarioError(f"scenario key 'uavs[{k}].name': value {n!r} is used twice; names must differ")
    for k, a in enumerate(team[1:], start=1):
        for key in _SHARED_CAMERA_KEYS:
            if getattr(a.camera, key) != getattr(team[0].camera, key):
                raise ScenarioError(
                    f"scenario key 'uavs[{k}].camera.{key}': value {getattr(a.camera, key)!r} differs from "
                    f"uavs[0]'s {getattr(team[0].camera, key)!r}; the aircraft of a team must share the "
                    f"camera's {', '.join(_SHARED_CAMERA_KEYS)} (a receiver reads a sender's pixels with "
                    f"its own camera model); range_m may differ")
    return team


def _check_consistency(s: Scenario) -> None:
    if s.duration_s * s.frame_rate_hz < 0.5:
        raise ScenarioError(
            f"scenario key 'duration_s': value {s.duration_s!r} is shorter than one frame "
            f"(1 / frame_rate_hz = {s.dt_s:g} s); allowed: at least one frame")
    t = s.targets
    if t.turn_interval_min_s > t.turn_interval_max_s:
        raise ScenarioError(
            f"scenario key 'targets.turn_interval_min_s': value {t.turn_interval_min_s!r} exceeds "
            f"targets.turn_interval_max_s = {t.turn_interval_max_s!r}; allowed: at most the maximum")
    if s.uav.speed_mps <= t.speed_mps:
        raise ScenarioError(
            f"scenario key 'uav.speed_mps': value {s.uav.speed_mps!r} must exceed targets.speed_mps = "
            f"{t.speed_mps!r} (the paper's UAV is faster than its targets)")
    for k, a in enumerate(s.uavs):
        if a.uav.speed_mps <= t.speed_mps:
            raise ScenarioError(
                f"scenario key 'uavs[{k}].speed_mps': value {a.uav.speed_mps!r} must exceed targets.speed_mps = "
                f"{t.speed_mps!r} (the paper's UAV is faster than its targets)")


def scenario_from_dict(data: Any) -> Scenario:
    """Validate a parsed scenario mapping and build the frozen :class:`Scenario`.

    Raises:
        ScenarioError: naming the first unknown, missing or out-of-range key.
    """
    s: Scenario = _build(Scenario, data, "")
    s = _replace(s, uavs=_build_team(data.get("uavs"), s.uav, s.camera), comms=_build_comms(data.get("comms")))
    _check_consistency(s)
    # every node of the graph accepts what this scenario gives it (one range per value: a
    # scenario that loads never fails later in a node's parameter check), for every aircraft
    from uav_geoloc_sim.params import check_node_parameters

    for k in range(s.n_uavs):
        check_node_parameters(s.for_uav(k))
    return s


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    root = resources.files("uav_geoloc_sim") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name (``paper``, ``ideal``) or a YAML file by path.

    Raises:
        ScenarioError: for an unknown name, an unreadable file, bad YAML or a bad value.
    """
    text: str
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        try:
            text = p.read_text()
        except OSError as exc:
            raise ScenarioError(f"cannot read scenario file {str(p)!r}: {exc}") from exc
    else:
        res = resources.files("uav_geoloc_sim") / "scenarios" / f"{name_or_path}.yaml"
        if not res.is_file():
            raise ScenarioError(
                f"unknown scenario {str(name_or_path)!r}; shipped: {', '.join(builtin_scenarios())}, "
                "or give a path to a .yaml file")
        text = res.read_text()
    return scenario_from_dict(parse_yaml(text, str(name_or_path)))


class _StrictLoader(yaml.SafeLoader):  # type: ignore[misc]  # PyYAML ships no stubs: SafeLoader is Any
    """PyYAML's safe loader without aliases and duplicate keys, and with bounded nesting."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.MarkedYAMLError("while composing the scenario", None,
                                       "aliases (*name) are not allowed in a scenario", event.start_mark)
        depth = getattr(self, "_depth", 0) + 1
        if depth > MAX_YAML_DEPTH:
            raise yaml.MarkedYAMLError("while composing the scenario", None,
                                       f"nesting deeper than {MAX_YAML_DEPTH} levels",
                                       self.peek_event().start_mark)
        self._depth = depth
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth = depth - 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: the base class reports it
                break
            if duplicate:
                raise yaml.MarkedYAMLError("while reading a mapping", node.start_mark,
                                           f"duplicate key {short_repr(key)}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str, what: str = "<text>") -> Any:
    """Parse a scenario's YAML text with the strict loader (see the module docstring).

    Args:
        text: the file's contents.
        what: the file's name or path, for messages.

    Returns:
        The parsed mapping (not yet validated: see :func:`scenario_from_dict`).

    Raises:
        ScenarioError: for a file over :data:`MAX_FILE_BYTES`, bad YAML, an alias, a duplicate
            key or nesting deeper than :data:`MAX_YAML_DEPTH`.
    """
    if len(text) > MAX_FILE_BYTES:
        raise ScenarioError(f"scenario {what!r} is {len(text)} bytes; allowed: at most {MAX_FILE_BYTES}")
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = exc.problem or exc.context or "unreadable"
        raise ScenarioError(f"scenario {what!r} is not valid YAML: {where}{problem[:200]}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"scenario {what!r} is not valid YAML: {str(exc)[:200]}") from None
    except RecursionError:
        raise ScenarioError(f"scenario {what!r} is nested too deeply") from None
