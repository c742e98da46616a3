"""Variable-dimension polyhedral models (seed 000, Breuers, Eindhoven VSS, §2.1, §2.8, Appendix A)
as an adjustment variable, with a straight-line curve per edge and line-segment simulation.

A :class:`PolyhedralModel` is the geometry of a knowledge-base entry of the seed: named *dimension
parameters* (the "dof" of Appendix A, e.g. a cube's three edge lengths), vertices that are functions
of them in the object frame, edges as pairs of vertices and faces as planar polygons (for hidden-line
removal). The models themselves are written once, in the knowledge base (fixtures/vss/, read by
lp.vss, which makes them polyhedra with ``lp.vss.polyhedron.polyhedral_model``; docs/vss.md). The vertex functions use only ``+ − *`` and constants, so the same function gives numpy
values and casadi expressions (the adjustment differentiates them exactly).

:class:`PolyhedronVar` is the model placed in the world: ambient value

    R_world_obj (9, row-major), t_world_obj (3), dimensions (k),      p_world = R p_obj + t

and one of two pose parametrisations (the seed's "a priori geometrical data", §2.1 and the
``set-parameters`` of Table 1, which put edges in the ground plane and make others vertical):

| pose       | tangent                                   | meaning                                              |
| ---------- | ----------------------------------------- | ---------------------------------------------------- |
| ``ground`` | X0, Y0, rot_z, dimensions                 | the object stands on the ground plane z = 0: its frame keeps its tilt and height, it moves in X, Y and turns about its own z axis (vertical) |
| ``free``   | X0, Y0, Z0, rot_x, rot_y, rot_z, dimensions | full rigid pose                                     |

Rotations are updated as ``R ← R · Exp(δθ)`` with δθ in the object frame (docs/conventions.md);
translations and dimensions are additive. A single view of an object of unknown size has a scale
ambiguity (twice as big, twice as far); the ground pose removes it, as the seed's knowledge base
does.

:class:`PolyEdgeCurve` is edge k as an :class:`lp.curves.Curve`: ``P(t) = V_a + t (V_b − V_a)``,
t ∈ [0, 1] on the edge (any t on its line), with a closed-form ``init_t`` (closest approach of the
pixel ray and the edge's line). :class:`PolyEdgePoints` holds the image points of *all* edges of a
polyhedron in one view as one batch (the edge of each row is data), so one compiled kernel serves
every edge of a model; it is the same observation as one :class:`lp.observations.CurvePoints` per
edge.

Points on lines are non-corresponding observations: a segment's endpoints are points somewhere on
the edge's line (each with its own latent t), never identified with vertices, so partly hidden or
clipped segments need no special treatment.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from lp.curves import Curve
from lp.observations import CurvePoints, ImageObservations, View, project_sym
from lp.rotations import exp_so3
from lp.variables import Var, flat3, mat3, orthonormalize, skew_sym

_DEG = 180.0 / np.pi


# ---------------------------------------------------------------------------------------------
# the model (knowledge-base entry)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PolyhedralModel:
    """A polyhedral object model with variable dimensions.

    ``vertex_fn(d)`` returns the vertices in the object frame as a list of 3-tuples built from the
    entries of ``d`` (a sequence of the dimension values, in ``dim_names`` order) with ``+ − *`` and
    constants only. ``edges`` are 0-based vertex pairs (edge k is the seed's edge k + 1);
    ``faces`` are vertex cycles of planar convex polygons, used only to decide what a camera sees.
    ``design`` holds the design dimensions.
    """

    name: str
    dim_names: tuple
    vertex_fn: Callable
    edges: tuple
    faces: tuple
    design: tuple
    description: str = ""
    key: str = field(init=False, repr=False)

    def __post_init__(self):
        if len(self.design) != len(self.dim_names):
            raise ValueError(f"model {self.name}: design has {len(self.design)} values for {len(self.dim_names)} dimensions")
        d = ca.SX.sym("d", len(self.dim_names))
        verts = self.vertex_fn([d[i] for i in range(len(self.dim_names))])
        n = len(verts)
        for a, b in self.edges:
            if not (0 <= a < n and 0 <= b < n and a != b):
                raise ValueError(f"model {self.name}: edge ({a}, {b}) does not join two of its {n} vertices")
        for f in self.faces:
            if len(f) < 3 or any(not 0 <= i < n for i in f):
                raise ValueError(f"model {self.name}: bad face {f}")
        expr = ca.vertcat(*[ca.vertcat(*[ca.SX(c) for c in v]) for v in verts])
        src = repr((self.name, self.dim_names, str(expr), self.edges, self.faces))
        object.__setattr__(self, "key", hashlib.sha1(src.encode()).hexdigest()[:12])
        object.__setattr__(self, "_n_vertices", n)

    @property
    def n_vertices(self) -> int:
        return self._n_vertices

    @property
    def n_dims(self) -> int:
        return len(self.dim_names)

    def vertices(self, dims) -> np.ndarray:
        """Vertices (N, 3) in the object frame for numeric dimensions."""
        d = [float(x) for x in np.asarray(dims, float).reshape(-1)]
        return np.array([[float(c) for c in v] for v in self.vertex_fn(d)], float)

    def vertices_sym(self, dims: list) -> list:
        """Vertices in the object frame as casadi 3-vectors of symbolic dimensions."""
        return [ca.vertcat(*v) for v in self.vertex_fn(list(dims))]


# ---------------------------------------------------------------------------------------------
# the variable
# ---------------------------------------------------------------------------------------------

POSES = ("ground", "free")


@dataclass(frozen=True, eq=False)
class PolyhedronVar(Var):
    """A :class:`PolyhedralModel` placed in the world: pose + dimensions (module docstring)."""

    model: PolyhedralModel = None
    pose: str = "ground"

    kind = "polyhedron"

    def __post_init__(self):
        if not isinstance(self.model, PolyhedralModel):
            raise TypeError("PolyhedronVar needs a PolyhedralModel")
        if self.pose not in POSES:
            raise ValueError(f"pose must be one of {POSES}, not {self.pose!r}")
        dims = tuple(self.model.dim_names)
        k = len(dims)
        if self.pose == "ground":
            trans, rot, t_idx = ("X0", "Y0"), ("rot_z",), (9, 10)
        else:
            trans, rot, t_idx = ("X0", "Y0", "Z0"), ("rot_x", "rot_y", "rot_z"), (9, 10, 11)
        s = object.__setattr__
        s(self, "ambient_dim", 12 + k)
        s(self, "n_trans", len(trans))
        s(self, "n_rot", len(rot))
        s(self, "tangent_names", trans + rot + dims)
        s(self, "tangent_units", ("mm",) * len(trans) + ("rad",) * len(rot) + ("mm",) * k)
        s(self, "additive", t_idx + (None,) * len(rot) + tuple(12 + i for i in range(k)))
        s(self, "present_names", ("X0", "Y0", "Z0", "phi", "omega", "kappa") + dims)
        s(self, "present_units", ("mm",) * 3 + ("deg",) * 3 + ("mm",) * k)

    @property
    def label(self) -> str:
        return f"{self.model.name} '{self.name}'"

    def describe(self, i):
        n = self.tangent_names[i]
        if n.startswith("rot_"):
            return f"the rotation of {self.label} about its {n[-1]} axis"
        if i < self.n_trans:
            return f"the position {n} of {self.label}"
        return f"the dimension {n} of {self.label}"

    # -- values -----------------------------------------------------------------------------
    def value_from(self, R_world_obj=None, t_world_obj=(0.0, 0.0, 0.0), dims=None) -> np.ndarray:
        """Ambient value from a pose (default identity) and dimensions (default the design)."""
        R = np.eye(3) if R_world_obj is None else np.asarray(R_world_obj, float)
        d = self.model.design if dims is None else dims
        return np.concatenate([R.reshape(9), np.asarray(t_world_obj, float).reshape(3), np.asarray(d, float).reshape(-1)])

    @staticmethod
    def split(value):
        """(R_world_obj, t_world_obj, dims) of an ambient value (numpy)."""
        value = np.asarray(value, float)
        return value[:9].reshape(3, 3), value[9:12], value[12:]

    def check_value(self, value):
        v = super().check_value(value)
        v[:9] = orthonormalize(v[:9].reshape(3, 3)).reshape(9)
        return v

    def retract(self, value, delta):
        value, delta = np.asarray(value, float), np.asarray(delta, float)
        out = value.copy()
        nt, nr = self.n_trans, self.n_rot
        out[9:9 + nt] += delta[:nt]
        w = np.zeros(3)
        w[3 - nr:] = delta[nt:nt + nr]
        out[:9] = (value[:9].reshape(3, 3) @ exp_so3(w)).reshape(9)
        out[12:] += delta[nt + nr:]
        return out

    def retract_sym(self, value, delta):
        nt, nr = self.n_trans, self.n_rot
        w = ca.vertcat(*([0] * (3 - nr) + [delta[nt + j] for j in range(nr)]))
        R = mat3(value) @ (ca.SX.eye(3) + skew_sym(w))
        t = ca.vertcat(*[value[9 + j] + (delta[j] if j < nt else 0) for j in range(3)])
        parts = [flat3(R), t]
        if self.model.n_dims:
            parts.append(value[12:] + delta[nt + nr:])
        return ca.vertcat(*parts)

    def present_sym(self, value, chart=None):
        # seed 002's angles of R_world_obj = R_y(−φ) R_x(ω) R_z(κ) (as lp.primitives.solids); with the
        # ground pose and an upright start φ = ω = 0 and κ is the heading
        R = mat3(value)
        ang = ca.vertcat(ca.atan2(-R[0, 2], R[2, 2]), ca.asin(-R[1, 2]), ca.atan2(R[1, 0], R[1, 1])) * _DEG
        return ca.vertcat(value[9], value[10], value[11], ang, value[12:])

    def point_sym(self, value):
        """The object frame's origin (for distance priors)."""
        return value[9:12]

    # -- geometry ---------------------------------------------------------------------------
    def vertices(self, value) -> np.ndarray:
        """World vertices (N, 3) of an ambient value."""
        R, t, d = self.split(value)
        return self.model.vertices(d) @ R.T + t

    def vertices_sym(self, value) -> list:
        """World vertices as casadi 3-vectors of a symbolic ambient value."""
        R = mat3(value)
        t = value[9:12]
        return [R @ p + t for p in self.model.vertices_sym([value[12 + i] for i in range(self.model.n_dims)])]

    def edges(self) -> list:
        """One :class:`PolyEdgeCurve` per model edge."""
        return [PolyEdgeCurve(self, k) for k in range(len(self.model.edges))]


# ---------------------------------------------------------------------------------------------
# edges as curves
# ---------------------------------------------------------------------------------------------


def segment_init_t(A, B, origin, directions):
    """Parameter t of the segment A + t (B − A) closest to each ray origin + s·direction (unit
    directions (N, 3)); rays parallel to the line get the foot of the origin."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    e = B - A
    L = float(np.linalg.norm(e))
    if L == 0.0:
        return np.zeros(len(directions))
    d = e / L
    w0 = np.asarray(origin, float) - A
    b = directions @ d
    dr = directions @ w0
    ee = w0 @ d
    denom = 1.0 - b * b
    par = np.abs(denom) < 1e-12
    s = np.where(par, ee, (ee - b * dr) / np.where(par, 1.0, denom))
    return s / L


class PolyEdgeCurve(Curve):
    """Edge k of a :class:`PolyhedronVar`: ``P(t) = V_a + t (V_b − V_a)``; t = 0 at vertex a, 1 at b."""

    def __init__(self, poly: PolyhedronVar, edge: int, name: str | None = None):
        if not isinstance(poly, PolyhedronVar):
            raise TypeError("PolyEdgeCurve needs a PolyhedronVar")
        self.vars = (poly,)
        self.edge = int(edge)
        self.a, self.b = poly.model.edges[self.edge]
        self.name = name or f"{poly.name} edge {self.edge + 1}"

    def cache_key(self):
        poly = self.vars[0]
        return (poly.model.key, poly.pose, self.a, self.b)

    def point_sym(self, values, t, center=None):
        V = self.vars[0].vertices_sym(values[0])
        return V[self.a] + t * (V[self.b] - V[self.a])

    def init_t(self, values, origin, directions):
        V = self.vars[0].vertices(values[0])
        return segment_init_t(V[self.a], V[self.b], origin, directions)


class _EdgeSet(Curve):
    """The edges of the rows of a :class:`PolyEdgePoints` batch (numeric points only; the batch
    builds its own residual)."""

    def __init__(self, poly: PolyhedronVar, edge_index: np.ndarray):
        self.vars = (poly,)
        self.edge_index = edge_index
        self.name = f"edges of {poly.name}"

    def cache_key(self):
        return (self.vars[0].model.key, self.vars[0].pose, "edge set")

    def points(self, values, t, center=None):
        V = self.vars[0].vertices(values[0])
        E = np.asarray(self.vars[0].model.edges)[self.edge_index]
        t = np.asarray(t, float).reshape(-1, 1)
        return V[E[:, 0]] + t * (V[E[:, 1]] - V[E[:, 0]])

    def points_kernel(self):  # nothing to compile: points() is numpy
        return None


class PolyEdgePoints(CurvePoints):
    """Image points on the edges of one polyhedron in one view, each with its own latent t.

    ``edge_index[i]`` is the (0-based) model edge of row i. Per-row data: the pixel, then one-hot
    selectors of the edge's two vertices, so the residual ``project(V_a + t (V_b − V_a)) − q`` of
    every edge is one symbolic form (one compiled kernel per model).
    """

    kind = "edge point"

    def __init__(self, view: View, poly: PolyhedronVar, edge_index, q, sigma=1.0, label: str = "", t0=None):
        ImageObservations.__init__(self, view, q, sigma, label or f"edges of {poly.label} in {view.name}")
        self.poly = poly
        self.edge_index = np.asarray(edge_index, int).reshape(-1)
        if self.edge_index.shape != (self.n,):
            raise ValueError(f"{self.label}: one edge index per pixel is needed")
        ne = len(poly.model.edges)
        if np.any((self.edge_index < 0) | (self.edge_index >= ne)):
            raise ValueError(f"{self.label}: edge indices must be in 0..{ne - 1}")
        self.curve = _EdgeSet(poly, self.edge_index)
        self.t0 = None if t0 is None else np.asarray(t0, float).reshape(self.n, 1)

    @property
    def signature(self):
        return (type(self).__name__, self.poly.model.key, self.poly.pose)

    def data(self):
        nv = self.poly.model.n_vertices
        E = np.asarray(self.poly.model.edges)[self.edge_index]
        sel = np.zeros((self.n, 2 * nv))
        sel[np.arange(self.n), E[:, 0]] = 1.0
        sel[np.arange(self.n), nv + E[:, 1]] = 1.0
        return np.hstack([self.q, sel])

    def residual_sym(self, gvals, latent, data):
        intr, pose, pv = gvals[0], gvals[1], gvals[2]
        nv = self.poly.model.n_vertices
        V = self.poly.vertices_sym(pv)
        Pa = sum((data[2 + i] * V[i] for i in range(nv)), ca.SX.zeros(3))
        Pb = sum((data[2 + nv + i] * V[i] for i in range(nv)), ca.SX.zeros(3))
        return project_sym(intr, pose, Pa + latent[0] * (Pb - Pa)) - data[0:2]

    def init_latent(self, values, cameras):
        if self.t0 is not None:
            return self.t0.copy()
        origin, dirs = cameras[self.view].ray(self.q)
        V = self.poly.vertices(values[self.poly])
        t = np.zeros(self.n)
        for e in np.unique(self.edge_index):
            rows = self.edge_index == e
            a, b = self.poly.model.edges[e]
            t[rows] = segment_init_t(V[a], V[b], origin, dirs[rows])
        return t.reshape(self.n, 1)

    def row_labels(self):
        return np.array([f"{self.label} edge {e + 1} #{i}" for i, e in enumerate(self.edge_index)], dtype=object)


# ---------------------------------------------------------------------------------------------
# hidden lines and line-segment images
# ---------------------------------------------------------------------------------------------


def occluded(points, center, faces_world, skip=(), tol=1e-9):
    """Mask (N,) of the points hidden from ``center`` by any of the planar convex polygons
    ``faces_world`` (list of (m, 3) arrays) except those whose index is in ``skip``.

    A point is hidden when the segment from the centre to it crosses a polygon strictly inside
    (boundary contacts do not hide) and strictly between the two ends.
    """
    P = np.atleast_2d(np.asarray(points, float))
    C = np.asarray(center, float)
    D = P - C
    hidden = np.zeros(len(P), bool)
    for k, F in enumerate(faces_world):
        if k in skip:
            continue
        F = np.asarray(F, float)
        n = np.zeros(3)
        for i in range(len(F)):  # Newell's normal
            n += np.cross(F[i], F[(i + 1) % len(F)])
        nn = np.linalg.norm(n)
        if nn == 0:
            continue
        n /= nn
        den = D @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            s = ((F[0] - C) @ n) / den
        ok = (np.abs(den) > 1e-12) & (s > tol) & (s < 1.0 - tol)
        if not ok.any():
            continue
        X = C + s[:, None] * D
        scale = max(float(np.ptp(F, axis=0).max()), 1e-300)
        inside = ok.copy()
        for i in range(len(F)):
            e = F[(i + 1) % len(F)] - F[i]
            side = np.cross(e, X - F[i]) @ n
            inside &= side > tol * scale * np.linalg.norm(e)
        hidden |= inside
    return hidden


def visible_segments(poly: PolyhedronVar, value, camera, n_samples: int = 400, margin_px: float = 1.0,
                     min_length_px: float = 5.0, occluders=()) -> list:
    """The visible part of each edge in a camera: list of (edge index, t_start, t_end, q_start,
    q_end) with pixels (2,) of the ends, for edges with a visible run of at least ``min_length_px``.

    Hidden-line removal by ray casting against the model's faces (those containing the edge are
    skipped) and the world polygons ``occluders`` (each (k, 3), convex planar: other objects' faces),
    plus the image frame (``margin_px`` inside it) and z_cam > 0. An edge split by an occluder keeps
    its longest visible run; run ends are refined by bisection.
    """
    V = poly.vertices(value)
    faces = [V[list(f)] for f in poly.model.faces] + [np.asarray(f, float) for f in occluders]
    w, h = camera.intrinsics.width, camera.intrinsics.height
    out = []
    for k, (a, b) in enumerate(poly.model.edges):
        skip = {i for i, f in enumerate(poly.model.faces) if a in f and b in f}

        def seen(t, a=a, b=b, skip=skip):
            t = np.atleast_1d(np.asarray(t, float))
            P = V[a] + t[:, None] * (V[b] - V[a])
            z = camera.pose.to_cam(P)[:, 2]
            ok = z > 0
            q = np.full((len(t), 2), np.nan)
            if ok.any():
                q[ok] = camera.project(P[ok])
            if w and h:
                with np.errstate(invalid="ignore"):
                    ok &= (q[:, 0] >= -0.5 + margin_px) & (q[:, 0] <= w - 0.5 - margin_px)
                    ok &= (q[:, 1] >= -0.5 + margin_px) & (q[:, 1] <= h - 0.5 - margin_px)
            ok &= ~occluded(P, camera.pose.C_world, faces, skip)
            return ok

        ts = np.linspace(0.0, 1.0, n_samples)
        vis = seen(ts)
        if not vis.any():
            continue
        # longest run of visible samples
        best, start = (0, -1, -1), None
        for i, v in enumerate(np.append(vis, False)):
            if v and start is None:
                start = i
            elif not v and start is not None:
                if i - start > best[0]:
                    best = (i - start, start, i - 1)
                start = None
        _, i0, i1 = best

        def refine(t_in, t_out):
            for _ in range(40):
                m = 0.5 * (t_in + t_out)
                if seen(m)[0]:
                    t_in = m
                else:
                    t_out = m
            return t_in

        t0 = ts[i0] if i0 == 0 else refine(ts[i0], ts[i0 - 1])
        t1 = ts[i1] if i1 == n_samples - 1 else refine(ts[i1], ts[i1 + 1])
        q0, q1 = camera.project(V[a] + t0 * (V[b] - V[a])), camera.project(V[a] + t1 * (V[b] - V[a]))
        if np.linalg.norm(q1 - q0) >= min_length_px:
            out.append((k, float(t0), float(t1), q0, q1))
    return out


def noisy_segments(segments, sigma: float, rng: np.random.Generator):
    """(edge_index (2n,), q (2n, 2)): both endpoints of each segment with independent N(0, σ²)
    noise on u and v (σ in px; 0 for exact data)."""
    e = np.repeat([s[0] for s in segments], 2)
    q = np.array([p for s in segments for p in (s[3], s[4])], float).reshape(-1, 2)
    if sigma > 0:
        q = q + rng.normal(0.0, sigma, size=q.shape)
    return e, q
