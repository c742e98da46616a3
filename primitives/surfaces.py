"""Analytic surfaces of the solids: parameter sets (symbolic and numeric) and implicit equations.

A :class:`Surface` is a *view* on one of its owner variable's surfaces (a box face, a cylinder's
side...): it has no value of its own. Its parameters are a function of the owner's ambient value,
written once with the small backend shim :class:`ops` and plain arithmetic on 3-tuples, so the same
code gives casadi SX expressions (the adjustment differentiates them) and numpy numbers (starting
values, sampling, tests).

Parameter sets (world frame, docs/primitives.md):

| kind      | keys                                                  | F(p) = 0                                   |
| --------- | ----------------------------------------------------- | ------------------------------------------ |
| plane     | point, normal (unit, outward); extra u, v (in-plane)  | n·(p − p0)                                 |
| cylinder  | point, axis (unit), radius; extra u, v (⊥ axis)       | ‖(p − c)⊥‖² − R²                           |
| cone      | point, axis, r0, slope; extra u, v                    | ‖(p − c)⊥‖ − (r0 + k (p − c)·a)            |
| sphere    | center, radius                                        | ‖p − c‖² − R²                              |
| ellipsoid | center, R (3x3, columns = axes), semi (3)             | Σ ((Rᵀ(p − c))_i / s_i)² − 1               |

The extra keys ``u``, ``v`` are the in-plane (plane) or cross-section (cylinder, cone) axes of the
owner's frame; the curves use them to measure their angle t.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

__all__ = [
    "Surface", "KINDS", "REF_DIRECTION", "implicit", "gradient", "frame_around", "ops", "vadd", "vsub",
    "vscale", "vdot", "vcross", "vunit", "vcomb", "vperp", "col", "vec", "pack", "tup", "vnorm", "frame_apply",
    "frame_apply_T",
]

KINDS = ("plane", "cylinder", "cone", "sphere", "ellipsoid")


# ---------------------------------------------------------------------------------------------
# backend shim: the same formula for casadi SX and numpy


def _is_sym(*xs) -> bool:
    return any(isinstance(x, (ca.SX, ca.MX)) for x in xs)


class ops:
    """sqrt / cos / sin / atan2 / sign dispatching on casadi vs numpy; vectors are 3-tuples."""

    @staticmethod
    def sqrt(x):
        """√x: casadi for a symbolic argument, numpy otherwise."""
        return ca.sqrt(x) if _is_sym(x) else np.sqrt(x)

    @staticmethod
    def cos(x):
        """cos x (x in radians): casadi for a symbolic argument, numpy otherwise."""
        return ca.cos(x) if _is_sym(x) else np.cos(x)

    @staticmethod
    def sin(x):
        """sin x (x in radians): casadi for a symbolic argument, numpy otherwise."""
        return ca.sin(x) if _is_sym(x) else np.sin(x)

    @staticmethod
    def atan2(y, x):
        """atan2(y, x) in radians, (−π, π]: casadi for a symbolic argument, numpy otherwise."""
        return ca.atan2(y, x) if _is_sym(y, x) else np.arctan2(y, x)

    @staticmethod
    def asin(x):
        """asin x in radians, [−π/2, π/2]: casadi for a symbolic argument, numpy otherwise."""
        return ca.asin(x) if _is_sym(x) else np.arcsin(x)

    @staticmethod
    def sign(x):
        """sign x: −1, 0 or 1: casadi for a symbolic argument, numpy otherwise."""
        return ca.sign(x) if _is_sym(x) else np.sign(x)


def vadd(*vs):
    """Sum of 3-tuples."""
    return tuple(sum(c) for c in zip(*vs))


def vsub(a, b):
    """a − b of 3-tuples."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def vscale(s, a):
    """s · a of a scalar and a 3-tuple."""
    return (s * a[0], s * a[1], s * a[2])


def vdot(a, b):
    """a · b of 3-tuples (a scalar)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def vcross(a, b):
    """a × b of 3-tuples (right-handed)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def vnorm(a):
    """|a| of a 3-tuple."""
    return ops.sqrt(vdot(a, a))


def vunit(a):
    """a / |a| of a 3-tuple (no guard against |a| = 0)."""
    n = vnorm(a)
    return (a[0] / n, a[1] / n, a[2] / n)


def vcomb(*pairs):
    """Σ s_i · v_i over (s_i, v_i) pairs."""
    return vadd(*[vscale(s, v) for s, v in pairs])


def vperp(a, axis):
    """Component of ``a`` orthogonal to the unit vector ``axis``."""
    return vsub(a, vscale(vdot(a, axis), axis))


def col(value, j, offset=0):
    """Column j of the row-major 3x3 matrix stored at value[offset:offset+9], as a 3-tuple."""
    return (value[offset + j], value[offset + 3 + j], value[offset + 6 + j])


def vec(value, offset):
    """value[offset:offset+3] as a 3-tuple."""
    return (value[offset], value[offset + 1], value[offset + 2])


def frame_apply(cols, x):
    """R x for R given by its three columns."""
    return vcomb((x[0], cols[0]), (x[1], cols[1]), (x[2], cols[2]))


def frame_apply_T(cols, x):
    """Rᵀ x for R given by its three columns."""
    return (vdot(cols[0], x), vdot(cols[1], x), vdot(cols[2], x))


def pack(p):
    """A 3-tuple as a casadi column (symbolic) or a numpy (..., 3) array (numeric, broadcast)."""
    if _is_sym(*p):
        return ca.vertcat(*p)
    arrs = np.broadcast_arrays(*[np.asarray(x, float) for x in p])
    return np.stack(arrs, axis=-1)


def tup(a):
    """A numpy (3,) / casadi 3-vector as a 3-tuple of scalars."""
    return (a[0], a[1], a[2])


#: A fixed generic reference direction (2, 3, 6)/7 used where a frame must be built around a unit
#: vector that has no natural companion (sphere outlines, sphere ∩ sphere circles). It is only
#: singular when that vector is exactly parallel to it.
REF_DIRECTION = (2.0 / 7.0, 3.0 / 7.0, 6.0 / 7.0)


def frame_around(m, ref=REF_DIRECTION):
    """(u, v) completing the unit vector m to a right-handed frame (u, v, m): u ∝ ref × m."""
    u = vunit(vcross(ref, m))
    v = vcross(m, u)
    return u, v


# ---------------------------------------------------------------------------------------------


def _to_numpy(params: dict) -> dict:
    out = {}
    for k, x in params.items():
        if k == "R":
            out[k] = np.column_stack([np.asarray(c, float) for c in x])
        elif isinstance(x, tuple):
            out[k] = np.array([float(c) for c in x])
        else:
            out[k] = float(x)
    return out


def _to_sym(params: dict) -> dict:
    out = {}
    for k, x in params.items():
        if k == "R":
            out[k] = ca.horzcat(*[ca.vertcat(*c) for c in x])
        elif isinstance(x, tuple):
            out[k] = ca.vertcat(*x)
        else:
            out[k] = x
    return out


@dataclass(frozen=True)
class Surface:
    """Surface ``index`` of its owner variable (a solid, a plane...).

    ``kind`` is one of plane, cylinder, cone, sphere, ellipsoid; ``name`` the owner's name for it
    (a box's "+x" ... "top", a cylinder's "side"). Two Surface objects are equal when they name the
    same surface of the same owner.
    """

    owner: object
    index: int
    kind: str = field(compare=False)
    name: str = field(compare=False)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown surface kind {self.kind!r}")

    @property
    def label(self) -> str:
        """``name of owner-label``, e.g. "side of cylinder 'bore'", as used in reports."""
        return f"{self.name} of {self.owner.label}"

    def tparams(self, value) -> dict:
        """Parameters as 3-tuples of scalars (backend-agnostic form the curves compute with)."""
        return self.owner.surface_params(self.index, value)

    def params_sym(self, value) -> dict:
        """Parameters (casadi) from the owner's ambient value (casadi SX)."""
        return _to_sym(self.tparams(value))

    def params(self, value) -> dict:
        """Parameters (numpy) from the owner's ambient value (numpy)."""
        return _to_numpy(self.tparams(np.asarray(value, float)))

    def implicit(self, params: dict, p) -> np.ndarray:
        """F(p) (numpy) at points p (..., 3); zero on the surface."""
        return implicit(self.kind, params, p)

    def gradient(self, params: dict, p) -> np.ndarray:
        """∇F(p) (numpy, (..., 3)): a normal of the surface at p (outward)."""
        return gradient(self.kind, params, p)


def implicit(kind: str, params: dict, p) -> np.ndarray:
    """Implicit function F(p) of a surface kind (numpy); zero on the surface, negative inside."""
    p = np.asarray(p, float)
    if kind == "plane":
        return (p - params["point"]) @ params["normal"]
    if kind == "sphere":
        d = p - params["center"]
        return np.einsum("...i,...i", d, d) - params["radius"] ** 2
    if kind == "ellipsoid":
        x = (p - params["center"]) @ params["R"] / params["semi"]
        return np.einsum("...i,...i", x, x) - 1.0
    a = params["axis"]
    d = p - params["point"]
    h = d @ a
    perp = d - h[..., None] * a
    if kind == "cylinder":
        return np.einsum("...i,...i", perp, perp) - params["radius"] ** 2
    if kind == "cone":
        return np.linalg.norm(perp, axis=-1) - (params["r0"] + params["slope"] * h)
    raise ValueError(kind)


def gradient(kind: str, params: dict, p) -> np.ndarray:
    """∇F(p) of :func:`implicit` (numpy)."""
    p = np.asarray(p, float)
    if kind == "plane":
        return np.broadcast_to(params["normal"], p.shape).copy()
    if kind == "sphere":
        return 2.0 * (p - params["center"])
    if kind == "ellipsoid":
        R, s = params["R"], params["semi"]
        x = (p - params["center"]) @ R / s**2
        return 2.0 * x @ R.T
    a = params["axis"]
    d = p - params["point"]
    h = d @ a
    perp = d - h[..., None] * a
    if kind == "cylinder":
        return 2.0 * perp
    if kind == "cone":
        return perp / np.linalg.norm(perp, axis=-1)[..., None] - params["slope"] * a
    raise ValueError(kind)
