"""Rotations: SO(3) exponential/logarithm, elementary rotations and the seed angle sets.

Everything follows docs/conventions.md:

- ``R_cam_world`` maps world coordinates into the OpenCV camera frame (x right, y down, z forward);
- a pose is ``(R_cam_world, C_world)`` with ``p_cam = R_cam_world (p_world - C_world)``;
- ``(rvec, tvec)`` is OpenCV's ``rt_cam_world``: ``p_cam = R(rvec) p_world + tvec``;
- seed 002's phi-omega-kappa: ``R_world_photo = R_y(-phi) R_x(omega) R_z(kappa)``,
  ``R_cam_world = F R_world_photo^T`` with ``F = diag(1, -1, -1)``;
- seed 000's pan-tilt-swing: ``R_world_ccs = R_z(pan) R_x(tilt) R_y(swing)``,
  ``R_cam_world = G R_world_ccs^T`` with ``G = [[1,0,0],[0,0,-1],[0,1,0]]``.

All angles are in radians. Functions take and return plain numpy arrays.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "F_CAM_PHOTO", "G_CAM_CCS", "as_vec3", "check_rotation", "skew", "exp_so3", "log_so3", "R_from_rvec",
    "rvec_from_R", "Rx", "Ry", "Rz", "R_world_photo_from_phi_omega_kappa", "R_cam_world_from_phi_omega_kappa",
    "phi_omega_kappa_from_R_cam_world", "R_world_ccs_from_pan_tilt_swing", "R_cam_world_from_pan_tilt_swing",
    "pan_tilt_swing_from_R_cam_world", "pose_from_rt", "rt_from_pose",
]

#: photo frame (x right, y up, looking along -z) -> OpenCV camera frame: ``p_cam = F_CAM_PHOTO p_photo``.
F_CAM_PHOTO = np.diag([1.0, -1.0, -1.0])

#: seed-000 CCS (looking along +y, z up in the image) -> OpenCV camera frame: ``p_cam = G_CAM_CCS p_ccs``.
G_CAM_CCS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

#: below this value of the cosine of the middle angle an Euler decomposition is treated as gimbal-locked.
GIMBAL_LOCK_TOL = 1e-12

#: tolerance on ``|R^T R - I|`` and ``|det R - 1|`` when an angle extraction checks its input.
ROTATION_CHECK_TOL = 1e-6


# ----------------------------------------------------------------------------------------------
# SO(3) exponential and logarithm
# ----------------------------------------------------------------------------------------------


def as_vec3(w, name: str = "w") -> np.ndarray:
    """Return ``w`` as a float array of shape (3,) (any 3-element input), raising ValueError otherwise."""
    a = np.asarray(w, dtype=float).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"{name} must have 3 elements, got shape {np.shape(w)}")
    return a


def as_mat3(R, name: str = "R") -> np.ndarray:
    """Return ``R`` as a float array of shape (3, 3), raising ValueError otherwise."""
    a = np.asarray(R, dtype=float)
    if a.shape != (3, 3):
        raise ValueError(f"{name} must be 3x3, got shape {a.shape}")
    return a


def check_rotation(R, tol: float = ROTATION_CHECK_TOL) -> np.ndarray:
    """Return ``R`` as a 3x3 float array if it is a rotation (orthonormal, det +1) to ``tol``.

    Raises ValueError if it is not (wrong shape, non-finite, not orthonormal or a reflection).
    """
    a = as_mat3(R)
    if not np.all(np.isfinite(a)):
        raise ValueError("rotation matrix has non-finite entries")
    err = np.max(np.abs(a.T @ a - np.eye(3)))
    if err > tol or abs(np.linalg.det(a) - 1.0) > tol:
        raise ValueError(f"not a rotation matrix (|R^T R - I| = {err:.3g}, det = {np.linalg.det(a):.6g})")
    return a


def skew(w) -> np.ndarray:
    """Cross-product matrix ``[w]_x`` of a 3-vector, so that ``skew(w) @ v == np.cross(w, v)``."""
    x, y, z = as_vec3(w)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _vee(S: np.ndarray) -> np.ndarray:
    """Inverse of :func:`skew` applied to the antisymmetric part of ``S``."""
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def exp_so3(w) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` (axis times angle, radians): Rodrigues' formula.

    ``R = I + (sin t / t) [w]_x + ((1 - cos t) / t^2) [w]_x^2`` with ``t = |w|``. Both coefficients are
    evaluated through ``np.sinc`` (``1 - cos t = 2 sin^2(t/2)``), which is exact at and near ``t = 0``.
    Identical to ``cv2.Rodrigues(w)[0]``.
    """
    w = as_vec3(w)
    t = float(np.linalg.norm(w))
    a = np.sinc(t / np.pi)  # sin(t) / t
    b = 0.5 * np.sinc(t / (2.0 * np.pi)) ** 2  # (1 - cos t) / t^2
    W = skew(w)
    return np.eye(3) + a * W + b * (W @ W)


def _axis_near_pi(R: np.ndarray, c: float, v: np.ndarray) -> np.ndarray:
    """Unit rotation axis of ``R`` from its symmetric part; accurate when the angle is >= pi/2.

    ``(R + R^T)/2 - c I = (1 - c) a a^T``; the column with the largest diagonal gives ``a`` up to sign,
    and the sign is the one that makes ``a . v >= 0`` (``v = sin(angle) a``).
    """
    M = 0.5 * (R + R.T) - c * np.eye(3)
    i = int(np.argmax(np.diag(M)))
    a = M[:, i] / np.linalg.norm(M[:, i])
    return -a if a @ v < 0.0 else a


def log_so3(R) -> np.ndarray:
    """Rotation vector (axis times angle in [0, pi]) of the rotation matrix ``R``: inverse of :func:`exp_so3`.

    The angle is ``atan2(|v|, (trace R - 1)/2)`` with ``v = vee((R - R^T)/2) = sin(angle) axis``, accurate
    over the whole range. For angles below pi/2 the vector is ``v / sinc(angle)``; above, the axis comes
    from the symmetric part of ``R`` (robust near pi). At exactly pi either of the two equivalent
    vectors may be returned. ``R`` is assumed orthonormal (not checked).
    """
    R = as_mat3(R)
    v = _vee(R)
    c = 0.5 * (np.trace(R) - 1.0)
    s = float(np.linalg.norm(v))
    angle = float(np.arctan2(s, c))
    if c > 0.0:
        return v / np.sinc(angle / np.pi)
    return angle * _axis_near_pi(R, c, v)


def R_from_rvec(rvec) -> np.ndarray:
    """Rotation matrix of an OpenCV rotation vector (same as :func:`exp_so3`)."""
    return exp_so3(rvec)


def rvec_from_R(R) -> np.ndarray:
    """OpenCV rotation vector of a rotation matrix (same as :func:`log_so3`)."""
    return log_so3(R)


# ----------------------------------------------------------------------------------------------
# Elementary rotations
# ----------------------------------------------------------------------------------------------


def Rx(a: float) -> np.ndarray:
    """Right-handed rotation by ``a`` radians about x: ``[[1,0,0],[0,cos a,-sin a],[0,sin a,cos a]]``."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def Ry(a: float) -> np.ndarray:
    """Right-handed rotation by ``a`` radians about y: ``[[cos a,0,sin a],[0,1,0],[-sin a,0,cos a]]``."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def Rz(a: float) -> np.ndarray:
    """Right-handed rotation by ``a`` radians about z: ``[[cos a,-sin a,0],[sin a,cos a,0],[0,0,1]]``."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# ----------------------------------------------------------------------------------------------
# Seed 002: phi, omega, kappa
# ----------------------------------------------------------------------------------------------


def R_world_photo_from_phi_omega_kappa(phi: float, omega: float, kappa: float) -> np.ndarray:
    """Seed 002's ``R_world_photo = [[a1,a2,a3],[b1,b2,b3],[c1,c2,c3]] = R_y(-phi) R_x(omega) R_z(kappa)``.

    This is the textbook phi-omega-kappa matrix: ``a1 = cos phi cos kappa - sin phi sin omega sin kappa``,
    ``b3 = -sin omega``, ``c3 = cos phi cos omega``, etc. (docs/conventions.md).
    """
    return Ry(-phi) @ Rx(omega) @ Rz(kappa)


def R_cam_world_from_phi_omega_kappa(phi: float, omega: float, kappa: float) -> np.ndarray:
    """``R_cam_world = F R_world_photo^T`` of seed 002's angles (radians), ``F = diag(1, -1, -1)``."""
    return F_CAM_PHOTO @ R_world_photo_from_phi_omega_kappa(phi, omega, kappa).T


def phi_omega_kappa_from_R_cam_world(R_cam_world) -> tuple[float, float, float]:
    """Seed 002's ``(phi, omega, kappa)`` in radians of a camera rotation: inverse of
    :func:`R_cam_world_from_phi_omega_kappa`.

    Ranges: ``phi, kappa`` in (-pi, pi], ``omega`` in [-pi/2, pi/2] (of the two angle sets giving the
    same matrix, the one with ``cos omega >= 0``). ``kappa`` is taken from ``b1 = cos omega sin kappa``,
    ``b2 = cos omega cos kappa``; ``phi`` and ``omega`` are then read from ``R_world_photo R_z(-kappa)``,
    which keeps the result accurate close to gimbal lock. At gimbal lock (``cos omega`` below
    ``GIMBAL_LOCK_TOL``) only ``phi +- kappa`` is defined and ``kappa = 0`` is chosen.
    Raises ValueError if the input is not a rotation matrix.
    """
    R_wp = (F_CAM_PHOTO @ check_rotation(R_cam_world)).T
    b1, b2 = R_wp[1, 0], R_wp[1, 1]
    kappa = float(np.arctan2(b1, b2)) if np.hypot(b1, b2) > GIMBAL_LOCK_TOL else 0.0
    M = R_wp @ Rz(-kappa)  # = R_y(-phi) R_x(omega)
    phi = float(np.arctan2(M[2, 0], M[0, 0]))
    omega = float(np.arctan2(-M[1, 2], M[1, 1]))
    return phi, omega, kappa


# ----------------------------------------------------------------------------------------------
# Seed 000: pan, tilt, swing
# ----------------------------------------------------------------------------------------------


def R_world_ccs_from_pan_tilt_swing(pan: float, tilt: float, swing: float) -> np.ndarray:
    """Seed 000's ``R_world_ccs = R_z(pan) R_x(tilt) R_y(swing)`` (intrinsic z, x', y'' rotations)."""
    return Rz(pan) @ Rx(tilt) @ Ry(swing)


def R_cam_world_from_pan_tilt_swing(pan: float, tilt: float, swing: float) -> np.ndarray:
    """``R_cam_world = G R_world_ccs^T`` of seed 000's angles (radians), ``G = [[1,0,0],[0,0,-1],[0,1,0]]``.

    At zero angles the camera looks along world +y with world +z up in the image.
    """
    return G_CAM_CCS @ R_world_ccs_from_pan_tilt_swing(pan, tilt, swing).T


def pan_tilt_swing_from_R_cam_world(R_cam_world) -> tuple[float, float, float]:
    """Seed 000's ``(pan, tilt, swing)`` in radians of a camera rotation: inverse of
    :func:`R_cam_world_from_pan_tilt_swing`.

    Ranges: ``pan, swing`` in (-pi, pi], ``tilt`` in [-pi/2, pi/2] (``cos tilt >= 0``). ``swing`` comes
    from the last row of ``R_world_ccs`` (``-cos tilt sin swing``, ``cos tilt cos swing``), then ``pan``
    and ``tilt`` from ``R_world_ccs R_y(-swing) = R_z(pan) R_x(tilt)``. At gimbal lock (``cos tilt`` below
    ``GIMBAL_LOCK_TOL``) only ``pan +- swing`` is defined and ``swing = 0`` is chosen.
    Raises ValueError if the input is not a rotation matrix.
    """
    R_wc = (G_CAM_CCS.T @ check_rotation(R_cam_world)).T
    s_sw, c_sw = -R_wc[2, 0], R_wc[2, 2]
    swing = float(np.arctan2(s_sw, c_sw)) if np.hypot(s_sw, c_sw) > GIMBAL_LOCK_TOL else 0.0
    M = R_wc @ Ry(-swing)  # = R_z(pan) R_x(tilt)
    pan = float(np.arctan2(M[1, 0], M[0, 0]))
    tilt = float(np.arctan2(M[2, 1], M[2, 2]))
    return pan, tilt, swing


# ----------------------------------------------------------------------------------------------
# Poses
# ----------------------------------------------------------------------------------------------


def pose_from_rt(rvec, tvec) -> tuple[np.ndarray, np.ndarray]:
    """``(R_cam_world, C_world)`` of OpenCV's ``(rvec, tvec)``: ``R = exp(rvec)``, ``C = -R^T tvec``."""
    R = exp_so3(rvec)
    return R, -R.T @ as_vec3(tvec, "tvec")


def rt_from_pose(R_cam_world, C_world) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's ``(rvec, tvec)`` of a pose ``(R_cam_world, C_world)``: ``tvec = -R C``."""
    R = as_mat3(R_cam_world, "R_cam_world")
    return log_so3(R), -R @ as_vec3(C_world, "C_world")
