"""Tests of lp.rotations against cv2.Rodrigues and the written-out conventions (docs/conventions.md)."""

import cv2
import numpy as np
import pytest

from lp import rotations as rot

RNG_SEED = 20240601


def random_axis(rng):
    """A random unit vector."""
    a = rng.normal(size=3)
    return a / np.linalg.norm(a)


def random_rotation(rng):
    """A random rotation matrix (uniform axis, uniform angle in [0, pi))."""
    return rot.exp_so3(random_axis(rng) * rng.uniform(0, np.pi))


def assert_rotation(R, tol=1e-12):
    """R is orthonormal with det +1."""
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=tol)
    assert abs(np.linalg.det(R) - 1.0) < tol


# ---------------------------------------------------------------- skew, exp, log


def test_skew_is_cross_product():
    rng = np.random.default_rng(RNG_SEED)
    w, v = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(rot.skew(w) @ v, np.cross(w, v), atol=1e-15)
    np.testing.assert_array_equal(rot.skew(w), -rot.skew(w).T)


def test_exp_matches_cv2_rodrigues():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(200):
        w = random_axis(rng) * rng.uniform(0, 2 * np.pi)
        R = rot.exp_so3(w)
        np.testing.assert_allclose(R, cv2.Rodrigues(w)[0], atol=1e-12)
        assert_rotation(R)


def test_log_matches_cv2_rodrigues():
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(200):
        w = random_axis(rng) * rng.uniform(1e-3, np.pi - 1e-2)
        R = rot.exp_so3(w)
        np.testing.assert_allclose(rot.log_so3(R), cv2.Rodrigues(R)[0].ravel(), atol=1e-12)
        np.testing.assert_allclose(rot.log_so3(R), w, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-300, 1e-16, 1e-12, 1e-8, 1e-4, 0.5, np.pi / 2, 2.0, 3.0])
def test_exp_log_round_trip(angle):
    rng = np.random.default_rng(RNG_SEED + 2)
    for _ in range(20):
        w = random_axis(rng) * angle
        R = rot.exp_so3(w)
        assert_rotation(R)
        np.testing.assert_allclose(rot.log_so3(R), w, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("gap", [1e-2, 1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14])
def test_exp_log_round_trip_near_pi(gap):
    rng = np.random.default_rng(RNG_SEED + 3)
    for _ in range(20):
        w = random_axis(rng) * (np.pi - gap)
        R = rot.exp_so3(w)
        np.testing.assert_allclose(rot.log_so3(R), w, atol=1e-12)


def test_log_at_exactly_pi_returns_a_valid_vector():
    rng = np.random.default_rng(RNG_SEED + 4)
    for _ in range(20):
        a = random_axis(rng)
        R = 2.0 * np.outer(a, a) - np.eye(3)  # half-turn about a
        w = rot.log_so3(R)
        assert np.linalg.norm(w) == pytest.approx(np.pi, abs=1e-12)
        assert min(np.linalg.norm(w - np.pi * a), np.linalg.norm(w + np.pi * a)) < 1e-12
        np.testing.assert_allclose(rot.exp_so3(w), R, atol=1e-12)


def test_log_of_small_rotation_is_accurate():
    w = np.array([3e-9, -1e-9, 2e-9])
    np.testing.assert_allclose(rot.log_so3(rot.exp_so3(w)), w, rtol=1e-9)


def test_opencv_names_are_exp_and_log():
    w = np.array([0.3, -1.2, 0.7])
    np.testing.assert_array_equal(rot.R_from_rvec(w), rot.exp_so3(w))
    np.testing.assert_array_equal(rot.rvec_from_R(rot.exp_so3(w)), rot.log_so3(rot.exp_so3(w)))


# ---------------------------------------------------------------- elementary rotations


def test_elementary_rotations_are_right_handed():
    a = np.pi / 2
    np.testing.assert_allclose(rot.Rx(a) @ [0, 1, 0], [0, 0, 1], atol=1e-15)  # y -> z
    np.testing.assert_allclose(rot.Ry(a) @ [0, 0, 1], [1, 0, 0], atol=1e-15)  # z -> x
    np.testing.assert_allclose(rot.Rz(a) @ [1, 0, 0], [0, 1, 0], atol=1e-15)  # x -> y
    for axis, R in zip(np.eye(3), (rot.Rx, rot.Ry, rot.Rz)):
        np.testing.assert_allclose(R(0.7), rot.exp_so3(0.7 * axis), atol=1e-15)


# ---------------------------------------------------------------- seed 002: phi, omega, kappa


def written_out_elements(phi, omega, kappa):
    """a1, b1, c1, a3, b3, c3 as written in docs/conventions.md."""
    sp, cp, so, co, sk, ck = np.sin(phi), np.cos(phi), np.sin(omega), np.cos(omega), np.sin(kappa), np.cos(kappa)
    return {
        "a1": cp * ck - sp * so * sk,
        "b1": co * sk,
        "c1": sp * ck + cp * so * sk,
        "a3": -sp * co,
        "b3": -so,
        "c3": cp * co,
    }


def test_phi_omega_kappa_written_out_elements():
    rng = np.random.default_rng(RNG_SEED + 5)
    index = {"a1": (0, 0), "b1": (1, 0), "c1": (2, 0), "a3": (0, 2), "b3": (1, 2), "c3": (2, 2)}
    for _ in range(50):
        phi, omega, kappa = rng.uniform(-np.pi, np.pi, 3)
        R_world_photo = rot.R_world_photo_from_phi_omega_kappa(phi, omega, kappa)
        np.testing.assert_allclose(R_world_photo, (rot.F_CAM_PHOTO @ rot.R_cam_world_from_phi_omega_kappa(phi, omega, kappa)).T)
        for name, value in written_out_elements(phi, omega, kappa).items():
            assert R_world_photo[index[name]] == pytest.approx(value, abs=1e-15), name


def test_phi_omega_kappa_round_trip_angles():
    rng = np.random.default_rng(RNG_SEED + 6)
    for _ in range(300):
        phi, kappa = rng.uniform(-np.pi, np.pi, 2)
        omega = rng.uniform(-np.pi / 2, np.pi / 2)
        R = rot.R_cam_world_from_phi_omega_kappa(phi, omega, kappa)
        assert_rotation(R)
        np.testing.assert_allclose(rot.phi_omega_kappa_from_R_cam_world(R), (phi, omega, kappa), atol=1e-12)


def test_phi_omega_kappa_full_range_matrix_round_trip():
    rng = np.random.default_rng(RNG_SEED + 7)
    for _ in range(300):
        R = random_rotation(rng)
        phi, omega, kappa = rot.phi_omega_kappa_from_R_cam_world(R)
        assert -np.pi <= phi <= np.pi and -np.pi <= kappa <= np.pi and -np.pi / 2 <= omega <= np.pi / 2
        np.testing.assert_allclose(rot.R_cam_world_from_phi_omega_kappa(phi, omega, kappa), R, atol=1e-12)


@pytest.mark.parametrize("omega", [np.pi / 2, -np.pi / 2])
@pytest.mark.parametrize("eps", [0.0, 1e-9, -1e-13])
def test_phi_omega_kappa_gimbal_lock(omega, eps):
    R = rot.R_cam_world_from_phi_omega_kappa(0.4, omega + eps, -0.9)
    phi2, omega2, kappa2 = rot.phi_omega_kappa_from_R_cam_world(R)
    np.testing.assert_allclose(rot.R_cam_world_from_phi_omega_kappa(phi2, omega2, kappa2), R, atol=1e-12)
    if eps == 0.0:
        assert kappa2 == 0.0
        assert omega2 == pytest.approx(omega, abs=1e-12)


def test_phi_omega_kappa_rejects_non_rotation():
    with pytest.raises(ValueError):
        rot.phi_omega_kappa_from_R_cam_world(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError):
        rot.phi_omega_kappa_from_R_cam_world(2 * np.eye(3))


# ---------------------------------------------------------------- seed 000: pan, tilt, swing


def test_pan_tilt_swing_zero_looks_along_world_y_with_z_up():
    R = rot.R_cam_world_from_pan_tilt_swing(0.0, 0.0, 0.0)
    np.testing.assert_array_equal(R[2], [0, 1, 0])  # camera z (viewing direction) = world +y
    np.testing.assert_array_equal(-R[1], [0, 0, 1])  # image up (-y_cam) = world +z
    np.testing.assert_array_equal(R[0], [1, 0, 0])  # image right = world +x


def test_pan_tilt_swing_definition():
    pan, tilt, swing = 0.3, -0.2, 1.1
    R_world_ccs = rot.Rz(pan) @ rot.Rx(tilt) @ rot.Ry(swing)
    np.testing.assert_allclose(rot.R_cam_world_from_pan_tilt_swing(pan, tilt, swing), rot.G_CAM_CCS @ R_world_ccs.T)
    # swing is the roll about the viewing direction: it does not move the optical axis
    R0 = rot.R_cam_world_from_pan_tilt_swing(pan, tilt, 0.0)
    np.testing.assert_allclose(rot.R_cam_world_from_pan_tilt_swing(pan, tilt, swing)[2], R0[2], atol=1e-15)


def test_pan_tilt_swing_round_trip():
    rng = np.random.default_rng(RNG_SEED + 8)
    for _ in range(300):
        pan, swing = rng.uniform(-np.pi, np.pi, 2)
        tilt = rng.uniform(-np.pi / 2, np.pi / 2)
        R = rot.R_cam_world_from_pan_tilt_swing(pan, tilt, swing)
        assert_rotation(R)
        np.testing.assert_allclose(rot.pan_tilt_swing_from_R_cam_world(R), (pan, tilt, swing), atol=1e-12)
    for _ in range(300):
        R = random_rotation(rng)
        np.testing.assert_allclose(rot.R_cam_world_from_pan_tilt_swing(*rot.pan_tilt_swing_from_R_cam_world(R)), R, atol=1e-12)


@pytest.mark.parametrize("tilt", [np.pi / 2, -np.pi / 2])
def test_pan_tilt_swing_gimbal_lock(tilt):
    R = rot.R_cam_world_from_pan_tilt_swing(0.7, tilt, 0.2)
    pan2, tilt2, swing2 = rot.pan_tilt_swing_from_R_cam_world(R)
    assert swing2 == 0.0 and tilt2 == pytest.approx(tilt, abs=1e-12)
    np.testing.assert_allclose(rot.R_cam_world_from_pan_tilt_swing(pan2, tilt2, swing2), R, atol=1e-12)


# ---------------------------------------------------------------- poses


def test_pose_rt_round_trip_and_definition():
    rng = np.random.default_rng(RNG_SEED + 9)
    for _ in range(50):
        rvec = random_axis(rng) * rng.uniform(0, 3)
        tvec = rng.normal(size=3) * 10
        R, C = rot.pose_from_rt(rvec, tvec)
        p = rng.normal(size=3)
        np.testing.assert_allclose(R @ (p - C), cv2.Rodrigues(rvec)[0] @ p + tvec, atol=1e-12)
        rvec2, tvec2 = rot.rt_from_pose(R, C)
        np.testing.assert_allclose(rvec2, rvec, atol=1e-12)
        np.testing.assert_allclose(tvec2, tvec, atol=1e-12)
