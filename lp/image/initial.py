"""Initial values from image features: circles and spheres from ellipses, boxes from line segments.

``lp measure`` needs a start within a few degrees and per cent of the truth (its first search range,
16 px by default). This module turns detections into such a start for the leaves it can handle,
given a rough one (say 15° and 15 % off): the derivations are in docs/initial-values.md.

Conics (all 3 × 3 symmetric, ``xᵀ C x = 0`` for homogeneous image points ``x``):

- :func:`fit_conic`: the algebraic conic through points (Hartley-normalised, gradient-weighted);
- :func:`ellipse_arcs`: ellipses found in an image by RANSAC over the subpixel edge points (three
  points with their gradient directions per hypothesis), so that a rim whose edge chain runs into
  outlines and other rims is still found (``lp.image.features.ellipses`` fits whole chains);
- :func:`camera_conic`: the conic of detected points in ideal normalised camera coordinates (the
  cone ``Xᵀ Q X = 0`` through the projection centre, in the camera frame).

Circles and spheres from cones:

- :func:`circle_poses_from_cone`: the two circles (centre, normal; radius given) that a circular
  cone cuts out of its planes — the two-fold ambiguity of the pose of a circle from one view;
- :func:`circle_from_views`: one circle from its cones in two or more calibrated views: the pair of
  candidates whose normals and centre rays agree; the radius follows from the triangulated centre;
- :func:`sphere_from_cone` / :func:`sphere_from_views`: a sphere from its outline's cone(s).

Lines:

- :func:`segment_plane`: the plane through a camera centre and an image segment;
- :func:`line_from_planes`: the 3D line in which two or more such planes meet;
- :func:`match_segments`: image segments to a model's projected edges (nearest in angle and distance,
  ambiguous ones rejected);
- :func:`box_rotation_from_segments`: a box's rotation from segments assigned only to its three
  axes (each segment's plane contains its axis), without knowing their edges;
- :func:`box_position_search`: its position and size by a vote of the segments over a grid;
- :func:`box_from_segments`: rotation (orthogonal Procrustes on the 3D lines, refined on every
  segment's plane), position and dimensions (linear least squares) from segments matched to edges;
- :func:`box_from_image_segments`: the three in sequence, re-matching with shrinking tolerances.

:func:`initial_values` puts it together for a CSG part: improved Values for its cylinders, spheres and
boxes, the other leaves unchanged, with a note per leaf saying what was done.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lp.image.features import EdgePoints, LineSegments, line_segments, subpixel_edges
from lp.rotations import exp_so3
from lp.variables import Values

__all__ = ["fit_conic", "conic_center", "conic_ellipse", "ellipse_conic", "conic_distance", "EllipseArc",
           "ellipse_arcs", "camera_conic", "circle_cone", "sphere_cone", "CirclePose",
           "circle_poses_from_cone", "Circle3D", "circle_from_views", "sphere_from_cone", "sphere_from_views",
           "segment_plane", "line_from_planes", "SegmentMatch", "match_segments", "box_edges_2d",
           "box_rotation_from_segments", "box_position_search", "box_from_image_segments",
           "BoxFit", "box_from_segments", "InitialResult", "initial_values", "rotation_error_deg"]


# ================================================================================================
# Conics
# ================================================================================================


def _hartley(q):
    """(T, normalised points): the similarity T taking ``q`` (N, 2) to centroid 0 and mean norm √2."""
    q = np.asarray(q, float)
    m = q.mean(axis=0)
    s = np.sqrt(2.0) / max(float(np.mean(np.linalg.norm(q - m, axis=1))), 1e-300)
    T = np.array([[s, 0.0, -s * m[0]], [0.0, s, -s * m[1]], [0.0, 0.0, 1.0]])
    return T, (q - m) * s


def _rows(q):
    x, y = q[:, 0], q[:, 1]
    return np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], axis=-1)


def _sym(c):
    """3 × 3 symmetric matrices from conic coefficient vectors (..., 6) of a x² + b xy + c y² + d x + e y + f."""
    a, b, cc, d, e, f = (c[..., i] for i in range(6))
    return np.stack([np.stack([a, b / 2, d / 2], -1), np.stack([b / 2, cc, e / 2], -1),
                     np.stack([d / 2, e / 2, f], -1)], -2)


def conic_distance(C, q) -> np.ndarray:
    """First-order (Sampson) distance of points ``q`` (N, 2) to the conic ``C``: |xᵀCx| / ‖∇‖ (units of q)."""
    q = np.atleast_2d(np.asarray(q, float))
    x = np.c_[q, np.ones(len(q))]
    Cx = x @ np.asarray(C, float)
    F = np.sum(Cx * x, axis=1)
    g = 2.0 * np.hypot(Cx[:, 0], Cx[:, 1])
    return np.abs(F) / np.maximum(g, 1e-300)


def fit_conic(q, iterations: int = 3) -> np.ndarray:
    """The conic (3 × 3, unit Frobenius norm) through points ``q`` (N ≥ 5, 2): algebraic least squares
    on Hartley-normalised points, then ``iterations`` re-weightings by the inverse squared gradient
    (which turns the algebraic residual into the Sampson distance)."""
    q = np.asarray(q, float)
    if len(q) < 5:
        raise ValueError(f"a conic needs at least 5 points, got {len(q)}")
    T, qn = _hartley(q)
    A = _rows(qn)
    w = np.ones(len(qn))
    for _ in range(iterations + 1):
        _, _, Vt = np.linalg.svd(A * w[:, None], full_matrices=False)
        Cn = _sym(Vt[-1])
        x = np.c_[qn, np.ones(len(qn))]
        Cx = x @ Cn
        g = np.hypot(Cx[:, 0], Cx[:, 1])
        w = 1.0 / np.maximum(g, 1e-9 * max(float(np.median(g)), 1e-300))
    C = T.T @ Cn @ T
    return C / np.linalg.norm(C)


def conic_center(C) -> np.ndarray:
    """Centre (2,) of a central conic: −A⁻¹ b with ``C = [[A, b], [bᵀ, c]]``."""
    C = np.asarray(C, float)
    return -np.linalg.solve(C[:2, :2], C[:2, 2])


def conic_ellipse(C):
    """(centre (2,), (semi-major, semi-minor), angle of the major axis in degrees from +u towards +v)
    of an ellipse conic; raises ValueError if ``C`` is not a real ellipse."""
    C = np.asarray(C, float)
    A = C[:2, :2]
    if np.linalg.det(A) <= 0:
        raise ValueError("the conic is not an ellipse")
    c0 = conic_center(C)
    k = -(c0 @ C[:2, 2] + C[2, 2])  # (x − c0)ᵀ A (x − c0) = k
    w, V = np.linalg.eigh(A / k)
    if np.any(w <= 0):
        raise ValueError("the conic is an imaginary ellipse")
    a, b = 1.0 / np.sqrt(w[0]), 1.0 / np.sqrt(w[1])
    ang = np.degrees(np.arctan2(V[1, 0], V[0, 0])) % 180.0
    return c0, (float(a), float(b)), float(ang)


def ellipse_conic(center, axes, angle_deg) -> np.ndarray:
    """The conic (3 × 3) of an ellipse with ``center`` (u, v), semi-axes ``axes`` (a along the angle, b
    across) and ``angle_deg`` (from +u towards +v), normalised to unit Frobenius norm."""
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    Rm = np.array([[c, -s], [s, c]])
    A = Rm @ np.diag([1.0 / axes[0] ** 2, 1.0 / axes[1] ** 2]) @ Rm.T
    m = np.asarray(center, float)
    C = np.zeros((3, 3))
    C[:2, :2] = A
    C[:2, 2] = C[2, :2] = -A @ m
    C[2, 2] = m @ A @ m - 1.0
    return C / np.linalg.norm(C)


@dataclass
class EllipseArc:
    """An ellipse found by :func:`ellipse_arcs`: its conic ``C`` (pixels), ``center``, ``axes``,
    ``angle_deg`` (as :class:`lp.image.features.Ellipse`), the inlier edge points ``q`` (n, 2) and their
    gradient directions ``normal``, ``rms`` distance (px) and ``coverage``: the fraction of the
    ellipse's circumference (36 sectors of its parameter) that holds points."""

    C: np.ndarray
    center: np.ndarray
    axes: tuple
    angle_deg: float
    q: np.ndarray
    normal: np.ndarray
    rms: float
    coverage: float

    @property
    def n(self) -> int:
        """Number of inlier edge points."""
        return len(self.q)


def _coverage(center, axes, angle_deg, q, sectors=36) -> float:
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    d = np.asarray(q, float) - center
    x, y = (c * d[:, 0] + s * d[:, 1]) / axes[0], (-s * d[:, 0] + c * d[:, 1]) / axes[1]
    k = np.floor((np.arctan2(y, x) + np.pi) / (2 * np.pi) * sectors).astype(int) % sectors
    return len(np.unique(k)) / sectors


def _normal_agreement(C, q, normal) -> np.ndarray:
    """|cos| of the angle between the conic's gradient at ``q`` and the edge normals."""
    x = np.c_[q, np.ones(len(q))]
    g = (x @ C)[:, :2]
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
    return np.abs(np.sum(g * normal, axis=1))


def ellipse_arcs(image=None, edges: EdgePoints | None = None, sigma: float = 1.0, max_ellipses: int = 6,
                 threshold_px: float = 1.0, min_points: int = 40, min_coverage: float = 0.3,
                 min_axis: float = 5.0, max_axis: float | None = None, iterations: int = 400,
                 seed: int = 0) -> list:
    """Ellipses among the subpixel edge points of an image (:func:`lp.image.features.subpixel_edges`, or
    ``edges`` given), found one after the other by RANSAC.

    A hypothesis is the conic through three random edge points that is also tangent to the edge there
    (each point gives the row of ``xᵀCx = 0`` and that of ``∇(xᵀCx) ∥ normal``: six rows, the least
    singular vector). Its inliers are the points within ``threshold_px`` (Sampson distance) whose
    gradient direction agrees within 25°; the best hypothesis (most inliers, a real ellipse with
    semi-axes in [``min_axis``, ``max_axis``], default the image diagonal) is refitted on its
    inliers (:func:`fit_conic`), its inliers collected again, and kept when it has ``min_points``
    and covers at least ``min_coverage`` of its circumference (two straight outlines are not an
    ellipse). Its points are removed and the search repeated, at most ``max_ellipses`` times.
    Sorted by number of points, largest first."""
    if edges is None:
        if image is None:
            raise ValueError("ellipse_arcs() needs an image or edge points")
        edges = subpixel_edges(image, sigma)
    q_all, n_all = np.asarray(edges.q, float), np.asarray(edges.normal, float)
    if max_axis is None:
        span = np.ptp(q_all, axis=0) if len(q_all) else np.zeros(2)
        max_axis = float(np.hypot(*span)) if image is None else float(np.hypot(*np.shape(image)[:2]))
    rng = np.random.default_rng(seed)
    cos_tol = np.cos(np.radians(25.0))
    left = np.ones(len(q_all), bool)
    out = []
    for _ in range(max_ellipses):
        idx = np.flatnonzero(left)
        if len(idx) < min_points:
            break
        T, qn = _hartley(q_all[idx])
        nn = n_all[idx]  # a similarity keeps directions
        pick = rng.integers(0, len(idx), size=(iterations, 3))
        P, N = qn[pick], nn[pick]  # (I, 3, 2)
        x, y = P[..., 0], P[..., 1]
        one, zero = np.ones_like(x), np.zeros_like(x)
        r1 = np.stack([x * x, x * y, y * y, x, y, one], -1)
        gx = np.stack([2 * x, y, zero, one, zero, zero], -1)
        gy = np.stack([zero, x, 2 * y, zero, one, zero], -1)
        r2 = gx * N[..., 1:2] - gy * N[..., 0:1]
        M = np.concatenate([r1, r2], axis=1)  # (I, 6, 6)
        _, _, Vt = np.linalg.svd(M)
        Cs = _sym(Vt[:, -1, :])  # (I, 3, 3)
        ok = np.linalg.det(Cs[:, :2, :2]) > 0
        X = np.c_[qn, np.ones(len(qn))]
        CX = np.einsum("kij,nj->kni", Cs, X)
        F = np.einsum("kni,ni->kn", CX, X)
        G = CX[..., :2]
        gn = np.linalg.norm(G, axis=-1)
        dist = np.abs(F) / np.maximum(2 * gn, 1e-300) / T[0, 0]
        agree = np.abs(np.einsum("kni,ni->kn", G, nn)) / np.maximum(gn, 1e-300)
        inl = (dist < threshold_px) & (agree > cos_tol)
        score = np.where(ok, inl.sum(axis=1), -1)
        best = None
        for k in np.argsort(-score)[:10]:
            if score[k] < min_points:
                break
            sel = idx[inl[k]]
            try:
                C = fit_conic(q_all[sel])
                for _ in range(2):
                    d = conic_distance(C, q_all[idx])
                    sel = idx[(d < threshold_px) & (_normal_agreement(C, q_all[idx], nn) > cos_tol)]
                    if len(sel) < max(min_points, 5):
                        raise ValueError("too few inliers")
                    C = fit_conic(q_all[sel])
                c0, axes, ang = conic_ellipse(C)
            except (ValueError, np.linalg.LinAlgError):
                continue
            if not (axes[1] >= min_axis and axes[0] <= max_axis):
                continue
            cov = _coverage(c0, axes, ang, q_all[sel])
            if cov < min_coverage:
                continue
            rms = float(np.sqrt(np.mean(conic_distance(C, q_all[sel]) ** 2)))
            best = EllipseArc(C, c0, axes, ang, q_all[sel], n_all[sel], rms, cov)
            break
        if best is None:
            break
        out.append(best)
        d = conic_distance(best.C, q_all)
        left &= ~(d < 2.0 * threshold_px)
    out.sort(key=lambda e: -e.n)
    return out


def camera_conic(camera, q) -> np.ndarray:
    """The cone ``Xᵀ Q X = 0`` (camera frame, unit Frobenius norm) through the projection centre and the
    image points ``q`` (N ≥ 5, 2) of one curve: the points undistorted to ideal normalised
    coordinates and a conic fitted there (:func:`fit_conic`)."""
    x, y = camera.intrinsics.normalized_from_pixels(np.asarray(q, float))
    return fit_conic(np.stack([x, y], 1))


def circle_cone(center_cam, normal_cam, radius) -> np.ndarray:
    """The cone (camera frame, unit norm) through the projection centre and a circle of ``radius``,
    centre ``center_cam`` and plane normal ``normal_cam``:
    ``Q ∝ d² I − d (n cᵀ + c nᵀ) + (|c|² − r²) n nᵀ`` with ``d = n·c`` (docs/initial-values.md)."""
    c = np.asarray(center_cam, float)
    n = np.asarray(normal_cam, float)
    n = n / np.linalg.norm(n)
    d = float(n @ c)
    Q = d * d * np.eye(3) - d * (np.outer(n, c) + np.outer(c, n)) + (c @ c - radius**2) * np.outer(n, n)
    return Q / np.linalg.norm(Q)


def sphere_cone(center_cam, radius) -> np.ndarray:
    """The cone (camera frame, unit norm) of a sphere's outline: ``Q ∝ (|c|² − R²) I − c cᵀ``."""
    c = np.asarray(center_cam, float)
    Q = (c @ c - radius**2) * np.eye(3) - np.outer(c, c)
    return Q / np.linalg.norm(Q)


# ================================================================================================
# Circles and spheres from cones
# ================================================================================================


@dataclass
class CirclePose:
    """A circle in the camera frame: ``center`` (3,), unit ``normal`` (3,) pointing away from the
    camera side of its plane (``normal · center > 0``), ``radius``, and ``center_ray``: the unit
    direction of the centre's viewing ray (the pole of the plane's vanishing line)."""

    center: np.ndarray
    normal: np.ndarray
    radius: float
    center_ray: np.ndarray


def _signed_cone(Q):
    """(eigenvalues λ1 ≥ λ2 > 0 > λ3, eigenvectors as columns) of ±Q with two positive eigenvalues."""
    Q = 0.5 * (np.asarray(Q, float) + np.asarray(Q, float).T)
    w, V = np.linalg.eigh(Q)
    if np.sum(w > 0) < 2:
        w, V = np.linalg.eigh(-Q)
    order = np.argsort(-w)
    w, V = w[order], V[:, order]
    if not (w[1] > 0 > w[2]):
        raise ValueError("the conic is not the image of a real circle (the cone is degenerate)")
    return w, V


def circle_poses_from_cone(Q, radius: float = 1.0) -> list:
    """The two circles of ``radius`` (in the camera frame) whose cone through the projection centre is
    ``Q`` (3 × 3, camera frame, from :func:`camera_conic`).

    With the cone's eigenvalues λ1 ≥ λ2 > 0 > λ3 (eigenvectors v1, v2, v3), the plane of a circular
    section has the normal ``n ∝ ±√(λ1 − λ2) v1 + √(λ2 − λ3) v3``; the image of the centre is the pole
    of the plane's vanishing line, ``x_c ∝ Q⁻¹ n``; the distance to the plane scales with the radius
    (docs/initial-values.md). Returns two :class:`CirclePose` (they coincide when λ1 = λ2)."""
    w, V = _signed_cone(Q)
    Qs = V @ np.diag(w) @ V.T
    a = np.sqrt(max(w[0] - w[1], 0.0))
    b = np.sqrt(w[1] - w[2])
    out = []
    for s in (1.0, -1.0):
        n = (s * a * V[:, 0] + b * V[:, 2]) / np.hypot(a, b)
        xc = np.linalg.solve(Qs, n)
        if xc[2] < 0:
            xc = -xc
        if n @ xc < 0:
            n = -n
        c1 = xc / (n @ xc)  # the centre on the plane n·X = 1
        u = np.cross(n, V[:, 1] if abs(n @ V[:, 1]) < 0.9 else V[:, 0])
        u /= np.linalg.norm(u)
        r1 = np.sqrt(-(c1 @ Qs @ c1) / (u @ Qs @ u))  # the radius on that plane
        k = radius / r1
        out.append(CirclePose(k * c1, n, float(radius), xc / np.linalg.norm(xc)))
    return out


@dataclass
class Circle3D:
    """A circle in the world: ``center`` (3,), unit ``normal`` (3,) (sign arbitrary unless oriented),
    ``radius``; ``gap``: the distance between the centre rays at their closest (mm, a check),
    ``normal_spread_deg``: the angle between the views' normals."""

    center: np.ndarray
    normal: np.ndarray
    radius: float
    gap: float
    normal_spread_deg: float


def _triangulate(origins, dirs):
    """The point nearest to rays (origins (K, 3), unit dirs (K, 3)) in least squares; and the rms distance."""
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for o, d in zip(origins, dirs):
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ o
    p = np.linalg.solve(A, b)
    res = [np.linalg.norm((np.eye(3) - np.outer(d, d)) @ (p - o)) for o, d in zip(origins, dirs)]
    return p, float(np.sqrt(np.mean(np.square(res))))


def _angle_deg(a, b, signless=True) -> float:
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(abs(c) if signless else c, -1.0, 1.0))))


def circle_from_views(cameras, cones, radius: float | None = None, normal_hint=None) -> Circle3D:
    """One circle from its cones (:func:`camera_conic`) in two or more calibrated views.

    Each view offers two candidate planes (:func:`circle_poses_from_cone`); of every combination the
    one is taken whose world normals agree best and whose centre rays meet closest (angle in degrees
    plus gap over the scale of the scene), ``normal_hint`` (world) breaking near ties. The centre is
    the triangulated point of the chosen centre rays; the radius, unless given, follows in each view
    from the distance of that centre to the camera along the plane normal (the cone fixes the ratio
    radius / distance), averaged. With ``radius`` given and one view, the candidate nearest to
    ``normal_hint`` is used."""
    import itertools

    cams, cones = list(cameras), list(cones)
    if len(cams) != len(cones) or not cams:
        raise ValueError("give one cone per camera")
    cand = []
    for cam, Q in zip(cams, cones):
        Rcw = cam.pose.R_cam_world
        poses = circle_poses_from_cone(Q, 1.0)
        cand.append([(Rcw.T @ p.normal, Rcw.T @ p.center_ray, p, cam) for p in poses])
    hint = None if normal_hint is None else np.asarray(normal_hint, float) / np.linalg.norm(normal_hint)
    if len(cams) == 1:
        if radius is None:
            raise ValueError("one view gives a circle only with its radius")
        opts = cand[0]
        k = 0 if hint is None else int(np.argmin([_angle_deg(o[0], hint) for o in opts]))
        nw, _, p, cam = opts[k]
        c_cam = p.center * radius
        return Circle3D(cam.pose.to_world(c_cam), nw, float(radius), 0.0, 0.0)
    scale = np.mean([np.linalg.norm(c.pose.C_world - cams[0].pose.C_world) for c in cams[1:]])
    best = None
    for combo in itertools.product(*[range(len(c)) for c in cand]):
        sel = [cand[i][k] for i, k in enumerate(combo)]
        n0 = sel[0][0]
        ns = [s[0] * np.sign(s[0] @ n0) for s in sel]
        spread = max(_angle_deg(n, n0) for n in ns)
        p, gap = _triangulate([s[3].pose.C_world for s in sel], [s[1] for s in sel])
        nm = np.mean(ns, axis=0)
        nm /= np.linalg.norm(nm)
        tie = 0.0 if hint is None else 1e-3 * _angle_deg(nm, hint)
        score = spread + np.degrees(gap / scale) + tie
        if best is None or score < best[0]:
            best = (score, sel, ns, nm, p, gap, spread)
    _, sel, ns, nm, p, gap, spread = best
    if radius is None:
        rs = []
        for (nw, _, pose, cam), n in zip(sel, ns):
            d = abs(n @ (p - cam.pose.C_world))  # the distance of the camera to the plane
            rs.append(pose.radius / abs(pose.normal @ pose.center) * d)  # r1 · d (pose is at d = 1 / n·c)
        radius = float(np.mean(rs))
    return Circle3D(p, nm, float(radius), gap, spread)


def sphere_from_cone(Q):
    """(axis (3,) unit, towards the sphere, in the camera frame; half-angle α in radians) of the cone
    of a sphere's outline: the eigenvector of the eigenvalue of single sign, ``tan²α = −λ3/λ̄12``
    (the two others averaged: a noisy outline's cone is not exactly circular)."""
    w, V = _signed_cone(Q)
    axis = V[:, 2] * np.sign(V[2, 2] if V[2, 2] != 0 else 1.0)
    lam = 0.5 * (w[0] + w[1])
    return axis, float(np.arctan(np.sqrt(-w[2] / lam)))


def sphere_from_views(cameras, cones, radius: float | None = None):
    """(centre (3,) world, radius, gap) of a sphere from its outline cones in calibrated views: the
    centre on each cone's axis, triangulated over two or more views (radius = distance · sin α,
    averaged), or with one view at the distance ``radius / sin α`` (radius required)."""
    axes, origins, alphas = [], [], []
    for cam, Q in zip(cameras, cones):
        a, al = sphere_from_cone(Q)
        axes.append(cam.pose.R_cam_world.T @ a)
        origins.append(cam.pose.C_world)
        alphas.append(al)
    if len(axes) == 1:
        if radius is None:
            raise ValueError("one view gives a sphere only with its radius")
        return origins[0] + axes[0] * radius / np.sin(alphas[0]), float(radius), 0.0
    p, gap = _triangulate(origins, axes)
    if radius is None:
        radius = float(np.mean([np.linalg.norm(p - o) * np.sin(al) for o, al in zip(origins, alphas)]))
    return p, float(radius), gap


# ================================================================================================
# Lines
# ================================================================================================


def segment_plane(camera, q0, q1):
    """(unit normal n (3,), offset n·C) of the plane ``n·p = n·C`` (world) through the projection
    centre C and the viewing rays of the image points ``q0``, ``q1`` (undistorted)."""
    _, d = camera.ray(np.array([q0, q1], float))
    n = np.cross(d[0], d[1])
    n /= np.linalg.norm(n)
    return n, float(n @ camera.pose.C_world)


def line_from_planes(normals, offsets):
    """(point (3,), unit direction (3,)) of the line where planes ``nᵢ·p = oᵢ`` (two or more, not all
    parallel) meet: the direction is the least singular vector of the stacked normals, the point the
    least-squares solution nearest to the origin."""
    N = np.asarray(normals, float)
    o = np.asarray(offsets, float)
    _, _, Vt = np.linalg.svd(N)
    d = Vt[-1]
    A = np.vstack([N, d])
    p = np.linalg.lstsq(A, np.r_[o, 0.0], rcond=None)[0]
    return p, d / np.linalg.norm(d)


@dataclass
class SegmentMatch:
    """Image segments matched to one model edge: ``edge`` (its index), ``p0``, ``p1`` (K, 2) the
    segments' end points, ``score`` of the best."""

    edge: int
    p0: np.ndarray
    p1: np.ndarray
    score: float


def match_segments(segments: LineSegments, model_edges, max_angle_deg: float = 20.0, max_dist_px: float = 30.0,
                   ambiguity: float = 0.7) -> list:
    """Image segments to projected model edges ``model_edges`` ((M, 2, 2): end points in px).

    A segment is a candidate for an edge when its direction is within ``max_angle_deg`` of the edge's,
    its end points within ``max_dist_px`` of the edge's line and its extent overlaps the edge's; its
    score is angle / max_angle + distance / max_dist. It goes to its best edge unless its second best
    edge scores less than best / ``ambiguity`` (ambiguous: dropped). An edge keeps its best segment
    and the other segments collinear with it (fragments of the same edge, within 3 px and 3°);
    edges whose candidates include another line scoring less than best / ``ambiguity`` are dropped
    as ambiguous. Returns :class:`SegmentMatch` per matched edge."""
    E = np.asarray(model_edges, float).reshape(-1, 2, 2)
    if len(segments) == 0 or len(E) == 0:
        return []
    s0, s1 = segments.p0, segments.p1
    sd = segments.direction()
    ed = E[:, 1] - E[:, 0]
    elen = np.linalg.norm(ed, axis=1)
    ed = ed / np.maximum(elen, 1e-300)[:, None]
    en = np.c_[-ed[:, 1], ed[:, 0]]
    cosang = np.abs(sd @ ed.T)  # (S, M)
    ang = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
    d0 = np.abs(np.einsum("sk,mk->sm", s0, en) - np.sum(E[:, 0] * en, axis=1))
    d1 = np.abs(np.einsum("sk,mk->sm", s1, en) - np.sum(E[:, 0] * en, axis=1))
    dist = np.maximum(d0, d1)
    t0 = np.einsum("sk,mk->sm", s0, ed) - np.sum(E[:, 0] * ed, axis=1)
    t1 = np.einsum("sk,mk->sm", s1, ed) - np.sum(E[:, 0] * ed, axis=1)
    lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
    overlap = (hi > 0.05 * elen) & (lo < 0.95 * elen)
    ok = (ang < max_angle_deg) & (dist < max_dist_px) & overlap
    score = np.where(ok, ang / max_angle_deg + dist / max_dist_px, np.inf)
    owner = np.full(len(s0), -1)
    for s in range(len(s0)):
        o = np.argsort(score[s])
        if not np.isfinite(score[s, o[0]]):
            continue
        if len(o) > 1 and np.isfinite(score[s, o[1]]) and score[s, o[1]] * ambiguity < score[s, o[0]]:
            continue
        owner[s] = o[0]
    out = []
    for m in range(len(E)):
        cands = np.flatnonzero(owner == m)
        if not len(cands):
            continue
        b = cands[np.argmin(score[cands, m])]
        n_b = np.array([-sd[b, 1], sd[b, 0]])
        same = []
        other_best = np.inf
        for s in cands:
            coll = (_angle_deg(np.r_[sd[s], 0], np.r_[sd[b], 0]) < 3.0
                    and max(abs((s0[s] - s0[b]) @ n_b), abs((s1[s] - s0[b]) @ n_b)) < 3.0)
            if coll:
                same.append(s)
            else:
                other_best = min(other_best, score[s, m])
        if other_best * ambiguity < score[b, m]:
            continue
        out.append(SegmentMatch(m, s0[same], s1[same], float(score[b, m])))
    return out


def _box_edge_list():
    """The 12 box edges as (a: the axis along the edge, b, sign of its offset, c, sign of its offset):
    x edges first, then y, then z; offsets ∓ half the size across x and y, 0 or H across z."""
    out = []
    for a in range(3):
        b, c = [i for i in range(3) if i != a]
        for sb in (-1, 1):
            for sc in (-1, 1):
                out.append((a, b, sb, c, sc))
    return out


_BOX_EDGES = _box_edge_list()


def _box_offsets(dims):
    """{axis: (−value, +value)} of the box faces in its frame: x ±L/2, y ±W/2, z 0 and H."""
    L, W, H = dims
    return {0: (-L / 2, L / 2), 1: (-W / 2, W / 2), 2: (0.0, H)}


def box_edges_2d(camera, R, t, dims, visible_only: bool = True):
    """(indices into the 12 box edges, their projected end points (M, 2, 2)) of a box with pose (R, t)
    and dimensions (L, W, H) in ``camera``; with ``visible_only`` the edges with at least one adjacent
    face turned towards the camera (exact for a convex box on its own)."""
    off = _box_offsets(dims)
    C = camera.pose.C_world
    idx, pts = [], []
    for k, (a, b, sb, c, sc) in enumerate(_BOX_EDGES):
        x = np.zeros(3)
        x[b] = off[b][(sb + 1) // 2]
        x[c] = off[c][(sc + 1) // 2]
        e0, e1 = x.copy(), x.copy()
        e0[a], e1[a] = off[a]
        P = np.array([t + R @ e0, t + R @ e1])
        if visible_only:
            front = False
            for ax, sg in ((b, sb), (c, sc)):
                nrm = R[:, ax] * sg
                face_pt = 0.5 * (P[0] + P[1])
                if nrm @ (C - face_pt) > 0:
                    front = True
            if not front:
                continue
        zc = camera.pose.to_cam(P)[:, 2]
        if np.any(zc <= 0):
            continue
        idx.append(k)
        pts.append(camera.project(P))
    return np.array(idx, int), np.array(pts).reshape(-1, 2, 2)


@dataclass
class BoxFit:
    """A box from segments: ``R`` (R_world_prim), ``t`` (centre of the bottom face), ``dims`` (L, W, H),
    ``n_lines`` 3D lines (edges matched in two or more views), ``n_segments`` matched segments,
    ``rms_mm`` distance of the model edges to the segments' planes, ``determined`` (which of L, W, H
    and the three position components the segments fix; the others keep the start's)."""

    R: np.ndarray
    t: np.ndarray
    dims: np.ndarray
    n_lines: int
    n_segments: int
    rms_mm: float
    determined: tuple


def _procrustes(dirs):
    """The rotation R maximising Σ dₖ · R e_{aₖ} (orthogonal Procrustes, SVD): ``dirs`` list of
    (axis index, unit direction in the world, weight)."""
    M = np.zeros((3, 3))
    for a, d, w in dirs:
        M += w * np.outer(d, np.eye(3)[a])
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def _refine_rotation(rows, R, iterations: int = 10):
    """Gauss-Newton on ``nₖ · R e_{aₖ} = 0`` (``rows``: (unit plane normal, axis index)), R ← R Exp(δ)."""
    R = np.asarray(R, float).copy()
    for _ in range(iterations):
        r = np.array([n @ R[:, a] for n, a in rows])
        J = np.array([-(n @ R) @ _skew(np.eye(3)[a]) for n, a in rows])
        delta = np.linalg.lstsq(J, -r, rcond=None)[0]
        R = R @ exp_so3(delta)
        if np.linalg.norm(delta) < 1e-13:
            break
    return R


def box_rotation_from_segments(cameras, segments_per_view, R0, t0, dims0, max_angle_deg: float = 25.0,
                               margin: float = 0.5, rounds: int = 3):
    """(R_world_prim, number of segments used) of a box from line segments without knowing which
    edge each belongs to: only which of the box's three axes.

    Each segment within the box's projected bounding box (widened by ``margin`` of its size) whose
    direction is within ``max_angle_deg`` of the projection of one axis of the start ``R0`` at the
    segment's place (the direction towards that axis's vanishing point) and at least 10° nearer to
    it than to the others is assigned to that axis; its plane's normal n must then be perpendicular
    to R e_a, which Gauss-Newton solves for R over all views (:func:`_refine_rotation`). Repeated
    ``rounds`` times with the tolerance shrinking to 5°. The translation and the dimensions only
    decide which segments are near the box; a start 15-25° off converges when the image shows
    segments of at least two axes."""
    R = np.asarray(R0, float).copy()
    tol = max_angle_deg
    used = 0
    for _ in range(rounds):
        rows = []
        for cam, seg in zip(cameras, segments_per_view):
            if len(seg) == 0:
                continue
            idx, E = box_edges_2d(cam, R, t0, dims0, visible_only=False)
            if not len(idx):
                continue
            P = E.reshape(-1, 2)
            lo, hi = P.min(axis=0), P.max(axis=0)
            w = margin * (hi - lo)
            mid = 0.5 * (seg.p0 + seg.p1)
            near = np.all((mid > lo - w) & (mid < hi + w), axis=1)
            x0 = np.stack(cam.intrinsics.normalized_from_pixels(seg.p0), 1)
            x1 = np.stack(cam.intrinsics.normalized_from_pixels(seg.p1), 1)
            xm = 0.5 * (x0 + x1)
            ds = x1 - x0
            ds /= np.maximum(np.linalg.norm(ds, axis=1, keepdims=True), 1e-300)
            ang = np.zeros((len(ds), 3))
            for a in range(3):
                d = cam.pose.R_cam_world @ R[:, a]
                da = d[None, :2] - xm * d[2]  # the image direction of axis a at each segment
                da /= np.maximum(np.linalg.norm(da, axis=1, keepdims=True), 1e-300)
                ang[:, a] = np.degrees(np.arccos(np.clip(np.abs(np.sum(da * ds, axis=1)), 0, 1)))
            order = np.sort(ang, axis=1)
            best = np.argmin(ang, axis=1)
            ok = near & (order[:, 0] < tol) & (order[:, 1] > order[:, 0] + 10.0)
            for k in np.flatnonzero(ok):
                n, _ = segment_plane(cam, seg.p0[k], seg.p1[k])
                rows.append((n, int(best[k])))
        if len({a for _, a in rows}) < 2 or len(rows) < 3:
            break
        R = _refine_rotation(rows, R)
        used = len(rows)
        tol = max(tol / 2.5, 5.0)
    return R, used


def box_from_segments(cameras, matches_per_view, R0, t0, dims0, prior_sigma: float | None = None) -> BoxFit:
    """A box from segments matched to its edges in calibrated views (``matches_per_view``: per camera
    the :class:`SegmentMatch` list of :func:`match_segments`, edge indices into the 12 box edges).

    1. Every edge matched in two or more views gives a 3D line (:func:`line_from_planes` of the
       segments' planes); their directions, signed like the start's axes, give the rotation by
       orthogonal Procrustes (only when they span two axes; else the start ``R0``).
    2. The rotation is refined by Gauss-Newton on ``nₖ · R e_{aₖ} = 0`` over every matched segment's
       plane normal nₖ (also those seen in one view).
    3. With R fixed, position t and dimensions (L, W, H) are linear: the midpoint of each matched edge,
       ``t + R x(L, W, H)``, lies on each of its segments' planes; least squares with a weak prior
       (σ ``prior_sigma``, default 10 × the size of the box) towards the start, which keeps what no
       segment fixes.
    """
    cams = list(cameras)
    planes = {}  # edge index -> list of (normal, offset, camera index, segment count)
    for i, (cam, matches) in enumerate(zip(cams, matches_per_view)):
        for m in matches:
            for a, b in zip(m.p0, m.p1):
                n, o = segment_plane(cam, a, b)
                planes.setdefault(m.edge, []).append((n, o, i))
    if not planes:
        raise ValueError("no segment matched an edge of the box")
    dims0 = np.asarray(dims0, float)
    size = float(np.linalg.norm(dims0))
    dirs = []
    for e, pl in planes.items():
        if len({p[2] for p in pl}) < 2:
            continue
        _, d = line_from_planes([p[0] for p in pl], [p[1] for p in pl])
        a = _BOX_EDGES[e][0]
        d = d * np.sign(d @ R0[:, a])
        dirs.append((a, d, 1.0))
    R = np.asarray(R0, float).copy()
    if len({a for a, _, _ in dirs}) >= 2:
        R = _procrustes(dirs)
    rows = [(p[0], _BOX_EDGES[e][0]) for e, pl in planes.items() for p in pl]
    if len({a for _, a in rows}) >= 2 and len(rows) >= 3:
        R = _refine_rotation(rows, R)
    # linear least squares for θ = (t, L, W, H)
    sig = 10.0 * size if prior_sigma is None else float(prior_sigma)
    A, y = [], []
    for e, pl in planes.items():
        a, b, sb, c, sc = _BOX_EDGES[e]
        # x(θ) = G θ_dims + g0: the edge's midpoint in the box frame
        G = np.zeros((3, 3))
        g0 = np.zeros(3)
        for ax, sg in ((b, sb), (c, sc)):
            if ax == 2:
                G[2, 2] = 1.0 if sg > 0 else 0.0
            else:
                G[ax, ax] = 0.5 * sg
        if a == 2:
            G[2, 2] = 0.5
        for n, o, _ in pl:
            A.append(np.r_[n, (n @ R) @ G])
            y.append(o - n @ (R @ g0))
    A, y = np.array(A), np.array(y)
    theta0 = np.r_[t0, dims0]
    Ap = np.vstack([A, np.eye(6) / sig * 1.0])
    yp = np.r_[y, theta0 / sig]
    theta = np.linalg.lstsq(Ap, yp, rcond=None)[0]
    # which components the segments determine: those outside the null space of A
    _, sv, Vt = np.linalg.svd(A, full_matrices=True)
    rank = int(np.sum(sv > 1e-6 * sv.max())) if sv.size else 0
    null = Vt[rank:]
    det = tuple(bool(np.all(np.abs(null[:, j]) < 0.1)) for j in range(6))
    rms = float(np.sqrt(np.mean((A @ theta - y) ** 2)))
    dims = theta[3:]
    if np.any(dims <= 0):
        raise ValueError(f"the segments give a box with non-positive dimensions {dims}")
    return BoxFit(R, theta[:3], dims, len(dirs), len(rows), rms, det)


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rotation_error_deg(R_a, R_b) -> float:
    """The angle (degrees) of the rotation between two rotation matrices."""
    M = np.asarray(R_a, float).T @ np.asarray(R_b, float)
    s = 0.5 * np.linalg.norm([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    return float(np.degrees(np.arctan2(s, 0.5 * (np.trace(M) - 1.0))))  # precise near 0 and 180°


# ================================================================================================
# A CSG part
# ================================================================================================


@dataclass
class InitialResult:
    """What :func:`initial_values` did: ``values`` (the start with the improved leaves replaced, keyed
    like the start), ``improved`` (leaf names), ``notes`` ({leaf name: what was found or why not})."""

    values: Values
    improved: list = field(default_factory=list)
    notes: dict = field(default_factory=dict)

    def summary(self) -> str:
        """One line per leaf."""
        return "\n".join(f"{name}: {note}" for name, note in self.notes.items())


def _projected_ellipse(camera, center, normal, radius, m: int = 72):
    """(centre, axes) of the image of a 3D circle (by its projected points), or None if it is not fully
    in front of the camera."""
    from lp.variables import frame_from_axis

    F = frame_from_axis(normal)
    a = np.linspace(0, 2 * np.pi, m, endpoint=False)
    P = center + radius * (np.outer(np.cos(a), F[:, 0]) + np.outer(np.sin(a), F[:, 1]))
    if np.any(camera.pose.to_cam(P)[:, 2] <= 0):
        return None
    q = camera.project(P)
    try:
        c0, axes, _ = conic_ellipse(fit_conic(q))
    except (ValueError, np.linalg.LinAlgError):
        return None
    return c0, axes


def _ellipse_score(arc: EllipseArc, pred) -> float:
    c0, axes = pred
    return (np.linalg.norm(arc.center - c0) / axes[0] + abs(np.log(arc.axes[0] / axes[0]))
            + abs(np.log(arc.axes[1] / axes[1])))


def _sphere_outline(camera, center, radius):
    """(centre, axes) of a sphere's outline in ``camera`` (from its cone), or None."""
    c = camera.pose.to_cam(np.asarray(center, float))
    if c[2] <= radius:
        return None
    Q = sphere_cone(c, radius)
    K = camera.intrinsics.K()
    Kinv = np.linalg.inv(K)
    try:
        c0, axes, _ = conic_ellipse(Kinv.T @ Q @ Kinv)
    except ValueError:
        return None
    return c0, axes


def _rotate_axis(R, new_axis):
    """R_world_prim turned by the smallest rotation that takes its third column to ``new_axis``."""
    a = R[:, 2]
    b = np.asarray(new_axis, float) / np.linalg.norm(new_axis)
    v = np.cross(a, b)
    s = np.linalg.norm(v)
    if s < 1e-15:
        return R.copy()
    ang = np.arctan2(s, a @ b)
    return exp_so3(v / s * ang) @ R


def initial_values(part, cameras, images, start=None, *, max_score: float = 3.0, max_angle_deg: float = 25.0,
                   max_dist_frac: float = 0.15, box_rounds: int = 3, sigma: float = 1.0, arcs=None,
                   segments=None) -> InitialResult:
    """Improved initial values for the cylinders, spheres and boxes of a CSG ``part`` from ``images``
    (one per calibrated, oriented camera), starting from rough values ``start`` (Values keyed by the
    part's variables or by leaf name, as :func:`lp.image.measure.measure` takes them; default the design).

    - **cylinder**: its rims' ellipses (:func:`ellipse_arcs`) matched in each view to the rims
      projected at the start (centre distance over the major axis plus the log ratios of the axes
      below ``max_score``, loose: the 3D checks below decide); every pair of matched ellipses of two views gives a circle
      (:func:`circle_from_views`, radius unknown); circles whose centre rays miss by more than 10 %
      of their radius or whose normals disagree by more than 5° are dropped. The axis is the
      circles' normal (weighted by the views' agreement), the radius the circles' mean, the base
      centre the bottom rim's (or the top rim's minus the height along the axis); the height is
      measured (along the axis between the rims' centres) only when both rims are found.
    - **sphere**: its outline's ellipse matched likewise (of the ellipses near the prediction the one
      with most points × coverage); the centre and radius from the cones
      (:func:`sphere_from_views`), with the start's radius when only one view shows it.
    - **box**: line segments (:func:`lp.image.features.line_segments`) matched to its projected edges
      (:func:`match_segments`, angle up to ``max_angle_deg``, distance up to ``max_dist_frac`` of the
      projected box's size), then :func:`box_from_segments`; repeated ``box_rounds`` times from the
      new values with the tolerances halved each round.

    Other leaves (frusta, spheroids, ellipsoids) keep their start; ``notes`` says per leaf what was
    done. ``arcs`` / ``segments``: precomputed detections per image (for tests and reuse)."""
    from lp.primitives.csg import solid_var_class

    cams = list(cameras)
    if len(cams) != len(images):
        raise ValueError(f"{len(images)} images for {len(cams)} cameras")
    variables, design = part.variables()
    start_vals = Values()
    keymap = {}
    if start is not None:
        for k, x in start.items():
            name = getattr(k, "name", k)
            if name not in variables:
                raise ValueError(f"the start names '{name}', which is not a leaf of the part")
            var = k if not isinstance(k, str) else variables[name]
            keymap[name] = var
            var.check_value(np.asarray(x, float))  # validated, but kept bit for bit
            start_vals[var] = np.array(x, float)
    for name, v in variables.items():
        if name not in keymap:
            keymap[name] = v
            start_vals[v] = design[v].copy()
    out = start_vals.copy()
    res = InitialResult(out)
    need_arcs = any(pl.kind in ("cylinder", "sphere") for pl in part.leaves())
    need_segs = any(pl.kind == "box" for pl in part.leaves())
    if need_arcs and arcs is None:
        arcs = [ellipse_arcs(im, sigma=sigma) for im in images]
    no_lines = None
    if need_segs and segments is None:
        try:
            segments = [line_segments(im, min_length=15.0) for im in images]
        except RuntimeError as exc:  # an OpenCV build without FLD and LSD
            no_lines = str(exc)
    for pl in part.leaves():
        var = keymap[pl.name]
        value = start_vals[var]
        cls = solid_var_class(pl)
        try:
            if pl.kind == "cylinder":
                new, note = _init_cylinder(var, value, cams, arcs, max_score)
            elif pl.kind == "sphere":
                new, note = _init_sphere(var, value, cams, arcs, max_score)
            elif pl.kind == "box" and no_lines:
                new, note = None, f"box: {no_lines}; start kept"
            elif pl.kind == "box":
                new, note = _init_box(var, value, cams, segments, max_angle_deg, max_dist_frac, box_rounds)
            else:
                new, note = None, f"{cls.kind}: no detector; start kept"
        except (ValueError, np.linalg.LinAlgError) as exc:
            new, note = None, f"{pl.kind}: {exc}; start kept"
        if new is not None:
            out[var] = var.check_value(new)
            res.improved.append(pl.name)
        res.notes[pl.name] = note
    return res


def _init_cylinder(var, value, cams, arcs, max_score):
    R0, t0, shape = var.split(value)
    a0, r0, h0 = R0[:, 2], shape["radius"], shape["height"]
    rims0 = [(t0, a0), (t0 + h0 * a0, a0)]
    cands = []  # arcs near either rim, per view
    for i, cam in enumerate(cams):
        preds = [_projected_ellipse(cam, c, n, r0) for c, n in rims0]
        ks = []
        for k, arc in enumerate(arcs[i]):
            s = [_ellipse_score(arc, p) for p in preds if p is not None]
            if s and min(s) < max_score:
                ks.append(k)
        cands.append(ks)
    views = [i for i in range(len(cams)) if cands[i]]
    if len(views) < 2:
        return None, f"cylinder: rim ellipses found in {len(views)} view(s), two needed; start kept"
    circles = []
    i0 = views[0]
    for i1 in views[1:]:
        for k0 in cands[i0]:
            for k1 in cands[i1]:
                cs = [cams[i0], cams[i1]]
                Qs = [camera_conic(cams[i0], arcs[i0][k0].q), camera_conic(cams[i1], arcs[i1][k1].q)]
                try:
                    c = circle_from_views(cs, Qs, normal_hint=a0)
                except (ValueError, np.linalg.LinAlgError):
                    continue
                if c.gap < 0.1 * c.radius and c.normal_spread_deg < 5.0 and 0.5 * r0 < c.radius < 2.0 * r0:
                    circles.append(c)
    if not circles:
        return None, "cylinder: no rim ellipse pair agrees between the views; start kept"
    # keep distinct circles (one per rim): the best (smallest gap) of those within r/4 of each other
    circles.sort(key=lambda c: c.gap)
    distinct = []
    for c in circles:
        if all(np.linalg.norm(c.center - d.center) > 0.25 * c.radius for d in distinct):
            distinct.append(c)
    distinct = distinct[:2]
    # the normals, weighted by how well the views agreed on them
    wts = [1.0 / (c.normal_spread_deg + 0.05) for c in distinct]
    axis = np.sum([w * c.normal * np.sign(c.normal @ a0) for w, c in zip(wts, distinct)], axis=0)
    axis /= np.linalg.norm(axis)
    radius = float(np.mean([c.radius for c in distinct]))
    if len(distinct) == 2:
        lo, hi = sorted(distinct, key=lambda c: c.center @ axis)
        if _angle_deg(hi.center - lo.center, axis) < 5.0:
            height = float((hi.center - lo.center) @ axis)
            base = lo.center
            note = (f"cylinder: both rims found; radius {radius:.4g}, height {height:.4g}, axis turned by "
                    f"{_angle_deg(axis, a0, False):.3g}° from the start")
            R = _rotate_axis(R0, axis)
            return var.value_from(base, axis, radius, height, R_world_prim=R), note
        distinct = [min(distinct, key=lambda c: c.gap)]
    c = distinct[0]
    # which rim: the nearer of the start's (along the axis)
    top = abs((c.center - rims0[1][0]) @ axis) < abs((c.center - rims0[0][0]) @ axis)
    base = c.center - h0 * axis if top else c.center
    R = _rotate_axis(R0, axis)
    note = (f"cylinder: {'top' if top else 'bottom'} rim found; radius {radius:.4g}, height kept "
            f"{h0:.4g}, axis turned by {_angle_deg(axis, a0, False):.3g}° from the start")
    return var.value_from(base, axis, radius, h0, R_world_prim=R), note


def _init_sphere(var, value, cams, arcs, max_score):
    _, c0, shape = var.split(value)
    r0 = shape["radius"]
    use_c, use_Q = [], []
    for i, cam in enumerate(cams):
        pred = _sphere_outline(cam, c0, r0)
        if pred is None or not arcs[i]:
            continue
        # of the ellipses near the predicted outline, the best supported: the outline is a strong,
        # closed contour, while shading can leave weaker concentric arcs inside it
        near = [a for a in arcs[i] if _ellipse_score(a, pred) < max_score]
        if near:
            best = max(near, key=lambda a: a.n * a.coverage)
            use_c.append(cam)
            use_Q.append(camera_conic(cam, best.q))
    if not use_c:
        return None, "sphere: no outline ellipse near the start's; start kept"
    center, radius, gap = sphere_from_views(use_c, use_Q, None if len(use_c) > 1 else r0)
    if len(use_c) > 1 and not (gap < 0.1 * radius and 0.5 * r0 < radius < 2.0 * r0):
        return None, f"sphere: the outlines' cones disagree (axes {gap:.3g} apart); start kept"
    note = (f"sphere: outline in {len(use_c)} view(s); centre moved by {np.linalg.norm(center - c0):.4g}, "
            f"radius {radius:.4g}" + ("" if len(use_c) > 1 else " (the start's)"))
    return var.value_from(center, radius), note


def _box_edge_points(R, t, dims):
    """(12, 2, 3) world end points of the 12 box edges for (R, t, dims); t (..., 3) and dims (..., 3)
    may carry leading hypothesis dimensions, giving (..., 12, 2, 3)."""
    t = np.asarray(t, float)
    dims = np.asarray(dims, float)
    L, W, H = dims[..., 0], dims[..., 1], dims[..., 2]
    lo = [-L / 2, -W / 2, 0.0 * H]
    hi = [L / 2, W / 2, H]
    out = []
    for a, b, sb, c, sc in _BOX_EDGES:
        ends = []
        for end in (lo, hi):
            x = [None, None, None]
            x[a] = end[a]
            x[b] = hi[b] if sb > 0 else lo[b]
            x[c] = hi[c] if sc > 0 else lo[c]
            ends.append(np.stack(np.broadcast_arrays(*x), -1))
        out.append(np.stack(ends, -2))
    X = np.stack(out, -3)  # (..., 12, 2, 3) in the box frame
    return np.einsum("ij,...j->...i", R, X) + t[..., None, None, :]


def box_position_search(cameras, segments_per_view, R, t0, dims0, span: float = 0.35, max_angle_deg: float = 5.0):
    """(t, dims) of a box of known rotation R by a coarse-to-fine search around (t0, dims0): the box
    moved by up to ``span`` × its size along each axis and scaled by 0.8-1.2, each hypothesis
    scored by the length of the segments lying on its projected visible edges (within
    ``max_angle_deg`` and a Gaussian weight of the distance, σ = the grid step in pixels), then a
    finer grid around the best. Nearest-edge matching is ambiguous when the start is off by half a
    face; this vote is not: every segment counts for the hypothesis it fits."""
    t0 = np.asarray(t0, float)
    dims0 = np.asarray(dims0, float)
    size = float(np.linalg.norm(dims0))
    best_t, best_k = t0, 1.0
    stages = ((0.07, np.linspace(-span, span, int(round(2 * span / 0.07)) + 1), np.array([0.8, 0.9, 1.0, 1.1, 1.2])),
              (0.02, np.linspace(-0.06, 0.06, 7), np.array([-0.04, -0.02, 0.0, 0.02, 0.04])))
    for stage, (step, grid, ks) in enumerate(stages):
        g = grid * size
        D = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        if stage == 0:
            kk = ks
            T = (t0 + D)[None, :, :] + 0 * kk[:, None, None]
        else:
            kk = best_k + ks
            T = (best_t + D)[None, :, :] + 0 * kk[:, None, None]
        Kd = (kk[:, None, None] * dims0)[:, :, :] + 0 * T
        T, Kd = T.reshape(-1, 3), Kd.reshape(-1, 3)
        score = np.zeros(len(T))
        for cam, seg in zip(cameras, segments_per_view):
            if len(seg) == 0:
                continue
            vis_idx, _ = box_edges_2d(cam, R, t0, dims0)
            if not len(vis_idx):
                continue
            P = _box_edge_points(R, T, Kd)[:, vis_idx]  # (Hn, M, 2, 3)
            q = cam.project(P.reshape(-1, 3)).reshape(P.shape[:-1] + (2,))
            e0, e1 = q[..., 0, :], q[..., 1, :]
            ed = e1 - e0
            el = np.linalg.norm(ed, axis=-1)
            ed = ed / np.maximum(el, 1e-300)[..., None]
            en = np.stack([-ed[..., 1], ed[..., 0]], -1)
            px = step * size * cam.intrinsics.fx / max(float(np.linalg.norm(cam.pose.to_cam(t0))), 1e-300)
            sd = seg.direction()
            cosang = np.abs(np.einsum("hmk,sk->hsm", ed, sd))
            ang_ok = cosang > np.cos(np.radians(max_angle_deg))
            d0 = np.abs(np.einsum("hmk,sk->hsm", en, seg.p0) - np.sum(en * e0, -1)[:, None, :])
            d1 = np.abs(np.einsum("hmk,sk->hsm", en, seg.p1) - np.sum(en * e0, -1)[:, None, :])
            dist = np.maximum(d0, d1)
            t_0 = np.einsum("hmk,sk->hsm", ed, seg.p0) - np.sum(ed * e0, -1)[:, None, :]
            t_1 = np.einsum("hmk,sk->hsm", ed, seg.p1) - np.sum(ed * e0, -1)[:, None, :]
            lo_, hi_ = np.minimum(t_0, t_1), np.maximum(t_0, t_1)
            over = (hi_ > 0.05 * el[:, None, :]) & (lo_ < 0.95 * el[:, None, :])
            w = np.where(ang_ok & over, np.exp(-0.5 * (dist / px) ** 2), 0.0)
            score += np.sum(seg.length[None, :] * w.max(axis=2), axis=1)
        b = int(np.argmax(score))
        best_t, best_k = T[b], float(Kd[b, 0] / dims0[0])
    return best_t, best_k * dims0


def box_from_image_segments(cameras, segments_per_view, R0, t0, dims0, max_angle_deg: float = 25.0,
                            max_dist_frac: float = 0.15, rounds: int = 3) -> BoxFit:
    """A box from the line segments of calibrated views (one :class:`lp.image.features.LineSegments` per
    view) and a rough start (R0, t0, dims0): the rotation from the segments' axes
    (:func:`box_rotation_from_segments`), the position and size by a vote (:func:`box_position_search`),
    then ``rounds`` times: the 12 edges projected at the
    current values (hidden ones too, so that a segment between a visible and a hidden edge is
    ambiguous rather than given to the visible one), segments matched to them (:func:`match_segments`, within 10° — the rotation is
    now known — and ``max_dist_frac`` of the projected box's size, both halved each round down to 5°
    and 3 %) and :func:`box_from_segments`. Raises ValueError if no segment matches."""
    cams = list(cameras)
    R, _ = box_rotation_from_segments(cams, segments_per_view, R0, t0, dims0, max_angle_deg)
    t, dims = box_position_search(cams, segments_per_view, R, t0, dims0)
    fit = None
    ang_tol, frac = min(10.0, max_angle_deg), max_dist_frac
    for _ in range(rounds):
        per_view = []
        for cam, seg in zip(cams, segments_per_view):
            # all 12 edges: a segment near a hidden one (hidden at the start, perhaps not in truth) is
            # ambiguous rather than given to the nearest visible edge
            idx, E = box_edges_2d(cam, R, t, dims, visible_only=False)
            if not len(idx):
                per_view.append([])
                continue
            size = float(np.max(np.ptp(E.reshape(-1, 2), axis=0)))
            ms = match_segments(seg, E, ang_tol, max(frac * size, 3.0))
            for m in ms:
                m.edge = int(idx[m.edge])
            per_view.append(ms)
        try:
            fit = box_from_segments(cams, per_view, R, t, dims)
        except ValueError:
            if fit is None:
                raise
            break
        R, t, dims = fit.R, fit.t, fit.dims
        ang_tol, frac = max(ang_tol / 2, 5.0), max(frac / 2, 0.03)
    return fit


def _init_box(var, value, cams, segments, max_angle_deg, max_dist_frac, rounds):
    R0, t0, shape = var.split(value)
    dims0 = np.array([shape["length"], shape["width"], shape["height"]])
    fit = box_from_image_segments(cams, segments, R0, t0, dims0, max_angle_deg, max_dist_frac, rounds)
    if fit.n_lines < 2:
        return None, "box: fewer than two edges matched in two views; start kept"
    names = ("X0", "Y0", "Z0", "length", "width", "height")
    kept = [n for n, d in zip(names, fit.determined) if not d]
    note = (f"box: {fit.n_lines} 3D edge lines, {fit.n_segments} segments; rotated by "
            f"{rotation_error_deg(R0, fit.R):.3g}° from the start, dimensions "
            f"{' × '.join(f'{d:.4g}' for d in fit.dims)}, rms {fit.rms_mm:.3g}"
            + (f"; not determined (near the start's): {', '.join(kept)}" if kept else ""))
    return var.value_from(fit.R, fit.t, *fit.dims), note
