"""Object models of recognition (seed 001 §3): from CAD (cadquery/OpenCascade shapes, lp part files,
STEP files) and from one stereo observation; their JSON file; the visibility of model points
(docs/recognition.md, "Models").

A model (:class:`lp.recognition.data.Model`) holds model vertices and arcs (the same records as the
data features) and model points sampled at equal spacing along its edges, each with the normals of
the two faces that meet there.

- :func:`model_from_shape`, :func:`model_from_part`, :func:`model_from_step`: the CAD-based modeller;
- :func:`model_from_stereo`: the sensor-based modeller;
- :func:`save_model`, :func:`load_model`, :func:`load_any`: files;
- :func:`visible`: which model points a pose and a set of viewpoints let be observed.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from lp.errors import InputError
from lp.rotations import check_rotation
from lp.recognition.data import Arc, Boundaries3D, Features, Model, Vertex, unit

__all__ = ["SMOOTH_DEG", "MODEL_FORMAT", "MODEL_VERSION", "visible_mask", "Visibility", "model_from_shape", "model_from_part",
           "model_from_step", "model_from_stereo", "save_model", "load_model", "load_any", "visible"]

#: two faces whose normals along their common edge differ by less than this (degrees) at every
#: sample are tangent-continuous: the edge is not seen and is not a feature; two edges whose
#: tangents at a common vertex are within this of opposite are tangent-continuous there: no vertex.
SMOOTH_DEG = 1.0

#: the ``format`` key of a model file and its ``version``.
MODEL_FORMAT = "lp.recognition.model"
MODEL_VERSION = 1

#: samples per edge for the tangent-continuity test of its two faces.
_SMOOTH_SAMPLES = 9


# ------------------------------------------------------------------------------------------------
# CAD-based modeller
# ------------------------------------------------------------------------------------------------


def _face_normal(face, edge, u: float) -> np.ndarray:
    """The unit outward normal of ``face`` at the point of parameter ``u`` of ``edge`` (via the edge's
    curve on the face; BRepGProp_Face takes the face's orientation into account)."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve2d
    from OCP.BRepGProp import BRepGProp_Face
    from OCP.gp import gp_Pnt, gp_Vec
    uv = BRepAdaptor_Curve2d(edge, face).Value(u)
    pnt, vec = gp_Pnt(), gp_Vec()
    BRepGProp_Face(face).Normal(uv.X(), uv.Y(), pnt, vec)
    n = np.array(vec.Coord())
    nn = float(np.linalg.norm(n))
    return n / nn if nn > 0 else np.full(3, np.nan)


def _edge_samples(adaptor, spacing: float) -> tuple:
    """Parameters and points at the middles of ``n = max(1, round(L / spacing))`` equal-length
    intervals of the curve (so no point falls on a vertex): (u (n,), points (n, 3), length L)."""
    from OCP.GCPnts import GCPnts_AbscissaPoint
    u0, u1 = adaptor.FirstParameter(), adaptor.LastParameter()
    L = GCPnts_AbscissaPoint.Length_s(adaptor)
    n = max(1, int(round(L / spacing)))
    us = []
    for k in range(n):
        s = (k + 0.5) * L / n
        us.append(GCPnts_AbscissaPoint(adaptor, s, u0).Parameter() if L > 0 else 0.5 * (u0 + u1))
    us = np.array(us)
    pts = np.array([adaptor.Value(float(x)).Coord() for x in us])
    return us, pts, L


def _tangent(adaptor, u: float) -> np.ndarray:
    from OCP.gp import gp_Pnt, gp_Vec
    p, v = gp_Pnt(), gp_Vec()
    adaptor.D1(u, p, v)
    return unit(v.Coord())


def model_from_shape(shape, name: str, spacing: float = 2.0, source: str = "") -> Model:
    """The model of a cadquery/OpenCascade shape (a solid, a compound, a shell; a ``cadquery.Shape``,
    a ``Workplane`` or a ``TopoDS_Shape``), in the shape's own coordinates (the model frame).

    Feature edges are the B-rep edges that are seen as edges: degenerated edges, seam edges (an edge
    bounding the same face on both sides, as a cylinder's seam) and edges between tangent-continuous
    faces (normals within :data:`SMOOTH_DEG` all along) are left out. Then

    - model points: along every feature edge at the middles of ``round(L / spacing)`` equal intervals
      (length L; at least one point), with the unit outward normals of its two faces at each point
      (``normals[:, 1]`` NaN for an edge of one face only); ``edge`` is the edge's 1-based index in
      :class:`lp.primitives.cad.Topology`;
    - model vertices: at each B-rep vertex, one :class:`Vertex` per pair of feature-edge ends there
      that bound a common face and are not tangent-continuous (a box corner: 3); ``u1``, ``u2`` the
      edges' unit tangents pointing away from the vertex, ``sources`` their edge indices;
    - model arcs: a closed circular edge gives one ``Arc(full=True)`` at its first point; an arc of a
      circle gives one Arc at each end, tangent pointing into the arc.

    ``spacing`` (mm) > 0. ValueError for a shape without feature edges or a bad spacing.
    """
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GeomAbs import GeomAbs_Circle
    from OCP.TopAbs import TopAbs_VERTEX
    from OCP.TopExp import TopExp
    from OCP.TopoDS import TopoDS
    from OCP.TopTools import TopTools_IndexedMapOfShape

    from lp.primitives.cad import Topology

    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"model_from_shape: spacing must be positive, not {spacing!r}")
    topo = Topology(shape)
    vmap = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(topo.shape, TopAbs_VERTEX, vmap)
    cos_smooth = math.cos(math.radians(SMOOTH_DEG))

    points, normals, edge_ids, arcs = [], [], [], []
    ends = {}  # vertex index -> list of (edge index, away tangent, faces)
    for i in range(1, len(topo.edges) + 1):
        e = topo.edges[i - 1]
        if topo.is_degenerated(i) or topo.is_seam(i):
            continue
        fids = topo.edge_faces(i)
        if not fids:
            continue  # a free edge (a wire): no face, not an edge of the object
        faces = [topo.faces[f - 1] for f in fids[:2]]
        a = BRepAdaptor_Curve(e)
        u0, u1 = a.FirstParameter(), a.LastParameter()
        if len(faces) == 2:
            us = np.linspace(u0, u1, _SMOOTH_SAMPLES)
            cos = [float(_face_normal(faces[0], e, float(x)) @ _face_normal(faces[1], e, float(x))) for x in us]
            if min(cos) > cos_smooth:
                continue  # tangent-continuous faces: not seen as an edge
        us, pts, _ = _edge_samples(a, spacing)
        nrm = np.full((len(us), 2, 3), np.nan)
        for k, x in enumerate(us):
            for f, face in enumerate(faces):
                nrm[k, f] = _face_normal(face, e, float(x))
        points.append(pts)
        normals.append(nrm)
        edge_ids.append(np.full(len(us), i))
        closed = bool(a.IsClosed())
        if a.GetType() == GeomAbs_Circle:
            circ = a.Circle()
            center = np.array(circ.Location().Coord())
            radius = float(circ.Radius())
            for which, u in ((0, u0),) if closed else ((0, u0), (1, u1)):
                p = np.array(a.Value(u).Coord())
                t = _tangent(a, u) * (1.0 if which == 0 else -1.0)
                arcs.append(Arc(p=p, tangent=t, center=center, normal=unit(np.cross(t, center - p)),
                                radius=radius, full=closed, source=i))
        for which, u, v in ((0, u0, TopExp.FirstVertex_s(e)), (1, u1, TopExp.LastVertex_s(e))):
            if v.IsNull():
                continue
            t = _tangent(a, u) * (1.0 if which == 0 else -1.0)
            ends.setdefault(vmap.FindIndex(v), []).append((i, t, set(fids)))
    if not points:
        raise ValueError(f"model {name!r}: the shape has no feature edges")
    vertices = []
    for vi in sorted(ends):
        br = ends[vi]
        p = np.array(BRep_Tool.Pnt_s(TopoDS.Vertex_s(vmap.FindKey(vi))).Coord())
        for a_ in range(len(br)):
            for b_ in range(a_ + 1, len(br)):
                (ea, ta, fa), (eb, tb, fb) = br[a_], br[b_]
                if not (fa & fb) or float(ta @ tb) < -cos_smooth:
                    continue
                vertices.append(Vertex(p=p.copy(), u1=ta, u2=tb, sources=(ea, eb)))
    return Model(name=name, features=Features(vertices=vertices, arcs=arcs), points=np.concatenate(points),
                 normals=np.concatenate(normals), edge=np.concatenate(edge_ids), spacing=float(spacing),
                 source=source)


def model_from_part(path, name: str | None = None, spacing: float = 2.0) -> Model:
    """The model of the part ``name`` (None: the file's only part) of the lp scene file ``path``
    (:func:`lp.scene.parts.load_part`), built at the part's **design** values (the dimensions and pose
    the file's primitives give, not its ``initial`` or ``true`` overrides), so the model frame is the
    world frame of the design part. ``reference`` is ``{"file": str(path), "part": name}``.
    InputError naming the file and key for a bad file or an unknown part (load_part's)."""
    from lp.primitives.cad import build_solid
    from lp.scene.parts import load_part

    loaded = load_part(path, name)
    entry = loaded.entry
    try:
        shape = build_solid(entry.node, entry.design)
        m = model_from_shape(shape, entry.name, spacing=spacing, source=f"{path} part {entry.name}")
    except ValueError as exc:
        raise InputError(path, f"parts.{entry.name}", f"no model: {exc}") from None
    m.reference = {"file": str(path), "part": entry.name}
    return m


def model_from_step(path, name: str | None = None, spacing: float = 2.0) -> Model:
    """The model of the shape in the STEP file ``path`` (``cadquery.importers.importStep``, mm), named
    ``name`` (None: the file's stem). InputError naming the file when it cannot be read or holds no
    shape with edges."""
    import cadquery as cq

    from lp.primitives.cad import occ_shape

    path = Path(path)
    if not path.is_file():
        raise InputError(path, None, "no such file")
    try:
        wp = cq.importers.importStep(str(path))
        shape = occ_shape(wp)
    except Exception as exc:  # OCC's reader raises its own types
        raise InputError(path, None, f"cannot read the STEP file: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    try:
        return model_from_shape(shape, name or path.stem, spacing=spacing, source=str(path))
    except ValueError as exc:
        raise InputError(path, None, f"no model: {exc}") from None


# ------------------------------------------------------------------------------------------------
# sensor-based modeller
# ------------------------------------------------------------------------------------------------


def _resample(seg: np.ndarray, spacing: float) -> np.ndarray:
    """Points at the middles of ``round(L / spacing)`` equal arc-length intervals of a polyline."""
    if len(seg) == 1:
        return seg.copy()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(seg, axis=0), axis=1))])
    L = float(s[-1])
    if L == 0.0:
        return seg[:1].copy()
    n = max(1, int(round(L / spacing)))
    x = (np.arange(n) + 0.5) * L / n
    return np.column_stack([np.interp(x, s, seg[:, k]) for k in range(3)])


def _transform_features(f: Features, R: np.ndarray, t: np.ndarray) -> Features:
    """``f`` mapped by p -> R p + t (vectors by R)."""
    vs = [Vertex(p=R @ v.p + t, u1=R @ v.u1, u2=R @ v.u2, sources=v.sources) for v in f.vertices]
    arcs = [Arc(p=R @ a.p + t, tangent=R @ a.tangent, center=R @ a.center + t, normal=R @ a.normal,
                radius=a.radius, full=a.full, source=a.source) for a in f.arcs]
    return Features(vertices=vs, arcs=arcs)


def model_from_stereo(boundaries: Boundaries3D, name: str, features: Features | None = None,
                      spacing: float = 2.0, frame=None) -> Model:
    """The sensor-based model (§3) of one stereo observation.

    The model points are the data points resampled along each segment at the middles of
    ``round(L / spacing)`` equal arc-length intervals (``edge`` = the segment's index); the features
    are ``features`` (None: :func:`lp.recognition.features.extract_features` of ``boundaries``). A
    stereo observation does not say which faces meet at an edge, only that it was seen from the
    cameras, so each point gets one normal, the unit direction to the mean of
    ``boundaries.viewpoints``, and a NaN second row: the point then counts as observable from any
    viewpoint less than 90° away from the direction it was seen from. Without viewpoints both rows
    are NaN (always observable).

    ``frame``: None (the model frame is the world frame of the observation) or ``(R, t)`` =
    ``T_world_model``, the model frame's pose in that world: points go to ``Rᵀ (p − t)``. ValueError
    for a bad spacing, no or non-finite data points, or a frame whose R is not a rotation.
    """
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"model_from_stereo: spacing must be positive, not {spacing!r}")
    for i, s in enumerate(boundaries.segments):
        if not np.all(np.isfinite(s)):
            raise ValueError(f"model {name!r}: data segment {i} has a non-finite point")
    if frame is not None:
        check_rotation(frame[0])
        if not np.all(np.isfinite(frame[1])):
            raise ValueError(f"model {name!r}: the frame's translation is not finite")
    if features is None:
        from lp.recognition.features import extract_features
        features = extract_features(boundaries)
    pts, ids = [], []
    for i, s in enumerate(boundaries.segments):
        if len(s) == 0:
            continue
        r = _resample(s, spacing)
        pts.append(r)
        ids.append(np.full(len(r), i))
    if not pts:
        raise ValueError(f"model {name!r}: the observation has no data points")
    P = np.concatenate(pts)
    N = np.full((len(P), 2, 3), np.nan)
    if len(boundaries.viewpoints):
        C = boundaries.viewpoints.mean(axis=0)
        d = C - P
        ln = np.linalg.norm(d, axis=1)
        ok = ln > 0
        N[ok, 0] = d[ok] / ln[ok, None]
    if frame is not None:
        R, t = np.asarray(frame[0], float).reshape(3, 3), np.asarray(frame[1], float).reshape(3)
        Rt = R.T
        P = (P - t) @ R        # Rᵀ (p − t) row-wise
        N = N @ R              # Rᵀ n row-wise (NaN stays NaN)
        features = _transform_features(features, Rt, -Rt @ t)
    return Model(name=name, features=features, points=P, normals=N, edge=np.concatenate(ids),
                 spacing=float(spacing), source=boundaries.source or "stereo")


# ------------------------------------------------------------------------------------------------
# visibility
# ------------------------------------------------------------------------------------------------


def visible(model: Model, R_world_model, t_world_model, viewpoints) -> np.ndarray:
    """Which model points (P,) bool are observable, the model placed at ``T_world_model``.

    A point is observable from a viewpoint C (world, (3,)) when one of its normals n (moved to the
    world) has ``n · (C − p) > 0`` (the face it bounds turns towards C), or when both normal rows are
    NaN; an edge-on face (``= 0``) does not count. A point is kept when it is observable from **all**
    ``viewpoints`` (V, 3): a data point is the intersection of the rays of both stereo cameras, so a
    model point seen by one camera only has no data point to match. Empty ``viewpoints``: all True.
    Self-occlusion (a point behind another part of the model) is not tested; the seed does not.
    """
    R = np.asarray(R_world_model, float).reshape(3, 3)
    t = np.asarray(t_world_model, float).reshape(3)
    return visible_mask(model.points @ R.T + t, model.normals @ R.T, np.asarray(viewpoints, float).reshape(-1, 3))


def visible_mask(p_world: np.ndarray, n_world: np.ndarray, viewpoints: np.ndarray) -> np.ndarray:
    """The observability test of :func:`visible` on points and normals already moved to the world, batched:
    eq. 3 on moved points: (..., 3) positions, (..., 2, 3) normals (NaN rows allowed), (V, 3)
    viewpoints → (...) bool. A point is visible when, for every viewpoint C, one of its finite
    normals n has ``n · (C − p) > 0``; a point with no finite normal, or no viewpoint, is visible."""
    if len(viewpoints) == 0:
        return np.ones(p_world.shape[:-1], bool)
    return _facing(_normal_tables(p_world, n_world), viewpoints)


def _normal_tables(p, n) -> tuple:
    """(finite (..., 2), normals with NaN rows zeroed (..., 2, 3), n · p (..., 2), no finite normal (...))."""
    finite = ~np.isnan(n[..., 0])
    nz = np.where(finite[..., None], n, 0.0)
    return finite, nz, np.sum(nz * p[..., None, :], axis=-1), ~np.any(finite, axis=-1)


def _facing(tables, viewpoints) -> np.ndarray:
    """Eq. 3 from :func:`_normal_tables` and (V, 3) viewpoints in the same frame."""
    finite, nz, np_, none = tables
    facing = (nz @ viewpoints.T > np_[..., None]) & finite[..., None]   # n · C > n · p, (..., 2, V)
    return np.all(np.any(facing, axis=-2), axis=-1) | none


class Visibility:
    """:func:`visible` of one model at many poses, cheaper: the normals' tables are computed once and
    the test ``n · (C − p) > 0``, which a rigid motion does not change, is made in the model frame
    with the viewpoints moved there (``C_model = R_world_modelᵀ (C − t_world_model)``). The same
    answer as :func:`visible` up to round-off (a face within round-off of edge-on may differ)."""

    def __init__(self, model: Model):
        self.model = model
        self.tables = _normal_tables(np.asarray(model.points, float), np.asarray(model.normals, float))

    def __call__(self, model: Model, R_world_model, t_world_model, viewpoints) -> np.ndarray:
        """The (P,) bool of :func:`visible`; ``model`` must be the one given at construction (the
        signature of :func:`visible`, so that either can be passed where one is expected)."""
        if model is not self.model:
            raise ValueError("Visibility: called with another model than it was built for")
        vp = np.asarray(viewpoints, float).reshape(-1, 3)
        if len(vp) == 0:
            return np.ones(len(self.model.points), bool)
        R = np.asarray(R_world_model, float).reshape(3, 3)
        return _facing(self.tables, (vp - np.asarray(t_world_model, float).reshape(3)) @ R)


# ------------------------------------------------------------------------------------------------
# files
# ------------------------------------------------------------------------------------------------


def _vec(x) -> list:
    return [float(v) for v in np.asarray(x, float).reshape(-1)]


def save_model(model: Model, path) -> None:
    """Write ``model`` to the JSON file ``path``: ``{"format": MODEL_FORMAT, "version": 1, "name",
    "source", "reference", "spacing", "points" (P×3), "normals" (P×2×3, null for NaN), "edge" (P),
    "vertices" [{"p", "u1", "u2", "sources"}], "arcs" [{"p", "tangent", "center", "normal", "radius",
    "full", "source"}]}``."""
    normals = [[[None if not np.isfinite(x) else float(x) for x in row] for row in pn] for pn in model.normals]
    doc = {
        "format": MODEL_FORMAT, "version": MODEL_VERSION, "name": model.name, "source": model.source,
        "reference": model.reference, "spacing": float(model.spacing),
        "points": [_vec(p) for p in model.points], "normals": normals,
        "edge": [int(e) for e in model.edge],
        "vertices": [{"p": _vec(v.p), "u1": _vec(v.u1), "u2": _vec(v.u2), "sources": [int(s) for s in v.sources]}
                     for v in model.features.vertices],
        "arcs": [{"p": _vec(a.p), "tangent": _vec(a.tangent), "center": _vec(a.center), "normal": _vec(a.normal),
                  "radius": float(a.radius), "full": bool(a.full), "source": int(a.source)}
                 for a in model.features.arcs],
    }
    Path(path).write_text(json.dumps(doc, indent=None, separators=(",", ":")) + "\n", encoding="utf-8")


def _nulls_to_nan(x):
    if isinstance(x, list):
        return [_nulls_to_nan(v) for v in x]
    return math.nan if x is None else x


def _array(path, key, value, shape, allow_null=False) -> np.ndarray:
    """``value`` as a float array of ``shape`` (-1 for any length); InputError naming ``key``."""
    try:
        a = np.array(_nulls_to_nan(value) if allow_null else value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(path, key, "must be an array of numbers") from None
    if a.ndim != len(shape) or any(s != -1 and s != d for s, d in zip(shape, a.shape)):
        if not (a.size == 0 and shape[0] == -1):
            raise InputError(path, key, f"must have shape {'×'.join('n' if s == -1 else str(s) for s in shape)}, "
                                        f"not {'×'.join(str(d) for d in a.shape)}")
        a = a.reshape([0] + list(shape[1:]))
    if not allow_null and not np.all(np.isfinite(a)):
        raise InputError(path, key, "must hold finite numbers")
    if allow_null and np.any(np.isinf(a)):
        raise InputError(path, key, "must hold finite numbers or null")
    return a


def _unit_vec(path, key, value) -> np.ndarray:
    a = _array(path, key, value, (3,))
    n = float(np.linalg.norm(a))
    if abs(n - 1.0) > 1e-6:
        raise InputError(path, key, f"must be a unit vector (its length is {n:.6g})")
    return a / n


def load_model(path) -> Model:
    """The model saved by :func:`save_model` in ``path``. InputError naming the file and key for a
    missing or unreadable file, a file that is not a model (``format``), an unknown ``version``, or a
    missing, mistyped or inconsistent key."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, None, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, None, f"cannot read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise InputError(path, f"line {exc.lineno}", f"not JSON: {exc.msg}") from None
    if not isinstance(doc, dict):
        raise InputError(path, None, "not a model file (the top level is not an object)")
    if doc.get("format") != MODEL_FORMAT:
        raise InputError(path, "format", f"must be {MODEL_FORMAT!r} (not a model file)")
    if doc.get("version") != MODEL_VERSION:
        raise InputError(path, "version", f"{doc.get('version')!r} is not a known version (this lp reads {MODEL_VERSION})")
    for key in ("name", "spacing", "points", "normals", "edge", "vertices", "arcs"):
        if key not in doc:
            raise InputError(path, key, "missing")
    name = doc["name"]
    if not isinstance(name, str) or not name:
        raise InputError(path, "name", "must be a non-empty string")
    source = doc.get("source", "")
    if not isinstance(source, str):
        raise InputError(path, "source", "must be a string")
    ref = doc.get("reference")
    if ref is not None and not isinstance(ref, dict):
        raise InputError(path, "reference", "must be an object or null")
    sp = doc["spacing"]
    if isinstance(sp, bool) or not isinstance(sp, (int, float)) or not (math.isfinite(sp) and sp > 0):
        raise InputError(path, "spacing", "must be a positive number")
    P = _array(path, "points", doc["points"], (-1, 3))
    N = _array(path, "normals", doc["normals"], (-1, 2, 3), allow_null=True)
    E = doc["edge"]
    if not isinstance(E, list) or not all(isinstance(e, int) and not isinstance(e, bool) for e in E):
        raise InputError(path, "edge", "must be an array of integers")
    if not (len(P) == len(N) == len(E)):
        raise InputError(path, "normals", f"{len(P)} points, {len(N)} normals and {len(E)} edge indices differ")
    vs, arcs = [], []
    if not isinstance(doc["vertices"], list):
        raise InputError(path, "vertices", "must be an array")
    for k, v in enumerate(doc["vertices"]):
        key = f"vertices[{k}]"
        if not isinstance(v, dict):
            raise InputError(path, key, "must be an object")
        for f in ("p", "u1", "u2"):
            if f not in v:
                raise InputError(path, f"{key}.{f}", "missing")
        src = v.get("sources", [-1, -1])
        if not (isinstance(src, list) and len(src) == 2 and all(isinstance(s, int) and not isinstance(s, bool) for s in src)):
            raise InputError(path, f"{key}.sources", "must be two integers")
        vs.append(Vertex(p=_array(path, f"{key}.p", v["p"], (3,)), u1=_unit_vec(path, f"{key}.u1", v["u1"]),
                         u2=_unit_vec(path, f"{key}.u2", v["u2"]), sources=tuple(src)))
    if not isinstance(doc["arcs"], list):
        raise InputError(path, "arcs", "must be an array")
    for k, a in enumerate(doc["arcs"]):
        key = f"arcs[{k}]"
        if not isinstance(a, dict):
            raise InputError(path, key, "must be an object")
        for f in ("p", "tangent", "center", "normal", "radius"):
            if f not in a:
                raise InputError(path, f"{key}.{f}", "missing")
        r = a["radius"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (math.isfinite(r) and r > 0):
            raise InputError(path, f"{key}.radius", "must be a positive number")
        full, src = a.get("full", False), a.get("source", -1)
        if not isinstance(full, bool):
            raise InputError(path, f"{key}.full", "must be true or false")
        if isinstance(src, bool) or not isinstance(src, int):
            raise InputError(path, f"{key}.source", "must be an integer")
        arcs.append(Arc(p=_array(path, f"{key}.p", a["p"], (3,)), tangent=_unit_vec(path, f"{key}.tangent", a["tangent"]),
                        center=_array(path, f"{key}.center", a["center"], (3,)),
                        normal=_unit_vec(path, f"{key}.normal", a["normal"]), radius=float(r), full=full, source=src))
    if len(P) == 0:
        raise InputError(path, "points", "empty: a model needs points along its edges")
    return Model(name=name, features=Features(vertices=vs, arcs=arcs), points=P, normals=N,
                 edge=np.array(E, int), spacing=float(sp), source=source, reference=ref)


def load_any(path, name: str | None = None, spacing: float = 2.0) -> Model:
    """A model from ``path`` by its suffix: ``.toml``/``.yaml``/``.yml`` an lp part file
    (:func:`model_from_part`, ``name`` the part), ``.step``/``.stp`` a STEP file
    (:func:`model_from_step`, ``name`` the model's name), ``.json`` a saved model (:func:`load_model`;
    ``name`` and ``spacing`` ignored). InputError for any other suffix."""
    path = Path(path)
    suf = path.suffix.lower()
    if suf in (".toml", ".yaml", ".yml"):
        return model_from_part(path, name, spacing)
    if suf in (".step", ".stp"):
        return model_from_step(path, name, spacing)
    if suf == ".json":
        return load_model(path)
    raise InputError(path, None, f"unknown model file type {path.suffix or '(no suffix)'!r} "
                                 "(a part file .toml/.yaml/.yml, a STEP file .step/.stp, or a saved model .json)")
