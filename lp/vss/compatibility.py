"""Object-part compatibility (OPC, seed 000 §4): may two object parts be parts of one object?

The decision procedure (§4.1) for parts A and B of one model type:

1. insert A's data into the model (its edges as lines with their minimal extents, its vertices) and
   let GR's rules complete it (:func:`insert`: directions of parallel edges, vertices where two
   known lines meet, ...);
2. for each association of the model's permutation tables (:func:`associations`: Table 8), relabel
   B and compare its data with the model's (:func:`lateral_distance` of two extents of one edge,
   the angle between an edge of B and the edge's known direction, the distance of a vertex of B
   from the vertex's known position);
3. merge, and run the relations and rules of GR on the merged data (:func:`lp.vss.engine.reconstruct`
   with world facts), then check that no known vertex lies within an edge (§4.4,
   :func:`vertex_within_extent`, with ``d_margin``).

Any contradiction fails the association; the parts are compatible when one association passes.
:func:`compatible` returns a :class:`Decision`: the first association (table order) that fits with
the merged :class:`ModelData`, and the :class:`OPCContradiction` of each association tried before.

Lateral edge distance (Fig. 29, rebuilt from the geometry; docs/vss.md): of the four pairs
(p_i,a, p_j,b) take the pair (m, n) farthest apart and c = p_i,m − p_j,n; then

    D_lat = max(|c| sin∠(p_i,1 − p_i,2, c), |c| sin∠(p_j,1 − p_j,2, c)) = max(|û_i × c|, |û_j × c|),

the larger of the distances of p_j,n from edge i's line and of p_i,m from edge j's line. Pairs tied
with the farthest (within 1e-12 relative) all count (the maximum is taken), so that round-off does not
choose the value. The merged edge keeps the two of all four points that are farthest apart (the
seed's p_i,m and p_j,n unless one extent contains the other, where the seed's pair would shorten it).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from lp.errors import InputError
from lp.vss.engine import GRResult, WorldFact, reconstruct
from lp.vss.facts import DIRECTION, POINT, VERTEX
from lp.vss.parts import ObjectPart, PartEdge, PartVertex
from lp.vss.rules import GROptions, Topology

__all__ = ["OPCOptions", "Association", "associations", "relabel", "lateral_distance", "merge_extents",
           "vertex_within_extent", "OPCContradiction", "EdgeData", "ModelData", "Attempt", "Decision",
           "insert", "compatible", "render_model_data", "CONTRADICTION_KINDS"]

#: the kinds of :class:`OPCContradiction`
CONTRADICTION_KINDS = ("not-applicable", "direction", "lateral-distance", "vertex-distance",
                       "vertex-within-edge", "relation", "rule")


@dataclass(frozen=True)
class OPCOptions:
    """Thresholds of the decision procedure (mm, degrees).

    - ``lateral_tol`` (30 mm): the largest lateral distance of two extents of one edge;
    - ``vertex_tol`` (30 mm): the largest distance of two positions of one vertex;
    - ``angle_tol_deg`` (2°): the largest angle between two directions of one edge;
    - ``d_margin`` (30 mm): §4.4's margin: a vertex lies within an edge when it is farther than this
      from both ends of the edge's known extent (and within ``lateral_tol`` of its line);
    - ``gr``: the :class:`lp.vss.rules.GROptions` of the rules run in steps 1 and 3; None (default):
      GR's defaults with ``meet_distance`` = ``lateral_tol``, ``vertex_tol``, ``angle_tol_deg`` and
      ``d_margin`` taken from these options.

    Why these defaults: a part reconstructed by GR from one image at the VSS's distances (3-10 m,
    edges 0.3-15 m, 0.5-1 px segment noise) is off by a few mm to a few tens of mm, more along the
    viewing direction; 30 mm accepts that, while a neighbouring object of the same type (placed
    hundreds of mm away or more) is rejected. 2° is twice GR's own tolerance for a direction derived
    twice within one image. They are settable: scale them with the data's accuracy.
    """

    lateral_tol: float = 30.0
    vertex_tol: float = 30.0
    angle_tol_deg: float = 2.0
    d_margin: float = 30.0
    gr: GROptions | None = None

    def __post_init__(self):
        for name in ("lateral_tol", "vertex_tol", "angle_tol_deg", "d_margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"OPCOptions.{name} must be a finite number >= 0, got {v!r}")
        if self.gr is None:
            object.__setattr__(self, "gr", GROptions(meet_distance=self.lateral_tol, vertex_tol=self.vertex_tol,
                                                     angle_tol_deg=self.angle_tol_deg, d_margin=self.d_margin))
        object.__setattr__(self, "cos_tol", math.cos(math.radians(self.angle_tol_deg)))


@dataclass(frozen=True)
class Association:
    """One row of the model's permutation tables (Table 8): ``index`` (1-based row), ``edges`` and
    ``vertices``: the model element that a part's element labelled k becomes is ``edges[k - 1]``
    (``vertices[k - 1]``); -1 where it has none."""

    index: int
    edges: tuple
    vertices: tuple

    def describe(self) -> str:
        """``association 3 (e1→E3, e2→E4, ..., v1→V3, ...)``."""
        es = ", ".join(f"e{k}→{'-' if m < 0 else f'E{m}'}" for k, m in enumerate(self.edges, 1))
        vs = ", ".join(f"v{k}→{'-' if m < 0 else f'V{m}'}" for k, m in enumerate(self.vertices, 1))
        return f"association {self.index} ({es}; {vs})"


def associations(model) -> tuple:
    """The associations of ``model`` (:class:`Association`), one per row of its ``edge_perms`` and
    ``vertex_perms`` (the identity when it has none). Raises :class:`lp.errors.InputError` when the
    two tables have different numbers of rows or a row has the wrong length or an entry out of range."""
    ep, vp = tuple(model.edge_perms), tuple(model.vertex_perms)
    ident = (tuple(range(1, model.n_edges + 1)), tuple(range(1, model.n_vertices + 1)))
    if not ep and not vp:
        return (Association(1, *ident),)
    if len(ep) != len(vp):
        raise InputError(model.source, f"model {model.name}", f"{len(ep)} edge permutations but {len(vp)} vertex permutations")
    out = []
    for i, (er, vr) in enumerate(zip(ep, vp), 1):
        for row, n, what in ((er, model.n_edges, "edge"), (vr, model.n_vertices, "vertex")):
            if len(row) != n or any(not (x == -1 or 1 <= x <= n) for x in row):
                raise InputError(model.source, f"model {model.name}: {what}-perm row {i}",
                                 f"needs {n} entries, each -1 or 1..{n}")
        out.append(Association(i, tuple(int(x) for x in er), tuple(int(x) for x in vr)))
    return tuple(out)


def relabel(part: ObjectPart, assoc: Association):
    """``part`` with its elements relabelled by ``assoc``, or a one-line reason (str) when one of
    its elements has no image (-1) under it."""
    edges, vertices = [], []
    for e in part.edges:
        m = assoc.edges[e.edge - 1]
        if m < 0:
            return f"edge {e.edge} of the part has no image under association {assoc.index}"
        edges.append(PartEdge(m, e.p1, e.p2, e.name))
    for v in part.vertices:
        m = assoc.vertices[v.vertex - 1]
        if m < 0:
            return f"vertex {v.vertex} of the part has no image under association {assoc.index}"
        vertices.append(PartVertex(m, v.p, v.name))
    return ObjectPart(part.model, tuple(edges), tuple(vertices), part.name, part.image, part.camera)


# --- geometry (3-tuples of floats: several times faster than numpy on single 3-vectors) -----------

def _t(x):
    return (float(x[0]), float(x[1]), float(x[2]))


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _cross_norm(a, b):
    x, y, z = a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
    return math.sqrt(x * x + y * y + z * z)


def _lateral(pi, pj):
    ui, uj = _sub(pi[1], pi[0]), _sub(pj[1], pj[0])
    li, lj = _norm(ui), _norm(uj)
    pairs = [(pi[a], pj[b], _norm(_sub(pi[a], pj[b]))) for a in (0, 1) for b in (0, 1)]
    far = max(d for _, _, d in pairs)
    best = 0.0
    for x, y, d in pairs:
        if d >= far * (1.0 - 1e-12):
            c = _sub(x, y)
            best = max(best, _cross_norm(ui, c) / li, _cross_norm(uj, c) / lj)
    return best


def lateral_distance(p_i1, p_i2, p_j1, p_j2) -> float:
    """Fig. 29's lateral distance of edge i (extent p_i1-p_i2) and edge j (module docstring), mm."""
    return _lateral((_t(p_i1), _t(p_i2)), (_t(p_j1), _t(p_j2)))


def merge_extents(p_i1, p_i2, p_j1, p_j2) -> tuple:
    """The merged extent of two compatible extents of one edge: the two of the four points that are
    farthest apart (module docstring), as ``(p1, p2)`` (the inputs themselves); ties go to the first
    pair in the order (i1, i2), (i1, j1), (i1, j2), (i2, j1), (i2, j2), (j1, j2)."""
    pts = (p_i1, p_i2, p_j1, p_j2)
    tp = [_t(p) for p in pts]
    best, pair = -1.0, (0, 1)
    for a in range(4):
        for b in range(a + 1, 4):
            d = _norm(_sub(tp[a], tp[b]))
            if d > best * (1.0 + 1e-12):
                best, pair = d, (a, b)
    return pts[pair[0]], pts[pair[1]]


def _within(v, p1, p2, d_margin, lateral_tol):
    u = _sub(p2, p1)
    length = _norm(u)
    if length <= 0.0:
        return None
    w = _sub(v, p1)
    t = _dot(w, u) / length                # cheap rejection by the position along the edge first
    if t <= d_margin or t >= length - d_margin:
        return None
    if _cross_norm(w, u) / length > lateral_tol:
        return None
    a, b = _norm(w), _norm(_sub(v, p2))
    if a < length - d_margin and b < length - d_margin:
        return min(a, b)
    return None


def vertex_within_extent(v, p1, p2, d_margin: float, lateral_tol: float):
    """§4.4, Fig. 31: whether point ``v`` lies within the extent p1-p2 of an edge, i.e.
    ``|v − p1| < |p1 − p2| − d_margin`` and ``|v − p2| < |p1 − p2| − d_margin`` (the OCR prints
    "+ d_margin"; with + a vertex at an end of its own edge would lie "within" it: docs/vss.md),
    and v within ``lateral_tol`` of the line p1-p2. Returns v's distance from the nearer end when it
    lies within, else None."""
    return _within(_t(v), _t(p1), _t(p2), d_margin, lateral_tol)


def _angle_deg(u, w):
    """The angle (degrees, 0-90) between two directions (any lengths) as lines; atan2 keeps small
    angles exact."""
    u, w = _t(u), _t(w)
    return math.degrees(math.atan2(_cross_norm(u, w), abs(_dot(u, w))))


# --- the model's data -----------------------------------------------------------------------------

@dataclass(frozen=True)
class OPCContradiction:
    """Why an association fails: ``kind`` (:data:`CONTRADICTION_KINDS`), the ``element`` concerned
    (``"E2"``, ``"V1"``, or ""), ``value`` and ``threshold`` (mm or degrees; NaN when none), a
    one-line ``message``, and ``gr`` the :class:`lp.vss.rules.Contradiction` when GR's rules found it."""

    kind: str
    element: str
    value: float
    threshold: float
    message: str
    gr: object = None

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True, eq=False)
class EdgeData:
    """What the model knows of one edge: ``extent`` (p1, p2) from the parts or None, unit
    ``direction`` or None, ``point`` on its line or None, ``complete`` (its line is known), and
    ``known_extent``: the span along its line of its extent and its known end vertices, or None."""

    extent: tuple | None
    direction: np.ndarray | None
    point: np.ndarray | None
    complete: bool
    known_extent: tuple | None


@dataclass(frozen=True, eq=False)
class ModelData:
    """The model's data after inserting parts: ``edges`` {edge: :class:`EdgeData`} (every edge),
    ``vertices`` {vertex: ndarray}, ``given_vertices`` (the vertices the parts gave, the others were
    derived), ``extents`` {edge: (p1, p2)} the parts' merged extents, ``result`` the GR run,
    ``contradiction`` the :class:`OPCContradiction` the data hold (None when none)."""

    edges: dict
    vertices: dict
    given_vertices: frozenset
    extents: dict
    result: GRResult
    contradiction: OPCContradiction | None = None


def _facts(extents, vertices):
    out = []
    for e, (p1, p2) in extents.items():
        out.append(WorldFact(POINT, e, tuple(p1), None))
        out.append(WorldFact(DIRECTION, e, None, tuple(p2 - p1)))    # p2 is on that line by construction
    for v, p in vertices.items():
        out.append(WorldFact(VERTEX, v, tuple(p), None))
    return out


def _model_data(model, topo, extents, vertices, result):
    """The :class:`ModelData` of a GR run, and per edge its known extent as 3-tuples (for §4.4)."""
    edges, spans = {}, {}
    base = result.base
    vt = {v: f.p for v in range(1, model.n_vertices + 1) if (f := base.vertex[v]) is not None}
    for e in range(1, model.n_edges + 1):
        er = result.edges[e]
        ext = extents.get(e)
        d = er.direction if er.direction is not None else (
            (ext[1] - ext[0]) / np.linalg.norm(ext[1] - ext[0]) if ext is not None else None)
        known = None
        if d is not None:
            pts = [(p, _t(p)) for p in ext] if ext is not None else []
            for v in topo.ends[e]:
                if v in vt:
                    pts.append((result.vertices[v], vt[v]))
            if len(pts) >= 2:
                dt = _t(d)
                t = [_dot(q, dt) for _, q in pts]
                lo, hi = t.index(min(t)), t.index(max(t))
                known = (pts[lo][0], pts[hi][0])
                spans[e] = (pts[lo][1], pts[hi][1])
        edges[e] = EdgeData(ext, d, er.point, er.complete, known)
    return ModelData(edges, dict(result.vertices), frozenset(vertices), dict(extents), result), spans, vt


def _classify(c):
    if c.rule == "vertex-within-edge":
        kind = "vertex-within-edge"
    elif c.relation is not None or c.rule in ("check-perpendicular", "check-distance"):
        kind = "relation"
    else:
        kind = "rule"
    return OPCContradiction(kind, "", c.value, c.threshold, str(c), c)


def _run(model, topo, extents, vertices, opt):
    """Steps 1/3: GR's rules on the data, then §4.4 on the known extents; (ModelData, contradiction)."""
    res = reconstruct(model, (), opt.gr, facts=_facts(extents, vertices))
    data, spans, vt = _model_data(model, topo, extents, vertices, res)
    if res.contradiction is not None:
        bad = _classify(res.contradiction)
        return dataclasses.replace(data, contradiction=bad), bad
    verts = list(vt.items())
    for e, (p1, p2) in spans.items():
        skip = topo.on_edge[e]                     # its ends are at the ends; a T-junction's vertex lies on it
        ends = topo.ends[e]
        for v, p in verts:
            if v in skip and v not in ends:
                continue
            r = _within(p, p1, p2, opt.d_margin, opt.lateral_tol)
            if r is not None:
                bad = OPCContradiction(
                    "vertex-within-edge", f"V{v}", r, opt.d_margin,
                    f"vertex {v} lies within edge {e} ({r:.6g} mm from the nearer end of its known extent, "
                    f"more than d_margin {opt.d_margin:g} mm; seed 000 §4.4)")
                return dataclasses.replace(data, contradiction=bad), bad
    return data, None


_TOPO_CACHE: dict = {}


def _topology(model):
    key = id(model)
    hit = _TOPO_CACHE.get(key)
    if hit is None or hit[0] is not model:
        if len(_TOPO_CACHE) > 256:
            _TOPO_CACHE.clear()
        hit = (model, Topology(model), associations(model))
        _TOPO_CACHE[key] = hit
    return hit


def _check_part(model, part, which):
    if part.model != model.name:
        raise InputError(None, f"part {which}", f"is of type {part.model!r}, not {model.name!r}")
    for e in part.edges:
        if not 1 <= e.edge <= model.n_edges:
            raise InputError(None, f"part {which}", f"edge {e.edge} is not an edge of {model.name} (1..{model.n_edges})")
    for v in part.vertices:
        if not 1 <= v.vertex <= model.n_vertices:
            raise InputError(None, f"part {which}",
                             f"vertex {v.vertex} is not a vertex of {model.name} (1..{model.n_vertices})")


def insert(model, part: ObjectPart, options: OPCOptions | None = None):
    """Step 1: the model's data after inserting ``part`` and applying GR's rules, as
    ``(ModelData, OPCContradiction | None)`` (a part can contradict the model on its own). Raises
    :class:`lp.errors.InputError` when the part is of another type or names elements the model lacks."""
    opt = options if options is not None else OPCOptions()
    _check_part(model, part, part.name or "A")
    _, topo, _ = _topology(model)
    return _run(model, topo, {e.edge: (e.p1, e.p2) for e in part.edges}, {v.vertex: v.p for v in part.vertices}, opt)


@dataclass(frozen=True, eq=False)
class Attempt:
    """One association tried: the :class:`Association` and its :class:`OPCContradiction` (None: it fits)."""

    association: Association
    contradiction: OPCContradiction | None


@dataclass(frozen=True, eq=False)
class Decision:
    """The outcome of :func:`compatible`: ``compatible``; ``association`` the one that fits (or
    None); ``data`` the merged :class:`ModelData` under it (or None); ``attempts`` every association
    tried (:class:`Attempt`, table order, ending with the one that fits); ``data_a`` the model's data
    after A alone."""

    compatible: bool
    association: Association | None
    data: ModelData | None
    attempts: tuple
    data_a: ModelData = field(repr=False, default=None)

    def describe(self) -> str:
        """A few lines: the verdict and each association's outcome."""
        head = (f"compatible under {self.association.describe()}" if self.compatible
                else "not compatible: no association fits")
        rows = [f"  {a.association.index}: {'fits' if a.contradiction is None else a.contradiction.kind + ': ' + a.contradiction.message}"
                for a in self.attempts]
        return "\n".join([head] + rows)


def _compare(data_a, b, opt):
    """Step 2: B's data against the model's after A; the first contradiction or None."""
    for e in b.edges:
        ed = data_a.edges[e.edge]
        q1, q2 = _t(e.p1), _t(e.p2)
        if ed.direction is not None:
            ang = _angle_deg(_sub(q2, q1), ed.direction)
            if ang > opt.angle_tol_deg:
                src = "given" if ed.extent is not None else "derived"
                return OPCContradiction("direction", f"E{e.edge}", ang, opt.angle_tol_deg,
                                        f"edge {e.edge}: angle {ang:.6g} deg between the part's edge "
                                        f"{e.name or e.edge} and the model's {src} direction exceeds {opt.angle_tol_deg:g}")
        if ed.extent is not None:
            lat = _lateral((_t(ed.extent[0]), _t(ed.extent[1])), (q1, q2))
            if lat > opt.lateral_tol:
                return OPCContradiction("lateral-distance", f"E{e.edge}", lat, opt.lateral_tol,
                                        f"edge {e.edge}: lateral distance {lat:.6g} mm of the part's edge "
                                        f"{e.name or e.edge} from the model's exceeds {opt.lateral_tol:g}")
        elif ed.complete:
            q, dd = _t(ed.point), _t(ed.direction)
            lat = max(_cross_norm(_sub(p, q), dd) for p in (q1, q2))
            if lat > opt.lateral_tol:
                return OPCContradiction("lateral-distance", f"E{e.edge}", lat, opt.lateral_tol,
                                        f"edge {e.edge}: the part's edge {e.name or e.edge} lies {lat:.6g} mm "
                                        f"off the model's derived line (more than {opt.lateral_tol:g})")
    for v in b.vertices:
        known = data_a.vertices.get(v.vertex)
        if known is not None:
            dist = _norm(_sub(_t(v.p), _t(known)))
            if dist > opt.vertex_tol:
                src = "given" if v.vertex in data_a.given_vertices else "derived"
                return OPCContradiction("vertex-distance", f"V{v.vertex}", dist, opt.vertex_tol,
                                        f"vertex {v.vertex}: distance {dist:.6g} mm of the part's vertex "
                                        f"{v.name or v.vertex} from the model's {src} one exceeds {opt.vertex_tol:g}")
    return None


def compatible(model, part_a: ObjectPart, part_b: ObjectPart, options: OPCOptions | None = None,
               *, data_a: ModelData | None = None, stop_at_first: bool = True) -> Decision:
    """The decision procedure of §4.1 (module docstring) for parts A and B of ``model`` (an
    :class:`lp.vss.knowledge.ObjectModel`). ``data_a``: A's :func:`insert` result when known (saves
    a GR run when A is compared with many parts); ``stop_at_first`` (default): stop at the first
    association that fits, else try all (``attempts`` then holds every one, ``association`` is the
    first that fits). A that contradicts the model on its own fits with nothing: every attempt
    carries A's contradiction. Raises :class:`lp.errors.InputError` when a part is not of the
    model's type or names elements the model lacks."""
    opt = options if options is not None else OPCOptions()
    _check_part(model, part_a, part_a.name or "A")
    _check_part(model, part_b, part_b.name or "B")
    _, topo, assocs = _topology(model)
    if data_a is None:
        data_a, own = _run(model, topo, {e.edge: (e.p1, e.p2) for e in part_a.edges},
                           {v.vertex: v.p for v in part_a.vertices}, opt)
    else:
        own = data_a.contradiction
    attempts, fit, fit_data = [], None, None
    for assoc in assocs:
        if own is not None:
            attempts.append(Attempt(assoc, own))
            continue
        b = relabel(part_b, assoc)
        if isinstance(b, str):
            attempts.append(Attempt(assoc, OPCContradiction("not-applicable", "", math.nan, math.nan, b)))
            continue
        bad = _compare(data_a, b, opt)
        if bad is None:
            extents = dict(data_a.extents)
            for e in b.edges:
                if e.edge in extents:
                    extents[e.edge] = merge_extents(extents[e.edge][0], extents[e.edge][1], e.p1, e.p2)
                else:
                    extents[e.edge] = (e.p1, e.p2)
            given = {v: data_a.vertices[v] for v in data_a.given_vertices}
            for v in b.vertices:
                given[v.vertex] = (given[v.vertex] + v.p) / 2.0 if v.vertex in given else v.p
            merged, bad = _run(model, topo, extents, given, opt)
        attempts.append(Attempt(assoc, bad))
        if bad is None and fit is None:
            fit, fit_data = assoc, merged
            if stop_at_first:
                break
    return Decision(fit is not None, fit, fit_data, tuple(attempts), data_a)


def _sign_free(d):
    """d with its largest-magnitude component positive (a direction is sign-free)."""
    return -d if d[int(np.argmax(np.abs(d)))] < 0 else d


def _fmt(v):
    return "(" + ", ".join(f"{x:.6g}" for x in (0.0 if abs(x) < 5e-10 else x for x in v)) + ")"


def render_model_data(data: ModelData, model, names: dict | None = None) -> str:
    """Markdown tables of the model's data (the form of the seed's Tables 11-12): one row per edge
    (line type, direction, a point, its extent, the source) and one per vertex (position, given or
    derived). ``names``: optional {("E", 1): "e5", ("V", 1): "v5", ...} to show the parts' names."""
    names = names or {}
    out = ["| edge | from part | line type | direction | point | extent |", "|---|---|---|---|---|---|"]
    for e in range(1, model.n_edges + 1):
        ed = data.edges[e]
        out.append(f"| E{e} | {names.get(('E', e), '')} | {'straight' if ed.direction is not None else ''} | "
                   f"{_fmt(_sign_free(ed.direction)) if ed.direction is not None else ''} | "
                   f"{_fmt(ed.point) if ed.point is not None and ed.complete else ''} | "
                   f"{_fmt(ed.extent[0]) + ' - ' + _fmt(ed.extent[1]) if ed.extent is not None else ''} |")
    out += ["", "| vertex | from part | position | how |", "|---|---|---|---|"]
    for v in range(1, model.n_vertices + 1):
        p = data.vertices.get(v)
        how = "" if p is None else ("given" if v in data.given_vertices else "derived")
        out.append(f"| V{v} | {names.get(('V', v), '')} | {_fmt(p) if p is not None else ''} | {how} |")
    return "\n".join(out) + "\n"
