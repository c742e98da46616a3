"""Direct linear transformation (Abdel-Aziz & Karara 1971), the 11-parameter DLT, Hartley-normalised.

For each control point ``X`` (world) and pixel ``q = (u, v)``, ``q̃ ~ P X̃`` with a 3x4 matrix ``P`` of
11 degrees of freedom gives two rows of ``A p = 0``

    [ X̃ᵀ  0ᵀ  −u X̃ᵀ ]
    [ 0ᵀ  X̃ᵀ  −v X̃ᵀ ] p = 0,

solved as the right singular vector of the smallest singular value after Hartley's normalisation of
the pixels (centroid at 0, mean distance √2) and of the points (mean distance √3); ``P`` is then
denormalised and decomposed by RQ into ``K`` (with skew and fx ≠ fy: the DLT's five intrinsics),
``R`` and ``t`` (:func:`lp.calibration.common.decompose_projection`). The DLT has no distortion; a
distortion-free camera is recovered exactly from ≥ 6 non-coplanar points.
"""
from __future__ import annotations

import numpy as np

from lp.camera import Camera

from lp.calibration.common import (single_threaded, point_rms, projective_null_vector, COPLANAR_TOL, CalibrationError, CalibrationResult, check_points, decompose_projection,
                     hartley_normalization, homogeneous, median_intrinsics, planarity, with_size)
from lp.calibration.data import CalibrationData

__all__ = [
    "calibrate_dlt", "dlt_matrix",
]


def dlt_matrix(X, q) -> np.ndarray:
    """The 3x4 projection matrix (``P[2, :3]`` of unit norm, sign with ``det P[:, :3] > 0``) from ≥ 6
    non-coplanar control points ``X`` (N, 3) and their pixels ``q`` (N, 2).

    Raises CalibrationError for fewer than six points, coplanar points (the 11 parameters are then not
    determined) or a rank-deficient system.
    """
    X, q = check_points(X, q, "DLT", 6)
    if planarity(X) < COPLANAR_TOL:
        raise CalibrationError("DLT: the control points are coplanar; the 11 DLT parameters need points off one plane "
                               "(use Zhang's or Tsai's coplanar method for a planar target)")
    T3, T2 = hartley_normalization(X), hartley_normalization(q)
    Xn = homogeneous(X) @ T3.T
    qn = homogeneous(q) @ T2.T
    Pn = projective_null_vector(Xn, qn, "DLT: the linear system has more than one solution "
                                        "(degenerate point configuration)").reshape(3, 4)
    P = np.linalg.inv(T2) @ Pn @ T3
    P /= np.linalg.norm(P[2, :3])
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    return P


@single_threaded
def calibrate_dlt(data: CalibrationData, views=None) -> CalibrationResult:
    """DLT on every view of ``data`` with control points: per view ``P`` -> ``K, R, t``; the result's
    intrinsics are the median over views (each view's own in ``view_intrinsics``)."""
    names = [v for v in (views or list(data.points))]
    if not names:
        raise CalibrationError("DLT needs control points (--points or --images)")
    intrs, poses, det, res = [], [], {}, []
    for v in names:
        vp = data.points[v]
        try:
            P = dlt_matrix(vp.X, vp.q)
        except CalibrationError as exc:
            raise CalibrationError(f"view '{v}': {exc}") from None
        intr, pose = decompose_projection(P)
        intr = with_size(intr, data.size)
        intrs.append(intr)
        poses.append(pose)
        det[v] = {"P": P.tolist()}
        res.append(Camera(intr, pose).project(vp.X) - vp.q)
    intr = median_intrinsics(intrs, *(data.size or (None, None)))
    r = np.vstack(res)
    return CalibrationResult("dlt", intr, poses, names, point_rms(r),
                             intrs if len(names) > 1 else None, {"views": det},
                             ["DLT: linear, no distortion; skew and fx != fy are estimated"])
