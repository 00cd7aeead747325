"""Scenario files: the shipped ones load; every kind of bad value is refused with its message."""

import copy

import pytest
import yaml

from uav_geoloc_sim.scenario import ScenarioError, builtin_scenarios, load_scenario, scenario_from_dict


def _paper_dict():
    from importlib import resources

    return yaml.safe_load((resources.files("uav_geoloc_sim") / "scenarios" / "paper.yaml").read_text())


def test_shipped_scenarios_load():
    assert {"paper", "ideal"} <= set(builtin_scenarios())
    p, i = load_scenario("paper"), load_scenario("ideal")
    assert p.targets.count == 5 and p.uav.speed_mps == 13.0 and p.camera.range_m == 250.0
    assert p.dt_s == pytest.approx(0.1) and p.n_frames == 1000
    assert i.navigation.gps_sigma_m == 0.0 and i.navigation.yaw_sigma_deg == 0.0
    assert i.camera.pixel_sigma_px == p.camera.pixel_sigma_px


def _with(path, value):
    d = _paper_dict()
    node = d
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return d


_DELETE = object()


@pytest.mark.parametrize("path,value,message", [
    ("targets.bogus", 1.0, r"'targets\.bogus': unknown key"),
    ("camera.fov_deg", _DELETE, r"'camera\.fov_deg': missing"),
    ("targets.speed_mps", -5.0, r"'targets\.speed_mps': value -5\.0 is out of range; allowed: a number in \[0, 100\] m/s"),
    ("camera.fov_deg", 180.0, r"'camera\.fov_deg': value 180\.0 is out of range; allowed: a number in \(0, 180\) deg"),
    ("camera.fov_deg", 0.0, r"'camera\.fov_deg': value 0\.0 is out of range"),
    ("uav.altitude_m", "high", r"'uav\.altitude_m': value 'high' is not numeric"),
    ("targets.count", 2.5, r"'targets\.count': value 2\.5 is not an integer"),
    ("navigation.gps_sigma_m", float("nan"), r"'navigation\.gps_sigma_m': value nan is out of range"),
    ("targets.turn_interval_min_s", 50.0, r"'targets\.turn_interval_min_s': value 50\.0 exceeds"),
])
def test_bad_values_are_refused_with_key_value_and_range(path, value, message):
    d = _with(path, copy.deepcopy(value) if value is not _DELETE else value)
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict(d)


def test_bad_file_and_unknown_name(tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load_scenario("nope")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)
    good = tmp_path / "mine.yaml"
    d = _paper_dict()
    d["targets"]["count"] = 7
    good.write_text(yaml.safe_dump(d))
    assert load_scenario(good).targets.count == 7


def test_duration_override_is_checked():
    with pytest.raises(ScenarioError, match="duration_s"):
        load_scenario("paper").with_duration(-1.0)
