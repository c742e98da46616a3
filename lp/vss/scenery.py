"""Clustering real object parts (seed 000 §5 on §4's decision): the bridge from a list of
:class:`lp.vss.parts.ObjectPart` to :mod:`lp.vss.clustering`'s abstract problem.

Definitions (docs/vss.md, "Clustering real object parts"):

- **Pair compatibility.** Parts of different model types are never compatible. Two parts of one
  type are compatible when :func:`lp.vss.compatibility.compatible` says so *in both orders*
  (A inserted first and B compared, and B first and A compared): the decision is not symmetric by
  construction (A is inserted under the identity, B tried under each association), so the pair's
  relation is defined as the conjunction, which is symmetric. Each order is decided once and cached,
  with each part inserted into its model once (``data_a``); the second order is decided only when
  the first says compatible. :attr:`PartsProblem.asymmetric` lists the pairs whose first order
  said compatible and the second not (none in the tests and benchmarks; the Fig. 35 test checks
  both orders of every pair).
- **Centre** of a part: the mean of its vertices (§5.2); a part without vertices: the mean of its
  edges' extent points (:attr:`lp.vss.parts.ObjectPart.centre`).
- **The merged model M of a cluster** (Algorithm 2's ``compare(M, p2)``): the cluster's parts
  inserted one by one in the order of their indices: the first under the identity, each next one
  by :func:`lp.vss.compatibility.compatible` against the data merged so far (``data_a``), which
  gives the association the part takes in the cluster and the merged data. ``compare(M, p2)`` is
  that decision for p2 against M. A cluster whose pairs are compatible but whose parts cannot all
  be merged (a contradiction appears only with three or more) has no M; it is not a proper
  cluster (clustering's ``joint``): no method chooses it.
- **Incompleteness** of a cluster: incomplete EOPs / all EOPs of its model, from the status flags
  of the GR run on M's data (:attr:`lp.vss.engine.GRResult.eop`). The EOPs counted are every
  vertex, edge and face of the model. A vertex is complete when its parameters 1-3 are valid; a
  face when its parameters 1-9 (a point and two vectors: its plane) are valid; an edge when its
  parameters 1-6 (a point and the direction: its line) are valid and both of its end vertices are
  complete (its extent is then known). An edge's parameters 7-10 (the 2-D segment of an image) and
  11-19 (a second point or a plane) are not asked for: world data never give the former, and the
  latter say nothing the line and the end vertices do not. A cluster without M (never chosen)
  counts as incompleteness 1.

:func:`cluster_parts` runs one of the four methods and returns a :class:`ClusterResult`. Greedy
(Algorithm 2) decides only the pairs it needs when the distance scale is given as a number
(``lazy``): the row of each p1 among the parts still in the list, then ``compare(M, p2)``.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

import numpy as np

from lp.errors import InputError
from lp.vss import clustering as cl
from lp.vss.compatibility import OPCOptions, compatible, insert
from lp.vss.facts import VALID
from lp.vss.parts import ObjectPart, PartEdge, PartVertex

__all__ = ["METHODS", "PartsProblem", "ClusterResult", "eop_incompleteness", "check_parts", "cluster_parts",
           "fig35_parts", "FIG35_UNIT_MM"]

#: the clustering methods of :func:`cluster_parts`
METHODS = ("greedy", "comprehensive", "exact", "exhaustive")


def eop_incompleteness(model, result) -> float:
    """Incomplete EOPs / all EOPs (vertices, edges, faces) of ``model`` after the GR run ``result``
    (:class:`lp.vss.engine.GRResult`), by the module docstring's definition of complete."""
    t = result.eop
    v_ok = [bool(np.all(t.vertex_flags[k] == VALID)) for k in range(model.n_vertices)]
    n_ok = sum(v_ok)
    for e, (a, b) in enumerate(model.edge_vertices):
        if np.all(t.edge_flags[e, 0:6] == VALID) and v_ok[a - 1] and v_ok[b - 1]:
            n_ok += 1
    n_ok += sum(bool(np.all(t.face_flags[k] == VALID)) for k in range(model.n_faces))
    total = model.n_vertices + model.n_edges + model.n_faces
    return 1.0 - n_ok / total if total else 1.0


def _label(p, i):
    return p.name if p.name else str(i + 1)


def check_parts(parts, kb, path=None) -> None:
    """Check that every part's model type is in the knowledge base ``kb`` and its element numbers
    are the model's. Raises :class:`InputError` naming ``path`` and ``parts[i]`` (with "did you
    mean" for a type close to a known one)."""
    names = tuple(kb.names())
    if not parts:
        raise InputError(path, "parts", "is empty: nothing to cluster")
    for i, p in enumerate(parts):
        if p.model not in names:
            close = difflib.get_close_matches(p.model, names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f" (known: {', '.join(names)})"
            raise InputError(path, f"parts[{i}].model", f"unknown model type {p.model!r}{hint}")
        m = kb[p.model]
        for j, e in enumerate(p.edges):
            if not 1 <= e.edge <= m.n_edges:
                raise InputError(path, f"parts[{i}].edges[{j}].edge",
                                 f"edge {e.edge} is not an edge of {m.name} (1..{m.n_edges})")
        for j, v in enumerate(p.vertices):
            if not 1 <= v.vertex <= m.n_vertices:
                raise InputError(path, f"parts[{i}].vertices[{j}].vertex",
                                 f"vertex {v.vertex} is not a vertex of {m.name} (1..{m.n_vertices})")


class PartsProblem:
    """The bridge (module docstring) over ``parts`` (:class:`ObjectPart`) of the models of ``kb``
    (a :class:`lp.vss.knowledge.KnowledgeBase` or any mapping name → model with ``names()``), with
    the decision's ``options`` (:class:`OPCOptions`). Checks the parts (:func:`check_parts`; raises
    :class:`InputError`). Decisions are computed on demand and cached; ``n_decisions`` counts the
    calls of :func:`lp.vss.compatibility.compatible` (pair orders and merges), ``n_inserts`` the
    single-part insertions."""

    def __init__(self, parts, kb, options: OPCOptions | None = None, path=None):
        self.parts = list(parts)
        check_parts(self.parts, kb, path)
        self.kb = kb
        self.options = options if options is not None else OPCOptions()
        self.n = len(self.parts)
        self.labels = tuple(_label(p, i) for i, p in enumerate(self.parts))
        self.centres = np.array([p.centre for p in self.parts], dtype=float)
        self._models = [kb[p.model] for p in self.parts]
        self._data = [None] * self.n
        self._order = {}
        self._pair = {}
        self._merged = {}
        self.asymmetric = []
        self.n_decisions = 0
        self.n_inserts = 0

    def model(self, i):
        """The model of part i (0-based)."""
        return self._models[i]

    def data(self, i):
        """Part i inserted alone: (ModelData, contradiction or None), cached."""
        if self._data[i] is None:
            self._data[i] = insert(self._models[i], self.parts[i], self.options)
            self.n_inserts += 1
        return self._data[i]

    def decide(self, i, j):
        """The :class:`lp.vss.compatibility.Decision` of part i first, part j second (cached)."""
        key = (i, j)
        d = self._order.get(key)
        if d is None:
            d = compatible(self._models[i], self.parts[i], self.parts[j], self.options, data_a=self.data(i)[0])
            self.n_decisions += 1
            self._order[key] = d
        return d

    def pair(self, i, j) -> bool:
        """Whether parts i and j (0-based) are compatible: same type and both orders (cached)."""
        if i == j:
            return True
        key = (min(i, j), max(i, j))
        v = self._pair.get(key)
        if v is None:
            if self.parts[i].model != self.parts[j].model:
                v = False
            else:
                a = self.decide(*key).compatible
                b = a and self.decide(key[1], key[0]).compatible      # the second order only when needed
                if a != b:
                    self.asymmetric.append(key)
                v = b
            self._pair[key] = v
        return v

    def table(self) -> np.ndarray:
        """The full (n, n) compatibility table (diagonal True), deciding every pair not yet known."""
        C = np.eye(self.n, dtype=bool)
        for i in range(self.n):
            for j in range(i + 1, self.n):
                C[i, j] = C[j, i] = self.pair(i, j)
        return C

    def known_table(self) -> np.ndarray:
        """The pairs decided so far: an (n, n) object array of True, False or None (not decided)."""
        T = np.full((self.n, self.n), None, dtype=object)
        for i in range(self.n):
            T[i, i] = True
        for (i, j), v in self._pair.items():
            T[i, j] = T[j, i] = v
        return T

    def merged(self, cluster):
        """M of a cluster (a sequence of 0-based indices of parts of one type, merged in sorted
        order): ``(ModelData, {part: association index})`` or None when the parts cannot all be
        merged (module docstring). Cached per cluster."""
        c = tuple(sorted(int(i) for i in cluster))
        if c in self._merged:
            return self._merged[c]
        if len(c) == 1:
            data, bad = self.data(c[0])
            out = None if bad is not None else (data, {c[0]: 1})
        else:
            prev = self.merged(c[:-1])
            out = None
            if prev is not None and self.parts[c[-1]].model == self.parts[c[0]].model:
                out = self._extend(c[:-1], prev, c[-1])
        self._merged[c] = out
        return out

    def _extend(self, c, prev, p):
        if len(c) == 1:                    # M of one part is its insertion: the pair's decision (cached)
            d = self.decide(c[0], p)
        else:
            d = compatible(self._models[c[0]], self.parts[c[0]], self.parts[p], self.options, data_a=prev[0])
            self.n_decisions += 1
        if not d.compatible:
            return None
        return d.data, {**prev[1], p: d.association.index}

    def compare(self, cluster, p) -> bool:
        """Algorithm 2's compare(M, p): part p against the merged model of ``cluster``; caches the
        merged model of the cluster with p."""
        c = tuple(sorted(int(i) for i in cluster))
        key = tuple(sorted(c + (int(p),)))
        if key in self._merged:
            return self._merged[key] is not None
        prev = self.merged(c)
        out = None
        if prev is not None and self.parts[p].model == self.parts[c[0]].model:
            out = self._extend(c, prev, int(p))
        self._merged[key] = out
        return out is not None

    def incompleteness(self, cluster) -> float:
        """Incompleteness of the object the cluster's parts make (module docstring)."""
        m = self.merged(cluster)
        if m is None:
            return 1.0
        return eop_incompleteness(self._models[min(cluster)], m[0].result)

    def problem(self, distance_scale="max") -> cl.ClusteringProblem:
        """The full :class:`lp.vss.clustering.ClusteringProblem` (decides every pair)."""
        return cl.make_problem(self.table(), centres=self.centres, incompleteness=self.incompleteness,
                               merge_compatible=self.compare, labels=self.labels, distance_scale=distance_scale,
                               joint=self.joint)

    def joint(self, cluster) -> bool:
        """Whether the cluster's parts merge into one model (its M exists): clustering's ``joint``."""
        return self.merged(cluster) is not None


@dataclass(frozen=True)
class ClusterResult:
    """The outcome of :func:`cluster_parts`.

    ``labels`` the parts' names (their ``name``, else 1-based numbers); ``clusters`` tuple of
    tuples of 0-based part indices (canonical order); ``associations`` {part index: the 1-based
    association under which it joined its cluster's model (1 for a cluster's first part); None for a
    part of a cluster without merged model}; ``incompleteness`` per cluster; ``objective`` J of the
    partition (§5.2, with ``scale`` L); ``table`` the (n, n) compatibility table as decided (object
    array: True, False, None for pairs not decided by a lazy greedy run); ``centres`` (n, 3) mm;
    ``method``, ``w``; ``n_decisions`` calls of the decision procedure, ``n_inserts`` single-part
    insertions; ``asymmetric`` pairs (1-based) whose two orders disagreed; ``models`` the model
    type per part."""

    labels: tuple
    clusters: tuple
    associations: dict
    incompleteness: tuple
    objective: float
    table: np.ndarray
    centres: np.ndarray
    method: str
    w: float
    scale: float
    n_decisions: int
    n_inserts: int
    asymmetric: tuple
    models: tuple = field(default=())

    def cluster_labels(self) -> list:
        """The clusters as lists of part labels."""
        return [[self.labels[i] for i in c] for c in self.clusters]

    def to_dict(self) -> dict:
        """A JSON-ready dict of the result (labels for parts, 1-based pair lists)."""
        n = len(self.labels)
        return {
            "method": self.method, "w": self.w, "distance_scale_mm": self.scale, "objective": self.objective,
            "parts": [{"label": self.labels[i], "model": self.models[i] if self.models else None,
                       "centre": [float(x) for x in self.centres[i]]} for i in range(n)],
            "clusters": [{"parts": [self.labels[i] for i in c],
                          "associations": {self.labels[i]: self.associations.get(i) for i in c},
                          "incompleteness": self.incompleteness[k]} for k, c in enumerate(self.clusters)],
            "compatibility": [[None if self.table[i, j] is None else bool(self.table[i, j]) for j in range(n)]
                              for i in range(n)],
            "decisions": self.n_decisions, "inserts": self.n_inserts,
            "asymmetric_pairs": [list(p) for p in self.asymmetric],
        }


def _lazy_greedy(pp: PartsProblem, order=None):
    """Algorithm 2 (:func:`lp.vss.clustering.greedy_search`, nearest first), deciding pairs on demand."""
    L1 = list(range(pp.n)) if order is None else [int(i) for i in order]
    if sorted(L1) != list(range(pp.n)):
        raise InputError(None, "order", f"must be a permutation of the {pp.n} part indices")
    X = pp.centres
    return cl.greedy_search(L1, pp.pair, lambda i, j: float(np.linalg.norm(X[j] - X[i])), pp.compare)


def cluster_parts(parts, kb, w: float = 0.5, method: str = "greedy", options: OPCOptions | None = None, *,
                  distance_scale="max", order=None, path=None, pp: PartsProblem | None = None) -> ClusterResult:
    """Cluster object parts into objects (module docstring).

    ``parts``: :class:`ObjectPart` list; ``kb``: the knowledge base; ``w`` in [0, 1]; ``method``
    one of :data:`METHODS` (greedy = Algorithm 2 nearest first, comprehensive = Algorithm 3 with the
    printed score, exact = :func:`lp.vss.clustering.exact`, exhaustive = the enumeration, n ≤ 10);
    ``options`` the decision's thresholds; ``distance_scale`` L as in
    :func:`lp.vss.clustering.make_problem` (``"max"`` needs every pair decided; a number lets greedy
    decide only the pairs it needs); ``order`` greedy's and comprehensive's input order (0-based);
    ``path`` names the parts file in errors; ``pp`` a :class:`PartsProblem` to reuse (its caches).
    Returns a :class:`ClusterResult`. Raises :class:`InputError` for bad parts, w, method or scale,
    or a problem too large for the method.
    """
    if method not in METHODS:
        close = difflib.get_close_matches(str(method), METHODS, n=1)
        raise InputError(None, "method", f"unknown method {method!r}" + (f"; did you mean {close[0]!r}?" if close
                                                                          else f" (one of {', '.join(METHODS)})"))
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not (0.0 <= float(w) <= 1.0):
        raise InputError(None, "w", f"must be a number in [0, 1], got {w!r}")
    pp = pp if pp is not None else PartsProblem(parts, kb, options, path)
    lazy = method == "greedy" and not isinstance(distance_scale, str)
    if lazy:
        try:
            scale = float(distance_scale)
        except (TypeError, ValueError):
            scale = math.nan
        if not (math.isfinite(scale) and scale > 0):
            raise InputError(None, "distance_scale", f"must be 'max', 'none' or a length > 0, got {distance_scale!r}")
        P = _lazy_greedy(pp, order)
        D = np.sqrt(((pp.centres[:, None, :] - pp.centres[None, :, :]) ** 2).sum(-1)) / scale
        J = 0.0
        for c in P:
            J += w * pp.incompleteness(c) + (1.0 - w) * sum(D[a, b] for k, a in enumerate(c) for b in c[k + 1:])
        table = pp.known_table()
    else:
        prob = pp.problem(distance_scale)
        scale = prob.scale
        if method == "greedy":
            P = cl.greedy(prob, order=order)
        elif method == "comprehensive":
            P = cl.comprehensive(prob, w, order=order)
        elif method == "exact":
            P = cl.exact(prob, w)
        else:
            P = cl.exhaustive(prob, w)
        J = cl.objective(prob, P, w)
        table = pp.known_table()
    assoc = {}
    inc = []
    for c in P:
        m = pp.merged(c)
        for i in c:
            assoc[i] = None if m is None else m[1][i]
        inc.append(pp.incompleteness(c))
    return ClusterResult(labels=pp.labels, clusters=tuple(P), associations=assoc, incompleteness=tuple(inc),
                         objective=float(J), table=table, centres=pp.centres, method=method, w=float(w),
                         scale=float(scale), n_decisions=pp.n_decisions, n_inserts=pp.n_inserts,
                         asymmetric=tuple((i + 1, j + 1) for i, j in pp.asymmetric),
                         models=tuple(p.model for p in pp.parts))


# --- Fig. 35 with parts of the rectangle model --------------------------------------------------------

#: Fig. 35's drawing unit in world mm (the scene of :func:`lp.vss.clustering.fig35_scene` × 50)
FIG35_UNIT_MM = 50.0

# (name, [(edge, (x1, y1), (x2, y2)), ...], [(vertex, (x, y)), ...]) in drawing units, z = 0.
# Rectangle A = x 0..90, y 20..100 (parts 1, 2, 5, 7); part 3 a piece of a narrower rectangle
# (x 0..40); part 10 a bottom edge at y = 0 (a taller one); B = x 130..190, y 40..130 (parts 4, 6);
# C = x 0..60, y -110..-40 (parts 8, 9). Edges: 1 bottom (V1-V2), 2 right (V2-V3), 3 top (V3-V4),
# 4 left (V4-V1) as in fixtures/vss/rectangle.toml.
_FIG35 = (
    ("1", ((3, (25, 100), (0, 100)), (4, (0, 100), (0, 65))), ((4, (0, 100)),)),
    ("2", ((4, (0, 60), (0, 20)),), ((1, (0, 20)),)),
    ("3", ((1, (20, 20), (40, 20)),), ((2, (40, 20)),)),
    ("4", ((1, (130, 40), (150, 40)), (4, (130, 80), (130, 40))), ((1, (130, 40)),)),
    ("5", ((3, (90, 100), (45, 100)),), ((3, (90, 100)),)),
    ("6", ((4, (130, 85), (130, 40)),), ((1, (130, 40)),)),
    ("7", ((1, (30, 20), (90, 20)), (2, (90, 20), (90, 75))), ((2, (90, 20)),)),
    ("8", ((2, (60, -70), (60, -40)),), ((3, (60, -40)),)),
    ("9", ((2, (60, -65), (60, -40)), (3, (60, -40), (35, -40))), ((3, (60, -40)),)),
    ("10", ((1, (30, 0), (60, 0)),), ()),
)


def fig35_parts(model_name: str = "rectangle") -> list:
    """Fig. 35's ten parts as :class:`ObjectPart` of the rectangle model (fixtures/vss/rectangle.toml),
    world mm in the plane z = 0 (:data:`FIG35_UNIT_MM` per drawing unit). With the real decision
    (:func:`lp.vss.compatibility.compatible`, default options) their Table 13 has exactly the three
    maximal proper clusters holding part 1 that §5.1 names: {1,2,3}, {1,5,10}, {1,2,5,7}."""
    s = FIG35_UNIT_MM

    def P(xy):
        return np.array([xy[0] * s, xy[1] * s, 0.0])
    return [ObjectPart(model_name, tuple(PartEdge(e, P(a), P(b)) for e, a, b in edges),
                       tuple(PartVertex(v, P(p)) for v, p in verts), name=name)
            for name, edges, verts in _FIG35]
