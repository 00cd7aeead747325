"""Scenario files: the shipped ones load; every kind of bad value is refused with its message."""

import copy

import pytest
import yaml

from uav_geoloc_sim.scenario import (
    ScenarioError,
    builtin_scenarios,
    load_scenario,
    scenario_from_dict,
)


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


# --- hostile input (issue "hostile input", item 6): each refused in one line, before any work ---

def _paper_yaml() -> str:
    from importlib import resources

    return (resources.files("uav_geoloc_sim") / "scenarios" / "paper.yaml").read_text()


def test_yaml_bomb_is_refused_in_one_short_line(tmp_path):
    # a "billion laughs" file: 3 KB of text, ~10^9 elements once its aliases are expanded
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9)]
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(_paper_yaml().replace("name: paper", "name: paper\n" + "\n".join(lines)))
    with pytest.raises(ScenarioError, match="aliases") as err:
        load_scenario(bomb)
    assert len(str(err.value)) < 400 and "\n" not in str(err.value).strip()


def test_an_expanded_bomb_value_is_quoted_short():
    d = _paper_dict()
    big = ["x"] * 10
    for _ in range(6):
        big = [big] * 10  # shared references: cheap to build, ~10^7 elements when printed
    d["uav"]["altitude_m"] = big
    with pytest.raises(ScenarioError, match=r"'uav\.altitude_m': value .* is not numeric") as err:
        scenario_from_dict(d)
    assert len(str(err.value)) < 300


def test_deep_nesting_is_refused(tmp_path):
    deep = tmp_path / "deep.yaml"
    deep.write_text(_paper_yaml().replace("altitude_m: 100.0", "altitude_m: " + "[" * 5000 + "]" * 5000))
    with pytest.raises(ScenarioError, match="nesting deeper"):
        load_scenario(deep)


def test_duplicate_key_is_refused(tmp_path):
    dup = tmp_path / "dup.yaml"
    dup.write_text(_paper_yaml().replace("  speed_mps: 13.0", "  speed_mps: 13.0\n  speed_mps: 20.0"))
    with pytest.raises(ScenarioError, match="duplicate key 'speed_mps'"):
        load_scenario(dup)


def test_huge_file_is_refused(tmp_path):
    huge = tmp_path / "huge.yaml"
    huge.write_text(_paper_yaml() + "#" * (2 << 20))
    with pytest.raises(ScenarioError, match="bytes; allowed: at most"):
        load_scenario(huge)


@pytest.mark.parametrize("path,value,message", [
    ("uav.altitude_m", 10**400, r"'uav\.altitude_m': value 1000.*\.\.\.0+ is out of range"),
    ("targets.count", 10**400, r"'targets\.count': value .* is out of range"),
    ("duration_s", 1e300, r"'duration_s': value 1e\+300 is out of range; allowed: a number in \(0, 1e\+07\] s"),
    ("duration_s", 0.01, r"'duration_s': value 0\.01 is shorter than one frame"),
    ("tracker.q_velocity", 1e308, r"'tracker\.q_velocity': value 1e\+308 is out of range"),
    ("navigation.gps_tau_s", 1e308, r"'navigation\.gps_tau_s': value 1e\+308 is out of range"),
    ("camera.range_m", float("inf"), r"'camera\.range_m': value inf is out of range"),
])
def test_absurd_values_are_refused(path, value, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict(_with(path, value))


def test_every_numeric_key_has_a_finite_range():
    from dataclasses import fields as dc_fields

    from uav_geoloc_sim import scenario as sc

    for cls in [sc.Scenario, *sc._SECTIONS.values()]:
        for f in dc_fields(cls):
            if "lo" in f.metadata:
                assert f.metadata["lo"] is not None and f.metadata["hi"] is not None, (cls.__name__, f.name)


def test_duration_override_shorter_than_a_frame_is_refused():
    with pytest.raises(ScenarioError, match="shorter than one frame"):
        load_scenario("paper").with_duration(0.01)


def _numeric_keys():
    from dataclasses import fields as dc_fields

    from uav_geoloc_sim import scenario as sc

    out = [(f.name, dict(f.metadata)) for f in dc_fields(sc.Scenario) if "lo" in f.metadata]
    for section, cls in sc._SECTIONS.items():
        out += [(f"{section}.{f.name}", dict(f.metadata)) for f in dc_fields(cls)]
    return out


@pytest.mark.parametrize("path,meta", _numeric_keys())
def test_a_scenario_that_loads_is_accepted_by_every_node(path, meta):
    """One range per value: each key at either end of its range loads and every node's
    parameter specs accept what it derives, or the scenario is refused at load, naming it."""
    from uav_geoloc_sim.params import NODE_PARAMETERS, ekf_parameters, planning_parameters
    from uav_msgs_py.params import read_values

    for end in ("lo", "hi"):
        v = meta[end]
        if meta[f"{end}_open"]:
            v = v * (1 + 1e-9) + 1e-9 if end == "lo" else v * (1 - 1e-9)
        d = _with(path, int(v) if meta["integer"] else float(v))
        try:
            s = scenario_from_dict(d)
        except ScenarioError as exc:
            assert path.split(".")[-1] in str(exc) or "node" in str(exc)
            continue
        read_values(NODE_PARAMETERS["tracker"][4:], ekf_parameters(s))
        read_values(NODE_PARAMETERS["gimbal_manager"][4:], planning_parameters(s))


# --- the team sections (uavs, comms): optional, every key optional, unknown keys refused ---


def test_paper_and_ideal_fly_one_uav_as_before():
    import math

    for name in ("paper", "ideal"):
        s = load_scenario(name)
        assert s.uavs == () and s.n_uavs == 1 and s.uav_names == ("uav0",)
        (a,) = s.aircraft
        assert (a.north_m, a.east_m, a.heading_deg) == (0.0, 0.0, None)
        assert a.uav == s.uav and a.camera == s.camera
        assert s.for_uav(0) == s
        assert math.isinf(s.comms.range_m) and s.comms.drop_probability == 0.0 and s.comms.latency_frames == 0
        assert s.comms.perfect


def test_team_scenarios_are_paper_with_more_aircraft():
    p = load_scenario("paper")
    for name, n in (("team2", 2), ("team3", 3)):
        s = load_scenario(name)
        assert s.n_uavs == n and s.uav_names == tuple(f"uav{k}" for k in range(n))
        assert (s.targets, s.navigation, s.tracker, s.gimbal, s.decision) == (
            p.targets, p.navigation, p.tracker, p.gimbal, p.decision)
        assert all(a.uav == p.uav and a.camera == p.camera and a.heading_deg is None for a in s.aircraft)
        starts = {(a.north_m, a.east_m) for a in s.aircraft}
        assert len(starts) == n  # nobody starts on top of another
        assert s.comms.perfect
        assert s.for_uav(n - 1).uavs == (s.aircraft[n - 1],)
    assert {(a.north_m, a.east_m) for a in load_scenario("team2").aircraft} == {(0.0, -125.0), (0.0, 125.0)}


@pytest.mark.parametrize("key,value", [("fov_deg", 40.0), ("width_px", 320), ("pixel_sigma_px", 3.0)])
def test_a_team_refuses_a_camera_its_receivers_would_misread(key, value):
    d = _paper_dict()
    d["uavs"] = [{}, {"camera": {key: value}}]
    with pytest.raises(ScenarioError, match=rf"uavs\[1\]\.camera\.{key}.*must share"):
        scenario_from_dict(d)
    d["uavs"] = [{"camera": {key: value}}]  # one aircraft: nobody reads its pixels but itself
    assert getattr(scenario_from_dict(d).aircraft[0].camera, key) == value


def test_uavs_as_a_count_and_as_a_list_with_overrides():
    d = _paper_dict()
    d["uavs"] = 3
    s = scenario_from_dict(d)
    assert s.uav_names == ("uav0", "uav1", "uav2")
    assert all(a.uav == s.uav and (a.north_m, a.east_m) == (0.0, 0.0) for a in s.aircraft)
    d["uavs"] = [{}, {"name": "scout", "north_m": 50.0, "east_m": -20.0, "heading_deg": 90.0,
                      "altitude_m": 120.0, "camera": {"range_m": 300.0}}]
    s = scenario_from_dict(d)
    a0, a1 = s.aircraft
    assert a0.name == "uav0" and a0.uav == s.uav and a0.camera == s.camera
    assert (a1.name, a1.north_m, a1.east_m, a1.heading_deg) == ("scout", 50.0, -20.0, 90.0)
    assert a1.uav.altitude_m == 120.0 and a1.uav.speed_mps == s.uav.speed_mps
    assert a1.camera.range_m == 300.0 and a1.camera.fov_deg == s.camera.fov_deg
    v = s.for_uav(1)
    assert v.uav == a1.uav and v.camera == a1.camera and v.n_uavs == 1
    with pytest.raises(IndexError):
        s.for_uav(2)


def test_comms_keys_are_optional_and_null_range_is_unlimited():
    d = _paper_dict()
    d["comms"] = {"drop_probability": 0.5}
    c = scenario_from_dict(d).comms
    assert c.drop_probability == 0.5 and c.latency_frames == 0 and c.range_m == float("inf") and not c.perfect
    d["comms"] = {"range_m": None, "latency_frames": 3}
    c = scenario_from_dict(d).comms
    assert c.range_m == float("inf") and c.latency_frames == 3
    d["comms"] = {"range_m": 400}
    assert scenario_from_dict(d).comms.range_m == 400.0


@pytest.mark.parametrize("key,value,message", [
    ("uavs", 0, r"'uavs': value 0 is out of range; allowed: an integer in \[1, 64\]"),
    ("uavs", 65, r"'uavs': value 65 is out of range"),
    ("uavs", 2.5, r"'uavs': value 2\.5 is not an integer"),
    ("uavs", "two", r"'uavs': value 'two' is not numeric"),
    ("uavs", [], r"'uavs': a list of 0 aircraft; allowed: 1 to 64"),
    ("uavs", [{"bogus": 1}], r"'uavs\[0\]\.bogus': unknown key; allowed keys here: name, north_m"),
    ("uavs", [{}, {"camera": {"fov": 1}}], r"'uavs\[1\]\.camera\.fov': unknown key"),
    ("uavs", [{"north_m": 1e7}], r"'uavs\[0\]\.north_m': value 10000000\.0 is out of range"),
    ("uavs", [{"heading_deg": 270.0}], r"'uavs\[0\]\.heading_deg': value 270\.0 is out of range"),
    ("uavs", [{"altitude_m": -5.0}], r"'uavs\[0\]\.altitude_m': value -5\.0 is out of range"),
    ("uavs", [{"speed_mps": 4.0}], r"'uavs\[0\]\.speed_mps': value 4\.0 must exceed targets\.speed_mps"),
    ("uavs", [{"camera": {"fov_deg": 180.0}}], r"'uavs\[0\]\.camera\.fov_deg': value 180\.0 is out of range"),
    ("uavs", [{"name": "a/b"}], r"'uavs\[0\]\.name': UAV namespace must match"),
    ("uavs", [{"name": 3}], r"'uavs\[0\]\.name': value 3 is not a string"),
    ("uavs", [{}, {"name": "uav0"}], r"'uavs\[1\]\.name': value 'uav0' is used twice"),
    ("uavs", [1.0], r"'uavs\[0\]': expected a mapping"),
    ("comms", {"range": 100.0}, r"'comms\.range': unknown key; allowed keys here: range_m, drop_probability"),
    ("comms", {"range_m": float("inf")}, r"'comms\.range_m': value inf is out of range; allowed: a number in \[1, 1e\+07\] m"),
    ("comms", {"drop_probability": 1.5}, r"'comms\.drop_probability': value 1\.5 is out of range"),
    ("comms", {"latency_frames": -1}, r"'comms\.latency_frames': value -1 is out of range"),
    ("comms", {"latency_frames": 0.5}, r"'comms\.latency_frames': value 0\.5 is not an integer"),
    ("comms", [1], r"'comms': expected a mapping"),
])
def test_bad_team_values_are_refused(key, value, message):
    d = _paper_dict()
    d[key] = copy.deepcopy(value)
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict(d)


def test_every_team_numeric_key_has_a_finite_range():
    from dataclasses import fields as dc_fields

    from uav_geoloc_sim import scenario as sc

    for cls in (sc.CommsConfig, sc.AircraftConfig):
        for f in dc_fields(cls):
            if "lo" in f.metadata:
                assert f.metadata["lo"] is not None and f.metadata["hi"] is not None, (cls.__name__, f.name)


def _aircraft_keys():
    from dataclasses import fields as dc_fields

    from uav_geoloc_sim import scenario as sc

    out = [(f.name, dict(f.metadata)) for f in dc_fields(sc.UavConfig)]
    out += [(f"camera.{f.name}", dict(f.metadata)) for f in dc_fields(sc.CameraConfig)]
    return out


@pytest.mark.parametrize("path,meta", _aircraft_keys())
def test_a_team_scenario_that_loads_is_accepted_by_every_node_for_every_aircraft(path, meta):
    """A per-aircraft value at either end of its range: the scenario loads and every node
    accepts what that aircraft's view derives, or the load refuses it, naming the key."""
    from uav_geoloc_sim.params import NODE_PARAMETERS, ekf_parameters, planning_parameters
    from uav_msgs_py.params import read_values

    for end in ("lo", "hi"):
        v = meta[end]
        if meta[f"{end}_open"]:
            v = v * (1 + 1e-9) + 1e-9 if end == "lo" else v * (1 - 1e-9)
        v = int(v) if meta["integer"] else float(v)
        entry = {"camera": {path.split(".")[1]: v}} if path.startswith("camera.") else {path: v}
        d = _paper_dict()
        d["uavs"] = [{}, entry]
        try:
            s = scenario_from_dict(d)
        except ScenarioError as exc:
            assert path.split(".")[-1] in str(exc) or "node" in str(exc)
            continue
        view = s.for_uav(1)
        read_values(NODE_PARAMETERS["tracker"][4:], ekf_parameters(view))
        read_values(NODE_PARAMETERS["gimbal_manager"][4:], planning_parameters(view))
