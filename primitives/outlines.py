"""Apparent contours (contour generators) of curved surfaces as view-dependent curves.

The contour generator of a surface seen from a projection centre C is the set of its points p where
the viewing ray is tangent to it: ``∇F(p)·(p − C) = 0``. It is *derived* from the surface and from C,
not a fixed edge, so every class here has ``view_dependent = True`` and its ``point_sym(values, t,
center)`` takes the viewing camera's centre (the adjustment passes the view's projection centre, so
the outline moves with the camera and with the surface). Derivations: docs/primitives.md.

| class            | surface   | curve                                                         | t                     |
| ---------------- | --------- | ------------------------------------------------------------- | --------------------- |
| SphereOutline    | sphere    | circle, centre c + (R²/d²)(C − c), radius R sqrt(d² − R²)/d    | angle about C − c     |
| EllipsoidOutline | ellipsoid | affine image of the sphere case: a 3D ellipse                 | angle in sphere space |
| CylinderOutline  | cylinder  | line parallel to the axis through a tangent point             | axial coordinate      |
| ConeOutline      | cone      | generator through a tangent point (frustum sides)             | axial coordinate      |
"""
from __future__ import annotations

import numpy as np

from lp.primitives.curves import SurfaceCurve, limits_range, angle_in_frame, ray_line_t, ray_plane
from lp.primitives.surfaces import REF_DIRECTION, Surface, ops, frame_around, tup, vadd, vcomb, vcross, vdot, vperp, vscale, vsub

__all__ = [
    "SphereOutline", "EllipsoidOutline", "CylinderOutline", "ConeOutline",
]


def _nan_quietly(method):
    """``method`` (a numpy evaluation of an outline's geometry) run without numpy's invalid-value and
    division warnings: from a centre inside the solid, or where the tangent condition has no
    solution, there is no outline and the result is NaN, which its callers test for (the warning
    would be printed before their one-line error)."""
    import functools

    @functools.wraps(method)
    def quiet(*args, **kwargs):
        with np.errstate(invalid="ignore", divide="ignore"):
            return method(*args, **kwargs)

    return quiet


class _Outline(SurfaceCurve):
    view_dependent = True

    def _centre_tuple(self, center):
        if center is None:
            raise ValueError(f"outline '{self.name}' needs the camera centre")
        return tup(np.asarray(center, float)) if not isinstance(center, tuple) else center

    def points_np(self, values, t, center=None):
        self._centre_tuple(center)
        return super().points_np(values, t, center)


class SphereOutline(_Outline):
    """Contour generator of a sphere (c, R) seen from C, d = |C − c| > R: the small circle

        centre c + (R²/d²)(C − c),  radius ρ = R sqrt(d² − R²)/d,  in the plane ⟂ m = (C − c)/d,
        P(t) = centre + ρ (cos t u + sin t v),  u ∝ ref × m, v = m × u.

    ``ref`` is a fixed direction (default :data:`lp.primitives.surfaces.REF_DIRECTION`); t only needs to
    be smooth, not to start anywhere in particular.
    """

    kinds = ("sphere",)

    def __init__(self, sphere: Surface, ref=REF_DIRECTION, name=None):
        super().__init__((sphere,), name or f"outline of {sphere.label}")
        self.ref = tuple(float(x) for x in ref)

    def _extra_key(self):
        return (self.ref,)

    def _circle(self, values, C):
        S = self._sp(values, 0)
        c, R = S["center"], S["radius"]
        w = vsub(C, c)
        d2 = vdot(w, w)
        d = ops.sqrt(d2)
        m = vscale(1.0 / d, w)
        centre = vadd(c, vscale(R * R / d2, w))
        rho = R * ops.sqrt(d2 - R * R) / d
        u, v = frame_around(m, self.ref)
        return centre, rho, u, v, m

    def _point(self, values, t, center=None):
        centre, rho, u, v, _ = self._circle(values, self._centre_tuple(center))
        return vcomb((1.0, centre), (rho * ops.cos(t), u), (rho * ops.sin(t), v))

    @_nan_quietly
    def circle(self, values, center):
        """(centre, unit normal (towards C), radius) of the contour circle (numpy)."""
        centre, rho, u, v, m = self._circle([np.asarray(x, float) for x in values], self._centre_tuple(center))
        return np.array(centre), np.array(m), float(rho)

    @_nan_quietly
    def init_t(self, values, origin, directions):
        """Per ray, the angle (radians) of its crossing of the contour circle's plane seen from ``origin``."""
        centre, rho, u, v, m = (np.array(x, float) for x in
                                self._circle([np.asarray(x, float) for x in values], tup(np.asarray(origin, float))))
        X = ray_plane(origin, directions, centre, m, centre)
        return angle_in_frame(X, centre, u, v)


class EllipsoidOutline(_Outline):
    """Contour generator of an ellipsoid (c, R, s) — also a spheroid's — seen from C.

    The affine map p = c + M x, M = R diag(s), takes the unit sphere to the ellipsoid and keeps
    tangency, so the contour is the image of the unit sphere's contour seen from C' = M⁻¹(C − c):
    the circle x(t) = C'/d'² + (sqrt(d'² − 1)/d')(cos t u' + sin t v'), d' = |C'|, in the polar plane
    x·C' = 1 of C', mapped back: P(t) = c + M x(t), a 3D ellipse in the plane (M⁻ᵀ C')·(p − c) = 1.
    """

    kinds = ("ellipsoid",)

    def __init__(self, ellipsoid: Surface, ref=REF_DIRECTION, name=None):
        super().__init__((ellipsoid,), name or f"outline of {ellipsoid.label}")
        self.ref = tuple(float(x) for x in ref)

    def _extra_key(self):
        return (self.ref,)

    def _sphere_space(self, values, C):
        E = self._sp(values, 0)
        c, cols, s = E["center"], E["R"], E["semi"]
        w = vsub(C, c)
        Cp = tuple(vdot(cols[i], w) / s[i] for i in range(3))
        d2 = vdot(Cp, Cp)
        d = ops.sqrt(d2)
        m = vscale(1.0 / d, Cp)
        centre = vscale(1.0 / d2, Cp)
        rho = ops.sqrt(d2 - 1.0) / d
        u, v = frame_around(m, self.ref)
        return c, cols, s, Cp, centre, rho, u, v

    def _point(self, values, t, center=None):
        c, cols, s, _, centre, rho, u, v = self._sphere_space(values, self._centre_tuple(center))
        x = vcomb((1.0, centre), (rho * ops.cos(t), u), (rho * ops.sin(t), v))
        return vadd(c, vcomb((s[0] * x[0], cols[0]), (s[1] * x[1], cols[1]), (s[2] * x[2], cols[2])))

    @_nan_quietly
    def plane(self, values, center):
        """(a point, unit normal) of the contour's plane (numpy)."""
        c, cols, s, Cp, *_ = self._sphere_space([np.asarray(x, float) for x in values], self._centre_tuple(center))
        c = np.array(c)
        N = sum(np.array(cols[i]) * (Cp[i] / s[i]) for i in range(3))
        return c + N / (N @ N), N / np.linalg.norm(N)

    @_nan_quietly
    def init_t(self, values, origin, directions):
        """Per ray, the angle (radians) of its crossing of the contour's plane seen from ``origin``."""
        vals = [np.asarray(x, float) for x in values]
        c, cols, s, Cp, centre, rho, u, v = self._sphere_space(vals, tup(np.asarray(origin, float)))
        p0, n = self.plane(vals, origin)
        X = ray_plane(origin, directions, p0, n, p0)
        Rm = np.column_stack([np.array(x) for x in cols])
        x = (X - np.array(c)) @ Rm / np.array(s) - np.array(centre)
        return np.arctan2(x @ np.array(v), x @ np.array(u))


class _SideOutline(_Outline):
    """Common part of the cylinder and cone contour generators: a line base + t·g (t axial)."""

    def __init__(self, surface, side=1, limits=None, name=None):
        if side not in (1, -1):
            raise ValueError("side must be +1 or -1")
        super().__init__((surface,), name or f"outline{'+' if side > 0 else '-'} of {surface.label}")
        self.side = side
        self.limits = tuple(limits) if limits is not None else None

    def _extra_key(self):
        return (self.side,)

    def _line(self, values, C):
        raise NotImplementedError

    def _point(self, values, t, center=None):
        base, g = self._line(values, self._centre_tuple(center))
        return vadd(base, vscale(t, g))

    @_nan_quietly
    def line(self, values, center):
        """(base point, direction g (not unit for a cone)) of the generator; P(t) = base + t g (numpy).
        NaN, without a warning, when ``center`` sees no such generator (inside the cylinder, or where
        the cone's tangent condition has no solution): the callers test the result for finiteness."""
        base, g = self._line([np.asarray(x, float) for x in values], self._centre_tuple(center))
        return np.array(base, float), np.array(g, float)

    @_nan_quietly
    def init_t(self, values, origin, directions):
        base, g = self.line(values, origin)
        return ray_line_t(origin, directions, base, g)

    def t_range(self, values, center=None):
        if self.limits is None:
            raise ValueError(f"outline '{self.name}' is unbounded: give limits=(plane, plane)")
        base, g = self.line(values, center)
        return limits_range(self.limits, lambda s: s.params(values[self.vars.index(s.owner)]), base, g)


class CylinderOutline(_SideOutline):
    """Contour generator of a cylinder (c, a, R) seen from C: with w⊥ the part of C − c across the
    axis, δ = |w⊥|, ŵ = w⊥/δ, the tangent points of the cross-section circle seen from C's foot are

        q = c + (R/δ)(R ŵ + side · sqrt(δ² − R²) (a × ŵ)),

    and the outline is the line P(t) = q + t a (t: axial coordinate from the cylinder's point c).
    ``side`` ±1 picks one of the two lines; ``limits`` two planes (the caps) bound it for t_range.
    """

    kinds = ("cylinder",)

    def _line(self, values, C):
        S = self._sp(values, 0)
        c, a, R = S["point"], S["axis"], S["radius"]
        wp = vperp(vsub(C, c), a)
        delta = ops.sqrt(vdot(wp, wp))
        w = vscale(1.0 / delta, wp)
        b = vcross(a, w)
        q = vadd(c, vscale(R / delta, vcomb((R, w), (self.side * ops.sqrt(delta * delta - R * R), b))))
        return q, a


class ConeOutline(_SideOutline):
    """Contour generator of a cone (c, a, r0, slope k) seen from C (frustum sides).

    On the generator of direction e(θ) = cos θ u + sin θ v the outward normal is e − k a, constant
    along it, and (e − k a)·(p − c) = r0 for every point p of it, so tangency (e − k a)·(p − C) = 0 is
    ``e·w⊥ = r0 + k ζ`` with ζ = a·(C − c): the radius of the cone at the camera's height. Hence
    e = cos β ŵ + side · sin β (a × ŵ), cos β = (r0 + k ζ)/δ, and the outline is the generator

        P(t) = c + t a + (r0 + k t) e     (t: axial coordinate; k = 0 gives CylinderOutline).
    """

    kinds = ("cone",)

    def _line(self, values, C):
        K = self._sp(values, 0)
        c, a, r0, k = K["point"], K["axis"], K["r0"], K["slope"]
        wv = vsub(C, c)
        zeta = vdot(a, wv)
        wp = vperp(wv, a)
        delta = ops.sqrt(vdot(wp, wp))
        w = vscale(1.0 / delta, wp)
        b = vcross(a, w)
        cb = (r0 + k * zeta) / delta
        sb = ops.sqrt(1.0 - cb * cb)
        e = vcomb((cb, w), (self.side * sb, b))
        return vadd(c, vscale(r0, e)), vadd(a, vscale(k, e))
