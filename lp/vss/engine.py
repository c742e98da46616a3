"""The production-rule engine of Geometrical Reconstruction (seed 000 §2.7, Algorithm 1).

:func:`reconstruct` takes an object model (:class:`lp.vss.knowledge.ObjectModel`) and the
interpretation planes of one or more images and derives what the rules of :mod:`lp.vss.rules` can:
vertices, edge directions and lines, face planes.

Interpretation planes are any objects with the attributes ``edge`` (the 1-based edge number of the
model), ``normal`` (a 3-vector, world frame, any length but not zero) and ``point`` (a world point of
the plane, normally the camera's projection centre) — :mod:`lp.vss.planes` produces them, and a
test may build its own (duck typing: nothing else is read).

Algorithm 1, as run here: all_data starts as the model's a priori facts (set-parameters, in model
order) followed by the image planes (input order); the data list is all_data. While the list is not
empty, its head (the datum) is taken off; the checks run on it, then every rule in
:data:`lp.vss.rules.RULES` order. Each conclusion is merged with all_data: the same fact known
already (a direction within ``angle_tol_deg``, a vertex within ``vertex_tol``, a point of an edge
within ``vertex_tol`` of a known one, a plane of an edge equal to a known one) is dropped; a
conclusion that contradicts a known fact (a direction off by more than ``angle_tol_deg``, a vertex
off by more than ``vertex_tol``, a point or line of an edge off its known line by more than
``meet_distance``) stops GR with a :class:`lp.vss.rules.Contradiction`; otherwise it is a new fact,
added to all_data and recorded in the trace. After each rule its new facts are put in front of the
data list (in the order derived), so the next datum is the newest fact.

When every interpretation plane carries a covariance (``cov``) and ``GROptions.k_sigma`` is set
(the default), the contradiction tests of the merge and of the rules in
:data:`lp.vss.rules.JUDGED` are kσ tests of the precision propagated from the planes
(:class:`lp.vss.precision.Precision`) instead of the fixed ``angle_tol_deg``, ``vertex_tol`` and
``meet_distance``; a fact derived again within them is dropped (the first derivation is kept).

The result (:class:`GRResult`) holds the vertices, edges and faces, Appendix D's EOP tables, the
trace, what could not be derived, and the contradiction that stopped GR (None when none did).
:func:`trace_rows` and :func:`render_table2` render the trace as the seed's Table 2 (which
information — direction, point, plane — each edge has after each step).
"""
from __future__ import annotations

import math
import weakref
from collections import deque
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from lp.errors import InputError
from lp.vss.facts import (DIRECTION, FACE, LINE, PLANE, POINT, VERTEX, EOPTables, Fact, FactBase, Source,
                          eop_tables)
from lp.vss.knowledge import EOP_EDGE, EOP_FACE, EOP_VERTEX
from lp.vss.precision import Precision
from lp.vss.rules import (JUDGED, Candidate, Contradiction, GROptions, Topology, dispatch_table, distance_point_line,
                          distance_point_plane, line_angle_deg)

__all__ = ["GROptions", "Contradiction", "Step", "EdgeResult", "Remainder", "GRResult", "WorldFact",
           "reconstruct", "trace_rows", "render_table2"]


class WorldFact(NamedTuple):
    """A fact in world coordinates given to :func:`reconstruct` besides the model and the planes
    (the data of object parts, seed 000 §4): ``kind`` one of ``direction``, ``point``, ``line``,
    ``plane``, ``vertex``, ``face`` (:data:`lp.vss.facts.FACT_KINDS`), the 1-based ``element`` (an
    edge, a vertex or a face), ``p`` a point (None for a direction) and ``d`` a direction or normal
    (any non-zero length; None for a point or a vertex). Its source in the trace is
    ``Source("part", ref=k)``, k its 0-based index in the input."""

    kind: str
    element: int
    p: object = None
    d: object = None


class Step(NamedTuple):
    """One trace entry: the ``rule`` (its name in :data:`lp.vss.rules.RULE_NAMES`, or ``"model"`` /
    ``"image"`` / ``"part"`` for an input fact), the ``inputs`` (fact ids), the ``output`` (the new fact's id),
    the model ``relation`` used (or None) and the ``datum`` (id of the data-list head that fired it,
    None for input facts)."""

    rule: str
    inputs: tuple
    output: int
    relation: object = None
    datum: int | None = None


@dataclass(frozen=True)
class EdgeResult:
    """What GR knows of one edge: unit ``direction`` (ndarray or None), a ``point`` on it (ndarray or
    None), ``complete`` (its line is known), the number of ``planes`` containing it."""

    direction: np.ndarray | None
    point: np.ndarray | None
    complete: bool
    planes: int


@dataclass(frozen=True)
class Remainder:
    """What GR could not derive: 1-based ``vertices``, ``edges`` whose line is not complete,
    ``directions`` (edges without a direction) and ``faces`` without a plane."""

    vertices: tuple
    edges: tuple
    directions: tuple
    faces: tuple


@dataclass(frozen=True)
class GRResult:
    """The outcome of :func:`reconstruct`.

    ``vertices`` {vertex: ndarray (3,)} world mm; ``edges`` {edge: :class:`EdgeResult`} for every
    edge; ``faces`` {face: (unit normal, point)}; ``eop`` the :class:`lp.vss.facts.EOPTables`
    (a property); ``facts`` every fact by id; ``base`` the :class:`lp.vss.facts.FactBase`; ``trace`` the :class:`Step` of every fact (inputs first, then the
    derived ones in order); ``unknown`` a :class:`Remainder`; ``contradiction`` the
    :class:`lp.vss.rules.Contradiction` that stopped GR, or None (then ``ok`` is True). On a
    contradiction the other fields hold what was known when it was found.
    """

    vertices: dict
    edges: dict
    faces: dict
    facts: tuple
    trace: tuple
    unknown: Remainder
    contradiction: Contradiction | None
    base: FactBase

    @cached_property
    def eop(self) -> EOPTables:
        """Appendix D's EOP parameter values and status flags (computed on first use)."""
        return eop_tables(self.base)

    @property
    def ok(self) -> bool:
        """True when no contradiction stopped GR."""
        return self.contradiction is None

    def raise_for_contradiction(self) -> None:
        """Raise the contradiction, if there is one."""
        if self.contradiction is not None:
            raise self.contradiction


# --- input ----------------------------------------------------------------------------------------

def _vec(values, what, where, path):
    try:
        if values.__class__ is np.ndarray and values.dtype == np.float64 and values.shape == (3,):
            v = tuple(values.tolist())           # the same floats, without a numpy scalar per element
        else:
            v = tuple(float(x) for x in values)
    except (TypeError, ValueError):
        raise InputError(path, where, f"{what} is not three numbers") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise InputError(path, where, f"{what} is not three finite numbers")
    return v


def _unit(v, what, where, path):
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n <= 1e-12 * max(1.0, max(abs(x) for x in v)) or n == 0.0:
        raise InputError(path, where, f"{what} is zero")
    return (v[0] / n, v[1] / n, v[2] / n)


def _check_model(model):
    path = model.source
    ne, nv, nf = model.n_edges, model.n_vertices, model.n_faces
    if len(model.edge_vertices) != ne:
        raise InputError(path, "edge-vertex-relation", f"{len(model.edge_vertices)} edges given, nr_of_edges = {ne}")
    for e, ev in enumerate(model.edge_vertices, 1):
        if len(ev) != 2 or not all(1 <= v <= nv for v in ev) or ev[0] == ev[1]:
            raise InputError(path, "edge-vertex-relation", f"edge {e}: {ev} is not two distinct vertices 1..{nv}")
    if model.vertex_edges and len(model.vertex_edges) != nv:
        raise InputError(path, "vertex-edge-relation", f"{len(model.vertex_edges)} vertices given, nr_of_vertices = {nv}")
    for v, es in enumerate(model.vertex_edges, 1):
        if not all(1 <= e <= ne for e in es):
            raise InputError(path, "vertex-edge-relation", f"vertex {v}: edge out of 1..{ne} in {es}")
    if len(model.face_edges) > nf:
        raise InputError(path, "face-edge-relation", f"{len(model.face_edges)} faces given, nr_of_faces = {nf}")
    for f, es in enumerate(model.face_edges, 1):
        if not all(1 <= e <= ne for e in es):
            raise InputError(path, "face-edge-relation", f"face {f}: edge out of 1..{ne} in {es}")
    for r in model.relations:
        top = nv if r.kind == "distance" else ne
        where = f"relation {r.kind}{tuple(r.args)}" + (f" (line {r.line})" if r.line is not None else "")
        if not all(isinstance(a, int) and 1 <= a <= top for a in r.args) or len(set(r.args)) != len(r.args):
            raise InputError(path, where, f"arguments must be distinct numbers 1..{top}")
        if r.kind == "distance" and not (r.low is not None and r.high is not None and 0 <= r.low <= r.high):
            raise InputError(path, where, "needs 0 <= min <= max")


def _model_facts(model):
    """The a priori facts of the set-parameters, as (kind, element, p, d, Source)."""
    path = model.source
    out = []
    for k, sp in enumerate(model.set_parameters, 1):
        where = f"set {sp.eop_type} {sp.eop}" + (f" (line {sp.line})" if sp.line is not None else "")
        val = {}
        for par, value in sp.values:
            val[int(par)] = value
        src = Source("model", ref=k, line=sp.line)

        def group(nrs, what):
            have = [n in val for n in nrs]
            if any(have) and not all(have):
                raise InputError(path, where, f"{what} needs parameters {nrs[0]}-{nrs[-1]} together")
            return _vec([val[n] for n in nrs], what, where, path) if all(have) else None

        if sp.eop_type == EOP_EDGE:
            if not 1 <= sp.eop <= model.n_edges:
                raise InputError(path, where, f"edge {sp.eop} out of 1..{model.n_edges}")
            p1 = group((1, 2, 3), "point 1 on the edge")
            d = group((4, 5, 6), "the edge direction")
            p2 = group((11, 12, 13), "point 2 on the edge or plane")
            v1 = group((14, 15, 16), "vector 1 in the plane")
            v2 = group((17, 18, 19), "vector 2 in the plane")
            if (v1 is None) != (v2 is None) or (v1 is not None and p2 is None):
                raise InputError(path, where, "a plane needs point 2 (11-13) and both vectors (14-19)")
            if p1 is not None:
                out.append((POINT, sp.eop, p1, None, src))
            if d is not None:
                out.append((DIRECTION, sp.eop, None, _unit(d, "the edge direction", where, path), src))
            if v1 is not None:
                n = _unit(_cross3(v1, v2), "vector 1 x vector 2 (parallel vectors)", where, path)
                out.append((PLANE, sp.eop, p2, n, src))
            elif p2 is not None:
                out.append((POINT, sp.eop, p2, None, src))
        elif sp.eop_type == EOP_FACE:
            if not 1 <= sp.eop <= model.n_faces:
                raise InputError(path, where, f"face {sp.eop} out of 1..{model.n_faces}")
            p = group((1, 2, 3), "the point in the plane")
            v1 = group((4, 5, 6), "vector 1 in the plane")
            v2 = group((7, 8, 9), "vector 2 in the plane")
            if p is None or v1 is None or v2 is None:
                raise InputError(path, where, "a face plane needs parameters 1-9")
            n = _unit(_cross3(v1, v2), "vector 1 x vector 2 (parallel vectors)", where, path)
            out.append((FACE, sp.eop, p, n, src))
        elif sp.eop_type == EOP_VERTEX:
            if not 1 <= sp.eop <= model.n_vertices:
                raise InputError(path, where, f"vertex {sp.eop} out of 1..{model.n_vertices}")
            p = group((1, 2, 3), "the vertex")
            if p is None:
                raise InputError(path, where, "a vertex needs parameters 1-3")
            out.append((VERTEX, sp.eop, p, None, src))
        else:
            raise InputError(path, where, f"EOP type {sp.eop_type} is not 1 (vertex), 2 (edge) or 3 (face)")
    return out


def _cross3(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _image_facts(planes, n_edges):
    out = []
    for k, pl in enumerate(planes):
        where = f"interpretation plane {k}"
        try:
            e = pl.edge
            normal, point = pl.normal, pl.point
        except AttributeError as exc:
            raise InputError(None, where, f"has no {exc.name or 'edge/normal/point'} attribute") from None
        if isinstance(e, bool) or not isinstance(e, (int, np.integer)) or not 1 <= e <= n_edges:
            raise InputError(None, where, f"edge {e!r} is not an edge number 1..{n_edges}")
        n = _unit(_vec(normal, "the normal", where, None), "the normal", where, None)
        c = _vec(point, "the point", where, None)
        out.append((PLANE, int(e), c, n, Source("image", ref=k)))
    return out


# --- the engine -----------------------------------------------------------------------------------

def _known_point(b, e, p, tol) -> bool:
    """True when edge ``e`` already has a point within ``tol`` (mm) of ``p`` (an identity decision)."""
    tol2 = tol * tol
    for pt in b.points[e]:
        q = pt.p
        if (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2 <= tol2:
            return True
    return False


def _known_plane(b, e, c, opt) -> bool:
    """True when edge ``e`` already lies in a plane equal to the candidate ``c``'s (normals within
    ``angle_tol_deg``, ``c``'s point within ``meet_distance``: an identity decision)."""
    for q in b.planes[e]:
        if abs(q.d[0] * c.d[0] + q.d[1] * c.d[1] + q.d[2] * c.d[2]) >= opt.cos_tol and \
                distance_point_plane(c.p, q.d, q.p) <= opt.meet_distance:
            return True
    return False


#: per model object: (a weak reference to it, its set-parameter facts, {perpendicular3_mutual: Topology});
#: a model is checked and indexed once, however many images GR is run on (an ObjectModel is frozen)
_PREPARED: dict = {}


def _prepared(model, mutual):
    """(the model's set-parameter facts, (its :class:`lp.vss.rules.Topology`, its rule tables)) after the model's checks,
    computed once per model object and kept while it lives; raises InputError for a malformed model
    (nothing is kept then)."""
    key = id(model)
    ent = _PREPARED.get(key)
    if ent is None or ent[0]() is not model:
        _check_model(model)
        facts = tuple(_model_facts(model))
        try:
            ref = weakref.ref(model, lambda r, key=key: _PREPARED.pop(key) if _PREPARED.get(key, (None,))[0] is r
                              else None)
        except TypeError:            # not weakly referable: no cache
            return facts, _indexed(Topology(model, mutual=mutual))
        ent = _PREPARED[key] = (ref, facts, {})
    topos = ent[2]
    topo = topos.get(mutual)
    if topo is None:
        topo = topos[mutual] = _indexed(Topology(model, mutual=mutual))
    return ent[1], topo


def _indexed(topo):
    """``(topo, rules with the kσ tests, rules without)``: the rule tables per fact kind and element,
    the ``(rule, takes the judge?)`` pairs of :func:`lp.vss.rules.dispatch_table`."""
    table = dispatch_table(topo)
    return (topo, {k: [tuple((r, r in JUDGED) for r in rs) for rs in per] for k, per in table.items()},
            {k: [tuple((r, False) for r in rs) for rs in per] for k, per in table.items()})


class _Engine:
    def __init__(self, model, opt, covariances=None, prepared=None):
        self.opt = opt
        if prepared is None:
            prepared = _indexed(Topology(model, mutual=opt.perpendicular3_mutual))
        self.topo, self._rules_k, self._rules_fixed = prepared
        self.base = FactBase(model.n_edges, model.n_vertices, model.n_faces)
        self.trace = []
        self.judge = None
        if covariances is not None:
            self.judge = Precision(self.base, covariances, opt.k_sigma, opt.floor_mm, opt.floor_rad, opt.sin_min,
                                   opt.k_parallel)
            self._sig = f"beyond {self.judge.k:g} sigma of the propagated precision"
            self._near = 0.5 * self.judge.k * opt.floor_mm

    def _kfail(self, c, rule_fact, g, known, floor):
        """(contradiction?, threshold) of the kσ test of discrepancy g between candidate c and a known fact."""
        bad, _, _, thr = self.judge.exceeds(g, (c, known) if rule_fact else (known, c), floor)
        return bad, thr

    def merge(self, c: Candidate, source: Source | None = None):
        """The new fact for candidate c, or None when it is known; raises Contradiction."""
        if self.judge is not None and source is None:
            return self._merge_k(c)
        b, opt, e = self.base, self.opt, c.element
        if c.kind == DIRECTION or c.kind == LINE:
            known = b.direction[e]
            if known is not None and abs(c.d[0] * known.d[0] + c.d[1] * known.d[1] + c.d[2] * known.d[2]) < opt.cos_tol:
                ang = line_angle_deg(c.d, known.d)
                if ang > opt.angle_tol_deg:
                    raise Contradiction(c.rule, c.inputs + (known.id,),
                                        f"angle between the derived and the known direction of edge {e} (deg)",
                                        ang, opt.angle_tol_deg, relation=c.relation)
            if c.kind == DIRECTION:
                if known is not None:
                    return None
            else:
                kl = b.line[e]
                if kl is not None:
                    gap = distance_point_line(c.p, kl.p, kl.d)
                    if gap > opt.meet_distance:
                        raise Contradiction(c.rule, c.inputs + (kl.id,),
                                            f"distance of the derived line of edge {e} from its known line (mm)",
                                            gap, opt.meet_distance, relation=c.relation)
                    return None
                for pt in b.points[e]:
                    gap = distance_point_line(pt.p, c.p, c.d)
                    if gap > opt.meet_distance:
                        raise Contradiction(c.rule, c.inputs + (pt.id,),
                                            f"distance of a known point of edge {e} from its derived line (mm)",
                                            gap, opt.meet_distance, relation=c.relation)
        elif c.kind == POINT:
            kl = b.line[e]
            if kl is not None:
                gap = distance_point_line(c.p, kl.p, kl.d)
                if gap > opt.meet_distance:
                    raise Contradiction(c.rule, c.inputs + (kl.id,),
                                        f"distance of a point of edge {e} from its known line (mm)",
                                        gap, opt.meet_distance, relation=c.relation)
            if _known_point(b, e, c.p, opt.vertex_tol):
                return None
        elif c.kind == PLANE:
            if _known_plane(b, e, c, opt):
                return None
        elif c.kind == VERTEX:
            kv = b.vertex[e]
            if kv is not None:
                q = kv.p
                gap = math.sqrt((c.p[0] - q[0]) ** 2 + (c.p[1] - q[1]) ** 2 + (c.p[2] - q[2]) ** 2)
                if gap > opt.vertex_tol:
                    raise Contradiction(c.rule, c.inputs + (kv.id,),
                                        f"distance of the derived vertex {e} from its known position (mm)",
                                        gap, opt.vertex_tol, relation=c.relation)
                return None
        elif c.kind == FACE:
            kf = b.face[e]
            if kf is not None:
                ang = line_angle_deg(c.d, kf.d)
                gap = distance_point_plane(c.p, kf.d, kf.p)
                if ang > opt.angle_tol_deg:
                    raise Contradiction(c.rule, c.inputs + (kf.id,),
                                        f"angle between the derived and the known plane of face {e} (deg)",
                                        ang, opt.angle_tol_deg)
                if gap > opt.meet_distance:
                    raise Contradiction(c.rule, c.inputs + (kf.id,),
                                        f"distance of the derived plane of face {e} from its known plane (mm)",
                                        gap, opt.meet_distance)
                return None
        if source is None:
            source = Source("rule", None, c.rule, c.inputs)
        return b.add(c.kind, e, c.p, c.d, source)

    def _merge_k(self, c: Candidate):
        """merge() with the kσ tests of the propagated precision (GROptions.k_sigma): the same
        decisions as the fixed tolerances, a contradiction when the discrepancy exceeds k σ
        instead of the fixed tolerance; a fact derived again within it is dropped (the first
        derivation is kept: the facts derived from it stand)."""
        b, opt, e, J = self.base, self.opt, c.element, self.judge
        # a discrepancy below half of k × the floor cannot exceed k σ (m ≤ |δ| / floor): no test
        # (half: the distances below and the discrepancy functions round differently)
        near = self._near
        if c.kind == DIRECTION or c.kind == LINE:
            known = b.direction[e]
            if known is not None:
                ang = line_angle_deg(c.d, known.d)
                if ang > opt.floor_deg * J.k:
                    bad, thr = self._kfail(c, True, J.direction_gap, known, opt.floor_rad)
                    if bad:
                        raise Contradiction(c.rule, c.inputs + (known.id,),
                                            f"angle between the derived and the known direction of edge {e} (deg)",
                                            ang, math.degrees(thr), relation=c.relation, detail=self._sig)
            if c.kind == DIRECTION:
                if known is not None:
                    return None
            else:
                kl = b.line[e]
                if kl is not None:
                    if distance_point_line(c.p, kl.p, kl.d) < near:
                        return None
                    bad, thr = self._kfail(c, True, J.point_line_gap, kl, opt.floor_mm)
                    if bad:
                        raise Contradiction(c.rule, c.inputs + (kl.id,),
                                            f"distance of the derived line of edge {e} from its known line (mm)",
                                            distance_point_line(c.p, kl.p, kl.d), thr, relation=c.relation,
                                            detail=self._sig)
                    return None
                for pt in b.points[e]:
                    if distance_point_line(pt.p, c.p, c.d) < near:
                        continue
                    bad, thr = J.exceeds(J.point_line_gap, (pt, c), opt.floor_mm)[0::3]
                    if bad:
                        raise Contradiction(c.rule, c.inputs + (pt.id,),
                                            f"distance of a known point of edge {e} from its derived line (mm)",
                                            distance_point_line(pt.p, c.p, c.d), thr, relation=c.relation,
                                            detail=self._sig)
        elif c.kind == POINT:
            kl = b.line[e]
            if kl is not None and distance_point_line(c.p, kl.p, kl.d) >= near:
                bad, thr = self._kfail(c, True, J.point_line_gap, kl, opt.floor_mm)
                if bad:
                    raise Contradiction(c.rule, c.inputs + (kl.id,),
                                        f"distance of a point of edge {e} from its known line (mm)",
                                        distance_point_line(c.p, kl.p, kl.d), thr, relation=c.relation,
                                        detail=self._sig)
            if _known_point(b, e, c.p, opt.vertex_tol):
                return None
        elif c.kind == PLANE:
            if _known_plane(b, e, c, opt):
                return None
        elif c.kind == VERTEX:
            kv = b.vertex[e]
            if kv is not None:
                q = kv.p
                gap = math.sqrt((c.p[0] - q[0]) ** 2 + (c.p[1] - q[1]) ** 2 + (c.p[2] - q[2]) ** 2)
                if gap < near:
                    return None
                bad, thr = self._kfail(c, True, J.point_gap, kv, opt.floor_mm)
                if bad:
                    raise Contradiction(c.rule, c.inputs + (kv.id,),
                                        f"distance of the derived vertex {e} from its known position (mm)",
                                        gap, thr, relation=c.relation, detail=self._sig)
                return None
        elif c.kind == FACE:
            kf = b.face[e]
            if kf is not None:
                bad, thr = (False, 0.0) if line_angle_deg(c.d, kf.d) < 0.5 * J.k * opt.floor_deg else \
                    self._kfail(c, True, J.direction_gap, kf, opt.floor_rad)
                if bad:
                    raise Contradiction(c.rule, c.inputs + (kf.id,),
                                        f"angle between the derived and the known plane of face {e} (deg)",
                                        line_angle_deg(c.d, kf.d), math.degrees(thr), detail=self._sig)
                bad, thr = (False, 0.0) if distance_point_plane(c.p, kf.d, kf.p) < near else \
                    self._kfail(c, True, J.point_plane_gap, kf, opt.floor_mm)
                if bad:
                    raise Contradiction(c.rule, c.inputs + (kf.id,),
                                        f"distance of the derived plane of face {e} from its known plane (mm)",
                                        distance_point_plane(c.p, kf.d, kf.p), thr, detail=self._sig)
                return None
        return b.add(c.kind, e, c.p, c.d, Source("rule", None, c.rule, c.inputs))

    def run(self, initial):
        data = deque()
        for kind, e, p, d, src in initial:
            c = Candidate(kind, e, p, d, src.kind, ())
            f = self.merge(c, src)
            if f is not None:
                self.trace.append(Step(src.kind, (), f.id))
                data.append(f)
        base, topo, opt, trace, judge = self.base, self.topo, self.opt, self.trace, self.judge
        dispatch = self._rules_k if judge is not None else self._rules_fixed
        merge = self._merge_k if judge is not None else self.merge
        pop, push = data.popleft, data.extendleft
        while data:
            datum = pop()
            for rule, judged in dispatch[datum.kind][datum.element]:     # the checks, then the rules in RULES order
                cands = rule(datum, base, topo, opt, judge) if judged else rule(datum, base, topo, opt)
                if not cands:
                    continue
                new = []
                for c in cands:
                    f = merge(c)
                    if f is not None:
                        trace.append(Step(c.rule, c.inputs, f.id, c.relation, datum.id))
                        new.append(f)
                if new:
                    push(reversed(new))


_WORLD_KINDS = {DIRECTION: (False, True), POINT: (True, False), LINE: (True, True), PLANE: (True, True),
                VERTEX: (True, False), FACE: (True, True)}     # kind -> (needs p, needs d)


def _world_facts(facts, model):
    out = []
    for k, wf in enumerate(facts):
        where = f"world fact {k}"
        try:
            kind, e, p, d = wf
        except (TypeError, ValueError):
            raise InputError(None, where, "is not (kind, element, p, d)") from None
        if kind not in _WORLD_KINDS:
            raise InputError(None, where, f"kind {kind!r} is not one of {', '.join(_WORLD_KINDS)}")
        top = model.n_vertices if kind == VERTEX else model.n_faces if kind == FACE else model.n_edges
        if isinstance(e, bool) or not isinstance(e, (int, np.integer)) or not 1 <= e <= top:
            raise InputError(None, where, f"element {e!r} is not a {kind} number 1..{top}"
                             if kind in (VERTEX, FACE) else f"element {e!r} is not an edge number 1..{top}")
        need_p, need_d = _WORLD_KINDS[kind]
        pv = _vec(p, "the point", where, None) if need_p else None
        dv = _unit(_vec(d, "the direction", where, None), "the direction", where, None) if need_d else None
        out.append((kind, int(e), pv, dv, Source("part", ref=k)))
    return out


def reconstruct(model, planes=(), options: GROptions | None = None, facts=()) -> GRResult:
    """Geometrical Reconstruction of one object part (module docstring).

    ``model``: an :class:`lp.vss.knowledge.ObjectModel`; ``planes``: interpretation planes (objects
    with ``edge``, ``normal``, ``point``; any number per edge, from any number of images);
    ``options``: :class:`lp.vss.rules.GROptions` (defaults when None); ``facts``: world facts
    (:class:`WorldFact` or ``(kind, element, p, d)`` tuples, e.g. the data of object parts), input
    after the model's facts and the planes. Returns a :class:`GRResult`;
    a contradiction in the data does not raise but is returned in ``contradiction`` (use
    :meth:`GRResult.raise_for_contradiction` to raise it). Raises :class:`lp.errors.InputError` for
    a malformed model (numbers out of range, incomplete set-parameters) or plane. The model's checks,
    facts and indexes are computed on its first GR and kept while the model object lives (an
    ObjectModel is frozen: GR on many images of one model prepares it once).
    """
    opt = options if options is not None else GROptions()
    model_facts, prepared = _prepared(model, opt.perpendicular3_mutual)
    planes = list(planes)
    initial = list(model_facts) + _image_facts(planes, model.n_edges)
    if facts:
        initial += _world_facts(facts, model)
    covs = [getattr(pl, "cov", None) for pl in planes]
    use_k = opt.k_sigma is not None and planes and all(c is not None for c in covs)
    eng = _Engine(model, opt, covs if use_k else None, prepared)
    contradiction = None
    try:
        eng.run(initial)
    except Contradiction as exc:
        contradiction = exc
    return _result(eng, model, contradiction)


def _result(eng, model, contradiction):
    b = eng.base
    # every vector of the result in one array (one conversion); the result's arrays are its rows
    vecs = []
    vs = [(v, b.vertex[v].p) for v in range(1, model.n_vertices + 1) if b.vertex[v] is not None]
    vecs.extend(p for _, p in vs)
    ed = []
    for e in range(1, model.n_edges + 1):
        line, dr = b.line[e], b.direction[e]
        if line is not None:
            d, p = line.d, line.p
        else:
            d = dr.d if dr is not None else None
            p = b.points[e][0].p if b.points[e] else None
        ed.append((e, d, p, line is not None))
        if d is not None:
            vecs.append(d)
        if p is not None:
            vecs.append(p)
    fs = [(f, b.face[f]) for f in range(1, model.n_faces + 1) if b.face[f] is not None]
    for _, fa in fs:
        vecs.append(fa.d)
        vecs.append(fa.p)
    rows = iter(list(np.array(vecs, dtype=float).reshape(-1, 3)))
    vertices = {v: next(rows) for v, _ in vs}
    edges = {}
    for e, d, p, complete in ed:
        dv = None if d is None else next(rows)
        pv = None if p is None else next(rows)
        edges[e] = EdgeResult(dv, pv, complete, len(b.planes[e]))
    faces = {}
    for f, _ in fs:
        dv = next(rows)
        faces[f] = (dv, next(rows))
    unknown = Remainder(
        vertices=tuple(v for v in range(1, model.n_vertices + 1) if b.vertex[v] is None),
        edges=tuple(e for e in range(1, model.n_edges + 1) if b.line[e] is None),
        directions=tuple(e for e in range(1, model.n_edges + 1) if b.direction[e] is None),
        faces=tuple(f for f in range(1, model.n_faces + 1) if b.face[f] is None))
    return GRResult(vertices, edges, faces, tuple(b.facts), tuple(eng.trace), unknown, contradiction, b)


# --- Table 2 --------------------------------------------------------------------------------------

def trace_rows(result: GRResult, n_edges: int, group_inputs: bool = True) -> list:
    """The trace as Table 2 rows: a list of ``(label, {edge: set of "d", "p", "s"}, note)``, the
    information each edge has after the step (d direction, p a point — a point fact or its complete
    line —, s a plane). With ``group_inputs`` the model's facts make one row ("model"), the
    image planes another ("image") and the world facts another ("part"); then one row per derived fact, labelled with its rule and note
    naming the fact (vertices and faces appear in the note only)."""
    state = {e: set() for e in range(1, n_edges + 1)}
    rows = []
    pending = None
    for k, st in enumerate(result.trace):
        f: Fact = result.facts[st.output]
        if f.kind in (DIRECTION, LINE):
            state[f.element].add("d")
        if f.kind in (POINT, LINE):
            state[f.element].add("p")
        if f.kind == PLANE:
            state[f.element].add("s")
        what = f"{f.kind} {'e' if f.kind in (DIRECTION, POINT, PLANE, LINE) else f.kind[0]}{f.element}"
        if group_inputs and st.rule in ("model", "image", "part"):
            if pending is not None and pending[0] != st.rule:
                rows.append(pending)
            notes = (pending[2] + ", " if pending is not None and pending[0] == st.rule else "") + what
            pending = (st.rule, {e: set(s) for e, s in state.items()}, notes)
            continue
        if pending is not None:
            rows.append(pending)
            pending = None
        inputs = ", ".join(str(i) for i in st.inputs)
        rows.append((f"{st.rule}({inputs})", {e: set(s) for e, s in state.items()}, f"{f.id}: {what}"))
    if pending is not None:
        rows.append(pending)
    return rows


def render_table2(rows, n_edges: int) -> str:
    """Markdown table of Table 2 rows (:func:`trace_rows`, or hand-made rows of the same form):
    one column per edge with three marks for direction, point and plane — ``x`` known before the
    row, ``+`` new in the row, ``.`` unknown (the seed's "new" mark is lost in the OCR)."""
    head = "| step | " + " | ".join(f"e{e} d p s" for e in range(1, n_edges + 1)) + " | derived |"
    sep = "|---|" + "---|" * n_edges + "---|"
    out = [head, sep]
    prev = {e: set() for e in range(1, n_edges + 1)}
    for label, state, note in rows:
        cells = []
        for e in range(1, n_edges + 1):
            marks = []
            for k in ("d", "p", "s"):
                marks.append("+" if k in state[e] and k not in prev[e] else "x" if k in state[e] else ".")
            cells.append(" ".join(marks))
        out.append(f"| {label} | " + " | ".join(cells) + f" | {note} |")
        prev = state
    return "\n".join(out) + "\n"
