"""The CAD bridge: cadquery / OpenCascade for CSG parts (docs/primitives.md, "CAD bridge").

- :func:`build_solid` builds the B-rep of a :mod:`lp.primitives.csg` tree (from its design values or
  from adjusted solid values);
- :func:`identify_edges` names every B-rep edge by the primitive surfaces it lies on and gives its
  parametric curve (:mod:`lp.primitives.curves`) with the t-range the edge covers, checked against
  OpenCascade's own edge geometry;
- :func:`hlr` runs OpenCascade's exact hidden-line removal (``HLRBRep_Algo``) for an ``lp`` camera
  (visible and hidden edge and outline pieces, 3D polylines) and :class:`RayCaster` the exact ray test;
  the visible samples of a part built on them are :mod:`lp.primitives.visibility`'s;
- :func:`export_step`, :func:`export_stl` write the (adjusted) part;
- :func:`from_cadquery` reads a user's own cadquery part made of planes, cylinders, cones and spheres.

The adjustment core never imports this module: it sees the ``Var``/``Curve`` objects only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cadquery as cq
import numpy as np
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Surface
from OCP.BRepBuilderAPI import BRepBuilderAPI_GTransform, BRepBuilderAPI_Transform
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCone, BRepPrimAPI_MakeCylinder, BRepPrimAPI_MakeSphere
from OCP.BRepTools import BRepTools
from OCP.BRepTopAdaptor import BRepTopAdaptor_FClass2d
from OCP.GCPnts import GCPnts_QuasiUniformDeflection
from OCP.GeomAbs import GeomAbs_Cone, GeomAbs_Cylinder, GeomAbs_Plane, GeomAbs_Sphere
from OCP.gp import gp_Dir, gp_GTrsf, gp_Lin, gp_Mat, gp_Pnt, gp_Pnt2d, gp_Trsf, gp_Vec
from OCP.HLRAlgo import HLRAlgo_Projector
from OCP.HLRBRep import HLRBRep_Algo, HLRBRep_HLRToShape, HLRBRep_TypeOfResultingEdge
from OCP.IntCurvesFace import IntCurvesFace_ShapeIntersector
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_IN, TopAbs_REVERSED
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopoDS import TopoDS
from OCP.TopTools import TopTools_IndexedDataMapOfShapeListOfShape, TopTools_IndexedMapOfShape

from lp.camera import Camera, distort_normalized, affine
from lp.variables import Values, Var

from lp.primitives import csg
from lp.primitives.curves import (CylinderCylinderCurve, PlaneConeCurve, PlaneCylinderAxialCurve, PlaneCylinderCurve, SurfaceCurve,
                                  PlaneEllipsoidCurve, PlanePlaneLine, PlaneSphereCircle, SphereSphereCircle)
from lp.primitives.solids import CylinderVar, FrustumVar, PlaneVar, SphereVar
from lp.primitives.surfaces import Surface, ops, frame_around, vadd, vcomb, vcross, vdot, vperp, vscale, vsub

__all__ = [
    "EdgeFeature", "EdgeReport", "UnsupportedEdge", "UnsupportedFace",
    "RayCaster", "pixels_from_normalized",
    "build_solid", "identify_edges", "hlr", "HLRResult", "export_step", "export_stl", "write_step", "parameter_lines",
    "from_cadquery", "CadModel",
    "ON_SURFACE_REL_TOL", "AGREEMENT_TOL",
    "make_trsf", "resolve_leaves", "occ_shape", "Topology", "curve_points_at", "is_periodic",
    "part_owners", "owners_of", "value_for", "curved_surface_of",
]

#: an edge (or face) lies on a primitive surface when its sampled points are within this fraction of
#: the part's size (bounding-box diagonal) from it (first-order distance |F| / |∇F|).
ON_SURFACE_REL_TOL = 1e-7

#: largest allowed distance (mm) between OpenCascade's edge geometry and the parametric curve.
AGREEMENT_TOL = 1e-6

#: points sampled on every edge for identification; the agreement check uses AGREEMENT_SAMPLES.
ID_SAMPLES = 17
AGREEMENT_SAMPLES = 65


class UnsupportedEdge(ValueError):
    """A B-rep edge that no pair of the supported surfaces/curves explains."""


class UnsupportedFace(ValueError):
    """A face whose OCC surface type is not plane, cylinder, cone or sphere (:func:`from_cadquery`)."""


# ================================================================================================
# Building the solid
# ================================================================================================


def make_trsf(R, t) -> gp_Trsf:
    """An OpenCascade ``gp_Trsf`` of the rigid motion ``p -> R p + t`` (``R`` 3 x 3 rotation, ``t`` 3-vector)."""
    R = np.asarray(R, float)
    t = np.asarray(t, float)
    tr = gp_Trsf()
    tr.SetValues(R[0, 0], R[0, 1], R[0, 2], t[0], R[1, 0], R[1, 1], R[1, 2], t[1], R[2, 0], R[2, 1], R[2, 2], t[2])
    return tr


def _leaf_shape(kind: str, shape: dict, R, t):
    """TopoDS_Shape of one primitive in its world pose (``shape`` keys as in :mod:`lp.primitives.csg`)."""
    if kind == "box":
        L, W, H = shape["length"], shape["width"], shape["height"]
        s = BRepPrimAPI_MakeBox(gp_Pnt(-L / 2, -W / 2, 0.0), L, W, H).Shape()
    elif kind == "cylinder":
        s = BRepPrimAPI_MakeCylinder(shape["radius"], shape["height"]).Shape()
    elif kind == "frustum":
        s = BRepPrimAPI_MakeCone(shape["down_radius"], shape["up_radius"], shape["height"]).Shape()
    elif kind == "sphere":
        s = BRepPrimAPI_MakeSphere(shape["radius"]).Shape()
    elif kind == "spheroid":
        s = BRepPrimAPI_MakeSphere(1.0).Shape()
        g = gp_GTrsf()
        g.SetVectorialPart(gp_Mat(shape["a"], 0, 0, 0, shape["b"], 0, 0, 0, shape["c"]))
        s = BRepBuilderAPI_GTransform(s, g, True).Shape()
    else:  # pragma: no cover - guarded by csg
        raise ValueError(f"unknown primitive kind {kind!r}")
    return BRepBuilderAPI_Transform(s, make_trsf(R, t), True).Shape()


_SHAPE_KEYS = {"down radius": "down_radius", "up radius": "up_radius", "A": "a", "C": "c", "B": "b"}


def _geometry_from_value(pl: csg.PlacedLeaf, var: Var, value) -> tuple:
    """(kind, shape, R, t) of a leaf from a solid variable's ambient value."""
    R, t, sh = var.split(value)
    if R is None:
        R = np.eye(3)
    shape = {_SHAPE_KEYS.get(k, k): v for k, v in sh.items()}
    kind = pl.kind
    if kind == "spheroid" and "b" not in shape:
        shape["b"] = shape["a"]
    return kind, shape, np.asarray(R, float), np.asarray(t, float)


@dataclass
class _Leaf:
    placed: csg.PlacedLeaf
    var: Var
    value: np.ndarray
    kind: str
    shape: dict
    R: np.ndarray
    t: np.ndarray


def resolve_leaves(part: csg.Node, values=None) -> list:
    """Every leaf of ``part`` with its solid variable and value.

    ``values``: None (design values of the tree, fresh variables), a :class:`Values` holding solid
    variables named like the leaves, or a dict {leaf name: ambient value}; leaves it does not name
    keep their design value (with a fresh variable).
    """
    placed = part.leaves()
    if values is None:
        variables, vals = part.variables()
        return [_Leaf(pl, variables[pl.name], vals[variables[pl.name]], pl.kind, dict(pl.shape), pl.R, pl.t)
                for pl in placed]
    by_name = {}
    for k, v in values.items():
        by_name[k.name if isinstance(k, Var) else str(k)] = (k, v)
    out = []
    design = None
    for pl in placed:
        if pl.name not in by_name:  # not adjusted: the design value
            if design is None:
                design = part.variables()
            var = design[0][pl.name]
            out.append(_Leaf(pl, var, design[1][var], pl.kind, dict(pl.shape), pl.R, pl.t))
            continue
        key, value = by_name[pl.name]
        var = key if isinstance(key, Var) else csg.solid_var_class(pl)(pl.name)
        value = var.check_value(value)
        kind, shape, R, t = _geometry_from_value(pl, var, value)
        out.append(_Leaf(pl, var, value, kind, shape, R, t))
    return out


#: fuzzy tolerance (model units) of the booleans retried when the exact ones fail: adjusted leaves
#: whose faces were flush in the design are flush only to a fraction of a σ, and OCC's exact booleans
#: can fail on such near-coincident faces.
FUZZY_TOLERANCE = 1e-3


def _boolean(node, a, b, tol=None):
    if isinstance(node, csg.Union):
        return a.fuse(b, tol=tol)
    if isinstance(node, csg.Difference):
        return a.cut(b, tol=tol)
    return a.intersect(b, tol=tol)


def _build(node, leaf_shapes, tol=None):
    if isinstance(node, csg.Leaf):
        return leaf_shapes[node.name]
    if isinstance(node, csg.Transform):
        return _build(node.node, leaf_shapes, tol)  # the leaves already carry their world poses
    a, b = _build(node.a, leaf_shapes, tol), _build(node.b, leaf_shapes, tol)
    r = _boolean(node, a, b, tol)
    try:
        r = r.clean()  # merge the faces a boolean split (ShapeUpgrade_UnifySameDomain)
    except Exception:  # OCC fails on some near-coincident faces (Standard_OutOfRange)
        if tol is None:
            r = _boolean(node, a, b, FUZZY_TOLERANCE)
            try:
                r = r.clean()
            except Exception:
                pass
    if not r.Solids():
        raise ValueError(f"the boolean {type(node).__name__} of {node.a!r} and {node.b!r} is empty")
    return r


def build_solid(part: csg.Node, values=None) -> cq.Shape:
    """The B-rep (``cadquery.Shape``) of a CSG part.

    ``values`` (optional): adjusted solid values (a :class:`lp.variables.Values` with the part's solid
    variables, matched by leaf name, or a dict {leaf name: ambient value}) overriding the design shape
    and pose of the leaves — used to export the adjusted part; leaves it does not name keep their
    design. Every boolean is followed by
    cadquery's ``clean()`` (ShapeUpgrade_UnifySameDomain), which merges coplanar and co-cylindrical
    faces. When OCC's exact booleans fail on near-coincident faces (``clean()`` raising, or an invalid
    result), they are redone as fuzzy booleans with ``FUZZY_TOLERANCE``. Raises ValueError for an
    empty result or a B-rep that is invalid (``BRepCheck_Analyzer``) either way.
    """
    leaves = resolve_leaves(part, values)
    shapes = {lf.placed.leaf.name: cq.Shape.cast(_leaf_shape(lf.kind, lf.shape, lf.R, lf.t)) for lf in leaves}
    shape = _build(part, shapes)
    if not BRepCheck_Analyzer(shape.wrapped).IsValid():  # retry with fuzzy booleans
        shape = _build(part, shapes, FUZZY_TOLERANCE)
        if not BRepCheck_Analyzer(shape.wrapped).IsValid():
            raise ValueError("the CSG part does not give a valid B-rep (BRepCheck_Analyzer)")
    return shape


# ================================================================================================
# Topology and sampling helpers
# ================================================================================================


def occ_shape(shape):
    """The OpenCascade ``TopoDS_Shape`` of ``shape``: a cadquery Shape's wrapped shape, a Workplane's
    shape (a compound when it holds several), anything else unchanged. A Workplane without a shape
    raises ValueError."""
    if isinstance(shape, cq.Workplane):
        vals = [v for v in shape.vals() if isinstance(v, cq.Shape)]
        if not vals:
            raise ValueError("the Workplane holds no shape")
        shape = vals[0] if len(vals) == 1 else cq.Compound.makeCompound(vals)
    return shape.wrapped if isinstance(shape, cq.Shape) else shape


class Topology:
    """Indexed faces and edges (1-based, TopExp.MapShapes order) and the edge → faces map."""

    def __init__(self, shape):
        self.shape = occ_shape(shape)
        self.fmap = TopTools_IndexedMapOfShape()
        TopExp.MapShapes_s(self.shape, TopAbs_FACE, self.fmap)
        self.emap = TopTools_IndexedMapOfShape()
        TopExp.MapShapes_s(self.shape, TopAbs_EDGE, self.emap)
        self.e2f = TopTools_IndexedDataMapOfShapeListOfShape()
        TopExp.MapShapesAndAncestors_s(self.shape, TopAbs_EDGE, TopAbs_FACE, self.e2f)
        self.faces = [TopoDS.Face_s(self.fmap.FindKey(i)) for i in range(1, self.fmap.Extent() + 1)]
        self.edges = [TopoDS.Edge_s(self.emap.FindKey(i)) for i in range(1, self.emap.Extent() + 1)]

    def edge_faces(self, i: int) -> list:
        """1-based indices of the distinct faces around edge i (1-based)."""
        lst = self.e2f.FindFromKey(self.edges[i - 1])
        out = []
        for f in lst:
            j = self.fmap.FindIndex(f)
            if j not in out:
                out.append(j)
        return out

    def is_seam(self, i: int) -> bool:
        faces = self.edge_faces(i)
        return len(faces) == 1 and BRep_Tool.IsClosed_s(self.edges[i - 1], self.faces[faces[0] - 1])

    def is_degenerated(self, i: int) -> bool:
        return BRep_Tool.Degenerated_s(self.edges[i - 1])

    def size(self) -> float:
        bb = cq.Shape.cast(self.shape).BoundingBox()
        return float(math.sqrt(bb.xlen ** 2 + bb.ylen ** 2 + bb.zlen ** 2))


def _edge_type(edge) -> str:
    return BRepAdaptor_Curve(edge).GetType().name


def _face_type(face) -> str:
    return BRepAdaptor_Surface(face).GetType().name


def _edge_points(edge, n: int) -> tuple:
    a = BRepAdaptor_Curve(edge)
    u = np.linspace(a.FirstParameter(), a.LastParameter(), n)
    return np.array([a.Value(x).Coord() for x in u]), u


def _face_points(face, n: int = 9) -> np.ndarray:
    """Up to n² points strictly inside a face (UV grid classified by BRepTopAdaptor_FClass2d)."""
    ad = BRepAdaptor_Surface(face)
    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    cls = BRepTopAdaptor_FClass2d(face, 1e-9)
    pts = []
    for m in (n, 3 * n):
        for u in np.linspace(u0, u1, m + 2)[1:-1]:
            for v in np.linspace(v0, v1, m + 2)[1:-1]:
                if cls.Perform(gp_Pnt2d(u, v)) == TopAbs_IN:
                    pts.append(ad.Value(u, v).Coord())
        if len(pts) >= 3:
            break
    return np.array(pts, float).reshape(-1, 3)


def _distance_to_surface(surface: Surface, params: dict, p: np.ndarray) -> np.ndarray:
    """First-order distance |F| / |∇F| of points p (N, 3) from a surface (inf where undefined, e.g.
    on a cone's axis)."""
    with np.errstate(all="ignore"):
        F = surface.implicit(params, p)
        g = np.linalg.norm(surface.gradient(params, p), axis=-1)
        d = np.abs(F) / np.maximum(g, 1e-300)
    return np.where(np.isfinite(d), d, np.inf)


# ================================================================================================
# Edge identification
# ================================================================================================


@dataclass
class EdgeFeature:
    """A B-rep edge identified as a parametric curve.

    ``curve``: the :class:`lp.curves.Curve` (its ``vars`` are the part's solid variables);
    ``t_range``: (t_min, t_max) covered by the edge; ``edge_type``: OpenCascade's GeomAbs name of the
    edge curve (``GeomAbs_Line``, ``GeomAbs_Circle``, ``GeomAbs_BSplineCurve``...); ``surfaces``: the
    two primitive surfaces the curve is built from; ``label``: a readable name.

    Also: ``edge_index`` and ``faces`` (1-based, TopExp.MapShapes order of the built solid), ``on``:
    every primitive surface the edge lies on (coincident ones included), ``agreement``: the largest
    distance (mm) found between the OCC edge and the curve (both directions), ``closed``: whether the
    edge is a closed loop, ``curve_values``: the ambient values of ``curve.vars`` used.
    """

    curve: object
    t_range: tuple
    edge_type: str
    surfaces: tuple
    label: str
    edge_index: int = 0
    faces: tuple = ()
    on: tuple = ()
    agreement: float = float("nan")
    closed: bool = False
    curve_values: list = field(default_factory=list, repr=False)

    def points(self, n: int = 50, values=None) -> np.ndarray:
        """n points of the curve over its t-range (numpy)."""
        t = np.linspace(self.t_range[0], self.t_range[1], n)
        return curve_points_at(self.curve, self.curve_values if values is None else values, t)


@dataclass
class EdgeReport:
    """What :func:`identify_edges` found: the features, plus seams and degenerated edges (not image
    features: a seam is where a periodic face closes on itself) and the unsupported edges' messages."""

    features: list
    seams: list
    degenerated: list
    errors: list
    n_edges: int

    def __iter__(self):
        return iter(self.features)

    def __len__(self):
        return len(self.features)

    def __getitem__(self, i):
        return self.features[i]


def curve_points_at(curve, values, t) -> np.ndarray:
    """Points (N x 3, numpy) of ``curve`` at the parameters ``t`` for its ``values`` (a
    :class:`SurfaceCurve` through its numpy path, any other curve through ``points``)."""
    if isinstance(curve, SurfaceCurve):
        return curve.points_np(values, t)
    return curve.points(values, t)


def _defined_points(curve, values, t) -> np.ndarray:
    """:func:`curve_points_at` with NaN rows, and no warning, where t is outside the curve's domain at
    these values: a feature's t-range comes from the B-rep edge at the values it was identified with (and
    :func:`lp.image.association.extend_features` widens it), while the values move during a measurement, e.g.
    the axial line of a plane ∩ cylinder (:class:`PlaneCylinderAxialCurve`) ends where the tilted plane
    leaves the cylinder (|cos β| > 1). NaN is the answer "no point here": callers drop those rows."""
    with np.errstate(invalid="ignore"):
        return curve_points_at(curve, values, t)


def is_periodic(curve, values, scale) -> bool:
    """True when ``curve`` repeats with period 2π in t for ``values`` (three probe parameters agree to
    1e-9 × ``scale``, the part's size); False when it does not or cannot be evaluated there."""
    t = np.array([0.1, 1.3, 2.9])
    try:
        a = curve_points_at(curve, values, t)
        b = curve_points_at(curve, values, t + 2 * np.pi)
    except Exception:  # pragma: no cover - defensive
        return False
    return bool(np.all(np.isfinite(a)) and np.max(np.linalg.norm(a - b, axis=1)) < 1e-9 * scale)


def _refine_t(curve, values, p, t, iters: int = 12):
    """Gauss-Newton on |P(t) − p|² per point, from t; returns (t, distances)."""
    t = np.asarray(t, float).copy()
    for _ in range(iters):
        h = 1e-6 * np.maximum(1.0, np.abs(t))
        P = curve_points_at(curve, values, t)
        dP = (curve_points_at(curve, values, t + h) - curve_points_at(curve, values, t - h)) / (2 * h)[:, None]
        g = np.einsum("ij,ij->i", dP, dP)
        step = np.einsum("ij,ij->i", P - p, dP) / np.where(g > 0, g, 1.0)
        step = np.where(np.isfinite(step), step, 0.0)
        t -= step
        if np.all(np.abs(step) < 1e-13 * np.maximum(1.0, np.abs(t))):
            break
    d = np.linalg.norm(curve_points_at(curve, values, t) - p, axis=1)
    return t, np.where(np.isfinite(d), d, np.inf)


def _start_t(curve, values, p, normals, scale):
    """Closed-form starting t for points p on the curve: the curve's ``init_t`` for rays through p
    along ``normals`` (a surface normal, transverse to the curve), started well before p."""
    d = normals / np.linalg.norm(normals, axis=1)[:, None]
    t = np.empty(len(p))
    for i in range(len(p)):  # one ray origin per point
        t[i] = curve.init_t(values, p[i] - scale * d[i], d[i:i + 1])[0]
    return t


def _edge_u_project(edge_adaptor, q, u0, u_lo, u_hi):
    """Distance from q to the OCC edge by Newton on the edge parameter from u0 (clamped)."""
    P, V1, V2 = gp_Pnt(), gp_Vec(), gp_Vec()
    u = u0
    for _ in range(30):
        edge_adaptor.D2(u, P, V1, V2)
        r = np.array(P.Coord()) - q
        d1, d2 = np.array(V1.Coord()), np.array(V2.Coord())
        g = r @ d1
        H = d1 @ d1 + r @ d2
        if H <= 0:
            H = d1 @ d1
        if H == 0:
            break
        un = min(max(u - g / H, u_lo), u_hi)
        if abs(un - u) < 1e-14 * max(1.0, abs(u)):
            u = un
            break
        u = un
    edge_adaptor.D0(u, P)
    return float(np.linalg.norm(np.array(P.Coord()) - q))


class _Fit:
    """A curve fitted to an edge: branch, t of the samples, t-range, agreement."""

    def __init__(self, curve, values, t_range, agreement, closed):
        self.curve, self.values, self.t_range, self.agreement, self.closed = curve, values, t_range, agreement, closed


def _fit_curve(curve, values, edge, scale, normals_fn) -> _Fit | None:
    """Fit ``curve`` to the OCC ``edge``: t of dense edge samples (closed form + Newton), unwrap for
    periodic curves, check monotone, then measure the agreement both ways. None if it does not fit."""
    with np.errstate(all="ignore"):
        return _fit_curve_inner(curve, values, edge, scale, normals_fn)


def _fit_curve_inner(curve, values, edge, scale, normals_fn):
    pts, u = _edge_points(edge, AGREEMENT_SAMPLES)
    try:
        t0 = _start_t(curve, values, pts, normals_fn(pts), scale)
        t, d = _refine_t(curve, values, pts, t0)
    except Exception:
        return None
    if not np.all(np.isfinite(t)) or np.max(d) > 1e3 * AGREEMENT_TOL + 1e-9 * scale:
        return None
    periodic = is_periodic(curve, values, scale)
    if periodic:
        t = np.concatenate([[t[0]], t[0] + np.cumsum((np.diff(t) + np.pi) % (2 * np.pi) - np.pi)])
    dt = np.diff(t)
    if not (np.all(dt > 0) or np.all(dt < 0)):
        return None
    closed = bool(np.linalg.norm(pts[0] - pts[-1]) < 1e-9 * scale) and periodic
    lo, hi = (t[0], t[-1]) if t[-1] > t[0] else (t[-1], t[0])
    if closed:
        hi = lo + 2 * np.pi
    # reverse direction: curve points over the t-range must lie on the edge
    ad = BRepAdaptor_Curve(edge)
    tr = np.linspace(lo, hi, AGREEMENT_SAMPLES)
    Q = curve_points_at(curve, values, tr)
    ts = t if t[-1] > t[0] else t[::-1]
    us = u if t[-1] > t[0] else u[::-1]
    u_guess = np.interp(tr, ts, us)
    back = max(_edge_u_project(ad, q, ug, ad.FirstParameter(), ad.LastParameter()) for q, ug in zip(Q, u_guess))
    return _Fit(curve, values, (float(lo), float(hi)), float(max(np.max(d), back)), closed)


def _candidate_curves(sa: Surface, sb: Surface) -> list:
    """The intersection curves (with their branches) of two surfaces, best first."""
    kinds = (sa.kind, sb.kind)
    out = []
    if kinds == ("plane", "plane"):
        out.append(PlanePlaneLine(sa, sb))
    elif set(kinds) == {"plane", "cylinder"}:
        pl, cy = (sa, sb) if sa.kind == "plane" else (sb, sa)
        out += [PlaneCylinderCurve(pl, cy), PlaneCylinderAxialCurve(pl, cy, 1), PlaneCylinderAxialCurve(pl, cy, -1)]
    elif set(kinds) == {"plane", "cone"}:
        pl, co = (sa, sb) if sa.kind == "plane" else (sb, sa)
        out.append(PlaneConeCurve(pl, co))
    elif set(kinds) == {"plane", "sphere"}:
        pl, sp = (sa, sb) if sa.kind == "plane" else (sb, sa)
        out.append(PlaneSphereCircle(pl, sp))
    elif kinds == ("sphere", "sphere"):
        out.append(SphereSphereCircle(sa, sb))
    elif set(kinds) == {"plane", "ellipsoid"}:
        pl, el = (sa, sb) if sa.kind == "plane" else (sb, sa)
        out.append(PlaneEllipsoidCurve(pl, el))
    elif kinds == ("cylinder", "cylinder"):
        for big, small in ((sa, sb), (sb, sa)):
            out += [CylinderCylinderCurve(big, small, 1), CylinderCylinderCurve(big, small, -1)]
    return out


def _fit_pair(sa, sb, values_of, edge, scale, plane_first=True):
    """Best fitting curve of a surface pair for the edge, or None."""
    best = None
    for curve in _candidate_curves(sa, sb):
        vals = [values_of(v) for v in curve.vars]
        # starting rays along a surface normal: the plane's first (the closed forms intersect rays with
        # it), else each surface in turn (the last is the one CylinderCylinderCurve.init_t uses)
        order = sorted(curve.surfaces, key=lambda s: (s.kind != "plane", -curve.surfaces.index(s)))
        for ns in order:
            prm = ns.params(values_of(ns.owner))

            def normals_fn(p, s=ns, prm=prm):
                g = s.gradient(prm, p)
                return np.where(np.linalg.norm(g, axis=1)[:, None] > 0, g, 1.0)

            fit = _fit_curve(curve, vals, edge, scale, normals_fn)
            if fit is not None and (best is None or fit.agreement < best.agreement):
                best = fit
            if best is not None and best.agreement <= AGREEMENT_TOL:
                return best
    return best


class _SurfaceIndex:
    """All primitive surfaces of some solid variables, with containment in their own solid."""

    def __init__(self, owners: list, scale: float):
        """``owners``: (var, value) pairs (each var once)."""
        self.scale = scale
        self.items = []  # (surface, var, params)
        self.value_of = {}
        self.leaf_surfaces = {}
        for var, value in owners:
            self.value_of[id(var)] = value
            self.leaf_surfaces[id(var)] = [(s, s.params(value)) for s in var.surfaces()]
            for s, prm in self.leaf_surfaces[id(var)]:
                self.items.append((s, var, prm))

    def values_of(self, var):
        return self.value_of[id(var)]

    def on(self, p: np.ndarray, tol: float, contained: str = "all") -> list:
        """Surfaces the points p lie on (within tol) whose owning primitive contains the points
        (``contained``: "all" points, or "any": at least one)."""
        out = []
        for s, var, prm in self.items:
            d = _distance_to_surface(s, prm, p)
            if np.max(d) > tol:
                continue
            inside = np.ones(len(p), bool)
            for s2, prm2 in self.leaf_surfaces[id(var)]:
                if s2 == s:
                    continue
                with np.errstate(all="ignore"):
                    F = s2.implicit(prm2, p) / np.maximum(np.linalg.norm(s2.gradient(prm2, p), axis=-1), 1e-300)
                inside &= ~(F > tol)  # NaN (a cone's axis) counts as inside
            if (inside.all() if contained == "all" else inside.any()):
                out.append((s, int(inside.sum())))
        return out


def _label(s: Surface) -> str:
    return f"{s.owner.name}:{s.name}"


def identify_edges(part_or_shape, values=None, strict: bool = True, shape=None,
                   agreement_tol: float = AGREEMENT_TOL) -> EdgeReport:
    """Identify every B-rep edge of a CSG part with a parametric curve.

    For each edge of the built solid (``build_solid(part, values)``, or ``shape`` if given), points
    sampled on the OCC edge (``BRepAdaptor_Curve``) are tested against every primitive surface of
    the part: a surface "holds" the edge when all points are within ``ON_SURFACE_REL_TOL`` × the part's
    size of it (first-order distance |F|/|∇F| of :meth:`Surface.implicit`) **and** inside or on the
    surface's own primitive (each primitive is convex, the intersection of its surfaces' half-spaces),
    which sorts out coincident surfaces (a cube's top plane and a cylinder's top plane at the same
    height). The two surfaces of the edge's adjacent B-rep faces (identified the same way from points
    inside the faces) are tried first; when their pair has no curve class (e.g. a cylinder meeting a
    cone on a shared rim) any other pair of holding surfaces with one of them is tried, the solid's own
    rims first. The curve (:mod:`lp.primitives.curves`, or :class:`PlaneCylinderAxialCurve` for a plane
    parallel to a cylinder's axis) is fitted to the edge: t of each sample from the curve's closed-form
    ``init_t`` refined by Gauss-Newton, the branch (±1 curves) with the best fit, periodic parameters
    unwrapped, giving the t-range; the agreement is the largest distance between the OCC edge and the
    curve, both ways, and must be ≤ ``agreement_tol`` (default ``AGREEMENT_TOL``, 1e-6 mm).
    ``shape``: the already built solid of ``part`` (default: built here).

    Seams (a periodic face closing on itself) and degenerated edges (sphere poles) are listed
    separately. Edges no pair explains are collected as messages naming the OCC edge type and the
    faces (or, when a curve was found but OpenCascade's own edge — a B-spline approximation — is
    farther from it than ``agreement_tol``, that distance); with ``strict`` (default) an
    :class:`UnsupportedEdge` is raised listing them all.
    """
    if isinstance(part_or_shape, csg.Node):
        part = part_or_shape
        leaves = resolve_leaves(part, values)
        if shape is None:
            shape = build_solid(part, values)
    else:
        raise TypeError("identify_edges needs an lp.primitives.csg part (use from_cadquery for a cadquery shape)")
    topo = Topology(shape)
    scale = topo.size()
    tol = ON_SURFACE_REL_TOL * scale
    index = _SurfaceIndex([(lf.var, lf.value) for lf in leaves], scale)

    face_cands = {}

    def faces_surfaces(j):
        if j not in face_cands:
            p = _face_points(topo.faces[j - 1])
            c = index.on(p, tol, contained="any") if len(p) else []
            face_cands[j] = [s for s, _ in sorted(c, key=lambda x: -x[1])]
        return face_cands[j]

    features, seams, degenerated, errors = [], [], [], []
    for i in range(1, len(topo.edges) + 1):
        edge = topo.edges[i - 1]
        faces = topo.edge_faces(i)
        if topo.is_degenerated(i):
            degenerated.append(i)
            continue
        if topo.is_seam(i):
            fs = faces_surfaces(faces[0])
            seams.append((i, _label(fs[0]) if fs else f"face {faces[0]}"))
            continue
        etype = _edge_type(edge)
        p, _ = _edge_points(edge, ID_SAMPLES)
        on = [s for s, _ in index.on(p, tol, contained="all")]
        adj = [faces_surfaces(j) for j in faces]
        if len(adj) == 2 and adj[0] and adj[1] and adj[0][0] == adj[1][0] and len(on) == 1:
            seams.append((i, _label(on[0]) + " (split of one surface)"))
            continue
        adjacent = [s for group in adj for s in group if s in on]
        pairs = []
        if len(adj) == 2:
            pairs += [(a, b) for a in adj[0] for b in adj[1] if a in on and b in on and a != b]
        others = [(a, b) for a in adjacent for b in on if b != a]
        others.sort(key=lambda ab: (ab[0].owner is not ab[1].owner,))
        pairs += [ab for ab in others if ab not in pairs and (ab[1], ab[0]) not in pairs]
        fit, near = None, None
        for a, b in pairs:
            fit = _fit_pair(a, b, index.values_of, edge, scale)
            if fit is not None and fit.agreement <= agreement_tol:
                break
            if fit is not None and (near is None or fit.agreement < near.agreement):
                near = fit
            fit = None
        if fit is None:
            names = " and ".join(str(j) for j in faces)
            on_txt = ", ".join(_label(s) for s in on) or "no primitive surface"
            if near is not None:
                errors.append(f"edge {i} is a {etype} between faces {names}: its curve {near.curve.name} is "
                              f"{near.agreement:.1e} mm from OpenCascade's edge, more than {agreement_tol:g} mm "
                              f"(OpenCascade's approximation of the intersection)")
            else:
                errors.append(f"edge {i} is a {etype} between faces {names}: not a supported curve "
                              f"(it lies on {on_txt})")
            continue
        label = f"edge {i} ({etype}): {fit.curve.name}"
        features.append(EdgeFeature(fit.curve, fit.t_range, etype, tuple(fit.curve.surfaces), label, i,
                                    tuple(faces), tuple(on),
                                    fit.agreement, fit.closed, fit.values))
    report = EdgeReport(features, seams, degenerated, errors, len(topo.edges))
    if strict and errors:
        raise UnsupportedEdge("; ".join(errors))
    return report


# ================================================================================================
# Hidden-line removal
# ================================================================================================

#: polyline deflection (mm) used to discretise HLR result edges.
HLR_DEFLECTION = 1e-3


def _projector(camera: Camera, focus: float):
    """A perspective ``HLRAlgo_Projector`` equal to the lp camera's pinhole, and the shift to apply
    to the shape first.

    HLRAlgo puts the eye at (0, 0, focus) of its view frame, looking along −Z, and projects onto
    Z = 0: X = x f/(f − z). With the view frame p_v = F R_cam_world (p − C) + (0, 0, f),
    F = diag(1, −1, −1), that is X = f x_cam/z_cam, Y = −f y_cam/z_cam: the normalised image
    coordinates times f (distortion and the affine part are applied afterwards, by lp).

    OpenCascade's perspective HLR ignores the *translation* of the projector's transformation when it
    computes outlines and hides edges (measured: its outlines are the contour generators seen from
    Rᵀ(0, 0, f) instead of C, and visibility transitions behind curved silhouettes move with f), while
    its projection uses it. So the projector is a pure rotation M = F R_cam_world and the shape is
    moved by ``shift = Mᵀ (0, 0, f) − C`` instead, which puts the camera centre at the eye; the 3D
    results are moved back by −shift.
    """
    R = camera.pose.R_cam_world
    C = camera.pose.C_world
    M = np.diag([1.0, -1.0, -1.0]) @ R
    shift = M.T @ np.array([0.0, 0.0, focus]) - C
    return HLRAlgo_Projector(make_trsf(M, np.zeros(3)), True, float(focus)), shift


def _compound_edges(c) -> list:
    if c.IsNull():
        return []
    ex = TopExp_Explorer(c, TopAbs_EDGE)
    out = []
    while ex.More():
        out.append(TopoDS.Edge_s(ex.Current()))
        ex.Next()
    return out


def _polyline(edge, deflection=HLR_DEFLECTION) -> np.ndarray:
    a = BRepAdaptor_Curve(edge)
    d = GCPnts_QuasiUniformDeflection(a, deflection)
    if not d.IsDone() or d.NbPoints() < 2:
        u = np.linspace(a.FirstParameter(), a.LastParameter(), 50)
        return np.array([a.Value(x).Coord() for x in u])
    return np.array([d.Value(i).Coord() for i in range(1, d.NbPoints() + 1)])


@dataclass
class HLRResult:
    """3D polylines of the visible / hidden parts of sharp + smooth edges and of outlines, and the
    2D polylines (normalised image coordinates × focus) OpenCascade produced for the same parts."""

    visible: list
    hidden: list
    outline_visible: list
    outline_hidden: list
    visible_2d: list
    focus: float


def hlr(shape, camera: Camera, focus: float | None = None) -> HLRResult:
    """Exact hidden-line removal (``HLRBRep_Algo``) of a shape for an lp camera (perspective; see
    :func:`_projector` for the translation OpenCascade's perspective HLR needs).

    Returns 3D polylines of the visible and hidden parts (``HLRBRep_HLRToShape.CompoundOfEdges(...,
    In3d=True)``) of the sharp, smooth (G1) and seam-like (RgN) edges, of the outlines, and the 2D
    polylines of the visible sharp edges (for checking the projector against the camera).
    """
    focus = float(camera.intrinsics.fx if focus is None else focus)
    projector, shift = _projector(camera, focus)
    moved = BRepBuilderAPI_Transform(occ_shape(shape), make_trsf(np.eye(3), shift), True).Shape()
    algo = HLRBRep_Algo()
    algo.Add(moved)
    algo.Projector(projector)
    algo.Update()
    algo.Hide()
    h = HLRBRep_HLRToShape(algo)
    T = HLRBRep_TypeOfResultingEdge
    kinds = (T.HLRBRep_Sharp, T.HLRBRep_Rg1Line, T.HLRBRep_RgNLine)

    def get(types, visible, in3d):
        out = []
        for ty in types:
            for e in _compound_edges(h.CompoundOfEdges(ty, visible, in3d)):
                out.append(_polyline(e) - (shift if in3d else 0.0))
        return out

    return HLRResult(get(kinds, True, True), get(kinds, False, True), get((T.HLRBRep_OutLine,), True, True),
                     get((T.HLRBRep_OutLine,), False, True), get((T.HLRBRep_Sharp,), True, False), focus)


def pixels_from_normalized(camera: Camera, x, y) -> np.ndarray:
    """Pixels of ideal normalised image coordinates (distortion then affine, as lp.camera)."""
    I = camera.intrinsics
    xd, yd = distort_normalized(x, y, I.k1, I.k2, I.k3, I.p1, I.p2)
    u, v = affine(xd, yd, I.fx, I.fy, I.cx, I.cy, I.skew)
    return np.stack([u, v], axis=-1)


class RayCaster:
    """Exact occlusion test: does the segment from the projection centre to a point cross the solid?

    ``IntCurvesFace_ShapeIntersector`` intersects the line with every face; intersections closer to
    the point than ``eps`` (its own faces) are ignored.
    """

    def __init__(self, shape, tol: float = 1e-7):
        self.inter = IntCurvesFace_ShapeIntersector()
        self.inter.Load(occ_shape(shape), tol)

    def occluded(self, C, P, eps) -> np.ndarray:
        C = np.asarray(C, float)
        P = np.atleast_2d(np.asarray(P, float))
        eps = np.broadcast_to(np.asarray(eps, float), (len(P),))
        out = np.zeros(len(P), bool)
        for i, p in enumerate(P):
            d = p - C
            L = float(np.linalg.norm(d))
            if L - eps[i] <= 0:
                continue
            self.inter.Perform(gp_Lin(gp_Pnt(*C), gp_Dir(*(d / L))), 0.0, L - eps[i])
            out[i] = self.inter.NbPnt() > 0
        return out


def value_for(values, var):
    """The value of ``var`` in ``values`` (a :class:`Values` or a dict keyed by variables or by their names);
    KeyError when it has none."""
    if var in values:
        return values[var]
    for k, v in values.items():
        if (k.name if isinstance(k, Var) else k) == var.name:
            return v
    raise KeyError(f"no value for {var.label}")


def part_owners(part: csg.Node, values=None) -> list:
    """(var, value) of every primitive of the CSG ``part``, in :func:`resolve_leaves` order.

    ``values``: as for :func:`resolve_leaves` (None, a :class:`Values` or {leaf name: value}).
    The list is what :func:`lp.primitives.visibility.visible_samples` and
    :func:`lp.primitives.visibility.part_visibility` take as ``owners``.
    """
    return [(lf.var, lf.value) for lf in resolve_leaves(part, values)]


def owners_of(features, values=None) -> list:
    """(var, value) of every variable the features' curves use (values from ``values`` if given)."""
    out, seen = [], set()
    for f in features:
        for v, x in zip(f.curve.vars, f.curve_values):
            if id(v) not in seen:
                seen.add(id(v))
                out.append((v, np.asarray(x, float) if values is None else np.asarray(value_for(values, v), float)))
    return out


def curved_surface_of(polylines, owners, size: float) -> list:
    """For each polyline (K, 3) of ``polylines``: (d, surface, var, value) of the curved (not plane)
    primitive surface of ``owners`` ((var, value) pairs) nearest to it, d its largest distance (mm) from
    the polyline's points; None for a polyline of fewer than 2 points or when no owner has a curved
    surface. ``size``: the part's size (:meth:`Topology.size`), the scale of the surface index."""
    index = _SurfaceIndex(owners, size)
    curved = [(s, var, prm) for s, var, prm in index.items if s.kind != "plane"]
    out = []
    for pl in polylines:
        best = None
        if len(pl) >= 2:
            for s, var, prm in curved:
                d = float(np.max(_distance_to_surface(s, prm, pl)))
                if best is None or d < best[0]:
                    best = (d, s, var)
        out.append(None if best is None else (*best, index.value_of[id(best[2])]))
    return out


# ================================================================================================
# Export
# ================================================================================================


def export_step(part: csg.Node, values, path, name: str | None = None, description=()) -> cq.Shape:
    """Write the (adjusted) part as STEP (AP214, OpenCascade's STEP writer); returns the shape written.

    ``name`` (default: the part's CSG expression) is the STEP PRODUCT's name and id and the header's
    FILE_NAME; ``description`` (lines of text, e.g. the parameter values ``"plate.length = 120.0 mm"``,
    default: every primitive's values of :func:`parameter_lines`) goes into the header's
    FILE_DESCRIPTION, which every STEP reader keeps. Raises OSError when the file cannot be written."""
    shape = build_solid(part, values)
    write_step(shape, path, name or str(part), list(description) or parameter_lines(part, values))
    return shape


def parameter_lines(part: csg.Node, values) -> list:
    """``"LEAF.PARAM = VALUE UNIT"`` for every presented parameter of every primitive of ``part`` at
    ``values`` (the lines :func:`export_step` writes into the STEP header)."""
    from lp.kernels import present_function

    lines = []
    leaves = [pl.name for pl in part.leaves()]
    by_name = {var.name: (var, value) for var, value in values.items() if var.name in leaves}
    for leaf in leaves:
        if leaf not in by_name:
            continue
        var, value = by_name[leaf]
        chart = var.chart(value)
        names, units = var.present_names_for(chart)
        p, _ = present_function(var, chart)(value)
        for n, u, x in zip(names, units, np.asarray(p).reshape(-1)):
            lines.append(f"{var.name}.{n} = {float(x)!r}{' ' + u if u else ''}")
    return lines


def write_step(shape, path, name: str, description=()) -> None:
    """Write a cadquery shape as STEP with ``name`` as its PRODUCT's name and id and as the header's
    FILE_NAME, and ``description`` (lines) as the header's FILE_DESCRIPTION. Raises OSError when the
    writer fails."""
    from OCP.APIHeaderSection import APIHeaderSection_MakeHeader
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.Interface import Interface_HArray1OfHAsciiString
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
    from OCP.StepBasic import StepBasic_Product
    from OCP.TCollection import TCollection_HAsciiString

    from lp.environment import environment

    writer = STEPControl_Writer()
    writer.Transfer(shape.wrapped if hasattr(shape, "wrapped") else shape, STEPControl_AsIs)
    model = writer.Model()
    for i in range(1, model.NbEntities() + 1):
        ent = model.Value(i)
        if isinstance(ent, StepBasic_Product):
            ent.SetName(TCollection_HAsciiString(name))
            ent.SetId(TCollection_HAsciiString(name))
    header = APIHeaderSection_MakeHeader(model)
    header.SetName(TCollection_HAsciiString(name))
    header.SetOriginatingSystem(TCollection_HAsciiString(f"lp {environment()['packages'].get('lp') or ''}".strip()))
    lines = [str(x) for x in description] or [name]
    arr = Interface_HArray1OfHAsciiString(1, len(lines))
    for i, line in enumerate(lines, 1):
        arr.SetValue(i, TCollection_HAsciiString(line.replace("'", "")))
    header.SetDescription(arr)
    header.Apply(model)
    if writer.Write(str(path)) != IFSelect_RetDone:
        raise OSError(f"the STEP writer failed on {path}")


def export_stl(part: csg.Node, values, path, tolerance: float = 0.05, angular_tolerance: float = 0.1) -> cq.Shape:
    """Write the (adjusted) part as STL (mesh chord tolerance in mm, angular tolerance in rad)."""
    shape = build_solid(part, values)
    cq.exporters.export(shape, str(path), exportType=cq.exporters.ExportTypes.STL, tolerance=tolerance,
                        angularTolerance=angular_tolerance)
    return shape


# ================================================================================================
# A user's own cadquery part
# ================================================================================================


@dataclass
class CadModel:
    """What :func:`from_cadquery` read.

    ``surfaces``: {name: Surface} (one per distinct geometric surface; faces on the same plane or
    cylinder share it); ``face_names``: {face index (1-based): surface name}; ``variables``/``values``:
    the variable of each surface (PlaneVar, or the side of a CylinderVar / FrustumVar, or a SphereVar)
    and its value; ``features``: the edges as :class:`EdgeFeature`; ``seams``; ``errors``: messages for
    unsupported edges; ``dimensions``: {name: [what has that value]}; ``unmatched``: names of the
    parameter map nothing in the part has.
    """

    shape: object
    surfaces: dict
    face_names: dict
    variables: dict
    values: Values
    features: list
    seams: list
    errors: list
    dimensions: dict
    unmatched: list


def _axis_extent(points, c, a):
    h = (points - c) @ a
    return float(h.min()), float(h.max())


def _surface_from_face(face, j: int, size: float):
    """(kind, Var, value, Surface) for an OCC face, or raise UnsupportedFace."""
    ad = BRepAdaptor_Surface(face)
    ty = ad.GetType()
    reversed_ = face.Orientation() == TopAbs_REVERSED
    pts = _face_points(face)
    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    grid = np.array([ad.Value(u, v).Coord() for u in np.linspace(u0, u1, 9) for v in np.linspace(v0, v1, 9)])
    name = f"face{j}"
    if ty == GeomAbs_Plane:
        pln = ad.Plane()
        n = np.array(pln.Axis().Direction().Coord())
        if reversed_:
            n = -n
        p0 = pts.mean(axis=0) if len(pts) else np.array(pln.Location().Coord())
        p0 = p0 - ((p0 - np.array(pln.Location().Coord())) @ n) * n
        var = PlaneVar(name)
        return "plane", var, PlaneVar.value_from(p0, n), var.surfaces()[0]
    if ty == GeomAbs_Cylinder:
        cyl = ad.Cylinder()
        ax = cyl.Axis()
        c, a = np.array(ax.Location().Coord()), np.array(ax.Direction().Coord())
        lo, hi = _axis_extent(grid, c, a)
        var = CylinderVar(name)
        value = CylinderVar.value_from(c + lo * a, a, cyl.Radius(), max(hi - lo, 1e-6 * size))
        return "cylinder", var, value, var.surface("side")
    if ty == GeomAbs_Cone:
        cone = ad.Cone()
        ax = cone.Axis()
        c, a = np.array(ax.Location().Coord()), np.array(ax.Direction().Coord())
        r_ref, k = cone.RefRadius(), math.tan(cone.SemiAngle())
        lo, hi = _axis_extent(grid, c, a)
        r1, r2 = r_ref + k * lo, r_ref + k * hi
        if min(r1, r2) <= 1e-9 * size:
            raise UnsupportedFace(f"face {j} is a GeomAbs_Cone that reaches its apex: not a supported surface "
                                  f"(a frustum needs two positive radii)")
        var = FrustumVar(name)
        value = FrustumVar.value_from(c + lo * a, a, r1, r2, hi - lo)
        return "cone", var, value, var.surface("side")
    if ty == GeomAbs_Sphere:
        sph = ad.Sphere()
        var = SphereVar(name)
        return "sphere", var, SphereVar.value_from(np.array(sph.Location().Coord()), sph.Radius()), var.surfaces()[0]
    raise UnsupportedFace(f"face {j} is a {ty.name}: not a supported surface (planes, cylinders, cones and "
                          f"spheres only)")


def _same_surface(kind, s1, v1, s2, v2, tol) -> bool:
    p1, p2 = s1.params(v1), s2.params(v2)
    if kind == "plane":
        return abs(p1["normal"] @ p2["normal"] - 1) < 1e-12 and abs((p2["point"] - p1["point"]) @ p1["normal"]) < tol
    if kind == "sphere":
        return np.linalg.norm(p1["center"] - p2["center"]) < tol and abs(p1["radius"] - p2["radius"]) < tol
    a1, a2 = p1["axis"], p2["axis"]
    if abs(abs(a1 @ a2) - 1) > 1e-12:
        return False
    d = p2["point"] - p1["point"]
    if np.linalg.norm(d - (d @ a1) * a1) > tol:
        return False
    if kind == "cylinder":
        return abs(p1["radius"] - p2["radius"]) < tol
    h = d @ a1  # cone: same apex and slope
    return abs(p1["slope"] * (a1 @ a2) - p2["slope"]) < 1e-12 and abs(p1["r0"] + p1["slope"] * h - p2["r0"]) < tol


def from_cadquery(shape, parameter_map: dict | None = None, strict: bool = True,
                  agreement_tol: float = AGREEMENT_TOL) -> CadModel:
    """Read a user's own cadquery part whose faces are planes, cylinders, cones and spheres.

    Every face becomes a primitive surface from its OCC geometry (``gp_Pln``, ``gp_Cylinder``,
    ``gp_Cone``, ``gp_Sphere``), named ``face<j>`` (j: 1-based face index, TopExp.MapShapes order);
    faces on one geometric surface share it (named after the first). Each surface is carried by a
    variable: a :class:`~lp.primitives.solids.PlaneVar`, or the side of a CylinderVar / FrustumVar spanning
    the face's axial extent, or a SphereVar. Edges between two faces become curves exactly as in
    :func:`identify_edges`; any other face type raises :class:`UnsupportedFace`, and an edge no curve
    explains gives a message like "edge 7 is a GeomAbs_BSplineCurve between faces 3 and 5: not a
    supported curve" (raised as :class:`UnsupportedEdge` when ``strict``).

    ``parameter_map`` {name: value} (mm) names the part's design dimensions. The bridge can only
    *find* them: a name is attached to every surface radius (cylinder, sphere, cone end), diameter or
    distance between two parallel planes equal to the value (relative 1e-9); names nothing
    matches are listed in ``unmatched``. It cannot tie the surfaces to those dimensions: the surfaces
    are independent variables, so one "length" does not move two faces together (build a
    :mod:`lp.primitives.csg` part for that), and a cylinder's height or position along its axis (a
    frustum's too) are not determined by its side surface — fix them in the Problem.
    """
    topo = Topology(shape)
    size = topo.size()
    tol = ON_SURFACE_REL_TOL * size
    surfaces, face_names, variables, values = {}, {}, {}, Values()
    per_face = {}
    errors_faces = []
    kinds_of = {}
    for j, face in enumerate(topo.faces, start=1):
        try:
            kind, var, value, surf = _surface_from_face(face, j, size)
        except UnsupportedFace as e:
            errors_faces.append(str(e))
            continue
        same = next((nm for nm, s in surfaces.items()
                     if kinds_of[nm] == kind and _same_surface(kind, s, values[s.owner], surf, value, tol)), None)
        if same is None:
            surfaces[var.name] = surf
            variables[var.name] = var
            values[var] = var.check_value(value)
            kinds_of[var.name] = kind
            same = var.name
        face_names[j] = same
        per_face[j] = surfaces[same]
    if errors_faces:
        raise UnsupportedFace("; ".join(errors_faces))

    def values_of(v):
        return values[v]

    features, seams, errors = [], [], []
    for i in range(1, len(topo.edges) + 1):
        edge = topo.edges[i - 1]
        faces = topo.edge_faces(i)
        if topo.is_degenerated(i):
            continue
        if topo.is_seam(i):
            seams.append((i, face_names[faces[0]]))
            continue
        etype = _edge_type(edge)
        names = " and ".join(str(j) for j in faces)
        if len(faces) != 2 or per_face[faces[0]] == per_face[faces[1]]:
            errors.append(f"edge {i} is a {etype} on face(s) {names} only: not a supported curve")
            continue
        sa, sb = per_face[faces[0]], per_face[faces[1]]
        fit = _fit_pair(sa, sb, values_of, edge, size)
        if fit is None or fit.agreement > agreement_tol:
            extra = "" if fit is None else f" (best fit {fit.agreement:.2e} mm off)"
            errors.append(f"edge {i} is a {etype} between faces {names}: not a supported curve{extra}")
            continue
        features.append(EdgeFeature(fit.curve, fit.t_range, etype, tuple(fit.curve.surfaces),
                                    f"edge {i} ({etype}): {face_names[faces[0]]} ∩ {face_names[faces[1]]}",
                                    i, tuple(faces), (sa, sb), fit.agreement, fit.closed, fit.values))
    dims, unmatched = _match_dimensions(parameter_map or {}, surfaces, values, kinds_of)
    model = CadModel(shape, surfaces, face_names, variables, values, features, seams, errors, dims, unmatched)
    if strict and errors:
        raise UnsupportedEdge("; ".join(errors))
    return model


def _match_dimensions(pmap, surfaces, values, kinds_of):
    dims, unmatched = {}, []
    items = [(nm, s, s.params(values[s.owner])) for nm, s in surfaces.items()]
    for name, value in pmap.items():
        value = float(value)
        hits = []

        def close(x):
            return abs(x - value) <= 1e-9 * max(1.0, abs(value))

        for nm, s, p in items:
            k = kinds_of[nm]
            if k in ("cylinder", "sphere"):
                if close(p["radius"]):
                    hits.append(f"radius of {nm} ({k})")
                if close(2 * p["radius"]):
                    hits.append(f"diameter of {nm} ({k})")
            if k == "cone":
                R, t, sh = s.owner.split(values[s.owner])
                for key in ("down radius", "up radius"):
                    if close(sh[key]):
                        hits.append(f"{key.split()[0]} radius of {nm} (cone, at the face's end)")
        planes = [(nm, p) for nm, s, p in items if kinds_of[nm] == "plane"]
        for a in range(len(planes)):
            for b in range(a + 1, len(planes)):
                (na, pa), (nb, pb) = planes[a], planes[b]
                parallel = abs(pa["normal"] @ pb["normal"]) > 1 - 1e-12
                if parallel and close(abs((pb["point"] - pa["point"]) @ pa["normal"])):
                    hits.append(f"distance between {na} and {nb} (parallel planes)")
        if hits:
            dims[name] = hits
        else:
            unmatched.append(name)
    return dims, unmatched
