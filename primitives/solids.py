"""The solids as :class:`lp.variables.Var` subclasses: pose + shape, minimal tangents, surfaces,
their own B-rep edges and their outlines (docs/primitives.md).

Ambient value of every solid: ``R_world_prim`` row-major (9; omitted for the sphere), then
``t_world_prim`` (3), then the shape parameters. ``p_world = R_world_prim p_prim + t_world_prim``.

Tangent spaces (minimal, no parameter for a symmetry):

| solid     | tangent                                                          |
| --------- | ---------------------------------------------------------------- |
| box       | X0 Y0 Z0, rot_x rot_y rot_z, length width height                 |
| cylinder  | X0 Y0 Z0, tilt_x tilt_y, radius height                           |
| frustum   | X0 Y0 Z0, tilt_x tilt_y, down radius, up radius, height          |
| sphere    | X0 Y0 Z0, radius                                                 |
| ellipsoid | X0 Y0 Z0, rot_x rot_y rot_z, A B C                               |
| spheroid  | X0 Y0 Z0, tilt_x tilt_y, A C                                     |
| plane     | tilt_u tilt_v, offset (along the normal)                         |

Rotations are updated as ``R_world_prim ← R_world_prim · Exp(δθ)`` with δθ in the primitive frame
(rot_*: all three components; tilt_*: the x and y components only, the spin about the symmetry axis
z being no parameter); translations are added in the world frame.

Presentation (reports, priors): X0, Y0, Z0 and, for solids with a full rotation, seed 002's angles
φ, ω, κ in degrees of ``R_world_prim = R_y(−φ) R_x(ω) R_z(κ)`` (Table 11; the same matrix as a
camera's ``R_world_photo``, docs/conventions.md); for axis-symmetric solids the axis in a minimal
chart (its two components across its dominant world axis, like :class:`lp.variables.CircleVar`),
then the shape parameters under the seed's names.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from lp.rotations import exp_so3
from lp.variables import Var, flat3, frame_from_axis, mat3, orthonormalize, skew_sym

from lp.primitives.solidbase import Solid, angles_from_rotation, chart_axes, rotation_from_angles  # noqa: F401 (re-exported)
from lp.primitives.surfaces import Surface, col, vadd, vcomb, vec, vscale

__all__ = [
    "BoxVar", "CylinderVar", "FrustumVar", "SphereVar", "EllipsoidVar", "SpheroidVar", "PlaneVar",
]


def _axis_value(center, axis, R_world_prim=None):
    """R_world_prim (row-major) of an axis-symmetric solid from its axis (or a given full frame)."""
    if R_world_prim is None:
        R = frame_from_axis(axis)
    else:
        R = np.asarray(R_world_prim, float)
        if axis is not None and np.asarray(axis, float) @ R[:, 2] <= 0.999999 * np.linalg.norm(axis):
            raise ValueError("axis and R_world_prim disagree")
    return np.concatenate([R.reshape(9), np.asarray(center, float).reshape(3)])


def _plane(point, normal, u, v):
    return {"point": point, "normal": normal, "u": u, "v": v}


# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BoxVar(Solid):
    """A box: x ∈ [−L/2, L/2], y ∈ [−W/2, W/2], z ∈ [0, H] in its frame; 9 parameters."""

    kind = "box"
    rotation = "full"
    shape_names = ("length", "width", "height")
    surface_spec = (("plane", "+x"), ("plane", "-x"), ("plane", "+y"), ("plane", "-y"),
                    ("plane", "top"), ("plane", "bottom"))
    #: per face: (prim axis of the normal, sign, in-plane u axis, v axis) with u × v = normal
    _FACES: ClassVar[tuple] = ((0, 1, 1, 2), (0, -1, 2, 1), (1, 1, 2, 0), (1, -1, 0, 2), (2, 1, 0, 1), (2, -1, 1, 0))

    @staticmethod
    def value_from(R_world_prim, t_world_prim, length, width, height) -> np.ndarray:
        """Ambient value from the pose (R_world_prim, t_world_prim = centre of the bottom face) and L, W, H."""
        return np.concatenate([np.asarray(R_world_prim, float).reshape(9), np.asarray(t_world_prim, float).reshape(3),
                               [float(length), float(width), float(height)]])

    @staticmethod
    def value_from_angles(t_world_prim, phi_deg, omega_deg, kappa_deg, length, width, height) -> np.ndarray:
        """Ambient value from X0, Y0, Z0 and seed 002's φ, ω, κ (degrees), as in Table 11."""
        return BoxVar.value_from(rotation_from_angles(phi_deg, omega_deg, kappa_deg), t_world_prim, length, width, height)

    def surface_params(self, index, value):
        """``point, normal, u, v`` of face ``index`` (``surface_spec`` order: +x, −x, +y, −y, top, bottom),
        normal outwards."""
        cols, t = self._frame(value)
        L, W, H = (self._shape(value, n) for n in self.shape_names)
        ax, sg, iu, iv = self._FACES[index]
        if ax == 2:
            centre = (0.0, 0.0, H if sg > 0 else 0.0)
        else:
            centre = [0.0, 0.0, 0.5 * H]
            centre[ax] = sg * 0.5 * (L, W)[ax]
        p0 = vadd(t, vcomb((centre[0], cols[0]), (centre[1], cols[1]), (centre[2], cols[2])))
        return _plane(p0, vscale(sg, cols[ax]), cols[iu], cols[iv])

    def corners(self, value) -> np.ndarray:
        """The 8 corners (8, 3) in the world, index bits (x, y, z) = (i & 1, i & 2, i & 4)."""
        R, t, s = self.split(value)
        out = []
        for i in range(8):
            x = np.array([(1 if i & 1 else -1) * s["length"] / 2, (1 if i & 2 else -1) * s["width"] / 2,
                          s["height"] if i & 4 else 0.0])
            out.append(t + R @ x)
        return np.array(out)

    def edges(self):
        """The 12 edges, each the :class:`~lp.primitives.curves.PlanePlaneLine` of its two faces, directed
        along +x, +y or +z of the box frame and bounded by the two faces across it; t is the arc length
        from the edge's midpoint."""
        from lp.primitives.curves import PlanePlaneLine

        S = self.surfaces()
        out = []
        for axis in range(3):
            others = [i for i in range(3) if i != axis]
            across = [k for k, f in enumerate(self._FACES) if f[0] == axis]
            faces_a = [k for k, f in enumerate(self._FACES) if f[0] == others[0]]
            faces_b = [k for k, f in enumerate(self._FACES) if f[0] == others[1]]
            for ka in faces_a:
                for kb in faces_b:
                    na = np.eye(3)[self._FACES[ka][0]] * self._FACES[ka][1]
                    nb = np.eye(3)[self._FACES[kb][0]] * self._FACES[kb][1]
                    first, second = (ka, kb) if np.cross(na, nb)[axis] > 0 else (kb, ka)
                    lim = sorted(across, key=lambda k: self._FACES[k][1])
                    out.append(PlanePlaneLine(S[first], S[second], limits=(S[lim[0]], S[lim[1]]),
                                              name=f"{self.name}:{S[first].name}/{S[second].name}"))
        return out


class _SidedSolid:
    """Edges and outlines shared by the cylinder and the frustum: surfaces (side, top, bottom);
    ``_side_curves()`` names the rim-curve and outline classes of the side surface."""

    def edges(self):
        """The two rims: bottom ∩ side and top ∩ side."""
        rim, _ = self._side_curves()
        side, top, bottom = self.surfaces()
        return [rim(bottom, side, name=f"{self.name}:bottom rim"), rim(top, side, name=f"{self.name}:top rim")]

    def outlines(self):
        """The two contour generators of the side, bounded by the bottom and top planes."""
        _, outline = self._side_curves()
        side, top, bottom = self.surfaces()
        return [outline(side, s, limits=(bottom, top), name=f"{self.name}:outline{'+' if s > 0 else '-'}")
                for s in (1, -1)]


@dataclass(frozen=True, eq=False)
class CylinderVar(_SidedSolid, Solid):
    """A circular cylinder: axis +z of its frame, base circle at z = 0, top at z = H; 7 parameters."""

    kind = "cylinder"
    rotation = "axis"
    shape_names = ("radius", "height")
    surface_spec = (("cylinder", "side"), ("plane", "top"), ("plane", "bottom"))

    @staticmethod
    def value_from(base_center, axis, radius, height, R_world_prim=None) -> np.ndarray:
        """Ambient value from the centre of the base, the axis (base → top, any length), R and H."""
        return np.concatenate([_axis_value(base_center, axis, R_world_prim), [float(radius), float(height)]])

    def surface_params(self, index, value):
        """The side (0: ``point, axis, radius, u, v``), the top (1) or the bottom (2) plane, normals outwards."""
        (u, v, a), c = self._frame(value)
        R, H = self._shape(value, "radius"), self._shape(value, "height")
        if index == 0:
            return {"point": c, "axis": a, "radius": R, "u": u, "v": v}
        if index == 1:
            return _plane(vadd(c, vscale(H, a)), a, u, v)
        return _plane(c, vscale(-1.0, a), v, u)

    def _side_curves(self):
        from lp.primitives.curves import PlaneCylinderCurve
        from lp.primitives.outlines import CylinderOutline

        return PlaneCylinderCurve, CylinderOutline


@dataclass(frozen=True, eq=False)
class FrustumVar(_SidedSolid, Solid):
    """A frustum of a cone: axis +z, down radius R1 at z = 0, up radius R2 at z = H; 8 parameters."""

    kind = "frustum"
    rotation = "axis"
    shape_names = ("down radius", "up radius", "height")
    surface_spec = (("cone", "side"), ("plane", "top"), ("plane", "bottom"))

    @staticmethod
    def value_from(base_center, axis, down_radius, up_radius, height, R_world_prim=None) -> np.ndarray:
        """Ambient value from the centre of the base, the axis (base → top), R1 (base), R2 (top) and H."""
        return np.concatenate([_axis_value(base_center, axis, R_world_prim),
                               [float(down_radius), float(up_radius), float(height)]])

    def surface_params(self, index, value):
        """The side (0: cone ``point, axis, r0, slope, u, v``), the top (1) or the bottom (2) plane, normals
        outwards."""
        (u, v, a), c = self._frame(value)
        R1, R2, H = (self._shape(value, n) for n in self.shape_names)
        if index == 0:
            return {"point": c, "axis": a, "r0": R1, "slope": (R2 - R1) / H, "u": u, "v": v}
        if index == 1:
            return _plane(vadd(c, vscale(H, a)), a, u, v)
        return _plane(c, vscale(-1.0, a), v, u)

    def _side_curves(self):
        from lp.primitives.curves import PlaneConeCurve
        from lp.primitives.outlines import ConeOutline

        return PlaneConeCurve, ConeOutline


@dataclass(frozen=True, eq=False)
class SphereVar(Solid):
    """A sphere: centre and radius, 4 parameters (no rotation at all)."""

    kind = "sphere"
    rotation = "none"
    shape_names = ("radius",)
    surface_spec = (("sphere", "sphere"),)

    @staticmethod
    def value_from(center, radius) -> np.ndarray:
        """Ambient value (4,) from the centre (world) and the radius."""
        return np.concatenate([np.asarray(center, float).reshape(3), [float(radius)]])

    def surface_params(self, index, value):
        """``center, radius`` of the sphere."""
        return {"center": vec(value, 0), "radius": value[3]}

    def outlines(self):
        """[its :class:`lp.primitives.outlines.SphereOutline`]."""
        from lp.primitives.outlines import SphereOutline

        return [SphereOutline(self.surfaces()[0], name=f"{self.name}:outline")]


@dataclass(frozen=True, eq=False)
class EllipsoidVar(Solid):
    """A tri-axial ellipsoid: semi-axes A (x), B (y), C (z) of its frame, full rotation; 9 parameters.

    With two equal semi-axes the spin about the third is not determined (use :class:`SpheroidVar`).
    """

    kind = "ellipsoid"
    rotation = "full"
    shape_names = ("A", "B", "C")
    surface_spec = (("ellipsoid", "ellipsoid"),)

    @staticmethod
    def value_from(R_world_prim, center, A, B, C) -> np.ndarray:
        """Ambient value (15,) from the rotation R_world_prim (3 x 3), the centre and the semi-axes A, B, C."""
        return np.concatenate([np.asarray(R_world_prim, float).reshape(9), np.asarray(center, float).reshape(3),
                               [float(A), float(B), float(C)]])

    @staticmethod
    def value_from_angles(center, phi_deg, omega_deg, kappa_deg, A, B, C) -> np.ndarray:
        """Ambient value from the centre, seed 002's φ, ω, κ (degrees, as in Table 11) and A, B, C."""
        return EllipsoidVar.value_from(rotation_from_angles(phi_deg, omega_deg, kappa_deg), center, A, B, C)

    def surface_params(self, index, value):
        """``center, R`` (frame columns), ``semi`` (A, B, C)."""
        cols, c = self._frame(value)
        return {"center": c, "R": cols, "semi": tuple(self._shape(value, n) for n in "ABC")}

    def outlines(self):
        """[its :class:`lp.primitives.outlines.EllipsoidOutline`]."""
        from lp.primitives.outlines import EllipsoidOutline

        return [EllipsoidOutline(self.surfaces()[0], name=f"{self.name}:outline")]


@dataclass(frozen=True, eq=False)
class SpheroidVar(Solid):
    """An ellipsoid of revolution: A = B (equatorial) and C (along the axis +z); 7 parameters."""

    kind = "spheroid"
    rotation = "axis"
    shape_names = ("A", "C")
    surface_spec = (("ellipsoid", "spheroid"),)
    symmetric_axis_sign = True

    @staticmethod
    def value_from(center, axis, A, C, R_world_prim=None) -> np.ndarray:
        """Ambient value from the centre, the axis (any length; or the full frame ``R_world_prim``),
        the equatorial semi-axis A and the polar one C."""
        return np.concatenate([_axis_value(center, axis, R_world_prim), [float(A), float(C)]])

    def surface_params(self, index, value):
        """``center, R`` (frame columns), ``semi`` (A, A, C)."""
        cols, c = self._frame(value)
        A, C = self._shape(value, "A"), self._shape(value, "C")
        return {"center": c, "R": cols, "semi": (A, A, C)}

    def outlines(self):
        """[its :class:`lp.primitives.outlines.EllipsoidOutline`]."""
        from lp.primitives.outlines import EllipsoidOutline

        return [EllipsoidOutline(self.surfaces()[0], name=f"{self.name}:outline")]


# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PlaneVar(Var):
    """A free plane (a half-space boundary): 3 parameters.

    Ambient: (R_world_plane row-major, a point p0 of the plane); the normal is the frame's third
    column. Tangent: tilts of the normal about the frame's u and v axes (about p0) and the shift of
    the plane along its normal. Presented in the explicit form of its dominant normal axis k,
    ``p_k = A' p_a + B' p_b + D'`` (seed 002's A', B', D'), e.g. "dz/dx", "dz/dy", "z at x=y=0".
    """

    kind = "plane"
    ambient_dim = 12
    tangent_names = ("tilt_u", "tilt_v", "offset")
    tangent_units = ("rad", "rad", "mm")
    additive = (None, None, None)
    present_names = ("nx", "ny", "nz", "distance")
    present_units = ("", "", "", "mm")
    surface_spec = (("plane", "plane"),)

    def describe(self, i):
        """A phrase naming tangent component ``i``: a tilt of the normal (0, 1) or the shift along it (2)."""
        if i < 2:
            return f"the orientation of {self.label} (tilt about its {'uv'[i]} axis)"
        return f"the position of {self.label} along its normal"

    @staticmethod
    def value_from(point, normal) -> np.ndarray:
        """Ambient value (12,) from a point of the plane and its normal (any length; the frame's u, v
        from :func:`lp.variables.frame_from_axis`)."""
        return np.concatenate([frame_from_axis(normal).reshape(9), np.asarray(point, float).reshape(3)])

    def check_value(self, value):
        """A float copy of ``value`` (12,) with the frame re-orthonormalised; raises ValueError when it has the
        wrong size or is not finite."""
        v = super().check_value(value)
        v[:9] = orthonormalize(v[:9].reshape(3, 3)).reshape(9)
        return v

    def retract(self, value, delta):
        """``R ← R Exp((δtilt_u, δtilt_v, 0))`` (radians) and ``p0 ← p0 + δoffset n``."""
        value = np.asarray(value, float)
        R = value[:9].reshape(3, 3)
        p = value[9:12] + delta[2] * R[:, 2]
        return np.concatenate([(R @ exp_so3(np.array([delta[0], delta[1], 0.0]))).reshape(9), p])

    def retract_sym(self, value, delta):
        """casadi version of :meth:`retract`, exact to first order at delta = 0."""
        R = mat3(value)
        Rn = R @ (ca.SX.eye(3) + skew_sym(ca.vertcat(delta[0], delta[1], 0)))
        return ca.vertcat(flat3(Rn), value[9:12] + delta[2] * R[:, 2])

    def chart(self, value):
        """The world axis (0, 1, 2) along which the normal has its largest component."""
        return int(np.argmax(np.abs(np.asarray(value)[[2, 5, 8]])))

    def present_names_for(self, chart=None):
        """(names, units): ``nx ny nz distance`` without a chart; in chart k ``dk/da``, ``dk/db``, ``k at
        a=b=0``."""
        if chart is None:
            return self.present_names, self.present_units
        k = "xyz"[chart]
        a, b = ("xyz"[i] for i in chart_axes(chart))
        return (f"d{k}/d{a}", f"d{k}/d{b}", f"{k} at {a}={b}=0"), ("", "", "mm")

    def present_sym(self, value, chart=None):
        """casadi vector of the presented quantities of :meth:`present_names_for`."""
        R = mat3(value)
        n = R[:, 2]
        d = ca.dot(n, value[9:12])
        if chart is None:
            return ca.vertcat(n[0], n[1], n[2], d)
        a, b = chart_axes(chart)
        return ca.vertcat(-n[a] / n[chart], -n[b] / n[chart], d / n[chart])

    def surfaces(self):
        """The one surface, "plane"."""
        return [Surface(self, 0, "plane", "plane")]

    def surface(self, name="plane"):
        """The plane's one surface (whatever ``name``)."""
        return self.surfaces()[0]

    def surface_params(self, index, value):
        """``point, normal, u, v`` of the plane (as :meth:`lp.primitives.solidbase.Solid.surface_params`)."""
        return _plane(vec(value, 9), col(value, 2), col(value, 0), col(value, 1))

    @staticmethod
    def split(value):
        """(point, unit normal) (numpy)."""
        value = np.asarray(value, float)
        return value[9:12], value[:9].reshape(3, 3)[:, 2]
