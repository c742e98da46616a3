"""GR → GM: the start of the adjustment from reconstructed vertices (seed 000 §2.8: "by using the
results of GR as a first estimate for GM ...").

:func:`fit_polyhedron` finds the pose and dimensions of a variable-dimension polyhedron
(:class:`lp.primitives.polyhedra.PolyhedronVar`) whose vertices are nearest, in least squares, to a
set of world vertices (1-based vertex numbers; any subset of at least three non-collinear ones),
in the variable's own parametrisation:

- ``free`` pose: position, rotation and every dimension;
- ``ground`` pose: X0, Y0, the heading (rotation about the object's z axis) and every dimension; the
  tilt and the height Z0 of the frame are those of ``base`` (default: upright, on z = 0).

Closed-form start: the rotation of the design shape onto the given vertices (Kabsch), for the
ground pose reduced to the heading nearest to it; then Gauss–Newton on the tangent through the
variable's ``retract`` (exact Jacobian: translations, ``R [e_j]× p`` for the rotations, the model's
vertex functions for the dimensions). The result is the least-squares fit: the residuals are
orthogonal to the tangent directions.

A dimension that moves none of the given vertices (all its defining vertices are missing, e.g. a
cube's width from three vertices of one side face) is kept at its ``base`` value and listed in
:attr:`StartFit.undetermined`; any other rank defect raises :class:`lp.errors.ProblemError` naming
the undetermined component. Derivation and figures: docs/vss.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lp.errors import InputError, ProblemError
from lp.rotations import Rz

__all__ = ["StartFit", "fit_polyhedron", "polyhedron_start", "RANK_RTOL", "MAX_ITERATIONS"]

#: relative singular value (of the column-scaled Jacobian) below which a direction is undetermined.
RANK_RTOL = 1e-9
#: Gauss–Newton iteration cap.
MAX_ITERATIONS = 50
#: convergence: the step (mm; rotations times the object's size) below this times the object's size.
STEP_RTOL = 1e-13


@dataclass(frozen=True)
class StartFit:
    """The fit of :func:`fit_polyhedron`: ``value`` (the variable's ambient value), the 1-based
    ``vertices`` used, their ``residuals`` (given − fitted, (k, 3) mm) and ``rms_mm``; the dimension
    names kept at their base value because no given vertex depends on them (``undetermined``); the
    Gauss–Newton ``iterations``."""

    value: np.ndarray
    vertices: tuple
    residuals: np.ndarray
    rms_mm: float
    undetermined: tuple
    iterations: int


def _targets(poly, vertices):
    """(0-based indices, (k, 3) targets) of a {1-based vertex: (3,)} dict; InputError on bad entries."""
    n = poly.model.n_vertices
    if not isinstance(vertices, dict):
        raise InputError(None, "vertices", "expected a dict {1-based vertex number: (x, y, z)}")
    idx, Q = [], []
    for key in sorted(vertices):
        if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or not 1 <= key <= n:
            raise InputError(None, f"vertex {key!r}", f"not a vertex of {poly.model.name} (1..{n})")
        p = np.asarray(vertices[key], float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError(None, f"vertex {key}", "expected three finite coordinates")
        idx.append(int(key) - 1)
        Q.append(p)
    return np.array(idx, int), np.array(Q).reshape(-1, 3)


def _kabsch(P, Q):
    """Rotation R minimising Σ |R (P_i − P̄) − (Q_i − Q̄)|² (det +1)."""
    H = (P - P.mean(0)).T @ (Q - Q.mean(0))
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    return Vt.T @ D @ U.T


def _dims_jacobian(model, dims, idx):
    """∂(object-frame vertices idx)/∂dims, (k, 3, n_dims), central differences (the vertex functions
    are polynomials of low degree in the dimensions; linear for the models of seed 000: exact)."""
    dims = np.asarray(dims, float)
    out = np.zeros((len(idx), 3, dims.size))
    for i in range(dims.size):
        h = 1e-3 * max(1.0, abs(dims[i]))
        dp, dm = dims.copy(), dims.copy()
        dp[i] += h
        dm[i] -= h
        out[:, :, i] = (model.vertices(dp)[idx] - model.vertices(dm)[idx]) / (2 * h)
    return out


def _jacobian(poly, value, idx):
    """∂(world vertices idx)/∂tangent at ``value``, (3k, tangent_dim), in the tangent order of the var."""
    R, _, d = poly.split(value)
    P = poly.model.vertices(d)[idx]
    k = len(idx)
    nt, nr = poly.n_trans, poly.n_rot
    J = np.zeros((k, 3, poly.tangent_dim))
    J[:, :nt, :nt] = np.eye(3)[:nt, :nt]
    for j in range(nr):
        axis = np.zeros(3)
        axis[3 - nr + j] = 1.0
        J[:, :, nt + j] = np.cross(axis, P) @ R.T  # R (e × p)
    J[:, :, nt + nr:] = np.einsum("ab,kbi->kai", R, _dims_jacobian(poly.model, d, idx))
    return J.reshape(3 * k, -1)


def fit_polyhedron(poly, vertices: dict, base=None, max_iterations: int = MAX_ITERATIONS) -> StartFit:
    """The least-squares pose and dimensions of ``poly`` (a PolyhedronVar) for world ``vertices``
    ``{1-based vertex number: (x, y, z)}`` (module docstring).

    ``base``: an ambient value whose dimensions start the fit and stand for the undetermined ones,
    and, for the ground pose, whose tilt and Z0 are kept (default ``poly.value_from()``: the design,
    upright on z = 0). Raises InputError for a vertex number outside the model or non-finite
    coordinates; ProblemError for fewer than three vertices, collinear ones, or vertices that leave a
    pose component (or a combination of dimensions) undetermined, naming it."""
    idx, Q = _targets(poly, vertices)
    what = f"the vertices given for {poly.label}"
    if len(idx) < 3:
        raise ProblemError(f"{what}: {len(idx)} vertices determine no pose; at least 3 non-collinear are needed")
    sv = np.linalg.svd(Q - Q.mean(0), compute_uv=False)
    if not sv[1] > RANK_RTOL * max(sv[0], 1e-300):
        raise ProblemError(f"{what}: the vertices are collinear (or coincide) and determine no pose")
    base = poly.value_from() if base is None else poly.check_value(np.asarray(base, float))
    Rb, tb, db = poly.split(base)
    P = poly.model.vertices(db)[idx]
    Rk = _kabsch(P, Q)
    if poly.pose == "free":
        R = Rk
        t = Q.mean(0) - R @ P.mean(0)
    else:
        M = Rb.T @ Rk
        R = Rb @ Rz(np.arctan2(M[1, 0] - M[0, 1], M[0, 0] + M[1, 1]))
        t = np.r_[(Q.mean(0) - R @ P.mean(0))[:2], tb[2]]
    value = poly.value_from(R, t, db)
    size = max(float(np.max(np.abs(poly.model.design))), float(np.ptp(Q, axis=0).max()), 1e-300)
    nt, nr = poly.n_trans, poly.n_rot
    scale = np.r_[np.ones(nt), np.full(nr, 1.0 / size), np.ones(poly.model.n_dims)]
    # dimensions that move no given vertex are held at their base value
    Jd = _dims_jacobian(poly.model, db, idx).reshape(3 * len(idx), -1)
    held = np.linalg.norm(Jd, axis=0) <= 1e-12 * max(1.0, float(np.abs(Jd).max(initial=0.0)))
    free = np.r_[np.ones(nt + nr, bool), ~held]

    def residual(v):
        return (poly.vertices(v)[idx] - Q).reshape(-1)

    r = residual(value)
    cost = float(r @ r)
    it = 0
    for it in range(1, max_iterations + 1):
        J = _jacobian(poly, value, idx)[:, free] * scale[free]
        U, s, Vt = np.linalg.svd(J, full_matrices=False)
        if not s[-1] > RANK_RTOL * s[0]:
            lead = int(np.flatnonzero(free)[np.argmax(np.abs(Vt[-1]))])
            raise ProblemError(f"{what}: {poly.describe(lead)} is not determined by them")
        step = np.zeros(poly.tangent_dim)
        step[free] = -(Vt.T @ ((U.T @ r) / s)) * scale[free]
        lam = 1.0
        while True:
            trial = poly.retract(value, lam * step)
            rt = residual(trial)
            if float(rt @ rt) <= cost or lam < 1e-6:
                break
            lam *= 0.5
        value, r, cost = trial, rt, float(rt @ rt)
        if float(np.max(np.abs(lam * step / scale))) <= STEP_RTOL * size:
            break
    res = -r.reshape(-1, 3)
    names = tuple(n for n, h in zip(poly.model.dim_names, held) if h)
    return StartFit(value, tuple(int(i) + 1 for i in idx), res, float(np.sqrt(np.mean(np.sum(res**2, 1)))), names, it)


def polyhedron_start(poly, vertices: dict, base=None) -> np.ndarray:
    """The ambient value of ``poly`` (pose and dimensions) that best fits world ``vertices``
    ``{1-based number: (x, y, z)}``: :func:`fit_polyhedron`'s ``value`` (dimensions no given vertex
    depends on stay at ``base``'s, default the design; see there for the errors)."""
    return fit_polyhedron(poly, vertices, base).value
