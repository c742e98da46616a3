"""The seed's method (seed 002 §4.1): camera calibration from three families of parallel straight lines.

Rebuilt from the geometry (the OCR of eqs. 4-15 is garbled; docs/calibration.md gives the derivation):

* **Vanishing points (eqs. 4-7).** Every image line ``l = q1 × q2`` (homogeneous) of a 3D line parallel to
  the world axis ``e_i`` passes through the vanishing point ``V_i ~ K R e_i``. With two lines it is
  ``l_a × l_b``; with more, the unit vector minimising ``Σ_k w_k (l_k · V)²`` (lines normalised so that
  ``l · q`` is a distance; weights ``w_k`` the segment lengths), the smallest eigenvector of
  ``Σ w_k l_k l_kᵀ``, computed in an image frame centred and scaled by the half-diagonal.
* **Interior orientation (eq. 12).** The columns of ``R`` are ``r_i ~ K⁻¹ V_i``; their orthogonality
  ``r_i · r_j = 0`` with ``K = [[f, 0, u0], [0, f, v0], [0, 0, 1]]`` reads, for ``V = (P, Q, R)``,

      (P_iR_j + P_jR_i) u0 + (Q_iR_j + Q_jR_i) v0 − R_iR_j (u0² + v0² + f²) = P_iP_j + Q_iQ_j

  — three equations linear in ``(u0, v0, u0² + v0² + f²)``: the principal point is the orthocentre of
  the triangle of vanishing points and ``f² = −(v_i − p)·(v_j − p)``, real only for an acute triangle.
* **Rotation (eqs. 8-11).** ``r_i = ±K⁻¹V_i / |K⁻¹V_i|``; the sign of each axis comes from the order of
  the segment endpoints (``(u1, v1) → (u2, v2)`` runs towards +axis) or, when there are control points,
  from the candidate that reprojects them best (also the only way to name the axes of unlabelled,
  clustered segments).
* **Translation (eq. 13).** Lines alone do not determine it: without control points the result holds
  ``(u0, v0, f)``, the distortion and ``R``, and the view's translation is reported as undetermined
  (``tvec`` None, a note). From one known point ``M`` (world ``X_M``, pixel ``m``) and one known segment
  ``M → N`` of length ``L`` along a known world direction ``d``: ``α K⁻¹m̃ − β K⁻¹ñ = −L R d`` gives the
  depths ``α, β`` (least squares, 3 equations), and ``t = α K⁻¹m̃ − R X_M``.
* **Distortion (eqs. 14-15), plumb line.** Points on one 3D straight line must be collinear after the
  correction. Linear first: the correction ``δ = −Σ θ_k b_k(x_d)`` (first-order inverse of OpenCV's model;
  the seed's K1, P1, P2 are −k1, −p2, −p1) makes the determinant of each triple (first, last, i) of a
  line vanish; dropping the products of corrections gives a linear least-squares problem in θ. Then
  refined: the OpenCV coefficients minimising the distances of the exactly undistorted points to their
  fitted lines, and the vanishing points, ``(u0, v0, f)`` and the distortion are re-estimated from the
  undistorted segments until they no longer change.

Degenerate data raise :class:`lp.calibration.common.CalibrationError`: fewer than two lines of a direction,
lines of one direction parallel in the image (vanishing point at infinity: that axis is parallel to the
image plane and ``f`` is undetermined), and a triangle of vanishing points that is not acute (no real ``f``).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from lp.camera import Intrinsics, Pose, undistort_normalized

from lp.calibration.common import (single_threaded, TVEC_UNDETERMINED_NOTE, CalibrationError, CalibrationResult, median_intrinsics,
                                   nearest_rotation, point_rms)
from lp.calibration.data import AXES, CalibrationData, Segment

__all__ = [
    "calibrate_lines", "calibrate_view_lines", "ImageFrame", "SEED_TERMS", "vanishing_point",
    "cluster_segments", "intrinsics_from_vanishing_points", "translation_from_point_and_length",
    "plumb_line_linear", "plumb_line_refine", "group_segments", "LineGroup", "translation_from_points",
    "detect_segments", "overlay_segments", "gray_u8", "MIN_LENGTH_FRACTION",
]

#: segments shorter than this fraction of the image diagonal are dropped by :func:`detect_segments`.
MIN_LENGTH_FRACTION = 0.03

#: a vanishing point counts as at infinity when ``|w| <= INFINITY_TOL * |(x, y)|`` in the image frame
#: centred and scaled by the half-diagonal (farther than 10⁶ half-diagonals: the lines are parallel).
INFINITY_TOL = 1e-6

#: distortion terms the plumb-line can estimate, OpenCV names.
DIST_TERMS = ("k1", "k2", "k3", "p1", "p2")

#: default terms of the seed: radial K1 and the two decentering terms.
SEED_TERMS = ("k1", "p1", "p2")


# ----------------------------------------------------------------------------------------------
# image frame and image lines
# ----------------------------------------------------------------------------------------------


@dataclass
class ImageFrame:
    """Normalised image frame: ``x = (q − c) / s`` (``c`` the image centre, ``s`` the half-diagonal)."""

    c: np.ndarray
    s: float

    @classmethod
    def of(cls, size=None, points=None) -> "ImageFrame":
        """From the image size ``(width, height)`` or, when unknown, from the extent of ``points``."""
        if size is not None:
            w, h = size
            return cls(np.array([(w - 1) / 2.0, (h - 1) / 2.0]), 0.5 * float(np.hypot(w, h)))
        p = np.asarray(points, float).reshape(-1, 2)
        lo, hi = p.min(axis=0), p.max(axis=0)
        return cls(0.5 * (lo + hi), max(0.5 * float(np.hypot(*(hi - lo))), 1.0))

    def T(self) -> np.ndarray:
        """3x3 homogeneous map pixels -> normalised."""
        return np.array([[1 / self.s, 0, -self.c[0] / self.s], [0, 1 / self.s, -self.c[1] / self.s], [0, 0, 1.0]])

    def norm(self, q) -> np.ndarray:
        """Normalised coordinates of pixels (..., 2)."""
        return (np.asarray(q, float) - self.c) / self.s


@dataclass
class LineGroup:
    """The points of one image line (the endpoints of the segments lying on one 3D line, in pixels),
    the indices of those segments, their direction label, line id and endpoint order."""

    view: str
    points: np.ndarray
    segments: list
    direction: str | None
    line: str | None
    order: np.ndarray  # sum over its segments of (p2 − p1): which way +axis runs
    start: np.ndarray  # the first endpoint of its first segment
    where: list = field(default_factory=list)

    @property
    def n(self) -> int:
        """Number of points on the line."""
        return len(self.points)


def group_segments(indexed_segments) -> list:
    """:class:`LineGroup` s of ``[(index, Segment), ...]``: segments with the same (view, line id) are one
    group (its direction the label of any of them; CalibrationError if two labels differ); segments
    without id are a group each."""
    groups, by_id = [], {}
    for i, s in indexed_segments:
        key = (s.view, s.line) if s.line is not None else None
        if key is not None and key in by_id:
            g = by_id[key]
            if g.direction is None:
                g.direction = s.direction
            elif s.direction is not None and g.direction != s.direction:
                raise CalibrationError(f"{s.where or 'segment'}: line '{s.line}' has segments with directions "
                                       f"{g.direction or 'none'} and {s.direction or 'none'}")
            g.points = np.vstack([g.points, s.p1, s.p2])
            g.segments.append(i)
            g.order = g.order + (s.p2 - s.p1)
            g.where.append(s.where)
            continue
        g = LineGroup(s.view, np.vstack([s.p1, s.p2]), [i], s.direction, s.line, s.p2 - s.p1, s.p1.copy(), [s.where])
        groups.append(g)
        if key is not None:
            by_id[key] = g
    return groups


def fit_line(points) -> tuple[np.ndarray, float]:
    """Total-least-squares line ``l = (a, b, c)`` with ``a² + b² = 1`` through (M, 2) points, and their extent."""
    p = np.asarray(points, float)
    m = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - m, full_matrices=False)
    d = vt[0]
    n = np.array([-d[1], d[0]])
    proj = (p - m) @ d
    return np.array([n[0], n[1], -n @ m]), float(proj.max() - proj.min())


def vanishing_point(lines, weights=None) -> np.ndarray:
    """Least-squares vanishing point (unit homogeneous 3-vector) of ≥ 2 lines ``(K, 3)`` normalised to
    ``a² + b² = 1``: the smallest eigenvector of ``Σ w_k l_k l_kᵀ`` (exact ``l_a × l_b`` for two lines)."""
    L = np.asarray(lines, float)
    if len(L) < 2:
        raise CalibrationError("a vanishing point needs at least two lines")
    w = np.ones(len(L)) if weights is None else np.asarray(weights, float)
    M = (L * w[:, None]).T @ L
    vals, vecs = np.linalg.eigh(M)
    return vecs[:, 0]


def at_infinity(V, tol: float = INFINITY_TOL) -> bool:
    """True when the homogeneous point ``V`` (normalised image frame) is at infinity to ``tol``."""
    V = np.asarray(V, float)
    return bool(abs(V[2]) <= tol * np.linalg.norm(V[:2]))


def triangle_angles(v) -> np.ndarray:
    """Interior angles (degrees) at the three finite points ``v`` (3, 2)."""
    v = np.asarray(v, float)
    out = []
    for i in range(3):
        a, b = v[(i + 1) % 3] - v[i], v[(i + 2) % 3] - v[i]
        c = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
        out.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return np.array(out)


def intrinsics_from_vanishing_points(vps, frame: ImageFrame | None = None, names=AXES) -> tuple[float, float, float]:
    """``(u0, v0, f)`` (px) from three vanishing points of mutually orthogonal directions (eq. 12).

    ``vps``: (3, 3) homogeneous vanishing points in pixel coordinates (any scale), or in ``frame``'s
    normalised coordinates when a frame is given. Square pixels and zero skew are assumed.
    Raises CalibrationError for a vanishing point at infinity (its lines are parallel in the image: f is
    undetermined), a triangle that is not acute (no real f) or a singular system.
    """
    V = np.asarray(vps, float).reshape(3, 3)
    if frame is None:
        fin = [v[:2] / v[2] for v in V if not at_infinity(v, 1e-12)]
        frame = ImageFrame.of(points=np.array(fin)) if len(fin) >= 2 else ImageFrame(np.zeros(2), 1.0)
        V = (frame.T() @ V.T).T
    for v, name in zip(V, names):
        if at_infinity(v):
            raise CalibrationError(
                f"direction {name}: its image lines are parallel (vanishing point at infinity), so the {name} axis "
                "is parallel to the image plane and the focal length is undetermined; every axis must recede "
                "from the camera")
    pts = V[:, :2] / V[:, 2:3]
    ang = triangle_angles(pts)
    if np.any(ang >= 90.0 - 1e-9):
        i = int(np.argmax(ang))
        raise CalibrationError(
            f"the triangle of vanishing points is not acute (angle {ang[i]:.2f}° at the {names[i]} vanishing point): "
            "the orthogonality constraints give no real focal length (f² <= 0); the lines are not of three "
            "mutually orthogonal directions or are too noisy")
    A, b = np.zeros((3, 3)), np.zeros(3)
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        (Pi, Qi, Ri), (Pj, Qj, Rj) = V[i], V[j]
        A[k] = [Pi * Rj + Pj * Ri, Qi * Rj + Qj * Ri, -Ri * Rj]
        b[k] = Pi * Pj + Qi * Qj
    if np.linalg.cond(A) > 1e12:
        raise CalibrationError("the orthogonality equations (eq. 12) are singular: f is undetermined")
    u0n, v0n, w = np.linalg.solve(A, b)
    f2 = w - u0n ** 2 - v0n ** 2
    if not (np.isfinite(f2) and f2 > 0):
        raise CalibrationError(f"no real focal length: f² = {f2 * frame.s ** 2:.4g} px² <= 0")
    return (float(frame.c[0] + frame.s * u0n), float(frame.c[1] + frame.s * v0n), float(frame.s * np.sqrt(f2)))


def K_matrix(u0: float, v0: float, f: float) -> np.ndarray:
    """``[[f, 0, u0], [0, f, v0], [0, 0, 1]]``."""
    return np.array([[f, 0.0, u0], [0.0, f, v0], [0.0, 0.0, 1.0]])


def axis_directions(vps_px, K) -> np.ndarray:
    """(3, 3) rows: unit camera-frame directions ``K⁻¹V / |K⁻¹V|`` of homogeneous pixel vanishing points
    (sign arbitrary)."""
    D = np.linalg.solve(K, np.asarray(vps_px, float).T).T
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def sign_vote(d_cam, K, groups) -> float:
    """Length-weighted vote (−1..1) that the camera direction ``d_cam`` is +axis for ordered segments:
    a point moving along ``+d`` moves in the image along ``(K d)_xy − q (K d)_z`` (depth > 0)."""
    V = K @ d_cam
    tot = den = 0.0
    for g in groups:
        mv = V[:2] - g.start * V[2]
        n = np.linalg.norm(mv) * np.linalg.norm(g.order)
        if n > 0:
            tot += float(mv @ g.order) / n * np.linalg.norm(g.order)
            den += np.linalg.norm(g.order)
    return tot / den if den > 0 else 0.0


def translation_from_point_and_length(K, R, q_m, X_m, q_n, length: float, direction_world):
    """Eq. 13: ``tvec`` (``p_cam = R p_world + t``) from one known point and one known segment length.

    ``q_m``: pixel (undistorted) of the known point ``X_m``; ``q_n``: pixel of the other end ``N`` of a
    segment ``M → N = M + length · d`` along the world direction ``direction_world`` (unit or not).
    Solves ``α K⁻¹m̃ − β K⁻¹ñ = −length R d`` for the depths and returns ``(t, α, β)``. Raises
    CalibrationError if the segment is seen end-on or a depth is not positive (point behind the camera).
    """
    d = np.asarray(direction_world, float)
    d = d / np.linalg.norm(d)
    m = np.linalg.solve(K, np.r_[np.asarray(q_m, float), 1.0])
    n = np.linalg.solve(K, np.r_[np.asarray(q_n, float), 1.0])
    A = np.column_stack([m, -n])
    if np.linalg.cond(A) > 1e10:
        raise CalibrationError("eq. 13: the two points of the known length are seen along one ray (segment end-on)")
    (alpha, beta), *_ = np.linalg.lstsq(A, -float(length) * (R @ d), rcond=None)
    if not (alpha > 0 and beta > 0):
        raise CalibrationError(f"eq. 13: the known point or the end of the known length is behind the camera "
                               f"(depths {alpha:.4g}, {beta:.4g}); the rotation's axis signs are wrong")
    t = alpha * m - R @ np.asarray(X_m, float)
    return t, float(alpha), float(beta)


# ----------------------------------------------------------------------------------------------
# plumb-line distortion (eqs. 14-15)
# ----------------------------------------------------------------------------------------------


def _basis(x, y, term):
    """OpenCV's distortion basis function of ``term`` at normalised (x, y): its (Δx, Δy) per unit coefficient."""
    r2 = x * x + y * y
    if term == "k1":
        return x * r2, y * r2
    if term == "k2":
        return x * r2 ** 2, y * r2 ** 2
    if term == "k3":
        return x * r2 ** 3, y * r2 ** 3
    if term == "p1":
        return 2 * x * y, r2 + 2 * y * y
    if term == "p2":
        return r2 + 2 * x * x, 2 * x * y
    raise ValueError(f"unknown distortion term {term!r}; expected one of {', '.join(DIST_TERMS)}")


def _check_terms(terms) -> tuple:
    terms = tuple(terms)
    for t in terms:
        if t not in DIST_TERMS:
            raise CalibrationError(f"unknown distortion term '{t}'; the plumb-line estimates {', '.join(DIST_TERMS)}")
    return terms


def _order_along(p):
    m = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - m)
    return p[np.argsort((p - m) @ vt[0])]


def plumb_line_linear(lines_px, u0: float, v0: float, f: float, terms=SEED_TERMS) -> dict:
    """Linear plumb-line estimate (eqs. 14-15) of OpenCV distortion coefficients (first order).

    ``lines_px``: list of (M ≥ 3, 2) distorted pixels, each list the points of one 3D straight line. For
    every line, with ``a``, ``b`` its extreme points and each interior point ``i``, the corrected points
    ``z − Σ θ_k b_k(z)`` (normalised coordinates ``(q − (u0, v0)) / f``) must be collinear: the triangle
    determinant, linearised in θ, divided by ``|z_b − z_a|`` and multiplied by ``f`` (a distance in px),
    is zero. Raises CalibrationError when there are no such lines or the terms are not determined.
    """
    terms = _check_terms(terms)
    rows, rhs = [], []
    c = np.array([u0, v0])
    for pts in lines_px:
        p = np.asarray(pts, float)
        if len(p) < 3:
            continue
        z = _order_along((p - c) / f)
        za, zb = z[0], z[-1]
        base = np.linalg.norm(zb - za)
        if base <= 0:
            continue
        Ba = [np.array(_basis(za[0], za[1], t)) for t in terms]
        Bb = [np.array(_basis(zb[0], zb[1], t)) for t in terms]
        for zi in z[1:-1]:
            Bi = [np.array(_basis(zi[0], zi[1], t)) for t in terms]
            e, g = zb - za, zi - za
            D0 = e[0] * g[1] - e[1] * g[0]
            J = []
            for k in range(len(terms)):
                de, dg = -(Bb[k] - Ba[k]), -(Bi[k] - Ba[k])
                J.append(de[0] * g[1] - de[1] * g[0] + e[0] * dg[1] - e[1] * dg[0])
            rows.append(np.array(J) * f / base)
            rhs.append(-D0 * f / base)
    if not rows:
        raise CalibrationError("the plumb-line distortion needs lines with at least three points "
                               "(segments sharing a 'line' id, or edge points)")
    A, b = np.array(rows), np.array(rhs)
    if len(A) < len(terms):
        raise CalibrationError(f"the plumb-line has {len(A)} collinearity equations for {len(terms)} distortion terms")
    scale = np.linalg.norm(A, axis=0)
    if np.any(scale == 0) or np.linalg.cond(A / scale) > 1e10:
        raise CalibrationError(f"the distortion terms {', '.join(terms)} are not determined by these lines "
                               "(e.g. all lines through the principal point)")
    theta, *_ = np.linalg.lstsq(A / scale, b, rcond=None)
    return {t: float(x) for t, x in zip(terms, theta / scale)}


def _straightness_residuals(lines_px, intr: Intrinsics) -> np.ndarray:
    """Distances (px, normalised × fx) of the undistorted points of each line to their TLS line."""
    if not lines_px:
        return np.zeros(0)
    counts = np.array([len(p) for p in lines_px])
    allp = np.vstack(lines_px)
    x, y = intr.normalized_from_pixels(allp)
    start = np.r_[0, np.cumsum(counts)[:-1]]
    mx = np.add.reduceat(x, start) / counts
    my = np.add.reduceat(y, start) / counts
    dx, dy = x - np.repeat(mx, counts), y - np.repeat(my, counts)
    sxx = np.add.reduceat(dx * dx, start)
    syy = np.add.reduceat(dy * dy, start)
    sxy = np.add.reduceat(dx * dy, start)
    theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # direction of the largest spread
    nx, ny = np.repeat(-np.sin(theta), counts), np.repeat(np.cos(theta), counts)
    return (dx * nx + dy * ny) * intr.fx


def plumb_line_refine(lines_px, intr: Intrinsics, terms=SEED_TERMS, start=None) -> tuple[dict, float]:
    """Refined plumb-line: the OpenCV coefficients ``terms`` (the others as in ``intr``) that make the exactly
    undistorted points of every line collinear (least squares on their distances to the fitted lines).

    Returns (coefficients, RMS straightness residual in px). ``start``: initial coefficients (e.g. from
    :func:`plumb_line_linear`); default those of ``intr``.
    """
    terms = _check_terms(terms)
    lines_px = [np.asarray(p, float) for p in lines_px if len(p) >= 3]
    base = intr.vector()
    idx = [5 + ("k1", "k2", "k3", "p1", "p2").index(t) for t in terms]
    x0 = np.array([(start or {}).get(t, base[i]) for t, i in zip(terms, idx)], float)
    n_res = sum(len(p) for p in lines_px)

    def fun(theta):
        v = base.copy()
        v[idx] = theta
        try:
            r = _straightness_residuals(lines_px, Intrinsics.from_vector(v))
        except ValueError:
            return np.full(n_res, 1e3)
        return r

    if n_res < len(terms) + 2 * len(lines_px):
        raise CalibrationError("too few points on lines for the plumb-line refinement")
    sol = scipy.optimize.least_squares(fun, x0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    r = fun(sol.x)
    return {t: float(x) for t, x in zip(terms, sol.x)}, float(np.sqrt(np.mean(r ** 2))) if r.size else 0.0


# ----------------------------------------------------------------------------------------------
# clustering unlabelled segments (RANSAC on vanishing points)
# ----------------------------------------------------------------------------------------------


def _stacked(groups_norm, mids):
    """(all points (N, 2), their group's midpoint (N, 2), start of each group's run (G,)) for :func:`_inliers`."""
    n = np.array([len(p) for p in groups_norm])
    P = np.vstack(groups_norm) if len(groups_norm) else np.zeros((0, 2))
    M = np.repeat(np.asarray(mids, float).reshape(-1, 2), n, axis=0)
    return P, M, np.r_[0, np.cumsum(n)[:-1]]


def _inliers(V, groups_norm, mids, frame: ImageFrame, threshold_px: float, stacked=None) -> np.ndarray:
    """Boolean per group: all its points lie within ``threshold_px`` of the line joining its midpoint and V
    (vectorised over every point; ``stacked``: :func:`_stacked` of the groups, computed once by callers
    that test many V)."""
    if len(groups_norm) == 0:
        return np.zeros(0, bool)
    P, M, starts = stacked if stacked is not None else _stacked(groups_norm, mids)
    V = np.asarray(V, float)
    # l = (m, 1) × V for every point's group midpoint m
    la = M[:, 1] * V[2] - V[1]
    lb = V[0] - M[:, 0] * V[2]
    lc = M[:, 0] * V[1] - M[:, 1] * V[0]
    nn = np.hypot(la, lb)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.abs(P[:, 0] * la + P[:, 1] * lb + lc) / nn * frame.s
    d = np.where(nn < 1e-14, np.inf, d)
    return np.maximum.reduceat(d, starts) <= threshold_px


def cluster_segments(groups, frame: ImageFrame, threshold_px: float = 2.0, size=None, max_pairs: int = 20000,
                     rng=None, max_candidates: int = 6) -> tuple[list, list]:
    """Cluster unlabelled image lines into three orthogonal directions (RANSAC on vanishing points).

    Sequentially, the vanishing point ``l_a × l_b`` of a pair of lines with the largest total length of
    consistent lines (every point within ``threshold_px`` of the line joining the line's midpoint to the
    point) is found, re-estimated by least squares from its inliers, and its lines removed; up to
    ``max_candidates`` such candidates. All pairs are tried when there are at most ``max_pairs`` of them
    (deterministic), else ``max_pairs`` random ones. Of the triples of candidates with ≥ 2 lines each, the
    one with the largest total length whose triangle is acute with its orthocentre (the principal point)
    inside the image is kept. Returns (three lists of group indices, the unused group indices).
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    pn = [frame.norm(g.points) for g in groups]
    mids = [p.mean(axis=0) for p in pn]
    fits = [fit_line(p) for p in pn]
    L = np.array([f[0] for f in fits])
    w = np.array([f[1] for f in fits])
    remaining = np.ones(len(groups), bool)
    cands = []
    stacked = _stacked(pn, mids)
    for _ in range(max_candidates):
        idx = np.flatnonzero(remaining)
        if len(idx) < 2:
            break
        pairs = list(itertools.combinations(idx, 2))
        if len(pairs) > max_pairs:
            pairs = [tuple(rng.choice(idx, 2, replace=False)) for _ in range(max_pairs)]
        best, best_score = None, 0.0
        for a, b in pairs:
            V = np.cross(L[a], L[b])
            if np.linalg.norm(V) < 1e-14:
                continue
            inl = _inliers(V, pn, mids, frame, threshold_px, stacked) & remaining
            score = w[inl].sum()
            if inl.sum() >= 2 and score > best_score:
                best, best_score = inl, score
        if best is None:
            break
        V = vanishing_point(L[best], w[best])
        inl = _inliers(V, pn, mids, frame, threshold_px, stacked) & remaining
        if inl.sum() >= 2:
            V = vanishing_point(L[inl], w[inl])
            best = inl
        cands.append((V, np.flatnonzero(best)))
        remaining &= ~best
    best_triple, best_score = None, -1.0
    lo, hi = (np.array([-0.5, -0.5]), np.array([size[0] - 0.5, size[1] - 0.5])) if size is not None else (None, None)
    for tri in itertools.combinations(range(len(cands)), 3):
        Vs = np.array([cands[i][0] for i in tri])
        if any(at_infinity(v) for v in Vs):
            continue
        pts = Vs[:, :2] / Vs[:, 2:3]
        if np.any(triangle_angles(pts) >= 90.0):
            continue
        try:
            u0, v0, f = intrinsics_from_vanishing_points(Vs, frame)
        except CalibrationError:
            continue
        if lo is not None:
            if not (lo[0] <= u0 <= hi[0] and lo[1] <= v0 <= hi[1]):
                continue
        elif np.hypot(*frame.norm([u0, v0])) > 1.0:
            continue
        score = sum(w[cands[i][1]].sum() for i in tri)
        if score > best_score:
            best_triple, best_score = tri, score
    if best_triple is None:
        raise CalibrationError(
            f"no three mutually orthogonal directions found among the {len(groups)} unlabelled image lines "
            f"({len(cands)} candidate vanishing point(s) with two or more lines; an acute triangle with the "
            "principal point inside the image is needed)")
    clusters = [list(cands[i][1]) for i in best_triple]
    used = set(itertools.chain(*clusters))
    return clusters, [i for i in range(len(groups)) if i not in used]


# ----------------------------------------------------------------------------------------------
# the method
# ----------------------------------------------------------------------------------------------


def _undistort_px(points, intr: Intrinsics) -> np.ndarray:
    """Ideal (undistorted) pixels of distorted pixels through ``intr`` (no-op without distortion)."""
    if not np.any(intr.vector()[5:]):
        return np.asarray(points, float)
    try:
        x, y = intr.normalized_from_pixels(np.asarray(points, float))
    except ValueError as exc:  # the distortion estimate folds the image: it cannot be undone there
        raise CalibrationError(f"the distortion estimate cannot be undone at these pixels ({exc}); "
                               "estimate fewer terms (--line-terms k1 or none)") from None
    return np.column_stack([intr.fx * x + intr.skew * y + intr.cx, intr.fy * y + intr.cy])


def _vps(groups, clusters, intr, frame):
    """Normalised-frame vanishing points (3, 3) of the clusters, from the undistorted group points."""
    out = []
    for cl in clusters:
        fits = [fit_line(frame.norm(_undistort_px(groups[i].points, intr))) for i in cl]
        out.append(vanishing_point([f[0] for f in fits], [f[1] for f in fits]))
    return np.array(out)


def _line_rms(groups, clusters, V, intr, frame) -> float:
    """RMS distance (px) of the undistorted points of each line to the line joining its centroid and its VP."""
    res = []
    for cl, v in zip(clusters, V):
        for i in cl:
            p = frame.norm(_undistort_px(groups[i].points, intr))
            l = np.cross(np.r_[p.mean(axis=0), 1.0], v)
            nn = np.linalg.norm(l[:2])
            if nn > 0:
                res.append((p @ l[:2] + l[2]) / nn * frame.s)
    r = np.concatenate(res) if res else np.zeros(1)
    return float(np.sqrt(np.mean(r ** 2)))


def _candidate_rotations(D, labelled: bool):
    """Proper rotations from the camera directions D (rows, cluster order): (R, assignment, signs).

    Labelled: the 4 sign choices with det +1. Unlabelled: the 24 signed permutations with det +1."""
    perms = [(0, 1, 2)] if labelled else list(itertools.permutations(range(3)))
    for perm in perms:
        for signs in itertools.product((1.0, -1.0), repeat=3):
            R = np.column_stack([signs[k] * D[perm[k]] for k in range(3)])
            if np.linalg.det(R) > 0:
                yield R, perm, signs


def _anchor_from_points(vp):
    """(index M, index N) of the known point and the far end of the known length among control points."""
    X = vp.X
    m = 0
    n = int(np.argmax(np.linalg.norm(X - X[m], axis=1)))
    if n == m or np.linalg.norm(X[n] - X[m]) == 0:
        raise CalibrationError(f"view '{vp.name}': the translation (eq. 13) needs two distinct control points")
    return m, n


def _pose_from_anchor(K, R, intr, anchor):
    q_m, X_m, q_n, length, d = anchor
    qm, qn = _undistort_px(np.array([q_m, q_n]), intr)
    t, a, b = translation_from_point_and_length(K, R, qm, X_m, qn, length, d)
    return Pose(R, -R.T @ t)


def translation_from_points(intr: Intrinsics, R, vp) -> Pose:
    """Eq. 13 with control points: the :class:`Pose` of rotation ``R`` (``R_cam_world``) whose translation comes
    from the first control point of ``vp`` (:class:`lp.calibration.data.ViewPoints`, ≥ 2 points) and the
    length to the point farthest from it, through the camera ``intr`` (square pixels, distortion undone).
    Raises CalibrationError (fewer than two distinct points, a point behind the camera, a segment end-on)."""
    m, n = _anchor_from_points(vp)
    anchor = (vp.q[m], vp.X[m], vp.q[n], float(np.linalg.norm(vp.X[n] - vp.X[m])), vp.X[n] - vp.X[m])
    return _pose_from_anchor(intr.K(), np.asarray(R, float), intr, anchor)


@single_threaded
def calibrate_view_lines(indexed_segments, points=None, size=None, terms=SEED_TERMS, iterations: int = 10,
                         threshold_px: float = 2.0, anchor=None, view: str = "view") -> tuple:
    """The line method for one view: ``(Intrinsics, Pose, details)``.

    ``indexed_segments``: ``[(index, Segment), ...]`` of the view. ``points``: its
    :class:`lp.calibration.data.ViewPoints` (for the translation and to choose the axis signs/labels) or
    None; ``anchor``: alternatively ``(q_m, X_m, q_n, length, direction_world)`` for eq. 13. ``terms``:
    the distortion terms of the plumb-line (() for none; lines need ≥ 3 points). ``iterations``: passes of
    (vanishing points, interior orientation, plumb-line) on the undistorted segments.
    """
    terms = _check_terms(terms)
    groups = group_segments(indexed_segments)
    if not groups:
        raise CalibrationError(f"view '{view}': no line segments")
    frame = ImageFrame.of(size, np.vstack([g.points for g in groups]))
    labels = [g.direction for g in groups]
    unused, notes = [], []
    labelled = all(l is not None for l in labels)
    if labelled:
        clusters = [[i for i, l in enumerate(labels) if l == a] for a in AXES]
        names = list(AXES)
    elif all(l is None for l in labels):
        clusters, unused = cluster_segments(groups, frame, threshold_px, size)
        names = ["A", "B", "C"]
    else:
        clusters = [[i for i, l in enumerate(labels) if l == a] for a in AXES]
        names = list(AXES)
        for c, a in zip(clusters, AXES):
            if len(c) < 2:
                raise CalibrationError(f"view '{view}': direction {a} has {len(c)} labelled line(s); with unlabelled "
                                       "segments mixed in, each direction needs at least two labelled lines")
        V0 = _vps(groups, clusters, Intrinsics(1, 1, 0, 0), frame)
        pn = [frame.norm(g.points) for g in groups]
        mids = [p.mean(axis=0) for p in pn]
        inl = [_inliers(v, pn, mids, frame, threshold_px) for v in V0]
        for i, l in enumerate(labels):
            if l is None:
                hits = [k for k in range(3) if inl[k][i]]
                if len(hits) == 1:
                    clusters[hits[0]].append(i)
                else:
                    unused.append(i)
    for c, a in zip(clusters, names):
        if len(c) < 2:
            raise CalibrationError(f"view '{view}': direction {a} has {len(c)} image line(s); the line method needs "
                                   "at least two lines per direction (three directions X, Y, Z)")
    intr = Intrinsics(1.0, 1.0, 0.0, 0.0, width=None if size is None else size[0], height=None if size is None else size[1])
    plumb = [groups[i].points for cl in clusters for i in cl if groups[i].n >= 3]
    if terms and not plumb:
        notes.append("no line has three or more points (give several segments per 'line' id): distortion not estimated")
        terms = ()
    history, linear = [], None
    dist = {}
    plumb_rms = None
    for it in range(max(1, iterations)):
        try:
            V_new = _vps(groups, clusters, intr, frame)
            u0, v0, f = intrinsics_from_vanishing_points(V_new, frame, names)
            if terms:
                if it == 0:
                    linear = plumb_line_linear(plumb, u0, v0, f, terms)
                start = linear if it == 0 else dist
                dist_new, rms_new = plumb_line_refine(plumb, Intrinsics(f, f, u0, v0), terms, start)
        except CalibrationError as exc:
            if it == 0:
                raise
            notes.append(f"the distortion iteration stopped after pass {it} ({exc}); the last good pass is kept")
            break
        V = V_new
        if terms:
            dist, plumb_rms = dist_new, rms_new
        new = Intrinsics(f, f, u0, v0, **{k: dist.get(k, 0.0) for k in DIST_TERMS},
                         width=intr.width, height=intr.height)
        change = np.abs(new.vector() - intr.vector())
        intr = new
        history.append((u0, v0, f))
        if not terms or (it > 0 and change[:4].max() < 1e-10 * f and change[5:].max() < 1e-13):
            break
    K = K_matrix(intr.cx, intr.cy, intr.fx)
    V_px = (np.linalg.inv(frame.T()) @ V.T).T
    D = axis_directions(V_px, K)
    # axis signs (and names, when clustered): the endpoint order, or the control points
    votes = [sign_vote(D[k], K, [groups[i] for i in clusters[k]]) for k in range(3)]
    cands = list(_candidate_rotations(D, labelled or names == list(AXES)))
    if anchor is None and points is not None and len(points.X) >= 2:
        m, n = _anchor_from_points(points)
        anchor = (points.q[m], points.X[m], points.q[n], float(np.linalg.norm(points.X[n] - points.X[m])),
                  points.X[n] - points.X[m])
    chosen, how = None, ""
    if points is not None and len(points.X) >= 2 and anchor is not None:
        best = np.inf
        from lp.camera import Camera
        for R, perm, signs in cands:
            try:
                pose = _pose_from_anchor(K, R, intr, anchor)
            except CalibrationError:
                continue
            zc = pose.to_cam(points.X)[:, 2]
            if np.any(zc <= 0):
                continue
            r = Camera(intr, pose).project(points.X) - points.q
            rms = float(np.sqrt(np.mean(r ** 2)))
            if rms < best:
                best, chosen = rms, (R, perm, signs, pose)
        how = "control points"
    if chosen is None and (labelled or names == list(AXES)):
        signs = [1.0 if v >= 0 else -1.0 for v in votes]
        R = np.column_stack([signs[k] * D[k] for k in range(3)])
        if np.linalg.det(R) < 0:
            k = int(np.argmin(np.abs(votes)))
            signs[k] = -signs[k]
            R[:, k] = -R[:, k]
            notes.append(f"the segment order disagrees with a right-handed frame: axis {AXES[k]} flipped")
        chosen = (R, (0, 1, 2), tuple(signs), None)
        how = "segment order"
    if chosen is None:
        R = np.column_stack([D[0], D[1], np.cross(D[0], D[1])])
        chosen = (R, (0, 1, 2), (1.0, 1.0, 1.0), None)
        how = "arbitrary (no control points)"
        notes.append("unlabelled segments without control points: the naming and signs of the axes are arbitrary")
    R, perm, signs, pose = chosen
    R = nearest_rotation(R)
    tvec_known = True
    if pose is None:
        if anchor is None:
            # lines alone: K, the distortion and R are determined, the translation is not (eq. 13 needs a
            # known point and a known length); the pose holds R and a placeholder centre at the origin
            pose = Pose(R, np.zeros(3))
            tvec_known = False
            notes.append(TVEC_UNDETERMINED_NOTE)
        else:
            pose = _pose_from_anchor(K, R, intr, anchor)
    axis_of_cluster = {perm[k]: AXES[k] for k in range(3)}
    used = {axis_of_cluster[c]: sorted(int(s) for i in clusters[c] for s in groups[i].segments) for c in range(3)}
    details = {
        "vanishing_points_px": {axis_of_cluster[c]: (V_px[c, :2] / V_px[c, 2]).tolist() for c in range(3)},
        "triangle_angles_deg": {axis_of_cluster[c]: float(a) for c, a in
                                zip(range(3), triangle_angles((V_px[:, :2] / V_px[:, 2:3])))},
        "segments_used": used,
        "segments_unused": sorted(int(s) for i in unused for s in groups[i].segments),
        "axis_signs_from": how,
        "sign_votes": {axis_of_cluster[c]: float(votes[c]) for c in range(3)},
        "iterations": len(history),
        "interior_history": [list(h) for h in history],
        "plumb_line_linear": linear,
        "plumb_line_refined": dist or None,
        "plumb_line_rms_px": plumb_rms,
        "line_rms_px": _line_rms(groups, clusters, V, intr, frame),
        "clustered": not labelled,
        "tvec_determined": tvec_known,
    }
    return intr, pose, details, notes


@single_threaded
def calibrate_lines(data: CalibrationData, terms=SEED_TERMS, iterations: int = 10, threshold_px: float = 2.0,
                    views=None) -> CalibrationResult:
    """The line method (seed 002 §4.1) on every view of ``data`` that has segments.

    Rotation and ``(u0, v0, f)`` per view from the vanishing points of three orthogonal families of lines
    (labelled X/Y/Z, or clustered when unlabelled), plumb-line distortion ``terms`` (default K1, P1, P2
    as k1, p1, p2), translation from one control point and one known length (the first control point of
    the view and the one farthest from it; without two control points the view's translation is undetermined:
    named in the result's ``tvec_undetermined``). Returns a :class:`CalibrationResult` whose ``intrinsics`` are
    the median over views.
    """
    from lp.camera import Camera

    names = [v for v in (views or data.views()) if data.segments_of(v)]
    if not names:
        raise CalibrationError("the line method needs line segments (--lines)")
    intrs, poses, det, notes, rms = [], [], {}, [], []
    for v in names:
        intr, pose, d, n = calibrate_view_lines(data.segments_of(v), data.points.get(v), data.size, terms,
                                                iterations, threshold_px, view=v)
        intrs.append(intr)
        poses.append(pose)
        d["segments_used_where"] = {a: [data.segments[i].where for i in idx] for a, idx in d["segments_used"].items()}
        det[v] = d
        notes += [f"view '{v}': {s}" for s in n]
        vp = data.points.get(v)
        if vp is not None and d["tvec_determined"]:
            rms.append(Camera(intr, pose).project(vp.X) - vp.q)
    size = data.size
    intr = median_intrinsics(intrs, *(size or (None, None)))
    if rms:
        rms_px, rms_of = point_rms(np.vstack(rms)), "points"
    else:
        rms_px, rms_of = float(np.sqrt(np.mean([det[v]["line_rms_px"] ** 2 for v in names]))), "lines"
    undetermined = [v for v in names if not det[v]["tvec_determined"]]
    return CalibrationResult("lines", intr, poses, names, rms_px, intrs if len(names) > 1 else None,
                             {"views": det}, notes, tvec_undetermined=undetermined, rms_of=rms_of)


# ----------------------------------------------------------------------------------------------
# segments from an image (issue 21, item 4)
# ----------------------------------------------------------------------------------------------


def detect_segments(image, min_length_px: float | None = None, view: str = "image", source: str = "") -> list:
    """Unlabelled :class:`lp.calibration.data.Segment` s of a photograph by OpenCV's line segment detector
    (LSD, ``cv2.createLineSegmentDetector`` with its standard refinement), in lp's pixel convention (the
    centre of the top-left pixel is (0, 0), as LSD's coordinates). ``image``: 8-bit grey or BGR array.
    Segments shorter than ``min_length_px`` (default :data:`MIN_LENGTH_FRACTION` of the image diagonal)
    are dropped; ``where`` names ``source`` and the detector's index. Raises CalibrationError when the
    image is empty."""
    import cv2

    if np.asarray(image).size == 0:
        raise CalibrationError(f"{source or 'image'}: empty image")
    img = gray_u8(image)
    h, w = img.shape[:2]
    if min_length_px is None:
        min_length_px = MIN_LENGTH_FRACTION * float(np.hypot(w, h))
    found = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD).detect(img)[0]
    out = []
    for i, (x1, y1, x2, y2) in enumerate(np.zeros((0, 4)) if found is None else found.reshape(-1, 4)):
        if np.hypot(x2 - x1, y2 - y1) >= min_length_px:
            out.append(Segment(view, (x1, y1), (x2, y2), None, None, f"{source or view}: LSD segment {i}"))
    return out


def gray_u8(image) -> np.ndarray:
    """An 8-bit grey copy of ``image`` (grey, grey + alpha, BGR or BGRA; any dtype:
    :func:`lp.image.features.as_gray`), other dtypes than uint8 stretched to 0-255. ValueError for an
    array that is no image."""
    import cv2

    from lp.image.features import as_gray

    raw = np.asarray(image)
    g = as_gray(raw)
    if raw.dtype == np.uint8:
        return g.astype(np.uint8)
    return cv2.normalize(g, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


#: overlay colours (BGR) of the directions; rejected segments are grey.
OVERLAY_COLOURS = {"X": (40, 40, 230), "Y": (40, 190, 40), "Z": (230, 120, 30)}


def overlay_segments(image, segments, used: dict, thickness: int = 2):
    """A BGR copy of ``image`` with ``segments`` drawn: those listed in ``used`` (axis -> segment indices) in
    the colour of their direction (:data:`OVERLAY_COLOURS`: X red, Y green, Z blue), the others grey."""
    import cv2

    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] >= 3 and img.dtype == np.uint8:
        img = img[:, :, :3].copy()
    else:
        img = cv2.cvtColor(gray_u8(img), cv2.COLOR_GRAY2BGR)
    axis_of = {int(i): a for a, idx in used.items() for i in idx}
    for k, s in enumerate(segments):
        colour = OVERLAY_COLOURS.get(axis_of.get(k), (150, 150, 150))
        p1 = tuple(int(round(c)) for c in s.p1)
        p2 = tuple(int(round(c)) for c in s.p2)
        cv2.line(img, p1, p2, colour, thickness if k in axis_of else 1, cv2.LINE_AA)
    return img
