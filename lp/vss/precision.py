"""The precision of GR's facts to first order, and the kσ contradiction test (docs/vss.md,
"Thresholds that follow the data").

Every interpretation plane with a covariance (``cov``, the 4 × 4 covariance of ``(n, d)``, as
:class:`lp.vss.planes.InterpretationPlane` has) contributes independent standard-normal noise
components ``z`` (one per non-zero eigenvalue of its covariance, normally 2). A fact's *sensitivity*
``S`` is the 6 × len(z) matrix ``∂(p, d)/∂z`` (rows 0-2 its point, 3-5 its direction or normal; None
for an exact fact: a model set-parameter, or a plane without covariance). The sensitivity of a
derived fact is that of its rule's kernel (re-run on the input facts: :func:`replay`) chained with
its inputs' sensitivities; the kernel's Jacobian is analytic (:func:`kernel_jacobian`: the
derivatives of line ∩ line, line ∩ plane, plane ∩ plane, the normalised cross products, the plane
of two lines and the copies, with the normalisation of the inputs), as are those of the
discrepancies below; forward differences remain only for a discrepancy function without one (a
distance relation's). Sensitivities are computed when a test first needs them and memoised, and
so are the tests. Facts derived from the same planes are correlated, and the chain
keeps that: two derivations of one vertex from overlapping planes are compared with the covariance
of their *difference*.

:class:`Precision.exceeds` is the contradiction test: a discrepancy ``δ = g(facts)`` (a vector:
vertex minus vertex, a direction's departure from the known one, the signed gap of two lines ...)
is a contradiction when its Mahalanobis length ``m = sqrt(δᵀ (J Jᵀ + f² I)⁻¹ δ)`` exceeds
``k`` (``J = ∂δ/∂z``, ``f`` the absolute floor in the units of δ). For honest data with Gaussian
pixel noise and a linear enough chain, m² is χ² with r = rank degrees of freedom, so the
false-alarm probability of one test is ``P(χ²_r > k²)``: for k = 5, 5.7e-7 (r = 1), 3.7e-6 (r = 2),
1.5e-5 (r = 3). Two screens decide without the full test: ``|δ| ≤ k f`` (then m ≤ k, and no
sensitivities are needed) and, for a vector δ, the bound ``m ≤ |δ| / sqrt(MINOR_AXIS_RATIO² ×
max_i (J Jᵀ)_ii + f²)`` (no eigen-decomposition when it is at most the test's limit).
"""
from __future__ import annotations

import math

import numpy as np

from lp.vss.facts import LINE, PLANE, POINT, VERTEX
from lp.vss.rules import Candidate, intersect_line_plane, intersect_lines, intersect_planes, plane_of_lines

__all__ = ["Precision", "replay", "kernel_jacobian", "discrepancy_jacobian", "false_alarm_probability", "direction_gap", "point_line_gap", "point_gap",
           "point_plane_gap", "line_line_gap", "cos_between", "sine_between", "distance_between"]


#: the least ratio of a minor to the major axis of a discrepancy's first-order standard ellipsoid:
#: the second-order terms of a large error along the major axis leak into the minor ones (a
#: direction's departure of θ along one axis moves it by θ²/2 along another), so the first-order
#: covariance is not trusted to be thinner than this
MINOR_AXIS_RATIO = 0.2


_MISSING = object()
_ZERO = (0.0, 0.0, 0.0)


def false_alarm_probability(k: float, rank: int) -> float:
    """P(χ²_rank > k²): the probability that one kσ test (Mahalanobis length above k) fires on
    honest Gaussian data, for rank 1, 2 or 3."""
    x = k * k
    if rank == 1:
        return math.erfc(k / math.sqrt(2.0))
    if rank == 2:
        return math.exp(-x / 2.0)
    if rank == 3:
        return math.erfc(k / math.sqrt(2.0)) + math.sqrt(2.0 * x / math.pi) * math.exp(-x / 2.0)
    raise ValueError("rank must be 1, 2 or 3")


def _unit(v):
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def replay(rule: str, kind: str, inputs: list, p_ref=None, d_ref=None, sin_min: float = 0.0):
    """Re-run the kernel of ``rule`` that concluded a fact of ``kind`` on ``inputs`` (a list of
    ``(kind, p, d)`` of its input facts, in the order of the fact's source) and return its
    ``(p, d)`` (tuples or None). ``p_ref`` and ``d_ref``, the stored fact's values, pick the
    sign of a sign-free direction and (R9) which line's point is the face's point."""
    p = d = None
    if rule == "R1":
        (_, p1, d1), (_, p2, d2) = inputs
        p = intersect_lines(p1, _unit(d1), p2, _unit(d2))[0]
    elif rule == "R2":
        (_, pl, dl), = [x for x in inputs if x[0] != PLANE]
        (_, c, n), = [x for x in inputs if x[0] == PLANE]
        p = intersect_line_plane(pl, _unit(dl), _unit(n), c)
    elif rule == "R3":
        (_, c1, n1), (_, c2, n2) = inputs
        p, d = intersect_planes(_unit(n1), c1, _unit(n2), c2)
    elif rule == "R4":
        (_, _, d1), (_, _, d2) = inputs
        d = _unit(_cross(d1, d2))
    elif rule == "R5":
        (_, _, n), = [x for x in inputs if x[0] == PLANE]
        (_, _, da), = [x for x in inputs if x[0] != PLANE]
        d = _unit(_cross(da, n))
    elif rule in ("R6", "R8"):
        (_, pi, di), = inputs
        d = _unit(di)
        if kind == LINE:
            p = pi
    elif rule == "R7":
        (_, p, _), = [x for x in inputs if x[0] == POINT]
        (_, _, d), = [x for x in inputs if x[0] != POINT]
        d = _unit(d)
    elif rule == "R9":
        a, b = inputs
        if p_ref is not None and b[1] == tuple(p_ref) and a[1] != tuple(p_ref):
            a, b = b, a
        n, p, _ = plane_of_lines(a[1], _unit(a[2]), b[1], _unit(b[2]), sin_min, 0.0)
        d = n
    elif rule == "insert":
        (_, p, _), = inputs
    elif rule == "face-edge":
        (_, p, d), = inputs
        d = _unit(d)
    else:
        raise ValueError(f"no kernel to replay for rule {rule!r}")
    if d is not None and d_ref is not None and d[0] * d_ref[0] + d[1] * d_ref[1] + d[2] * d_ref[2] < 0:
        d = (-d[0], -d[1], -d[2])
    return p, d


def _first(t):
    return t[0]


def _quad_inv3(x, a, b, c, d, e, f):
    """xᵀ M⁻¹ x for the symmetric M = [[a, d, e], [d, b, f], [e, f, c]] (positive definite), by
    its adjugate."""
    A00, A11, A22 = b * c - f * f, a * c - e * e, a * b - d * d
    A01, A02, A12 = e * f - d * c, d * f - e * b, d * e - a * f
    det = a * A00 + d * A01 + e * A02
    x0, x1, x2 = x
    q = (A00 * x0 * x0 + A11 * x1 * x1 + A22 * x2 * x2
         + 2.0 * (A01 * x0 * x1 + A02 * x0 * x2 + A12 * x1 * x2))
    return q / det


def _eigvec3(a, b, c, d, e, f, w):
    """A unit eigenvector of the symmetric [[a, d, e], [d, b, f], [e, f, c]] for its simple
    eigenvalue ``w`` (the largest cross product of two rows of M − w I), or None."""
    r0, r1, r2 = (a - w, d, e), (d, b - w, f), (e, f, c - w)
    best, bn = None, 0.0
    for u, v in ((r0, r1), (r0, r2), (r1, r2)):
        x = _cross(u, v)
        n = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
        if n > bn:
            best, bn = x, n
    if best is None or not bn > 0.0:
        return None
    n = math.sqrt(bn)
    return (best[0] / n, best[1] / n, best[2] / n)


def _guarded_mahalanobis3(delta, a, b, c, d, e, f, f2):
    """``sqrt(δᵀ (C' + f2 I)⁻¹ δ)`` for the symmetric 3 × 3 ``C = [[a, d, e], [d, b, f], [e, f, c]]``
    with its eigenvalues raised to at least MINOR_AXIS_RATIO² × the largest (and 0), in plain floats:
    closed-form eigenvalues (the trigonometric solution of the characteristic cubic), the raised
    eigenvalues' eigenvectors from cross products of rows, the quadratic form by the adjugate of
    a matrix whose eigenvalues are at least the guard; a diagonal C directly. None when the closed
    form does not apply (a zero floor, an eigenvector it cannot separate): then numpy's ``eigh``."""
    if f2 <= 0.0:
        return None
    p1 = d * d + e * e + f * f
    if p1 == 0.0:
        # diagonal: the eigenvalues are a, b, c on the axes (summed in ascending order, as after eigh)
        lo = MINOR_AXIS_RATIO ** 2 * max(a, b, c, 0.0)
        m2 = 0.0
        for wi, x in sorted(((a, delta[0]), (b, delta[1]), (c, delta[2])), key=_first):
            m2 += x * x / (max(wi, 0.0, lo) + f2)
        return math.sqrt(max(m2, 0.0))
    q = (a + b + c) / 3.0
    aq, bq, cq = a - q, b - q, c - q
    p = math.sqrt((aq * aq + bq * bq + cq * cq + 2.0 * p1) / 6.0)
    if not p > 0.0:
        return None
    r = (aq * (bq * cq - f * f) - d * (d * cq - f * e) + e * (d * f - bq * e)) / (2.0 * p * p * p)
    r = -1.0 if r < -1.0 else (1.0 if r > 1.0 else r)
    phi = math.acos(r) / 3.0
    w1 = q + 2.0 * p * math.cos(phi)
    w3 = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    w2 = 3.0 * q - w1 - w3
    if w1 <= 0.0:
        return math.sqrt(sum(x * x for x in delta) / f2)      # every eigenvalue raised to 0
    lo = MINOR_AXIS_RATIO ** 2 * w1
    if w3 >= lo:                                         # nothing raised: C + f² I itself
        m2 = _quad_inv3(delta, a + f2, b + f2, c + f2, d, e, f)
    elif w2 >= lo:                                       # the minor axis raised: C + (lo − w3) u3 u3ᵀ
        u = _eigvec3(a, b, c, d, e, f, w3)
        if u is None:
            return None
        t = lo - w3
        m2 = _quad_inv3(delta, a + f2 + t * u[0] * u[0], b + f2 + t * u[1] * u[1], c + f2 + t * u[2] * u[2],
                        d + t * u[0] * u[1], e + t * u[0] * u[2], f + t * u[1] * u[2])
    else:                                                # both minor axes raised: lo I + (w1 − lo) u1 u1ᵀ
        u = _eigvec3(a, b, c, d, e, f, w1)
        if u is None:
            return None
        x = u[0] * delta[0] + u[1] * delta[1] + u[2] * delta[2]
        nn = delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]
        m2 = (nn - x * x) / (lo + f2) + x * x / (w1 + f2)
    return math.sqrt(max(m2, 0.0))


class Precision:
    """The sensitivities of the facts of one GR run and the kσ test (module docstring).

    ``base``: the run's :class:`lp.vss.facts.FactBase`; ``covariances``: per image plane (in input
    order, the ``ref`` of its :class:`lp.vss.facts.Source`) its 4 × 4 covariance of ``(n, d)`` or
    None; ``k``: the test's k; ``floor_mm`` and ``floor_rad``: the absolute floors of lengths and
    angles; ``sin_min``: GR's parallelism threshold (R9's parallel case)."""

    def __init__(self, base, covariances, k: float, floor_mm: float, floor_rad: float, sin_min: float = 0.0,
                 k_parallel: float = 3.0):
        self.base, self.k, self.floor_mm, self.floor_rad, self.sin_min = base, float(k), floor_mm, floor_rad, sin_min
        self.k_parallel = float(k_parallel)
        self._covariances = covariances
        self._S: dict = {}
        self._C: dict = {}
        self._T: dict = {}           # the tests done: facts and candidates do not change, nor do their tests
        self._nz: dict = {}
        self._pz: set = set()        # ids of the facts whose S has zero p rows (planes through their point)
        self._keep: list = []

    def __getattr__(self, name):
        # the planes' noise blocks are computed when a sensitivity first needs them: a run whose tests
        # the floor screens decide (noise-free data) never does
        if name in ("n_z", "_blocks"):
            self._setup()
            return self.__dict__[name]
        raise AttributeError(name)

    def _setup(self):
        """``n_z`` and ``_blocks`` (per plane: its first column and its noise block L, or None)."""
        covariances = self._covariances
        blocks, n = [], 0
        given = [np.asarray(cov, float).reshape(4, 4) for cov in covariances if cov is not None]
        if given:
            c = np.array(given)
            W, U = np.linalg.eigh(0.5 * (c + c.transpose(0, 2, 1)))     # all planes at once
            wmax = W.max(axis=1)
            keep = (W > 1e-12 * np.maximum(wmax, 0.0)[:, None]) & (wmax > 0)[:, None]
            Lall = U * np.sqrt(np.where(keep, W, 0.0))[:, None, :]
            first = (4 - keep.sum(axis=1)).tolist()
            ordered = (keep == (np.arange(4)[None, :] >= np.array(first)[:, None])).all(axis=1).tolist()
            keep = keep.tolist()
        i = 0
        for cov in covariances:
            if cov is None:
                blocks.append(None)
                continue
            # eigh's ascending order: the kept eigenvalues are normally the last ones (a view)
            L = Lall[i, :, first[i]:] if ordered[i] else Lall[i][:, keep[i]]
            i += 1
            blocks.append((n, L))
            n += L.shape[1]
        self.n_z = n
        self._blocks = blocks

    # --- sensitivities ----------------------------------------------------------------------------

    def _image(self, fact):
        blk = self._blocks[fact.source.ref]
        if blk is None or blk[1].shape[1] == 0:
            return None
        col, L = blk
        k = L.shape[1]
        S = np.zeros((6, self.n_z))
        nrm, pt = fact.d, fact.p
        dn0, dn1, dn2, doff = L.tolist()
        S[3:, col:col + k] = L[:3]
        # keeps n·p = d: δp = n (δd − δn·p), in floats
        p0, p1, p2 = pt
        t = [doff[j] - (p0 * dn0[j] + p1 * dn1[j] + p2 * dn2[j]) for j in range(k)]
        n0, n1, n2 = nrm
        dp = ([n0 * tj for tj in t], [n1 * tj for tj in t], [n2 * tj for tj in t])
        big = max(map(abs, dp[0] + dp[1] + dp[2]))
        scale = max(map(abs, dn0 + dn1 + dn2))
        if big > 1e-9 * max(1.0, abs(p0), abs(p1), abs(p2)) * max(scale, 1e-300):
            S[:3, col:col + k] = dp
        else:
            self._pz.add(fact.id)            # its p rows are zero
        return S

    def sensitivity(self, fact):
        """``∂(p, d)/∂z`` of a fact (6 × n_z), or None when it is exact; memoised per fact id."""
        S = self._S.get(fact.id, _MISSING)
        if S is not _MISSING:
            return S
        src = fact.source
        if src.kind == "image":
            S = self._image(fact)
        elif src.kind == "rule":
            S = self._derived(src.rule, fact.kind, fact.element, src.inputs, fact.p, fact.d)
        else:
            S = None
        self._S[fact.id] = S
        return S

    def candidate_sensitivity(self, c):
        """The sensitivity of a :class:`lp.vss.rules.Candidate` (not yet a fact)."""
        return self._derived(c.rule, c.kind, c.element, c.inputs, c.p, c.d)

    def _derived(self, rule, kind, element, inputs, p_ref, d_ref):
        # the kernels do not depend on the element: the facts one rule gives several elements from
        # the same inputs (insert: a vertex's edges; face-edge: a face's edges) share one S
        key = (rule, kind, inputs, p_ref, d_ref)
        S = self._C.get(key, _MISSING)
        if S is not _MISSING:
            return S
        facts = self.base.facts
        if len(inputs) == 1:
            f = facts[inputs[0]]
            S_in = self.sensitivity(f)
            if S_in is None:
                self._C[key] = None
                return None
            if rule == "insert" and f.kind == VERTEX:
                # a vertex's S has zero d rows (R1, R2 give p rows only): insert's S is the same
                self._C[key] = S_in
                return S_in
            items = [(f, S_in)]
        elif len(inputs) == 2:
            fa, fb = facts[inputs[0]], facts[inputs[1]]
            Sa, Sb = self.sensitivity(fa), self.sensitivity(fb)
            if Sa is None and Sb is None:
                self._C[key] = None
                return None
            items = [(fa, Sa), (fb, Sb)]
        else:
            items = [(f, self.sensitivity(f)) for f in [facts[i] for i in inputs]]
            if all(S is None for _, S in items):
                self._C[key] = None
                return None
        sin_min = self.sin_min
        if rule == "R9":             # which line's point, and which branch: decided once, on the nominal values
            f0, f1 = items[0][0], items[1][0]
            if p_ref is not None and f1.p == tuple(p_ref) and f0.p != tuple(p_ref):
                items.reverse()
            u = _cross(_unit(f0.d), _unit(f1.d))
            un = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
            crossed = d_ref is not None and un > 1e-12 and abs(u[0] * d_ref[0] + u[1] * d_ref[1] + u[2] * d_ref[2]) / un > 1 - 1e-9
            sin_min = 0.0 if crossed else 2.0
        vals = [(f.kind, f.p, f.d) for f, _ in items]
        S = self._copy_kernel(rule, kind, vals, items, d_ref, sin_min)
        if S is None:
            G = kernel_jacobian(rule, kind, vals, d_ref, sin_min)
            if G is not None:
                S = self._chain(G, items, 6)
            else:
                def fn(vals):
                    p, d = replay(rule, kind, vals, None, d_ref, sin_min)
                    return (p if p is not None else _ZERO) + (d if d is not None else _ZERO)

                S = self._jacobian(fn, items)[0]
        self._C[key] = S
        return S

    def _copy_kernel(self, rule, kind, vals, items, d_ref, sin_min=0.0):
        """The chained sensitivity of the kernels that copy a point and/or normalise a direction
        (insert, R6, R8, R7, face-edge), block by block (what ``kernel_jacobian`` and ``_chain``
        give, without the 6 × 6 products); None for the other rules."""
        if rule == "insert":
            S_in = items[0][1]
            S = np.zeros((6, self.n_z))
            if S_in is not None:
                S[:3] = S_in[:3]
            return S
        if rule in ("R6", "R8", "face-edge"):
            S_in = items[0][1]
            S = np.zeros((6, self.n_z))
            if S_in is not None:
                if kind == LINE or rule == "face-edge":
                    S[:3] = S_in[:3]
                u, M = _nrm_jac(vals[0][2])
                if _sgn(u, d_ref) < 0:
                    M = -M
                S[3:] = M.dot(S_in[3:])
            return S
        if rule == "R7":
            S = np.zeros((6, self.n_z))
            for (k, _, d), (_, S_in) in zip(vals, items):
                if S_in is None:
                    continue
                if k == POINT:
                    S[:3] += S_in[:3]
                else:
                    u, M = _nrm_jac(d)
                    if _sgn(u, d_ref) < 0:
                        M = -M
                    S[3:] += M.dot(S_in[3:])
            return S
        if rule == "R9" and kind != LINE:
            (_, p1, d1), (_, p2, d2) = vals
            n1 = math.sqrt(d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2])
            n2 = math.sqrt(d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2])
            e1 = (d1[0] / n1, d1[1] / n1, d1[2] / n1)
            e2 = (d2[0] / n2, d2[1] / n2, d2[2] / n2)
            c = _cross(e1, e2)
            sc = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
            crossed = sc > sin_min and sc > 1e-12
            other = e2 if crossed else (p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2])
            c = _cross(e1, other)
            nc = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
            u = (c[0] / nc, c[1] / nc, c[2] / nc)
            sg = _sgn(u, d_ref)
            A = _times_unit_jac([[-sg * x for x in row] for row in _m_skew(u, nc, other)], e1, n1)
            B = [[sg * x for x in row] for row in _m_skew(u, nc, e1)]
            (_, S1), (_, S2) = items
            S = np.zeros((6, self.n_z))
            if S1 is not None:
                S[:3] = S1[:3]
            if crossed:
                a = np.array(A).dot(S1[3:]) if S1 is not None else None
                b = np.array(_times_unit_jac(B, e2, n2)).dot(S2[3:]) if S2 is not None else None
            else:
                a = np.array([[-x for x in B[i]] + list(A[i]) for i in range(3)]).dot(S1) if S1 is not None else None
                b = np.array(B).dot(S2[:3]) if S2 is not None else None
            if a is not None:
                S[3:] = a if b is None else a + b
            elif b is not None:
                S[3:] = b
            return S
        if rule == "R3":
            (f1, S1), (f2, S2) = items
            pz = self._pz
            if (S1 is None or f1.id in pz) and (S2 is None or f2.id in pz):
                # planes through their points (image planes): the p columns meet zero rows
                R1, R2 = _r3_rows(vals, d_ref, False)
                if S1 is None:
                    return np.array(R2).dot(S2[3:])
                if S2 is None:
                    return np.array(R1).dot(S1[3:])
                return np.array(R1).dot(S1[3:]) + np.array(R2).dot(S2[3:])
            R1, R2 = _r3_rows(vals, d_ref)
            if S1 is None:
                return np.array(R2).dot(S2)
            if S2 is None:
                return np.array(R1).dot(S1)
            return np.array(R1).dot(S1) + np.array(R2).dot(S2)
        if rule == "R1" or rule == "R2":
            (_, S1), (_, S2) = items
            R1, R2 = _r1_rows(vals) if rule == "R1" else _r2_rows(vals)
            S = np.zeros((6, self.n_z))
            if S1 is None:
                S[:3] = np.array(R2).dot(S2)
            elif S2 is None:
                S[:3] = np.array(R1).dot(S1)
            else:
                S[:3] = np.array(R1).dot(S1) + np.array(R2).dot(S2)
            return S
        if rule == "R4" or rule == "R5":
            if rule == "R5":
                ia = 0 if vals[0][0] != PLANE else 1
                order = (ia, 1 - ia)
            else:
                order = (0, 1)
            a, b = vals[order[0]][2], vals[order[1]][2]
            c = _cross(a, b)
            n = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
            u = (c[0] / n, c[1] / n, c[2] / n)
            sg = _sgn(u, d_ref)       # _unit_cross_jac's blocks −[M_b] and [M_a], times the sign, from floats
            A = np.array([[-sg * x for x in row] for row in _m_skew(u, n, b)])
            B = np.array([[sg * x for x in row] for row in _m_skew(u, n, a)])
            Sa, Sb = items[order[0]][1], items[order[1]][1]
            S = np.zeros((6, self.n_z))
            if Sa is None:
                S[3:] = B.dot(Sb[3:])
            elif Sb is None:
                S[3:] = A.dot(Sa[3:])
            else:
                S[3:] = A.dot(Sa[3:]) + B.dot(Sb[3:])
            return S
        return None

    def _jacobian(self, fn, items):
        """``∂fn/∂z`` (len(fn) × n_z) of a function of the ``(kind, p, d)`` of ``items``
        [(fact-like, S)], by forward differences in the input coordinates that carry noise."""
        vals = [(f.kind, f.p, f.d) for f, _ in items]
        y0 = fn(vals)
        cols, rows = [], []
        for i, (f, S) in enumerate(items):
            if S is None:
                continue
            nz = self._nz.get(id(S))
            if nz is None:
                nz = tuple(r for r in range(6) if S[r].any())
                self._nz[id(S)] = nz
                self._keep.append(S)
            kind, p, d = vals[i]
            for r in nz:
                if r < 3:
                    h = 1e-7 * max(1.0, abs(p[r]))
                    v = list(p)
                    v[r] += h
                    vals[i] = (kind, tuple(v), d)
                else:
                    h = 1e-7
                    v = list(d)
                    v[r - 3] += h
                    vals[i] = (kind, p, tuple(v))
                y1 = fn(vals)
                cols.append([(a - b) / h for a, b in zip(y1, y0)])
                rows.append(S[r])
            vals[i] = (kind, p, d)
        if not cols:
            return np.zeros((len(y0), self.n_z)), y0
        return np.array(cols).T @ np.array(rows), y0

    def _chain(self, G, items, rows):
        """``Σ G_i S_i`` (rows × n_z) over the inputs that carry noise."""
        J = None
        for Gi, (_, S) in zip(G, items):
            if S is None or Gi is None:
                continue
            J = Gi.dot(S) if J is None else J + Gi.dot(S)
        return np.zeros((rows, self.n_z)) if J is None else J

    def mahalanobis(self, g, items, floor: float, limit: float | None = None, delta=None, vals=None):
        """``(δ, m)``: the discrepancy ``δ = g(values)`` (a tuple; ``values`` the ``(kind, p, d)``
        of ``items``, a list of ``(fact-like, S)``) and its Mahalanobis length with the
        first-order covariance ``J Jᵀ`` (minor axes at least :data:`MINOR_AXIS_RATIO` of the
        major one) plus ``floor² I``. With ``limit``, a vector δ whose m is certainly at most
        ``limit`` (every guarded eigenvalue is at least MINOR_AXIS_RATIO² × the largest diagonal
        element of ``J Jᵀ``, so ``m ≤ |δ| / sqrt(that + floor²)``) returns that bound (≤ limit)
        instead of m, without the eigen-decomposition. ``delta`` and ``vals`` (the values): when the
        caller has them."""
        if vals is None:
            vals = [(f.kind, f.p, f.d) for f, _ in items]
        if delta is None:
            delta = g(vals)
        nrm = _length(delta)
        if nrm <= self.k * floor:                       # within the floor: cannot exceed k
            return delta, nrm / floor
        if g is point_gap:                               # ∂δ = [I 0] ∂a − [I 0] ∂b
            (_, Sa), (_, Sb) = items
            J = (Sa[:3] if Sb is None else Sa[:3] - Sb[:3]) if Sa is not None else (
                -Sb[:3] if Sb is not None else np.zeros((3, self.n_z)))
        elif g is direction_gap:                         # δ depends on the directions alone
            (_, Sa), (_, Sb) = items
            Ja, Jb = _jac_direction_gap3(vals, (Sa is not None, Sb is not None))
            if Sa is not None:
                J = Ja.dot(Sa[3:]) if Sb is None else Ja.dot(Sa[3:]) + Jb.dot(Sb[3:])
            else:
                J = Jb.dot(Sb[3:]) if Sb is not None else np.zeros((3, self.n_z))
        else:
            G = discrepancy_jacobian(g, vals)
            J = self._chain(G, items, len(delta)) if G is not None else self._jacobian(g, items)[0]
        if len(delta) == 1:
            w = float(J[0].dot(J[0]))
            if not math.isfinite(w):
                return delta, 0.0                        # no first-order precision: not significant
            return delta, abs(delta[0]) / math.sqrt(w + floor * floor)
        if len(delta) == 3:
            C = (J.dot(J.T)).tolist()
            (a, d, e), (_, b, f), (_, _, c) = C
            if not math.isfinite(a + b + c):
                return delta, 0.0                        # no first-order precision: not significant
            if limit is not None:
                lo = MINOR_AXIS_RATIO ** 2 * max(a, b, c)
                bound = nrm / math.sqrt(lo + floor * floor)
                if bound <= limit:
                    return delta, bound
            m = _guarded_mahalanobis3(delta, a, b, c, d, e, f, floor * floor)
            if m is not None:
                return delta, m
            C = np.array(C)
        else:
            if not math.isfinite(float(J.sum())) and not np.isfinite(J).all():
                return delta, 0.0                        # no first-order precision: not significant
            C = J.dot(J.T)
            if limit is not None:
                lo = MINOR_AXIS_RATIO ** 2 * float(C.diagonal().max())
                bound = nrm / math.sqrt(lo + floor * floor)
                if bound <= limit:
                    return delta, bound
        w, U = np.linalg.eigh(C)
        w = w.tolist()
        lo = MINOR_AXIS_RATIO ** 2 * max(max(w), 0.0)
        f2 = floor * floor
        m2 = 0.0
        for x, wi in zip((np.array(delta) @ U).tolist(), w):
            m2 += x * x / (max(wi, 0.0, lo) + f2)
        return delta, math.sqrt(max(m2, 0.0))

    def significant(self, g, facts, floor: float, strict: bool = True) -> bool:
        """Whether the quantity ``g`` over ``facts`` (e.g. the sine of the angle of two
        directions) is more than k σ from zero (``strict``; else more than ``k_parallel`` σ):
        rules whose result degenerates at zero (R4, R5, R9) take the data as parallel when it is
        not."""
        limit = self.k if strict else self.k_parallel
        return self.exceeds(g, facts, floor, limit)[1] > limit

    def exceeds(self, g, facts, floor: float, limit: float | None = None):
        """``(exceeds, m, |δ|, threshold)`` of the kσ test of ``g`` over ``facts`` (facts or
        candidates; a candidate's sensitivity is computed from its inputs, and only when the
        discrepancy is beyond k × the floor). ``threshold`` is the length |δ| would have at m = k
        in δ's direction (for the message). ``m`` is exact when above ``limit`` (default k);
        at or below it, it may be an upper bound of m that is ≤ ``limit`` (a cheap screen:
        :meth:`mahalanobis`); ``limit=0`` always gives the exact m."""
        if limit is None:
            limit = self.k
        if len(facts) == 2:
            a, b = facts
            key = (g, a.id if a.__class__ is not Candidate else a[:6], b.id if b.__class__ is not Candidate else b[:6],
                   floor, limit)
        else:
            key = (g, tuple(f.id if f.__class__ is not Candidate else f[:6] for f in facts), floor, limit)
        out = self._T.get(key)
        if out is None:
            out = self._T[key] = self._exceeds(g, facts, floor, limit)
        return out

    def _exceeds(self, g, facts, floor, limit):
        vals = [(f.kind, f.p, f.d) for f in facts]
        delta = g(vals)
        nrm = _length(delta)
        if nrm <= self.k * floor:                       # within the floor: cannot exceed k (no sensitivities needed)
            m = nrm / floor
        else:
            items = [(f, self.candidate_sensitivity(f) if f.__class__ is Candidate else self.sensitivity(f))
                     for f in facts]
            delta, m = self.mahalanobis(g, items, floor, limit if limit > 0 else None, delta, vals)
        thr = nrm * self.k / m if m > 0 else math.inf
        return m > self.k, m, nrm, thr


def _length(delta):
    """|δ| of a discrepancy (1 or 3 components, or any number)."""
    if len(delta) == 3:
        a, b, c = delta
        return math.sqrt(a * a + b * b + c * c)
    if len(delta) == 1:
        a = delta[0]
        return math.sqrt(a * a)
    return math.sqrt(sum(x * x for x in delta))


# the discrepancy functions of the tests, on (kind, p, d) values -------------------------------------

def _proj_out(v, u):
    u = _unit(u)
    s = v[0] * u[0] + v[1] * u[1] + v[2] * u[2]
    return (v[0] - s * u[0], v[1] - s * u[1], v[2] - s * u[2])


def direction_gap(vals):
    """A direction's departure from a known one, in the known one's normal plane (rad, 3-vector)."""
    (_, _, a), (_, _, b) = vals
    a, b = _unit(a), _unit(b)
    if a[0] * b[0] + a[1] * b[1] + a[2] * b[2] < 0:
        a = (-a[0], -a[1], -a[2])
    return _proj_out(a, b)


def point_line_gap(vals):
    """The offset of a point (first value's p) from a line (second value's p, d), mm, 3-vector."""
    (_, x, _), (_, p, d) = vals
    return _proj_out((x[0] - p[0], x[1] - p[1], x[2] - p[2]), d)


def point_gap(vals):
    """Point minus point (mm, 3-vector)."""
    (_, a, _), (_, b, _) = vals
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def point_plane_gap(vals):
    """Signed distance of a point (first value's p) from a plane (second value's p, normal d), mm."""
    (_, x, _), (_, c, n) = vals
    n = _unit(n)
    return (n[0] * (x[0] - c[0]) + n[1] * (x[1] - c[1]) + n[2] * (x[2] - c[2]),)


def line_line_gap(vals):
    """Signed length of the common normal of two lines (mm)."""
    (_, p1, d1), (_, p2, d2) = vals
    n = _unit(_cross(d1, d2))
    return (n[0] * (p1[0] - p2[0]) + n[1] * (p1[1] - p2[1]) + n[2] * (p1[2] - p2[2]),)


def cos_between(vals):
    """The cosine of two directions (≈ the departure from 90° in rad)."""
    (_, _, a), (_, _, b) = vals
    a, b = _unit(a), _unit(b)
    return (a[0] * b[0] + a[1] * b[1] + a[2] * b[2],)


def sine_between(vals):
    """|a × b| of two unit directions (the sine of their angle)."""
    (_, _, a), (_, _, b) = vals
    a, b = _unit(a), _unit(b)
    c = _cross(a, b)
    return (math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]),)


def distance_between(vals):
    """|v − w| of two vertices (mm)."""
    (_, a, _), (_, b, _) = vals
    return (math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2),)



# --- analytic Jacobians of the kernels and of the discrepancies -------------------------------------
# Each returns, per input value (in the order given), the Jacobian of the output with respect to the
# input's (p, d) as a (rows × 6) array (None: the output does not depend on it); the kernels' output
# is (p, d) (6 rows, zeros where the fact has no p or d), a discrepancy's its δ. They are the exact
# derivatives of what :func:`replay` and the discrepancy functions compute (inputs normalised by
# ``_unit`` first: the Jacobian of v/|v| is (I − u uᵀ)/|v|); tests/test_vss_gr.py compares them
# with forward differences.

_I3 = np.eye(3)
_Z3 = np.zeros((3, 3))


def _nrm_jac(v):
    """(v/|v|, its Jacobian (I − u uᵀ)/|v|)."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    a, b, c = v[0] / n, v[1] / n, v[2] / n
    r = 1.0 / n
    ab, ac, bc = -a * b * r, -a * c * r, -b * c * r
    return (a, b, c), np.array(((r - a * a * r, ab, ac), (ab, r - b * b * r, bc), (ac, bc, r - c * c * r)))


def _scale3(s, a):
    return (s * a[0], s * a[1], s * a[2])


def _outer(a, b):
    return np.array(((a[0] * b[0], a[0] * b[1], a[0] * b[2]), (a[1] * b[0], a[1] * b[1], a[1] * b[2]),
                     (a[2] * b[0], a[2] * b[1], a[2] * b[2])))


def _skew(a):
    """[a]×: [a]× b = a × b."""
    return np.array(((0.0, -a[2], a[1]), (a[2], 0.0, -a[0]), (-a[1], a[0], 0.0)))


def _blk(pp=None, pd=None, dp=None, dd=None):
    """The 6 × 6 Jacobian of a kernel's (p, d) with respect to one input's (p, d) from 3 × 3 blocks."""
    G = np.zeros((6, 6))
    if pp is not None:
        G[:3, :3] = pp
    if pd is not None:
        G[:3, 3:] = pd
    if dp is not None:
        G[3:, :3] = dp
    if dd is not None:
        G[3:, 3:] = dd
    return G


def _sgn(d, d_ref):
    return -1.0 if d_ref is not None and d[0] * d_ref[0] + d[1] * d_ref[1] + d[2] * d_ref[2] < 0 else 1.0


def _m_skew(u, n, a):
    """((I − u uᵀ)/n) [a]× = ([a]× − u (u × a)ᵀ)/n, as nested tuples."""
    w = _cross(u, a)
    r = 1.0 / n
    return ((-u[0] * w[0] * r, (-a[2] - u[0] * w[1]) * r, (a[1] - u[0] * w[2]) * r),
            ((a[2] - u[1] * w[0]) * r, -u[1] * w[1] * r, (-a[0] - u[1] * w[2]) * r),
            ((-a[1] - u[2] * w[0]) * r, (a[0] - u[2] * w[1]) * r, -u[2] * w[2] * r))


def _unit_cross_jac(a, b):
    """(unit(a × b), ∂/∂a, ∂/∂b) of the normalised cross product."""
    c = _cross(a, b)
    n = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    u = (c[0] / n, c[1] / n, c[2] / n)
    return u, -np.array(_m_skew(u, n, b)), np.array(_m_skew(u, n, a))


def _times_unit_jac(B, u, n):
    """B ((I − u uᵀ)/n) for a 3 × 3 B (rows as sequences) and a unit u: (B − (B u) uᵀ)/n."""
    r = 1.0 / n
    u0, u1, u2 = u
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = B
    s = a0 * u0 + a1 * u1 + a2 * u2
    t = b0 * u0 + b1 * u1 + b2 * u2
    w = c0 * u0 + c1 * u1 + c2 * u2
    return [((a0 - s * u0) * r, (a1 - s * u1) * r, (a2 - s * u2) * r),
            ((b0 - t * u0) * r, (b1 - t * u1) * r, (b2 - t * u2) * r),
            ((c0 - w * u0) * r, (c1 - w * u1) * r, (c2 - w * u2) * r)]


def _o2(a, x, b, y, dg, s):
    """s ((dg if i = j else 0) + a_i x_j + b_i y_j), 3 × 3 as tuples (unrolled; this order of operations)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    x0, x1, x2 = x
    y0, y1, y2 = y
    return ((s * (dg + a0 * x0 + b0 * y0), s * (0.0 + a0 * x1 + b0 * y1), s * (0.0 + a0 * x2 + b0 * y2)),
            (s * (0.0 + a1 * x0 + b1 * y0), s * (dg + a1 * x1 + b1 * y1), s * (0.0 + a1 * x2 + b1 * y2)),
            (s * (0.0 + a2 * x0 + b2 * y0), s * (0.0 + a2 * x1 + b2 * y1), s * (dg + a2 * x2 + b2 * y2)))


def _o2last(a, x, b, y, dg):
    """a_i x_j + b_i y_j + (dg if i = j else 0), 3 × 3 as tuples (unrolled; this order of operations)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    x0, x1, x2 = x
    y0, y1, y2 = y
    return ((a0 * x0 + b0 * y0 + dg, a0 * x1 + b0 * y1 + 0.0, a0 * x2 + b0 * y2 + 0.0),
            (a1 * x0 + b1 * y0 + 0.0, a1 * x1 + b1 * y1 + dg, a1 * x2 + b1 * y2 + 0.0),
            (a2 * x0 + b2 * y0 + 0.0, a2 * x1 + b2 * y1 + 0.0, a2 * x2 + b2 * y2 + dg))


def _r1_rows(inputs):
    """The p rows (3 × 6 per input, nested sequences) of R1's kernel Jacobian in plain floats (its d
    rows are zero; :func:`kernel_jacobian` returns them as arrays)."""
    (_, p1, d1), (_, p2, d2) = inputs
    n1 = math.sqrt(d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2])
    n2 = math.sqrt(d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2])
    e1 = (d1[0] / n1, d1[1] / n1, d1[2] / n1)
    e2 = (d2[0] / n2, d2[1] / n2, d2[2] / n2)
    b = e1[0] * e2[0] + e1[1] * e2[1] + e1[2] * e2[2]
    den = 1.0 - b * b
    w = (p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2])
    s1 = e1[0] * w[0] + e1[1] * w[1] + e1[2] * w[2]
    s2 = e2[0] * w[0] + e2[1] * w[1] + e2[2] * w[2]
    lam, mu = (b * s2 - s1) / den, (s2 - b * s1) / den
    ra, rb = s2 + 2.0 * b * lam, s1 - 2.0 * b * mu
    q = 1.0 / den
    f0, f1, f2 = e1
    g0, g1, g2 = e2
    w0, w1, w2 = w
    gl_p = ((b * g0 - f0) * q, (b * g1 - f1) * q, (b * g2 - f2) * q)
    gm_p = ((g0 - b * f0) * q, (g1 - b * f1) * q, (g2 - b * f2) * q)
    gl_1 = ((ra * g0 - w0) * q, (ra * g1 - w1) * q, (ra * g2 - w2) * q)
    gm_1 = ((-rb * g0 - b * w0) * q, (-rb * g1 - b * w1) * q, (-rb * g2 - b * w2) * q)
    gl_2 = ((ra * f0 + b * w0) * q, (ra * f1 + b * w1) * q, (ra * f2 + b * w2) * q)
    gm_2 = ((w0 - rb * f0) * q, (w1 - rb * f1) * q, (w2 - rb * f2) * q)
    B1 = _o2(e1, gl_1, e2, gm_1, lam, 0.5)
    B3 = _o2(e1, gl_2, e2, gm_2, mu, 0.5)
    P1, P2 = _times_unit_jac(B1, e1, n1), _times_unit_jac(B3, e2, n2)
    out1, out2 = [], []
    for i in range(3):
        ei, hi = e1[i], e2[i]
        x0 = ei * gl_p[0] + hi * gm_p[0]
        x1 = ei * gl_p[1] + hi * gm_p[1]
        x2 = ei * gl_p[2] + hi * gm_p[2]
        if i == 0:
            out1.append((0.5 * (1.0 + x0), 0.5 * (0.0 + x1), 0.5 * (0.0 + x2)) + P1[i])
            out2.append((0.5 * (1.0 - x0), 0.5 * (0.0 - x1), 0.5 * (0.0 - x2)) + P2[i])
        elif i == 1:
            out1.append((0.5 * (0.0 + x0), 0.5 * (1.0 + x1), 0.5 * (0.0 + x2)) + P1[i])
            out2.append((0.5 * (0.0 - x0), 0.5 * (1.0 - x1), 0.5 * (0.0 - x2)) + P2[i])
        else:
            out1.append((0.5 * (0.0 + x0), 0.5 * (0.0 + x1), 0.5 * (1.0 + x2)) + P1[i])
            out2.append((0.5 * (0.0 - x0), 0.5 * (0.0 - x1), 0.5 * (1.0 - x2)) + P2[i])
    return out1, out2


def _r2_rows(inputs):
    """The p rows (3 × 6 per input, nested lists, in the inputs' order) of R2's kernel Jacobian
    in plain floats (its d rows are zero; :func:`kernel_jacobian` returns them as arrays)."""
    il = 0 if inputs[0][0] != PLANE else 1
    ip = 1 - il
    (_, pl, dl), (_, c, nn) = inputs[il], inputs[ip]
    ne = math.sqrt(dl[0] * dl[0] + dl[1] * dl[1] + dl[2] * dl[2])
    nm = math.sqrt(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2])
    e = (dl[0] / ne, dl[1] / ne, dl[2] / ne)
    n = (nn[0] / nm, nn[1] / nm, nn[2] / nm)
    t = n[0] * e[0] + n[1] * e[1] + n[2] * e[2]
    v = (c[0] - pl[0], c[1] - pl[1], c[2] - pl[2])
    h = n[0] * v[0] + n[1] * v[1] + n[2] * v[2]
    ht, htt = h / t, h / (t * t)
    e0, e1, e2 = e
    n0, n1, n2 = n
    v0, v1, v2 = v
    eN, Bl, Bp, I = [], [], [], ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    for i in range(3):
        ei = e[i]
        hei = htt * ei
        eN.append((ei * n0 / t, ei * n1 / t, ei * n2 / t))
        Bl.append(((ht if i == 0 else 0.0) - hei * n0, (ht if i == 1 else 0.0) - hei * n1,
                   (ht if i == 2 else 0.0) - hei * n2))
        Bp.append((ei * v0 / t - hei * e0, ei * v1 / t - hei * e1, ei * v2 / t - hei * e2))
    Pl, Pp = _times_unit_jac(Bl, e, ne), _times_unit_jac(Bp, n, nm)
    out = [None, None]
    out[il] = [(I[i][0] - eN[i][0], I[i][1] - eN[i][1], I[i][2] - eN[i][2]) + Pl[i] for i in range(3)]
    out[ip] = [eN[i] + Pp[i] for i in range(3)]
    return out


def _r3_rows(inputs, d_ref, p_cols=True):
    """R3's kernel Jacobian (6 × 6 per input, nested lists) in plain floats (:func:`kernel_jacobian`
    returns it as arrays); without ``p_cols`` only its d columns (6 × 3 per input: for inputs whose
    p carries no noise)."""
    (_, c1, n1), (_, c2, n2) = inputs
    m1 = math.sqrt(n1[0] * n1[0] + n1[1] * n1[1] + n1[2] * n1[2])
    m2 = math.sqrt(n2[0] * n2[0] + n2[1] * n2[1] + n2[2] * n2[2])
    u1 = (n1[0] / m1, n1[1] / m1, n1[2] / m1)
    u2 = (n2[0] / m2, n2[1] / m2, n2[2] / m2)
    u = _cross(u1, u2)
    den = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    sn = math.sqrt(den)
    d = (u[0] / sn, u[1] / sn, u[2] / sn)
    sd = _sgn(d, d_ref)
    v = ((c1[0] - c2[0]) * 0.5, (c1[1] - c2[1]) * 0.5, (c1[2] - c2[2]) * 0.5)
    h1 = u1[0] * v[0] + u1[1] * v[1] + u1[2] * v[2]
    h2 = -(u2[0] * v[0] + u2[1] * v[1] + u2[2] * v[2])
    k = u1[0] * u2[0] + u1[1] * u2[1] + u1[2] * u2[2]
    alpha, beta = (h1 - k * h2) / den, (h2 - k * h1) / den
    z = (0.0, 0.0, 0.0)
    w1, w2 = _cross(u2, u), _cross(u1, u)
    g_h1 = (_scale3(0.5, u1), v, _scale3(-0.5, u1), z)
    g_h2 = (_scale3(-0.5, u2), z, _scale3(0.5, u2), _scale3(-1.0, v))
    g_k = (z, u2, z, u1)
    g_den = (z, _scale3(2.0, w1), z, _scale3(-2.0, w2))
    q = 1.0 / den
    X = [None, None, None, None]
    for jj in ((0, 1, 2, 3) if p_cols else (1, 3)):
        a1, a2, a3, a4 = g_h1[jj], g_h2[jj], g_k[jj], g_den[jj]
        ga = ((a1[0] - k * a2[0] - h2 * a3[0] - alpha * a4[0]) * q, (a1[1] - k * a2[1] - h2 * a3[1] - alpha * a4[1]) * q,
              (a1[2] - k * a2[2] - h2 * a3[2] - alpha * a4[2]) * q)
        gb = ((a2[0] - k * a1[0] - h1 * a3[0] - beta * a4[0]) * q, (a2[1] - k * a1[1] - h1 * a3[1] - beta * a4[1]) * q,
              (a2[2] - k * a1[2] - h1 * a3[2] - beta * a4[2]) * q)
        diag = 0.5 if jj % 2 == 0 else (alpha if jj == 1 else beta)
        X[jj] = _o2last(u1, ga, u2, gb, diag)
    Dd1 = [[-x * sd for x in row] for row in _m_skew(d, sn, u2)]
    Dd2 = [[x * sd for x in row] for row in _m_skew(d, sn, u1)]
    P1, P2 = _times_unit_jac(X[1], u1, m1), _times_unit_jac(X[3], u2, m2)
    D1, D2 = _times_unit_jac(Dd1, u1, m1), _times_unit_jac(Dd2, u2, m2)
    if not p_cols:
        return P1 + D1, P2 + D2
    z = (0.0, 0.0, 0.0)
    return ([X[0][i] + P1[i] for i in range(3)] + [z + D1[i] for i in range(3)],
            [X[2][i] + P2[i] for i in range(3)] + [z + D2[i] for i in range(3)])


def kernel_jacobian(rule: str, kind: str, inputs: list, d_ref=None, sin_min: float = 0.0):
    """The Jacobian of :func:`replay` (``p_ref`` None) with respect to each input's ``(p, d)``: a
    list of 6 × 6 arrays (rows: the output's p then d, zero where it has none; columns: the input's
    p then d), one per input in order; None for a rule without an analytic form."""
    if rule in ("R6", "R8", "face-edge"):
        (_, pi, di), = inputs
        u, M = _nrm_jac(di)
        return [_blk(pp=_I3 if (kind == LINE or rule == "face-edge") else None, dd=_sgn(u, d_ref) * M)]
    if rule == "insert":
        return [_blk(pp=_I3)]
    if rule == "R7":
        out = []
        for k, p, d in inputs:
            if k == POINT:
                out.append(_blk(pp=_I3))
            else:
                u, M = _nrm_jac(d)
                out.append(_blk(dd=_sgn(u, d_ref) * M))
        return out
    if rule == "R4":
        (_, _, d1), (_, _, d2) = inputs
        u, A, B = _unit_cross_jac(d1, d2)
        s = _sgn(u, d_ref)
        return [_blk(dd=s * A), _blk(dd=s * B)]
    if rule == "R5":
        ia = [i for i, x in enumerate(inputs) if x[0] != PLANE][0]
        ip = [i for i, x in enumerate(inputs) if x[0] == PLANE][0]
        u, A, B = _unit_cross_jac(inputs[ia][2], inputs[ip][2])
        s = _sgn(u, d_ref)
        out = [None, None]
        out[ia], out[ip] = _blk(dd=s * A), _blk(dd=s * B)
        return out
    if rule == "R1" or rule == "R2":
        # the p rows in plain floats (the engine's path); the d rows are zero
        rows = _r1_rows(inputs) if rule == "R1" else _r2_rows(inputs)
        return [np.vstack([np.array(R, float), np.zeros((3, 6))]) for R in rows]
    if rule == "R3":
        return [np.array(R, float) for R in _r3_rows(inputs, d_ref)]
    if rule == "R9":
        (_, p1, d1), (_, p2, d2) = inputs
        e1, M1 = _nrm_jac(d1)
        e2, M2 = _nrm_jac(d2)
        c = _cross(e1, e2)
        s = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        if s > sin_min and s > 1e-12:
            n, A, B = _unit_cross_jac(e1, e2)
            sg = _sgn(n, d_ref)
            return [_blk(pp=_I3, dd=sg * A @ M1), _blk(dd=sg * B @ M2)]
        w = (p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2])
        n, A, B = _unit_cross_jac(e1, w)
        sg = _sgn(n, d_ref)
        return [_blk(pp=_I3, dp=-sg * B, dd=sg * A @ M1), _blk(dp=sg * B)]
    return None


def _row(x):
    return np.array((x,), float)


def _hs(A, B):
    """[A B] of two (rows × 3) blocks."""
    out = np.empty((A.shape[0], 6))
    out[:, :3] = A
    out[:, 3:] = B
    return out


def _zp(B):
    """[0 B]: a (rows × 6) Jacobian with no dependence on p."""
    out = np.zeros((B.shape[0], 6))
    out[:, 3:] = B
    return out


_PT = np.hstack((_I3, _Z3))


def _two_units(vals):
    """(|a|, |b|, a/|a|, b/|b|) of the d parts of two inputs (floats and 3-tuples)."""
    (_, _, a), (_, _, b) = vals
    na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    nb = math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    return na, nb, (a[0] / na, a[1] / na, a[2] / na), (b[0] / nb, b[1] / nb, b[2] / nb)


def _jac_direction_gap(vals):
    """∂δ/∂(p, d) of :func:`direction_gap` for both inputs (3 × 6 each; the p columns are zero)."""
    Ja, Jb = _jac_direction_gap3(vals)
    return [np.hstack((_Z3, Ja)), np.hstack((_Z3, Jb))]


def _jac_direction_gap3(vals, need=(True, True)):
    """The 3 × 3 direction blocks of :func:`_jac_direction_gap` (None for a block not in ``need``)."""
    # δ = A − (A·u_b) u_b, A = ± u_a: ∂δ/∂a = ±(I − u_b u_bᵀ)(I − u_a u_aᵀ)/|a|
    # = ±(I − u_b u_bᵀ − u_a u_aᵀ + c u_b u_aᵀ)/|a| (c = u_a·u_b), and ∂δ/∂b
    # = −(u_b Aᵀ + c' I)(I − u_b u_bᵀ)/|b| = −(u_b Aᵀ + c' I − 2 c' u_b u_bᵀ)/|b| (c' = A·u_b)
    na, nb, ua, ub = _two_units(vals)
    a0, a1, a2 = ua
    b0, b1, b2 = ub
    c = a0 * b0 + a1 * b1 + a2 * b2
    sa = -1.0 if c < 0 else 1.0
    Ja = Jb = None
    if need[0]:
        ra = sa / na
        cb0, cb1, cb2 = c * b0, c * b1, c * b2
        Ja = np.array((((1.0 - b0 * b0 - a0 * a0 + cb0 * a0) * ra, (0.0 - b0 * b1 - a0 * a1 + cb0 * a1) * ra,
                        (0.0 - b0 * b2 - a0 * a2 + cb0 * a2) * ra),
                       ((0.0 - b1 * b0 - a1 * a0 + cb1 * a0) * ra, (1.0 - b1 * b1 - a1 * a1 + cb1 * a1) * ra,
                        (0.0 - b1 * b2 - a1 * a2 + cb1 * a2) * ra),
                       ((0.0 - b2 * b0 - a2 * a0 + cb2 * a0) * ra, (0.0 - b2 * b1 - a2 * a1 + cb2 * a1) * ra,
                        (1.0 - b2 * b2 - a2 * a2 + cb2 * a2) * ra)))
    if need[1]:
        A0, A1, A2 = sa * a0, sa * a1, sa * a2
        cp = sa * c
        rb = -1.0 / nb
        t = 2.0 * cp
        t0, t1, t2 = t * b0, t * b1, t * b2
        Jb = np.array((((b0 * A0 + cp - t0 * b0) * rb, (b0 * A1 + 0.0 - t0 * b1) * rb, (b0 * A2 + 0.0 - t0 * b2) * rb),
                       ((b1 * A0 + 0.0 - t1 * b0) * rb, (b1 * A1 + cp - t1 * b1) * rb, (b1 * A2 + 0.0 - t1 * b2) * rb),
                       ((b2 * A0 + 0.0 - t2 * b0) * rb, (b2 * A1 + 0.0 - t2 * b1) * rb, (b2 * A2 + cp - t2 * b2) * rb)))
    return Ja, Jb


def _jac_point_line_gap(vals):
    (_, x, _), (_, p, d) = vals
    u, M = _nrm_jac(d)
    u0, u1, u2 = u
    v0, v1, v2 = x[0] - p[0], x[1] - p[1], x[2] - p[2]
    t = v0 * u0 + v1 * u1 + v2 * u2
    # P = I − u uᵀ and −(u vᵀ + (v·u) I) M, entry by entry as numpy would (the same floats)
    P = ((1.0 - u0 * u0, 0.0 - u0 * u1, 0.0 - u0 * u2), (0.0 - u1 * u0, 1.0 - u1 * u1, 0.0 - u1 * u2),
         (0.0 - u2 * u0, 0.0 - u2 * u1, 1.0 - u2 * u2))
    tz = t * 0.0
    Q = (np.array(((-(u0 * v0 + t), -(u0 * v1 + tz), -(u0 * v2 + tz)), (-(u1 * v0 + tz), -(u1 * v1 + t), -(u1 * v2 + tz)),
                   (-(u2 * v0 + tz), -(u2 * v1 + tz), -(u2 * v2 + t)))).dot(M)).tolist()
    return [np.array([P[i] + (0.0, 0.0, 0.0) for i in range(3)]),
            np.array([(-P[i][0], -P[i][1], -P[i][2]) + tuple(Q[i]) for i in range(3)])]


def _jac_point_gap(vals):
    return [_PT, -_PT]


def _jac_point_plane_gap(vals):
    (_, x, _), (_, c, n) = vals
    nn = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    u = (n[0] / nn, n[1] / nn, n[2] / nn)
    w = (x[0] - c[0], x[1] - c[1], x[2] - c[2])
    s = w[0] * u[0] + w[1] * u[1] + w[2] * u[2]
    return [np.array(((u[0], u[1], u[2], 0.0, 0.0, 0.0),)),
            np.array(((-u[0], -u[1], -u[2], (w[0] - s * u[0]) / nn, (w[1] - s * u[1]) / nn, (w[2] - s * u[2]) / nn),))]


def _jac_line_line_gap(vals):
    (_, p1, d1), (_, p2, d2) = vals
    c = _cross(d1, d2)
    nc = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    n = (c[0] / nc, c[1] / nc, c[2] / nc)
    w = (p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2])
    # w ((I − n nᵀ)/|c|) [a]× = (v × a) with v = (w − (w·n) n)/|c|; A = −that for a = d2, B for a = d1
    s = w[0] * n[0] + w[1] * n[1] + w[2] * n[2]
    v = ((w[0] - s * n[0]) / nc, (w[1] - s * n[1]) / nc, (w[2] - s * n[2]) / nc)
    a, b = _cross(v, d2), _cross(v, d1)
    return [np.array(((n[0], n[1], n[2], -a[0], -a[1], -a[2]),)), np.array(((-n[0], -n[1], -n[2], b[0], b[1], b[2]),))]


def _jac_cos_between(vals):
    na, nb, ua, ub = _two_units(vals)
    c = ua[0] * ub[0] + ua[1] * ub[1] + ua[2] * ub[2]
    return [np.array(((0.0, 0.0, 0.0) + tuple((ub[i] - c * ua[i]) / na for i in range(3)),)),
            np.array(((0.0, 0.0, 0.0) + tuple((ua[i] - c * ub[i]) / nb for i in range(3)),))]


def _jac_sine_between(vals):
    na, nb, ua, ub = _two_units(vals)
    c = _cross(ua, ub)
    s = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    if s <= 1e-12:
        return None                      # |a × b| is not differentiable at parallel directions
    C = (c[0] / s, c[1] / s, c[2] / s)
    # C [u]× x = x · (C × u): the rows −(C × ub) Ma and (C × ua) Mb, M = (I − u uᵀ)/|·|
    v, w = _cross(C, ub), _cross(C, ua)
    sv = v[0] * ua[0] + v[1] * ua[1] + v[2] * ua[2]
    sw = w[0] * ub[0] + w[1] * ub[1] + w[2] * ub[2]
    return [np.array(((0.0, 0.0, 0.0, -(v[0] - sv * ua[0]) / na, -(v[1] - sv * ua[1]) / na, -(v[2] - sv * ua[2]) / na),)),
            np.array(((0.0, 0.0, 0.0, (w[0] - sw * ub[0]) / nb, (w[1] - sw * ub[1]) / nb, (w[2] - sw * ub[2]) / nb),))]


_G_JAC = {direction_gap: _jac_direction_gap, point_line_gap: _jac_point_line_gap, point_gap: _jac_point_gap,
          point_plane_gap: _jac_point_plane_gap, line_line_gap: _jac_line_line_gap, cos_between: _jac_cos_between,
          sine_between: _jac_sine_between}


def discrepancy_jacobian(g, vals):
    """The analytic Jacobian of the discrepancy function ``g`` (one of this module's) at ``vals``
    (a list of ``(kind, p, d)``) with respect to each value's ``(p, d)``: a list of len(δ) × 6
    arrays; None when ``g`` has none (then :class:`Precision` takes forward differences) or is
    not differentiable there (the sine of parallel directions)."""
    jac = _G_JAC.get(g)
    return jac(vals) if jac is not None else None

for _g in (direction_gap, point_line_gap, point_gap, point_plane_gap, line_line_gap, cos_between, sine_between,
           distance_between):
    setattr(Precision, _g.__name__, staticmethod(_g))
del _g
