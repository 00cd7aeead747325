"""World (13)-(16), targets, navigation noise and the camera-gimbal (6)-(7) with its 2 s move."""

import math

import numpy as np
import pytest

from uav_geoloc_sim.components import make_sensor, make_world
from uav_geoloc_sim.scenario import load_scenario
from uav_geoloc_sim.sensor import gimbal_command_angles, gimbal_p_control, optical_axis_inertial
from uav_geoloc_sim.world import course_command, roll_command
from uav_planner.policy import ground_point


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


def test_gimbal_reaches_a_commanded_pointing_within_the_2s_move_and_holds_it(paper):
    world, rngs = make_world(paper, seed=3)
    sensor = make_sensor(paper, rngs)
    dt = paper.dt_s
    poi = np.array([120.0, -80.0, 0.0])
    truth = world.uav.truth()
    assert sensor.command(poi, truth), "a 50+ deg re-aim must be a pose change"
    angles = []
    for k in range(80):
        truth = world.uav.truth()
        sensor.command(poi, truth)
        axis = optical_axis_inertial(truth, sensor.azimuth_rad, sensor.elevation_rad)
        los = poi - truth.p_ned_m
        angles.append(math.degrees(math.acos(axis @ los / np.linalg.norm(los))))
        assert sensor.usable(truth.t_s) == (k * dt >= paper.gimbal.slew_time_s - 1e-9)
        sensor.step(truth, dt)
        world.uav.step(poi, dt)
    k2 = int(round(paper.gimbal.slew_time_s / dt))
    quarter_fov = paper.gimbal.slew_threshold_fov_fraction * paper.camera.fov_deg
    # by the end of the move the point is near the image centre, and it stays there while the
    # UAV banks hard (a P loop with k = 10 lags a 42 deg/s turn by ~4 deg: rate / k) ...
    assert angles[k2] < quarter_fov
    assert max(angles[k2:]) < quarter_fov
    # ... and once the UAV flies straight the pointing settles within 1 deg
    assert max(angles[-20:]) < 1.0


def test_small_re_aims_are_free(paper):
    world, rngs = make_world(paper, seed=3)
    sensor = make_sensor(paper, rngs)
    truth = world.uav.truth()
    poi = np.array([60.0, 0.0, 0.0])
    sensor.command(poi, truth)
    assert not sensor.command(poi + [2.0, 1.0, 0.0], truth)


def test_command_angles_point_the_axis_at_the_point(paper):
    world, _ = make_world(paper, seed=5)
    truth = world.uav.truth()
    poi = np.array([-40.0, 90.0, 0.0])
    az, el = gimbal_command_angles(poi, truth)
    axis = optical_axis_inertial(truth, az, el)
    los = (poi - truth.p_ned_m) / np.linalg.norm(poi - truth.p_ned_m)
    np.testing.assert_allclose(axis, los, atol=1e-12)


def test_gimbal_step_is_eq6_of_both_angles_to_the_bit(paper):
    """CameraGimbal.step is Eq. (6), gimbal_p_control, of both angles (the azimuth the shortest way round)."""
    world, rngs = make_world(paper, seed=6)
    sensor = make_sensor(paper, rngs)
    rng = np.random.default_rng(1)
    for k in range(200):
        truth = world.uav.truth()
        if k % 20 == 0:
            sensor.command(np.array([*rng.uniform(-300.0, 300.0, 2), 0.0]), truth)
        az_c, el_c = gimbal_command_angles(sensor.poi_ned_m, truth)
        k_g = paper.gimbal.gain_per_s
        az = gimbal_p_control(sensor.azimuth_rad, az_c, k_g, paper.dt_s, wrap=True)
        el = gimbal_p_control(sensor.elevation_rad, el_c, k_g, paper.dt_s, wrap=False)
        sensor.step(truth, paper.dt_s)
        assert (sensor.azimuth_rad, sensor.elevation_rad) == (az, el)
        world.uav.step(np.array([100.0, 50.0, 0.0]), paper.dt_s)


def test_course_and_roll_commands():
    assert course_command(0.0, 0.0, 0.0, 10.0) == pytest.approx(math.pi / 2)  # goal due east
    bank = math.radians(45)
    assert roll_command(math.pi, 0.0, 1.0, bank) == pytest.approx(bank) or roll_command(math.pi, 0.0, 1.0, bank) == pytest.approx(-bank)
    assert roll_command(0.1, 0.0, 1.0, bank) == pytest.approx(0.1)
    assert roll_command(-3.0, 3.0, 1.0, bank) == pytest.approx(min(bank, 2 * math.pi - 6.0))


def test_uav_step_is_its_sub_steps_of_the_course_and_roll_commands_to_the_bit(paper):
    """UavKinematics.step writes the commands out: the same numbers as the sub-steps with the functions."""
    world, _ = make_world(paper, seed=5)
    uav, cfg = world.uav, paper.uav
    bank, h = math.radians(cfg.bank_limit_deg), paper.dt_s / uav.substeps
    rng = np.random.default_rng(3)
    for k in range(300):
        goal = None if k % 7 == 3 else np.array([*rng.uniform(-400.0, 400.0, 2), 0.0])
        s = uav.state
        pn, pe, psi, phi = s.p_n_m, s.p_e_m, s.yaw_rad, s.roll_rad
        for _ in range(uav.substeps):
            phi_c = 0.0 if goal is None else roll_command(course_command(pn, pe, goal[0], goal[1]), psi,
                                                          cfg.course_gain, bank)
            pn += h * cfg.speed_mps * math.cos(psi)
            pe += h * cfg.speed_mps * math.sin(psi)
            psi += h * 9.81 * math.tan(phi) / cfg.speed_mps
            phi += h * cfg.roll_gain_per_s * (phi_c - phi)
        uav.step(goal, paper.dt_s)
        assert (uav.state.p_n_m, uav.state.p_e_m, uav.state.roll_rad) == (pn, pe, phi)
        assert uav.state.yaw_rad == (psi + math.pi) % (2.0 * math.pi) - math.pi


def test_uav_flies_at_constant_speed_and_altitude_and_respects_the_bank_limit(paper):
    world, _ = make_world(paper, seed=2)
    goal = np.array([300.0, 300.0, 0.0])
    prev = world.uav.truth().p_ned_m
    for _ in range(600):
        world.uav.step(goal, paper.dt_s)
        t = world.uav.truth()
        assert abs(t.roll_rad) <= math.radians(paper.uav.bank_limit_deg) + 1e-9
        assert t.p_ned_m[2] == pytest.approx(-paper.uav.altitude_m)
        assert np.linalg.norm(t.p_ned_m - prev) == pytest.approx(paper.uav.speed_mps * paper.dt_s, rel=1e-3)
        prev = t.p_ned_m
    # after 60 s at 13 m/s it is circling near the goal (turn radius ~17 m at 45 deg bank)
    assert np.linalg.norm(prev[:2] - goal[:2]) < 60.0


def test_targets_move_piecewise_linearly_at_constant_speed_and_stay_in_the_block(paper):
    world, _ = make_world(paper, seed=4)
    a = paper.targets.area_half_width_m
    turns = 0
    v_prev = world.targets.truth().v_ne_mps
    for _ in range(3000):
        world.targets.step(paper.dt_s)
        tr = world.targets.truth()
        np.testing.assert_allclose(np.linalg.norm(tr.v_ne_mps, axis=1), paper.targets.speed_mps)
        assert np.all(np.abs(tr.p_ne_m) <= a + paper.targets.speed_mps * paper.dt_s + 1e-9)
        turns += int(np.any(np.abs(tr.v_ne_mps - v_prev) > 1e-9, axis=1).sum())
        v_prev = tr.v_ne_mps
    assert turns >= 5 * 300 / 40  # at least one turn per 40 s per target


def test_target_steps_look_for_turns_and_reflections_only_when_due_and_change_no_bit(paper):
    """TargetField.step's shortcuts (the earliest turn, the largest |p|) against every test every frame."""
    for seed in (4, 5):
        world, _ = make_world(paper, seed=seed)
        field, ref = world.targets, make_world(paper, seed=seed)[0].targets
        a, turns, reflections = paper.targets.area_half_width_m, 0, 0
        for _ in range(4000):
            field.step(paper.dt_s)
            ref.p_ne_m = ref.p_ne_m + paper.dt_s * ref.v_ne_mps  # the step with its tests every frame
            ref.t_s = round((ref.t_s + paper.dt_s) * 1e9) / 1e9
            turning = ref.next_turn_s <= ref.t_s + 1e-9
            if turning.any():
                turns += 1
                k = int(turning.sum())
                ang = math.radians(paper.targets.turn_angle_deg) * ref.rng.choice((-1.0, 1.0), size=k)
                c, s = np.cos(ang), np.sin(ang)
                vn, ve = ref.v_ne_mps[turning, 0], ref.v_ne_mps[turning, 1]
                ref.v_ne_mps[turning] = np.array([c * vn - s * ve, s * vn + c * ve]).T
                ref.next_turn_s[turning] = ref.t_s + ref.rng.uniform(paper.targets.turn_interval_min_s,
                                                                     paper.targets.turn_interval_max_s, size=k)
            outward = (np.abs(ref.p_ne_m) >= a) & (ref.p_ne_m * ref.v_ne_mps > 0.0)
            if outward.any():
                reflections += 1
                ref.v_ne_mps = np.where(outward, -ref.v_ne_mps, ref.v_ne_mps)
            for name in ("p_ne_m", "v_ne_mps", "next_turn_s"):
                np.testing.assert_array_equal(getattr(field, name), getattr(ref, name))
        assert turns > 0 and reflections > 0 and field.rng.random() == ref.rng.random()


def test_same_seed_same_world_and_streams_are_independent(paper):
    w1, _ = make_world(paper, seed=8)
    w2, _ = make_world(paper, seed=8)
    w3, _ = make_world(paper, seed=9)
    np.testing.assert_array_equal(w1.targets.p_ne_m, w2.targets.p_ne_m)
    assert not np.array_equal(w1.targets.p_ne_m, w3.targets.p_ne_m)


def test_navigation_noise_statistics(paper):
    world, _ = make_world(paper, seed=1)
    truth = world.uav.truth()
    d_yaw = []
    for k in range(2000):
        t = world.uav.truth()
        t = type(t)(k * 0.1, t.p_ned_m, t.v_ned_mps, t.roll_rad, t.pitch_rad, t.yaw_rad)
        nav = world.navigation.sample(t)
        d_yaw.append((nav.yaw_rad - t.yaw_rad + math.pi) % (2 * math.pi) - math.pi)
    assert np.std(d_yaw) == pytest.approx(math.radians(paper.navigation.yaw_sigma_deg), rel=0.1)
    del truth


def test_detections_only_inside_fov_and_not_while_slewing(paper):
    world, rngs = make_world(paper, seed=6)
    sensor = make_sensor(paper, rngs)
    truth, targets = world.uav.truth(), world.targets.truth()
    sensor.command(ground_point(targets.p_ne_m[0]), truth)
    dets, gim = sensor.observe(truth, targets)
    assert not gim.usable and dets.ids.size == 0
    sensor.busy_until_s = -math.inf
    for _ in range(5):
        sensor.step(truth, paper.dt_s)
    dets, gim = sensor.observe(truth, targets)
    assert gim.usable
    dist = np.linalg.norm(np.append(targets.p_ne_m[0] - truth.p_ned_m[:2], truth.p_ned_m[2]))
    assert (0 in dets.ids) == (dist <= paper.camera.range_m)
    assert np.all(np.abs(dets.eps_px) <= 320 + 10)
