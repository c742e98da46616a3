"""Observations: image measurements and priors, each with a pure residual function.

Every image observation type gives the residual ``q_predicted − q_observed`` (px) of one row as a
casadi expression of

- the ambient values of the global variables it touches (camera intrinsics, camera pose, curve...),
- its own latent parameters (none, a curve parameter t, or a tie point's X),
- its constant per-row data (the observed pixel and, for control points, the known 3D point).

The solver whitens it with the row's square-root information matrix and differentiates it
symbolically (lp.kernels); the observation itself knows nothing of Jacobians or of the solver.

| type            | unknowns it adds           |
| --------------- | -------------------------- |
| ControlPoints   | none                       |
| TiePoints       | latent X per point         |
| CurvePoints     | latent t per image point   |
| ImagedPoints    | none (the point is global) |
| priors          | none                       |
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from lp.camera import Camera, Intrinsics, Pose, project_cam
from lp.curves import Curve
from lp.variables import IntrinsicsVar, PoseVar, Point3Var, Var, mat3

__all__ = [
    "View", "project_sym", "ImageObservations", "ControlPoints", "ImagedPoints", "CurvePoints", "TiePoints",
    "Prior", "ValuePrior", "DistancePrior",
]


@dataclass(frozen=True, eq=False)
class View:
    """One image: the camera variables that form it. Views may share an IntrinsicsVar."""

    #: the image's name, as in reports
    name: str
    #: its interior orientation (may be shared with other views)
    intrinsics: IntrinsicsVar
    #: its exterior orientation
    pose: PoseVar
    #: image width (px), None if unknown
    width: int | None = None
    #: image height (px), None if unknown
    height: int | None = None

    @property
    def vars(self) -> tuple:
        """The view's variables: (intrinsics, pose)."""
        return (self.intrinsics, self.pose)

    def camera(self, values, name: str | None = None):
        """The :class:`lp.camera.Camera` of this view at ``values`` (which hold its intrinsics and pose).

        The one place a camera is rebuilt from a view's values; ``name`` defaults to the view's name.
        """
        intr = Intrinsics.from_vector(values[self.intrinsics], width=self.width, height=self.height)
        R, C = PoseVar.split(values[self.pose])
        return Camera(intr, Pose(R_cam_world=R, C_world=C), name=self.name if name is None else name)


def project_sym(intr, pose, p_world):
    """casadi pixel (2-vector) of a world point through intrinsics and a pose (ambient values)."""
    R = mat3(pose)
    p_cam = R @ (p_world - pose[9:12])
    u, v = project_cam(p_cam, intr)
    return ca.vertcat(u, v)


def sqrt_information(sigma, n: int, where: str) -> np.ndarray:
    """Square-root information matrices (n, 2, 2) from σ (scalar or (n,)) or covariances (n, 2, 2)/(2, 2).

    ``L`` satisfies ``Lᵀ L = Σ⁻¹`` so that ``|L r|²`` is the Mahalanobis norm of r.
    """
    s = np.asarray(sigma, dtype=float)
    if s.ndim == 0 or s.shape == (n,) or (s.ndim == 1 and s.size == 1):
        s = np.broadcast_to(s.reshape(-1) if s.ndim else s, (n,))
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ValueError(f"{where}: sigma must be finite and positive")
        L = np.zeros((n, 2, 2))
        L[:, 0, 0] = L[:, 1, 1] = 1.0 / s
        return L
    if s.shape == (2, 2):
        s = np.broadcast_to(s, (n, 2, 2))
    if s.shape != (n, 2, 2):
        raise ValueError(f"{where}: sigma must be a scalar, one value per point or 2x2 covariances")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"{where}: covariance is not finite")
    try:
        C = np.linalg.cholesky(s)
    except np.linalg.LinAlgError:
        raise ValueError(f"{where}: a covariance is not positive definite") from None
    return np.linalg.inv(C)


def _as_pixels(q, where):
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2:
        raise ValueError(f"{where}: pixels must be an (N, 2) array")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{where}: pixels contain NaN or inf")
    return q


class ImageObservations:
    """Base of the image observation batches: rows of 2D pixels of one view with σ.

    Subclasses define ``kind``, ``latent_dim``, :meth:`global_vars`, :meth:`data`,
    :meth:`residual_sym` and, when they have latents, :meth:`init_latent`.
    """

    kind = "image point"
    latent_dim = 0

    def __init__(self, view: View, q, sigma=1.0, label: str = ""):
        self.view = view
        self.label = label or self.kind
        self.q = _as_pixels(q, self.label)
        self.sqrt_info = sqrt_information(sigma, len(self.q), self.label)

    @property
    def n(self) -> int:
        """Number of rows (image points)."""
        return len(self.q)

    @property
    def sigma_px(self) -> np.ndarray:
        """Isotropic-equivalent σ per row (px): sqrt of the mean variance."""
        Sigma = np.linalg.inv(np.einsum("nji,njk->nik", self.sqrt_info, self.sqrt_info))
        return np.sqrt(0.5 * (Sigma[:, 0, 0] + Sigma[:, 1, 1]))

    def global_vars(self) -> tuple:
        """Global variables of every row, in the order :meth:`residual_sym` takes them."""
        return self.view.vars

    def data(self) -> np.ndarray:
        """Per-row constant data (N, k); the first two columns are the observed pixel."""
        return self.q

    @property
    def signature(self):
        """Key of the symbolic form for kernel caching."""
        return (type(self).__name__,) + tuple(type(v).__name__ for v in self.global_vars())

    def residual_sym(self, gvals, latent, data):
        """q_predicted − q_observed for one row (casadi 2-vector)."""
        raise NotImplementedError

    def row_labels(self) -> np.ndarray:
        """A label per row for reports."""
        return np.array([f"{self.label} #{i}" for i in range(self.n)], dtype=object)


class ControlPoints(ImageObservations):
    """Image points of known 3D world points. Adds no unknowns."""

    kind = "control point"

    def __init__(self, view: View, p_world, q, sigma=1.0, label: str = ""):
        super().__init__(view, q, sigma, label)
        self.p_world = np.asarray(p_world, dtype=float)
        if self.p_world.shape != (self.n, 3) or not np.all(np.isfinite(self.p_world)):
            raise ValueError(f"{self.label}: p_world must be a finite (N, 3) array matching the pixels")

    def data(self):
        """(N, 5): the observed pixel (px) and the known world point of each row."""
        return np.hstack([self.q, self.p_world])

    def residual_sym(self, gvals, latent, data):
        """``project(intr, pose, p_world) − q`` (casadi 2-vector, px) of one row; ``gvals = (intrinsics,
        pose)``."""
        intr, pose = gvals
        return project_sym(intr, pose, data[2:5]) - data[0:2]


class ImagedPoints(ControlPoints):
    """Image points of one *unknown* global 3D point (a :class:`Point3Var`), e.g. a target that a
    distance prior refers to. Adds no latent unknowns; the point is a global variable."""

    kind = "point"

    def __init__(self, view: View, point: Point3Var, q, sigma=1.0, label: str = ""):
        ImageObservations.__init__(self, view, q, sigma, label or f"point '{point.name}'")
        self.point = point

    def global_vars(self):
        """(intrinsics, pose, the unknown point)."""
        return self.view.vars + (self.point,)

    def data(self):
        """(N, 2): the observed pixels (px)."""
        return self.q

    def residual_sym(self, gvals, latent, data):
        """``project(intr, pose, p) − q`` (casadi 2-vector, px) of one row, p the unknown point's value."""
        intr, pose, p = gvals
        return project_sym(intr, pose, p) - data[0:2]


class CurvePoints(ImageObservations):
    """Image points on the projection of a parametric 3D curve, with no point-to-point
    correspondence between images (seed 002 eqs. 19-23). Each point has its own curve parameter t.
    """

    kind = "curve point"
    latent_dim = 1

    def __init__(self, view: View, curve: Curve, q, sigma=1.0, label: str = "", t0=None):
        super().__init__(view, q, sigma, label or f"curve '{curve.name}' in {view.name}")
        self.curve = curve
        self.t0 = None if t0 is None else np.asarray(t0, float).reshape(self.n, 1)

    def global_vars(self):
        """(intrinsics, pose, then the curve's variables in its order)."""
        return self.view.vars + tuple(self.curve.vars)

    @property
    def signature(self):
        """Key of the symbolic form: this class and the curve's signature."""
        return (type(self).__name__,) + self.curve.signature

    def residual_sym(self, gvals, latent, data):
        """``project(intr, pose, P(t)) − q`` (casadi 2-vector, px) of one row, t its latent; an outline's point
        also gets the view's projection centre."""
        intr, pose = gvals[0], gvals[1]
        if self.curve.view_dependent:
            p = self.curve.point_sym(list(gvals[2:]), latent[0], pose[9:12])
        else:
            p = self.curve.point_sym(list(gvals[2:]), latent[0])
        return project_sym(intr, pose, p) - data[0:2]

    def init_latent(self, values, cameras) -> np.ndarray:
        """Starting t per row: the closed form of the curve for each pixel's ray (or t0 if given)."""
        if self.t0 is not None:
            return self.t0.copy()
        origin, dirs = cameras[self.view].ray(self.q)
        t = self.curve.init_t([values[v] for v in self.curve.vars], origin, dirs)
        return np.asarray(t, float).reshape(self.n, 1)


class TiePoints:
    """Image points of unknown 3D points, each seen in at least two views (latent X per point).

    ``point_index[i]`` names the point of row i (0..P-1), ``views[i]`` its view.
    """

    kind = "tie point"
    latent_dim = 3

    def __init__(self, views, point_index, q, sigma=1.0, label: str = "tie points", X0=None):
        self.label = label
        self.views = list(views)
        self.q = _as_pixels(q, label)
        self.point_index = np.asarray(point_index, dtype=int).reshape(-1)
        if len(self.views) != len(self.q) or len(self.point_index) != len(self.q):
            raise ValueError(f"{label}: views, point_index and pixels must have one entry per row")
        self.n_points = int(self.point_index.max()) + 1 if len(self.q) else 0
        counts = np.bincount(self.point_index, minlength=self.n_points)
        if np.any(counts < 2):
            bad = int(np.flatnonzero(counts < 2)[0])
            raise ValueError(f"{label}: tie point {bad} is seen in {counts[bad]} image(s); at least 2 are needed")
        self.sqrt_info = sqrt_information(sigma, len(self.q), label)
        self.X0 = None if X0 is None else np.asarray(X0, float).reshape(self.n_points, 3)

    @property
    def n(self) -> int:
        """Number of image points (rows) over all views."""
        return len(self.q)

    def parts(self):
        """One :class:`_TieRays` batch per view, for kernel evaluation."""
        out = []
        for view in dict.fromkeys(self.views):
            rows = np.array([i for i, v in enumerate(self.views) if v is view])
            out.append(_TieRays(self, view, rows))
        return out

    def triangulate(self, cameras) -> np.ndarray:
        """Least-squares intersection of each point's rays (P, 3): the starting values of X."""
        if self.X0 is not None:
            return self.X0.copy()
        A = np.zeros((self.n_points, 3, 3))
        b = np.zeros((self.n_points, 3))
        for view in dict.fromkeys(self.views):
            rows = np.array([i for i, v in enumerate(self.views) if v is view])
            o, d = cameras[view].ray(self.q[rows])
            M = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
            np.add.at(A, self.point_index[rows], M)
            np.add.at(b, self.point_index[rows], M @ o)
        cond = np.linalg.cond(A)
        if np.any(~np.isfinite(cond)) or np.any(cond > 1e12):
            bad = int(np.flatnonzero(~np.isfinite(cond) | (cond > 1e12))[0])
            raise ValueError(f"{self.label}: the rays of tie point {bad} are parallel; it cannot be triangulated")
        return np.linalg.solve(A, b[..., None])[..., 0]


class _TieRays(ImageObservations):
    """The rows of a :class:`TiePoints` set that fall in one view (internal)."""

    kind = "tie point"
    latent_dim = 3

    def __init__(self, owner: TiePoints, view: View, rows):
        self.owner, self.view, self.rows = owner, view, rows
        self.label = owner.label
        self.q = owner.q[rows]
        self.sqrt_info = owner.sqrt_info[rows]

    def residual_sym(self, gvals, latent, data):
        intr, pose = gvals
        return project_sym(intr, pose, latent[0:3]) - data[0:2]

    def row_labels(self):
        return np.array([f"{self.label} {p}" for p in self.owner.point_index[self.rows]], dtype=object)


# ---------------------------------------------------------------------------------------------
# priors


class Prior:
    """A residual on global variables only (no image, no latent)."""

    kind = "prior"
    label = "prior"
    vars: tuple = ()
    sigma = 1.0

    def residual_sym(self, values: list):
        """Whitened scalar residual (casadi) from the ambient values of ``vars``."""
        raise NotImplementedError


class ValuePrior(Prior):
    """A known value with σ for one presented quantity of a variable (e.g. a circle's radius, a
    camera's X0, an intrinsic fx): residual (quantity − value)/σ."""

    def __init__(self, var: Var, name: str, value: float, sigma: float):
        if name not in var.present_names:
            raise ValueError(f"{var.label} has no quantity {name!r}; it has {', '.join(var.present_names)}")
        if not (np.isfinite(value) and np.isfinite(sigma) and sigma > 0):
            raise ValueError(f"prior on {name} of {var.label}: value and sigma must be finite, sigma > 0")
        self.vars = (var,)
        self.index = var.present_names.index(name)
        self.value, self.sigma = float(value), float(sigma)
        self.label = f"{name} of {var.label} = {value:g} ± {sigma:g}"

    def residual_sym(self, values):
        """``(quantity − value)/σ`` of the presented quantity (casadi scalar)."""
        return (self.vars[0].present_sym(values[0])[self.index] - self.value) / self.sigma


class DistancePrior(Prior):
    """A known distance with σ between the reference points of two variables (points, circle
    centres, line points): residual (|a − b| − d)/σ."""

    def __init__(self, a: Var, b: Var, distance: float, sigma: float):
        for v in (a, b):
            if not hasattr(v, "point_sym"):
                raise ValueError(f"{v.label} has no reference point for a distance prior")
        if not (np.isfinite(distance) and distance > 0 and np.isfinite(sigma) and sigma > 0):
            raise ValueError("distance prior: distance and sigma must be finite and positive")
        self.vars = (a, b)
        self.distance, self.sigma = float(distance), float(sigma)
        self.label = f"distance {a.label} – {b.label} = {distance:g} ± {sigma:g}"

    def residual_sym(self, values):
        """``(|a − b| − distance)/σ`` of the two reference points (casadi scalar)."""
        d = self.vars[0].point_sym(values[0]) - self.vars[1].point_sym(values[1])
        return (ca.norm_2(d) - self.distance) / self.sigma
