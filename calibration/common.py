"""Shared pieces of the calibration methods: the result type, the error type and small linear-algebra
helpers (Hartley normalisation, RQ decomposition, nearest rotation, reprojection RMS).

Every method of this package returns a :class:`CalibrationResult`: the core's
:class:`lp.camera.Intrinsics` plus one :class:`lp.camera.Pose` per view (so ``result.cameras()`` are
the core's :class:`lp.camera.Camera` objects), the reprojection RMS on the control points it was given,
and method-specific details (vanishing points, segments used, Tsai's parameters, the CAHV vectors...).
Frames, pixels and the distortion model are those of docs/conventions.md.
"""
from __future__ import annotations

import functools
import threading
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from lp.camera import INTRINSIC_NAMES, Camera, Intrinsics, Pose
from lp.errors import ProblemError
from lp.threads import blas_threads

__all__ = [
    "CalibrationError", "CalibrationResult", "hartley_normalization", "homogeneous", "nearest_rotation",
    "decompose_projection", "median_intrinsics", "with_size", "check_points", "planarity", "COPLANAR_TOL",
    "projective_system", "projective_null_vector", "point_rms", "reprojection_rms", "TVEC_UNDETERMINED_NOTE", "single_threaded",
]

#: the note that goes with a view whose translation the data do not determine (``"tvec": null``).
TVEC_UNDETERMINED_NOTE = ("the translation is not determined: lines alone give the interior orientation, the "
                          "distortion and the rotation; eq. 13 needs one known 3D-2D point and one known length "
                          "(--points with two or more control points in the view)")

#: the JSON ``camera`` keys, in the order of the issue (fx, fy, cx, cy, skew, k1, k2, k3, p1, p2).
CAMERA_KEYS = INTRINSIC_NAMES


_single = threading.local()


def single_threaded(fn):
    """Decorate a calibration entry point: ``fn`` runs inside :func:`lp.threads.blas_threads` ``(1)``
    (its matrices are small: BLAS threads only cost time), the caller's thread settings restored on
    return. An entry point called from another (Zhang's refinement, ``compare``) runs inside the
    outer limit without setting its own (threadpoolctl's limit costs about a millisecond each time)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if getattr(_single, "depth", 0):
            return fn(*args, **kwargs)
        _single.depth = 1
        try:
            with blas_threads(1):
                return fn(*args, **kwargs)
        finally:
            _single.depth = 0
    return wrapper


class CalibrationError(ProblemError):
    """A calibration cannot be computed from these data (a degenerate configuration: parallel image
    lines, too few lines or points, coplanar points for a 3D method, no real focal length...).

    It is an :class:`lp.errors.LpError`, so the command line prints it in one line and exits with 2.
    """


@dataclass
class CalibrationResult:
    """The outcome of one calibration method.

    ``intrinsics``: the camera's interior orientation (the core's type). ``poses``: one exterior
    orientation per view, in the order of ``view_names``; for a view named in ``tvec_undetermined`` only
    its rotation is determined (its ``C_world`` is a placeholder at the origin, its ``tvec`` is reported
    as None). ``view_intrinsics``: for methods that
    calibrate each view on its own (lines, DLT, Tsai, Yakimovsky), each view's own intrinsics;
    ``intrinsics`` is then their element-wise median. ``rms_px``: RMS reprojection error as OpenCV's
    ``calibrateCamera`` returns it, ``sqrt(mean over points of |e|²)`` (px; :func:`point_rms`), on the
    control points when there are any, else on the line data (distance of segment endpoints to their
    image lines: one number per endpoint), or None. ``rms_of``: ``"points"`` (2D reprojection errors:
    the per-coordinate figure ``rms_px / √2`` is reported as ``rms_per_coordinate_px``) or ``"lines"``. ``details``: method-specific data. ``notes``: sentences
    for the user (assumptions, arbitrary choices). ``refinement``: the
    :class:`lp.calibration.refine.RefineResult` when the result was refined by the core's adjustment.
    """

    method: str
    intrinsics: Intrinsics
    poses: list
    view_names: list
    rms_px: float | None = None
    view_intrinsics: list | None = None
    details: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    refinement: object | None = None
    tvec_undetermined: tuple = ()
    rms_of: str = "points"

    def __post_init__(self):
        bad = not np.all(np.isfinite(self.intrinsics.vector()))
        bad |= any(not (np.all(np.isfinite(p.C_world)) and np.all(np.isfinite(p.R_cam_world))) for p in self.poses)
        if bad:
            raise CalibrationError(f"{self.method}: the calibration is not finite (degenerate data)")
        if len(self.poses) != len(self.view_names):
            raise ValueError("one pose per view name is needed")
        self.tvec_undetermined = tuple(self.tvec_undetermined)

    def tvec_known(self, i: int = 0) -> bool:
        """Whether the translation of view ``i`` is determined by the data."""
        return self.view_names[i] not in self.tvec_undetermined

    def cameras(self) -> list:
        """One :class:`lp.camera.Camera` per view (shared intrinsics, the view's pose and name)."""
        return [Camera(self.intrinsics, p, name=n) for p, n in zip(self.poses, self.view_names)]

    def camera(self, i: int = 0) -> Camera:
        """The :class:`lp.camera.Camera` of view ``i`` (default the first)."""
        return Camera(self.intrinsics, self.poses[i], name=self.view_names[i])

    @property
    def sigma(self) -> dict | None:
        """σ of the intrinsics (keys of :data:`CAMERA_KEYS`, None for fixed ones) when refined, else None."""
        return None if self.refinement is None else self.refinement.sigma

    def to_dict(self) -> dict:
        """The JSON document of ``lp calibrate``: ``method``, ``camera`` {fx, fy, cx, cy, skew, k1, k2, k3, p1,
        p2}, ``sigma`` (same keys; None where not refined or fixed), ``rms_px`` (OpenCV's definition),
        ``rms_per_coordinate_px`` (``rms_px / √2`` for point residuals, else None), ``views`` (list of
        {name, rvec, tvec}; ``tvec`` None with a ``tvec_note`` where it is not determined), ``image_size``, ``notes`` and ``refinement`` (σ0, per-view RMS, flagged
        correlations, largest residuals) when refined."""
        intr = self.intrinsics
        views = []
        for i, (p, n) in enumerate(zip(self.poses, self.view_names)):
            item = {"name": n, "rvec": [float(x) for x in p.rvec], "tvec": [float(x) for x in p.tvec]}
            if n in self.tvec_undetermined:
                item["tvec"] = None
                item["tvec_note"] = TVEC_UNDETERMINED_NOTE
            if self.view_intrinsics is not None:
                item["camera"] = {k: float(getattr(self.view_intrinsics[i], k)) for k in CAMERA_KEYS}
            views.append(item)
        sigma = self.sigma or {}
        out = {
            "method": self.method,
            "camera": {k: float(getattr(intr, k)) for k in CAMERA_KEYS},
            "sigma": {k: (None if sigma.get(k) is None else float(sigma[k])) for k in CAMERA_KEYS},
            "rms_px": None if self.rms_px is None else float(self.rms_px),
            "rms_per_coordinate_px": (None if self.rms_px is None or self.rms_of != "points"
                                      else float(self.rms_px) / np.sqrt(2.0)),
            "views": views,
            "image_size": None if intr.width is None else [intr.width, intr.height],
            "notes": list(self.notes),
        }
        if self.refinement is not None:
            out["refinement"] = self.refinement.to_dict()
        return out


# ----------------------------------------------------------------------------------------------
# linear algebra helpers
# ----------------------------------------------------------------------------------------------


def hartley_normalization(x) -> np.ndarray:
    """Similarity ``T`` ((d+1)x(d+1)) moving the centroid of the (N, d) points ``x`` to the origin and
    scaling their mean distance to it to ``sqrt(d)`` (Hartley's normalisation)."""
    x = np.asarray(x, float)
    d = x.shape[1]
    c = x.mean(axis=0)
    s = np.mean(np.linalg.norm(x - c, axis=1))
    if not s > 0:
        raise CalibrationError("all points coincide: no normalisation (and no calibration) is possible")
    k = np.sqrt(d) / s
    T = np.eye(d + 1)
    T[:d, :d] *= k
    T[:d, d] = -k * c
    return T


def homogeneous(x) -> np.ndarray:
    """(N, d) -> (N, d+1) with a column of ones."""
    x = np.asarray(x, float)
    return np.hstack([x, np.ones((len(x), 1))])


def nearest_rotation(M) -> np.ndarray:
    """The rotation matrix closest to ``M`` in the Frobenius norm (SVD; det +1 enforced)."""
    U, _, Vt = np.linalg.svd(np.asarray(M, float))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def rq3(M) -> tuple[np.ndarray, np.ndarray]:
    """RQ decomposition of a 3x3 matrix ``M = K R`` with ``K`` upper triangular with positive diagonal and
    ``R`` orthogonal (det R = sign det M)."""
    K, R = scipy.linalg.rq(np.asarray(M, float))
    s = np.sign(np.diag(K))
    s[s == 0] = 1.0
    S = np.diag(s)
    return K @ S, S @ R


def decompose_projection(P) -> tuple[Intrinsics, Pose]:
    """The core's intrinsics (with skew) and pose of a finite 3x4 projection matrix ``P ~ K [R | t]``.

    The sign of ``P`` is chosen so that ``det R = +1``; ``K`` is scaled to ``K[2, 2] = 1`` and its
    diagonal made positive by the RQ decomposition. Raises CalibrationError if the left 3x3 block is
    singular (a camera at infinity or degenerate data).
    """
    P = np.asarray(P, float)
    M = P[:, :3]
    det = np.linalg.det(M)
    if not np.isfinite(det) or abs(det) < 1e-12 * np.linalg.norm(M) ** 3:
        raise CalibrationError("the projection matrix has a singular 3x3 block (degenerate data)")
    if det < 0:
        P, M = -P, -M
    K, R = rq3(M)
    t = np.linalg.solve(K, P[:, 3])
    scale = K[2, 2]
    K = K / scale
    R = nearest_rotation(R)
    intr = Intrinsics(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2], skew=K[0, 1])
    return intr, Pose.from_rt(_rvec(R), t)


def _rvec(R) -> np.ndarray:
    from lp.rotations import log_so3

    return log_so3(R)


def pose_from_Rt(R, t) -> Pose:
    """:class:`lp.camera.Pose` of ``p_cam = R p_world + t`` (R orthonormalised first)."""
    R = nearest_rotation(R)
    return Pose(R, -R.T @ np.asarray(t, float).reshape(3))


def point_rms(residuals) -> float:
    """RMS reprojection error as OpenCV's ``calibrateCamera`` returns it: ``sqrt(mean_i |e_i|²)`` over the
    (N, 2) residuals ``e_i`` (px), i.e. √2 times the RMS over both coordinates taken one by one."""
    r = np.asarray(residuals, float).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(r ** 2, axis=1)))) if len(r) else 0.0


def reprojection_rms(camera: Camera, p_world, q) -> float:
    """:func:`point_rms` (OpenCV's RMS, px) of ``camera.project(p_world) - q``."""
    return point_rms(camera.project(np.asarray(p_world, float)) - np.asarray(q, float))


def median_intrinsics(items, width=None, height=None) -> Intrinsics:
    """Element-wise median of several :class:`Intrinsics` (the combined camera of per-view methods)."""
    v = np.median(np.array([it.vector() for it in items]), axis=0)
    return Intrinsics.from_vector(v, width=width, height=height)


def with_size(intr: Intrinsics, size) -> Intrinsics:
    """A copy of ``intr`` with the image size ``(width, height)`` (or unchanged when ``size`` is None)."""
    if size is None:
        return intr
    return Intrinsics.from_vector(intr.vector(), width=int(size[0]), height=int(size[1]))


def check_points(X, q, where: str, minimum: int) -> tuple[np.ndarray, np.ndarray]:
    """``X`` (N, 3) and ``q`` (N, 2) as finite float arrays with at least ``minimum`` rows, else CalibrationError."""
    X = np.asarray(X, float)
    q = np.asarray(q, float)
    if X.ndim != 2 or X.shape[1] != 3 or q.shape != (len(X), 2):
        raise CalibrationError(f"{where}: need (N, 3) world points and (N, 2) pixels, got {X.shape} and {q.shape}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(q))):
        raise CalibrationError(f"{where}: points contain NaN or inf")
    if len(X) < minimum:
        raise CalibrationError(f"{where}: {len(X)} control points, at least {minimum} are needed")
    return X, q


def planarity(X) -> float:
    """Smallest over largest singular value of the centred (N, 3) points: 0 for coplanar points."""
    X = np.asarray(X, float)
    s = np.linalg.svd(X - X.mean(axis=0), compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


#: below this :func:`planarity` a point set counts as coplanar.
COPLANAR_TOL = 1e-6


def projective_system(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The (2N, 3k) system ``[src, 0, −x src; 0, src, −y src]`` of ``dst ~ M src`` (rows of ``M``
    flattened) from homogeneous source rows ``src`` (N, k) and 2D destination points ``dst`` (N, 2 or
    homogeneous 3): two rows per point, ``A m = 0`` for the exact ``M``."""
    dst = np.asarray(dst, float)
    if dst.shape[1] == 3:
        dst = dst[:, :2] / dst[:, 2:3]
    n, k = src.shape
    A = np.zeros((2 * n, 3 * k))
    A[0::2, 0:k] = src
    A[0::2, 2 * k:] = -dst[:, :1] * src
    A[1::2, k:2 * k] = src
    A[1::2, 2 * k:] = -dst[:, 1:2] * src
    return A


def projective_null_vector(src: np.ndarray, dst: np.ndarray, what: str) -> np.ndarray:
    """The normalised-DLT solution of ``dst ~ M src`` (rows of ``M`` flattened), from homogeneous source
    rows ``src`` (N, k) and 2D destination points ``dst`` (N, 2 or homogeneous 3): the right singular
    vector of the stacked ``[src, 0, −x src; 0, src, −y src]`` system. Raises CalibrationError naming
    ``what`` when the null space is not one-dimensional."""
    A = projective_system(src, dst)
    _, s, vt = np.linalg.svd(A, full_matrices=False)  # vt alone: no 2N x 2N U
    if s[-2] <= 1e-12 * s[0]:
        raise CalibrationError(what)
    return vt[-1]
