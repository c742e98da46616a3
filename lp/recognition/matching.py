"""Matching models to a scene (seed 001 §4): candidate transforms, fine adjustment, ranking.

A model feature moved onto a similar data feature (a vertex with about the same angle, an arc with
about the same radius) gives a candidate pose ``T_world_model`` (§4.1); the candidate is verified and
made accurate by pairing the model's visible edge points with nearby data points and fitting the
rigid transform of the pairs by least squares, first with the model points near the seed feature
(initial adjustment), then with all of them (main adjustment, §4.2), then polished against the data
polylines and, last, the data points against the model's edge lines; the adjusted candidates are
ranked by the share of visible model points that found a data point, and each data point is
explained by one instance only (several instances of one model, several models per scene).

The method, its equations and the readings taken where the seed is vague are in
docs/recognition.md (section "Matching").
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from lp.recognition.data import Boundaries3D, Features, Model
from lp.recognition.models import Visibility, visible_mask
from lp.rotations import exp_so3

__all__ = ["MatchOptions", "Instance", "candidate_transforms", "refine", "recognize", "rigid_fit"]


@dataclass
class MatchOptions:
    """Thresholds of the matching (lengths in mm).

    Candidate generation (§4.1):

    - ``angle_tol_deg``: a model vertex and a data vertex pair when their branch angles differ by at
      most this (eq. 1);
    - ``radius_tol``, ``radius_tol_mm``: a model arc and a data arc pair when their radii differ by at
      most ``max(radius_tol · r_model, radius_tol_mm)`` (``radius_tol`` relative);
    - ``spin_steps``: when either arc is a full circle, the candidate is repeated at this many equal
      spins about the circle's normal (and with the circle's sense reversed);
    - ``degenerate_angle_deg``: vertices whose branch angle is within this of 0° or 180° give no
      frame and no candidate.

    Pruning before the fine adjustment:

    - ``quick_points``: a candidate is scored, without any adjustment, on this many model points,
      evenly picked (first on a quarter of them, then on all for the candidates that pass);
    - ``quick_neighbourhood``: a moved model point of that subsample counts when a data point lies
      within this distance;
    - ``quick_min_support``: candidates scoring below this share of their visible subsample are
      dropped;
    - ``max_refine``: at most this many candidates per model (best quick score first, pose
      duplicates removed) go to the fine adjustment; raise it for scenes with many instances of one
      model.

    Fine adjustment (§4.2):

    - ``neighbourhood``: a data point within this distance of a moved model point pairs with it
      (the nearest one); used for the final support;
    - ``neighbourhood_start``, ``shrink``: the pairing distance of iteration ``u`` of each adjustment
      is ``max(neighbourhood, neighbourhood_start · shrink**u)`` (a robust start that captures a
      coarse candidate, then only close pairs);
    - ``initial_radius``: the initial adjustment uses the model points within
      ``initial_radius · model.size`` of the seed feature (a fraction of the model's bounding-box
      diagonal);
    - ``max_iterations``: per stage; a candidate that has not converged by then is rejected;
    - ``converge_mm``: an adjustment has converged when the pairs repeat (then the next fit would be
      the same) or no model point moves more than this in an iteration, once the pairing distance
      has shrunk to ``neighbourhood``;
    - ``min_matched``: fewer pairs than this reject a candidate; so does a support below
      ``min_support`` once the pairing distance is ``neighbourhood`` (an early exit);
    - ``tukey``: while the pairing distance r is still shrinking, pairs are weighted by Tukey's
      biweight ``(1 − (d/r)²)²`` of their distance d (far, doubtful pairs count less);
    - ``polish``, ``polish_mm``: after the main adjustment, pair each model point with its foot on
      the data polyline (the pieces to the neighbours of its nearest data point) until no point
      moves more than ``polish_mm``, then point pairs once more (see :func:`refine`);
    - ``reverse``: last, fit the data points to the model's edge lines (robust Gauss-Newton, see
      :func:`refine`); in :func:`recognize` for the accepted instances only.

    Ranking:

    - ``min_support``: an instance is accepted when at least this share of its visible model points
      (less the hidden ones, below) pairs with data points not claimed by a better instance;
    - ``occlusion`` (off by default: no gain on held-out scenes, docs/recognition.md): in
      :func:`recognize`, a visible model point without a data point that lies behind
      an instance accepted before (the segment from a viewpoint to it passes through the convex hull
      of that instance's model points, entering it more than ``neighbourhood`` before the point) is
      *hidden*, not missing: it leaves the support's denominator. Candidates are then adjusted with
      the lower threshold ``adjust_min_support`` in place of ``min_support`` (an occluded instance
      has a low support until its occluder is accepted); the acceptance keeps ``min_support``;
    - ``max_instances``: at most this many instances per scene;
    - ``duplicate_angle_deg``, ``duplicate_distance``: two poses of one model are the same instance
      when their rotations differ by at most this angle and the model's centroid by at most this
      distance (mm);
    - ``ambiguity_margin``, ``ambiguity_shared``: an accepted instance is *ambiguous* when another,
      different pose of the same model (no duplicate) pairs at least ``ambiguity_shared`` of its data
      points with the same data points as the instance and has a support (before the instance claims
      them) within ``ambiguity_margin`` of the instance's: the data do not tell the two poses apart
      (e.g. a block whose distinguishing bore was not seen). The instance then carries the rival.
    """

    angle_tol_deg: float = 10.0
    radius_tol: float = 0.1
    radius_tol_mm: float = 1.0
    spin_steps: int = 24
    degenerate_angle_deg: float = 3.0
    quick_points: int = 32
    quick_neighbourhood: float = 5.0
    quick_min_support: float = 0.3
    max_refine: int = 16
    neighbourhood: float = 3.0
    neighbourhood_start: float = 16.0
    shrink: float = 0.6
    initial_radius: float = 0.3
    max_iterations: int = 30
    converge_mm: float = 1e-6
    min_matched: int = 6
    tukey: bool = True
    polish: bool = True
    polish_mm: float = 0.01
    reverse: bool = True
    min_support: float = 0.5
    occlusion: bool = False
    adjust_min_support: float = 0.45
    max_instances: int = 10
    duplicate_angle_deg: float = 5.0
    duplicate_distance: float = 5.0
    ambiguity_margin: float = 0.05
    ambiguity_shared: float = 0.5

    def check(self) -> None:
        """ValueError naming the first field out of range."""
        positive = ("angle_tol_deg", "radius_tol_mm", "quick_neighbourhood", "neighbourhood",
                    "neighbourhood_start", "initial_radius", "converge_mm", "polish_mm",
                    "duplicate_angle_deg", "duplicate_distance")
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"MatchOptions.{name} must be a positive number, not {v!r}")
        for name in ("spin_steps", "quick_points", "max_refine", "max_iterations", "max_instances"):
            v = getattr(self, name)
            if not (np.isfinite(v) and int(v) == v and v >= 1):
                raise ValueError(f"MatchOptions.{name} must be a positive integer, not {v!r}")
        if self.spin_steps > 360:
            raise ValueError(f"MatchOptions.spin_steps must be at most 360 (1° apart), not {self.spin_steps!r}")
        if not 3 <= self.min_matched:
            raise ValueError(f"MatchOptions.min_matched must be at least 3, not {self.min_matched!r}")
        for name in ("quick_min_support", "min_support", "adjust_min_support", "ambiguity_margin",
                     "ambiguity_shared"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise ValueError(f"MatchOptions.{name} must be in [0, 1], not {v!r}")
        if not (0 < self.shrink <= 1):
            raise ValueError(f"MatchOptions.shrink must be in (0, 1], not {self.shrink!r}")
        if not (0 <= self.radius_tol and 0 <= self.degenerate_angle_deg < 45):
            raise ValueError("MatchOptions.radius_tol must be >= 0 and degenerate_angle_deg in [0, 45)")


@dataclass
class Instance:
    """One recognised object: ``model`` (the model's name) at ``p_world = R_world_model p_model +
    t_world_model``.

    - ``support``: ``matched / (visible − hidden)`` at the final pose;
    - ``matched``: visible model points with a data point within ``neighbourhood``;
    - ``visible``: model points observable from the data's viewpoints at this pose (eq. 3);
    - ``hidden``: visible model points without a data point that lie behind an instance accepted
      before this one (``MatchOptions.occlusion``; 0 from :func:`refine`);
    - ``rms``: root mean square distance (mm) of the matched model points from their nearest data
      points;
    - ``seed``: ``(kind, model feature index, data feature index)``, kind ``"vertex"`` or ``"arc"``,
      indices into ``model.features`` and the data ``Features`` as given (``("", -1, -1)`` when
      :func:`refine` was called without a candidate);
    - ``iterations``: least-squares fits and Gauss-Newton steps done (all stages of :func:`refine`);
    - ``candidates``: candidate transforms generated for this model in this scene (0 from
      :func:`refine` alone);
    - ``rival``: None, or for an ambiguous instance (``MatchOptions.ambiguity_margin``) the best
      other pose of the same model on the same data: ``{"support", "angle_deg", "shift_mm",
      "R_world_model", "t_world_model"}`` (angle between the rotations, distance between the moved
      model centroids).
    """

    model: str
    R_world_model: np.ndarray
    t_world_model: np.ndarray
    support: float
    matched: int
    visible: int
    rms: float
    seed: tuple
    iterations: int
    candidates: int
    rival: dict | None = None
    hidden: int = 0

    @property
    def ambiguous(self) -> bool:
        """Whether another pose of the same model explains the same data about as well (``rival``)."""
        return self.rival is not None


# --------------------------------------------------------------------------- geometry helpers

def _unit_rows(v: np.ndarray) -> tuple:
    """(unit rows, norms) of an (..., 3) array; rows of length 0 stay 0."""
    n = np.linalg.norm(v, axis=-1)
    safe = np.where(n > 0, n, 1.0)
    return v / safe[..., None], n


def rigid_fit(p: np.ndarray, d: np.ndarray, w=None) -> tuple:
    """The rigid transform ``(R, t)`` minimising ``Σ |R p_k + t − d_k|²`` (eq. 4).

    ``p``, ``d``: (r, 3) paired points, r ≥ 3. Closed form of Arun, Huang & Blostein / Kabsch: with
    the centroids removed, ``H = Σ p'_k d'_kᵀ = U S Vᵀ`` and ``R = V diag(1, 1, det(V Uᵀ)) Uᵀ`` (the
    last factor keeps R a rotation when the best orthogonal fit would be a reflection),
    ``t = d̄ − R p̄``; with weights ``w`` (r,) ≥ 0 the sums and centroids are weighted. Returns None
    when the points do not fix a rotation (fewer than 3, or all on one line: second singular value
    below 1e-9 of the first) or are not finite.
    """
    p = np.asarray(p, float).reshape(-1, 3)
    d = np.asarray(d, float).reshape(-1, 3)
    if len(p) < 3 or len(p) != len(d) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(d))):
        return None
    w = np.ones(len(p)) if w is None else np.asarray(w, float).reshape(len(p))
    if not np.all(w >= 0):
        return None
    return _rigid(p, d, w)


_KEEP = np.eye(3)
_FLIP = np.diag([1.0, 1.0, -1.0])


def _rigid(p, d, w):
    """:func:`rigid_fit` of finite (r, 3) pairs, r ≥ 3, with weights ``w`` (r,) ≥ 0 (not checked:
    the adjustment's inner loop)."""
    ws = w.sum()
    if not ws > 0:
        return None
    pc = w @ p / ws
    dc = w @ d / ws
    H = (w[:, None] * (p - pc)).T @ (d - dc)
    U, S, Vt = np.linalg.svd(H)
    if not (np.all(np.isfinite(S)) and S[0] > 0 and S[1] > 1e-9 * S[0]):
        return None
    V = Vt.T
    M = V @ U.T                       # det ±1: its sign cannot flip on round-off
    det = (M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]) - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
           + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))
    R = V @ (_KEEP if det >= 0 else _FLIP) @ U.T
    return R, dc - R @ pc


# --------------------------------------------------------------------------- candidates (§4.1)

def _vertex_frames(vertices) -> tuple:
    """(frames (m, 3, 3) with columns e1, e2, e3; positions (m, 3); angles (m,); usable (m,) bool)
    of vertices: e1 the bisector of u1, u2, e2 along u1 − u2, e3 = e1 × e2."""
    if not vertices:
        return np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, bool)
    p = np.array([v.p for v in vertices], float).reshape(-1, 3)
    u1 = np.array([v.u1 for v in vertices], float).reshape(-1, 3)
    u2 = np.array([v.u2 for v in vertices], float).reshape(-1, 3)
    u1, n1 = _unit_rows(u1)
    u2, n2 = _unit_rows(u2)
    e1, _ = _unit_rows(u1 + u2)
    e2, _ = _unit_rows(u1 - u2)
    e3 = np.cross(e1, e2)
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", u1, u2), -1.0, 1.0))
    ok = (n1 > 0) & (n2 > 0) & np.all(np.isfinite(p), axis=1)
    return np.stack([e1, e2, e3], axis=2), p, ang, ok


def _arc_frames(arcs) -> tuple:
    """(frames (a, 3, 3) columns tangent, centre direction, normal; end points (a, 3); centres (a, 3);
    radii (a,); full (a,) bool; usable (a,) bool)."""
    if not arcs:
        z = np.zeros((0, 3))
        return np.zeros((0, 3, 3)), z, z, np.zeros(0), np.zeros(0, bool), np.zeros(0, bool)
    p = np.array([a.p for a in arcs], float).reshape(-1, 3)
    tan = np.array([a.tangent for a in arcs], float).reshape(-1, 3)
    c = np.array([a.center for a in arcs], float).reshape(-1, 3)
    r = np.array([a.radius for a in arcs], float)
    full = np.array([bool(a.full) for a in arcs])
    e1, nt = _unit_rows(tan)
    to_c = c - p
    to_c = to_c - np.einsum("ij,ij->i", to_c, e1)[:, None] * e1
    e2, nc = _unit_rows(to_c)
    e3 = np.cross(e1, e2)
    ok = (nt > 0) & (nc > 0) & np.isfinite(r) & (r > 0)
    return np.stack([e1, e2, e3], axis=2), p, c, r, full, ok


def candidate_transforms(model_features: Features, data_features: Features, options=None) -> list:
    """Candidate poses of a model from pairs of similar local features (§4.1, eq. 1).

    Returns a list of ``(R, t, seed)``, ``R`` (3, 3) and ``t`` (3,) the pose ``T_world_model`` that
    moves the model feature onto the data feature, ``seed = (kind, model index, data index)``:

    - vertices: for every (model vertex i, data vertex j) with ``|θ_M(i) − θ_D(j)| ≤ angle_tol_deg``
      (θ the angle between the two branches), ``R = F_D F_Mᵀ`` with ``F`` the frame (bisector,
      direction of ``u1 − u2``, their cross product) and ``t = p_D − R p_M``; twice, once with the
      data branches swapped (the branch order is not known; the swap turns the frame half a turn
      about the bisector, a different pose);
    - arcs: for every (model arc, data arc) whose radii agree within ``max(radius_tol · r_M,
      radius_tol_mm)``, the frame (tangent, direction to the centre, normal) of the end points; when
      either arc is a full circle its end point is arbitrary, so the candidate is repeated at
      ``spin_steps`` spins about the data circle's axis, and once more with the model circle's sense
      reversed (tangent and normal negated).

    Vertices within ``degenerate_angle_deg`` of 0° or 180° are skipped. The order is: vertex pairs
    (model index, then data index, then unswapped before swapped), then arc pairs likewise.
    """
    opt = options or MatchOptions()
    out = []
    FM, pM, aM, okM = _vertex_frames(model_features.vertices)
    FD, pD, aD, okD = _vertex_frames(data_features.vertices)
    deg = np.radians(opt.degenerate_angle_deg)
    okM &= (aM > deg) & (aM < np.pi - deg)
    okD &= (aD > deg) & (aD < np.pi - deg)
    if len(FM) and len(FD):
        tol = np.radians(opt.angle_tol_deg)
        ii, jj = np.nonzero((np.abs(aM[:, None] - aD[None, :]) <= tol) & okM[:, None] & okD[None, :])
        swap = np.diag([1.0, -1.0, -1.0])                         # u1 <-> u2 in the data frame
        R0 = np.einsum("kab,kcb->kac", FD[jj], FM[ii])            # F_D F_M^T
        R1 = np.einsum("kab,bd,kcd->kac", FD[jj], swap, FM[ii])
        t0 = pD[jj] - np.einsum("kab,kb->ka", R0, pM[ii])
        t1 = pD[jj] - np.einsum("kab,kb->ka", R1, pM[ii])
        for k in range(len(ii)):
            seed = ("vertex", int(ii[k]), int(jj[k]))
            out.append((R0[k], t0[k], seed))
            out.append((R1[k], t1[k], seed))
    GM, qM, cM, rM, fullM, okaM = _arc_frames(model_features.arcs)
    GD, qD, cD, rD, fullD, okaD = _arc_frames(data_features.arcs)
    flip = np.diag([-1.0, 1.0, -1.0])                               # reverse the circle's sense
    for i in range(len(GM)):
        if not okaM[i]:
            continue
        for j in range(len(GD)):
            if not okaD[j] or abs(rM[i] - rD[j]) > max(opt.radius_tol * rM[i], opt.radius_tol_mm):
                continue
            seed = ("arc", i, j)
            R = GD[j] @ GM[i].T
            if not (fullM[i] or fullD[j]):
                out.append((R, qD[j] - R @ qM[i], seed))
                continue
            axis = GD[j][:, 2]
            for Rm in (R, GD[j] @ flip @ GM[i].T):
                t = qD[j] - Rm @ qM[i]
                for s in range(opt.spin_steps):
                    S = exp_so3(axis * (2.0 * np.pi * s / opt.spin_steps))
                    out.append((S @ Rm, S @ (t - cD[j]) + cD[j], seed))
    return out


# --------------------------------------------------------------------------- fine adjustment (§4.2)

def _polyline_neighbours(data: Boundaries3D) -> tuple:
    """(previous, next) data point index of each row of ``data.points`` along its segment (itself at
    a segment's ends)."""
    seg = data.segment_index
    n = len(seg)
    i = np.arange(n)
    prv = np.where((i > 0) & (np.roll(seg, 1) == seg), i - 1, i)
    nxt = np.where((i < n - 1) & (np.roll(seg, -1) == seg), i + 1, i)
    return prv, nxt


def _feet(q, D, idx, prv, nxt):
    """The foot of each moved model point ``q`` (r, 3) on the data polyline around its nearest data
    point ``idx`` (the two pieces to the previous and next point of the same segment)."""
    a = D[idx]
    best = a
    bd = np.linalg.norm(q - a, axis=1)
    for other in (prv[idx], nxt[idx]):
        b = D[other]
        ab = b - a
        L2 = np.einsum("ij,ij->i", ab, ab)
        s = np.where(L2 > 0, np.einsum("ij,ij->i", q - a, ab) / np.where(L2 > 0, L2, 1.0), 0.0)
        f = a + np.clip(s, 0.0, 1.0)[:, None] * ab
        d = np.linalg.norm(q - f, axis=1)
        closer = d < bd
        best = np.where(closer[:, None], f, best)
        bd = np.where(closer, d, bd)
    return best, bd


def _adjust(model, sel, tree, D, viewpoints, R, t, opt, visible_fn, dip=None):
    """One adjustment (initial or main) on the model points ``sel``: iterate eqs. 2-4 until the pairs
    repeat or the pose moves no point more than ``converge_mm``, with the pairing distance shrinking
    to ``neighbourhood``. Returns (R, t, iterations) or None. ``dip``: None or (support, list): True is
    appended to the list when the support at ``neighbourhood`` falls below that support."""
    P = model.points[sel]
    ones = np.ones(len(P))
    prev_pairs = None
    since = np.inf
    for u in range(opt.max_iterations):
        radius = max(opt.neighbourhood, opt.neighbourhood_start * opt.shrink ** u)
        if since > opt.neighbourhood / 4:       # eq. 3 again once the points have moved a little
            vis, since = visible_fn(model, R, t, viewpoints)[sel], 0.0
        Pv = P[vis]
        if len(Pv) < opt.min_matched:
            return None
        dist, idx = tree.query(Pv @ R.T + t, distance_upper_bound=radius)
        hit = np.isfinite(dist)
        n_hit = int(hit.sum())
        if n_hit < opt.min_matched or (radius <= opt.neighbourhood and n_hit < opt.min_support * len(Pv)):
            return None
        if dip is not None and radius <= opt.neighbourhood and n_hit < dip[0] * len(Pv):
            dip[1].append(True)
        pairs = (np.flatnonzero(vis)[hit], idx[hit])
        w = (1.0 - (dist[hit] / radius) ** 2) ** 2 if (opt.tukey and radius > opt.neighbourhood) else ones[:n_hit]
        step = _moved(P, R, t, _rigid(Pv[hit], D[idx[hit]], w))
        if step is None:
            return None
        R, t, move = step
        since += move
        if radius <= opt.neighbourhood:
            same = prev_pairs is not None and np.array_equal(prev_pairs[0], pairs[0]) \
                and np.array_equal(prev_pairs[1], pairs[1])
            if same or move <= opt.converge_mm:
                return R, t, u + 1
            prev_pairs = pairs
    return None


def _moved(P, R, t, fit):
    """``(R_new, t_new, move)`` of a rigid ``fit`` (None when it failed: None), ``move`` the largest
    displacement (mm) of the model points ``P`` from the pose (R, t) to the new one."""
    if fit is None:
        return None
    R_new, t_new = fit
    return R_new, t_new, float(np.max(np.linalg.norm(P @ (R_new - R).T + (t_new - t), axis=1)))


def _polish(model, tree, poly, viewpoints, R, t, opt, visible_fn, dip=None):
    """The last stage of the main adjustment: each visible model point within ``neighbourhood`` of a
    data point is paired with its foot on the data polyline around that point (not with the sample
    itself), so that the pose can no longer stick at a sampling offset; plain least squares until no
    point moves more than ``polish_mm``. Returns (R, t, iterations) or None."""
    P = model.points
    D = tree.data
    since = np.inf
    for u in range(opt.max_iterations):
        if since > opt.neighbourhood / 4:
            vis, since = visible_fn(model, R, t, viewpoints), 0.0
        q = P[vis] @ R.T + t
        dist, idx = tree.query(q, distance_upper_bound=opt.neighbourhood)
        hit = np.isfinite(dist)
        if int(hit.sum()) < max(opt.min_matched, opt.min_support * len(q)):
            return None
        if dip is not None and int(hit.sum()) < dip[0] * len(q):
            dip[1].append(True)
        feet, _ = _feet(q[hit], D, idx[hit], *poly)
        step = _moved(P, R, t, _rigid(P[vis][hit], feet, np.ones(len(feet))))
        if step is None:
            return None
        R, t, move = step
        since += move
        if move <= opt.polish_mm:
            return R, t, u + 1
    return None


def _model_polyline(model):
    """(previous, next) model point index along each point's edge (itself at an edge's ends)."""
    e = model.edge
    n = len(e)
    i = np.arange(n)
    prv = np.where((i > 0) & (np.roll(e, 1) == e), i - 1, i)
    nxt = np.where((i < n - 1) & (np.roll(e, -1) == e), i + 1, i)
    return prv, nxt


def _reverse(model, D, viewpoints, R, t, opt, visible_fn):
    """The last stage (``reverse``): each data point whose nearest model point (in the model frame)
    is visible and within ``neighbourhood`` is paired with the model's edge line there (the
    direction to the point's neighbours along its edge), and the sum of the squared distances of the
    data points from those lines, weighted by Tukey's biweight at 4.685 robust σ (1.4826 × the
    median distance: data of other objects crossing the edge count nothing), is minimised by
    Gauss-Newton steps on a small rotation about the pairs' centroid and a translation, until no
    model point moves more than ``converge_mm``. The
    noisy side of each pair is the data point, the exact side the model's edge, so the noise
    averages out instead of biasing the pairing. Returns (R, t, iterations) or None."""
    P = model.points
    mtree = cKDTree(P)
    prv, nxt = _model_polyline(model)
    tang, _ = _unit_rows(P[nxt] - P[prv])            # 0 for a lone point: point-to-point there
    for u in range(opt.max_iterations):
        vis = visible_fn(model, R, t, viewpoints)
        dist, idx = mtree.query((D - t) @ R, distance_upper_bound=opt.neighbourhood)
        hit = np.isfinite(dist)
        hit[hit] &= vis[idx[hit]]
        if int(hit.sum()) < opt.min_matched:
            return None
        k = idx[hit]
        q = P[k] @ R.T + t
        e = tang[k] @ R.T
        c = q.mean(axis=0)
        a = q - c
        Pi = np.eye(3) - e[:, :, None] * e[:, None, :]                  # (r, 3, 3)
        B = np.zeros((len(k), 3, 6))
        B[:, :, :3] = -np.cross(a[:, :, None], np.eye(3)[None], axis=1)  # ω × a = −[a]× ω
        B[:, :, 3:] = np.eye(3)
        r0 = q - D[hit]
        rp = np.linalg.norm(np.einsum("rij,rj->ri", Pi, r0), axis=1)
        c_t = max(4.685 * 1.4826 * float(np.median(rp)), 1e-9)       # Tukey's biweight, MAD scale
        wt = np.where(rp < c_t, (1.0 - (rp / c_t) ** 2) ** 2, 0.0)
        if np.count_nonzero(wt) < opt.min_matched:
            return None
        PB = wt[:, None, None] * (Pi @ B)
        H = np.einsum("rij,rik->jk", B, PB)
        g = np.einsum("rij,ri->j", PB, r0)
        H += np.eye(6) * 1e-12 * max(np.trace(H), 1.0)
        try:
            x = np.linalg.solve(H, -g)
        except np.linalg.LinAlgError:
            return None
        w = x[:3]
        S = exp_so3(w)
        R_new = S @ R
        t_new = S @ (t - c) + c + x[3:]
        if not (np.all(np.isfinite(R_new)) and np.all(np.isfinite(t_new))):
            return None
        R, t, move = _moved(P, R, t, (R_new, t_new))
        if move <= opt.converge_mm:
            return R, t, u + 1
    return None


def _evaluate(model, R, t, tree, viewpoints, opt, visible_fn):
    """(visible mask, matched mask over visible, data indices of the matched, distances)."""
    vis = visible_fn(model, R, t, viewpoints)
    dist, idx = tree.query(model.points[vis] @ R.T + t, distance_upper_bound=opt.neighbourhood)
    hit = np.isfinite(dist)
    return vis, hit, idx[hit], dist[hit]


def refine(model: Model, data: Boundaries3D, R, t, seed_point, options=None, tree=None):
    """Verify and adjust one candidate pose (§4.2); an :class:`Instance` or None.

    ``R``, ``t``: the candidate ``T_world_model``; ``seed_point``: the seed feature's position in the
    **model** frame (a vertex's ``p``, an arc's end point); ``tree``: a ``scipy.spatial.cKDTree`` on
    ``data.points`` (built here when None; pass one per scene, built on exactly ``data.points``).

    Stages, each iterated to convergence (``max_iterations`` each):

    1. initial adjustment: the model points within ``initial_radius · model.size`` of
       ``seed_point``; each iteration moves the model points and normals by the current pose
       (eq. 2), keeps those visible from ``data.viewpoints`` (eq. 3), pairs each with its nearest
       data point within the current pairing distance (shrinking from ``neighbourhood_start`` to
       ``neighbourhood``) and fits the rigid transform of the pairs (eq. 4, Tukey-weighted while
       the distance shrinks);
    2. main adjustment: the same with all model points;
    3. polish (``polish``): the targets are the feet of the model points on the data polyline, which
       frees a pose stuck where every model point's nearest sample is one sample along its edge
       (a fixed point of point-pair fitting, seen 2° / 1.2 mm off on the plate with a hole of the
       tests);
    4. point pairs at ``neighbourhood`` again from the polished pose (on noisy data the feet on a
       zigzag polyline are biased; this stage gives back the point-pair accuracy);
    5. reverse (``reverse``): the data points near visible model points against the model's edge
       lines, which removes the bias of picking the nearest of several noisy samples (about 2× less
       pose error on data not sampled at the model's points); when it fails, the pose of stage 4
       stands.

    Returns None when a stage does not converge, when fewer than ``min_matched`` pairs remain, or
    when the support (pairs within ``neighbourhood`` / visible points) is below ``min_support``.
    The returned instance has ``seed = ("", -1, -1)`` and ``candidates = 0`` (:func:`recognize`
    fills them in); ``iterations`` counts the fits of all stages. ValueError when the data points
    are not finite or the tree does not hold them, or for bad options.
    """
    opt = options or MatchOptions()
    opt.check()
    return _refine(model, data, R, t, seed_point, opt, tree, opt.reverse)


def _refine(model, data, R, t, seed_point, opt, tree, reverse, dip=None, visible=None):
    """:func:`refine`, with the reverse stage only when ``reverse``; ``dip`` as in :func:`_adjust`;
    ``visible``: the model's :class:`lp.recognition.models.Visibility` (built here when None)."""
    visible = visible or Visibility(model)
    if tree is None:
        D = _checked_points(data)
        if len(D) == 0:
            return None
        tree = cKDTree(D)
    D = tree.data
    if len(D) != sum(len(s) for s in data.segments):
        raise ValueError(f"the tree holds {len(D)} points, the data {sum(len(s) for s in data.segments)}")
    if len(D) == 0 or len(model.points) == 0:
        return None
    R = np.asarray(R, float).reshape(3, 3)
    t = np.asarray(t, float).reshape(3)
    seed_point = np.asarray(seed_point, float).reshape(3)
    vp = np.asarray(data.viewpoints, float).reshape(-1, 3)
    near = np.linalg.norm(model.points - seed_point, axis=1) <= opt.initial_radius * model.size
    iterations = 0
    for sel in (np.flatnonzero(near), np.arange(len(model.points))):
        res = _adjust(model, sel, tree, D, vp, R, t, opt, visible, dip)
        if res is None:
            return None
        R, t, it = res
        iterations += it
    if opt.polish:
        res = _polish(model, tree, _polyline_neighbours(data), vp, R, t, opt, visible, dip)
        if res is None:
            return None
        R, t, it = res
        iterations += it
        # and point pairs again from there (the feet of a noisy polyline are biased towards it)
        res = _adjust(model, np.arange(len(model.points)), tree, D, vp, R, t,
                      replace(opt, neighbourhood_start=opt.neighbourhood), visible, dip)
        if res is None:
            return None
        R, t, it = res
        iterations += it
    if reverse:
        res = _reverse(model, D, vp, R, t, opt, visible)
        if res is not None:             # otherwise the pose of the point pairs stands
            R, t, it = res
            iterations += it
    return _instance(model, R, t, tree, vp, opt, iterations, (), visible)


def _instance(model, R, t, tree, vp, opt, iterations, hulls=(), visible=None):
    """The :class:`Instance` at (R, t), or None when its support is too small; the unmatched visible
    points behind one of ``hulls`` (:func:`_hull_at`) are hidden (out of the support's denominator)."""
    vis, hit, _, dist = _evaluate(model, R, t, tree, vp, opt, visible or Visibility(model))
    n_vis = int(vis.sum())
    matched = int(hit.sum())
    hidden = 0
    if hulls and matched < n_vis:
        q = model.points[vis][~hit] @ R.T + t
        hidden = int(np.count_nonzero(_hidden(q, vp, hulls, opt.neighbourhood)))
    n_eff = n_vis - hidden
    if n_eff <= 0 or matched < opt.min_matched or matched / n_eff < opt.min_support:
        return None
    return Instance(model=model.name, R_world_model=R, t_world_model=t, support=matched / n_eff,
                    matched=matched, visible=n_vis, rms=float(np.sqrt(np.mean(dist ** 2))),
                    seed=("", -1, -1), iterations=iterations, candidates=0, hidden=hidden)


# --------------------------------------------------------------------------- occlusion by other instances

def _model_hull(model):
    """The convex hull of the model points in the model frame: (facet normals (F, 3), offsets (F,),
    centre (3,), radius) with ``n · p + b ≤ 0`` inside; None when the points span no volume."""
    from scipy.spatial import ConvexHull, QhullError

    P = model.points
    if len(P) < 4:
        return None
    try:
        h = ConvexHull(P)
    except (QhullError, ValueError):
        return None
    c = P[h.vertices].mean(axis=0)
    return h.equations[:, :3].copy(), h.equations[:, 3].copy(), c, float(np.max(np.linalg.norm(P - c, axis=1)))


def _hull_at(hull, R, t):
    """A model hull (:func:`_model_hull`) moved by ``T_world_model`` = (R, t)."""
    N, b, c, rad = hull
    Nw = N @ R.T
    return Nw, b - Nw @ t, R @ c + t, rad


def _hidden(q, viewpoints, hulls, margin) -> np.ndarray:
    """(k,) bool: the points ``q`` (k, 3) whose segment to some viewpoint enters one of the convex
    ``hulls`` (world frame, :func:`_hull_at`) more than ``margin`` before reaching the point."""
    out = np.zeros(len(q), bool)
    for C in viewpoints:
        V = q - C
        L = np.linalg.norm(V, axis=1)
        ok = L > margin
        for N, b, c0, rad in hulls:
            s = np.clip((V @ (c0 - C)) / np.where(ok, L * L, 1.0), 0.0, 1.0)
            near = ok & ~out & (np.linalg.norm(C + s[:, None] * V - c0, axis=1) < rad)
            if not near.any():
                continue
            num = -(N @ C + b)                        # inside: s (n · V) <= num, for every facet
            den = V[near] @ N.T                       # (k', F)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = num[None, :] / den
            s_in = np.max(np.where(den < 0, ratio, -np.inf), axis=1)
            s_out = np.min(np.where(den > 0, ratio, np.inf), axis=1)
            never = np.any((den == 0) & (num[None, :] < 0), axis=1)
            s_max = 1.0 - margin / L[near]
            out[near] = (s_in < s_out) & (s_out > 0) & (s_in < s_max) & ~never
    return out


# --------------------------------------------------------------------------- ranking

def _quick_scores(model, Rs, ts, tree, viewpoints, opt, k):
    """Share of the visible subsample points (``k`` evenly picked model points) of each candidate
    pose with a data point within ``quick_neighbourhood`` (C,); 0 where fewer than 3 are visible."""
    P = len(model.points)
    sub = np.unique(np.round(np.linspace(0, P - 1, min(P, k))).astype(int))
    p = model.points[sub]
    n = model.normals[sub].reshape(-1, 3)
    RT = Rs.transpose(0, 2, 1)
    pw = p @ RT + ts[:, None, :]                                        # (C, k, 3)
    nw = (n @ RT).reshape(len(Rs), len(sub), 2, 3)
    vis = visible_mask(pw, nw, viewpoints)
    dist, _ = tree.query(pw.reshape(-1, 3), distance_upper_bound=opt.quick_neighbourhood)
    hit = np.isfinite(dist).reshape(vis.shape) & vis
    nv = vis.sum(axis=1)
    return np.where(nv >= 3, hit.sum(axis=1) / np.maximum(nv, 1), 0.0)


def _same_pose(R1, t1, R2, t2, centroid, opt) -> bool:
    """Two poses of one model within the duplicate tolerances."""
    c = float(np.clip((np.trace(R1.T @ R2) - 1.0) / 2.0, -1.0, 1.0))
    if np.degrees(np.arccos(c)) > opt.duplicate_angle_deg:
        return False
    return float(np.linalg.norm((R1 - R2) @ centroid + (t1 - t2))) <= opt.duplicate_distance


def _distinct_poses(Rs, ts, order, centroid, opt) -> list:
    """The candidates of ``order`` (best first) that are no pose duplicate of an earlier kept one,
    at most ``max_refine``."""
    cmin = np.cos(np.radians(opt.duplicate_angle_deg))
    cw = Rs @ centroid + ts                                             # (C, 3) moved centroids
    reps = []
    for k in order:
        if reps:
            cos = (np.einsum("kij,ij->k", Rs[reps], Rs[k]) - 1.0) / 2.0
            if np.any((cos >= cmin) & (np.linalg.norm(cw[reps] - cw[k], axis=1) <= opt.duplicate_distance)):
                continue
        reps.append(k)
        if len(reps) == opt.max_refine:
            break
    return reps


def _checked_points(data: Boundaries3D) -> np.ndarray:
    """``data.points``; ValueError naming the first segment with a non-finite point."""
    for i, s in enumerate(data.segments):
        if not np.all(np.isfinite(s)):
            raise ValueError(f"data segment {i} has a non-finite point")
    if not np.all(np.isfinite(data.viewpoints)):
        raise ValueError("a data viewpoint is not finite")
    return data.points


def _canonical_order(items, key) -> list:
    """Indices sorting ``items`` by the float tuple ``key(item)`` (lexicographic, ties by index)."""
    keys = [tuple(float(x) for x in key(it)) for it in items]
    return sorted(range(len(items)), key=lambda i: (keys[i], i))


def _model_search(job) -> list:
    """The candidates of one model, pruned and adjusted (the per-model part of :func:`recognize`, a
    job of its ``pool``): ``job = (model, data, canonical features, options, adjustment options,
    vertex order, arc order)``; returns [(instance, rank, data index of each pair, paired model points
    moved, model centroid, unmatched visible model points moved, whether the support fell below
    ``min_support`` during the adjustment with ``adjust_min_support``)]."""
    model, data, canon, opt, ropt, ov, oa = job
    out = []
    if len(model.points) == 0:
        return out
    tree = cKDTree(data.points)
    vp = np.asarray(data.viewpoints, float).reshape(-1, 3)
    cands = candidate_transforms(model.features, canon, opt)
    if not cands:
        return out
    Rs = np.array([c[0] for c in cands])
    ts = np.array([c[1] for c in cands])
    # two levels: a coarse subsample for all candidates, the full subsample for the survivors
    score = np.zeros(len(cands))
    live = np.flatnonzero(_quick_scores(model, Rs, ts, tree, vp, opt, max(3, opt.quick_points // 4))
                          >= opt.quick_min_support)
    if len(live):
        score[live] = _quick_scores(model, Rs[live], ts[live], tree, vp, opt, opt.quick_points)
    order = sorted(np.flatnonzero(score >= opt.quick_min_support), key=lambda k: (-score[k], k))
    centroid = model.points.mean(axis=0)
    reps = _distinct_poses(Rs, ts, order, centroid, opt)
    mine = []
    visible = Visibility(model)
    for rank, k in enumerate(reps):
        if any(_same_pose(Rs[k], ts[k], I.R_world_model, I.t_world_model, centroid, opt) for I in mine):
            continue                        # would adjust to an instance already found
        kind, i, j = cands[k][2]
        seed_point = model.features.vertices[i].p if kind == "vertex" else model.features.arcs[i].p
        dip = (opt.min_support, [])
        inst = _refine(model, data, Rs[k], ts[k], seed_point, ropt, tree, False, dip, visible)
        if inst is None:
            continue
        j_orig = ov[j] if kind == "vertex" else oa[j]
        inst = replace(inst, seed=(kind, i, j_orig), candidates=len(cands))
        mine.append(inst)
        vis, hit, idx, _ = _evaluate(model, inst.R_world_model, inst.t_world_model, tree, vp, opt, visible)
        moved = model.points[vis][hit] @ inst.R_world_model.T + inst.t_world_model
        unmatched = model.points[vis][~hit] @ inst.R_world_model.T + inst.t_world_model
        out.append((inst, rank, idx, moved, centroid, unmatched, bool(dip[1])))
    return out


def recognize(models, data: Boundaries3D, features: Features, options=None, pool=None) -> list:
    """All instances of ``models`` (list of :class:`Model`) in a scene, best first.

    For each model: the candidates of :func:`candidate_transforms`, scored on a subsample of the
    model points, those below ``quick_min_support`` dropped, pose duplicates merged (best quick score
    kept), the best ``max_refine`` adjusted by :func:`refine`. Then, greedily: every remaining
    instance's support is recounted on the data points not yet claimed (its matched model points
    whose data point is unclaimed / its visible points); among those with a recounted support of at
    least ``min_support`` and at least ``min_matched`` recounted pairs, the best (support, then
    pairs, then lower rms, then model and candidate order) is accepted, claims every data point
    within ``neighbourhood`` of its matched model points, and removes the other instances of the
    same model with a duplicate pose; until ``max_instances`` or no instance qualifies. Then the
    reverse stage of :func:`refine` (``reverse``) for the accepted instances only; they carry the
    figures (support, pairs, rms) at their final pose, not the recount.

    The data features are put in a canonical order (by their coordinates) before matching, so the
    result does not depend on the order of ``features`` or of ``data.segments`` beyond round-off;
    seeds index ``features`` as given. ValueError for bad options or non-finite data points.

    ``pool``: None, or an executor (``concurrent.futures``, e.g. a ``ProcessPoolExecutor`` of 2
    workers) whose ``map`` runs the per-model candidate search and adjustment in parallel; the
    ranking stays in the caller, so the result is the same with or without it.
    """
    opt = options or MatchOptions()
    opt.check()
    D = _checked_points(data)
    for what, items in (("vertex", features.vertices), ("arc", features.arcs)):
        for k, f in enumerate(items):
            vals = [f.p, f.u1, f.u2] if what == "vertex" else [f.p, f.tangent, f.center, f.normal, [f.radius]]
            if not all(np.all(np.isfinite(v)) for v in vals):
                raise ValueError(f"data {what} {k} is not finite")
    if len(D) == 0 or not models:
        return []
    tree = cKDTree(D)
    vp = np.asarray(data.viewpoints, float).reshape(-1, 3)
    ov = _canonical_order(features.vertices, lambda v: (*v.p, *v.u1, *v.u2))
    oa = _canonical_order(features.arcs, lambda a: (*a.p, *a.tangent, *a.center, a.radius))
    canon = Features(vertices=[features.vertices[i] for i in ov], arcs=[features.arcs[i] for i in oa])
    found = []     # (instance, model index, rank among its model's kept candidates, data index of
                   #  each pair, paired model points moved, model centroid, unmatched visible points moved)
    ropt = replace(opt, min_support=min(opt.min_support, opt.adjust_min_support)) if opt.occlusion else opt
    jobs = [(model, data, canon, opt, ropt, ov, oa) for model in models]
    per_model = map(_model_search, jobs) if pool is None else pool.map(_model_search, jobs)
    for mi, rows in enumerate(per_model):
        found += [(inst, mi, rank, idx, moved, centroid, unmatched, low)
                  for inst, rank, idx, moved, centroid, unmatched, low in rows]
    claimed = np.zeros(len(D), bool)
    hidden = [np.zeros(len(f[6]), bool) for f in found]     # unmatched points behind accepted instances
    hull_of = {}
    accepted, accepted_model, hulls = [], [], []              # hulls: of the accepted, in order
    alive = list(range(len(found)))
    while alive and len(accepted) < opt.max_instances:
        best, best_key = None, None
        for a in alive:
            inst, mi, rank, idx, _, _, _, low = found[a]
            m = int(np.count_nonzero(~claimed[idx]))
            n_hid = int(np.count_nonzero(hidden[a]))
            n_eff = inst.visible - n_hid
            if m < opt.min_matched or m < opt.min_support * n_eff or (low and n_hid == 0):
                continue            # (low: kept by the lower adjustment threshold, for hidden points only)
            key = (-(m / inst.visible), -m, inst.rms, mi, rank)   # hidden points excuse, do not rank
            if best_key is None or key < best_key:
                best, best_key = a, key
        if best is None:
            break
        inst, mi, _, idx_best, moved, centroid, _, _ = found[best]
        n_hid = int(np.count_nonzero(hidden[best]))
        inst = replace(inst, rival=_rival(found, alive, best, claimed, centroid, opt), hidden=n_hid,
                       support=inst.matched / (inst.visible - n_hid))
        accepted.append(inst)
        accepted_model.append(mi)
        for lst in tree.query_ball_point(moved, opt.neighbourhood):
            claimed[lst] = True
        alive = [a for a in alive if a != best and not (
            found[a][1] == mi and _same_pose(found[a][0].R_world_model, found[a][0].t_world_model,
                                             inst.R_world_model, inst.t_world_model, centroid, opt))]
        if opt.occlusion:
            if mi not in hull_of:
                hull_of[mi] = _model_hull(models[mi])
            h = None if hull_of[mi] is None else _hull_at(hull_of[mi], inst.R_world_model, inst.t_world_model)
            hulls.append(h)
            if h is not None:
                for a in alive:
                    if len(found[a][6]) and not hidden[a].all():
                        hidden[a] |= _hidden(found[a][6], vp, [h], opt.neighbourhood)
    if not opt.reverse:
        return accepted
    out = []                # the reverse stage for the accepted instances only
    for k, (inst, mi) in enumerate(zip(accepted, accepted_model)):
        model = models[mi]
        visible = Visibility(model)
        res = _reverse(model, D, vp, inst.R_world_model, inst.t_world_model, opt, visible)
        better = None if res is None else _instance(model, res[0], res[1], tree, vp, opt,
                                                    inst.iterations + res[2],
                                                    [h for h in hulls[:k] if h is not None], visible)
        out.append(inst if better is None else replace(better, seed=inst.seed, candidates=inst.candidates,
                                                       rival=inst.rival))
    return out


def _rival(found, alive, best, claimed, centroid, opt):
    """The ``rival`` of :class:`Instance` for the instance ``found[best]`` about to be accepted (the data
    points ``claimed`` so far by better instances): among the other live instances of its model at a
    different pose, the best whose pairs share at least ``ambiguity_shared`` of its data points with the
    instance's and whose support on the unclaimed points is within ``ambiguity_margin``; None if none."""
    inst, mi, _, idx, _, _, _, _ = found[best]
    mine = set(np.asarray(idx)[~claimed[idx]].tolist())
    s_best = len(mine) / inst.visible
    out, out_key = None, None
    for a in alive:
        other, mo, rank, idx_o, _, _, _, _ = found[a]
        if a == best or mo != mi or _same_pose(other.R_world_model, other.t_world_model, inst.R_world_model,
                                               inst.t_world_model, centroid, opt):
            continue
        theirs = np.asarray(idx_o)[~claimed[idx_o]]
        if len(theirs) == 0:
            continue
        shared = np.count_nonzero(np.isin(theirs, list(mine))) / len(theirs)
        s_o = len(theirs) / other.visible
        if shared < opt.ambiguity_shared or s_o < s_best - opt.ambiguity_margin:
            continue
        key = (-s_o, rank)
        if out_key is None or key < out_key:
            c = float(np.clip((np.trace(other.R_world_model.T @ inst.R_world_model) - 1.0) / 2.0, -1.0, 1.0))
            shift = (other.R_world_model - inst.R_world_model) @ centroid + (other.t_world_model - inst.t_world_model)
            out, out_key = {"support": float(s_o), "angle_deg": float(np.degrees(np.arccos(c))),
                            "shift_mm": float(np.linalg.norm(shift)),
                            "R_world_model": other.R_world_model.copy(),
                            "t_world_model": other.t_world_model.copy()}, key
    return out
