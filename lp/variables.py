"""Typed variable keys of the adjustment (global parameter blocks).

A variable is a *key*: it has a type and a name, and no value. Values live apart in a
:class:`Values` mapping (jaxls style), so one model can be solved from several starts and a
problem can hold some variables fixed without touching the model.

Each variable type defines

- an *ambient* representation: the flat float vector stored in :class:`Values`;
- a *tangent* space: the minimal set of increments the solver estimates, with a name and a sentence
  for each component (used in reports and in datum-defect messages);
- ``retract`` (numeric, exact) and ``retract_sym`` (casadi, exact to first order at δ = 0, which is
  all the Jacobians need);
- a *presentation*: the named quantities the report shows (e.g. a camera's X0, Y0, Z0 and φ, ω, κ),
  as a casadi expression of the ambient vector, so their covariance follows by exact propagation.

Rotations are stored as matrices and updated multiplicatively (docs/conventions.md); rotations
about symmetry axes are not part of the tangent space (a circle has no spin parameter).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import ClassVar

import casadi as ca
import numpy as np

from lp.rotations import exp_so3

__all__ = [
    "Var", "IntrinsicsVar", "PoseVar", "Point3Var", "LineVar", "CircleVar", "Values", "skew_sym", "mat3",
    "flat3", "orthonormalize", "frame_from_axis",
]

_counter = itertools.count()


def skew_sym(w):
    """The 3 x 3 casadi skew-symmetric matrix [w]× of the 3-vector ``w`` ([w]× v = w × v)."""
    return ca.vertcat(
        ca.horzcat(0, -w[2], w[1]),
        ca.horzcat(w[2], 0, -w[0]),
        ca.horzcat(-w[1], w[0], 0),
    )


def mat3(v, offset=0):
    """3x3 casadi matrix from 9 row-major entries of ``v`` starting at ``offset``."""
    return ca.vertcat(*[ca.horzcat(*[v[offset + 3 * i + j] for j in range(3)]) for i in range(3)])


def flat3(M):
    """The 9 row-major entries of the 3 x 3 matrix ``M`` as a casadi column (inverse of :func:`mat3`)."""
    return ca.vertcat(*[M[i, j] for i in range(3) for j in range(3)])


def orthonormalize(R):
    """The rotation nearest to the 3 x 3 numpy matrix ``R`` (SVD, U Vᵀ); raises ValueError when
    that has a negative determinant."""
    u, _, vt = np.linalg.svd(R)
    R = u @ vt
    if np.linalg.det(R) < 0:  # pragma: no cover - guarded by construction
        raise ValueError("rotation with negative determinant")
    return R


def frame_from_axis(n):
    """A rotation matrix whose third column is the unit vector along ``n`` (the other two arbitrary but smooth)."""
    n = np.asarray(n, float)
    norm = np.linalg.norm(n)
    if not np.isfinite(norm) or norm == 0:
        raise ValueError("axis must be a finite non-zero vector")
    n = n / norm
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(a, n)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return np.column_stack([u, v, n])


@dataclass(frozen=True, eq=False)
class Var:
    """A typed key for one block of global parameters. Compared and hashed by identity."""

    #: the name reports use (``kind 'name'``)
    name: str
    #: a unique serial number per variable (variables compare and hash by identity, not by it)
    uid: int = field(default_factory=lambda: next(_counter), repr=False)

    # -- class-level description, overridden by subclasses ------------------------------------
    #: what the variable is, in words ("camera", "circle", ...)
    kind = "variable"
    #: length of the stored (ambient) value vector
    ambient_dim = 0
    #: names of the tangent (increment) components, the minimal parametrisation
    tangent_names: ClassVar[tuple] = ()
    #: their units ("mm", "px", "rad", "" for dimensionless)
    tangent_units: ClassVar[tuple] = ()
    #: per tangent component: the ambient index it adds to when additive, else None
    additive: ClassVar[tuple] = ()
    #: names of the presented quantities (reports, priors), without a chart
    present_names: ClassVar[tuple] = ()
    #: their units (angles in "deg")
    present_units: ClassVar[tuple] = ()

    @property
    def tangent_dim(self) -> int:
        """Number of free increments (the minimal parametrisation)."""
        return len(self.tangent_names)

    @property
    def label(self) -> str:
        """``kind 'name'``, as used in reports."""
        return f"{self.kind} '{self.name}'"

    def describe(self, i: int) -> str:
        """A phrase naming tangent component ``i`` of this variable."""
        return f"the {self.tangent_names[i]} of {self.label}"

    def retract(self, value: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """Exact numeric update of an ambient value by a tangent increment."""
        return value + delta

    def retract_sym(self, value, delta):
        """casadi version of :meth:`retract`, exact to first order at delta = 0."""
        return value + delta

    def present_sym(self, value, chart=None):
        """casadi vector of the presented quantities (same order as :meth:`present_names_for`)."""
        return value

    def chart(self, value: np.ndarray):
        """Which local chart presents this value (only unit vectors need one; default None)."""
        return None

    def present_names_for(self, chart=None) -> tuple:
        """(names, units) of the presented quantities in a chart."""
        return self.present_names, self.present_units

    def check_value(self, value: np.ndarray) -> np.ndarray:
        """Validate and normalise an ambient value (shape, finiteness); returns a float copy."""
        v = np.array(value, dtype=float).reshape(-1)
        if v.size != self.ambient_dim:
            raise ValueError(f"{self.label}: value has {v.size} numbers, expected {self.ambient_dim}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{self.label}: value is not finite")
        return v


class _AdditiveVar(Var):
    """A variable whose ambient and tangent spaces coincide."""

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.tangent_names and not cls.additive:
            cls.additive = tuple(range(len(cls.tangent_names)))
        if not cls.present_names:
            cls.present_names, cls.present_units = cls.tangent_names, cls.tangent_units


@dataclass(frozen=True, eq=False)
class IntrinsicsVar(_AdditiveVar):
    """Interior orientation (fx, fy, cx, cy, skew, k1, k2, k3, p1, p2), the order of lp.camera.INTRINSIC_NAMES."""

    kind = "intrinsics"
    ambient_dim = 10
    tangent_names = ("fx", "fy", "cx", "cy", "skew", "k1", "k2", "k3", "p1", "p2")
    tangent_units = ("px", "px", "px", "px", "px", "", "", "", "", "")

    @staticmethod
    def value_from(intrinsics) -> np.ndarray:
        """Ambient value from an :class:`lp.camera.Intrinsics`."""
        return np.asarray(intrinsics.vector(), float)


@dataclass(frozen=True, eq=False)
class Point3Var(_AdditiveVar):
    """An unknown 3D point in the world frame."""

    kind = "point"
    ambient_dim = 3
    tangent_names = ("X", "Y", "Z")
    tangent_units = ("mm", "mm", "mm")

    def point_sym(self, value):
        """The point as a casadi 3-vector (for distance priors)."""
        return value[0:3]


@dataclass(frozen=True, eq=False)
class PoseVar(Var):
    """Exterior orientation of one view: ambient (R_cam_world row-major, C_world).

    Tangent: small rotations about the camera's x, y, z axes (R <- Exp(δω) R) and the shift of the
    projection centre in the world frame. Presented as X0, Y0, Z0 and seed 002's φ, ω, κ in degrees.
    """

    kind = "camera"
    ambient_dim = 12
    tangent_names = ("rot_x", "rot_y", "rot_z", "X0", "Y0", "Z0")
    tangent_units = ("rad", "rad", "rad", "mm", "mm", "mm")
    additive = (None, None, None, 9, 10, 11)
    present_names = ("X0", "Y0", "Z0", "phi", "omega", "kappa")
    present_units = ("mm", "mm", "mm", "deg", "deg", "deg")

    def describe(self, i):
        """A phrase naming tangent component ``i``: a rotation about the camera's x, y or z axis (0-2) or a
        coordinate of the projection centre (3-5)."""
        if i < 3:
            return f"the rotation of {self.label} about its {'xyz'[i]} axis"
        return f"the {self.tangent_names[i]} (projection centre) of {self.label}"

    @staticmethod
    def value_from(R_cam_world, C_world) -> np.ndarray:
        """Ambient value from a rotation matrix and a projection centre."""
        return np.concatenate([np.asarray(R_cam_world, float).reshape(9), np.asarray(C_world, float).reshape(3)])

    @staticmethod
    def value_from_pose(pose) -> np.ndarray:
        """Ambient value from an :class:`lp.camera.Pose`."""
        return PoseVar.value_from(pose.R_cam_world, pose.C_world)

    @staticmethod
    def split(value):
        """(R_cam_world, C_world) of an ambient value (numpy)."""
        value = np.asarray(value, float)
        return value[:9].reshape(3, 3), value[9:12]

    def check_value(self, value):
        """A float copy of ``value`` (12,) with R_cam_world re-orthonormalised; raises ValueError when it has
        the wrong size, is not finite or R is not a rotation (|R Rᵀ − I| > 1e-6 or det < 0)."""
        v = super().check_value(value)
        R = v[:9].reshape(3, 3)
        if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise ValueError(f"{self.label}: R_cam_world is not a rotation matrix")
        v[:9] = orthonormalize(R).reshape(9)
        return v

    def retract(self, value, delta):
        """``R ← Exp(δω) R``, ``C ← C + δC`` for ``delta = (δω (rad, camera frame), δC (world))``."""
        R, C = self.split(value)
        return self.value_from(exp_so3(delta[:3]) @ R, C + delta[3:6])

    def retract_sym(self, value, delta):
        """casadi version of :meth:`retract`, with ``Exp(δω) ≈ I + [δω]×`` (exact to first order)."""
        R = mat3(value)
        Rn = (ca.SX.eye(3) + skew_sym(delta[0:3])) @ R
        return ca.vertcat(flat3(Rn), value[9:12] + delta[3:6])

    def present_sym(self, value, chart=None):
        """casadi (X0, Y0, Z0 (mm), φ, ω, κ (degrees)) of seed 002's angles of ``R_world_photo = R_cam_worldᵀ
        F``, F = diag(1, −1, −1); ``chart`` is ignored."""
        R = mat3(value)
        # R_world_photo = R_cam_world^T F, F = diag(1,-1,-1)  (docs/conventions.md)
        Rwp = R.T @ ca.diag(ca.vertcat(1, -1, -1))
        deg = 180.0 / np.pi
        phi = ca.atan2(-Rwp[0, 2], Rwp[2, 2])
        omega = ca.asin(-Rwp[1, 2])
        kappa = ca.atan2(Rwp[1, 0], Rwp[1, 1])
        return ca.vertcat(value[9], value[10], value[11], phi * deg, omega * deg, kappa * deg)


@dataclass(frozen=True, eq=False)
class LineVar(Var):
    """A 3D straight line P(t) = C + d·t (seed 002 eq. 21), four degrees of freedom.

    Ambient: (R_world_line row-major, C); the direction d is the frame's third column.
    Tangent: shifts of C along the frame's first two axes (the shift along d only slides t) and
    tilts of d about those axes. Presented as C and d.
    """

    kind = "line"
    ambient_dim = 12
    tangent_names = ("shift_u", "shift_v", "tilt_u", "tilt_v")
    tangent_units = ("mm", "mm", "rad", "rad")
    additive = (None, None, None, None)
    present_names = ("Cx", "Cy", "Cz", "dx", "dy", "dz")
    present_units = ("mm", "mm", "mm", "", "", "")
    # reports use a minimal chart: crossing of the plane normal to the dominant axis, and slopes

    def describe(self, i):
        """A phrase naming tangent component ``i``: a shift across the direction (u, v) or a tilt of it."""
        return [
            f"the position of {self.label} across its direction (u)",
            f"the position of {self.label} across its direction (v)",
            f"the direction of {self.label} (tilt about u)",
            f"the direction of {self.label} (tilt about v)",
        ][i]

    @staticmethod
    def value_from(C, d) -> np.ndarray:
        """Ambient value from a point C and a direction d (any length)."""
        return np.concatenate([frame_from_axis(d).reshape(9), np.asarray(C, float).reshape(3)])

    @staticmethod
    def split(value):
        """(C, unit d) of an ambient value (numpy)."""
        value = np.asarray(value, float)
        return value[9:12], value[:9].reshape(3, 3)[:, 2]

    def check_value(self, value):
        """A float copy of ``value`` (12,) with the frame re-orthonormalised; raises ValueError when it has the
        wrong size or is not finite."""
        v = super().check_value(value)
        v[:9] = orthonormalize(v[:9].reshape(3, 3)).reshape(9)
        return v

    def retract(self, value, delta):
        """``C ← C + δu e1 + δv e2`` and ``R ← R Exp((δtilt_u, δtilt_v, 0))`` (tilts in radians, in the line's
        frame)."""
        R = value[:9].reshape(3, 3)
        C = value[9:12] + R[:, 0] * delta[0] + R[:, 1] * delta[1]
        Rn = R @ exp_so3(np.array([delta[2], delta[3], 0.0]))
        return np.concatenate([Rn.reshape(9), C])

    def retract_sym(self, value, delta):
        """casadi version of :meth:`retract`, exact to first order at delta = 0."""
        R = mat3(value)
        C = value[9:12] + R[:, 0] * delta[0] + R[:, 1] * delta[1]
        Rn = R @ (ca.SX.eye(3) + skew_sym(ca.vertcat(delta[2], delta[3], 0)))
        return ca.vertcat(flat3(Rn), C)

    def chart(self, value):
        """The world axis (0, 1, 2) along which the direction has its largest component."""
        return int(np.argmax(np.abs(np.asarray(value)[[2, 5, 8]])))

    def present_names_for(self, chart=None):
        """(names, units): ``Cx Cy Cz dx dy dz`` without a chart; with chart k the crossing of the plane p_k = 0
        and the slopes, e.g. ``x at z=0``, ``dx/dz``."""
        if chart is None:
            return self.present_names, self.present_units
        k = "xyz"[chart]
        a, b = ["xyz"[i] for i in range(3) if i != chart]
        return (f"{a} at {k}=0", f"{b} at {k}=0", f"d{a}/d{k}", f"d{b}/d{k}"), ("mm", "mm", "", "")

    def present_sym(self, value, chart=None):
        """casadi vector of the presented quantities of :meth:`present_names_for` (mm and slopes)."""
        R = mat3(value)
        C, d = value[9:12], R[:, 2]
        if chart is None:
            return ca.vertcat(C[0], C[1], C[2], d[0], d[1], d[2])
        # the classic four-parameter line: where it crosses the plane {p_k = 0}, and its slopes
        a, b = [i for i in range(3) if i != chart]
        s = -C[chart] / d[chart]
        return ca.vertcat(C[a] + s * d[a], C[b] + s * d[b], d[a] / d[chart], d[b] / d[chart])

    def point_sym(self, value):
        """The line's reference point C (for distance priors)."""
        return value[9:12]


@dataclass(frozen=True, eq=False)
class CircleVar(Var):
    """A 3D circle: centre, unit normal and radius, six degrees of freedom.

    Ambient: (R_world_circle row-major, centre, radius); the normal is the frame's third column,
    the first two columns span the circle's plane. Tangent: centre (world), tilts of the normal about
    the in-plane axes u and v, radius. The spin about the normal is not a parameter: it only shifts
    every point's own angle t.
    """

    kind = "circle"
    ambient_dim = 13
    tangent_names = ("X", "Y", "Z", "tilt_u", "tilt_v", "radius")
    tangent_units = ("mm", "mm", "mm", "rad", "rad", "mm")
    additive = (9, 10, 11, None, None, 12)
    present_names = ("X", "Y", "Z", "nx", "ny", "nz", "radius")
    present_units = ("mm", "mm", "mm", "", "", "", "mm")
    # the normal is presented by its two components across its dominant world axis (a minimal chart)

    def describe(self, i):
        """A phrase naming tangent component ``i``: a coordinate of the centre, a tilt of the normal or the
        radius."""
        if i < 3:
            return f"the centre {self.tangent_names[i]} of {self.label}"
        if i < 5:
            return f"the normal of {self.label} (tilt about its {'uv'[i - 3]} axis)"
        return f"the radius of {self.label}"

    @staticmethod
    def value_from(center, normal, radius) -> np.ndarray:
        """Ambient value from a centre, a normal (any length) and a radius."""
        return np.concatenate([frame_from_axis(normal).reshape(9), np.asarray(center, float).reshape(3), [float(radius)]])

    @staticmethod
    def split(value):
        """(centre, unit normal, radius, R_world_circle) of an ambient value (numpy)."""
        value = np.asarray(value, float)
        R = value[:9].reshape(3, 3)
        return value[9:12], R[:, 2], value[12], R

    def check_value(self, value):
        """A float copy of ``value`` (13,) with the frame re-orthonormalised; raises ValueError when it has the
        wrong size, is not finite or the radius is not positive."""
        v = super().check_value(value)
        v[:9] = orthonormalize(v[:9].reshape(3, 3)).reshape(9)
        if v[12] <= 0:
            raise ValueError(f"{self.label}: radius must be positive")
        return v

    def retract(self, value, delta):
        """centre and radius added, ``R ← R Exp((δtilt_u, δtilt_v, 0))`` (radians, in the circle's frame)."""
        R = value[:9].reshape(3, 3)
        Rn = R @ exp_so3(np.array([delta[3], delta[4], 0.0]))
        return np.concatenate([Rn.reshape(9), value[9:12] + delta[:3], [value[12] + delta[5]]])

    def retract_sym(self, value, delta):
        """casadi version of :meth:`retract`, exact to first order at delta = 0."""
        R = mat3(value)
        Rn = R @ (ca.SX.eye(3) + skew_sym(ca.vertcat(delta[3], delta[4], 0)))
        return ca.vertcat(flat3(Rn), value[9:12] + delta[0:3], value[12] + delta[5])

    def chart(self, value):
        """The world axis (0, 1, 2) along which the normal has its largest component."""
        return int(np.argmax(np.abs(np.asarray(value)[[2, 5, 8]])))

    def present_names_for(self, chart=None):
        """(names, units): centre, normal (all three components without a chart, the two across axis k with
        chart k) and radius."""
        if chart is None:
            return self.present_names, self.present_units
        a, b = [i for i in range(3) if i != chart]
        return ("X", "Y", "Z", "n" + "xyz"[a], "n" + "xyz"[b], "radius"), ("mm", "mm", "mm", "", "", "mm")

    def present_sym(self, value, chart=None):
        """casadi vector of the presented quantities of :meth:`present_names_for`; in a chart the normal is
        signed so that its component along k is positive."""
        R = mat3(value)
        if chart is None:
            return ca.vertcat(value[9], value[10], value[11], R[0, 2], R[1, 2], R[2, 2], value[12])
        a, b = [i for i in range(3) if i != chart]
        # sign-normalised so that the dominant component is positive (a normal and its opposite are one plane)
        sgn = ca.sign(R[chart, 2])
        return ca.vertcat(value[9], value[10], value[11], sgn * R[a, 2], sgn * R[b, 2], value[12])

    def point_sym(self, value):
        """The circle's centre (for distance priors)."""
        return value[9:12]


class Values(dict):
    """Values of variables: a mapping Var -> ambient numpy vector.

    ``Values`` never changes the model; solving returns a new ``Values``.
    """

    def set(self, var: Var, value) -> "Values":
        """Validate and store a value; returns self for chaining."""
        self[var] = var.check_value(value)
        return self

    def copy(self) -> "Values":
        """A new Values holding copies of the arrays (the Var keys are shared)."""
        return Values({k: v.copy() for k, v in self.items()})
