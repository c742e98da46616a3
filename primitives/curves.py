"""Parametric curves built from one or two surfaces (B-rep edges of CSG parts) and the standalone
curve variables of seed 002's experiments (docs/primitives.md, "Curves").

Every curve is an :class:`lp.curves.Curve`: its variables are the owners of its surfaces (one or
two, in order of first appearance), ``point_sym(values, t)`` is written once with the backend shim
of :mod:`lp.primitives.surfaces` (so :meth:`SurfaceCurve.points_np` evaluates the very same formula in
numpy), ``init_t`` is a closed form for each pixel ray, and ``t_range(values)`` gives the parameter
interval of the curve (for sampling and drawing).

| curve                   | surfaces            | t                                                        |
| ----------------------- | ------------------- | -------------------------------------------------------- |
| PlanePlaneLine          | plane, plane        | arc length from the line point nearest the faces' points |
| PlaneCylinderCurve      | plane, cylinder     | angle about the cylinder axis from its frame's u (eq. 31) |
| PlaneConeCurve          | plane, cone         | angle about the cone axis from its frame's u              |
| PlaneSphereCircle       | plane, sphere       | angle in the plane from the plane's u                     |
| SphereSphereCircle      | sphere, sphere      | angle about the centre line from a fixed reference        |
| CylinderCylinderCurve   | cylinder, cylinder  | angle about the SMALLER cylinder's axis; branch ±1        |
| EllipseCurve            | (an EllipseVar)     | eccentric anomaly: c + a cos t u + b sin t v              |
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from lp.curves import Curve
from lp.rotations import exp_so3
from lp.variables import Var, flat3, mat3, orthonormalize, skew_sym

from lp.primitives.solidbase import Solid, chart_axes
from lp.primitives.surfaces import (REF_DIRECTION, Surface, ops, col, frame_around, pack, tup, vadd, vcomb, vcross, vdot,
                       vec, vperp, vscale, vsub, vunit)

__all__ = [
    "SurfaceCurve", "PlanePlaneLine", "PlaneCylinderCurve", "PlaneConeCurve", "PlaneSphereCircle",
    "SphereSphereCircle", "CylinderCylinderCurve", "EllipseVar", "EllipseCurve", "PlaneCylinderVar",
    "CylinderCylinderVar", "PlaneCylinderAxialCurve", "PlaneEllipsoidCurve", "ray_plane", "ray_line_t", "angle_in_frame", "limits_range",
]

TWO_PI = 2.0 * np.pi


# ---------------------------------------------------------------------------------------------
# numeric helpers for the closed-form starting values


def ray_plane(origin, dirs, p0, n, fallback):
    """Points where the rays origin + s·dir meet the plane (p0, n); rays (nearly) parallel to it, or
    meeting it behind the origin, give their point closest to ``fallback`` instead. (N, 3)."""
    origin, dirs = np.asarray(origin, float), np.asarray(dirs, float)
    dn = dirs @ n
    ok = np.abs(dn) > 1e-9
    s_plane = ((p0 - origin) @ n) / np.where(ok, dn, 1.0)
    s_close = dirs @ (np.asarray(fallback, float) - origin)
    s = np.where(ok & (s_plane > 0), s_plane, s_close)
    return origin + s[:, None] * dirs


def ray_line_t(origin, dirs, base, g):
    """Parameter h of the point base + h·g (g any length) closest to each ray origin + s·dir (unit dirs)."""
    w0 = np.asarray(origin, float) - base
    gg = g @ g
    gr = dirs @ g
    gw = w0 @ g
    rw = dirs @ w0
    den = gg - gr * gr
    ok = np.abs(den) > 1e-12 * gg
    return np.where(ok, (gw - gr * rw) / np.where(ok, den, 1.0), gw / gg)


def angle_in_frame(X, center, u, v):
    """atan2((X − c)·v, (X − c)·u) per row."""
    d = X - center
    return np.arctan2(d @ v, d @ u)


def _unique(seq):
    out = []
    for x in seq:
        if not any(x is y for y in out):
            out.append(x)
    return out


# ---------------------------------------------------------------------------------------------


class SurfaceCurve(Curve):
    """A curve defined by surfaces of one or two owner variables.

    Subclasses implement ``_point(values, t, center)`` on 3-tuples (backend-agnostic),
    ``init_t`` and, when the parameter interval is not (0, 2π), ``t_range``.
    """

    kinds: tuple = ()

    def __init__(self, surfaces, name=None):
        surfaces = tuple(surfaces)
        if len(surfaces) != len(self.kinds):
            raise TypeError(f"{type(self).__name__} needs {len(self.kinds)} surfaces")
        for s, k in zip(surfaces, self.kinds):
            if not isinstance(s, Surface):
                raise TypeError(f"{type(self).__name__}: {s!r} is not a Surface")
            if s.kind not in (k if isinstance(k, tuple) else (k,)):
                raise TypeError(f"{type(self).__name__}: {s.label} is a {s.kind}, expected {k}")
        self.surfaces = surfaces
        owners = _unique([s.owner for s in surfaces])
        self.vars = tuple(owners)
        self._pos = tuple(next(i for i, o in enumerate(owners) if o is s.owner) for s in surfaces)
        self.name = name or " ∩ ".join(s.label for s in surfaces)

    # -- the one definition -----------------------------------------------------------------
    def _sp(self, values, i):
        """Parameters (3-tuples) of surface i from the variables' values (any backend)."""
        return self.surfaces[i].tparams(values[self._pos[i]])

    def _np(self, values, i):
        """Parameters (numpy) of surface i."""
        return self.surfaces[i].params(values[self._pos[i]])

    def _point(self, values, t, center=None):
        raise NotImplementedError

    def point_sym(self, values, t, center=None):
        """The point at ``t`` (casadi 3-vector) of the curve's own formula, from the surfaces' variables'
        ambient values (``center``: the camera's projection centre, for outlines)."""
        return pack(self._point(list(values), t, None if center is None else tup(center)))

    def points_np(self, values, t, center=None) -> np.ndarray:
        """Points (N, 3) at parameters t from the same definition as :meth:`point_sym`, in numpy."""
        t = np.asarray(t, float).reshape(-1)
        vals = [np.asarray(v, float) for v in values]
        c = None if center is None else tup(np.asarray(center, float))
        return np.broadcast_to(pack(self._point(vals, t, c)), (t.size, 3)).copy()

    def cache_key(self):
        """(surface indices and kinds, variable positions) plus the subclass's extra key: what changes the
        symbolic form."""
        return (tuple((s.index, s.kind) for s in self.surfaces), self._pos) + self._extra_key()

    def _extra_key(self):
        return ()

    def t_range(self, values, center=None) -> tuple:
        """Parameter interval of the whole curve (closed curves: (0, 2π))."""
        return (0.0, TWO_PI)


def limits_range(limits, values_of, base, g):
    """t-interval of a line base + t·g between two bounding planes (numpy)."""
    ts = []
    for s in limits:
        P = values_of(s)
        ts.append(float((P["point"] - base) @ P["normal"] / (g @ P["normal"])))
    return (min(ts), max(ts))


# ---------------------------------------------------------------------------------------------


class PlanePlaneLine(SurfaceCurve):
    """The line where two planes meet: P(t) = X0 + t·d.

    ``d = n1 × n2 / |n1 × n2|`` (so the order of the planes fixes its sense) and ``X0`` is the point
    of the line nearest to the midpoint of the two planes' points p1, p2 (for box faces, whose points
    are the face centres, that is the edge's midpoint). t is the arc length from X0.
    ``limits``: two planes bounding the edge, for :meth:`t_range`.
    """

    kinds = ("plane", "plane")

    def __init__(self, plane1: Surface, plane2: Surface, limits=None, name=None):
        super().__init__((plane1, plane2), name)
        self.limits = tuple(limits) if limits is not None else None

    def _line(self, values):
        P1, P2 = self._sp(values, 0), self._sp(values, 1)
        n1, n2, p1, p2 = P1["normal"], P2["normal"], P1["point"], P2["point"]
        o = vscale(0.5, vadd(p1, p2))
        c = vdot(n1, n2)
        b1, b2 = vdot(n1, vsub(p1, o)), vdot(n2, vsub(p2, o))
        den = 1.0 - c * c
        x0 = vcomb((1.0, o), ((b1 - c * b2) / den, n1), ((b2 - c * b1) / den, n2))
        return x0, vunit(vcross(n1, n2))

    def _point(self, values, t, center=None):
        x0, d = self._line(values)
        return vadd(x0, vscale(t, d))

    def line(self, values):
        """(X0, unit d) (numpy)."""
        x0, d = self._line([np.asarray(v, float) for v in values])
        return np.array(x0, float), np.array(d, float)

    def init_t(self, values, origin, directions):
        """Per ray, the t of the line's point closest to it."""
        x0, d = self.line(values)
        return ray_line_t(origin, directions, x0, d)

    def t_range(self, values, center=None):
        """The t interval between the two ``limits`` planes; raises ValueError when the line has none."""
        if self.limits is None:
            raise ValueError(f"line '{self.name}' is unbounded: give limits=(plane, plane)")
        x0, d = self.line(values)
        return limits_range(self.limits, lambda s: s.params(values[self.vars.index(s.owner)]), x0, d)


class PlaneCylinderCurve(SurfaceCurve):
    """Plane ∩ cylinder in seed 002's eq. 31 form, in the cylinder's frame (c; u, v, a):

        P(θ) = c + R cos θ u + R sin θ v + h(θ) a,   h(θ) = D' + A' R cos θ + B' R sin θ,

    with ``A' = −n·u / n·a``, ``B' = −n·v / n·a``, ``D' = n·(p0 − c) / n·a`` for the plane (p0, n):
    exactly the explicit plane z = A' x + B' y + D' of the cylinder frame. t = θ. A plane parallel to
    the axis (n·a = 0) has no such curve. Rims of a cylinder are the case A' = B' = 0.
    """

    kinds = ("plane", "cylinder")

    def __init__(self, plane: Surface, cylinder: Surface, name=None):
        super().__init__((plane, cylinder), name)

    def _point(self, values, t, center=None):
        P, C = self._sp(values, 0), self._sp(values, 1)
        n, p0 = P["normal"], P["point"]
        c, a, u, v, R = C["point"], C["axis"], C["u"], C["v"], C["radius"]
        na = vdot(n, a)
        ct, st = ops.cos(t), ops.sin(t)
        h = (vdot(n, vsub(p0, c)) - R * (ct * vdot(n, u) + st * vdot(n, v))) / na
        return vcomb((1.0, c), (R * ct, u), (R * st, v), (h, a))

    def coefficients(self, values):
        """(R, A', B', D') of eq. 31 in the cylinder's frame (numpy)."""
        P, C = self._np(values, 0), self._np(values, 1)
        na = P["normal"] @ C["axis"]
        return (C["radius"], -(P["normal"] @ C["u"]) / na, -(P["normal"] @ C["v"]) / na,
                P["normal"] @ (P["point"] - C["point"]) / na)

    def init_t(self, values, origin, directions):
        """Per ray, the angle (radians, in the cylinder's (u, v)) of its crossing of the plane."""
        P, C = self._np(values, 0), self._np(values, 1)
        X = ray_plane(origin, directions, P["point"], P["normal"], C["point"])
        return angle_in_frame(X, C["point"], C["u"], C["v"])


class PlaneConeCurve(SurfaceCurve):
    """Plane ∩ cone for a plane that cuts every generator (a circle or an ellipse), parametrised by
    the angle θ about the cone's axis: with g(θ) = cos θ n·u + sin θ n·v,

        h(θ) = (n·(p0 − c) − r0 g(θ)) / (n·a + k g(θ)),
        P(θ) = c + h a + (r0 + k h)(cos θ u + sin θ v).

    The denominator never vanishes when |n·a| > |k| · |n⊥| (every generator is cut): the closed
    conic. Rims of a frustum are the case n = ±a (h constant).
    """

    kinds = ("plane", "cone")

    def __init__(self, plane: Surface, cone: Surface, name=None):
        super().__init__((plane, cone), name)

    def _point(self, values, t, center=None):
        P, K = self._sp(values, 0), self._sp(values, 1)
        n, p0 = P["normal"], P["point"]
        c, a, u, v, r0, k = K["point"], K["axis"], K["u"], K["v"], K["r0"], K["slope"]
        ct, st = ops.cos(t), ops.sin(t)
        g = ct * vdot(n, u) + st * vdot(n, v)
        h = (vdot(n, vsub(p0, c)) - r0 * g) / (vdot(n, a) + k * g)
        r = r0 + k * h
        return vcomb((1.0, c), (h, a), (r * ct, u), (r * st, v))

    def init_t(self, values, origin, directions):
        """Per ray, the angle (radians, in the cone's (u, v)) of its crossing of the plane."""
        P, K = self._np(values, 0), self._np(values, 1)
        X = ray_plane(origin, directions, P["point"], P["normal"], K["point"])
        return angle_in_frame(X, K["point"], K["u"], K["v"])

    def t_range(self, values, center=None):
        """(0, 2π); raises ValueError when the plane does not cut every generator (the section is not closed)."""
        P, K = self._np(values, 0), self._np(values, 1)
        n, a = P["normal"], K["axis"]
        if abs(n @ a) <= abs(K["slope"]) * np.linalg.norm(n - (n @ a) * a):
            raise ValueError(f"{self.name}: the plane does not cut every generator (not a closed conic)")
        return (0.0, TWO_PI)


class _SurfaceCircle(SurfaceCurve):
    """A circle cut from two surfaces; subclasses give ``_circle(values) -> (centre, ρ, u, v, n)``.
    P(t) = centre + ρ (cos t u + sin t v); t starts from the ray's intersection with the circle's plane."""

    def _point(self, values, t, center=None):
        centre, rho, u, v, _ = self._circle(values)
        return vcomb((1.0, centre), (rho * ops.cos(t), u), (rho * ops.sin(t), v))

    def circle(self, values):
        """(centre, unit normal, radius) (numpy). Raises ValueError when the two surfaces do not meet in
        a circle at ``values`` (ρ² < 0: two spheres apart or one inside the other)."""
        vals = [np.asarray(x, float) for x in values]
        with np.errstate(invalid="ignore"):  # sqrt of a negative ρ²: NaN, named just below
            centre, rho, u, v, n = self._circle(vals)
        if not np.isfinite(rho):
            raise ValueError(f"the {' and the '.join(sf.label for sf in self.surfaces)} do not meet in a circle "
                             "at these values")
        return np.array(centre), np.array(n), float(rho)

    def init_t(self, values, origin, directions):
        centre, rho, u, v, n = (np.array(x, float) for x in self._circle([np.asarray(x, float) for x in values]))
        X = ray_plane(origin, directions, centre, n, centre)
        return angle_in_frame(X, centre, u, v)


class PlaneSphereCircle(_SurfaceCircle):
    """Plane ∩ sphere: the circle of centre c − δ n, δ = n·(c − p0), radius sqrt(R² − δ²), in the
    plane's own (u, v): P(t) = centre + ρ (cos t u + sin t v)."""

    kinds = ("plane", "sphere")

    def __init__(self, plane: Surface, sphere: Surface, name=None):
        super().__init__((plane, sphere), name)

    def _circle(self, values):
        P, S = self._sp(values, 0), self._sp(values, 1)
        n = P["normal"]
        delta = vdot(n, vsub(S["center"], P["point"]))
        centre = vsub(S["center"], vscale(delta, n))
        rho = ops.sqrt(S["radius"] * S["radius"] - delta * delta)
        return centre, rho, P["u"], P["v"], n




class SphereSphereCircle(_SurfaceCircle):
    """Sphere ∩ sphere: with m = (c2 − c1)/d, d = |c2 − c1|, the circle of centre c1 + λ d m,
    λ = (d² + R1² − R2²)/(2 d²), radius sqrt(R1² − λ² d²), normal m, and P(t) = centre + ρ(cos t u + sin t v)
    with u ∝ ref × m (``ref`` a fixed direction, default :data:`lp.primitives.surfaces.REF_DIRECTION`)."""

    kinds = ("sphere", "sphere")

    def __init__(self, sphere1: Surface, sphere2: Surface, ref=REF_DIRECTION, name=None):
        super().__init__((sphere1, sphere2), name)
        self.ref = tuple(float(x) for x in ref)

    def _extra_key(self):
        return (self.ref,)

    def _circle(self, values):
        S1, S2 = self._sp(values, 0), self._sp(values, 1)
        w = vsub(S2["center"], S1["center"])
        d2 = vdot(w, w)
        lam = (d2 + S1["radius"] ** 2 - S2["radius"] ** 2) / (2.0 * d2)
        centre = vadd(S1["center"], vscale(lam, w))
        rho = ops.sqrt(S1["radius"] ** 2 - lam * lam * d2)
        m = vscale(1.0 / ops.sqrt(d2), w)
        u, v = frame_around(m, self.ref)
        return centre, rho, u, v, m


    def init_t(self, values, origin, directions):
        """As the other circles' (the angle of the ray's crossing of the circle's plane); raises ValueError when
        the centre line is parallel to ``ref`` (no frame for t)."""
        n = self.circle(values)[1]
        if np.linalg.norm(np.cross(self.ref, n)) < 1e-3:
            raise ValueError(f"{self.name}: the centre line is parallel to the reference direction; pass another ref")
        return super().init_t(values, origin, directions)


class CylinderCylinderCurve(SurfaceCurve):
    """Cylinder ∩ cylinder in general position, parametrised by the angle φ about the SMALLER
    cylinder (the second surface; (c2; u2, v2, a2), radius r):

        P(φ) = c2 + r cos φ u2 + r sin φ v2 + s(φ) a2,

    where s solves |(w + s a2)⊥|² = R² (⊥: across the big cylinder's axis a1, w = P(φ)|_{s=0} − c1):
    ``A s² + 2 B s + C = 0`` with A = |a2⊥|², B = w⊥·a2⊥, C = |w⊥|² − R², and
    ``s = (−B + branch·sqrt(B² − A C)) / A``. ``branch`` (+1 / −1) picks the root: when the small
    cylinder passes right through the big one the two branches are the two separate loops (where it
    enters and where it leaves); when it only bites into it they are the two halves of one loop,
    which meet where B² = A C (:meth:`t_range` gives that interval). Parallel axes (A = 0) have no
    such curve.
    """

    kinds = ("cylinder", "cylinder")

    def __init__(self, big: Surface, small: Surface, branch: int = 1, name=None):
        if branch not in (1, -1):
            raise ValueError("branch must be +1 or -1")
        super().__init__((big, small), name)
        self.branch = branch
        if name is None:
            self.name += f" ({'+' if branch > 0 else '-'})"

    def _extra_key(self):
        return (self.branch,)

    def _quadratic(self, values, t):
        B1, S = self._sp(values, 0), self._sp(values, 1)
        a1, r = B1["axis"], S["radius"]
        base = vcomb((1.0, S["point"]), (r * ops.cos(t), S["u"]), (r * ops.sin(t), S["v"]))
        wp = vperp(vsub(base, B1["point"]), a1)
        ap = vperp(S["axis"], a1)
        A = vdot(ap, ap)
        B = vdot(wp, ap)
        C = vdot(wp, wp) - B1["radius"] * B1["radius"]
        return base, S["axis"], A, B, C

    def _point(self, values, t, center=None):
        base, a2, A, B, C = self._quadratic(values, t)
        s = (-B + self.branch * ops.sqrt(B * B - A * C)) / A
        return vadd(base, vscale(s, a2))

    def discriminant(self, values, t):
        """B² − A C at parameters t (numpy): the curve exists where it is ≥ 0."""
        _, _, A, B, C = self._quadratic([np.asarray(v, float) for v in values], np.asarray(t, float))
        return B * B - A * C

    def t_range(self, values, center=None):
        """(0, 2π) when the branch exists all round, else the arc where B² − A C ≥ 0, one sample (0.05°) in from
        each end; raises ValueError when the cylinders do not meet."""
        phi = np.linspace(0.0, TWO_PI, 7200, endpoint=False)
        ok = self.discriminant(values, phi) >= 0
        if ok.all():
            return (0.0, TWO_PI)
        if not ok.any():
            raise ValueError(f"{self.name}: the cylinders do not meet")
        # the arc where the discriminant is >= 0 (cyclic), shrunk by one sample at each end
        start = int(np.flatnonzero(ok & ~np.roll(ok, 1))[0])
        n = int(np.argmin(np.roll(ok, -start))) if not np.roll(ok, -start).all() else len(ok)
        step = phi[1]
        return (float(phi[start] + step), float(phi[start] + (n - 2) * step))

    def init_t(self, values, origin, directions):
        """Per ray, the φ of its crossing of the small cylinder: of the two crossings, the one whose point on
        this branch is nearer the ray."""
        S = self._np(values, 1)
        c2, a2, r = S["point"], S["axis"], S["radius"]
        q = np.asarray(origin, float) - c2
        qp = q - (q @ a2) * a2
        rp = directions - np.outer(directions @ a2, a2)
        A = np.einsum("ij,ij->i", rp, rp)
        B = rp @ qp
        C = qp @ qp - r * r
        disc = B * B - A * C
        root = np.sqrt(np.clip(disc, 0.0, None))
        best_t = np.zeros(len(directions))
        best_d = np.full(len(directions), np.inf)
        for sgn in (-1.0, 1.0):
            lam = (-B + sgn * root) / A
            X = origin + lam[:, None] * directions
            t = angle_in_frame(X, c2, S["u"], S["v"])
            with np.errstate(invalid="ignore"):  # no curve point at some φ (outside t_range)
                P = self.points_np(values, t)
            d = np.linalg.norm(P - X, axis=1)
            d = np.where(np.isfinite(d), d, np.inf)
            better = d < best_d
            best_t = np.where(better, t, best_t)
            best_d = np.where(better, d, best_d)
        return best_t


# ---------------------------------------------------------------------------------------------
# standalone curve variables


@dataclass(frozen=True, eq=False)
class EllipseVar(Var):
    """A 3D ellipse: centre, frame (u major axis, v minor axis, normal), semi-axes a ≥ b; 8 parameters.

    Ambient: (R_world_ellipse row-major, centre, a, b). Tangent: centre (world), tilts of the normal
    about u and v, the spin about the normal (a parameter here: it turns the major axis; it is not
    determined when a = b, and the rank check says so), a, b. Presented as the centre, the normal in
    a minimal chart, the major axis angle in the plane (degrees, modulo 180, from the plane's
    projection of the world axis after the dominant one) and a, b.
    """

    kind = "ellipse"
    ambient_dim = 14
    tangent_names = ("X", "Y", "Z", "tilt_u", "tilt_v", "spin", "a", "b")
    tangent_units = ("mm", "mm", "mm", "rad", "rad", "rad", "mm", "mm")
    additive = (9, 10, 11, None, None, None, 12, 13)
    present_names = ("X", "Y", "Z", "nx", "ny", "nz", "ux", "uy", "uz", "a", "b")
    present_units = ("mm",) * 3 + ("",) * 6 + ("mm", "mm")

    def describe(self, i):
        """A phrase naming tangent component ``i``: a centre coordinate, a tilt of the normal, the spin or a
        semi-axis."""
        if i < 3:
            return f"the centre {self.tangent_names[i]} of {self.label}"
        if i < 5:
            return f"the normal of {self.label} (tilt about its {'uv'[i - 3]} axis)"
        if i == 5:
            return f"the spin of {self.label} about its normal (the direction of its major axis)"
        return f"the semi-axis {self.tangent_names[i]} of {self.label}"

    @staticmethod
    def value_from(center, normal, major_axis, a, b) -> np.ndarray:
        """Ambient value from the centre, the normal, the direction of the a semi-axis, a and b
        (swapped, with the frame turned by 90°, when b > a)."""
        n = np.asarray(normal, float)
        n = n / np.linalg.norm(n)
        u = np.asarray(major_axis, float)
        u = u - (u @ n) * n
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        if b > a:
            a, b, u, v = b, a, v, -u
        return np.concatenate([np.column_stack([u, v, n]).reshape(9), np.asarray(center, float).reshape(3),
                               [float(a), float(b)]])

    @staticmethod
    def split(value):
        """(centre, R_world_ellipse (columns u, v, n), a, b) (numpy)."""
        value = np.asarray(value, float)
        return value[9:12], value[:9].reshape(3, 3), float(value[12]), float(value[13])

    def check_value(self, value):
        """A float copy of ``value`` (14,) with the frame re-orthonormalised; raises ValueError when it has the
        wrong size, is not finite or a semi-axis is not positive."""
        v = super().check_value(value)
        v[:9] = orthonormalize(v[:9].reshape(3, 3)).reshape(9)
        if v[12] <= 0 or v[13] <= 0:
            raise ValueError(f"{self.label}: semi-axes must be positive")
        return v

    def retract(self, value, delta):
        """centre and semi-axes added, ``R ← R Exp((δtilt_u, δtilt_v, δspin))`` (radians, ellipse frame)."""
        value = np.asarray(value, float)
        R = value[:9].reshape(3, 3) @ exp_so3(np.asarray(delta[3:6], float))
        return np.concatenate([R.reshape(9), value[9:12] + delta[:3], value[12:14] + delta[6:8]])

    def retract_sym(self, value, delta):
        """casadi version of :meth:`retract`, exact to first order at delta = 0."""
        Rn = mat3(value) @ (ca.SX.eye(3) + skew_sym(delta[3:6]))
        return ca.vertcat(flat3(Rn), value[9:12] + delta[0:3], value[12:14] + delta[6:8])

    def chart(self, value):
        """The world axis (0, 1, 2) along which the normal has its largest component."""
        return int(np.argmax(np.abs(np.asarray(value)[[2, 5, 8]])))

    def present_names_for(self, chart=None):
        """(names, units): all of ``present_names`` without a chart; in chart k the centre, the normal's two
        components across k, the major axis angle (degrees) and a, b."""
        if chart is None:
            return self.present_names, self.present_units
        a, b = chart_axes(chart)
        return (("X", "Y", "Z", "n" + "xyz"[a], "n" + "xyz"[b], "major axis angle", "a", "b"),
                ("mm",) * 3 + ("", "", "deg", "mm", "mm"))

    def present_sym(self, value, chart=None):
        """casadi vector of the presented quantities of :meth:`present_names_for`."""
        R = mat3(value)
        u, n = R[:, 0], R[:, 2]
        if chart is None:
            return ca.vertcat(value[9:12], n, u, value[12], value[13])
        i, j = chart_axes(chart)
        sgn = ca.sign(n[chart])
        nn = sgn * n
        ref = ca.DM(np.eye(3)[(chart + 1) % 3])
        xc = ref - ca.dot(ref, nn) * nn
        xc = xc / ca.norm_2(xc)
        yc = ca.cross(nn, xc)
        cx, cy = ca.dot(u, xc), ca.dot(u, yc)
        ang = 0.5 * ca.atan2(2 * cx * cy, cx * cx - cy * cy) * (180.0 / np.pi)
        return ca.vertcat(value[9:12], nn[i], nn[j], ang, value[12], value[13])

    def point_sym(self, value):
        """The ellipse's centre (for distance priors)."""
        return value[9:12]


class EllipseCurve(Curve):
    """The ellipse of an :class:`EllipseVar`: P(t) = c + a cos t u + b sin t v (t: eccentric anomaly)."""

    def __init__(self, ellipse: EllipseVar, name=None):
        if not isinstance(ellipse, EllipseVar):
            raise TypeError("EllipseCurve needs an EllipseVar")
        self.vars = (ellipse,)
        self.name = name or ellipse.name

    def _point(self, values, t, center=None):
        v = values[0]
        return vcomb((1.0, vec(v, 9)), (v[12] * ops.cos(t), col(v, 0)), (v[13] * ops.sin(t), col(v, 1)))

    def point_sym(self, values, t, center=None):
        """``c + a cos t u + b sin t v`` (casadi 3-vector, t the eccentric anomaly in radians); ``center`` is
        ignored."""
        return pack(self._point(values, t))

    def points_np(self, values, t, center=None):
        """Points (N, 3) at eccentric anomalies ``t`` (radians), in numpy; ``center`` is ignored."""
        t = np.asarray(t, float).reshape(-1)
        return np.broadcast_to(pack(self._point([np.asarray(values[0], float)], t)), (t.size, 3)).copy()

    def init_t(self, values, origin, directions):
        """Per ray, the eccentric anomaly (radians) of its crossing of the ellipse's plane."""
        c, R, a, b = EllipseVar.split(values[0])
        X = ray_plane(origin, directions, c, R[:, 2], c)
        d = X - c
        return np.arctan2((d @ R[:, 1]) / b, (d @ R[:, 0]) / a)

    def t_range(self, values, center=None):
        """(0, 2π): the ellipse is closed."""
        return (0.0, TWO_PI)


@dataclass(frozen=True, eq=False)
class PlaneCylinderVar(Var):
    """Seed 002's plane ∩ cylinder (eq. 31, Table 8) as one variable: the cylinder's axis, its radius
    R and the plane z = A' x + B' y + D' in the cylinder's frame; 8 parameters.

    Ambient: (R_world_cyl row-major, o a point of the axis, R, A', B', D'); the axis is the frame's
    third column. Tangent: shifts of o across the axis (along the frame's u, v), tilts of the axis
    about u, v, then R, A', B', D'. The shift along the axis and the spin about it are no parameters
    (D', and A', B', absorb them). Presented in the chart of the axis's dominant world axis k: the
    axis as a line (crossing of p_k = 0 and slopes, like :class:`lp.variables.LineVar`), then R, A',
    B', D' re-expressed in the *canonical* cylinder frame of that chart — origin at the crossing,
    z along ±axis (towards +k), x the projection of the world axis after k ((k+1) mod 3) — which is the
    world frame itself in the seed's set-up (axis = world z through the origin).
    """

    kind = "plane-cylinder intersection"
    ambient_dim = 16
    tangent_names = ("shift_u", "shift_v", "tilt_u", "tilt_v", "R", "A'", "B'", "D'")
    tangent_units = ("mm", "mm", "rad", "rad", "mm", "", "", "mm")
    additive = (None, None, None, None, 12, 13, 14, 15)
    present_names = ("ox", "oy", "oz", "ax", "ay", "az", "R", "A'", "B'", "D'")
    present_units = ("mm", "mm", "mm", "", "", "", "mm", "", "", "mm")

    def describe(self, i):
        """A phrase naming tangent component ``i``: a shift or a tilt of the cylinder axis, R, or a plane
        coefficient."""
        if i < 2:
            return f"the position of the cylinder axis of {self.label} across it ({'uv'[i]})"
        if i < 4:
            return f"the direction of the cylinder axis of {self.label} (tilt about {'uv'[i - 2]})"
        if i == 4:
            return f"the radius R of {self.label}"
        return f"the plane coefficient {self.tangent_names[i]} of {self.label}"

    @staticmethod
    def value_from(origin, axis, R, A, B, D, x_axis=None) -> np.ndarray:
        """Ambient value from a point ``origin`` of the axis, the axis direction, R and the plane
        z = A x + B y + D in the frame (origin; x, y, axis). ``x_axis`` (projected across the axis)
        fixes the frame's x; default: the canonical x of the presentation chart, so that with
        ``origin`` at the chart's crossing the presented A', B', D' equal the given ones."""
        a = np.asarray(axis, float)
        a = a / np.linalg.norm(a)
        if x_axis is None:
            k = int(np.argmax(np.abs(a)))
            a = a * np.sign(a[k])
            x_axis = np.eye(3)[(k + 1) % 3]
        x = np.asarray(x_axis, float)
        x = x - (x @ a) * a
        x /= np.linalg.norm(x)
        Rm = np.column_stack([x, np.cross(a, x), a])
        return np.concatenate([Rm.reshape(9), np.asarray(origin, float).reshape(3), [R, A, B, D]]).astype(float)

    def check_value(self, value):
        """A float copy of ``value`` (16,) with the frame re-orthonormalised; raises ValueError when it has the
        wrong size, is not finite or R is not positive."""
        v = super().check_value(value)
        v[:9] = orthonormalize(v[:9].reshape(3, 3)).reshape(9)
        if v[12] <= 0:
            raise ValueError(f"{self.label}: R must be positive")
        return v

    def retract(self, value, delta):
        """``o ← o + δu e1 + δv e2``, ``R ← R Exp((δtilt_u, δtilt_v, 0))`` (radians), R, A', B', D' added."""
        value = np.asarray(value, float)
        R = value[:9].reshape(3, 3)
        o = value[9:12] + R[:, 0] * delta[0] + R[:, 1] * delta[1]
        Rn = R @ exp_so3(np.array([delta[2], delta[3], 0.0]))
        return np.concatenate([Rn.reshape(9), o, value[12:16] + delta[4:8]])

    def retract_sym(self, value, delta):
        """casadi version of :meth:`retract`, exact to first order at delta = 0."""
        R = mat3(value)
        o = value[9:12] + R[:, 0] * delta[0] + R[:, 1] * delta[1]
        Rn = R @ (ca.SX.eye(3) + skew_sym(ca.vertcat(delta[2], delta[3], 0)))
        return ca.vertcat(flat3(Rn), o, value[12:16] + delta[4:8])

    def chart(self, value):
        """The world axis (0, 1, 2) along which the cylinder axis has its largest component."""
        return int(np.argmax(np.abs(np.asarray(value)[[2, 5, 8]])))

    def present_names_for(self, chart=None):
        """(names, units): ``present_names`` without a chart; in chart k the axis's crossing of p_k = 0 and
        slopes, then R, A', B', D' in the chart's canonical frame."""
        if chart is None:
            return self.present_names, self.present_units
        k = "xyz"[chart]
        i, j = ("xyz"[m] for m in chart_axes(chart))
        return ((f"{i} at {k}=0", f"{j} at {k}=0", f"d{i}/d{k}", f"d{j}/d{k}", "R", "A'", "B'", "D'"),
                ("mm", "mm", "", "", "mm", "", "", "mm"))

    def present_sym(self, value, chart=None):
        """casadi vector of the presented quantities of :meth:`present_names_for`."""
        R = mat3(value)
        o = value[9:12]
        e1, e2, a = R[:, 0], R[:, 1], R[:, 2]
        rad, Ap, Bp, Dp = value[12], value[13], value[14], value[15]
        if chart is None:
            return ca.vertcat(o, a, rad, Ap, Bp, Dp)
        k = chart
        i, j = chart_axes(k)
        ac = ca.sign(a[k]) * a
        oc = o - (o[k] / a[k]) * a
        ref = ca.DM(np.eye(3)[(k + 1) % 3])
        xc = ref - ca.dot(ref, ac) * ac
        xc = xc / ca.norm_2(xc)
        yc = ca.cross(ac, xc)
        N = -Ap * e1 - Bp * e2 + a
        p0 = o + Dp * a
        den = ca.dot(N, ac)
        return ca.vertcat(oc[i], oc[j], a[i] / a[k], a[j] / a[k], rad,
                          -ca.dot(N, xc) / den, -ca.dot(N, yc) / den, ca.dot(N, p0 - oc) / den)

    # -- surfaces and curve -----------------------------------------------------------------
    def surfaces(self):
        """Its two surfaces: [plane, cylinder]."""
        return [Surface(self, 0, "plane", "plane"), Surface(self, 1, "cylinder", "cylinder")]

    @property
    def plane(self) -> Surface:
        """The plane (surface 0)."""
        return self.surfaces()[0]

    @property
    def cylinder(self) -> Surface:
        """The cylinder (surface 1)."""
        return self.surfaces()[1]

    def surface_params(self, index, value):
        """Plane (0) ``point, normal, u, v`` or cylinder (1) ``point, axis, radius, u, v`` at ``value``, keyed as
        :func:`lp.primitives.surfaces.implicit` takes them."""
        e1, e2, a = col(value, 0), col(value, 1), col(value, 2)
        o = vec(value, 9)
        if index == 1:
            return {"point": o, "axis": a, "radius": value[12], "u": e1, "v": e2}
        Ap, Bp, Dp = value[13], value[14], value[15]
        n = vunit(vcomb((-Ap, e1), (-Bp, e2), (1.0, a)))
        u = vunit(vcomb((1.0, e1), (Ap, a)))
        return {"point": vadd(o, vscale(Dp, a)), "normal": n, "u": u, "v": vcross(n, u)}

    def curve(self, name=None) -> PlaneCylinderCurve:
        """The intersection curve (eq. 31): P(θ) = o + R cos θ e1 + R sin θ e2 + (A'R cos θ + B'R sin θ + D') a."""
        return PlaneCylinderCurve(self.plane, self.cylinder, name=name or self.name)


@dataclass(frozen=True, eq=False)
class CylinderCylinderVar(Solid):
    """Two perpendicular cylinders (seed 002 Fig. 21, Table 10) as one variable; 9 parameters.

    In its frame the big cylinder is X = R cos u, Y = R sin u, Z = t (axis z through the origin) and
    the small one X = e + r cos φ, Y = t', Z = r sin φ: its axis is parallel to the big one's y axis and
    crosses the x axis at X = e, the *height offset* (the distance between the two axes along their
    common perpendicular; e = 0: the axes meet, as in the figure). Tangent: X0, Y0, Z0, rot_x, rot_y,
    rot_z (the full pose: the pair has no continuous symmetry), big radius, small radius, height
    offset. Presented as X0, Y0, Z0, φ, ω, κ and "big radius", "small radius", "height offset".
    """

    kind = "cylinder-cylinder intersection"
    rotation = "full"
    shape_names = ("big radius", "small radius", "height offset")
    positive_shapes = (0, 1)
    surface_spec = (("cylinder", "big cylinder"), ("cylinder", "small cylinder"))

    @staticmethod
    def value_from(R_world_prim, t_world_prim, big_radius, small_radius, height_offset=0.0) -> np.ndarray:
        """Ambient value (15,) from the frame (R_world_prim 3 x 3, origin t_world_prim on the big axis),
        the two radii and the height offset e (mm)."""
        return np.concatenate([np.asarray(R_world_prim, float).reshape(9), np.asarray(t_world_prim, float).reshape(3),
                               [float(big_radius), float(small_radius), float(height_offset)]])

    def surface_params(self, index, value):
        """The big (0) or the small (1) cylinder's ``point, axis, radius, u, v`` at ``value``."""
        (e1, e2, e3), t = self._frame(value)
        if index == 0:
            return {"point": t, "axis": e3, "radius": self._shape(value, "big radius"), "u": e1, "v": e2}
        e = self._shape(value, "height offset")
        return {"point": vadd(t, vscale(e, e1)), "axis": e2, "radius": self._shape(value, "small radius"),
                "u": e1, "v": e3}

    def curves(self) -> list:
        """The two branches (y > 0 and y < 0 of the frame): P(φ) = t + R_world_prim (e + r cos φ, ±sqrt(R² − (e + r cos φ)²), r sin φ)."""
        big, small = self.surfaces()
        return [CylinderCylinderCurve(big, small, b, name=f"{self.name}:{'+' if b > 0 else '-'}y") for b in (1, -1)]

    edges = curves


# ================================================================================================
# Plane ∩ cylinder parametrised by the axial coordinate, and plane ∩ ellipsoid (the B-rep bridge's cases)
# ================================================================================================


class PlaneCylinderAxialCurve(SurfaceCurve):
    """Plane ∩ cylinder for a plane (nearly) parallel to the cylinder's axis — the case eq. 31
    (:class:`~lp.primitives.curves.PlaneCylinderCurve`) cannot write, e.g. the vertical lines where a
    boss crosses a side face of a box. Parametrised by the axial coordinate s from the cylinder's
    point c (t = s, length units): with n⊥ = n − (n·a) a, ρ = |n⊥|, m = n⊥/ρ, b = a × m,

        cos β(s) = (n·(p0 − c) − s n·a) / (R ρ),
        P(s) = c + s a + R (cos β m + branch · sin β b).

    Exact for any plane that is not perpendicular to the axis; for n·a = 0 it is the generator line
    through the two points where the plane's trace cuts the cross-section circle. ``branch`` ±1 picks
    one of those two lines. The B-rep bridge (:mod:`lp.primitives.cad`) uses it for the boolean of a box
    and an upright cylinder; it lives here, without OpenCascade, so that observations on it can be
    pickled and read where cadquery is not imported (Monte-Carlo workers).
    """

    kinds = ("plane", "cylinder")

    def __init__(self, plane: Surface, cylinder: Surface, branch: int = 1, name=None):
        if branch not in (1, -1):
            raise ValueError("branch must be +1 or -1")
        super().__init__((plane, cylinder), name)
        self.branch = branch
        if name is None:
            self.name += f" ({'+' if branch > 0 else '-'}, axial)"

    def _extra_key(self):
        return (self.branch,)

    def _point(self, values, t, center=None):
        P, C = self._sp(values, 0), self._sp(values, 1)
        n, p0 = P["normal"], P["point"]
        c, a, R = C["point"], C["axis"], C["radius"]
        npp = vperp(n, a)
        rho = ops.sqrt(vdot(npp, npp))
        m = vscale(1.0 / rho, npp)
        b = vcross(a, m)
        cb = (vdot(n, vsub(p0, c)) - t * vdot(n, a)) / (R * rho)
        sb = ops.sqrt(1.0 - cb * cb)
        return vcomb((1.0, c), (t, a), (R * cb, m), (self.branch * R * sb, b))

    def init_t(self, values, origin, directions):
        C = self._np(values, 1)
        return ray_line_t(origin, directions, C["point"], C["axis"])

    def t_range(self, values, center=None):
        raise ValueError(f"{self.name}: its t-range comes from the B-rep edge (EdgeFeature.t_range)")


class PlaneEllipsoidCurve(SurfaceCurve):
    """Plane ∩ ellipsoid (also a spheroid's): the affine image of a plane ∩ unit-sphere circle.

    With the ellipsoid p = c + M x, M = R diag(s), |x| = 1, the plane n·(p − p0) = 0 becomes
    m·x = δ in sphere space, m = Mᵀn/|Mᵀn|, δ = n·(p0 − c)/|Mᵀn|: the circle of centre δ m and radius
    sqrt(1 − δ²) there, so

        P(t) = c + M (δ m + sqrt(1 − δ²)(cos t u' + sin t v')),   (u', v') = frame_around(m),

    a 3D ellipse (t: the angle in sphere space from u' ∝ ref × m, ``ref`` the fixed generic direction
    of :data:`lp.primitives.surfaces.REF_DIRECTION`). Used by the B-rep bridge
    (:mod:`lp.primitives.cad`) for a CSG spheroid on a box.
    """

    kinds = ("plane", "ellipsoid")

    def __init__(self, plane: Surface, ellipsoid: Surface, name=None):
        super().__init__((plane, ellipsoid), name)

    def _sphere_space(self, values):
        P, E = self._sp(values, 0), self._sp(values, 1)
        n, p0 = P["normal"], P["point"]
        c, cols, sm = E["center"], E["R"], E["semi"]
        mt = tuple(sm[i] * vdot(cols[i], n) for i in range(3))  # Mᵀ n
        L = ops.sqrt(vdot(mt, mt))
        m = vscale(1.0 / L, mt)
        delta = vdot(n, vsub(p0, c)) / L
        rho = ops.sqrt(1.0 - delta * delta)
        u, v = frame_around(m)
        return c, cols, sm, m, delta, rho, u, v

    def _point(self, values, t, center=None):
        c, cols, sm, m, delta, rho, u, v = self._sphere_space(values)
        x = vcomb((delta, m), (rho * ops.cos(t), u), (rho * ops.sin(t), v))
        return vadd(c, vcomb((sm[0] * x[0], cols[0]), (sm[1] * x[1], cols[1]), (sm[2] * x[2], cols[2])))

    def init_t(self, values, origin, directions):
        vals = [np.asarray(x, float) for x in values]
        P = self._np(vals, 0)
        c, cols, sm, m, delta, rho, u, v = self._sphere_space(vals)
        X = ray_plane(origin, directions, P["point"], P["normal"], P["point"])
        Rm = np.column_stack([np.array(col_, float) for col_ in cols])
        x = (X - np.array(c, float)) @ Rm / np.array(sm, float)
        return np.arctan2(x @ np.array(v, float), x @ np.array(u, float))
