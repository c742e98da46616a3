"""Local features of 3D boundaries (seed 001 §2.3): line and circle fits, recursive bisection, data
vertices and data arcs (docs/recognition.md, "Features").

- :func:`fit_line`, :func:`fit_circle`: least-squares line and 3D circle through points;
- :func:`split_segment`: a boundary segment as a chain of line and arc pieces (§2.3 steps 1-2);
- :func:`extract_features`: the data arcs (§2.3 items 3-4) and data vertices (item 5) of a
  :class:`lp.recognition.data.Boundaries3D`.

Lengths are in the unit of the points (mm). Every decision (line or arc, split or not, vertex or
not) compares a fitted quantity with a threshold of :class:`FeatureOptions` that sits well away from
the values exact data give, so round-off does not flip it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from lp.recognition.data import Arc, Boundaries3D, Features, Vertex, unit

__all__ = ["FeatureOptions", "Piece", "fit_line", "fit_circle", "split_segment", "tangent_at_end",
           "line_vertex", "extract_features"]


@dataclass(frozen=True)
class FeatureOptions:
    """The thresholds of feature extraction (lengths in mm, angles in degrees).

    - ``max_rms``: a piece of a segment fits when the rms distance of its points from the fitted line
      or circle is at most this (§2.3 step 2, "the fitting error is large"); when the boundaries give
      an a priori σ, :func:`extract_features` uses ``max(max_rms, rms_sigmas · σ)``;
    - ``rms_sigmas``: see ``max_rms``;
    - ``min_points``: a piece has at least this many points; a piece with fewer than
      ``2 · min_points`` is not bisected further;
    - ``max_depth``: the bisection stops at this recursion depth (a segment is cut into at most
      ``2 ** max_depth`` pieces before merging);
    - ``straight_fraction``, ``circle_gain``, ``max_radius_ratio``: the line-or-circle rule of a piece:
      a circle when the line's rms exceeds ``straight_fraction · max_rms`` *and* the circle's rms is
      below ``circle_gain`` times the line's *and* the radius is at most ``max_radius_ratio`` times
      the piece's extent (the diagonal of its points' bounding box, about the chord for an arc of
      less than a half turn: a ratio of 10 is an arc of about 6°); a line otherwise;
    - ``max_vertex_gap``: the largest distance (mm) between the two tangent lines of a data vertex
      (the length of their shortest connecting segment);
    - ``min_vertex_angle_deg``: the tangent lines of a vertex must make at least this angle (the
      vertex angle must lie in [min, 180° − min]): nearly parallel lines give no vertex (a smooth
      continuation, a fold back, or an intersection far from either end);
    - ``max_extrapolation``: the vertex must lie within this distance (mm) of each of the two joined
      piece ends (measured along the tangent line);
    - ``min_inner_turn_deg``: a vertex between two consecutive pieces of one segment (a corner the 2D
      segmentation missed) must turn the boundary by at least this (vertex angle at most 180° minus
      it): the pieces of a smooth free-form curve meet with small tangent jumps that are not corners;
    - ``full_circle_gap_deg``: a single-arc segment whose arc leaves a gap of at most this angle is a
      whole circle (``Arc.full``).
    """

    max_rms: float = 0.5
    rms_sigmas: float = 3.0
    min_points: int = 5
    max_depth: int = 8
    straight_fraction: float = 0.1
    circle_gain: float = 0.5
    max_radius_ratio: float = 10.0
    max_vertex_gap: float = 2.0
    min_vertex_angle_deg: float = 15.0
    max_extrapolation: float = 20.0
    min_inner_turn_deg: float = 30.0
    full_circle_gap_deg: float = 15.0

    def __post_init__(self):
        for name in ("max_rms", "max_vertex_gap", "max_extrapolation", "max_radius_ratio"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"FeatureOptions.{name} must be positive and finite, not {v!r}")
        if not (0 < self.circle_gain <= 1 and 0 <= self.straight_fraction and 0 <= self.rms_sigmas):
            raise ValueError("FeatureOptions: need 0 < circle_gain <= 1, straight_fraction >= 0, rms_sigmas >= 0")
        if not (int(self.min_points) >= 3 and int(self.max_depth) >= 0):
            raise ValueError("FeatureOptions: need min_points >= 3 and max_depth >= 0")
        if not (0 < self.min_vertex_angle_deg < 90 and 0 <= self.full_circle_gap_deg < 180
                and 0 <= self.min_inner_turn_deg < 180):
            raise ValueError("FeatureOptions: need 0 < min_vertex_angle_deg < 90, 0 <= full_circle_gap_deg < 180 "
                             "and 0 <= min_inner_turn_deg < 180")


@dataclass(frozen=True)
class Piece:
    """A piece of a boundary segment: points ``start:stop`` (half-open, indices into the segment) fitted
    by a line (``kind == "line"``: ``point``, unit ``direction`` from the piece's first point towards
    its last) or a circle (``kind == "arc"``: ``center``, unit ``normal`` about which the points turn
    positively in their order, ``radius``), with the rms distance ``rms`` of its points from the fit.
    The unused fields are None."""

    kind: str
    start: int
    stop: int
    rms: float
    point: np.ndarray | None = None
    direction: np.ndarray | None = None
    center: np.ndarray | None = None
    normal: np.ndarray | None = None
    radius: float | None = None

    @property
    def n(self) -> int:
        """The number of points of the piece."""
        return self.stop - self.start


def _as_points(points, least: int, what: str) -> np.ndarray:
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{what}: points must be (n, 3), not {p.shape}")
    if len(p) < least:
        raise ValueError(f"{what}: needs at least {least} points, got {len(p)}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what}: points are not all finite")
    return p


def fit_line(points) -> tuple:
    """The least-squares 3D line through ``points`` (n, 3), n ≥ 2: ``(point, direction, rms)``.

    ``point`` is the centroid, ``direction`` the unit principal axis (largest singular vector of the
    centred points), signed so that it points from the first point towards the last; ``rms`` the
    root mean square orthogonal distance of the points from the line. ValueError for fewer than 2
    points, non-finite points, or points that all coincide (relative to their magnitude).
    """
    p = _as_points(points, 2, "fit_line")
    c = p.mean(axis=0)
    d = p - c
    scale = max(float(np.abs(p).max()), 1.0)
    _, s, vt = np.linalg.svd(d, full_matrices=False)
    if s[0] <= 1e-12 * scale:
        raise ValueError("fit_line: the points coincide")
    u = vt[0]
    if np.dot(u, p[-1] - p[0]) < 0:
        u = -u
    perp = d - np.outer(d @ u, u)
    rms = float(np.sqrt(np.mean(np.sum(perp * perp, axis=1))))
    return c, u, rms


def _plane_basis(normal) -> tuple:
    """Two unit vectors completing ``normal`` to a right-handed orthonormal frame (e1, e2, normal)."""
    n = unit(normal)
    x, y, z = n
    e1 = np.array([0.0, z, -y]) if abs(x) < 0.9 else np.array([-z, 0.0, x])  # n × (1,0,0) or n × (0,1,0)
    e1 /= math.sqrt(float(e1 @ e1))
    e2 = np.array([y * e1[2] - z * e1[1], z * e1[0] - x * e1[2], x * e1[1] - y * e1[0]])  # n × e1
    return e1, e2


def _algebraic_circle(p) -> tuple:
    """Plane fit then Kåsa's algebraic circle in the plane: (center, normal, radius); ValueError when
    the points are collinear or coincide."""
    c0 = p.mean(axis=0)
    d = p - c0
    scale = max(float(np.abs(p).max()), 1.0)
    _, s, vt = np.linalg.svd(d, full_matrices=False)
    if s[0] <= 1e-12 * scale or s[1] <= 1e-9 * s[0]:
        raise ValueError("fit_circle: the points are collinear or coincide")
    e1, e2, n = vt[0], vt[1], vt[2]
    x, y = d @ e1, d @ e2
    A = np.column_stack([x, y, np.ones_like(x)])
    b = -(x * x + y * y)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    D, E, F = sol
    cx, cy = -D / 2.0, -E / 2.0
    r2 = cx * cx + cy * cy - F
    if not (np.isfinite(r2) and r2 > 0):
        raise ValueError("fit_circle: no circle through the points (algebraic fit failed)")
    return c0 + cx * e1 + cy * e2, n, math.sqrt(r2)


def _orient_normal(p, c, n) -> np.ndarray:
    """``n`` or ``-n``: the one about which the points, in their order, turn positively."""
    d = p - c
    turn = np.sum(np.cross(d[:-1], d[1:]), axis=0) @ n
    if turn == 0.0:  # a symmetric unordered set: first to last
        turn = np.cross(d[0], d[-1]) @ n
    return -n if turn < 0 else n


def fit_circle(points, iterations: int = 50) -> tuple:
    """The least-squares 3D circle through ``points`` (n, 3), n ≥ 3: ``(center, normal, radius, rms)``.

    A plane fit (smallest singular vector of the centred points), Kåsa's algebraic circle in that
    plane, then Gauss-Newton (Levenberg-Marquardt damped) on the geometric distance: each point
    contributes its offset from the circle's plane ``h = (p − c)·n`` and its in-plane radial error
    ``|p − c − h n| − r``, so the sum of squares is the sum of squared 3D distances to the circle.
    The unknowns are ``c`` (3), ``r`` and ``n`` through a 2-parameter update in its tangent plane;
    the iterations stop when the step or the relative decrease of the sum (1e-12) is round-off, or
    after ``iterations``.
    ``normal`` is the unit axis about which the points, in their order, turn positively; ``rms`` the
    root mean square 3D distance of the points from the circle. ValueError for fewer than 3 points,
    non-finite points, collinear or coincident points.
    """
    p = _as_points(points, 3, "fit_circle")
    return _circle_fit(p, iterations, math.inf)


def _circle_fit(p: np.ndarray, iterations: int, r_stop: float) -> tuple:
    """:func:`fit_circle` of checked points; the iterations stop early once the radius exceeds
    ``r_stop`` (a fit that is going to be called a line anyway: nearly collinear points drive the
    radius off to infinity slowly)."""
    c, n, r = _algebraic_circle(p)
    scale = max(r, float(np.linalg.norm(p.max(axis=0) - p.min(axis=0))))
    if r > r_stop:
        iterations = 0
    m = len(p)

    def resid(c, n):  # per point: the offset h from the plane, in-plane part w, its length rho
        d = p - c
        h = d @ n
        w = d - h[:, None] * n
        return d, h, w, np.sqrt(np.einsum("ij,ij->i", w, w))

    def cost(c, n, r):
        _, h, _, rho = resid(c, n)
        e = rho - r
        return float(h @ h + e @ e)

    f = cost(c, n, r)
    lam = 1e-6
    J = np.zeros((2 * m, 6))
    J[m:, 5] = -1.0                          # d(rho - r)/dr
    diag = np.arange(6)
    for _ in range(iterations):
        d, h, w, rho = resid(c, n)
        if np.any(rho <= 1e-12 * scale):  # a point on the axis: the radial direction is undefined
            break
        what = w / rho[:, None]
        e1, e2 = _plane_basis(n)
        E = np.column_stack([e1, e2])
        J[:m, 0:3] = -n                      # dh/dc
        J[:m, 3:5] = d @ E                   # dh/da, dh/db (n <- n + a e1 + b e2)
        J[m:, 0:3] = -what                   # drho/dc
        J[m:, 3:5] = -h[:, None] * (what @ E)  # drho/da, drho/db
        res = np.concatenate([h, rho - r])
        JtJ = J.T @ J
        g = J.T @ res
        damp = np.maximum(JtJ[diag, diag], 1e-12)
        improved = False
        converged = False
        for _ in range(30):
            A = JtJ.copy()
            A[diag, diag] += lam * damp
            try:
                step = -np.linalg.solve(A, g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            if -float(g @ step) <= 1e-14 * f + 1e-300:  # the predicted decrease is round-off: done
                converged = True
                break
            c2 = c + step[0:3]
            n2 = unit(n + step[3] * e1 + step[4] * e2)
            r2 = r + step[5]
            f2 = cost(c2, n2, r2) if r2 > 0 else np.inf
            if f2 <= f:
                sc, sn = step[0:3], step[3:5]
                small = (math.sqrt(float(sc @ sc)) + abs(step[5]) <= 1e-13 * scale
                         and math.sqrt(float(sn @ sn)) <= 1e-13) or f - f2 <= 1e-12 * f
                c, n, r, f = c2, n2, r2, f2
                lam = max(lam / 10.0, 1e-12)
                improved = True
                break
            lam *= 10.0
        if converged or not improved or small or r > r_stop:
            break
    if not (np.all(np.isfinite(c)) and np.isfinite(r) and r > 0):
        raise ValueError("fit_circle: the fit did not give a finite circle")
    n = _orient_normal(p, c, n)
    rms = math.sqrt(cost(c, n, r) / len(p))
    return c, n, float(r), rms


# ------------------------------------------------------------------------------------------------
# pieces
# ------------------------------------------------------------------------------------------------


def _fit_piece(p: np.ndarray, start: int, stop: int, options: FeatureOptions) -> Piece | None:
    """The line or arc piece of ``p[start:stop]`` by the rule of :class:`FeatureOptions`; None when the
    points coincide."""
    q = p[start:stop]
    try:
        lp_, ld, lrms = fit_line(q)
    except ValueError:
        return None
    line = Piece("line", start, stop, lrms, point=lp_, direction=ld)
    if len(q) < 3 or lrms <= options.straight_fraction * options.max_rms:
        return line
    extent = float(np.linalg.norm(q.max(axis=0) - q.min(axis=0)))
    try:
        c, n, r, crms = _circle_fit(q, 20, 2.0 * options.max_radius_ratio * extent)
    except ValueError:
        return line
    if crms < options.circle_gain * lrms and r <= options.max_radius_ratio * extent:
        return Piece("arc", start, stop, crms, center=c, normal=n, radius=r)
    return line


def _sse(pc: Piece) -> float:
    return pc.rms * pc.rms * pc.n


def split_segment(points, options: FeatureOptions | None = None) -> list:
    """A boundary segment as a chain of :class:`Piece` (line or arc), in order, covering all its points.

    §2.3 steps 1-2: the points are fitted (line or circle, the rule of :class:`FeatureOptions`); when
    the rms exceeds ``max_rms`` they are bisected at the middle index and each half is treated the
    same way, down to ``max_depth`` or pieces of fewer than ``2 · min_points`` points. Bisection cuts
    at arbitrary places, so three passes follow (our reading, docs/recognition.md):

    1. merge: neighbouring pieces whose union fits within ``max_rms`` are merged, the best-fitting
       union first, until no union fits;
    2. absorb: a piece that still does not fit (a corner inside a shortest piece), or a short one
       (fewer than ``4 · min_points`` points) whose removal lets both neighbours fit, gives its points
       to the neighbours (the cut between them put where the sum of squared distances is least);
    3. refine: each cut between two pieces moves to the index that minimises the two pieces' sum of
       squared distances, keeping ``min_points`` on either side (searched within ``4 · min_points``
       of the cut);

    the three passes repeat until the pieces stop changing (at most 4 times).

    ``points``: (n, 3) in order along the segment. Returns [] for fewer than 2 distinct points; a
    segment of fewer than ``2 · min_points`` points is one piece.
    """
    o = options or FeatureOptions()
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) < 2 or not np.all(np.isfinite(p)):
        return []
    mp = int(o.min_points)

    cache = {}

    def fit(a, b):  # the fits of the bisection and of the passes below repeat: once per index range
        if (a, b) not in cache:
            cache[(a, b)] = _fit_piece(p, a, b, o)
        return cache[(a, b)]

    def rec(a, b, depth):
        pc = fit(a, b)
        if pc is None:
            return []
        if pc.rms <= o.max_rms or depth >= o.max_depth or b - a < 2 * mp:
            return [pc]
        m = (a + b) // 2
        return rec(a, m, depth + 1) + rec(m, b, depth + 1)

    pieces = rec(0, len(p), 0)

    if not pieces:
        return []
    # rec drops coincident runs: make the chain contiguous again
    pieces = _contiguous(len(p), fit, pieces)
    for _ in range(4):  # until the cuts stop changing (in practice once or twice)
        before = [(pc.kind, pc.start) for pc in pieces]
        pieces = _merge(fit, pieces, o)
        pieces = _absorb(fit, pieces, o)
        pieces = _merge(fit, pieces, o)
        pieces = _refine(fit, pieces, o)
        if [(pc.kind, pc.start) for pc in pieces] == before:
            break
    return pieces


def _contiguous(n, fit, pieces):
    out = []
    for k, pc in enumerate(pieces):
        start = 0 if not out else out[-1].stop
        stop = n if k == len(pieces) - 1 else pc.stop
        if stop - start < 2:
            continue
        f = fit(start, stop)
        if f is not None:
            out.append(f)
    if out and out[-1].stop != n:
        last = fit(out[-1].start, n)
        out[-1] = last if last is not None else out[-1]
    return out


def _merge(fit, pieces, o):
    pieces = list(pieces)
    while len(pieces) > 1:
        best = None
        for k in range(len(pieces) - 1):
            u = fit(pieces[k].start, pieces[k + 1].stop)
            if u is not None and u.rms <= o.max_rms and (best is None or u.rms < best[1].rms):
                best = (k, u)
        if best is None:
            break
        k, u = best
        pieces[k:k + 2] = [u]
    return pieces


def _best_cut(fit, a, b, lo, hi):
    """The cut m in [lo, hi] of p[a:b] into p[a:m], p[m:b] with the least total squared distance:
    (left piece, right piece) or None."""
    best = None
    for m in range(lo, hi + 1):
        left, right = fit(a, m), fit(m, b)
        if left is None or right is None:
            continue
        s = _sse(left) + _sse(right)
        if best is None or s < best[0] - 1e-12 * max(best[0], 1e-300):
            best = (s, left, right)
    return None if best is None else best[1:]


def _absorb(fit, pieces, o):
    mp = int(o.min_points)
    pieces = list(pieces)
    changed = True
    while changed and len(pieces) > 1:
        changed = False
        # pieces that do not fit first, then the shortest
        order = sorted(range(len(pieces)), key=lambda k: (pieces[k].rms <= o.max_rms, pieces[k].n, k))
        for k in order:
            pc = pieces[k]
            bad = pc.rms > o.max_rms
            if not bad and pc.n >= 4 * mp:
                continue  # a long piece that fits is not an artefact of the bisection
            if k == 0 or k == len(pieces) - 1:
                if not bad:
                    continue  # an end piece that fits stays
                lo_k = 0 if k == 0 else len(pieces) - 2
                u = fit(pieces[lo_k].start, pieces[lo_k + 1].stop)
                if u is None:
                    continue
                pieces[lo_k:lo_k + 2] = [u]
                changed = True
                break
            a, b = pieces[k - 1].start, pieces[k + 1].stop
            lo, hi = max(a + mp, pc.start), min(b - mp, pc.stop)
            if hi < lo:
                continue
            cut = _best_cut(fit, a, b, lo, hi)
            if cut is None:
                continue
            left, right = cut
            if bad or (left.rms <= o.max_rms and right.rms <= o.max_rms):
                pieces[k - 1:k + 2] = [left, right]
                changed = True
                break
    return pieces


def _refine(fit, pieces, o):
    mp = int(o.min_points)
    pieces = list(pieces)
    for _ in range(3):
        moved = False
        for k in range(len(pieces) - 1):
            a, b, m = pieces[k].start, pieces[k + 1].stop, pieces[k].stop
            lo, hi = max(a + mp, m - 4 * mp), min(b - mp, m + 4 * mp)
            if hi < lo:
                continue
            cut = _best_cut(fit, a, b, lo, hi)
            if cut is None:
                continue
            left, right = cut
            if left.stop != m:
                moved = True
            pieces[k:k + 2] = [left, right]
        if not moved:
            break
    return pieces


# ------------------------------------------------------------------------------------------------
# tangent lines and features
# ------------------------------------------------------------------------------------------------


def tangent_at_end(points, piece: Piece, end: int) -> tuple:
    """The tangent line of ``piece`` at its first (``end`` 0) or last (1) point: ``(q, u)``.

    ``q`` is that end point of the piece projected onto its fitted line or circle; ``u`` the unit
    tangent there pointing into the piece (towards the piece's other points). ``points`` are the
    segment's points the piece indexes.
    """
    p = np.asarray(points, float).reshape(-1, 3)
    i_end = piece.start if end == 0 else piece.stop - 1
    step = max(1, (piece.n - 1) // 4)  # a quarter into the piece: within 90° of the tangent for any arc
    i_in = i_end + step if end == 0 else i_end - step
    x = p[i_end]
    if piece.kind == "line":
        q = piece.point + np.dot(x - piece.point, piece.direction) * piece.direction
        u = piece.direction.copy()
    else:
        d = x - piece.center
        w = d - np.dot(d, piece.normal) * piece.normal
        rad = unit(w)
        q = piece.center + piece.radius * rad
        u = np.cross(piece.normal, rad)
    if np.dot(u, p[i_in] - q) < 0:
        u = -u
    return q, u


def line_vertex(q1, u1, q2, u2, options: FeatureOptions | None = None):
    """The data vertex of two tangent lines ``q_i + s u_i`` (``u_i`` unit, pointing away from the
    joined ends into each branch), or None.

    The vertex is the midpoint of the shortest segment between the lines. None when the lines make
    less than ``min_vertex_angle_deg`` (nearly parallel or anti-parallel), when they pass more than
    ``max_vertex_gap`` apart, or when the vertex lies more than ``max_extrapolation`` from either end
    ``q_i`` along its line. Returns ``(p, u1, u2, gap)``.
    """
    o = options or FeatureOptions()
    q1, q2 = np.asarray(q1, float), np.asarray(q2, float)
    u1, u2 = unit(u1), unit(u2)
    c = float(np.dot(u1, u2))
    s2 = 1.0 - c * c  # sin² of the angle between the lines
    if s2 < math.sin(math.radians(o.min_vertex_angle_deg)) ** 2:
        return None
    w = q1 - q2
    d1, d2 = float(np.dot(u1, w)), float(np.dot(u2, w))
    s = (c * d2 - d1) / s2   # q1 + s u1 closest to line 2
    t = (d2 - c * d1) / s2   # q2 + t u2 closest to line 1
    a, b = q1 + s * u1, q2 + t * u2
    gap = float(np.linalg.norm(a - b))
    if gap > o.max_vertex_gap or abs(s) > o.max_extrapolation or abs(t) > o.max_extrapolation:
        return None
    return 0.5 * (a + b), u1, u2, gap


def _swept_angle(points, piece: Piece) -> float:
    """The angle (rad) the piece's points turn through about its circle's normal, first to last."""
    q = np.asarray(points, float)[piece.start:piece.stop] - piece.center
    e1, e2 = _plane_basis(piece.normal)
    ang = np.unwrap(np.arctan2(q @ e2, q @ e1))
    return float(abs(ang[-1] - ang[0]))


def _arc_feature(points, piece: Piece, end: int, source: int, full: bool = False) -> Arc:
    q, u = tangent_at_end(points, piece, end)
    normal = unit(np.cross(u, piece.center - q))
    return Arc(p=q, tangent=u, center=piece.center.copy(), normal=normal, radius=float(piece.radius),
               full=full, source=source)


def extract_features(boundaries: Boundaries3D, options: FeatureOptions | None = None, pool=None) -> Features:
    """The data arcs and data vertices of ``boundaries`` (§2.3 items 3-5).

    Every segment is split into pieces (:func:`split_segment`, with ``max_rms`` raised to
    ``rms_sigmas · σ`` when ``boundaries.sigma`` is larger). Then

    - arcs: a segment that is a single arc piece gives one :class:`Arc` at each of its two end
      points (item 3), or one with ``full=True`` when the arc closes to within
      ``full_circle_gap_deg``; a segment of several pieces whose first (last) piece is an arc gives one
      Arc at its first (last) point (item 4). ``p`` is the end point projected onto the circle,
      ``tangent`` the circle's tangent there pointing into the arc;
    - vertices: for each joint ``(i, end_i, j, end_j)`` of ``boundaries.joints``, the tangent lines of
      the pieces at the joined ends (:func:`tangent_at_end`); and for each pair of consecutive pieces
      inside one segment (a corner the 2D segmentation missed), their tangent lines at the shared
      cut, when they turn by at least ``min_inner_turn_deg``. :func:`line_vertex` makes the vertex
      or rejects the pair; ``sources`` are the segments ``(i, j)`` (``(i, i)`` inside a segment).

    ``pool``: None, or an executor (``concurrent.futures``) whose ``map`` splits the segments in
    parallel (the same result).
    """
    o = options or FeatureOptions()
    if boundaries.sigma is not None and np.isfinite(boundaries.sigma) and boundaries.sigma > 0:
        o = replace(o, max_rms=max(o.max_rms, o.rms_sigmas * float(boundaries.sigma)))
    segs = boundaries.segments
    if pool is None or len(segs) < 2:
        pieces = [split_segment(s, o) for s in segs]
    else:   # longest first, so that the two halves of the work come out about even
        order = sorted(range(len(segs)), key=lambda i: (-len(segs[i]), i))
        done = pool.map(split_segment, [segs[i] for i in order], [o] * len(segs))
        pieces = [None] * len(segs)
        for i, pcs in zip(order, done):
            pieces[i] = pcs
    arcs, vertices = [], []
    for i, (s, pcs) in enumerate(zip(segs, pieces)):
        if not pcs:
            continue
        if len(pcs) == 1 and pcs[0].kind == "arc":
            pc = pcs[0]
            gap = 2.0 * math.pi - _swept_angle(s, pc)
            if gap <= math.radians(o.full_circle_gap_deg):
                arcs.append(_arc_feature(s, pc, 0, i, full=True))
            else:
                arcs.append(_arc_feature(s, pc, 0, i))
                arcs.append(_arc_feature(s, pc, 1, i))
        elif len(pcs) > 1:
            if pcs[0].kind == "arc":
                arcs.append(_arc_feature(s, pcs[0], 0, i))
            if pcs[-1].kind == "arc":
                arcs.append(_arc_feature(s, pcs[-1], 1, i))
        for a, b in zip(pcs[:-1], pcs[1:]):
            q1, u1 = tangent_at_end(s, a, 1)
            q2, u2 = tangent_at_end(s, b, 0)
            v = line_vertex(q1, u1, q2, u2, o)
            if v is not None and float(u1 @ u2) >= -math.cos(math.radians(o.min_inner_turn_deg)):
                vertices.append(Vertex(p=v[0], u1=v[1], u2=v[2], sources=(i, i)))
    for (i, ei, j, ej) in boundaries.joints:
        if not (0 <= i < len(segs) and 0 <= j < len(segs)) or not pieces[i] or not pieces[j]:
            continue
        pa = pieces[i][0] if ei == 0 else pieces[i][-1]
        pb = pieces[j][0] if ej == 0 else pieces[j][-1]
        q1, u1 = tangent_at_end(segs[i], pa, ei)
        q2, u2 = tangent_at_end(segs[j], pb, ej)
        v = line_vertex(q1, u1, q2, u2, o)
        if v is not None:
            vertices.append(Vertex(p=v[0], u1=v[1], u2=v[2], sources=(i, j)))
    return Features(vertices=vertices, arcs=arcs)
