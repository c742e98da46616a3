"""Interpretation planes (seed 000 §2.2): the plane through a camera's projection centre and the
image of an object edge, with its covariance from the segment endpoints' σ.

An image segment with endpoints ``q1``, ``q2`` and a calibrated camera give two viewing rays from the
projection centre ``C_world``; the object edge lies in the plane they span. With the undistorted
normalised coordinates ``(x_i, y_i)`` of the endpoints (:meth:`lp.camera.Intrinsics.normalized_from_pixels`)
and ``r_i = (x_i, y_i, 1)`` in the camera frame,

    n_world ∝ R_cam_worldᵀ (r1 × r2),      |n_world| = 1,      d = n_world · C_world,

and the plane is ``{p : n · p = d}``. Several segments of one edge (an edge broken by an occluder)
give one plane through all their endpoints' rays: ``n`` is the eigenvector of the smallest
eigenvalue of ``Σ r̂_i r̂_iᵀ`` (r̂ the unit rays), which for two rays is the normalised cross product.

The covariance of ``(n, d)`` is first-order propagation of the endpoints' pixel covariance through
the undistortion, the cross product (or the eigenvector) and the normalisation; its rank is 2 (``n``
stays unit and the plane keeps passing through ``C_world``). The derivation is in docs/vss.md.

Bad input (coincident endpoints, both rays along one line through the centre, a pixel beyond the
distortion model's fold, non-finite numbers) raises :class:`lp.errors.InputError` naming the segment.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lp.camera import Camera, distort_normalized
from lp.errors import InputError

__all__ = ["InterpretationPlane", "interpretation_plane", "plane_from_points", "planes_from_segments",
           "MIN_SEGMENT_PX", "MIN_RAY_ANGLE"]

#: the shortest segment (px) that defines a plane: shorter ones are "coincident endpoints".
MIN_SEGMENT_PX = 1e-6
#: the smallest angle (rad) between two endpoint rays (or of the spread of several rays about their
#: plane's in-plane direction) that defines a plane; below it the rays lie on one line through the centre.
MIN_RAY_ANGLE = 1e-9


@dataclass(frozen=True, eq=False)
class InterpretationPlane:
    """The plane ``normal · p = offset`` through a camera's centre ``point`` and an image segment.

    ``edge``: the model's 1-based edge number (or None); ``normal``: unit 3-vector (world);
    ``point``: the projection centre ``C_world``; ``offset``: ``d = normal · point``; ``cov``: the 4×4
    covariance of ``(n_x, n_y, n_z, d)`` (rank 2); ``jacobian``: ``∂(n, d)/∂(u1, v1, u2, v2, …)``
    (4 × 2k for k endpoints); ``camera``: the camera's name; ``q``: the endpoints (k, 2) px.
    """

    edge: int | None
    normal: np.ndarray
    point: np.ndarray
    offset: float
    cov: np.ndarray
    jacobian: np.ndarray
    camera: str
    q: np.ndarray

    def distance(self, p_world) -> np.ndarray:
        """Signed distance of world points ((3,) or (N, 3)) from the plane, ``n · p − d``."""
        return np.asarray(p_world, float) @ self.normal - self.offset

    @property
    def cov_normal(self) -> np.ndarray:
        """The 3×3 covariance of the normal alone."""
        return self.cov[:3, :3]


def _pixel_cov(sigma_px, k: int, where: str) -> np.ndarray:
    """The (2k × 2k) block-diagonal pixel covariance of k endpoints: ``sigma_px`` a number (isotropic σ
    per coordinate) or one 2×2 covariance per endpoint, shape (k, 2, 2) (or (2, 2) for all)."""
    s = np.asarray(sigma_px, float)
    if s.ndim == 0:
        if not (np.isfinite(s) and s >= 0):
            raise InputError(None, where, f"sigma_px must be a finite number >= 0, not {float(s)!r}")
        return np.eye(2 * k) * float(s) ** 2
    if s.shape == (2, 2):
        s = np.broadcast_to(s, (k, 2, 2))
    if s.shape != (k, 2, 2):
        raise InputError(None, where, f"sigma_px must be a number or {k} 2x2 covariances, got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise InputError(None, where, "the endpoint covariances are not finite")
    out = np.zeros((2 * k, 2 * k))
    for i, c in enumerate(s):
        if not (np.allclose(c, c.T) and np.all(np.linalg.eigvalsh(0.5 * (c + c.T)) >= -1e-12 * max(1.0, np.abs(c).max()))):
            raise InputError(None, where, f"the covariance of endpoint {i + 1} is not symmetric positive semi-definite")
        out[2 * i:2 * i + 2, 2 * i:2 * i + 2] = c
    return out


def _rays_and_jacobian(camera: Camera, q: np.ndarray, where: str):
    """Camera-frame rays ``r_i = (x_i, y_i, 1)`` of pixels q (k, 2) and ``∂(x_i, y_i)/∂(u_i, v_i)`` (k, 2, 2)."""
    intr = camera.intrinsics
    try:
        x, y = intr.normalized_from_pixels(q)
    except ValueError as exc:
        raise InputError(None, where, f"an endpoint cannot be undistorted ({exc})") from None
    # ∂(x_d, y_d)/∂(u, v) of the inverse affine map
    A = np.array([[1.0 / intr.fx, -intr.skew / (intr.fx * intr.fy)], [0.0, 1.0 / intr.fy]])
    # ∂(x_d, y_d)/∂(x, y) of the distortion by complex steps (distort_normalized uses + − * only: exact)
    h = 1e-30
    dist = (intr.k1, intr.k2, intr.k3, intr.p1, intr.p2)
    ax, ay = distort_normalized(x + 1j * h, y + 0j, *dist)
    bx, by = distort_normalized(x + 0j, y + 1j * h, *dist)
    D = np.stack([np.stack([ax.imag, bx.imag], -1), np.stack([ay.imag, by.imag], -1)], -2) / h  # (k, 2, 2)
    J = np.linalg.solve(D, np.broadcast_to(A, D.shape))  # ∂(x, y)/∂(u, v)
    r = np.stack([x, y, np.ones_like(x)], -1)
    return r, J


def plane_from_points(camera: Camera, q, sigma_px=1.0, edge: int | None = None, where: str | None = None) -> InterpretationPlane:
    """The interpretation plane through the camera's centre and the rays of ``k ≥ 2`` pixels ``q``
    (k, 2) of one edge (the endpoints of one or several of its segments).

    ``sigma_px``: isotropic σ (px) per coordinate, or the 2×2 pixel covariance of each endpoint
    ((k, 2, 2), or one (2, 2) for all). ``where`` names the input in errors (default "edge N" or
    "segment"). Raises InputError for fewer than two pixels, non-finite ones, coincident endpoints
    (all within :data:`MIN_SEGMENT_PX`), rays on one line through the centre (spread below
    :data:`MIN_RAY_ANGLE`), or a pixel that cannot be undistorted.
    """
    where = where or (f"edge {edge}" if edge is not None else "segment")
    q = np.asarray(q, float)
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] < 2:
        raise InputError(None, where, f"an interpretation plane needs at least two endpoints (k, 2), got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError(None, where, "an endpoint is not finite")
    k = len(q)
    if float(np.max(np.linalg.norm(q - q[0], axis=1))) < MIN_SEGMENT_PX:
        raise InputError(None, where, "the endpoints coincide: a segment of zero length defines no plane")
    Sq = _pixel_cov(sigma_px, k, where)
    r, Jxy = _rays_and_jacobian(camera, q, where)
    R = camera.pose.R_cam_world
    C = camera.pose.C_world
    rn = np.linalg.norm(r, axis=1)
    rh = r / rn[:, None]
    # ∂r̂_i/∂(u_i, v_i) = (I − r̂ r̂ᵀ)/|r| · ∂r/∂(x, y) · ∂(x, y)/∂(u, v)
    dr_dq = np.zeros((k, 3, 2))
    for i in range(k):
        P = (np.eye(3) - np.outer(rh[i], rh[i])) / rn[i]
        dr_dq[i] = P[:, :2] @ Jxy[i]
    if k == 2:
        c = np.cross(rh[0], rh[1])
        s = float(np.linalg.norm(c))
        if not s > MIN_RAY_ANGLE:
            raise InputError(None, where, "both endpoint rays lie on one line through the projection centre")
        n_cam = c / s
        Pn = (np.eye(3) - np.outer(n_cam, n_cam)) / s
        # d(r̂1 × r̂2) = dr̂1 × r̂2 + r̂1 × dr̂2 = −[r̂2]× dr̂1 + [r̂1]× dr̂2
        dn = np.hstack([Pn @ -_skew(rh[1]) @ dr_dq[0], Pn @ _skew(rh[0]) @ dr_dq[1]])
    else:
        M = rh.T @ rh
        w, U = np.linalg.eigh(M)
        if not w[1] - w[0] > MIN_RAY_ANGLE**2:
            raise InputError(None, where, "the endpoint rays lie on one line through the projection centre")
        n_cam = U[:, 0]
        if n_cam @ np.cross(rh[0], rh[-1]) < 0:
            n_cam = -n_cam
        # first-order eigenvector perturbation: dn = −(M − λ0 I)⁺ dM n, dM = Σ (dr̂ r̂ᵀ + r̂ dr̂ᵀ)
        Pinv = U[:, 1:] @ np.diag(1.0 / (w[1:] - w[0])) @ U[:, 1:].T
        cols = []
        for i in range(k):
            # dM n = dr̂ (r̂·n) + r̂ (dr̂·n)
            cols.append(-Pinv @ ((rh[i] @ n_cam) * np.eye(3) + np.outer(rh[i], n_cam)) @ dr_dq[i])
        dn = np.hstack(cols)
    n = R.T @ n_cam
    Jn = R.T @ dn  # (3, 2k)
    J = np.vstack([Jn, C @ Jn])  # d = n · C: ∂d = Cᵀ ∂n
    cov = J @ Sq @ J.T
    return InterpretationPlane(None if edge is None else int(edge), n, C.copy(), float(n @ C), 0.5 * (cov + cov.T), J,
                               camera.name, q.copy())


def _skew(a) -> np.ndarray:
    """[a]×, with [a]× b = a × b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def interpretation_plane(camera: Camera, q1, q2, sigma_px=1.0, edge: int | None = None) -> InterpretationPlane:
    """The plane through ``camera``'s projection centre and the segment ``q1``–``q2`` (px), with the
    covariance of ``(n, d)`` from the endpoints' σ: ``sigma_px`` a number (isotropic, per coordinate)
    or a (2, 2, 2) pair of endpoint covariances. ``edge``: the model's 1-based edge number or None.
    Raises InputError on degenerate input (:func:`plane_from_points`)."""
    a, b = np.asarray(q1, float).reshape(-1), np.asarray(q2, float).reshape(-1)
    if a.shape != (2,) or b.shape != (2,):
        raise InputError(None, f"edge {edge}" if edge is not None else "segment", "an endpoint must have two coordinates (u, v)")
    q = np.vstack([a, b])
    return plane_from_points(camera, q, sigma_px, edge)


def planes_from_segments(camera: Camera, segments, sigma_px=None, combine: bool = True) -> list:
    """Interpretation planes of segments (:class:`lp.vss.segments.Segment`, or anything with ``.edge``,
    ``.q1``, ``.q2`` and optionally ``.sigma`` and ``.where``) seen by one camera.

    ``sigma_px``: the endpoints' isotropic σ (px, a number) for segments without their own ``.sigma``
    (default 1 px). With
    ``combine`` (default) the segments of one edge give one plane through all their endpoints' rays
    (in one image they lie in one plane through the centre; two planes of one edge from one camera
    would make GR intersect a plane with itself); each segment's own σ is kept. Otherwise one plane per
    segment. Planes come in the order of each edge's first segment."""
    default = 1.0 if sigma_px is None else float(sigma_px)
    groups: dict = {}
    for s in segments:
        key = s.edge if combine else id(s)
        groups.setdefault(key, []).append(s)
    out = [None] * len(groups)
    pairs, slow = [], []
    for j, group in enumerate(groups.values()):
        q = np.array([p for s in group for p in (np.asarray(s.q1, float), np.asarray(s.q2, float))])
        sig = [default if getattr(s, "sigma", None) is None else float(s.sigma) for s in group]
        where = getattr(group[0], "where", None) or f"edge {group[0].edge}"
        item = (j, q, sig, group[0].edge, where)
        (pairs if q.shape == (2, 2) and all(np.isfinite(x) and x >= 0 for x in sig) else slow).append(item)
    if pairs:
        for j, plane in zip((it[0] for it in pairs), _segment_planes(camera, pairs)):
            out[j] = plane
    for j, q, sig, edge, where in slow:
        out[j] = _group_plane(camera, q, sig, edge, where)
    # a segment the batch could not take (degenerate input) gets the one-plane path and its error
    for j, q, sig, edge, where in pairs:
        if out[j] is None:
            out[j] = _group_plane(camera, q, sig, edge, where)
    return out


def _group_plane(camera, q, sig, edge, where):
    """:func:`plane_from_points` of one edge's endpoints ``q`` with one σ per segment ``sig``."""
    cov = np.array([np.eye(2) * x**2 for x in sig for _ in (0, 1)])
    return plane_from_points(camera, q, cov, edge, where=where)


def _cross_last(a, b) -> np.ndarray:
    """Cross products along the last axis (broadcasting), without np.cross's overhead."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _segment_planes(camera: Camera, items) -> list:
    """The planes of single segments, all at once: ``items`` are ``(j, q (2, 2), [σ], edge, where)``
    with a finite σ ≥ 0; the same numbers as :func:`plane_from_points` (the two-ray branch, isotropic
    pixel covariance) up to round-off. A segment whose endpoints coincide, are not finite, cannot be
    undistorted or whose rays lie on one line through the centre gets None (the caller then runs
    :func:`plane_from_points` on it, which raises the error)."""
    g = len(items)
    Q = np.array([it[1] for it in items])  # (g, 2, 2)
    var = np.array([it[2][0] for it in items]) ** 2  # (g,)
    ok = np.all(np.isfinite(Q), axis=(1, 2))
    ok &= np.linalg.norm(np.where(np.isfinite(Q), Q, 0.0)[:, 1] - np.where(np.isfinite(Q), Q, 0.0)[:, 0], axis=1) >= MIN_SEGMENT_PX
    if not ok.any():
        return [None] * g
    intr = camera.intrinsics
    Qf = np.where(ok[:, None, None], Q, 0.0).reshape(-1, 2)
    try:
        x, y = intr.normalized_from_pixels(Qf)
    except ValueError:
        return [None] * g
    A = np.array([[1.0 / intr.fx, -intr.skew / (intr.fx * intr.fy)], [0.0, 1.0 / intr.fy]])
    dist = (intr.k1, intr.k2, intr.k3, intr.p1, intr.p2)
    if any(dist):
        h = 1e-30
        ax, ay = distort_normalized(x + 1j * h, y + 0j, *dist)
        bx, by = distort_normalized(x + 0j, y + 1j * h, *dist)
        D = np.stack([np.stack([ax.imag, bx.imag], -1), np.stack([ay.imag, by.imag], -1)], -2) / h
        Jxy = np.linalg.solve(D, np.broadcast_to(A, D.shape)).reshape(g, 2, 2, 2)
    else:
        Jxy = np.broadcast_to(A, (g, 2, 2, 2))
    r = np.stack([x, y, np.ones_like(x)], -1).reshape(g, 2, 3)
    rn = np.linalg.norm(r, axis=2)  # (g, 2)
    rh = r / rn[..., None]
    # ∂r̂/∂(u, v) = (I − r̂ r̂ᵀ)[:, :2] / |r| · ∂(x, y)/∂(u, v)
    P2 = (np.eye(3)[None, None, :, :2] - rh[..., :, None] * rh[..., None, :2]) / rn[..., None, None]
    dr = np.einsum("gkij,gkjl->gkil", P2, Jxy)  # (g, 2, 3, 2)
    c = _cross_last(rh[:, 0], rh[:, 1])
    sn = np.linalg.norm(c, axis=1)
    ok &= sn > MIN_RAY_ANGLE
    sn = np.where(ok, sn, 1.0)
    n_cam = c / sn[:, None]
    Pn = (np.eye(3)[None] - n_cam[:, :, None] * n_cam[:, None, :]) / sn[:, None, None]
    # d(r̂1 × r̂2) = dr̂1 × r̂2 + r̂1 × dr̂2 (column by column)
    d1 = _cross_last(np.swapaxes(dr[:, 0], 1, 2), rh[:, 1, None, :]).swapaxes(1, 2)  # (g, 3, 2)
    d2 = _cross_last(rh[:, 0, None, :], np.swapaxes(dr[:, 1], 1, 2)).swapaxes(1, 2)
    dn = np.einsum("gij,gjl->gil", Pn, np.concatenate([d1, d2], axis=2))  # (g, 3, 4)
    R, C = camera.pose.R_cam_world, camera.pose.C_world
    n = n_cam @ R  # rows: (Rᵀ n_cam)ᵀ
    Jn = np.einsum("ji,gjl->gil", R, dn)  # Rᵀ dn
    J = np.concatenate([Jn, np.einsum("i,gil->gl", C, Jn)[:, None, :]], axis=1)  # (g, 4, 4)
    cov = var[:, None, None] * np.einsum("gil,gjl->gij", J, J)
    cov = 0.5 * (cov + np.transpose(cov, (0, 2, 1)))
    off = n @ C
    out = []
    for i, it in enumerate(items):
        if not ok[i]:
            out.append(None)
            continue
        edge = it[3]
        out.append(InterpretationPlane(None if edge is None else int(edge), n[i], C.copy(), float(off[i]), cov[i], J[i],
                                       camera.name, Q[i].copy()))
    return out
