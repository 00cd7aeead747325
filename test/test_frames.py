"""Tests of uav_msgs_py.geometry.frames: NED <-> ENU, covariance permutations, attitude."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uav_msgs_py.geometry import frames

T_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
D_FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])
S5 = np.eye(5)[[1, 0, 3, 2, 4]]  # x_enu = S5 @ x_ned


def _random_cov(rng: np.random.Generator, shape: tuple[int, ...], d: int) -> np.ndarray:
    A = rng.normal(size=shape + (d, d))
    return A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(d)


def _R_frd_to_ned(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Independent reference: R_z(yaw) R_y(pitch) R_x(roll), built from elementary matrices."""

    def Rx(a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    def Ry(a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def Rz(a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    return np.stack([Rz(y) @ Ry(p) @ Rx(r) for r, p, y in zip(roll, pitch, yaw)])


# ---- points and vectors ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("v_ned", "v_enu"),
    [
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),  # 1 m north -> y = 1
        ([0.0, 1.0, 0.0], [1.0, 0.0, 0.0]),  # 1 m east -> x = 1
        ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]),  # 1 m down -> z = -1
        ([3.0, -4.0, -100.0], [-4.0, 3.0, 100.0]),  # 100 m altitude -> z = 100
        ([1.0, 0.0], [0.0, 1.0]),  # horizontal: north -> y
        ([0.0, 2.0], [2.0, 0.0]),  # horizontal: east -> x
    ],
)
def test_ned_enu_analytic(v_ned: list[float], v_enu: list[float]) -> None:
    assert np.array_equal(frames.ned_to_enu(v_ned), v_enu)
    assert np.array_equal(frames.enu_to_ned(v_enu), v_ned)


@pytest.mark.parametrize("shape", [(3,), (7, 3), (4, 6, 3), (2,), (9, 2), (0, 3)])
def test_ned_enu_round_trip_exact(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(1)
    v = rng.normal(size=shape) * 1e3
    enu = frames.ned_to_enu(v)
    assert enu.shape == v.shape
    assert np.array_equal(frames.enu_to_ned(enu), v)
    if shape[-1] == 3:
        assert np.array_equal(enu, v @ T_NED_TO_ENU.T)


def test_ned_to_enu_returns_a_copy() -> None:
    v = np.array([1.0, 2.0, 3.0])
    frames.ned_to_enu(v)[0] = 99.0
    assert v[0] == 1.0


@pytest.mark.parametrize("func", [frames.ned_to_enu, frames.enu_to_ned])
@pytest.mark.parametrize("bad", [1.0, [1.0], [1.0, 2.0, 3.0, 4.0], np.zeros((3, 4))])
def test_vector_bad_shape(func, bad) -> None:
    with pytest.raises(ValueError, match="expected shape"):
        func(bad)


# ---- covariances -----------------------------------------------------------------------------


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_cov_permutation(d: int, batch: tuple[int, ...]) -> None:
    rng = np.random.default_rng(2)
    P = _random_cov(rng, batch, d)
    P_enu = frames.cov_ned_to_enu(P)
    # symmetry kept exactly
    assert np.array_equal(P_enu, np.swapaxes(P_enu, -1, -2))
    # variances move with their component: east variance -> x, north -> y, down -> up
    assert np.array_equal(P_enu[..., 0, 0], P[..., 1, 1])
    assert np.array_equal(P_enu[..., 1, 1], P[..., 0, 0])
    if d == 3:
        assert np.array_equal(P_enu[..., 2, 2], P[..., 2, 2])
        assert np.array_equal(P_enu[..., 0, 2], -P[..., 1, 2])  # e-d -> x-z changes sign
        T = T_NED_TO_ENU
        assert np.array_equal(P_enu, T @ P @ T.T)
    else:
        assert np.array_equal(P_enu[..., 0, 1], P[..., 1, 0])
    assert np.array_equal(frames.cov_enu_to_ned(P_enu), P)


def test_cov_of_a_point_transforms_like_the_point() -> None:
    rng = np.random.default_rng(3)
    samples = rng.normal(size=(20000, 3)) @ np.array([[3.0, 0, 0], [1.0, 2.0, 0], [0.5, 0.2, 1.0]])
    P_ned = np.cov(samples.T)
    assert np.allclose(
        frames.cov_ned_to_enu(P_ned), np.cov(frames.ned_to_enu(samples).T), atol=1e-12
    )


@pytest.mark.parametrize("n", [0, 1, 5, 1000])
def test_target_state_and_cov_permutation(n: int) -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=(n, 5))
    P = _random_cov(rng, (n,), 5)
    x_enu = frames.target_state_ned_to_enu(x)
    P_enu = frames.target_cov_ned_to_enu(P)
    assert np.array_equal(x_enu, x @ S5.T)
    assert np.array_equal(P_enu, S5 @ P @ S5.T)
    assert np.array_equal(P_enu, np.swapaxes(P_enu, -1, -2))
    for i_enu, i_ned in enumerate([1, 0, 3, 2, 4]):
        assert np.array_equal(P_enu[:, i_enu, i_enu], P[:, i_ned, i_ned])
    assert np.array_equal(frames.target_state_enu_to_ned(x_enu), x)
    assert np.array_equal(frames.target_cov_enu_to_ned(P_enu), P)


def test_target_state_analytic() -> None:
    # [x_n, x_e, v_n, v_e, L] -> [x_e, x_n, v_e, v_n, L]
    assert np.array_equal(
        frames.target_state_ned_to_enu([1.0, 2.0, 3.0, 4.0, 5.0]), [2.0, 1.0, 4.0, 3.0, 5.0]
    )


@pytest.mark.parametrize(
    ("func", "bad"),
    [
        (frames.cov_ned_to_enu, np.zeros((4, 4))),
        (frames.cov_ned_to_enu, np.zeros((3, 2))),
        (frames.cov_enu_to_ned, np.zeros(3)),
        (frames.target_cov_ned_to_enu, np.zeros((3, 3))),
        (frames.target_cov_enu_to_ned, np.zeros((2, 5, 4))),
        (frames.target_state_ned_to_enu, np.zeros((2, 4))),
        (frames.target_state_enu_to_ned, np.zeros(6)),
    ],
)
def test_cov_and_state_bad_shape(func, bad) -> None:
    with pytest.raises(ValueError, match="expected shape"):
        func(bad)


# ---- attitude --------------------------------------------------------------------------------

_H = math.sqrt(0.5)


@pytest.mark.parametrize(
    ("euler_ned", "q_enu"),
    [
        ((0.0, 0.0, 0.0), (0.0, 0.0, _H, _H)),  # facing north = ENU yaw +90 deg
        ((0.0, 0.0, math.pi / 2), (0.0, 0.0, 0.0, 1.0)),  # facing east = ENU identity
        ((0.0, 0.0, math.pi), (0.0, 0.0, -_H, _H)),  # facing south = ENU yaw -90 deg
        ((0.0, 0.0, -math.pi / 2), (0.0, 0.0, 1.0, 0.0)),  # facing west = ENU yaw 180 deg
    ],
)
def test_quaternion_analytic(
    euler_ned: tuple[float, float, float], q_enu: tuple[float, ...]
) -> None:
    q = frames.euler_ned_to_quat_enu(*euler_ned)
    # q and -q are one rotation; the canonical sign has w >= 0, so compare up to that sign
    assert np.allclose(q, q_enu, atol=1e-15) or np.allclose(q, -np.asarray(q_enu), atol=1e-15)


@pytest.mark.parametrize(
    ("euler_ned", "axis_flu", "expected_enu"),
    [
        # nose 10 deg up while facing north: forward axis points north and up
        (
            (0.0, math.radians(10), 0.0),
            [1, 0, 0],
            [0.0, math.cos(math.radians(10)), math.sin(math.radians(10))],
        ),
        # level, facing north: the FLU left axis points west
        ((0.0, 0.0, 0.0), [0, 1, 0], [-1.0, 0.0, 0.0]),
        # right wing 30 deg down while facing east: the FLU up axis tilts to the south (right)
        ((math.radians(30), 0.0, math.pi / 2), [0, 0, 1], [0.0, -0.5, math.cos(math.radians(30))]),
        # heading 45 deg (north-east): forward = (east, north) = (1, 1)/sqrt(2)
        ((0.0, 0.0, math.pi / 4), [1, 0, 0], [_H, _H, 0.0]),
    ],
)
def test_quaternion_physical_axes(euler_ned, axis_flu, expected_enu) -> None:
    R = frames.quat_to_rotation(frames.euler_ned_to_quat_enu(*euler_ned))
    assert np.allclose(R @ np.asarray(axis_flu, dtype=float), expected_enu, atol=1e-15)


def test_quaternion_matches_matrix_composition() -> None:
    """R_flu_to_enu = T R_frd_to_ned D, against independently built elementary rotations."""
    rng = np.random.default_rng(5)
    n = 500
    roll, pitch, yaw = (
        rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-1.5, 1.5, n),
        rng.uniform(-np.pi, np.pi, n),
    )
    R = frames.quat_to_rotation(frames.euler_ned_to_quat_enu(roll, pitch, yaw))
    R_ref = T_NED_TO_ENU @ _R_frd_to_ned(roll, pitch, yaw) @ D_FRD_TO_FLU
    assert np.allclose(R, R_ref, atol=1e-15, rtol=0)
    # and the ENU/FLU Euler angles are (roll, -pitch, pi/2 - yaw)
    q_direct = frames.quat_ned_frd_from_euler(roll, -pitch, 0.5 * np.pi - yaw)
    assert np.allclose(frames.quat_to_rotation(q_direct), R, atol=1e-15, rtol=0)


@pytest.mark.parametrize(("pitch_max", "tol"), [(1.0, 1e-15), (1.3, 2e-15), (1.5, 1e-14)])
def test_euler_quaternion_round_trip(pitch_max: float, tol: float) -> None:
    rng = np.random.default_rng(6)
    n = 20000
    roll, pitch, yaw = (
        rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-pitch_max, pitch_max, n),
        rng.uniform(-np.pi, np.pi, n),
    )
    q = frames.euler_ned_to_quat_enu(roll, pitch, yaw)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15, rtol=0)
    assert (q[:, 3] >= 0.0).all()
    r2, p2, y2 = frames.quat_enu_to_euler_ned(q)
    assert np.abs(frames.wrap_pi(r2 - roll)).max() <= tol
    assert np.abs(p2 - pitch).max() <= tol
    assert np.abs(frames.wrap_pi(y2 - yaw)).max() <= tol


def test_quaternion_scalar_and_scale_invariance() -> None:
    q = frames.euler_ned_to_quat_enu(0.1, -0.2, 2.0)
    assert q.shape == (4,)
    r, p, y = frames.quat_enu_to_euler_ned(3.0 * q)  # any non-zero norm
    assert np.allclose([r, p, y], [0.1, -0.2, 2.0], atol=1e-15, rtol=0)


def test_frame_change_is_an_involution() -> None:
    rng = np.random.default_rng(7)
    q = rng.normal(size=(100, 4))
    back = frames.quat_enu_flu_to_ned_frd(frames.quat_ned_frd_to_enu_flu(q))
    assert np.allclose(back, q, atol=1e-15, rtol=0)


@pytest.mark.parametrize(
    ("yaw_ned", "yaw_enu"),
    [(0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2), (-math.pi / 2, -math.pi)],
)
def test_yaw_conversion(yaw_ned: float, yaw_enu: float) -> None:
    assert frames.yaw_ned_to_enu(yaw_ned) == pytest.approx(yaw_enu, abs=1e-15)
    assert frames.wrap_pi(frames.yaw_enu_to_ned(yaw_enu) - yaw_ned) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_scalar_attitude_functions_match_the_array_ones(seed: int) -> None:
    """The float fast paths agree with the numpy functions to an ulp or so (1e-15)."""
    rng = np.random.default_rng(300 + seed)
    for _ in range(200):
        roll, pitch, yaw = rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi)
        q = frames.euler_ned_to_quat_enu_scalar(roll, pitch, yaw)
        assert all(type(c) is float for c in q) and q[3] >= 0.0
        np.testing.assert_allclose(q, frames.euler_ned_to_quat_enu(roll, pitch, yaw), rtol=0, atol=1e-15)
        np.testing.assert_allclose(frames.quat_enu_to_euler_ned_scalar(*q),
                                   np.array(frames.quat_enu_to_euler_ned(np.array(q))), rtol=0, atol=1e-15)
        np.testing.assert_allclose(frames.quat_to_rotation_scalar(*q), frames.quat_to_rotation(np.array(q)),
                                   rtol=0, atol=1e-15)
