"""Zhang's (2000) calibration from planar targets seen in several views: homographies, the closed form of
``B = K⁻ᵀ K⁻¹``, the extrinsics, the linear radial distortion, then the maximum-likelihood refinement
(the core's adjustment, :mod:`lp.calibration.refine`).

Z. Zhang, "A flexible new technique for camera calibration", IEEE PAMI 22(11), 2000:

* per plane, the homography ``H = [h1 h2 h3] ~ K [r1 r2 t]`` of the target's (X, Y) to the pixels
  (normalised DLT, then Levenberg-Marquardt on the pixel residuals);
* ``r1 ⊥ r2`` and ``|r1| = |r2|`` give two equations linear in the six entries of the symmetric ``B``:
  ``v12ᵀ b = 0``, ``(v11 − v22)ᵀ b = 0`` with
  ``v_ij = (h1i h1j, h1i h2j + h2i h1j, h2i h2j, h3i h1j + h1i h3j, h3i h2j + h2i h3j, h3i h3j)``;
  ≥ 3 planes give ``b`` (smallest singular vector; the pixels Hartley-normalised first); with 2, the skew
  is set to zero (one more equation ``b12 = 0``);
* ``K`` from ``B`` (Zhang's Appendix B), ``r1 = λ K⁻¹h1``, ``r2 = λ K⁻¹h2``, ``r3 = r1 × r2``,
  ``t = λ K⁻¹h3``, ``λ = 1/|K⁻¹h1|`` (sign: the target in front), ``R`` made orthonormal by SVD;
* ``k1, k2`` linear from the ideal projections (Zhang's eq. 13), then the refinement of every parameter
  on the reprojection errors, with ``k1, k2`` (default) and optionally ``p1, p2, k3`` free and zero skew,
  as ``cv2.calibrateCamera`` does (the two reach the same minimum).

A view whose points are not coplanar (the cube of Table 1) is split into its axis-aligned planes, each a
target of its own for the closed form; the refinement keeps one pose per view.
"""
from __future__ import annotations

import numpy as np
import scipy.optimize

from lp.camera import Camera, Intrinsics, Pose

from lp.calibration.common import (single_threaded, point_rms, projective_null_vector, COPLANAR_TOL, CalibrationError, CalibrationResult, hartley_normalization, homogeneous,
                     nearest_rotation, planarity)
from lp.calibration.data import CalibrationData, ViewPoints

__all__ = [
    "calibrate_zhang", "zhang_closed_form", "homography", "intrinsics_from_homographies",
    "extrinsics_from_homography",
]


def homography(xy, q, refine: bool = True) -> np.ndarray:
    """The 3x3 homography ``q̃ ~ H (x, y, 1)`` of ≥ 4 plane points ``xy`` (N, 2) to pixels ``q`` (N, 2):
    normalised DLT, then (``refine``) Levenberg-Marquardt on the pixel residuals. ``H[2, 2] = 1`` scaled."""
    xy, q = np.asarray(xy, float), np.asarray(q, float)
    if len(xy) < 4:
        raise CalibrationError(f"homography: {len(xy)} points, at least 4 are needed")
    T1, T2 = hartley_normalization(xy), hartley_normalization(q)
    a = homogeneous(xy) @ T1.T
    b = homogeneous(q) @ T2.T
    h = projective_null_vector(a, b, "homography: degenerate points (three or more collinear?)")
    H = np.linalg.inv(T2) @ h.reshape(3, 3) @ T1
    H /= H[2, 2]
    if refine:
        X = homogeneous(xy)

        def fun(h):
            p = X @ np.r_[h, 1.0].reshape(3, 3).T
            return (p[:, :2] / p[:, 2:3] - q).ravel()

        def jac(h):
            # u = (h0 x + h1 y + h2) / w, v = (h3 x + h4 y + h5) / w, w = h6 x + h7 y + 1
            p = X @ np.r_[h, 1.0].reshape(3, 3).T
            w = p[:, 2:3]
            uv = p[:, :2] / w
            Xw = X / w
            J = np.zeros((len(X), 2, 8))
            J[:, 0, 0:3] = Xw
            J[:, 1, 3:6] = Xw
            J[:, :, 6:8] = -uv[:, :, None] * Xw[:, None, :2]
            return J.reshape(-1, 8)

        sol = scipy.optimize.least_squares(fun, H.ravel()[:8], jac=jac, method="lm", xtol=1e-15, ftol=1e-15,
                                           gtol=1e-15)
        H = np.r_[sol.x, 1.0].reshape(3, 3)
    return H


def _v(H, i, j):
    h = H.T  # h[k] is the k-th column
    return np.array([h[i][0] * h[j][0], h[i][0] * h[j][1] + h[i][1] * h[j][0], h[i][1] * h[j][1],
                     h[i][2] * h[j][0] + h[i][0] * h[j][2], h[i][2] * h[j][1] + h[i][1] * h[j][2], h[i][2] * h[j][2]])


def intrinsics_from_homographies(Hs, zero_skew: bool | None = None) -> np.ndarray:
    """The camera matrix ``K`` (3x3, with skew) from ≥ 2 plane homographies (pixels Hartley-normalised
    internally). ``zero_skew``: add ``b12 = 0`` (default only with two homographies).

    Raises CalibrationError with fewer than two homographies or when ``B`` is not positive definite
    (parallel planes or too little perspective: K is not determined).
    """
    Hs = [np.asarray(H, float) for H in Hs]
    if len(Hs) < 2:
        raise CalibrationError(f"Zhang: {len(Hs)} plane view(s); the closed form needs at least two "
                               "(three to estimate the skew)")
    zero_skew = len(Hs) < 3 if zero_skew is None else zero_skew
    # normalise the image: pixel -> T pixel, so H' = T H and K' = T K
    corners = np.vstack([(H @ np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1.0]]).T).T for H in Hs])
    c = corners[:, :2] / corners[:, 2:3]
    s = max(np.std(c), 1e-9)
    T = np.array([[1 / s, 0, -c[:, 0].mean() / s], [0, 1 / s, -c[:, 1].mean() / s], [0, 0, 1]])
    rows = []
    for H in Hs:
        Hn = T @ H
        Hn = Hn / np.linalg.norm(Hn)
        rows += [_v(Hn, 0, 1), _v(Hn, 0, 0) - _v(Hn, 1, 1)]
    if zero_skew:
        rows.append(np.array([0, 1.0, 0, 0, 0, 0]))
    V = np.array(rows)
    _, sv, vt = np.linalg.svd(V)
    if len(sv) >= 6 and sv[-2] <= 1e-10 * sv[0]:
        raise CalibrationError("Zhang: the homographies do not determine K (parallel target planes?)")
    b = vt[-1]
    if b[0] < 0:
        b = -b
    B11, B12, B22, B13, B23, B33 = b
    den = B11 * B22 - B12 ** 2
    if not (B11 > 0 and den > 0):
        raise CalibrationError("Zhang: B = K⁻ᵀK⁻¹ is not positive definite (degenerate views: parallel planes, "
                               "too little tilt or too much noise)")
    v0 = (B12 * B13 - B11 * B23) / den
    lam = B33 - (B13 ** 2 + v0 * (B12 * B13 - B11 * B23)) / B11
    if not lam / B11 > 0:
        raise CalibrationError("Zhang: B = K⁻ᵀK⁻¹ is not positive definite (degenerate views)")
    alpha = np.sqrt(lam / B11)
    beta = np.sqrt(lam * B11 / den)
    gamma = -B12 * alpha ** 2 * beta / lam
    u0 = gamma * v0 / beta - B13 * alpha ** 2 / lam
    Kn = np.array([[alpha, gamma, u0], [0, beta, v0], [0, 0, 1.0]])
    return np.linalg.inv(T) @ Kn


def extrinsics_from_homography(K, H) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` of a plane homography ``H ~ K [r1 r2 t]`` (the target in front, R orthonormalised)."""
    Ki = np.linalg.inv(K)
    h1, h2, h3 = (Ki @ H).T
    lam = 1.0 / np.linalg.norm(h1)
    r1, r2, t = lam * h1, lam * h2, lam * h3
    if t[2] < 0:
        r1, r2, t = -r1, -r2, -t
    R = nearest_rotation(np.column_stack([r1, r2, np.cross(r1, r2)]))
    return R, t


def _plane_frame(X):
    """(O, E) with local = Eᵀ (X − O) on the plane Z = 0; identity when the points already are on Z = 0."""
    if np.all(X[:, 2] == 0):
        return np.zeros(3), np.eye(3)
    O = X.mean(axis=0)
    _, _, vt = np.linalg.svd(X - O)
    E = vt.T.copy()
    if np.linalg.det(E) < 0:
        E[:, 2] = -E[:, 2]
    return O, E


def split_planes(vp: ViewPoints, min_points: int = 6) -> list:
    """Index arrays of the planar subsets of a view: the whole view if coplanar, else its axis-aligned planes
    (a coordinate constant on ≥ ``min_points`` non-collinear points), e.g. the faces of a cube."""
    X = vp.X
    if planarity(X) < COPLANAR_TOL:
        return [np.arange(len(X))]
    out = []
    for k in range(3):
        vals, counts = np.unique(np.round(X[:, k], 9), return_counts=True)
        for val, c in zip(vals, counts):
            if c < min_points:
                continue
            idx = np.flatnonzero(np.abs(X[:, k] - val) < 1e-9)
            P = np.delete(X[idx], k, axis=1)
            sv = np.linalg.svd(P - P.mean(axis=0), compute_uv=False)
            if sv[1] > 1e-6 * sv[0]:
                out.append(idx)
    return out


def linear_radial(K, poses_points) -> np.ndarray:
    """Zhang's eq. 13: least-squares ``(k1, k2)`` from ``[(R, t, X, q), ...]`` (ideal projection vs observed)."""
    rows, rhs = [], []
    for R, t, X, q in poses_points:
        pc = X @ R.T + t
        x, y = pc[:, 0] / pc[:, 2], pc[:, 1] / pc[:, 2]
        r2 = x * x + y * y
        u = K[0, 0] * x + K[0, 1] * y + K[0, 2]
        v = K[1, 1] * y + K[1, 2]
        du, dv = u - K[0, 2], v - K[1, 2]
        rows += list(np.column_stack([du * r2, du * r2 ** 2])) + list(np.column_stack([dv * r2, dv * r2 ** 2]))
        rhs += list(q[:, 0] - u) + list(q[:, 1] - v)
    k, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    return k


def zhang_closed_form(data: CalibrationData, views=None, zero_skew=None) -> tuple:
    """Closed form: ``(Intrinsics (k1, k2 linear), poses per view, details)``."""
    names = list(views or data.points)
    Hs, owners, frames = [], [], []
    for v in names:
        vp = data.points[v]
        for idx in split_planes(vp):
            O, E = _plane_frame(vp.X[idx])
            local = (vp.X[idx] - O) @ E
            try:
                H = homography(local[:, :2], vp.q[idx])
            except CalibrationError as exc:
                raise CalibrationError(f"view '{v}': {exc}") from None
            Hs.append(H)
            owners.append((v, idx))
            frames.append((O, E))
    if not Hs:
        raise CalibrationError("Zhang: no planar target found (a view's points must be coplanar, or lie on "
                               "axis-aligned planes of six or more points)")
    K = intrinsics_from_homographies(Hs, zero_skew)
    poses, best = {}, {}
    pp = []
    for H, (v, idx), (O, E) in zip(Hs, owners, frames):
        Rl, tl = extrinsics_from_homography(K, H)
        R = Rl @ E.T
        t = tl - R @ O
        if v not in best or len(idx) > best[v]:
            best[v] = len(idx)
            poses[v] = Pose(R, -R.T @ t)
        vp = data.points[v]
        pp.append((R, t, vp.X[idx], vp.q[idx]))
    k = linear_radial(K, pp)
    w, h = data.size or (None, None)
    intr = Intrinsics(K[0, 0], K[1, 1], K[0, 2], K[1, 2], skew=K[0, 1], k1=k[0], k2=k[1], width=w, height=h)
    return intr, [poses[v] for v in names], {"homographies": [H.tolist() for H in Hs], "n_planes": len(Hs),
                                             "K_closed_form": K.tolist(), "k_linear": k.tolist()}


@single_threaded
def calibrate_zhang(data: CalibrationData, terms=("k1", "k2"), refine: bool = True, views=None,
                    zero_skew=None, equal_f: bool = False, options=None, line_points=None) -> CalibrationResult:
    """Zhang's method on the views of ``data`` with control points: closed form, then (``refine``) the
    maximum-likelihood refinement with ``terms`` free (skew zero; fx, fy, cx, cy and all poses free).
    ``line_points``: extra points on known 3D lines for the refinement (see :func:`lp.calibration.refine.refine`)."""
    from lp.calibration.refine import refine as core_refine

    names = list(views or data.points)
    if not names:
        raise CalibrationError("Zhang needs control points on planar targets (--points or --images)")
    intr, poses, det = zhang_closed_form(data, names, zero_skew)
    notes = []
    res = [Camera(intr, p).project(data.points[v].X) - data.points[v].q for v, p in zip(names, poses)]
    rms = point_rms(np.vstack(res))
    result = CalibrationResult("zhang", intr, poses, names, rms, None, det, notes)
    if not refine:
        return result
    start = Intrinsics.from_vector(np.r_[intr.vector()[:4], 0.0, intr.vector()[5:]], intr.width, intr.height)
    t = tuple(terms)
    if "k1" not in t:
        start.k1 = 0.0
    if "k2" not in t:
        start.k2 = 0.0
    rr = core_refine(start, poses, names, data.points, t, line_points, data.sigma_px, equal_f, None, True, options)
    r = rr.residual_px if rr.residual_px is not None else rr.solution.observation_statistics()["r_px"]
    det["closed_form_rms_px"] = rms
    return CalibrationResult("zhang", rr.intrinsics, rr.poses, names, point_rms(r),
                             None, det, notes, rr)
