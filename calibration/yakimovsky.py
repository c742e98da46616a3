"""Yakimovsky & Cunningham (1978) linear calibration of the CAHV camera model, converted to the core's camera.

The CAHV model (Yakimovsky & Cunningham, CGIP 7, 1978; named by Gennery) describes a camera by four
3-vectors: the projection centre ``C``, the unit axis ``A`` and the vectors ``H``, ``V``:

    u = (P − C)·H / (P − C)·A,      v = (P − C)·V / (P − C)·A.

Linear calibration: dividing numerators and denominators by ``d = −A·C`` (the depth of the world
origin along the axis, which must not be zero) gives, with ``a = A/d``, ``h = H/d``, ``w = V/d``,
``h0 = −H·C/d``, ``v0' = −V·C/d``,

    u (a·P + 1) = h·P + h0,      v (a·P + 1) = w·P + v0',

two equations per control point linear in 11 unknowns, solved by ordinary least squares (no
normalisation: unlike the DLT's ‖p‖ = 1, the constraint is that the constant of the denominator is 1).
Then ``|d| = 1/|a|`` (its sign puts the points in front), ``A = d a``, ``H = d h``, ``V = d w`` and
``C = −[H; V; A]⁻¹ (d h0, d v0', d)``.

Conversion (exact): ``h_c = A·H``, ``v_c = A·V`` (principal point), ``h_s = |A × H|``, ``v_s = |A × V|``,
``H' = (H − h_c A)/h_s``, ``V' = (V − v_c A)/v_s``. The camera frame has ``z = A``, ``y = V'`` and
``x = y × z``; then ``fx = h_s H'·x``, ``skew = h_s H'·y``, ``fy = v_s``, ``cx = h_c``, ``cy = v_c``.
No distortion (CAHV is a pinhole; CAHVOR adds it).
"""
from __future__ import annotations

import numpy as np

from lp.camera import Camera, Intrinsics, Pose

from lp.calibration.common import (single_threaded, point_rms, COPLANAR_TOL, CalibrationError, CalibrationResult, check_points, median_intrinsics,
                     nearest_rotation, planarity, with_size)
from lp.calibration.data import CalibrationData

__all__ = [
    "calibrate_yakimovsky", "cahv_linear", "cahv_to_camera", "camera_to_cahv",
]


def cahv_linear(X, q) -> dict:
    """CAHV vectors ``{"C", "A", "H", "V"}`` from ≥ 6 non-coplanar control points by the linear method."""
    X, q = check_points(X, q, "Yakimovsky-Cunningham", 6)
    if planarity(X) < COPLANAR_TOL:
        raise CalibrationError("Yakimovsky-Cunningham: the control points are coplanar (the linear CAHV "
                               "calibration needs points off one plane)")
    n = len(X)
    M = np.zeros((2 * n, 11))
    b = np.zeros(2 * n)
    u, v = q[:, 0], q[:, 1]
    # unknowns: h (3), h0, w (3), v0', a (3)
    M[0::2, 0:3] = X
    M[0::2, 3] = 1.0
    M[0::2, 8:11] = -u[:, None] * X
    b[0::2] = u
    M[1::2, 4:7] = X
    M[1::2, 7] = 1.0
    M[1::2, 8:11] = -v[:, None] * X
    b[1::2] = v
    sol, _, rank, sv = np.linalg.lstsq(M, b, rcond=None)
    if rank < 11:
        raise CalibrationError("Yakimovsky-Cunningham: the linear system is rank deficient (degenerate points, "
                               "or the world origin lies in the camera's principal plane)")
    h, h0, w, v0p, a = sol[0:3], sol[3], sol[4:7], sol[7], sol[8:11]
    na = np.linalg.norm(a)
    if not na > 0:
        raise CalibrationError("Yakimovsky-Cunningham: no axis vector A (a camera at infinity)")
    depth = X @ a + 1.0
    d = (1.0 / na) * (1.0 if np.mean(depth) > 0 else -1.0)
    A, H, V = d * a, d * h, d * w
    C = -np.linalg.solve(np.vstack([H, V, A]), np.array([d * h0, d * v0p, d]))
    return {"C": C, "A": A, "H": H, "V": V}


def cahv_to_camera(cahv: dict, width=None, height=None) -> Camera:
    """The core's :class:`lp.camera.Camera` of CAHV vectors (exact, skew kept; see the module docstring)."""
    C, A, H, V = (np.asarray(cahv[k], float) for k in ("C", "A", "H", "V"))
    A = A / np.linalg.norm(A)
    hc, vc = A @ H, A @ V
    hs, vs = np.linalg.norm(np.cross(A, H)), np.linalg.norm(np.cross(A, V))
    Hp, Vp = (H - hc * A) / hs, (V - vc * A) / vs
    y, z = Vp, A
    x = np.cross(y, z)
    if Hp @ x <= 0:
        raise CalibrationError("Yakimovsky-Cunningham: H and V form a left-handed image frame")
    R = nearest_rotation(np.vstack([x, y, z]))
    intr = Intrinsics(hs * (Hp @ x), vs, hc, vc, skew=hs * (Hp @ y), width=width, height=height)
    return Camera(intr, Pose(R, C))


def camera_to_cahv(camera: Camera) -> dict:
    """CAHV vectors of a distortion-free core camera (inverse of :func:`cahv_to_camera`)."""
    R, C = camera.pose.R_cam_world, camera.pose.C_world
    K = camera.intrinsics.K()
    M = K @ R  # rows: H, V, A
    return {"C": C.copy(), "A": M[2].copy(), "H": M[0].copy(), "V": M[1].copy()}


@single_threaded
def calibrate_yakimovsky(data: CalibrationData, views=None) -> CalibrationResult:
    """Linear CAHV calibration of every view with control points, converted to the core's camera."""
    names = [v for v in (views or list(data.points))]
    if not names:
        raise CalibrationError("Yakimovsky-Cunningham needs control points (--points or --images)")
    intrs, poses, det, res = [], [], {}, []
    w, h = data.size or (None, None)
    for v in names:
        vp = data.points[v]
        try:
            cahv = cahv_linear(vp.X, vp.q)
        except CalibrationError as exc:
            raise CalibrationError(f"view '{v}': {exc}") from None
        cam = cahv_to_camera(cahv, w, h)
        intrs.append(cam.intrinsics)
        poses.append(cam.pose)
        det[v] = {k: val.tolist() for k, val in cahv.items()}
        res.append(cam.project(vp.X) - vp.q)
    r = np.vstack(res)
    return CalibrationResult("yakimovsky", median_intrinsics(intrs, w, h), poses, names,
                             point_rms(r), intrs if len(names) > 1 else None,
                             {"views": det}, ["Yakimovsky-Cunningham: linear CAHV, no distortion"])
