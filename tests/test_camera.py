"""Tests of lp.camera (against cv2.projectPoints and seed 002's collinearity equations) and lp.scene.opencv."""

import casadi as ca
import cv2
import numpy as np
import pytest

from lp import rotations as rot
from lp.camera import (
    INTRINSIC_NAMES,
    Camera,
    Intrinsics,
    Pose,
    distort_normalized,
    project_cam,
    undistort_normalized,
)
from lp.errors import InputError
from lp.scene.opencv import read_camera_yaml, write_camera_yaml

RNG_SEED = 1234


def random_intrinsics(rng, skew=0.0):
    """Intrinsics of a plausible 1280x960 camera with all five distortion terms."""
    return Intrinsics(
        fx=rng.uniform(600, 1500), fy=rng.uniform(600, 1500), cx=rng.uniform(600, 680), cy=rng.uniform(440, 520),
        skew=skew, k1=rng.uniform(-0.3, 0.3), k2=rng.uniform(-0.1, 0.1), k3=rng.uniform(-0.05, 0.05),
        p1=rng.uniform(-2e-3, 2e-3), p2=rng.uniform(-2e-3, 2e-3), width=1280, height=960,
    )


def random_pose(rng):
    """A random pose (any rotation, centre within 10 units of the origin)."""
    axis = rng.normal(size=3)
    return Pose.from_rt(axis / np.linalg.norm(axis) * rng.uniform(0, np.pi), rng.normal(size=3) * 10)


def points_in_view(rng, pose, n=50, half_fov=0.6):
    """World points in front of the camera, within +-half_fov normalised coordinates of the axis."""
    z = rng.uniform(2, 20, n)
    p_cam = np.stack([rng.uniform(-half_fov, half_fov, n) * z, rng.uniform(-half_fov, half_fov, n) * z, z], axis=1)
    return pose.to_world(p_cam)


def random_camera(rng, skew=0.0):
    """A random posed camera."""
    return Camera(random_intrinsics(rng, skew), random_pose(rng))


# ---------------------------------------------------------------- intrinsics and OpenCV conversions


def test_intrinsics_vector_order_and_round_trip():
    intr = Intrinsics(*range(1, 11), width=640, height=480)
    assert INTRINSIC_NAMES == ("fx", "fy", "cx", "cy", "skew", "k1", "k2", "k3", "p1", "p2")
    np.testing.assert_array_equal(intr.vector(), np.arange(1, 11))
    assert Intrinsics.from_vector(intr.vector(), 640, 480) == intr
    np.testing.assert_array_equal(intr.K(), [[1, 5, 3], [0, 2, 4], [0, 0, 1]])
    np.testing.assert_array_equal(intr.dist_opencv(), [6, 7, 9, 10, 8])  # k1, k2, p1, p2, k3


def test_intrinsics_from_opencv_accepts_4_5_and_zero_padded_dist():
    K = np.array([[800.0, 0.5, 320.0], [0.0, 810.0, 240.0], [0.0, 0.0, 1.0]])
    i4 = Intrinsics.from_opencv(K, [0.1, -0.2, 1e-3, 2e-3])
    assert (i4.k1, i4.k2, i4.p1, i4.p2, i4.k3, i4.skew) == (0.1, -0.2, 1e-3, 2e-3, 0.0, 0.5)
    i5 = Intrinsics.from_opencv(K, np.array([[0.1, -0.2, 1e-3, 2e-3, 0.05]]), 640, 480)
    assert (i5.k3, i5.width, i5.height) == (0.05, 640, 480)
    assert Intrinsics.from_opencv(K, [0.1, -0.2, 1e-3, 2e-3, 0.05, 0, 0, 0], 640, 480) == i5
    with pytest.raises(ValueError, match="rational"):
        Intrinsics.from_opencv(K, [0.1, -0.2, 1e-3, 2e-3, 0.05, 0.01, 0, 0])
    with pytest.raises(ValueError):
        Intrinsics.from_opencv(K, [0.1, 0.2, 0.0])
    with pytest.raises(ValueError):
        Intrinsics.from_opencv(2 * K, [0.0] * 5)


def test_camera_opencv_round_trip():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        cam = random_camera(rng, skew=rng.uniform(-1, 1))
        K, dist, rvec, tvec = cam.to_opencv()
        cam2 = Camera.from_opencv(K, dist, rvec, tvec, 1280, 960, name="again")
        assert cam2.intrinsics == cam.intrinsics and cam2.name == "again"
        np.testing.assert_allclose(cam2.pose.R_cam_world, cam.pose.R_cam_world, atol=1e-12)
        np.testing.assert_allclose(cam2.pose.C_world, cam.pose.C_world, atol=1e-12)


# ---------------------------------------------------------------- projection


def test_opencv_ignores_skew():
    """Documents why skew is tested against the formula and not against cv2.projectPoints."""
    K = np.array([[800.0, 50.0, 320.0], [0.0, 700.0, 240.0], [0.0, 0.0, 1.0]])
    q, _ = cv2.projectPoints(np.array([[0.3, 0.2, 2.0]]), np.zeros(3), np.zeros(3), K, np.zeros(5))
    np.testing.assert_allclose(q.ravel(), [800 * 0.15 + 320, 700 * 0.1 + 240])


def test_project_equals_cv2_project_points():
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(30):
        cam = random_camera(rng)
        p = points_in_view(rng, cam.pose)
        K, dist, rvec, tvec = cam.to_opencv()
        q_cv, _ = cv2.projectPoints(p, rvec, tvec, K, dist)
        np.testing.assert_allclose(cam.project(p), q_cv.reshape(-1, 2), rtol=0, atol=1e-9)


def test_project_with_skew_follows_the_formula():
    rng = np.random.default_rng(RNG_SEED + 2)
    for _ in range(10):
        cam = random_camera(rng, skew=rng.uniform(-5, 5))
        intr = cam.intrinsics
        p = points_in_view(rng, cam.pose)
        p_cam = cam.pose.to_cam(p)
        x, y = p_cam[:, 0] / p_cam[:, 2], p_cam[:, 1] / p_cam[:, 2]
        r2 = x**2 + y**2
        radial = 1 + intr.k1 * r2 + intr.k2 * r2**2 + intr.k3 * r2**3
        xd = x * radial + 2 * intr.p1 * x * y + intr.p2 * (r2 + 2 * x**2)
        yd = y * radial + intr.p1 * (r2 + 2 * y**2) + 2 * intr.p2 * x * y
        expected = np.stack([intr.fx * xd + intr.skew * yd + intr.cx, intr.fy * yd + intr.cy], axis=1)
        np.testing.assert_allclose(cam.project(p), expected, rtol=0, atol=1e-9)
        # skew only shears u by skew * y_d
        cam0 = Camera(Intrinsics.from_vector(np.r_[intr.vector()[:4], 0.0, intr.vector()[5:]]), cam.pose)
        np.testing.assert_allclose(cam.project(p)[:, 0] - cam0.project(p)[:, 0], intr.skew * yd, atol=1e-9)


def test_project_single_point_shape():
    rng = np.random.default_rng(RNG_SEED + 3)
    cam = random_camera(rng)
    p = points_in_view(rng, cam.pose, n=3)
    assert cam.project(p[0]).shape == (2,)
    np.testing.assert_allclose(cam.project(p[0]), cam.project(p)[0], rtol=0, atol=1e-12)


def test_project_cam_numpy_shapes():
    intr = random_intrinsics(np.random.default_rng(RNG_SEED + 4)).vector()
    p = np.array([[0.1, -0.2, 0.3], [0.05, 0.1, -0.1], [1.0, 2.0, 3.0]])  # (3, N): columns are points
    u, v = project_cam(p, intr)
    assert u.shape == v.shape == (3,)
    u0, v0 = project_cam(p[:, 0], intr)
    assert (u0, v0) == (u[0], v[0])


def test_project_cam_casadi_sx_agrees_with_numpy():
    rng = np.random.default_rng(RNG_SEED + 5)
    p_sym, intr_sym = ca.SX.sym("p_cam", 3), ca.SX.sym("intr", 10)
    q_sym = ca.vertcat(*project_cam(p_sym, intr_sym))
    f = ca.Function("project_cam", [p_sym, intr_sym], [q_sym, ca.jacobian(q_sym, p_sym)])
    for _ in range(20):
        intr = random_intrinsics(rng, skew=rng.uniform(-2, 2)).vector()
        p_cam = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(1, 3)])
        q_ca, dq_dp = f(p_cam, intr)
        q_np = np.array(project_cam(p_cam, intr))
        np.testing.assert_allclose(np.array(q_ca).ravel(), q_np, rtol=0, atol=1e-12)
        # the symbolic Jacobian agrees with central differences
        h = 1e-6
        num = np.column_stack([(np.array(project_cam(p_cam + h * e, intr)) - np.array(project_cam(p_cam - h * e, intr))) / (2 * h)
                               for e in np.eye(3)])
        np.testing.assert_allclose(np.array(dq_dp), num, rtol=1e-6, atol=1e-4)


# ---------------------------------------------------------------- seed 002 collinearity


def test_seed002_collinearity_agrees_with_project():
    rng = np.random.default_rng(RNG_SEED + 6)
    for _ in range(30):
        f, cx, cy = rng.uniform(500, 2000), rng.uniform(300, 700), rng.uniform(200, 500)
        phi, kappa = rng.uniform(-np.pi, np.pi, 2)
        omega = rng.uniform(-np.pi / 2, np.pi / 2)
        C = rng.normal(size=3) * 100
        pose = Pose.from_phi_omega_kappa(phi, omega, kappa, C)
        cam = Camera(Intrinsics(f, f, cx, cy), pose)
        p = points_in_view(rng, pose, n=20)
        (a1, a2, a3), (b1, b2, b3), (c1, c2, c3) = rot.R_world_photo_from_phi_omega_kappa(phi, omega, kappa)
        dX, dY, dZ = (p - C).T
        den = a3 * dX + b3 * dY + c3 * dZ
        x = -f * (a1 * dX + b1 * dY + c1 * dZ) / den
        y = -f * (a2 * dX + b2 * dY + c2 * dZ) / den
        np.testing.assert_allclose(cam.project(p), np.stack([cx + x, cy - y], axis=1), rtol=0, atol=1e-9)
        np.testing.assert_allclose(pose.phi_omega_kappa(), (phi, omega, kappa), atol=1e-12)


# ---------------------------------------------------------------- poses


def test_pose_constructors_and_accessors():
    rng = np.random.default_rng(RNG_SEED + 7)
    pose = random_pose(rng)
    rt = pose.rt()
    assert rt.shape == (6,)
    np.testing.assert_array_equal(rt, np.r_[pose.rvec, pose.tvec])
    for other in (Pose.from_rt(pose.rvec, pose.tvec), Pose.from_rt(rt)):
        np.testing.assert_allclose(other.R_cam_world, pose.R_cam_world, atol=1e-12)
        np.testing.assert_allclose(other.C_world, pose.C_world, atol=1e-12)
    p = rng.normal(size=(7, 3))
    np.testing.assert_allclose(pose.to_cam(p), (cv2.Rodrigues(pose.rvec)[0] @ p.T).T + pose.tvec, atol=1e-12)
    np.testing.assert_allclose(pose.to_cam(p[0]), pose.to_cam(p)[0], atol=1e-15)
    np.testing.assert_allclose(pose.to_world(pose.to_cam(p)), p, atol=1e-12)
    pts = Pose.from_pan_tilt_swing(*Pose(pose.R_cam_world, pose.C_world).pan_tilt_swing(), pose.C_world)
    np.testing.assert_allclose(pts.R_cam_world, pose.R_cam_world, atol=1e-12)
    with pytest.raises(ValueError):
        Pose(np.diag([1.0, 1.0, -1.0]), np.zeros(3))


def test_look_at():
    C = np.array([1.0, 2.0, 3.0])
    # looking along world +y with z up is pan = tilt = swing = 0
    np.testing.assert_allclose(Pose.look_at(C, C + [0, 5, 0]).R_cam_world,
                               Pose.from_pan_tilt_swing(0, 0, 0, C).R_cam_world, atol=1e-15)
    target = np.array([-4.0, 7.0, 1.0])
    pose = Pose.look_at(C, target)
    p_cam = pose.to_cam(target)
    np.testing.assert_allclose(p_cam[:2], 0.0, atol=1e-12)
    assert p_cam[2] > 0
    # a point above the target appears higher in the image (smaller v, i.e. negative y_cam)
    assert pose.to_cam(target + [0, 0, 1])[1] < 0
    with pytest.raises(ValueError):
        Pose.look_at(C, C + [0, 0, 2])


# ---------------------------------------------------------------- rays and undistortion


def test_ray_of_projection_passes_through_point():
    rng = np.random.default_rng(RNG_SEED + 8)
    for _ in range(30):
        cam = random_camera(rng, skew=rng.uniform(-2, 2))
        p = points_in_view(rng, cam.pose)
        origin, d = cam.ray(cam.project(p))
        np.testing.assert_allclose(origin, cam.pose.C_world)
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-15)
        along = np.einsum("ij,ij->i", p - origin, d)
        assert np.all(along > 0)
        dist = np.linalg.norm((p - origin) - along[:, None] * d, axis=1)
        assert dist.max() < 1e-9


def test_undistort_inverts_distort_to_1e14():
    rng = np.random.default_rng(RNG_SEED + 9)
    for _ in range(20):
        k = random_intrinsics(rng)
        coeffs = (k.k1, k.k2, k.k3, k.p1, k.p2)
        x, y = rng.uniform(-0.6, 0.6, (2, 200))
        xd, yd = distort_normalized(x, y, *coeffs)
        xu, yu = undistort_normalized(xd, yd, *coeffs)
        assert max(np.abs(xu - x).max(), np.abs(yu - y).max()) < 1e-14
        assert np.ndim(undistort_normalized(0.1, 0.2, *coeffs)[0]) == 0  # scalars in, scalars out


def test_undistort_matches_cv2_undistort_points():
    rng = np.random.default_rng(RNG_SEED + 10)
    intr = random_intrinsics(rng)
    q = np.stack([rng.uniform(100, 1180, 100), rng.uniform(100, 860, 100)], axis=1)
    x, y = intr.normalized_from_pixels(q)
    ref = cv2.undistortPoints(q.reshape(-1, 1, 2), intr.K(), intr.dist_opencv(),
                              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-16)).reshape(-1, 2)
    np.testing.assert_allclose(np.stack([x, y], axis=1), ref, atol=1e-7)


def test_undistort_beyond_fold_raises():
    with pytest.raises(ValueError):
        undistort_normalized(3.0, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0)  # max of x(1 - 0.5 x^2) is 0.54


# ---------------------------------------------------------------- OpenCV FileStorage YAML


def test_yaml_round_trip_camera(tmp_path):
    rng = np.random.default_rng(RNG_SEED + 11)
    cam = random_camera(rng, skew=0.25)
    path = tmp_path / "left.yaml"
    write_camera_yaml(path, cam)
    back = read_camera_yaml(path)
    assert isinstance(back, Camera) and back.name == "left"
    np.testing.assert_allclose(back.intrinsics.vector(), cam.intrinsics.vector(), rtol=1e-12, atol=1e-12)
    assert (back.intrinsics.width, back.intrinsics.height) == (1280, 960)
    np.testing.assert_allclose(back.pose.R_cam_world, cam.pose.R_cam_world, atol=1e-12)
    np.testing.assert_allclose(back.pose.C_world, cam.pose.C_world, atol=1e-12)
    # the file is readable by OpenCV itself with the documented keys
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(fs.getNode("distortion_coefficients").mat().ravel(), cam.intrinsics.dist_opencv(), atol=1e-12)
    assert fs.getNode("rvec").mat().shape == (3, 1) and int(fs.getNode("image_width").real()) == 1280
    fs.release()


def test_yaml_round_trip_intrinsics(tmp_path):
    intr = random_intrinsics(np.random.default_rng(RNG_SEED + 12))
    path = tmp_path / "intr.yaml"
    write_camera_yaml(path, intr)
    back = read_camera_yaml(path)
    assert isinstance(back, Intrinsics)
    np.testing.assert_allclose(back.vector(), intr.vector(), rtol=1e-12, atol=1e-12)


GOOD_YAML = """%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 800., 0., 319.5, 0., 800., 239.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.1, 0.01, 0., 0., 0. ]
"""


def test_yaml_hand_written_file_reads(tmp_path):
    path = tmp_path / "good.yaml"
    path.write_text(GOOD_YAML)
    intr = read_camera_yaml(path)
    assert intr == Intrinsics(800, 800, 319.5, 239.5, k1=-0.1, k2=0.01, width=640, height=480)


def _broken(text, old, new):
    """GOOD_YAML with one substring replaced."""
    assert old in text
    return text.replace(old, new)


@pytest.mark.parametrize(
    "text, key",
    [
        (_broken(GOOD_YAML, "camera_matrix:", "camera_matrx:"), "camera_matrix"),
        (_broken(GOOD_YAML, "distortion_coefficients:", "dist:"), "distortion_coefficients"),
        (_broken(GOOD_YAML, "[ 800., 0., 319.5", "[ .NaN, 0., 319.5"), "camera_matrix"),
        (_broken(GOOD_YAML, "[ -0.1, 0.01", "[ .Inf, 0.01"), "distortion_coefficients"),
        (_broken(GOOD_YAML, "rows: 3\n   cols: 3", "rows: 1\n   cols: 9"), "camera_matrix"),
        (_broken(GOOD_YAML, "image_width: 640", "image_width: -3"), "image_width"),
        (GOOD_YAML + "rvec: [0.1, 0.2, 0.3]\n", "tvec"),
        (GOOD_YAML + "rvec: [0.1, 0.2]\ntvec: [0.0, 0.0, 1.0]\n", "rvec"),
    ],
)
def test_yaml_broken_file_raises_input_error(tmp_path, text, key):
    path = tmp_path / "broken.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_camera_yaml(path)
    assert info.value.key == key
    assert str(path) in str(info.value) and key in str(info.value)


def test_yaml_missing_or_unparsable_file_raises_input_error(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(InputError, match="nope.yaml"):
        read_camera_yaml(missing)
    garbage = tmp_path / "garbage.yaml"
    garbage.write_text("%YAML:1.0\n---\nkey: [1, 2\n  : x: :\n")
    with pytest.raises(InputError, match="garbage.yaml"):
        read_camera_yaml(garbage)
