"""Tsai's (1987) two-stage calibration with the radial alignment constraint (RAC), coplanar and non-coplanar,
followed by the nonlinear refinement, converted to the core's camera.

Tsai's model (IEEE J. Robotics Autom. RA-3(4), 1987): ``(x, y, z) = R (xw, yw, zw) + T``; undistorted
sensor coordinates ``Xu = f x/z``, ``Yu = f y/z``; radial distortion from distorted to undistorted
``Xu = Xd (1 + κ1 r²)``, ``Yu = Yd (1 + κ1 r²)``, ``r² = Xd² + Yd²``; pixels ``Xf = sx Xd/dx + Cx``,
``Yf = Yd/dy + Cy`` with the sensor pitch ``dx``, ``dy`` (mm; 1 when only pixels are known, which
makes ``f`` px and ``κ1`` px⁻²) and the uncertainty scale factor ``sx``.

Stage 1 (linear, ``Cx``, ``Cy`` taken at the image centre): distortion is radial about the centre, so
``Xd/Yd = x/y`` whatever ``f`` and ``κ1`` (RAC). With ``X'd = dx (Xf − Cx) = sx Xd``:

* non-coplanar (≥ 7 points): ``Yd sx (r1 xw + r2 yw + r3 zw + Tx) = X'd (r4 xw + r5 yw + r6 zw + Ty)`` is
  linear in ``(sx r1, sx r2, sx r3, sx Tx, r4, r5, r6)/Ty``; ``|Ty|`` is the inverse norm of the last
  three, ``sx`` the ratio of the norms, the sign of ``Ty`` the one that gives the point farthest from the
  centre (moved to the world origin for conditioning) the signs of its pixel offsets;
* coplanar (``zw = 0``, ≥ 5 points, ``sx = 1``): ``(r1, r2, Tx, r4, r5)/Ty`` linear, ``Ty²`` from the
  2x2 block's invariants, ``r3, r6`` from orthonormality (sign of ``r6`` opposite to ``r1 r4 + r2 r5``).

Then ``f`` and ``Tz`` from ``[y, −Yd] (f, Tz)ᵀ = w Yd`` (and the same in x), ``w = r7 xw + r8 yw + r9 zw``,
with κ1 = 0; if ``f < 0`` the signs of ``r3, r6, r7, r8`` are flipped and they are solved again.

Stage 2 (Tsai's nonlinear step): ``f``, ``Tz``, ``κ1`` by least squares on the exact equations
``Yd (1 + κ1 r²) = f y/(w + Tz)`` (and x), the other parameters fixed.

Refinement: all parameters (rotation, ``T``, ``f``, ``κ1`` and, non-coplanar, ``Cx``, ``Cy``, ``sx``) by
Levenberg-Marquardt on the pixel residuals, the distortion inverted exactly (Newton on the cubic).

Conversion to the core (docs/conventions.md): ``fx = f sx/dx``, ``fy = f/dy``, ``cx = Cx``, ``cy = Cy`` and
radial ``k1, k2, k3`` fitted by least squares to Tsai's exact factor ``g`` with ``1 = g (1 + κ1 f² ρ² g²)``
(``ρ`` the normalised radius) over the image: exact for κ1 = 0, an approximation otherwise (the inverse
of Tsai's polynomial is not a polynomial; the fit error is reported).
"""
from __future__ import annotations

import numpy as np
import scipy.optimize

from lp.camera import Camera, Intrinsics, Pose
from lp.rotations import exp_so3, log_so3

from lp.calibration.common import (single_threaded, point_rms, COPLANAR_TOL, CalibrationError, CalibrationResult, check_points, median_intrinsics,
                     nearest_rotation, planarity)
from lp.calibration.data import CalibrationData

__all__ = [
    "calibrate_tsai", "tsai_stage1", "tsai_stage2", "tsai_refine", "tsai_project",
]


def _plane_frame(X):
    """(origin O, rotation E with columns e1, e2, n) of coplanar points: local = Eᵀ (X − O)."""
    O = X.mean(axis=0)
    _, _, vt = np.linalg.svd(X - O)
    E = vt.T.copy()
    if np.linalg.det(E) < 0:
        E[:, 2] = -E[:, 2]
    return O, E


def _solve_f_Tz(R, T, Xw, Xd, Yd):
    """Least squares ``f``, ``Tz`` of ``[x, −Xd; y, −Yd] (f, Tz) = w (Xd; Yd)`` (no distortion)."""
    pc = Xw @ R.T + np.r_[T[0], T[1], 0.0]
    x, y, w = pc[:, 0], pc[:, 1], pc[:, 2]
    A = np.vstack([np.column_stack([x, -Xd]), np.column_stack([y, -Yd])])
    b = np.r_[w * Xd, w * Yd]
    (f, Tz), *_ = np.linalg.lstsq(A, b, rcond=None)
    return float(f), float(Tz)


def tsai_stage1(X, q, center, pixel=(1.0, 1.0), coplanar=None) -> dict:
    """Tsai's linear stage: ``{"R", "T", "f", "sx", "kappa1": 0, "Cx", "Cy", "coplanar"}`` (world frame).

    ``center``: the assumed image centre ``(Cx, Cy)`` (px); ``pixel``: ``(dx, dy)`` (mm or 1).
    """
    X, q = check_points(X, q, "Tsai", 5)
    dx, dy = pixel
    Cx, Cy = center
    cop = planarity(X) < COPLANAR_TOL if coplanar is None else coplanar
    Xdp, Yd = dx * (q[:, 0] - Cx), dy * (q[:, 1] - Cy)
    k = int(np.argmax(np.abs(Yd) + np.abs(Xdp)))  # the point farthest from the centre becomes the origin
    if cop:
        O, E = _plane_frame(X)
        Xl = (X - O) @ E
        shift = Xl[k].copy()
        xl = Xl - shift
        xw, yw = xl[:, 0], xl[:, 1]
        A = np.column_stack([Yd * xw, Yd * yw, Yd, -Xdp * xw, -Xdp * yw])
        if np.linalg.matrix_rank(A) < 5:
            raise CalibrationError("Tsai coplanar: the linear system is rank deficient (degenerate points)")
        L, *_ = np.linalg.lstsq(A, Xdp, rcond=None)
        r1, r2, tx, r4, r5 = L
        Sr = r1 ** 2 + r2 ** 2 + r4 ** 2 + r5 ** 2
        D = r1 * r5 - r4 * r2
        if abs(D) > 1e-12 * Sr:
            Ty2 = (Sr - np.sqrt(max(Sr ** 2 - 4 * D ** 2, 0.0))) / (2 * D ** 2)
        else:
            pairs = [(r1, r2), (r4, r5), (r1, r4), (r2, r5)]
            Ty2 = 1.0 / max(a * a + b * b for a, b in pairs)
        Ty = np.sqrt(Ty2) * (1.0 if Yd[k] >= 0 else -1.0)
        r1, r2, r4, r5, Tx = r1 * Ty, r2 * Ty, r4 * Ty, r5 * Ty, tx * Ty
        r3 = np.sqrt(max(1.0 - r1 ** 2 - r2 ** 2, 0.0))
        r6 = -np.sign(r1 * r4 + r2 * r5 or 1.0) * np.sqrt(max(1.0 - r4 ** 2 - r5 ** 2, 0.0))
        row1, row2 = np.array([r1, r2, r3]), np.array([r4, r5, r6])
        Rl = nearest_rotation(np.vstack([row1, row2, np.cross(row1, row2)]))
        sx = 1.0
        Xd = Xdp
        Xw3 = np.column_stack([xw, yw, np.zeros(len(xw))])
        f, Tz = _solve_f_Tz(Rl, np.array([Tx, Ty, 0.0]), Xw3, Xd, Yd)
        if f < 0:
            S = np.array([[1, 1, -1], [1, 1, -1], [-1, -1, 1.0]])
            Rl = Rl * S
            f, Tz = _solve_f_Tz(Rl, np.array([Tx, Ty, 0.0]), Xw3, Xd, Yd)
        Tl = np.array([Tx, Ty, Tz])
        # back to the world frame: p_cam = Rl (Eᵀ (X − O) − shift) + Tl
        R = Rl @ E.T
        T = Tl - Rl @ shift - R @ O
    else:
        if len(X) < 7:
            raise CalibrationError(f"Tsai non-coplanar: {len(X)} control points, at least 7 are needed")
        shift = X[k].copy()
        Xw = X - shift
        xw, yw, zw = Xw.T
        A = np.column_stack([Yd * xw, Yd * yw, Yd * zw, Yd, -Xdp * xw, -Xdp * yw, -Xdp * zw])
        if np.linalg.matrix_rank(A) < 7:
            raise CalibrationError("Tsai non-coplanar: the linear system is rank deficient (degenerate points)")
        L, *_ = np.linalg.lstsq(A, Xdp, rcond=None)
        Ty = 1.0 / np.linalg.norm(L[4:7])
        sx = Ty * np.linalg.norm(L[0:3])
        Ty *= 1.0 if Yd[k] >= 0 else -1.0
        row1 = L[0:3] * Ty / sx
        Tx = L[3] * Ty / sx
        row2 = L[4:7] * Ty
        Rl = nearest_rotation(np.vstack([row1, row2, np.cross(row1, row2)]))
        Xd = Xdp / sx
        f, Tz = _solve_f_Tz(Rl, np.array([Tx, Ty, 0.0]), Xw, Xd, Yd)
        if f < 0:
            S = np.array([[1, 1, -1], [1, 1, -1], [-1, -1, 1.0]])
            Rl = Rl * S
            f, Tz = _solve_f_Tz(Rl, np.array([Tx, Ty, 0.0]), Xw, Xd, Yd)
        R = Rl
        T = np.array([Tx, Ty, Tz]) - R @ shift
    return {"R": R, "T": T, "f": f, "sx": float(sx), "kappa1": 0.0, "Cx": float(Cx), "Cy": float(Cy),
            "coplanar": bool(cop), "dx": float(dx), "dy": float(dy)}


def _distort_radius(ru, kappa1):
    """``rd`` with ``rd (1 + κ1 rd²) = ru`` (Newton from ``rd = ru``); NaN beyond the fold (κ1 < 0)."""
    rd = np.array(ru, float)
    if kappa1 == 0:
        return rd
    for _ in range(50):
        g = rd + kappa1 * rd ** 3 - ru
        dg = 1 + 3 * kappa1 * rd ** 2
        step = g / dg
        rd = rd - step
        if np.all(np.abs(step) <= 1e-15 * (1 + np.abs(rd))):
            break
    bad = (1 + 3 * kappa1 * rd ** 2 <= 0) | ~np.isfinite(rd)
    rd[bad] = np.nan
    return rd


def tsai_project(params: dict, X) -> np.ndarray:
    """Pixels (N, 2) of world points through Tsai's model ``params`` (keys of :func:`tsai_stage1`)."""
    pc = np.asarray(X, float) @ params["R"].T + params["T"]
    f = params["f"]
    Xu, Yu = f * pc[:, 0] / pc[:, 2], f * pc[:, 1] / pc[:, 2]
    ru = np.hypot(Xu, Yu)
    rd = _distort_radius(ru, params["kappa1"])
    s = np.where(ru > 0, rd / np.where(ru > 0, ru, 1.0), 1.0)
    Xd, Yd = Xu * s, Yu * s
    return np.column_stack([params["sx"] * Xd / params["dx"] + params["Cx"], Yd / params["dy"] + params["Cy"]])


def tsai_stage2(params: dict, X, q) -> dict:
    """Tsai's nonlinear stage: ``f``, ``Tz``, ``κ1`` from the exact equations in the undistorted plane."""
    p = dict(params)
    Xd = p["dx"] * (q[:, 0] - p["Cx"]) / p["sx"]
    Yd = p["dy"] * (q[:, 1] - p["Cy"])
    r2 = Xd ** 2 + Yd ** 2
    pc = X @ p["R"].T + np.r_[p["T"][0], p["T"][1], 0.0]
    x, y, w = pc.T

    def fun(th):
        f, Tz, k = th
        d = 1 + k * r2
        z = w + Tz
        return np.r_[(Xd * d - f * x / z) / p["dx"] * p["sx"], (Yd * d - f * y / z) / p["dy"]]

    sol = scipy.optimize.least_squares(fun, [p["f"], p["T"][2], 0.0], method="lm", x_scale="jac",
                                       xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=5000)
    p["f"], Tz, p["kappa1"] = float(sol.x[0]), float(sol.x[1]), float(sol.x[2])
    p["T"] = np.r_[p["T"][0], p["T"][1], Tz]
    return p


def tsai_refine(params: dict, X, q) -> dict:
    """Full nonlinear refinement of Tsai's model on the pixel residuals (LM): rotation, T, f, κ1 and, for a
    non-coplanar target, Cx, Cy and sx."""
    p = dict(params)
    full = not p["coplanar"]
    x0 = np.r_[log_so3(p["R"]), p["T"], p["f"], p["kappa1"] * p["f"] ** 2,
               ([p["Cx"], p["Cy"], p["sx"]] if full else [])]

    def unpack(th):
        out = dict(p)
        out["R"] = exp_so3(th[0:3]) @ np.eye(3)
        out["T"] = th[3:6]
        out["f"] = th[6]
        out["kappa1"] = th[7] / th[6] ** 2
        if full:
            out["Cx"], out["Cy"], out["sx"] = th[8], th[9], th[10]
        return out

    def fun(th):
        r = tsai_project(unpack(th), X) - q
        return np.where(np.isfinite(r), r, 1e3).ravel()

    sol = scipy.optimize.least_squares(fun, x0, method="lm", x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                                       max_nfev=20000)
    out = unpack(sol.x)
    out["R"] = nearest_rotation(out["R"])
    return {k: (float(v) if isinstance(v, np.floating) else v) for k, v in out.items()}


def radial_fit(c: float, rho_max: float, n: int = 200) -> tuple[np.ndarray, float]:
    """OpenCV ``(k1, k2, k3)`` fitting Tsai's factor ``g(ρ)``, ``1 = g (1 + c ρ² g²)`` (``c = κ1 f²``), over
    ``ρ ∈ [0, rho_max]``; returns the coefficients and the largest error of ``ρ g`` (normalised units)."""
    if c == 0:
        return np.zeros(3), 0.0
    rho = np.linspace(0.0, rho_max, n)[1:]
    ru = rho
    rd = _distort_radius(ru, c)
    if np.any(~np.isfinite(rd)):
        raise CalibrationError("Tsai: κ1 folds the image inside its field of view (no inverse)")
    g = rd / ru
    A = np.column_stack([rho ** 2, rho ** 4, rho ** 6])
    k, *_ = np.linalg.lstsq(A, g - 1.0, rcond=None)
    err = np.max(np.abs(rho * (1 + A @ k) - rho * g))
    return k, float(err)


def tsai_to_camera(params: dict, width=None, height=None, rho_max=None) -> tuple[Camera, float]:
    """The core's camera of Tsai's parameters and the largest error (px) of the radial fit."""
    f, sx, dx, dy = params["f"], params["sx"], params["dx"], params["dy"]
    fx, fy = f * sx / dx, f / dy
    if rho_max is None:
        if width:
            corners = np.array([[-0.5, -0.5], [width - 0.5, -0.5], [-0.5, height - 0.5], [width - 0.5, height - 0.5]])
            rho_max = float(np.max(np.hypot((corners[:, 0] - params["Cx"]) / fx, (corners[:, 1] - params["Cy"]) / fy)))
        else:
            rho_max = 1.0
    k, err = radial_fit(params["kappa1"] * f ** 2, rho_max)
    intr = Intrinsics(fx, fy, params["Cx"], params["Cy"], k1=k[0], k2=k[1], k3=k[2], width=width, height=height)
    R = nearest_rotation(params["R"])
    return Camera(intr, Pose(R, -R.T @ np.asarray(params["T"], float))), err * max(fx, fy)


@single_threaded
def calibrate_tsai(data: CalibrationData, views=None, pixel_size=None, center=None, refine: bool = True) -> CalibrationResult:
    """Tsai's calibration of every view with control points (coplanar or not, detected per view).

    ``pixel_size`` (mm, default ``data.pixel_size`` or 1 = pixel units); ``center``: the image centre of
    stage 1 (default the centre of the image, or of the points' bounding box when the size is unknown);
    ``refine``: run the full nonlinear refinement after the two published stages.
    """
    names = [v for v in (views or list(data.points))]
    if not names:
        raise CalibrationError("Tsai needs control points (--points or --images)")
    ps = pixel_size or data.pixel_size or 1.0
    notes = []
    if center is None:
        if data.size is not None:
            center = ((data.size[0] - 1) / 2.0, (data.size[1] - 1) / 2.0)
        else:
            allq = np.vstack([data.points[v].q for v in names])
            center = tuple(0.5 * (allq.min(axis=0) + allq.max(axis=0)))
            notes.append("Tsai: image size unknown; stage 1 takes the centre of the points as the image centre")
    w, h = data.size or (None, None)
    intrs, poses, det, res = [], [], {}, []
    for v in names:
        vp = data.points[v]
        try:
            p = tsai_stage1(vp.X, vp.q, center, (ps, ps))
            p = tsai_stage2(p, vp.X, vp.q)
            if refine:
                p = tsai_refine(p, vp.X, vp.q)
        except CalibrationError as exc:
            raise CalibrationError(f"view '{v}': {exc}") from None
        cam, fit_err = tsai_to_camera(p, w, h)
        intrs.append(cam.intrinsics)
        poses.append(cam.pose)
        det[v] = {"f": p["f"], "kappa1": p["kappa1"], "Cx": p["Cx"], "Cy": p["Cy"], "sx": p["sx"],
                  "T": np.asarray(p["T"]).tolist(), "R": np.asarray(p["R"]).tolist(), "coplanar": p["coplanar"],
                  "pixel_size": ps, "units": "mm" if ps != 1.0 else "px", "radial_fit_error_px": fit_err,
                  "rms_tsai_px": point_rms(tsai_project(p, vp.X) - vp.q)}
        res.append(cam.project(vp.X) - vp.q)
        if p["coplanar"]:
            notes.append(f"view '{v}': coplanar target: Cx, Cy and sx fixed (image centre, 1)")
    r = np.vstack(res)
    return CalibrationResult("tsai", median_intrinsics(intrs, w, h), poses, names, point_rms(r),
                             intrs if len(names) > 1 else None, {"views": det}, notes)
