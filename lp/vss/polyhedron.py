"""A knowledge-base model as the variable-dimension polyhedron the adjustment fits, and the check that
a model's relations, set-parameters and symmetries hold at its design (seed 000 §2.1, §2.5,
Appendices A, D; docs/vss.md).

- :func:`polyhedral_model` turns an :class:`lp.vss.knowledge.ObjectModel` with lp's dimension and
  vertex blocks into a :class:`lp.primitives.polyhedra.PolyhedralModel`: the vertex function is
  built from the linear terms with ``+ − *`` only (numpy and casadi alike), edges are the
  edge-vertex relation 0-based, faces the face-edge relation as vertex cycles
  (:func:`lp.vss.structure.face_cycle`), the design the dimensions' design values;
- :func:`check_model` evaluates the model at its design in its own frame, which is the world frame
  of the polyhedron's ground pose at the identity (object on the ground plane z = 0, z up), and
  checks every relation, set-parameter, pass-through of the vertex-edge relation and permutation.
"""
from __future__ import annotations

import numpy as np

from lp.errors import InputError
from lp.primitives.polyhedra import PolyhedralModel
from lp.vss.knowledge import EOP_EDGE, EOP_FACE, EOP_VERTEX, ObjectModel
from lp.vss.models_toml import load_knowledge_base
from lp.vss.structure import evaluate_linear, face_cycle

__all__ = ["TOLERANCE", "polyhedral_model", "design_vertices", "check_model", "load_polyhedra"]

#: relations and set-parameters must hold at the design to this fraction of the model's size (the
#: design vertices are exact sums of the design values, so round-off is ~1e-16 of it)
TOLERANCE = 1e-9


def _term_fn(terms, index):
    """f(d) of one coordinate: the terms summed with + − * only (casadi and numpy alike)."""
    def f(d):
        out = None
        for c, n in terms:
            if n is None:
                t = c
            elif c == 1.0:
                t = d[index[n]]
            elif c == -1.0:
                t = -d[index[n]]
            else:
                t = c * d[index[n]]
            out = t if out is None else out + t
        return 0.0 if out is None else out
    return f


def _require_geometry(model: ObjectModel):
    if not model.vertices or not model.dimensions:
        raise InputError(model.source, None, f"model {model.name} "
                         "has no dimensions and vertices blocks (lp's extension), so it is no polyhedron")


def polyhedral_model(model: ObjectModel, description: str = "") -> PolyhedralModel:
    """The :class:`lp.primitives.polyhedra.PolyhedralModel` of ``model`` (module docstring):
    ``dim_names`` in the order of the dimensions block, ``design`` their design values, vertex k of
    the polyhedron = vertex k + 1 of the model, edge k = edge k + 1. Raises
    :class:`lp.errors.InputError` when the model has no dimensions or vertices."""
    _require_geometry(model)
    names = tuple(d.name for d in model.dimensions)
    index = {n: i for i, n in enumerate(names)}
    fns = [tuple(_term_fn(t, index) for t in (ve.x, ve.y, ve.z)) for ve in model.vertices]

    def vertex_fn(d):
        return [(fx(d), fy(d), fz(d)) for fx, fy, fz in fns]

    faces = tuple(tuple(v - 1 for v in face_cycle(model, f)) for f in range(1, len(model.face_edges) + 1))
    return PolyhedralModel(
        name=model.name, dim_names=names, vertex_fn=vertex_fn,
        edges=tuple((a - 1, b - 1) for a, b in model.edge_vertices), faces=faces,
        design=tuple(float(d.design) for d in model.dimensions), description=description,
    )


def design_vertices(model: ObjectModel, dims: dict | None = None) -> np.ndarray:
    """The model's vertices (n, 3) in its frame at the design, or at ``dims`` (name -> mm, missing
    names at the design)."""
    _require_geometry(model)
    vals = {d.name: float(d.design) for d in model.dimensions}
    vals.update(dims or {})
    return np.array([[evaluate_linear(t, vals) for t in (ve.x, ve.y, ve.z)] for ve in model.vertices], float)


def _fail(model, line, problem):
    key = f"line {line}" if line is not None else None
    raise InputError(model.source, key, f"model {model.name}: {problem}")


def _unit(v):
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def _groups(values: dict, groups):
    """The complete 3-vectors among ``groups`` (name -> first parameter number)."""
    out = {}
    for name, p in groups.items():
        if all(q in values for q in (p, p + 1, p + 2)):
            out[name] = np.array([values[p], values[p + 1], values[p + 2]], float)
    return out


def check_model(model: ObjectModel, tol: float = TOLERANCE) -> None:
    """Raise :class:`lp.errors.InputError` (file, line of the item, model and relation) unless, at the
    design vertices in the model's frame (= the world at the ground pose's identity):

    - parallel / collinear edges have parallel directions (collinear: also on one line),
      perpendicular edges orthogonal directions (three arguments: the third ⟂ to the other two),
      distance(v1, v2, min, max) holds;
    - every set-parameter holds: an edge's direction (4-6) is parallel to the edge, its points (1-3,
      11-13) lie on its line, or with plane vectors (14-19) the edge lies in the plane through point
      2; a face lies in its plane (1-3, 4-9); a vertex is at its coordinates (1-3). Only complete
      3-vectors are checked (the 2D segment ends 7-10 are image data, not checked);
    - a vertex that lists an edge it does not end lies within that edge;
    - every vertex permutation is an isometry of the design vertices (``-1`` entries skipped);
    - no edge has zero length; every face is a planar convex polygon with an area (hidden-line
      removal, :func:`lp.primitives.polyhedra.occluded`, needs that).

    ``tol`` is the fraction of the model's size (largest vertex distance) or of a unit direction
    allowed as violation.
    """
    V = design_vertices(model)
    size = max(float(np.ptp(V, axis=0).max()), 1.0)
    eps = tol * size
    E = [(V[a - 1], V[b - 1]) for a, b in model.edge_vertices]
    D = [_unit(b - a) for a, b in E]
    for e, (a, b) in enumerate(E, 1):
        if np.linalg.norm(b - a) <= eps:
            _fail(model, model.line, f"edge {e} has zero length at the design")

    def on_line(p, e):
        a, d = E[e - 1][0], D[e - 1]
        w = p - a
        return float(np.linalg.norm(w - (w @ d) * d))

    for f in range(1, len(model.face_edges) + 1):
        cyc = face_cycle(model, f)
        F = V[[v - 1 for v in cyc]]
        n = np.zeros(3)
        for i in range(len(F)):  # Newell's normal
            n += np.cross(F[i], F[(i + 1) % len(F)])
        if np.linalg.norm(n) <= eps * size:
            _fail(model, model.line, f"face {f} (vertices {' '.join(map(str, cyc))}) has no area at the design")
        n = _unit(n)
        off = float(np.abs((F - F.mean(axis=0)) @ n).max())
        if off > eps:
            _fail(model, model.line, f"face {f} (vertices {' '.join(map(str, cyc))}) is not planar at the design "
                                     f"(a vertex {off:.6g} mm off its plane)")
        turns = [float(np.cross(F[(i + 1) % len(F)] - F[i], F[(i + 2) % len(F)] - F[(i + 1) % len(F)]) @ n)
                 for i in range(len(F))]
        if min(turns) < -eps * size:
            _fail(model, model.line, f"face {f} (vertices {' '.join(map(str, cyc))}) is not convex at the design "
                                     "(hidden-line removal needs convex faces)")
    for r in model.relations:
        name = f"{r.kind}({', '.join(map(str, r.args))})"
        if r.kind in ("parallel", "collinear"):
            e1, e2 = r.args
            s = float(np.linalg.norm(np.cross(D[e1 - 1], D[e2 - 1])))
            if s > tol:
                _fail(model, r.line, f"{name} does not hold at the design (sin of the angle {s:.3g})")
            if r.kind == "collinear":
                off = max(on_line(E[e2 - 1][0], e1), on_line(E[e2 - 1][1], e1))
                if off > eps:
                    _fail(model, r.line, f"{name} does not hold at the design: edge {e2} is {off:.6g} mm off edge {e1}'s line")
        elif r.kind == "perpendicular":
            pairs = [(r.args[0], r.args[1])] if len(r.args) == 2 else [(r.args[2], r.args[0]), (r.args[2], r.args[1])]
            for e1, e2 in pairs:
                c = abs(float(D[e1 - 1] @ D[e2 - 1]))
                if c > tol:
                    _fail(model, r.line, f"{name} does not hold at the design: edges {e1} and {e2} (cos {c:.3g})")
        elif r.kind == "distance":
            v1, v2 = r.args
            dist = float(np.linalg.norm(V[v1 - 1] - V[v2 - 1]))
            if not (r.low - eps <= dist <= r.high + eps):
                _fail(model, r.line, f"{name[:-1]}, {r.low:g}, {r.high:g}) does not hold at the design: the distance is {dist:.6g} mm")
    for sp in model.set_parameters:
        vals = dict(sp.values)
        what = f"set {sp.eop_type} {sp.eop}"
        if sp.eop_type == EOP_VERTEX:
            for p, x in vals.items():
                got = V[sp.eop - 1][p - 1]
                if abs(got - x) > eps:
                    _fail(model, sp.line, f"{what}: vertex {sp.eop}'s {'xyz'[p - 1]} is {got:g} at the design, not {x:g}")
        elif sp.eop_type == EOP_EDGE:
            e = sp.eop
            g = _groups(vals, {"point 1": 1, "direction": 4, "point 2": 11, "vector 1": 14, "vector 2": 17})
            if "direction" in g:
                d = g["direction"]
                if np.linalg.norm(d) == 0 or float(np.linalg.norm(np.cross(_unit(d), D[e - 1]))) > tol:
                    _fail(model, sp.line, f"{what}: edge {e} is not along the direction {tuple(d.tolist())} at the design")
            plane = "vector 1" in g and "vector 2" in g
            for pname in ("point 1", "point 2"):
                if pname in g and not (pname == "point 2" and plane) and on_line(g[pname], e) > eps:
                    _fail(model, sp.line, f"{what}: {pname} {tuple(g[pname].tolist())} is not on edge {e}'s line at the design")
            if plane:
                _in_plane(model, sp, what, g.get("point 2", np.zeros(3)), g["vector 1"], g["vector 2"],
                          [E[e - 1][0], E[e - 1][1]], f"edge {e}", eps)
        elif sp.eop_type == EOP_FACE:
            g = _groups(vals, {"point": 1, "vector 1": 4, "vector 2": 7})
            if "vector 1" in g and "vector 2" in g and model.face_edges:
                verts = [V[v - 1] for v in face_cycle(model, sp.eop)]
                _in_plane(model, sp, what, g.get("point", np.zeros(3)), g["vector 1"], g["vector 2"], verts,
                          f"face {sp.eop}", eps)
    for v, es in enumerate(model.vertex_edges, 1):
        for e in es:
            a, b = model.edge_vertices[e - 1]
            if v in (a, b):
                continue
            p, (A, B) = V[v - 1], E[e - 1]
            t = float((p - A) @ (B - A) / ((B - A) @ (B - A)))
            if on_line(p, e) > eps or not (0.0 < t < 1.0):
                _fail(model, model.line, f"vertex-edge relation: vertex {v} lists edge {e} ({a},{b}), "
                                         f"but it is neither an end of it nor within it at the design")
    Dm = np.linalg.norm(V[:, None, :] - V[None, :, :], axis=2)
    for r, P in enumerate(model.vertex_perms):
        idx = [i for i, x in enumerate(P) if x != -1]
        img = [P[i] - 1 for i in idx]
        bad = np.abs(Dm[np.ix_(idx, idx)] - Dm[np.ix_(img, img)]).max() if idx else 0.0
        if bad > eps:
            _fail(model, model.line, f"vertex permutation {r + 1} ({' '.join(map(str, P))}) does not map the design "
                                     f"shape onto itself (a distance changes by {bad:.6g} mm)")


def _in_plane(model, sp, what, point, v1, v2, pts, name, eps):
    n = np.cross(v1, v2)
    if np.linalg.norm(n) == 0:
        _fail(model, sp.line, f"{what}: the plane vectors are parallel")
    n = _unit(n)
    for p in pts:
        off = abs(float((p - point) @ n))
        if off > eps:
            _fail(model, sp.line, f"{what}: {name} is {off:.6g} mm off the plane through {tuple(point.tolist())} "
                                  f"spanned by {tuple(v1.tolist())} and {tuple(v2.tolist())} at the design")


def load_polyhedra(path, names=None, descriptions=None) -> dict:
    """name -> :class:`lp.primitives.polyhedra.PolyhedralModel` of the models of a knowledge-base file
    (``.opc`` or ``.toml``, :func:`lp.vss.models_toml.load_knowledge_base`), each checked with
    :func:`check_model`; ``names`` picks some (default all with dimensions and vertices),
    ``descriptions`` (name -> text) fills their descriptions."""
    kb = load_knowledge_base(path)
    if names is None:
        names = [n for n, m in kb.models.items() if m.vertices and m.dimensions]
    out = {}
    for n in names:
        if n not in kb.models:
            raise InputError(path, None, f"no model '{n}'; the file has {', '.join(kb.names())}")
        check_model(kb[n])
        out[n] = polyhedral_model(kb[n], (descriptions or {}).get(n, ""))
    return out
