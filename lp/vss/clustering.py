"""Clustering of object parts into objects (seed 000 §5): the objective, the seed's greedy and
comprehensive algorithms, an exact optimum and the exhaustive reference.

The input is an abstract :class:`ClusteringProblem`, independent of how compatibility is decided:

- n object parts, numbered 0 … n−1 in the code and shown 1-based (``labels``) as the seed does;
- ``distance[m, k]``: the Euclidean distance between the centres of parts m and k (the centre of a
  part is the mean of its vertices, world mm), given as centres or as a matrix;
- ``compatible[m, k]``: the symmetric pair relation of the decision procedure (OPC, §4; not an
  equivalence relation, §5.5);
- ``incompleteness(cluster)``: the fraction of incomplete elementary object parts (EOPs) of the
  object the parts of a cluster make (§5.2; from the GR engine, or :func:`coverage_incompleteness`);
- optionally ``merge_compatible(cluster, part)``: Algorithm 2's ``compare(M, p2)``, the test of a
  part against the model M merged from a cluster (default: compatible with every member);
- optionally ``joint(cluster)``: whether a cluster of three or more pairwise compatible parts makes
  one object (its parts merge without contradiction); a cluster failing it is not proper, nor is
  any cluster holding it (default: pairwise compatibility suffices).

**Objective (§5.2), as read here.** A partition is *proper* when every pair of parts in each of its
clusters is compatible. Its cost is

    J(P) = Σ_{c ∈ P} [ w · incompleteness(c) + (1 − w) · Σ_{m < k ∈ c} d(o_m, o_k) / L ]

summed over the unordered pairs of each cluster (a singleton has no pair), with ``w ∈ [0, 1]``.
The OCR prints the distance un-normalised (L = 1, mm) next to a ratio in [0, 1]; then w would
have to be within ~1/L_scene of 1 to matter and the chosen partition would change with the unit
of length. Here L is ``distance_scale``: by default ``"max"``, the largest distance between two
distinct compatible parts (so each pair term is in [0, 1] like the incompleteness, and the result
does not depend on the unit); ``"none"`` gives the printed, raw reading; a number gives L in mm.
w = 0 then prefers singletons (no pair, no cost), w = 1 the most complete objects regardless of
distance.

**Algorithms.**

- :func:`greedy`: Algorithm 2 (§5.3), "greedy search for the nearest compatible object part".
  The OCR's comment sorts the candidates "according to decreasing distance to p1"; this module
  sorts nearest first by default (``sort="increasing"``), the reading that fits the heading, the
  objective (distance is a cost) and Fig. 35, and offers ``sort="decreasing"`` as printed. The
  order of the input list matters (§5.5, Fig. 36): ``order`` gives it.
- :func:`comprehensive`: Algorithm 3 (§5.4): for the first remaining part p1, every subset of its
  row of the clustering table (p1 and its compatible remaining parts) that holds p1 and is proper
  is scored by ``q = w · incompleteness + (1 − w) · compactness``; the best becomes a cluster and
  leaves the list. Row size limited by ``max_row``.
- :func:`exact`: the optimum of J over proper partitions: set partitioning over all proper
  clusters (the cliques of the compatibility graph) per connected component of the compatibility
  graph, solved as an integer program by ``scipy.optimize.milp`` (HiGHS) or, for small dense
  components, by dynamic programming over subsets. Limited by the number of cliques.
- :func:`exhaustive`: every set partition (restricted-growth strings, :mod:`lp.vss.partitions`),
  the reference for small n (Bell(n) partitions, Appendix C).

Partitions are tuples of clusters, each a sorted tuple of 0-based part indices, the clusters in the
order of their smallest index (:func:`canonical`). Ties (equal within a relative 1e-9) are broken by
stated, deterministic rules, so no decision flips on round-off.

The two scenes of the seed's figures are rebuilt with a small 2-D decision procedure
(:class:`RectangleModel`): :func:`fig35_scene` (ten parts, Table 13) and :func:`fig36_scene`
(three parts a–b–c). docs/vss.md ("Clustering of object parts") tells how.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations
from typing import Callable, Sequence

import numpy as np

from lp.errors import InputError, ProblemError
from lp.vss.partitions import bell, rgs_to_partition, set_partitions

__all__ = [
    "ClusteringProblem", "make_problem", "coverage_incompleteness", "canonical", "format_partition",
    "is_proper", "cluster_cost", "objective", "proper_clusters", "maximal_proper_clusters",
    "greedy", "greedy_search", "comprehensive", "exact", "exhaustive", "random_problem",
    "RectangleModel", "RectanglePart", "rectangle_problem", "fig35_scene", "fig36_scene",
    "TIE_RTOL", "MAX_ROW_LIMIT",
]

#: relative tolerance within which two costs or distances count as equal (then a stated rule decides)
TIE_RTOL = 1e-9
#: the largest row (parts compatible with p1, p1 excluded) :func:`comprehensive` accepts at all
MAX_ROW_LIMIT = 24


def _err(key, problem):
    return InputError(None, key, problem)


@dataclass(frozen=True, eq=False)
class ClusteringProblem:
    """An object-part clustering problem (build it with :func:`make_problem`, which checks it).

    ``compatible``: (n, n) bool, symmetric, diagonal True. ``distance``: (n, n) raw distances (mm),
    symmetric, zero diagonal. ``d``: ``distance / scale``, the distances the objective uses.
    ``scale``: the normalising length L (1.0 for the raw reading). ``labels``: the parts' names
    (default "1" … "n"). ``incompleteness``, ``merge_compatible``: the callables described in the
    module docstring, taking and returning plain Python values.
    """

    compatible: np.ndarray
    distance: np.ndarray
    d: np.ndarray
    scale: float
    incompleteness_fn: Callable
    merge_compatible: Callable | None
    labels: tuple
    joint: Callable | None = None
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        """The number of object parts."""
        return int(self.compatible.shape[0])

    def incompleteness(self, cluster) -> float:
        """``incompleteness(cluster)`` in [0, 1] for a cluster (any iterable of part indices),
        memoised by the sorted tuple. Raises :class:`InputError` when the user's function returns
        something that is not a finite number in [0, 1]."""
        key = tuple(sorted(cluster))
        v = self._cache.get(key)
        if v is None:
            v = self.incompleteness_fn(key)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise _err("incompleteness", f"returned {v!r} for cluster "
                           f"{format_partition(self, (key,))}, not a number") from None
            if not (0.0 <= v <= 1.0):
                raise _err("incompleteness", f"returned {v!r} for cluster "
                           f"{format_partition(self, (key,))}, not within [0, 1]")
            self._cache[key] = v
        return v


def make_problem(compatible, *, centres=None, distance=None, incompleteness=None,
                 merge_compatible=None, labels=None, distance_scale="max", joint=None) -> ClusteringProblem:
    """Check and assemble a :class:`ClusteringProblem`.

    Takes ``compatible`` (n × n, bool or 0/1, symmetric; the diagonal is ignored and taken as
    True); exactly one of ``centres`` ((n, k) part centres, mm) or ``distance`` ((n, n), symmetric,
    ≥ 0, finite); ``incompleteness`` (a callable of a sorted tuple of part indices → [0, 1];
    required); optionally ``merge_compatible(cluster, part) -> bool`` for Algorithm 2 and
    ``labels`` (n names) and ``joint(cluster) -> bool`` (module docstring; asked for sorted
    tuples of three or more pairwise compatible parts). ``distance_scale``: ``"max"`` (default; L = the largest distance
    between two distinct compatible parts, 1 when there is none or it is 0), ``"none"`` (L = 1,
    the raw reading) or a positive number (L in the distance unit).
    Returns the problem. Raises :class:`InputError` with a one-line message on bad input.
    """
    try:
        C = np.asarray(compatible)
    except Exception:  # noqa: BLE001 - anything that is not an array is bad input
        raise _err("compatible", "not an array") from None
    if C.ndim != 2 or C.shape[0] != C.shape[1]:
        raise _err("compatible", f"must be a square n × n matrix, got shape {C.shape}")
    n = C.shape[0]
    if C.dtype != bool:
        if not np.issubdtype(C.dtype, np.number) or not np.all(np.isin(C, (0, 1))):
            raise _err("compatible", "entries must be booleans or 0/1")
        C = C.astype(bool)
    C = C.copy()
    np.fill_diagonal(C, True)
    if not np.array_equal(C, C.T):
        i, j = np.argwhere(C != C.T)[0]
        raise _err("compatible", f"not symmetric: parts {i + 1} and {j + 1} "
                   f"({bool(C[i, j])} one way, {bool(C[j, i])} the other)")
    if (centres is None) == (distance is None):
        raise _err("distance", "give exactly one of centres or distance")
    if centres is not None:
        X = np.asarray(centres, dtype=float)
        if X.ndim != 2 or X.shape[0] != n:
            raise _err("centres", f"must be an (n, k) array with n = {n}, got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            raise _err("centres", "not all finite")
        D = np.sqrt(((X[:, None, :] - X[None, :, :]) ** 2).sum(axis=2))
    else:
        D = np.asarray(distance, dtype=float)
        if D.shape != (n, n):
            raise _err("distance", f"must be {n} × {n}, got shape {D.shape}")
        if not np.all(np.isfinite(D)) or np.any(D < 0):
            raise _err("distance", "entries must be finite and ≥ 0")
        if not np.allclose(D, D.T, rtol=1e-12, atol=0.0):
            raise _err("distance", "not symmetric")
        D = 0.5 * (D + D.T)
        np.fill_diagonal(D, 0.0)
    if not callable(incompleteness):
        raise _err("incompleteness", "a callable of a cluster (tuple of part indices) is required")
    if merge_compatible is not None and not callable(merge_compatible):
        raise _err("merge_compatible", "must be callable(cluster, part) -> bool")
    if joint is not None and not callable(joint):
        raise _err("joint", "must be callable(cluster) -> bool")
    if labels is None:
        labels = tuple(str(i + 1) for i in range(n))
    else:
        labels = tuple(str(x) for x in labels)
        if len(labels) != n:
            raise _err("labels", f"{len(labels)} labels for {n} parts")
    if isinstance(distance_scale, str):
        if distance_scale == "none":
            scale = 1.0
        elif distance_scale == "max":
            off = C & ~np.eye(n, dtype=bool)
            scale = float(D[off].max()) if off.any() else 0.0
            scale = scale if scale > 0 else 1.0
        else:
            raise _err("distance_scale", f"must be 'max', 'none' or a length > 0, got {distance_scale!r}")
    else:
        try:
            scale = float(distance_scale)
        except (TypeError, ValueError):
            raise _err("distance_scale", f"must be 'max', 'none' or a length > 0, got {distance_scale!r}") from None
        if not (np.isfinite(scale) and scale > 0):
            raise _err("distance_scale", f"must be a finite length > 0, got {distance_scale!r}")
    return ClusteringProblem(compatible=C, distance=D, d=D / scale, scale=scale,
                             incompleteness_fn=incompleteness, merge_compatible=merge_compatible,
                             labels=labels, joint=joint)


def coverage_incompleteness(covers: Sequence, all_eops) -> Callable:
    """An incompleteness function from coverage: part i shows the EOP ids ``covers[i]``.

    Takes a sequence of sets (one per part) and the set of all EOP ids of the model; returns
    ``f(cluster) = 1 − |∪_{i ∈ cluster} covers[i] ∩ all| / |all|``. Raises :class:`InputError`
    for an empty model.
    """
    all_set = frozenset(all_eops)
    if not all_set:
        raise _err("all_eops", "the model has no elementary object parts")
    sets = [frozenset(c) & all_set for c in covers]

    def f(cluster):
        u = set()
        for i in cluster:
            u |= sets[i]
        return 1.0 - len(u) / len(all_set)
    return f


def canonical(partition) -> tuple[tuple[int, ...], ...]:
    """The canonical form of a partition: each cluster sorted, clusters by their smallest index."""
    return tuple(sorted((tuple(sorted(int(i) for i in c)) for c in partition if len(c)),
                        key=lambda c: c[0]))


def format_partition(problem: ClusteringProblem, partition) -> str:
    """The partition in the seed's notation with the parts' labels, e.g. ``{1,2,5,7} {3} {4,6}``."""
    return " ".join("{" + ",".join(problem.labels[i] for i in c) + "}" for c in canonical(partition))


def _check_partition(problem, partition):
    P = canonical(partition)
    flat = [i for c in P for i in c]
    if sorted(flat) != list(range(problem.n)):
        raise _err("partition", f"does not hold each of the {problem.n} parts exactly once")
    return P


def _check_w(w):
    try:
        w = float(w)
    except (TypeError, ValueError):
        raise _err("w", f"must be a number in [0, 1], got {w!r}") from None
    if not (0.0 <= w <= 1.0):
        raise _err("w", f"must be in [0, 1], got {w!r}")
    return w


def _cluster_proper(problem, c) -> bool:
    C = problem.compatible
    if not all(C[a, b] for a, b in combinations(c, 2)):
        return False
    return problem.joint is None or len(c) < 3 or bool(problem.joint(tuple(sorted(c))))


def is_proper(problem: ClusteringProblem, partition) -> bool:
    """True when every pair of parts within each cluster of ``partition`` is compatible (§5.2)
    and, when the problem has ``joint``, each cluster of three or more passes it.

    Raises :class:`InputError` when ``partition`` is not a partition of the problem's parts.
    """
    P = _check_partition(problem, partition)
    return all(_cluster_proper(problem, c) for c in P)


def _pair_sum(problem, c) -> float:
    d = problem.d
    return float(sum(d[a, b] for a, b in combinations(c, 2)))


def _compactness(problem, c, kind):
    s = _pair_sum(problem, c)
    if kind == "sum":
        return s
    k = len(c)
    return s / (k * (k - 1) / 2) if k > 1 else 0.0


def cluster_cost(problem: ClusteringProblem, cluster, w: float) -> float:
    """One cluster's term of the objective: ``w · incompleteness(c) + (1 − w) · Σ_pairs d / L``."""
    w = _check_w(w)
    c = tuple(sorted(cluster))
    return w * problem.incompleteness(c) + (1.0 - w) * _pair_sum(problem, c)


def objective(problem: ClusteringProblem, partition, w: float) -> float:
    """The objective J(P) of §5.2 (module docstring) of a partition, proper or not.

    Raises :class:`InputError` for a bad partition or w outside [0, 1].
    """
    P = _check_partition(problem, partition)
    return float(sum(cluster_cost(problem, c, w) for c in P))


def _cliques(problem, nodes, must=None):
    """Yield (clique, pair-distance sum) for every non-empty clique of the compatibility graph
    restricted to ``nodes`` (in their order), each once; with ``must``, only cliques holding it
    (``must`` first). Successive cliques differ by one part, so the sum is kept incrementally."""
    C, d = problem.compatible, problem.d
    nodes = list(nodes)

    joint = problem.joint

    def grow(clique, s, cand):
        yield tuple(clique), s
        for idx, v in enumerate(cand):
            ds = sum(d[v, u] for u in clique)
            rest = [u for u in cand[idx + 1:] if C[v, u]]
            clique.append(v)
            if joint is None or len(clique) < 3 or joint(tuple(sorted(clique))):
                yield from grow(clique, s + ds, rest)       # a cluster that fails joint: nor its supersets
            clique.pop()

    if must is None:
        for idx, v in enumerate(nodes):
            yield from grow([v], 0.0, [u for u in nodes[idx + 1:] if C[v, u]])
    else:
        yield from grow([must], 0.0, [u for u in nodes if u != must and C[must, u]])


def proper_clusters(problem: ClusteringProblem, containing=None) -> list[tuple[int, ...]]:
    """Every proper cluster (clique of the compatibility graph), sorted; with ``containing`` (a
    0-based part index) only those that hold it. Exponential in the clique size: for inspection
    and small problems. Raises :class:`InputError` for a ``containing`` that is no part index."""
    if containing is not None and not (isinstance(containing, (int, np.integer))
                                       and 0 <= containing < problem.n):
        raise _err("containing", f"must be a part index 0 … {problem.n - 1}, got {containing!r}")
    nodes = range(problem.n)
    it = _cliques(problem, nodes, must=containing)
    return sorted({tuple(sorted(c)) for c, _ in it}, key=lambda c: (len(c), c))


def maximal_proper_clusters(problem: ClusteringProblem, containing=None) -> list[tuple[int, ...]]:
    """The maximal proper clusters (maximal cliques; §5.1's "large and proper clusters"), sorted;
    with ``containing`` only those holding that 0-based part (:class:`InputError` if it is none)."""
    C = problem.compatible
    out = []
    for c in proper_clusters(problem, containing):
        cs = set(c)
        if not any(all(C[v, u] for u in c) and _cluster_proper(problem, c + (v,))
                   for v in range(problem.n) if v not in cs):
            out.append(c)
    return sorted(out)


def _order(problem, order):
    if order is None:
        return list(range(problem.n))
    try:
        L = [int(i) for i in order]
    except (TypeError, ValueError):
        raise _err("order", "must be a sequence of 0-based part indices") from None
    if sorted(L) != list(range(problem.n)):
        raise _err("order", f"must be a permutation of the {problem.n} part indices 0 … {problem.n - 1}")
    return L


def _sorted_by_distance(distance, p1, cands, descending):
    """cands sorted by ``distance(p1, p)`` (nearest first, or farthest first); distances equal within
    TIE_RTOL keep the input-list order (stable), so round-off cannot flip the order."""
    d = {p: float(distance(p1, p)) for p in cands}
    ranked = sorted(cands, key=lambda p: -d[p] if descending else d[p])
    pos = {p: k for k, p in enumerate(cands)}
    out, i = [], 0
    while i < len(ranked):
        j = i + 1
        ref = d[ranked[i]]
        while j < len(ranked) and abs(d[ranked[j]] - ref) <= TIE_RTOL * max(1.0, abs(ref)):
            j += 1
        out.extend(sorted(ranked[i:j], key=pos.__getitem__))
        i = j
    return out


def greedy_search(order: list, pair: Callable, distance: Callable, merge_compatible: Callable | None = None,
                  sort: str = "increasing") -> tuple:
    """Algorithm 2 (:func:`greedy`) on callables, so that a caller can decide pairs on demand:
    ``order`` the 0-based parts in L1's order; ``pair(i, j)`` their compatibility (asked only for the
    pairs the algorithm needs); ``distance(i, j)``; ``merge_compatible(cluster, p2)`` the compare
    against the merged model (``cluster`` a sorted tuple; None: pairwise compatibility alone).
    Returns the canonical partition. Raises :class:`InputError` for a bad ``sort``."""
    if sort not in ("increasing", "decreasing"):
        raise _err("sort", f"must be 'increasing' or 'decreasing', got {sort!r}")
    L1 = list(order)
    clusters = []
    while L1:
        p1 = L1.pop(0)
        L2 = _sorted_by_distance(distance, p1, [p for p in L1 if pair(p1, p)], sort == "decreasing")
        cluster = [p1]
        taken = set()
        for p2 in L2:
            if all(pair(m, p2) for m in cluster) and (
                    merge_compatible is None or merge_compatible(tuple(sorted(cluster)), p2)):
                cluster.append(p2)
                taken.add(p2)
        L1 = [p for p in L1 if p not in taken]
        clusters.append(cluster)
    return canonical(clusters)


def greedy(problem: ClusteringProblem, *, order=None, sort="increasing") -> tuple:
    """Algorithm 2 of §5.3: clustering by sorting, a greedy search for the nearest compatible part.

    L1 = the parts in ``order`` (default 0 … n−1). While L1 is not empty: p1 = the first of L1,
    removed; L2 = the parts of L1 compatible with p1, sorted by distance to p1 (``sort``:
    ``"increasing"``, nearest first, the default and this module's reading; ``"decreasing"`` as the
    OCR prints; ties keep the L1 order); the cluster C and the model M start as {p1}; each p2 of L2
    in turn joins C (and leaves L1) when ``compare(M, p2)`` is compatible: p2 compatible with every
    member of C and, when the problem has ``merge_compatible``, ``merge_compatible(C, p2)`` true.
    The printed listing never resets C nor adds p1 to it; both are read as intended.
    The objective is not used (the seed: completeness not evaluated). O(n²) pair tests.
    Returns the canonical partition (always proper). Raises :class:`InputError` for a bad
    ``order`` or ``sort``.
    """
    C, D = problem.compatible, problem.distance
    return greedy_search(_order(problem, order), lambda i, j: bool(C[i, j]), lambda i, j: D[i, j],
                         problem.merge_compatible, sort)


def comprehensive(problem: ClusteringProblem, w: float, *, order=None, max_row: int = 16,
                  compactness: str = "sum", score: str = "printed") -> tuple:
    """Algorithm 3 of §5.4: for each row of the clustering table, the best subset.

    L1 = the parts in ``order`` (default 0 … n−1). While L1 is not empty: p1 = the first of L1;
    L2 = p1 and the parts of L1 compatible with p1 (p1's row); every subset of L2 that holds p1
    and is proper is scored by ``q = w · incompleteness(c) + (1 − w) · compactness(c)``, where
    compactness is the cluster's sum of pair distances d/L (``"sum"``, the objective's term; the
    default) or their mean (``"mean"``, §5.4's wording; 0 for a singleton); the subset with the
    least q becomes a cluster and leaves L1 (ties within TIE_RTOL: the larger cluster, then the
    first enumerated). Subsets without p1 are not scored: the listing removes p1 from L1 before the
    choice, so a choice without it would lose p1. The proper subsets are enumerated as cliques,
    each from the previous one by one part (the incremental order §5.4 suggests), so the cost is
    the number of proper subsets, at most 2^(row − 1).
    ``score="marginal"`` (not the seed's) scores ``q(c) − Σ_{p ∈ c, p ≠ p1} w · incompleteness({p})``
    instead: the change of the objective against leaving the other parts single, which the printed
    q ignores (it never credits a cluster for the singleton terms it saves, so for w < 1 it keeps
    parts apart that the optimum joins).
    Returns the canonical partition (always proper). Raises :class:`InputError` when a row holds
    more than ``max_row`` parts besides p1 (``max_row`` ≤ :data:`MAX_ROW_LIMIT`), or for bad w,
    order or compactness.
    """
    w = _check_w(w)
    if compactness not in ("sum", "mean"):
        raise _err("compactness", f"must be 'sum' or 'mean', got {compactness!r}")
    if score not in ("printed", "marginal"):
        raise _err("score", f"must be 'printed' or 'marginal', got {score!r}")
    if isinstance(max_row, bool) or not isinstance(max_row, int) or not 0 <= max_row <= MAX_ROW_LIMIT:
        raise _err("max_row", f"must be an integer in [0, {MAX_ROW_LIMIT}], got {max_row!r}")
    C = problem.compatible
    L1 = _order(problem, order)
    clusters = []
    while L1:
        p1 = L1[0]
        row = [p for p in L1[1:] if C[p1, p]]
        if len(row) > max_row:
            raise _err("comprehensive", f"part {problem.labels[p1]}'s row holds {len(row)} compatible "
                       f"parts, more than max_row = {max_row} (2^{len(row)} subsets); raise max_row "
                       f"(≤ {MAX_ROW_LIMIT}) or use greedy or exact")
        best, best_q = None, np.inf
        for c, s in _cliques(problem, [p1] + row, must=p1):
            comp = s if compactness == "sum" or len(c) < 2 else s / (len(c) * (len(c) - 1) / 2)
            q = w * problem.incompleteness(c) + (1.0 - w) * comp
            if score == "marginal":
                q -= w * sum(problem.incompleteness((p,)) for p in c[1:])
            tol = TIE_RTOL * max(1.0, abs(best_q)) if np.isfinite(best_q) else 0.0
            if q < best_q - tol or (abs(q - best_q) <= tol and len(c) > len(best)):
                best, best_q = c, q
        taken = set(best)
        L1 = [p for p in L1 if p not in taken]
        clusters.append(best)
    return canonical(clusters)


def _components(problem):
    C = problem.compatible
    seen, comps = set(), []
    for s in range(problem.n):
        if s in seen:
            continue
        stack, comp = [s], []
        seen.add(s)
        while stack:
            v = stack.pop()
            comp.append(v)
            for u in np.flatnonzero(C[v]):
                u = int(u)
                if u not in seen:
                    seen.add(u)
                    stack.append(u)
        comps.append(sorted(comp))
    return comps


def _solve_ilp(comp, cands, cost):
    from scipy.optimize import LinearConstraint, milp
    from scipy.sparse import csc_matrix

    pos = {p: k for k, p in enumerate(comp)}
    rows, cols = [], []
    for j, c in enumerate(cands):
        for p in c:
            rows.append(pos[p])
            cols.append(j)
    A = csc_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(comp), len(cands)))
    res = milp(cost, constraints=LinearConstraint(A, 1.0, 1.0), integrality=np.ones(len(cands)),
               bounds=(0.0, 1.0), options={"mip_rel_gap": 0.0})
    if res.status != 0 or res.x is None:
        raise ProblemError(f"exact clustering: the integer program failed: {res.message}")
    return [cands[j] for j in np.flatnonzero(res.x > 0.5)]


_EXPAND: dict = {}


def _expansion(m):
    """(2^m, m) 0/1 matrix of all m-bit patterns (row r = the bits of r), cached."""
    E = _EXPAND.get(m)
    if E is None:
        r = np.arange(1 << m, dtype=np.int64)
        E = ((r[:, None] >> np.arange(m, dtype=np.int64)) & 1).astype(np.int64)
        _EXPAND[m] = E
    return E


def _solve_dp(comp, cands, cost):
    """Set partitioning by dynamic programming over the subsets of the component:
    f(S) = min over proper T ⊆ S holding S's lowest part of cost(T) + f(S − T); O(3^k)."""
    k = len(comp)
    pos = {p: i for i, p in enumerate(comp)}
    c = np.full(1 << k, np.inf)
    which = {}
    for j, t in enumerate(cands):
        m = 0
        for p in t:
            m |= 1 << pos[p]
        c[m] = cost[j]
        which[m] = t
    f = np.full(1 << k, np.inf)
    f[0] = 0.0
    choice = np.zeros(1 << k, dtype=np.int64)
    bitval = 1 << np.arange(k, dtype=np.int64)
    for S in range(1, 1 << k):
        low = S & -S
        rest = S ^ low
        bits = [i for i in range(k) if rest >> i & 1]
        T = _expansion(len(bits)) @ bitval[bits] | low if bits else np.array([low], dtype=np.int64)
        v = c[T] + f[S ^ T]
        j = int(np.argmin(v))
        f[S] = v[j]
        choice[S] = T[j]
    out, S = [], (1 << k) - 1
    while S:
        T = int(choice[S])
        out.append(which[T])
        S ^= T
    return out


def exact(problem: ClusteringProblem, w: float, *, method: str = "auto",
          max_candidates: int = 200_000, dp_max: int = 16) -> tuple:
    """The optimum of the objective over proper partitions.

    The objective separates over the connected components of the compatibility graph (a proper
    cluster never spans two). For each component with more than one part, every proper cluster
    (clique) is a candidate with its cost ``w · incompleteness + (1 − w) · Σ_pairs d/L``, and the
    set-partitioning problem (each part in exactly one chosen candidate) is solved
    ``method="ilp"``: as a binary integer program by ``scipy.optimize.milp`` (HiGHS, relative
    gap 0); ``"dp"``: by dynamic programming over the component's subsets (O(3^k), components of
    at most ``dp_max`` parts); ``"auto"`` (default): DP for a component of ≤ ``dp_max`` parts with
    more than 2000 candidates (dense compatibility, where HiGHS is slow), the ILP otherwise.
    The limit is the number of proper clusters, not n: sparse compatibility solves with hundreds
    of parts; a fully compatible component has 2^k − 1 candidates (docs/vss.md gives
    the times). Returns the canonical optimal partition (among equal optima, the solver's pick).
    Raises :class:`InputError` when the candidates exceed ``max_candidates`` (raise it or use a
    heuristic) or for a bad method, :class:`ProblemError` if the solver fails.
    """
    w = _check_w(w)
    if method not in ("auto", "ilp", "dp"):
        raise _err("method", f"must be 'auto', 'ilp' or 'dp', got {method!r}")
    if isinstance(dp_max, bool) or not isinstance(dp_max, int) or not 1 <= dp_max <= 20:
        raise _err("dp_max", f"must be an integer in [1, 20], got {dp_max!r}")
    comps = _components(problem)
    total = 0
    per_comp = []
    for comp in comps:
        if len(comp) == 1:
            per_comp.append(None)
            continue
        if method == "dp" and len(comp) > dp_max:
            raise _err("exact", f"a component of {len(comp)} parts is too large for method 'dp' "
                       f"(dp_max = {dp_max}); use method 'ilp'")
        cands = []
        for c, s in _cliques(problem, comp):
            cands.append((c, s))
            total += 1
            if total > max_candidates:
                raise _err("exact", f"more than max_candidates = {max_candidates} proper clusters "
                           f"(a component of {len(comp)} parts); raise max_candidates or use "
                           "greedy or comprehensive")
        per_comp.append(cands)
    clusters = []
    for comp, cands in zip(comps, per_comp):
        if cands is None:
            clusters.append(tuple(comp))
            continue
        cost = np.array([w * problem.incompleteness(c) + (1.0 - w) * s for c, s in cands])
        sets = [c for c, _ in cands]
        use_dp = method == "dp" or (method == "auto" and len(comp) <= dp_max and len(cands) > 2000)
        chosen = _solve_dp(comp, sets, cost) if use_dp else _solve_ilp(comp, sets, cost)
        clusters.extend(tuple(sorted(c)) for c in chosen)
    P = canonical(clusters)
    if sorted(i for c in P for i in c) != list(range(problem.n)):
        raise ProblemError("exact clustering: the solver returned no partition")
    return P


def exhaustive(problem: ClusteringProblem, w: float, *, max_n: int = 10) -> tuple:
    """The optimum by enumerating every set partition (restricted-growth strings), the reference.

    Evaluates the proper ones of the ``bell(n)`` partitions (Appendix C); the first in
    lexicographic order of the strings wins ties within TIE_RTOL. Returns the canonical optimal
    partition. Raises :class:`InputError` when n > ``max_n`` (default 10: 115 975 partitions;
    ``max_n`` at most 12: 4 213 597 partitions, about 20 s on a random scene).
    """
    w = _check_w(w)
    if isinstance(max_n, bool) or not isinstance(max_n, int) or not 0 <= max_n <= 12:
        raise _err("max_n", f"must be an integer in [0, 12], got {max_n!r}")
    n = problem.n
    if n > max_n:
        raise _err("exhaustive", f"{n} parts give bell({n}) = {bell(n)} partitions, more than "
                   f"max_n = {max_n} allows; use exact")
    costs: dict = {}
    best, best_v = None, np.inf
    for rgs in set_partitions(n):
        P = rgs_to_partition(rgs)
        v = 0.0
        for c in P:
            x = costs.get(c)
            if x is None:
                x = cluster_cost(problem, c, w) if _cluster_proper(problem, c) else np.inf
                costs[c] = x
            v += x
            if v == np.inf:
                break
        if v < best_v - TIE_RTOL * max(1.0, abs(best_v) if np.isfinite(best_v) else 1.0):
            best, best_v = P, v
    return best


def random_problem(n: int, seed: int, *, n_objects: int | None = None, n_eops: int = 8,
                   p_confuse: float = 0.3, spread: float = 60.0, size: float | None = None,
                   distance_scale="max") -> ClusteringProblem:
    """A random scene for tests and benchmarks (deterministic in ``seed``).

    ``n_objects`` true objects (default ≈ n/3) with centres uniform in a ``size`` mm square
    (default 100·√n mm, so the density of parts does not change with n); each
    part belongs to one, lies within ``spread`` mm of its centre and shows a random non-empty
    subset of the object's ``n_eops`` EOPs (about half of them); parts of one object are
    compatible; parts of different objects are compatible with probability ``p_confuse`` when
    their centres are within 2·spread (the decision procedure's false compatibilities).
    Incompleteness by coverage. ``labels`` give the true object, e.g. ``"4:b"``.
    Returns the :class:`ClusteringProblem`; its ``truth`` is in the labels.
    """
    rng = np.random.default_rng(seed)
    k = n_objects or max(1, round(n / 3))
    size = 100.0 * np.sqrt(n) if size is None else float(size)
    obj_c = rng.uniform(0, size, (k, 2))
    owner = rng.integers(0, k, n)
    X = obj_c[owner] + rng.uniform(-spread, spread, (n, 2))
    covers = []
    for _ in range(n):
        m = rng.random(n_eops) < 0.5
        if not m.any():
            m[rng.integers(n_eops)] = True
        covers.append(frozenset(np.flatnonzero(m).tolist()))
    C = owner[:, None] == owner[None, :]
    D = np.sqrt(((X[:, None] - X[None]) ** 2).sum(-1))
    conf = np.triu(rng.random((n, n)) < p_confuse, 1) & (D < 2 * spread)
    C = C | conf | conf.T
    labels = [f"{i + 1}:{chr(97 + owner[i] % 26)}" for i in range(n)]
    return make_problem(C, centres=X, incompleteness=coverage_incompleteness(covers, range(n_eops)),
                        labels=labels, distance_scale=distance_scale)


# --------------------------------------------------------------------------------------------------
# Fig. 35 and Fig. 36 rebuilt: a 2-D rectangle of variable dimensions seen in parts

_EDGES = ("bottom", "right", "top", "left")
#: the rectangle's EOPs: edges and vertices (vertex "bl" = bottom-left, etc.) and which edges meet
_VERTICES = {"bl": ("bottom", "left"), "br": ("bottom", "right"), "tr": ("top", "right"),
             "tl": ("top", "left")}


@dataclass(frozen=True)
class RectanglePart:
    """An object part of the 2-D rectangle model: labelled segments in world mm (x right, y up).

    ``segments``: tuples ``(edge, (x1, y1), (x2, y2))`` with edge one of ``bottom``, ``right``,
    ``top``, ``left`` (the association the decision procedure found). ``centre``: the mean of the
    part's distinct segment end points (its vertices).
    """

    name: str
    segments: tuple

    @property
    def centre(self) -> np.ndarray:
        """The mean of the part's distinct vertices (segment end points)."""
        pts = {tuple(round(float(v), 9) for v in p) for _, a, b in self.segments for p in (a, b)}
        return np.mean(np.array(sorted(pts)), axis=0)


@dataclass(frozen=True)
class RectangleModel:
    """An axis-parallel rectangle [x0, x1] × [y0, y1] with width x1 − x0 in ``width`` and height
    y1 − y0 in ``height`` (mm), the 2-D model of the rebuilt figures; ``tol`` (mm) is the decision's
    tolerance on positions.

    A set of parts is compatible when one rectangle holds them all: a ``bottom`` segment at height
    b from x = a1 to a2 means y0 = b, x0 ≤ a1, x1 ≥ a2 (a segment lies within its edge: a vertex
    cannot lie within an edge, §4.4); ``top`` the same with y1; ``left``/``right`` the same with
    x0/x1 and the y extent. The x and y constraints separate into two interval problems.
    Its EOPs are the 4 edges and 4 vertices: an edge is known when seen, a vertex when both its
    edges are known (their intersection), an edge complete when it and both its vertices are
    known; incompleteness = incomplete EOPs / 8.
    """

    width: tuple = (20.0, 100.0)
    height: tuple = (20.0, 100.0)
    tol: float = 0.5

    def _axis_ok(self, lo_line, hi_line, lo_extent, hi_extent, dims):
        t = self.tol
        # lo, hi: the rectangle's lower and upper side on this axis, as intervals
        lo = [-np.inf, np.inf]
        hi = [-np.inf, np.inf]
        for v in lo_line:
            lo = [max(lo[0], v - t), min(lo[1], v + t)]
        for v in hi_line:
            hi = [max(hi[0], v - t), min(hi[1], v + t)]
        for v in lo_extent:        # the side lies at or below every segment start
            lo[1] = min(lo[1], v + t)
        for v in hi_extent:        # ... and at or above every segment end
            hi[0] = max(hi[0], v - t)
        if lo[0] > lo[1] or hi[0] > hi[1]:
            return False
        dmin, dmax = hi[0] - lo[1], hi[1] - lo[0]
        return max(dmin, dims[0]) <= min(dmax, dims[1])

    def compatible(self, parts) -> bool:
        """True when one rectangle of the model's dimensions holds every segment of ``parts``."""
        xl, xh, xlo, xhi = [], [], [], []
        yl, yh, ylo, yhi = [], [], [], []
        for part in parts:
            for edge, a, b in part.segments:
                if edge in ("bottom", "top"):
                    (yl if edge == "bottom" else yh).append(0.5 * (a[1] + b[1]))
                    xlo.append(min(a[0], b[0]))
                    xhi.append(max(a[0], b[0]))
                else:
                    (xl if edge == "left" else xh).append(0.5 * (a[0] + b[0]))
                    ylo.append(min(a[1], b[1]))
                    yhi.append(max(a[1], b[1]))
        return (self._axis_ok(xl, xh, xlo, xhi, self.width)
                and self._axis_ok(yl, yh, ylo, yhi, self.height))

    @staticmethod
    def incompleteness(parts) -> float:
        """Incomplete EOPs / 8 of the rectangle the parts make (edges and deduced vertices)."""
        known = {e for p in parts for e, _, _ in p.segments}
        verts = {v for v, (e1, e2) in _VERTICES.items() if e1 in known and e2 in known}
        complete_edges = {e for e in known
                          if all(v in verts for v, es in _VERTICES.items() if e in es)}
        return 1.0 - (len(verts) + len(complete_edges)) / 8.0


def rectangle_problem(parts: Sequence[RectanglePart], model: RectangleModel | None = None,
                      distance_scale="max") -> ClusteringProblem:
    """The clustering problem of rectangle parts: pair compatibility from ``model.compatible``,
    Algorithm 2's compare(M, p2) as the joint test of the cluster and p2, incompleteness from the
    model, distances between the parts' centres; labels are the parts' names."""
    model = model or RectangleModel()
    parts = list(parts)
    n = len(parts)
    C = np.array([[model.compatible([parts[i], parts[j]]) for j in range(n)] for i in range(n)])
    return make_problem(
        C, centres=np.array([p.centre for p in parts]),
        incompleteness=lambda c: model.incompleteness([parts[i] for i in c]),
        merge_compatible=lambda c, p: model.compatible([parts[i] for i in c] + [parts[p]]),
        labels=[p.name for p in parts], distance_scale=distance_scale)


def _seg(edge, a, b):
    return (edge, (float(a[0]), float(a[1])), (float(b[0]), float(b[1])))


def _fig35_parts():
    S = _seg
    return [
        # rectangle A, x 0..90, y 20..100 (parts 1, 2, 5, 7 are its pieces)
        RectanglePart("1", (S("top", (0, 100), (30, 100)), S("left", (0, 100), (0, 70)))),
        RectanglePart("2", (S("bottom", (5, 20), (35, 20)),)),
        # a right edge at x = 40: fits 1 and 2 (a narrower rectangle), not A's right side
        RectanglePart("3", (S("right", (40, 95), (40, 60)),)),
        # rectangle B, x 130..190, y 40..100, right of A
        RectanglePart("4", (S("top", (135, 100), (175, 100)),)),
        RectanglePart("5", (S("right", (90, 90), (90, 50)),)),
        RectanglePart("6", (S("left", (130, 90), (130, 40)), S("bottom", (130, 40), (160, 40)))),
        RectanglePart("7", (S("bottom", (60, 20), (90, 20)), S("right", (90, 20), (90, 45)))),
        # rectangle C below, x 0..60, y -110..-40
        RectanglePart("8", (S("left", (0, -40), (0, -80)), S("top", (0, -40), (40, -40)))),
        RectanglePart("9", (S("bottom", (10, -110), (55, -110)), S("right", (60, -110), (60, -70)))),
        # a bottom edge at y = 0: fits 1 and 5 (a taller rectangle), not 2's or 7's bottom at 20
        RectanglePart("10", (S("bottom", (50, 0), (85, 0)),)),
    ]


def fig35_scene(distance_scale="max") -> ClusteringProblem:
    """Fig. 35 rebuilt: ten parts of rectangles (:class:`RectangleModel`, width and height
    20-100 mm) whose pair compatibility (Table 13, rebuilt by the model's decision) has exactly
    three maximal proper clusters holding part 1: {1,2,3}, {1,5,10}, {1,2,5,7} (§5.1).
    Returns the :class:`ClusteringProblem` (labels "1" … "10"; index i is part i + 1)."""
    return rectangle_problem(_fig35_parts(), distance_scale=distance_scale)


def fig36_scene(distance_scale="max") -> ClusteringProblem:
    """Fig. 36 rebuilt: three parts a, b, c of one rectangle model of variable width (20-100 mm)
    with a~b and b~c but not a~c (a's left side and c's right side are 110 mm apart), b nearer to
    a than to c. Greedy clustering depends on the order of the input list.
    Returns the :class:`ClusteringProblem` (labels "a", "b", "c")."""
    S = _seg
    parts = [RectanglePart("a", (S("left", (0, 20), (0, 60)),)),
             RectanglePart("b", (S("bottom", (30, 0), (60, 0)),)),
             RectanglePart("c", (S("right", (110, 10), (110, 50)),))]
    return rectangle_problem(parts, distance_scale=distance_scale)
