"""Parametric 3D curves P(s, t) that image points can lie on.

A curve binds one or more global variables (s) and gives the point at curve parameter t as a
casadi expression, plus a closed-form starting value of t for a pixel ray. The adjustment
differentiates ``point_sym`` symbolically; nothing else about the curve is needed.

The primitives package adds more curves (conics, intersection curves, outlines) on the same
two methods.
"""
from __future__ import annotations

import threading

import casadi as ca
import numpy as np

from lp.variables import CircleVar, LineVar, Var

__all__ = [
    "Curve", "LineCurve", "CircleCurve", "circle_init_t",
]


class Curve:
    """Base class: a parametric curve in the world frame.

    Subclasses set ``vars`` (tuple of :class:`Var`) and implement :meth:`point_sym` and
    :meth:`init_t`. ``signature`` identifies the symbolic form for kernel caching: two curves with
    the same signature share compiled code.
    """

    vars: tuple = ()
    name: str = "curve"
    #: True for outlines (apparent contours): the curve then depends on the projection centre of the
    #: view it is seen in, and :meth:`point_sym` receives that centre as a third argument.
    view_dependent: bool = False

    @property
    def signature(self):
        """Hashable key of the symbolic form (class, variable types and :meth:`cache_key`)."""
        return (type(self).__name__,) + tuple(type(v).__name__ for v in self.vars) + (self.cache_key(),)

    def point_sym(self, values: list, t, center=None):
        """The 3D point at parameter ``t`` (casadi SX 3-vector) from the variables' ambient values.

        ``center`` is the viewing camera's projection centre (world), given only to view-dependent
        curves (outlines).
        """
        raise NotImplementedError

    def init_t(self, values: list, origin: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Closed-form starting t for each pixel ray (origin (3,), unit directions (N,3)); vectorised."""
        raise NotImplementedError

    def points(self, values: list, t: np.ndarray, center=None) -> np.ndarray:
        """Numeric points (N,3) at parameters t, evaluated through the same symbolic expression.

        ``center`` (the camera's projection centre) is required for view-dependent curves.
        """
        if self.view_dependent and center is None:
            raise ValueError(f"curve '{self.name}' is an outline: points() needs the camera centre")
        c = np.zeros(3) if center is None else np.asarray(center, float).reshape(3)
        return self.points_kernel()(list(values) + [c], np.asarray(t, float).reshape(-1))

    def points_kernel(self):
        """The compiled point function of this curve's signature, mapped over chunks (memoised;
        analyze() builds it). Called as ``f(values + [center], t)``."""
        from lp.kernels import PointsKernel

        key = ("points",) + self.signature + (self.cache_key(),)
        with _POINT_LOCK:
            f = _POINT_FUNCS.get(key)
            if f is None:
                vs = [ca.SX.sym(f"v{i}", v.ambient_dim) for i, v in enumerate(self.vars)]
                ts = ca.SX.sym("t")
                cs = ca.SX.sym("c", 3)
                p = self.point_sym(vs, ts, cs) if self.view_dependent else self.point_sym(vs, ts)
                # t last: the kernel maps it, the globals and the centre are shared by every row
                f = PointsKernel(ca.Function("pts", vs + [cs, ts], [ca.densify(p)]), key)
                _POINT_FUNCS[key] = f
        return f

    def cache_key(self):
        """Constants that change the symbolic form beyond the signature (e.g. which rim); default none."""
        return ()


_POINT_FUNCS: dict = {}
_POINT_LOCK = threading.Lock()


class LineCurve(Curve):
    """The straight line of a :class:`LineVar`: P(t) = C + d·t, t in length units from C."""

    def __init__(self, line: LineVar, name: str | None = None):
        if not isinstance(line, LineVar):
            raise TypeError("LineCurve needs a LineVar")
        self.vars = (line,)
        self.name = name or line.name

    def point_sym(self, values, t, center=None):
        """``C + d·t`` (casadi 3-vector) from the line's ambient value; ``center`` is ignored."""
        v = values[0]
        return v[9:12] + ca.vertcat(v[2], v[5], v[8]) * t

    def init_t(self, values, origin, directions):
        """Per ray, the t of the line's point closest to it (the t of C's foot point for rays parallel to the
        line)."""
        C, d = LineVar.split(values[0])
        # closest approach between the ray o + s·r and the line C + t·d
        w0 = origin - C
        b = directions @ d
        dr = directions @ w0
        e = w0 @ d
        denom = 1.0 - b * b
        safe = np.where(np.abs(denom) < 1e-12, 1.0, denom)
        t = (e - b * dr) / safe
        return np.where(np.abs(denom) < 1e-12, e, t)


class CircleCurve(Curve):
    """The circle of a :class:`CircleVar`: P(t) = c + r (cos t · u + sin t · v), t in radians."""

    def __init__(self, circle: CircleVar, name: str | None = None):
        if not isinstance(circle, CircleVar):
            raise TypeError("CircleCurve needs a CircleVar")
        self.vars = (circle,)
        self.name = name or circle.name

    def point_sym(self, values, t, center=None):
        """``c + r (cos t u + sin t v)`` (casadi 3-vector, t in radians) from the circle's ambient value;
        ``center`` is ignored."""
        v = values[0]
        u = ca.vertcat(v[0], v[3], v[6])
        w = ca.vertcat(v[1], v[4], v[7])
        return v[9:12] + v[12] * (ca.cos(t) * u + ca.sin(t) * w)

    def init_t(self, values, origin, directions):
        """Per ray, the angle (radians) of its crossing of the circle's plane (:func:`circle_init_t`)."""
        c, n, r, R = CircleVar.split(values[0])
        return circle_init_t(c, R, origin, directions)

    def t_range(self, values, center=None) -> tuple:
        """The whole circle: (−π, π)."""
        return (-np.pi, np.pi)


def circle_init_t(center, R_world_circle, origin, directions):
    """Angle t of each ray's intersection with the circle's plane (closed form).

    Rays nearly parallel to the plane (an edge-on circle) use the ray point closest to the centre
    instead, projected into the plane.
    """
    n = R_world_circle[:, 2]
    dn = directions @ n
    s_plane = ((center - origin) @ n) / np.where(np.abs(dn) < 1e-9, 1.0, dn)
    s_close = directions @ (center - origin)
    s = np.where(np.abs(dn) < 1e-9, s_close, s_plane)
    X = origin + s[:, None] * directions - center
    return np.arctan2(X @ R_world_circle[:, 1], X @ R_world_circle[:, 0])
