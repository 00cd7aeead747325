"""Scenario files: YAML in, frozen dataclasses out, every value checked before anything runs.

A scenario is named (``paper``, ``ideal``: the files shipped in ``uav_geoloc_sim/scenarios``)
or given as a path.  Every key is required and every unknown key is refused, so a typo cannot
silently fall back to a default; each numeric value is checked against its allowed range and
the error names the key, the value and the range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from uav_msgs_py.geometry.camera import CameraModel


class ScenarioError(ValueError):
    """A scenario file or value is not acceptable; the message names the key and the range."""


def _rng(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
         hi_open: bool = False, integer: bool = False, unit: str = "") -> Any:
    return field(metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open,
                           "integer": integer, "unit": unit})


@dataclass(frozen=True)
class TargetsConfig:
    count: int = _rng(1, 10000, integer=True)
    speed_mps: float = _rng(0.0, 100.0, unit="m/s")
    turn_angle_deg: float = _rng(0.0, 180.0, unit="deg")
    turn_interval_min_s: float = _rng(0.0, None, lo_open=True, unit="s")
    turn_interval_max_s: float = _rng(0.0, None, lo_open=True, unit="s")
    area_half_width_m: float = _rng(0.0, None, lo_open=True, unit="m")


@dataclass(frozen=True)
class UavConfig:
    speed_mps: float = _rng(0.0, 200.0, lo_open=True, unit="m/s")
    altitude_m: float = _rng(0.0, 10000.0, lo_open=True, unit="m")
    bank_limit_deg: float = _rng(0.0, 90.0, lo_open=True, hi_open=True, unit="deg")
    roll_gain_per_s: float = _rng(0.0, None, lo_open=True, unit="1/s")
    course_gain: float = _rng(0.0, None, lo_open=True, unit="rad/rad")


@dataclass(frozen=True)
class CameraConfig:
    fov_deg: float = _rng(0.0, 180.0, lo_open=True, hi_open=True, unit="deg")
    width_px: int = _rng(1, 100000, integer=True, unit="px")
    height_px: int = _rng(1, 100000, integer=True, unit="px")
    range_m: float = _rng(0.0, None, lo_open=True, unit="m")
    pixel_sigma_px: float = _rng(0.0, None, unit="px")

    def model(self) -> CameraModel:
        return CameraModel(fov_rad=math.radians(self.fov_deg), width_px=self.width_px,
                           height_px=self.height_px, range_m=self.range_m,
                           pixel_sigma_px=self.pixel_sigma_px)


@dataclass(frozen=True)
class GimbalConfig:
    gain_per_s: float = _rng(0.0, None, lo_open=True, unit="1/s")
    slew_time_s: float = _rng(0.0, None, unit="s")
    slew_threshold_fov_fraction: float = _rng(0.0, None, unit="")


@dataclass(frozen=True)
class NavigationConfig:
    gps_sigma_m: float = _rng(0.0, None, unit="m")
    gps_sigma_down_m: float = _rng(0.0, None, unit="m")
    gps_tau_s: float = _rng(0.0, None, lo_open=True, unit="s")
    gps_rate_hz: float = _rng(0.0, None, lo_open=True, unit="Hz")
    roll_sigma_deg: float = _rng(0.0, 90.0, unit="deg")
    pitch_sigma_deg: float = _rng(0.0, 90.0, unit="deg")
    yaw_sigma_deg: float = _rng(0.0, 180.0, unit="deg")
    gimbal_encoder_sigma_deg: float = _rng(0.0, 90.0, unit="deg")


@dataclass(frozen=True)
class TrackerConfig:
    q_velocity: float = _rng(0.0, None, unit="(m/s)^2/s")
    q_range: float = _rng(0.0, None, unit="m^2/s")
    measurement_floor_m: float = _rng(0.0, None, lo_open=True, unit="m")
    cue_position_sigma_m: float = _rng(0.0, None, lo_open=True, unit="m")
    cue_velocity_sigma_mps: float = _rng(0.0, None, lo_open=True, unit="m/s")


@dataclass(frozen=True)
class DecisionConfig:
    period_s: float = _rng(0.0, None, lo_open=True, unit="s")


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
    duration_s: float = _rng(0.0, None, lo_open=True, unit="s")
    frame_rate_hz: float = _rng(0.0, 1000.0, lo_open=True, unit="Hz")
    substeps: int = _rng(1, 1000, integer=True)
    targets: TargetsConfig = field(default=None)  # type: ignore[assignment]
    uav: UavConfig = field(default=None)  # type: ignore[assignment]
    camera: CameraConfig = field(default=None)  # type: ignore[assignment]
    gimbal: GimbalConfig = field(default=None)  # type: ignore[assignment]
    navigation: NavigationConfig = field(default=None)  # type: ignore[assignment]
    tracker: TrackerConfig = field(default=None)  # type: ignore[assignment]
    decision: DecisionConfig = field(default=None)  # type: ignore[assignment]

    @property
    def dt_s(self) -> float:
        """The frame period Ts."""
        return 1.0 / self.frame_rate_hz

    @property
    def n_frames(self) -> int:
        return int(round(self.duration_s * self.frame_rate_hz))

    def with_duration(self, duration_s: float) -> Scenario:
        """The same scenario, run for another duration (checked like a file value)."""
        _check_number("duration_s", duration_s, _meta(Scenario, "duration_s"))
        return _replace(self, duration_s=float(duration_s))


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
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"scenario key '{key}': value {value!r} is not numeric; allowed: {allowed}")
    if m["integer"] and not float(value).is_integer():
        raise ScenarioError(f"scenario key '{key}': value {value!r} is not an integer; allowed: {allowed}")
    v = float(value)
    lo, hi = m["lo"], m["hi"]
    bad = (not math.isfinite(v)
           or (lo is not None and (v < lo or (m["lo_open"] and v == lo)))
           or (hi is not None and (v > hi or (m["hi_open"] and v == hi))))
    if bad:
        raise ScenarioError(f"scenario key '{key}': value {value!r} is out of range; allowed: {allowed}")
    return int(v) if m["integer"] else v


def _build(cls: type, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario key '{prefix.rstrip('.') or '<top>'}': expected a mapping, got {data!r}")
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ScenarioError(
            f"scenario key '{prefix}{unknown[0]}': unknown key; allowed keys here: {', '.join(names)}")
    missing = [n for n in names if n not in data]
    if missing:
        raise ScenarioError(f"scenario key '{prefix}{missing[0]}': missing (every key is required)")
    values: dict[str, Any] = {}
    for f in fields(cls):
        key = prefix + f.name
        if f.name in _SECTIONS and cls is Scenario:
            values[f.name] = _build(_SECTIONS[f.name], data[f.name], key + ".")
        elif f.name == "name":
            if not isinstance(data["name"], str) or not data["name"]:
                raise ScenarioError(f"scenario key 'name': value {data['name']!r} is not a non-empty string")
            values["name"] = data["name"]
        else:
            values[f.name] = _check_number(key, data[f.name], dict(f.metadata))
    return cls(**values)


def _check_consistency(s: Scenario) -> None:
    t = s.targets
    if t.turn_interval_min_s > t.turn_interval_max_s:
        raise ScenarioError(
            f"scenario key 'targets.turn_interval_min_s': value {t.turn_interval_min_s!r} exceeds "
            f"targets.turn_interval_max_s = {t.turn_interval_max_s!r}; allowed: at most the maximum")
    if s.uav.speed_mps <= t.speed_mps:
        raise ScenarioError(
            f"scenario key 'uav.speed_mps': value {s.uav.speed_mps!r} must exceed targets.speed_mps = "
            f"{t.speed_mps!r} (the paper's UAV is faster than its targets)")


def scenario_from_dict(data: Any) -> Scenario:
    """Validate a parsed scenario mapping and build the frozen :class:`Scenario`.

    Raises:
        ScenarioError: naming the first unknown, missing or out-of-range key.
    """
    s = _build(Scenario, data, "")
    _check_consistency(s)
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
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"scenario {str(name_or_path)!r} is not valid YAML: {exc}") from exc
    return scenario_from_dict(data)
