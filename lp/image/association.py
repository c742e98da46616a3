"""Model-guided association of image edges to the features of a CAD part (moving-edges style).

Given a camera and the part at its current values, every visible edge and outline is projected
(:func:`lp.primitives.visibility.visible_samples`: exact hidden-line removal) and sampled about
``spacing_px`` apart. At each sample the image is searched along the projected normal, within
± ``range_px``, for the best edge response:

- ``edge_model="step"`` (photographs, shaded renderings): the directional derivative ``∇I·n`` of the
  image (derivative-of-Gaussian filters of :mod:`lp.image.features`), its absolute value (either polarity);
  the gradient must point within ``max_angle_deg`` of the normal;
- ``edge_model="ridge"`` (line drawings): the curvature across, ``|nᵀ H n|`` (Hessian of the image).

Local maxima of the response along the normal above ``threshold`` × its noise σ are candidates; the
strongest is kept and refined to subpixel by a parabola through it and its two neighbours (1 px
apart). A sample is **rejected** when

- another visible feature projects within ``min_separation_px`` of it (*crowded*: two features too
  close to tell apart, e.g. near a vertex or where a rim runs into an outline); other features
  crossing the normal further away cut the search window half-way to them;
- a second candidate reaches ``ambiguity_ratio`` of the best (*ambiguous*);
- no candidate passes the threshold or the orientation test (*no edge*);
- (:mod:`lp.image.measure`'s correction by synthesis) the correction depends on the unknown background
  under the blurred outline by more than a fraction of the point's σ (*background*);
- (:mod:`lp.image.measure`) it lies next to an edge or outline of a leaf that the image shows nowhere near
  its model (*near a lost leaf*);
- (:mod:`lp.image.measure`) its edge lies on the surfaces of a leaf its curve does not involve, so that it
  is that leaf's edge too (*shared by two leaves*: a frustum standing on a cylinder of its radius).

Every found point gets an a priori σ (px, across the edge) by linear propagation of the image noise
(σ of the gray levels, measured with :func:`lp.image.features.estimate_noise` unless given) through the
filters, the bilinear interpolation and the parabola: the offset is a function of three responses,
each a linear combination of pixels, so its variance is σ_n² ‖Σ_k ∂δ/∂r_k w_k‖² with w_k the pixel
weights of response k. This is the edge-localisation noise the adjustment's σ0 is compared with.
Along the curve the position of a point is free (its latent t absorbs it), so the σ is used for both
image coordinates.

:func:`associate` returns a :class:`ViewAssociation` (one :class:`FeatureTrack` per visible feature)
whose :meth:`~ViewAssociation.observations` are :class:`lp.observations.CurvePoints` with their t
started at the model sample's t. :mod:`lp.image.measure` iterates association and adjustment.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from lp.image.features import GradientFilter, as_gray, bilinear, estimate_noise, gradient, hessian, parabola_peak
from lp.observations import CurvePoints

__all__ = ["AssociationOptions", "ImageEvidence", "search", "visible", "FeatureTrack", "ViewAssociation", "associate",
           "extend_features", "STATUS", "FOUND", "CROWDED", "NO_EDGE", "AMBIGUOUS", "OUTSIDE", "BACKGROUND",
           "NEAR_LOST", "SHARED"]

#: σ of the rounding of gray levels to integers (1/√12): the floor of the measured image noise.
QUANTISATION_NOISE = 1.0 / np.sqrt(12.0)

FOUND, CROWDED, NO_EDGE, AMBIGUOUS, OUTSIDE, BACKGROUND, NEAR_LOST, SHARED = 0, 1, 2, 3, 4, 5, 6, 7
STATUS = {FOUND: "found", CROWDED: "crowded", NO_EDGE: "no edge", AMBIGUOUS: "ambiguous", OUTSIDE: "outside",
          BACKGROUND: "background", NEAR_LOST: "near a lost leaf", SHARED: "shared by two leaves"}


@dataclass
class AssociationOptions:
    """Settings of the edge search (see the module docstring).

    ``range_px``: search half-width along the normal; ``spacing_px``: sample spacing along the
    projected curves (default: twice the filter's support, so that neighbouring points have
    independent noise); ``sigma``: filter scale (px); ``edge_model``: "step" or "ridge";
    ``min_separation_px``; ``ambiguity_ratio``; ``max_angle_deg``; ``threshold`` (× response noise σ);
    ``keep_threshold``: the fraction of ``threshold`` down to which a point found in an earlier round
    (``accept`` of :func:`search`) is kept (hysteresis: a peak at the threshold does not come and go
    with the model's small moves), and with the orientation test widened to ``keep_angle_deg``;
    ``noise_gray``: image noise σ (default: measured); ``sigma_floor_px``: added in quadrature to every
    point's σ (model errors: rendering, shading); ``min_points``: fewest found points for a feature to
    become an observation in a view; ``check_rays``: the second visibility test of visible_samples.
    """

    range_px: float = 10.0
    spacing_px: float | None = None
    sigma: float = 1.0
    edge_model: str = "step"
    min_separation_px: float = 3.0
    ambiguity_ratio: float = 0.7
    max_angle_deg: float = 30.0
    threshold: float = 6.0
    keep_threshold: float = 0.75
    keep_angle_deg: float = 45.0
    noise_gray: float | None = None
    sigma_floor_px: float = 0.0
    min_points: int = 4
    check_rays: bool = True

    def __post_init__(self):
        if self.edge_model not in ("step", "ridge"):
            raise ValueError(f"edge_model must be 'step' or 'ridge', not {self.edge_model!r}")
        if not (self.range_px > 0):
            raise ValueError("range_px must be positive")

    @property
    def spacing(self) -> float:
        """The sample spacing (px) along the projected curves: ``spacing_px`` or its default."""
        if self.spacing_px is not None:
            return float(self.spacing_px)
        return float(max(4.0, 2 * GradientFilter(self.sigma).radius + 2))


class ImageEvidence:
    """One image prepared for the search: gray levels, filtered derivatives, noise σ.

    ``noise_gray`` (gray levels) is measured with :func:`lp.image.features.estimate_noise` unless given.
    """

    def __init__(self, image, sigma: float = 1.0, edge_model: str = "step", noise_gray: float | None = None,
                 name: str = ""):
        self.gray = as_gray(image)
        self.H, self.W = self.gray.shape
        self.sigma = float(sigma)
        self.edge_model = edge_model
        self.name = name
        self.filter = GradientFilter(sigma)
        # at least the quantisation noise of integer gray levels (1/√12)
        self.noise_gray = float(max(estimate_noise(self.gray), QUANTISATION_NOISE) if noise_gray is None else noise_gray)
        if edge_model == "step":
            self.gu, self.gv = gradient(self.gray, sigma)
        else:
            self.huu, self.huv, self.hvv = hessian(self.gray, sigma)
        g, d, d2 = self.filter.kernels()
        if edge_model == "step":
            self._k = (np.outer(g, d), np.outer(d, g))  # [row (v), column (u)]: K_u, K_v
        else:
            self._k = (np.outer(g, d2), np.outer(d, d), np.outer(d2, g))  # K_uu, K_uv, K_vv

    def response(self, u, v, nu, nv):
        """(signed response, orientation cosine) at points (u, v) for unit normals (nu, nv)."""
        if self.edge_model == "step":
            gu, gv = bilinear(self.gu, u, v), bilinear(self.gv, u, v)
            r = gu * nu + gv * nv
            m = np.hypot(gu, gv)
            with np.errstate(invalid="ignore", divide="ignore"):
                cosang = np.where(m > 0, np.abs(r) / m, 0.0)
            return r, cosang
        huu, huv, hvv = bilinear(self.huu, u, v), bilinear(self.huv, u, v), bilinear(self.hvv, u, v)
        r = -(huu * nu * nu + 2 * huv * nu * nv + hvv * nv * nv)
        return r, np.ones_like(r)

    def response_noise(self) -> float:
        """σ of the response at one point from white image noise of σ ``noise_gray``."""
        w = self._kernel_2d(np.array([1.0]), np.array([0.0]))[0]
        return float(self.noise_gray * np.sqrt(np.sum(w * w)))

    def _kernel_2d(self, nu, nv):
        """Correlation kernels (N, K, K) of the response for normals (nu, nv)."""
        if self.edge_model == "step":
            Ku, Kv = self._k
            return nu[:, None, None] * Ku + nv[:, None, None] * Kv
        Kuu, Kuv, Kvv = self._k
        return -((nu * nu)[:, None, None] * Kuu + (2 * nu * nv)[:, None, None] * Kuv + (nv * nv)[:, None, None] * Kvv)

    def offset_sigma(self, x0, n, sign, a, b, c) -> np.ndarray:
        """σ (px) of the subpixel offset of peaks at points x0 (N, 2) (the peak's sample), normals n,
        response sign and the three absolute responses a, b, c (at x0 − n, x0, x0 + n)."""
        N = len(x0)
        if N == 0:
            return np.zeros(0)
        D = a - 2 * b + c
        D = np.where(np.abs(D) > 1e-300, D, -1e-300)
        coef = np.stack([(c - b), (a - c), (b - a)], 1) / (D * D)[:, None] * sign[:, None]  # ∂δ/∂r_j
        K = self._kernel_2d(n[:, 0], n[:, 1])
        r = self.filter.radius
        k = 2 * r + 1
        S = 2 * r + 4
        base = np.floor(x0).astype(np.int64) - (r + 1)  # patch origin (u, v)
        patch = np.zeros((N, S * S))
        rows = np.arange(N)[:, None, None]
        ky, kx = np.mgrid[0:k, 0:k]
        for j, step in enumerate((-1.0, 0.0, 1.0)):
            x = x0 + step * n
            f = np.floor(x).astype(np.int64)
            fr = x - f
            for du in (0, 1):
                for dv in (0, 1):
                    bw = (fr[:, 0] if du else 1 - fr[:, 0]) * (fr[:, 1] if dv else 1 - fr[:, 1])
                    # the pixel at the corner; the kernel's element (ky, kx) weights pixel corner + (kx − r, ky − r)
                    ou = f[:, 0] + du - r - base[:, 0]
                    ov = f[:, 1] + dv - r - base[:, 1]
                    idx = (ov[:, None, None] + ky[None]) * S + (ou[:, None, None] + kx[None])
                    np.add.at(patch, (np.broadcast_to(rows, idx.shape), idx),
                              (coef[:, j] * bw)[:, None, None] * K)
        return self.noise_gray * np.sqrt(np.sum(patch * patch, axis=1))


@dataclass
class FeatureTrack:
    """One feature (edge or outline) in one view: the model samples and what the search found.

    ``t``, ``q_model``, ``normal``: the samples' curve parameters, projected positions and unit
    normals; ``status`` per sample (:data:`STATUS`); ``q`` found points (NaN where none), ``offset``
    along the normal (px), ``strength`` (|response|), ``sigma_px`` a priori σ of the found points;
    ``q_image`` the found points as the search gave them (``q`` may be corrected afterwards, e.g. by
    :mod:`lp.image.measure`'s synthesis correction).
    """

    key: str
    label: str
    kind: str
    curve: object
    t: np.ndarray
    q_model: np.ndarray
    normal: np.ndarray
    status: np.ndarray = None
    q: np.ndarray = None
    offset: np.ndarray = None
    strength: np.ndarray = None
    sigma_px: np.ndarray = None
    q_image: np.ndarray = None

    @property
    def found(self) -> np.ndarray:
        """Per sample: an edge point was found."""
        return self.status == FOUND

    def counts(self) -> dict:
        """{status name: number of samples} of this track."""
        return {STATUS[k]: int(np.sum(self.status == k)) for k in STATUS}


@dataclass
class ViewAssociation:
    """The association in one view: ``tracks``, the image's ``noise_gray``, the ``range_px`` used,
    ``camera`` (lp Camera) and ``name``."""

    name: str
    camera: object
    tracks: list
    noise_gray: float
    range_px: float
    options: AssociationOptions = field(repr=False, default=None)

    def counts(self) -> dict:
        """{status name: number of samples} over all tracks of this view."""
        out = {v: 0 for v in STATUS.values()}
        for tr in self.tracks:
            for k, n in tr.counts().items():
                out[k] += n
        return out

    def anchors(self) -> dict:
        """{track key: sample t} of this association (to reuse the samples in the next round)."""
        return {tr.key: tr.t.copy() for tr in self.tracks}

    def statuses(self) -> dict:
        """{track key: status per sample} (to keep the decisions in the next round)."""
        return {tr.key: tr.status.copy() for tr in self.tracks}

    def positions(self) -> dict:
        """{track key: found image point per sample (NaN where none)} (to track the same edges in the
        next round)."""
        return {tr.key: (tr.q_image if tr.q_image is not None else tr.q).copy() for tr in self.tracks}

    @property
    def n_found(self) -> int:
        """Found points over all tracks."""
        return int(sum(tr.found.sum() for tr in self.tracks))

    def observations(self, view, min_points: int | None = None):
        """``(CurvePoints list, [(track, sample indices)])`` of the tracks with at least ``min_points``
        found points (default: the options')."""
        mp = self.options.min_points if min_points is None else min_points
        obs, where = [], []
        for tr in self.tracks:
            idx = np.flatnonzero(tr.found)
            if len(idx) < max(mp, 1):
                continue
            obs.append(CurvePoints(view, tr.curve, tr.q[idx], tr.sigma_px[idx], label=f"{tr.label} in {self.name}",
                                   t0=tr.t[idx]))
            where.append((tr, idx))
        return obs, where


# ================================================================================================


def _points(curve, vals, t, C):
    t = np.asarray(t, float)
    if hasattr(curve, "points_np"):
        return curve.points_np(vals, t, C if curve.view_dependent else None)
    return curve.points(vals, t, C if curve.view_dependent else None)


def _normals(camera, curve, vals, t, C):
    """Unit normals (N, 2) of the projected curve at parameters t (central differences)."""
    if len(t) == 0:
        return np.zeros((0, 2))
    ts = np.sort(t)
    step = np.median(np.diff(ts)) if len(ts) > 1 else 0.0
    h = 1e-3 * step if step > 0 else 1e-6 * max(1.0, float(np.abs(t).max()))
    qa = camera.project(_points(curve, vals, t - h, C))
    qb = camera.project(_points(curve, vals, t + h, C))
    tang = qb - qa
    tang /= np.maximum(np.linalg.norm(tang, axis=1), 1e-300)[:, None]
    return np.stack([-tang[:, 1], tang[:, 0]], 1)


def extend_features(features, margin: float = 0.1, values=None):
    """Copies of edge features with open t-ranges extended by ``margin`` × their span on both sides
    (where the curve stays defined), so that the features identified once keep covering their edges
    while the part's values change; the hidden-line removal of the current shape clips them."""
    out = []
    for f in features:
        if f.closed:
            out.append(f)
            continue
        lo, hi = f.t_range
        span = hi - lo
        vals = f.curve_values if values is None else [values[v] for v in f.curve.vars]
        new = [lo, hi]
        for k, direction in ((0, -1.0), (1, 1.0)):
            m = margin
            while m > 1e-3:
                tt = new[k] + direction * m * span
                try:
                    p = _points(f.curve, vals, np.array([tt]), None)
                except Exception:
                    p = np.full((1, 3), np.nan)
                if np.all(np.isfinite(p)):
                    new[k] = tt
                    break
                m *= 0.5
        out.append(replace(f, t_range=(new[0], new[1])))
    return out


def _densify(q, t, spacing):
    """Points every ≤ 1 px along the runs of consecutive samples (sorted by t) closer than 2.5 × spacing."""
    if len(q) == 0:
        return np.zeros((0, 2))
    o = np.argsort(t)
    q = q[o]
    out = [q]
    if len(q) > 1:
        d = np.linalg.norm(np.diff(q, axis=0), axis=1)
        for i in np.flatnonzero(d < 2.5 * spacing):
            k = int(np.ceil(d[i]))
            if k > 1:
                s = (np.arange(1, k) / k)[:, None]
                out.append(q[i] + s * (q[i + 1] - q[i]))
    return np.concatenate(out)


def _tracks_from_visibility(vis, camera, values):
    C = camera.pose.C_world
    tracks = []
    for fs in vis.edges:
        if len(fs.t) == 0:
            continue
        f = fs.feature
        vals = [values[v] for v in f.curve.vars] if values is not None else f.curve_values
        n = _normals(camera, f.curve, vals, fs.t, C)
        tracks.append(FeatureTrack(f.label, f.label, "edge", f.curve, np.asarray(fs.t, float), np.asarray(fs.q, float), n))
    merged = {}
    for o in vis.outlines:
        if o.curve is None or o.t is None or len(o.q) == 0:
            continue
        key = f"outline: {o.curve.name}"
        merged.setdefault(key, (o.curve, [], []))
        merged[key][1].append(np.asarray(o.t, float))
        merged[key][2].append(np.asarray(o.q, float))
    for key, (curve, ts, qs) in merged.items():
        t = np.concatenate(ts)
        vals = [values[v] for v in curve.vars]
        q = camera.project(_points(curve, vals, t, C))
        n = _normals(camera, curve, vals, t, C)
        tracks.append(FeatureTrack(key, key, "outline", curve, t, q, n))
    return tracks


def search(ev: ImageEvidence, q0, n, lo=None, hi=None, options: AssociationOptions | None = None, crowded=None,
           accept=None, near=None):
    """The 1-D edge search at points ``q0`` (M, 2) along unit normals ``n`` (M, 2), within the offsets
    [lo, hi] (px; default ± range_px). Returns ``(status, q, offset, strength, sigma_px)`` per point
    (NaN where nothing was found); ``crowded`` (M,) bool marks points rejected beforehand; ``accept``
    (M,) bool: points whose best peak is taken even when ambiguous or crowded (decided earlier);
    ``near`` (M,) offsets (px, NaN for none): take the candidate peak nearest to it instead of the
    strongest (the edge a point was found on in an earlier round: it keeps tracking the same edge);
    with ``accept`` too, such a point is searched at least 1 px either side of ``near`` even where
    another feature cuts the window, and kept down to ``keep_threshold`` × the threshold and up to
    ``keep_angle_deg`` off the normal.
    """
    opt = options or AssociationOptions()
    q0 = np.asarray(q0, float).reshape(-1, 2)
    n = np.asarray(n, float).reshape(-1, 2)
    M = len(q0)
    R = float(opt.range_px)
    lo = np.full(M, -R) if lo is None else np.maximum(np.asarray(lo, float), -R)
    hi = np.full(M, R) if hi is None else np.minimum(np.asarray(hi, float), R)
    crowded = np.zeros(M, bool) if crowded is None else np.asarray(crowded, bool)
    if near is not None and accept is not None:  # a tracked point keeps its edge: ±1 px of it stays in the window
        nr = np.asarray(near, float)
        tracked = np.asarray(accept, bool) & np.isfinite(nr)
        lo = np.where(tracked, np.maximum(np.minimum(lo, nr - 1.0), -R), lo)
        hi = np.where(tracked, np.minimum(np.maximum(hi, nr + 1.0), R), hi)
    status = np.full(M, NO_EDGE)
    margin = ev.filter.radius + 2
    cos_min = np.cos(np.radians(opt.max_angle_deg))
    thr = opt.threshold * ev.response_noise()
    steps = np.arange(-int(np.ceil(R)) - 1, int(np.ceil(R)) + 2, dtype=float)
    # the response along the normal, 1 px steps
    U = q0[:, 0:1] + steps[None, :] * n[:, 0:1]
    V = q0[:, 1:2] + steps[None, :] * n[:, 1:2]
    nu = np.broadcast_to(n[:, 0:1], U.shape)
    nv = np.broadcast_to(n[:, 1:2], U.shape)
    r, cosang = ev.response(U.ravel(), V.ravel(), nu.ravel(), nv.ravel())
    r, cosang = r.reshape(U.shape), cosang.reshape(U.shape)
    inside = (U >= margin) & (U <= ev.W - 1 - margin) & (V >= margin) & (V <= ev.H - 1 - margin)
    a = np.abs(r)
    window = (steps[None, :] >= lo[:, None] - 1e-9) & (steps[None, :] <= hi[:, None] + 1e-9) & inside
    peak = np.zeros_like(window)
    peak[:, 1:-1] = (a[:, 1:-1] > a[:, :-2]) & (a[:, 1:-1] >= a[:, 2:]) & window[:, 1:-1]
    if accept is not None:  # hysteresis: a point found before is kept down to keep_threshold × thr
        acc = np.asarray(accept, bool)
        thr = np.where(acc, opt.keep_threshold * thr, thr)[:, None]
        cos_min = np.where(acc, np.cos(np.radians(opt.keep_angle_deg)), cos_min)[:, None]
    peak &= (a >= thr) & (cosang >= cos_min)
    cand = np.where(peak, a, -np.inf)
    best = np.argmax(cand, axis=1)
    if near is not None:
        near = np.asarray(near, float)
        track = np.isfinite(near) & np.isfinite(cand).any(axis=1)
        if track.any():
            dist = np.where(np.isfinite(cand[track]), np.abs(steps[None, :] - near[track, None]), np.inf)
            best[track] = np.argmin(dist, axis=1)
    bval = cand[np.arange(M), best]
    has = np.isfinite(bval)
    second = cand.copy()
    if ev.edge_model == "ridge":  # the side lobes of a line's curvature have the other sign: not a second line
        bsign = np.sign(r[np.arange(M), best])
        second[np.sign(r) != bsign[:, None]] = -np.inf
    second[np.arange(M), best] = -np.inf
    # neighbours of the best peak are not a second edge
    for dk in (-1, 1):
        j = np.clip(best + dk, 0, len(steps) - 1)
        second[np.arange(M), j] = -np.inf
    sval = second.max(axis=1)
    ambiguous = has & (sval >= opt.ambiguity_ratio * bval)
    outside = ~inside[:, len(steps) // 2]
    status[has] = FOUND
    status[ambiguous] = AMBIGUOUS
    status[crowded] = CROWDED
    if accept is not None:
        status[np.asarray(accept, bool) & has] = FOUND
    status[outside] = OUTSIDE
    ok = status == FOUND
    q = np.full((M, 2), np.nan)
    off = np.full(M, np.nan)
    sig = np.full(M, np.nan)
    strength = np.where(has, bval, 0.0)
    if ok.any():
        i = np.flatnonzero(ok)
        b = best[i]
        am, a0, ap = a[i, b - 1], a[i, b], a[i, b + 1]
        delta, _ = parabola_peak(am, a0, ap)
        s = steps[b] + delta
        sign = np.sign(r[i, b])
        x_peak = q0[i] + steps[b][:, None] * n[i]
        off[i] = s
        q[i] = q0[i] + s[:, None] * n[i]
        sig[i] = np.sqrt(ev.offset_sigma(x_peak, n[i], sign, am, a0, ap) ** 2 + opt.sigma_floor_px**2)
        bad = ~np.isfinite(sig[i]) | (sig[i] <= 0)
        status[i[bad]] = NO_EDGE
    return status, q, off, strength, sig


def _plausible(feature, camera, values, factor: float = 20.0) -> bool:
    """False for a feature whose projection is absurdly long (more than ``factor`` image diagonals:
    a diverged curve) or undefined, which would give millions of samples."""
    I = camera.intrinsics
    diag = float(np.hypot(I.width or 2 * I.cx, I.height or 2 * I.cy))
    try:
        t = np.linspace(feature.t_range[0], feature.t_range[1], 64)
        with np.errstate(invalid="ignore"):  # NaN where the edge's t-range leaves the curve's domain at these values
            P = _points(feature.curve, [values[v] for v in feature.curve.vars], t, None)
        z = camera.pose.to_cam(P)[:, 2]
        P = P[(z > 0) & np.all(np.isfinite(P), axis=1)]  # in front of the camera, and on the curve
        if len(P) < 2:
            return True
        q = camera.project(P)
    except Exception:
        return False
    L = float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)))
    return bool(np.isfinite(L) and L <= factor * diag)


def visible(part, features, camera, spacing_px: float, values, check_rays: bool = True):
    """:func:`lp.primitives.visibility.visible_samples` of the part built with ``values``, with the outlines of
    *every* solid of the part (visible_samples only knows the solids the edge features use: a sphere
    alone has no edge)."""
    from lp.primitives import cad, visibility

    shape = cad.build_solid(part, values)
    features = [f for f in features if _plausible(f, camera, values)]
    vis = visibility.visible_samples(shape, features, camera, spacing_px, values=values, check_rays=check_rays)
    known = {id(v) for f in features for v in f.curve.vars}
    owners = [(v, np.asarray(x, float)) for v, x in values.items() if hasattr(v, "outlines")]
    if vis.hlr.outline_visible and any(id(v) not in known for v, _ in owners):
        rays = cad.RayCaster(shape) if check_rays else None
        vis.outlines = visibility.outline_samples(vis.hlr, camera, owners, spacing_px, shape, rays, 0.5)
    return vis


def _anchored(tr: FeatureTrack, t_anchor, camera, values, spacing):
    """The track re-sampled at the anchor parameters that fall within its current visible runs."""
    if t_anchor is None or len(tr.t) == 0:
        return tr
    o = np.argsort(tr.t)
    t, q = tr.t[o], tr.q_model[o]
    runs = np.split(np.arange(len(t)), np.flatnonzero(np.linalg.norm(np.diff(q, axis=0), axis=1) > 2.5 * spacing) + 1)
    keep = np.zeros(len(t_anchor), bool)
    for r in runs:
        lo, hi = t[r[0]], t[r[-1]]
        pad = 0.5 * (hi - lo) / max(len(r) - 1, 1) if len(r) > 1 else 0.0
        keep |= (t_anchor >= lo - pad) & (t_anchor <= hi + pad)
    ta = np.asarray(t_anchor, float)[keep]
    C = camera.pose.C_world
    vals = [values[v] for v in tr.curve.vars]
    qa = camera.project(_points(tr.curve, vals, ta, C)) if len(ta) else np.zeros((0, 2))
    na = _normals(camera, tr.curve, vals, ta, C) if len(ta) else np.zeros((0, 2))
    out = FeatureTrack(tr.key, tr.label, tr.kind, tr.curve, ta, qa, na)
    out._anchor_index = np.flatnonzero(keep)
    return out


def associate(image, camera, part, values, features, options: AssociationOptions | None = None,
              name: str | None = None, visibility=None, anchors: dict | None = None,
              statuses: dict | None = None, positions: dict | None = None) -> ViewAssociation:
    """Search the image for the visible edges and outlines of ``part`` at ``values`` seen by ``camera``.

    ``image``: an array or an :class:`ImageEvidence` (reuse it across rounds); ``features``: edge
    features (:func:`lp.primitives.cad.identify_edges`, typically :func:`extend_features` of those of the
    initial values); ``values``: the part's solid variables (:class:`lp.variables.Values`);
    ``visibility``: a ready :func:`lp.primitives.visibility.visible_samples` result (computed here otherwise);
    ``anchors``: {track key: t} sample parameters to reuse (those of an earlier round,
    :meth:`ViewAssociation.anchors`): the samples then stay on the same points of the curves while the
    model converges (and on the same image noise), as long as they are still visible;
    ``statuses``: {track key: status per anchor} (:meth:`ViewAssociation.statuses`): with anchors, the
    earlier decisions stand (a sample rejected as crowded or ambiguous stays rejected, one found is
    kept whenever it has a peak), so that the association cannot cycle between near-equivalent choices;
    ``positions``: {track key: found point per anchor} (:meth:`ViewAssociation.positions`): with
    anchors, a sample found before takes the candidate peak nearest to where it was found (it keeps
    tracking the same image edge instead of jumping between two of similar strength).
    """
    opt = options or AssociationOptions()
    ev = image if isinstance(image, ImageEvidence) else ImageEvidence(image, opt.sigma, opt.edge_model, opt.noise_gray)
    if ev.edge_model != opt.edge_model or abs(ev.sigma - opt.sigma) > 1e-12:
        raise ValueError("the ImageEvidence was prepared with another edge model or filter scale")
    spacing = opt.spacing
    if visibility is None:
        visibility = visible(part, features, camera, spacing, values, opt.check_rays)
    tracks = _tracks_from_visibility(visibility, camera, values)
    if anchors:
        tracks = [_anchored(tr, anchors.get(tr.key), camera, values, spacing) for tr in tracks]
        tracks = [tr for tr in tracks if len(tr.t)]
    prev, prev_q = {}, {}
    if anchors and (statuses or positions):
        for tr in tracks:
            if getattr(tr, "_anchor_index", None) is None:
                continue
            st = (statuses or {}).get(tr.key)
            if st is not None:
                prev[tr.key] = np.asarray(st)[tr._anchor_index]
            pq = (positions or {}).get(tr.key)
            if pq is not None:
                prev_q[tr.key] = np.asarray(pq, float).reshape(-1, 2)[tr._anchor_index]
    dense = [_densify(tr.q_model, tr.t, spacing) for tr in tracks]
    owner = np.concatenate([np.full(len(d), k) for k, d in enumerate(dense)]) if dense else np.zeros(0, int)
    dense_all = np.concatenate(dense) if dense else np.zeros((0, 2))
    R = float(opt.range_px)
    for k, tr in enumerate(tracks):
        M = len(tr.t)
        q0, n = tr.q_model, tr.normal
        tang = np.stack([n[:, 1], -n[:, 0]], 1)
        lo = np.full(M, -R)
        hi = np.full(M, R)
        others = dense_all[owner != k]
        crowded = np.zeros(M, bool)
        if len(others):
            for a in range(0, M, 256):
                sl = slice(a, a + 256)
                w = others[None, :, :] - q0[sl, None, :]
                dist = np.linalg.norm(w, axis=2)
                crowded[sl] = dist.min(axis=1) < opt.min_separation_px
                along = np.abs(np.einsum("nmk,nk->nm", w, tang[sl]))
                across = np.einsum("nmk,nk->nm", w, n[sl])
                block = along < 1.5
                pos = np.where(block & (across > 0), across, np.inf).min(axis=1)
                neg = np.where(block & (across < 0), across, -np.inf).max(axis=1)
                hi[sl] = np.minimum(hi[sl], 0.5 * pos)
                lo[sl] = np.maximum(lo[sl], 0.5 * neg)
        before = prev.get(tr.key)
        accept = None if before is None else before == FOUND
        near = None
        if tr.key in prev_q:
            near = np.einsum("nk,nk->n", prev_q[tr.key] - q0, n)  # NaN where it was not found
        status, q, off, strength, sig = search(ev, q0, n, lo, hi, opt, crowded, accept, near)
        if before is not None:  # decisions of the previous round stand: rejected samples stay rejected
            status = np.where(before == FOUND, status, before)
            q[status != FOUND] = np.nan
        tr.status, tr.q, tr.offset, tr.strength, tr.sigma_px = status, q, off, strength, sig
        tr.q_image = q.copy()
    return ViewAssociation(name or getattr(camera, "name", "view"), camera, tracks, ev.noise_gray, R, opt)
