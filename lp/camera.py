"""The camera model: projection ∘ distortion ∘ affine (docs/conventions.md), with numpy.

- :func:`project_cam` is the pure model ``p_cam -> q``. It uses only indexing and ``+ - * /``, so it
  evaluates both numpy arrays and casadi ``SX``/``MX`` expressions (the adjustment core builds its
  symbolic Jacobians from it).
- :class:`Intrinsics` holds ``(fx, fy, cx, cy, skew, k1, k2, k3, p1, p2)`` (the order of
  :data:`INTRINSIC_NAMES`, used in every intrinsics vector of ``lp``) and the image size.
- :class:`Pose` holds the exterior orientation ``(R_cam_world, C_world)``:
  ``p_cam = R_cam_world (p_world - C_world)``.
- :class:`Camera` is intrinsics + pose + name, with ``project``, ``ray`` and OpenCV conversions.

With ``skew = 0`` :meth:`Camera.project` equals ``cv2.projectPoints``; OpenCV ignores ``K[0, 1]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lp import rotations as rot

__all__ = [
    "Intrinsics", "Pose", "Camera", "INTRINSIC_NAMES", "distort_normalized", "affine", "project_cam",
    "undistort_normalized", "check_camera_matrix", "dist5_from_opencv",
]

#: order of the intrinsics vector everywhere in lp.
INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "skew", "k1", "k2", "k3", "p1", "p2")

#: convergence tolerance of :func:`undistort_normalized` (normalised image coordinates).
UNDISTORT_TOL = 1e-14

#: iteration cap of :func:`undistort_normalized`.
UNDISTORT_MAX_ITER = 50


# ----------------------------------------------------------------------------------------------
# Pure model: works on numpy arrays and on casadi expressions (indexing and + - * / only)
# ----------------------------------------------------------------------------------------------


def normalize_cam(p_cam):
    """Projection: normalised image coordinates ``(x, y) = (X/Z, Y/Z)`` of ``p_cam = (X, Y, Z)``.

    ``p_cam`` may be a numpy array of shape (3,) or (3, N), or a casadi 3x1 column.
    """
    return p_cam[0] / p_cam[2], p_cam[1] / p_cam[2]


def distort_normalized(x, y, k1, k2, k3, p1, p2):
    """Brown–Conrady distortion (OpenCV's), ideal -> distorted normalised coordinates ``(x_d, y_d)``.

    ``r² = x² + y²``, ``x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)``,
    ``y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y``. Operators only (casadi-safe).
    """
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def affine(xd, yd, fx, fy, cx, cy, skew):
    """Affine map to pixels: ``u = fx x_d + skew y_d + cx``, ``v = fy y_d + cy``. Operators only."""
    return fx * xd + skew * yd + cx, fy * yd + cy


def project_cam(p_cam, intr):
    """Pixel ``(u, v)`` of a point in the camera frame: projection ∘ distortion ∘ affine.

    ``intr`` is the intrinsics vector in :data:`INTRINSIC_NAMES` order. Works for numpy (``p_cam`` of
    shape (3,) or (3, N), ``intr`` of shape (10,); returns two scalars or two (N,) arrays) and for
    casadi (``p_cam`` a 3x1 and ``intr`` a 10x1 ``SX``/``MX``; returns two 1x1 expressions).
    """
    fx, fy, cx, cy, skew = intr[0], intr[1], intr[2], intr[3], intr[4]
    k1, k2, k3, p1, p2 = intr[5], intr[6], intr[7], intr[8], intr[9]
    x, y = normalize_cam(p_cam)
    xd, yd = distort_normalized(x, y, k1, k2, k3, p1, p2)
    u, v = affine(xd, yd, fx, fy, cx, cy, skew)
    return u, v


# ----------------------------------------------------------------------------------------------
# Inverse of the distortion (numpy)
# ----------------------------------------------------------------------------------------------


def _distortion_jacobian(x, y, k1, k2, k3, p1, p2):
    """Entries ``(a, b, d)`` of the symmetric Jacobian ``[[a, b], [b, d]]`` of :func:`distort_normalized`."""
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial_dr2 = k1 + r2 * (2 * k2 + 3 * k3 * r2)
    a = radial + 2 * x * x * dradial_dr2 + 2 * p1 * y + 6 * p2 * x
    b = 2 * x * y * dradial_dr2 + 2 * p1 * x + 2 * p2 * y
    d = radial + 2 * y * y * dradial_dr2 + 6 * p1 * y + 2 * p2 * x
    return a, b, d


def undistort_normalized(xd, yd, k1, k2, k3, p1, p2):
    """Ideal normalised coordinates ``(x, y)`` whose distortion (:func:`distort_normalized`) is ``(xd, yd)``.

    Vectorised over arrays of any (equal) shape. Newton's method from ``(x, y) = (xd, yd)``, iterated until
    the residual or the step is below ``UNDISTORT_TOL`` (relative to ``1 + |x| + |y|``). Raises
    ValueError if some point does not converge within ``UNDISTORT_MAX_ITER`` iterations or lands beyond
    the fold of the distortion (Jacobian not positive definite), where the inverse is not the physical one.
    """
    xd, yd = np.broadcast_arrays(np.asarray(xd, dtype=float), np.asarray(yd, dtype=float))
    x, y = xd.copy(), yd.copy()
    scale = 1.0 + np.abs(xd) + np.abs(yd)
    for _ in range(UNDISTORT_MAX_ITER):
        fx_, fy_ = distort_normalized(x, y, k1, k2, k3, p1, p2)
        ex, ey = fx_ - xd, fy_ - yd
        if np.all(np.maximum(np.abs(ex), np.abs(ey)) <= UNDISTORT_TOL * scale):
            break
        a, b, d = _distortion_jacobian(x, y, k1, k2, k3, p1, p2)
        det = a * d - b * b
        dx, dy = (d * ex - b * ey) / det, (a * ey - b * ex) / det
        x, y = x - dx, y - dy
        if np.all(np.maximum(np.abs(dx), np.abs(dy)) <= UNDISTORT_TOL * (1.0 + np.abs(x) + np.abs(y))):
            break
    else:
        raise ValueError(f"undistortion did not converge in {UNDISTORT_MAX_ITER} iterations")
    _check_before_fold(x, y, k1, k2, k3, p1, p2)
    return x, y


def _check_before_fold(x, y, k1, k2, k3, p1, p2):
    """Raise ValueError if some undistorted point lies where the (symmetric) distortion Jacobian is not
    positive definite, i.e. beyond the fold where the model turns back or mirrors the image."""
    a, b, d = _distortion_jacobian(x, y, k1, k2, k3, p1, p2)
    bad = ~((a > 0) & (a * d - b * b > 0))
    if np.any(bad):
        raise ValueError(f"{int(np.count_nonzero(bad))} point(s) lie beyond the fold of the distortion model")


# ----------------------------------------------------------------------------------------------
# Intrinsics
# ----------------------------------------------------------------------------------------------


@dataclass
class Intrinsics:
    """Intrinsic parameters (pixels; distortion dimensionless) and image size ``width x height`` px.

    Fields in :data:`INTRINSIC_NAMES` order, then ``width``, ``height`` (int or None if unknown).
    """

    #: focal length along u (px)
    fx: float
    #: focal length along v (px)
    fy: float
    #: principal point u (px; the centre of the top-left pixel is 0)
    cx: float
    #: principal point v (px)
    cy: float
    #: skew s (px): ``u = fx x_d + s y_d + cx``
    skew: float = 0.0
    #: radial distortion coefficients (dimensionless, on normalised coordinates, OpenCV's)
    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    #: tangential distortion coefficients (dimensionless, OpenCV's)
    p1: float = 0.0
    p2: float = 0.0
    #: image width (px), None if unknown
    width: int | None = None
    #: image height (px), None if unknown
    height: int | None = None

    def __post_init__(self):
        for name in INTRINSIC_NAMES:
            setattr(self, name, float(getattr(self, name)))
        self.width = None if self.width is None else int(self.width)
        self.height = None if self.height is None else int(self.height)

    def vector(self) -> np.ndarray:
        """The intrinsics vector, shape (10,), in :data:`INTRINSIC_NAMES` order."""
        return np.array([getattr(self, name) for name in INTRINSIC_NAMES])

    @classmethod
    def from_vector(cls, v, width: int | None = None, height: int | None = None) -> "Intrinsics":
        """Intrinsics from a 10-vector in :data:`INTRINSIC_NAMES` order."""
        v = np.asarray(v, dtype=float).reshape(-1)
        if v.shape != (len(INTRINSIC_NAMES),):
            raise ValueError(f"intrinsics vector must have {len(INTRINSIC_NAMES)} elements, got {v.size}")
        return cls(*v, width=width, height=height)

    def K(self) -> np.ndarray:
        """Camera matrix ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def dist_opencv(self) -> np.ndarray:
        """OpenCV distortion coefficients ``(k1, k2, p1, p2, k3)``, shape (5,)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    @classmethod
    def from_opencv(cls, K, dist, width: int | None = None, height: int | None = None) -> "Intrinsics":
        """Intrinsics from OpenCV's ``K`` (3x3, skew read from ``K[0, 1]``) and ``distCoeffs``.

        ``dist`` may have 4 ``(k1, k2, p1, p2)``, 5 ``(…, k3)`` or more elements; elements beyond the fifth
        (rational, thin-prism, tilt terms) must be zero. Raises ValueError otherwise, or if ``K`` is not of
        the form ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``.
        """
        K = check_camera_matrix(K)
        k1, k2, p1, p2, k3 = dist5_from_opencv(dist)
        return cls(K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1], k1, k2, k3, p1, p2, width, height)

    def normalized_from_pixels(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Ideal (undistorted) normalised coordinates ``(x, y)`` of pixels ``q`` (shape (..., 2)).

        Inverts the affine map exactly and the distortion with :func:`undistort_normalized`.
        """
        q = np.asarray(q, dtype=float)
        yd = (q[..., 1] - self.cy) / self.fy
        xd = (q[..., 0] - self.cx - self.skew * yd) / self.fx
        return undistort_normalized(xd, yd, self.k1, self.k2, self.k3, self.p1, self.p2)


def check_camera_matrix(K) -> np.ndarray:
    """Return ``K`` as a 3x3 float array if it is an upper-triangular camera matrix with ``K[2, 2] = 1``."""
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3):
        raise ValueError(f"camera matrix must be 3x3, got shape {K.shape}")
    if K[1, 0] != 0.0 or K[2, 0] != 0.0 or K[2, 1] != 0.0 or K[2, 2] != 1.0:
        raise ValueError("camera matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    return K


def dist5_from_opencv(dist) -> np.ndarray:
    """OpenCV ``distCoeffs`` of any accepted length as ``(k1, k2, p1, p2, k3)``; ValueError otherwise."""
    d = np.asarray(dist, dtype=float).reshape(-1)
    if d.size < 4:
        raise ValueError(f"distortion coefficients need at least 4 elements, got {d.size}")
    if d.size > 5 and np.any(d[5:] != 0.0):
        raise ValueError("distortion terms beyond (k1, k2, p1, p2, k3) (rational/thin-prism/tilt) "
                         "are not supported by this camera model and must be zero")
    return np.concatenate([d, np.zeros(max(0, 5 - d.size))])[:5]


# ----------------------------------------------------------------------------------------------
# Pose
# ----------------------------------------------------------------------------------------------


def _unit(v, what: str) -> np.ndarray:
    """``v / |v|``, raising ValueError if ``v`` is (numerically) zero or not finite. A ``v`` with a
    component beyond 1e150 is first scaled by its largest one, so that ``|v|²`` does not overflow."""
    v = np.asarray(v, float)
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{what} is not finite")
    m = float(np.max(np.abs(v))) if v.size else 0.0
    if not m > 0.0:
        raise ValueError(f"{what} is degenerate (zero length)")
    if m < 1e150:  # |v|² cannot overflow
        n = float(np.linalg.norm(v))
        if not n > 1e-12:
            raise ValueError(f"{what} is degenerate (zero length)")
        return v / n
    u = v / m
    return u / float(np.linalg.norm(u))


@dataclass(eq=False)
class Pose:
    """Exterior orientation: ``p_cam = R_cam_world (p_world - C_world)``; ``C_world`` is the projection centre."""

    R_cam_world: np.ndarray
    C_world: np.ndarray

    def __post_init__(self):
        self.R_cam_world = rot.check_rotation(self.R_cam_world).copy()
        self.C_world = rot.as_vec3(self.C_world, "C_world").copy()

    @classmethod
    def from_rt(cls, rvec, tvec=None) -> "Pose":
        """Pose of OpenCV's ``(rvec, tvec)`` (``p_cam = R(rvec) p_world + tvec``); a single 6-vector
        ``rt_cam_world`` is accepted too when ``tvec`` is omitted."""
        if tvec is None:
            rt = np.asarray(rvec, dtype=float).reshape(-1)
            if rt.shape != (6,):
                raise ValueError(f"rt_cam_world must have 6 elements, got {rt.size}")
            rvec, tvec = rt[:3], rt[3:]
        return cls(*rot.pose_from_rt(rvec, tvec))

    @classmethod
    def from_phi_omega_kappa(cls, phi: float, omega: float, kappa: float, C_world) -> "Pose":
        """Pose from seed 002's angles (radians) and projection centre ``(Xs, Ys, Zs) = C_world``."""
        return cls(rot.R_cam_world_from_phi_omega_kappa(phi, omega, kappa), C_world)

    @classmethod
    def from_pan_tilt_swing(cls, pan: float, tilt: float, swing: float, C_world) -> "Pose":
        """Pose from seed 000's angles (radians) and projection centre ``C_world``."""
        return cls(rot.R_cam_world_from_pan_tilt_swing(pan, tilt, swing), C_world)

    @classmethod
    def look_at(cls, C_world, target_world, up_world=(0.0, 0.0, 1.0)) -> "Pose":
        """Camera at ``C_world`` with its z axis toward ``target_world`` and image y down along ``-up_world``
        projected on the image plane (x = y × z completes the right-handed frame).

        Raises ValueError if the target is the centre or the viewing direction is parallel to ``up_world``.
        """
        C = rot.as_vec3(C_world, "C_world")
        z = _unit(rot.as_vec3(target_world, "target_world") - C, "viewing direction")
        x = _unit(np.cross(-rot.as_vec3(up_world, "up_world"), z), "viewing direction x up")
        y = np.cross(z, x)
        return cls(np.vstack([x, y, z]), C)

    @property
    def rvec(self) -> np.ndarray:
        """OpenCV rotation vector of ``R_cam_world``, shape (3,)."""
        return rot.log_so3(self.R_cam_world)

    @property
    def tvec(self) -> np.ndarray:
        """OpenCV translation ``t_cam_world = -R_cam_world C_world``, shape (3,)."""
        return -self.R_cam_world @ self.C_world

    def rt(self) -> np.ndarray:
        """``rt_cam_world`` as 6 numbers: ``(rvec, tvec)`` concatenated."""
        return np.concatenate([self.rvec, self.tvec])

    def phi_omega_kappa(self) -> tuple[float, float, float]:
        """Seed 002's ``(phi, omega, kappa)`` in radians (see :func:`lp.rotations.phi_omega_kappa_from_R_cam_world`)."""
        return rot.phi_omega_kappa_from_R_cam_world(self.R_cam_world)

    def pan_tilt_swing(self) -> tuple[float, float, float]:
        """Seed 000's ``(pan, tilt, swing)`` in radians (see :func:`lp.rotations.pan_tilt_swing_from_R_cam_world`)."""
        return rot.pan_tilt_swing_from_R_cam_world(self.R_cam_world)

    def to_cam(self, p_world) -> np.ndarray:
        """Camera-frame coordinates of world points, shape (3,) or (N, 3) like the input."""
        p = np.asarray(p_world, dtype=float)
        return (p - self.C_world) @ self.R_cam_world.T

    def to_world(self, p_cam) -> np.ndarray:
        """World coordinates of camera-frame points, shape (3,) or (N, 3) like the input."""
        return np.asarray(p_cam, dtype=float) @ self.R_cam_world + self.C_world


# ----------------------------------------------------------------------------------------------
# Camera
# ----------------------------------------------------------------------------------------------


def _points(a, dim: int, what: str) -> tuple[np.ndarray, bool]:
    """``a`` as an (N, dim) float array plus whether it was a single point of shape (dim,)."""
    a = np.asarray(a, dtype=float)
    single = a.ndim == 1
    a2 = a.reshape(1, -1) if single else a
    if a2.ndim != 2 or a2.shape[1] != dim:
        raise ValueError(f"{what} must have shape ({dim},) or (N, {dim}), got {a.shape}")
    return a2, single


@dataclass(eq=False)
class Camera:
    """A posed camera: intrinsics, exterior orientation and a name."""

    intrinsics: Intrinsics
    pose: Pose
    name: str = "cam"

    def project(self, p_world) -> np.ndarray:
        """Pixels ``q`` of world points: shape (2,) for one point (3,), (N, 2) for (N, 3).

        Points must be in front of the camera (``z_cam > 0``); this is not checked.
        """
        p, single = _points(p_world, 3, "p_world")
        u, v = project_cam(self.pose.to_cam(p).T, self.intrinsics.vector())
        q = np.stack([u, v], axis=-1)
        return q[0] if single else q

    def ray(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Viewing rays of pixels ``q`` ((2,) or (N, 2)): ``(origin_world, directions_world)``.

        The origin is the projection centre (3,); the directions are unit vectors, (3,) or (N, 3), obtained
        by undistorting ``q`` (:func:`undistort_normalized`), so ``ray(project(p))`` passes through ``p``.
        """
        q2, single = _points(q, 2, "q")
        x, y = self.intrinsics.normalized_from_pixels(q2)
        d_cam = np.stack([x, y, np.ones_like(x)], axis=-1)
        d_cam /= np.linalg.norm(d_cam, axis=-1, keepdims=True)
        d_world = d_cam @ self.pose.R_cam_world
        return self.pose.C_world.copy(), (d_world[0] if single else d_world)

    def to_opencv(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(K, dist, rvec, tvec)`` for OpenCV; ``dist = (k1, k2, p1, p2, k3)``, skew in ``K[0, 1]``."""
        return self.intrinsics.K(), self.intrinsics.dist_opencv(), self.pose.rvec, self.pose.tvec

    @classmethod
    def from_opencv(cls, K, dist, rvec, tvec, width: int | None = None, height: int | None = None,
                    name: str = "cam") -> "Camera":
        """Camera from OpenCV's ``K``, ``distCoeffs`` (see :meth:`Intrinsics.from_opencv`), ``rvec``, ``tvec``."""
        return cls(Intrinsics.from_opencv(K, dist, width, height), Pose.from_rt(rvec, tvec), name)
