"""Visible samples of a part's curves in one camera (docs/primitives.md, "Visible samples").

One sampler, :func:`sample_curve`, places samples along the projection of a curve and tests each:
in front of the camera, inside the image (``margin_px`` from its border), near a visible piece of
OpenCascade's hidden-line removal (:func:`lp.primitives.cad.hlr`), not occluded (the exact ray test
:class:`lp.primitives.cad.RayCaster`). How the samples are placed is its ``placement`` argument
(:data:`PLACEMENTS`). Two part-level entry points use it:

- :func:`visible_samples` (placement ``"fit"``): ``lp adjust``'s ``[simulate]``
  (:func:`lp.scene.parts.simulate_parts`), association (:func:`lp.image.association.visible`) and
  the Table 11 experiment; its outlines are OpenCascade's visible outline polylines, sampled and
  matched to the solids' outline curves (:func:`outline_samples`);
- :func:`part_visibility` (placement ``"exact"``): ``lp simulate`` (:func:`lp.sim.part.sample_visible`)
  and the renderer's edge images (:mod:`lp.sim.render`); its outlines are the solids' own outline
  curves (:mod:`lp.primitives.outlines`), tested against HLR's visible outlines.

The Zhou experiment (:func:`lp.experiments.zhou.sample_feature`) calls :func:`sample_curve` with
placement ``"stratified"`` and the ray test only. This module imports OpenCascade (through
:mod:`lp.primitives.cad`) only inside the functions that need it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lp.camera import Camera

__all__ = [
    "VISIBILITY_TOL_PX", "ALIGN_DEG", "DENSE_SAMPLES", "PLACEMENTS", "CHUNK_PAIRS", "SEGMENT_BLOCK",
    "edge_label", "in_image", "dist_to_polylines", "spaced_index", "placed_t", "nearest_phase", "curve_points",
    "CurveTests", "sample_curve",
    "FeatureSamples", "OutlineSamples", "Visibility", "visible_samples", "outline_samples", "match_outline",
    "CurveSamples", "PartVisibility", "part_visibility",
]

#: tolerance (px) of the HLR distance test and of the ray test: a sample is within this many pixels
#: (measured in 3D at its depth: tol × z / min(fx, fy)) of a visible HLR piece, and faces within it of
#: the sample do not occlude it.
VISIBILITY_TOL_PX = 0.5

#: with ``aligned=True`` a visible HLR polyline segment only counts for a sample when its direction is
#: within this angle (degrees) of the curve's tangent there (so a hidden edge's sample next to a
#: visible corner is not taken).
ALIGN_DEG = 10.0

#: points per curve on the dense grid that measures its projected length before placing the samples.
DENSE_SAMPLES = 400

#: the placement rules of :func:`placed_t` / :func:`sample_curve`:
#:
#: - ``"fit"``: n = max(1, ⌊L/spacing⌋) equal steps of L/n (≥ spacing, < 2 spacing), the first and
#:   last sample half a step from the ends; open and closed curves alike;
#: - ``"exact"``: open curves exactly ``spacing`` apart, n = ⌊L/spacing⌋ + 1 samples, centred (both end
#:   gaps (L − (n−1) spacing)/2 < spacing/2); closed ones n = max(1, round(L/spacing)) equal steps, half
#:   a step from the start;
#: - ``"stratified"``: n = ⌊L/spacing⌋ strata of L/n, one uniformly random position in each (needs ``rng``).
PLACEMENTS = ("fit", "exact", "stratified")

#: at most this many samples on one curve in one view (:func:`placed_t`): a projection longer than
#: this many spacings (a curve that crosses the camera's plane projects to millions of pixels) is a
#: ValueError, not hours and gigabytes of samples that all fall outside the image.
MAX_CURVE_SAMPLES = 20_000_000

#: segments per bounding box of :func:`dist_to_polylines`: the points farther from a block's box than
#: from the segments seen so far skip the block
SEGMENT_BLOCK = 32

#: at most this many (point, segment) pairs per block of :func:`dist_to_polylines`: its temporaries
#: are about 15 float64 per pair, so a block takes ≤ 32 MiB whatever the numbers of points and segments.
CHUNK_PAIRS = 1 << 18


def edge_label(curve) -> str:
    """Label of an identified edge curve: its two surfaces ``owner:surface`` joined by ``/`` (in the
    curve's order, e.g. ``cube:top/frustum:side``), with ``(+)``/``(-)`` for a curve with two branches
    (``cube:-x/cylinder1:side(-)``, the vertical lines where a cylinder leaves a box side). Scene files
    name edges by it (:mod:`lp.scene.parts`)."""
    s = "/".join(f"{surf.owner.name}:{surf.name}" for surf in curve.surfaces)
    branch = getattr(curve, "branch", None)
    if branch is not None:
        s += "(+)" if branch > 0 else "(-)"
    return s


def in_image(q, camera, margin=0.0):
    """Boolean mask of the image points ``q`` (N x 2, pixels) inside ``camera``'s image, at least
    ``margin`` pixels from its border (pixel centres at integers, the border at -0.5 and W - 0.5);
    all True when the camera has no image size. NaN rows are outside."""
    W, H = camera.intrinsics.width, camera.intrinsics.height
    if not (W and H):
        return np.ones(len(q), bool)
    return ((q[:, 0] >= -0.5 + margin) & (q[:, 0] <= W - 0.5 - margin)
            & (q[:, 1] >= -0.5 + margin) & (q[:, 1] <= H - 0.5 - margin))


def dist_to_polylines(p: np.ndarray, polylines: list, tangents: np.ndarray | None = None,
                      align_deg: float = ALIGN_DEG, chunk_pairs: int = CHUNK_PAIRS) -> np.ndarray:
    """Distance (N,) of each point of ``p`` (N, d) to the union of the segments of ``polylines``
    (each (K, d)); inf when there is none.

    ``tangents`` (N, d), optional: then only the segments of non-zero length whose direction is within
    ``align_deg`` degrees of the point's tangent (either sense) count for that point. The points and
    segments are taken in blocks of at most ``chunk_pairs`` (point, segment) pairs, so memory stays
    bounded (:data:`CHUNK_PAIRS`: ≤ 32 MiB), and of at most :data:`SEGMENT_BLOCK` segments, which a
    point skips when it is farther from their bounding box than from the segments seen before; the
    result does not depend on the block sizes.
    """
    p = np.asarray(p, float)
    best = np.full(len(p), np.inf)
    if not len(p):
        return best
    if tangents is not None:
        T = tangents / np.maximum(np.linalg.norm(tangents, axis=1), 1e-300)[:, None]
        cmin = np.cos(np.radians(align_deg))
    for pl in polylines:
        if len(pl) < 2:
            continue
        a, b = pl[:-1], pl[1:]
        ab = b - a
        L2 = np.einsum("ij,ij->i", ab, ab)
        if tangents is not None:
            ok = L2 > 0
            a, ab, L2 = a[ok], ab[ok], L2[ok]
            if not len(a):
                continue
            u = ab / np.sqrt(L2)[:, None]
        else:
            L2 = np.where(L2 > 0, L2, 1.0)
        kc = max(1, min(len(a), chunk_pairs, SEGMENT_BLOCK))
        nc = max(1, chunk_pairs // kc)
        for k0 in range(0, len(a), kc):
            ak, abk, L2k = a[k0:k0 + kc], ab[k0:k0 + kc], L2[k0:k0 + kc]
            # the points that can come nearer than their best so far: the distance to the block's
            # bounding box is a lower bound of the distance to its segments (kept with a margin of
            # 1e-9 relative, so that round-off never drops a pair that counts)
            ends = np.concatenate([ak, ak + abk])
            gap = np.maximum(np.maximum(ends.min(axis=0) - p, p - ends.max(axis=0)), 0.0)
            near = np.flatnonzero(np.sqrt(np.einsum("ij,ij->i", gap, gap)) * (1.0 - 1e-9) < best)
            for n0 in range(0, len(near), nc):
                rows = near[n0:n0 + nc]
                w = p[rows, None, :] - ak[None, :, :]
                s = np.clip(np.einsum("nkj,kj->nk", w, abk) / L2k, 0.0, 1.0)
                d = np.linalg.norm(w - s[..., None] * abk[None], axis=-1)
                if tangents is not None:
                    cosang = np.abs(T[rows] @ u[k0:k0 + kc].T)
                    d = np.where(cosang >= cmin, d, np.inf)
                best[rows] = np.minimum(best[rows], d.min(axis=1))
    return best


def spaced_index(q: np.ndarray, spacing: float) -> np.ndarray:
    """Fractional indices along a polyline ``q`` (N, 2) of the ``"fit"`` placement: n = max(1,
    ⌊L/spacing⌋) positions (i + ½) L/n of arc length (empty when L is not positive)."""
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    L = s[-1]
    if not L > 0:
        return np.array([])
    n = max(1, int(L // spacing))
    target = (np.arange(n) + 0.5) * L / n
    return np.interp(target, s, np.arange(len(q)))


def _exact_positions(L: float, spacing: float, closed: bool) -> np.ndarray:
    if not L > 0:
        return np.array([])
    if closed:
        n = max(1, int(round(L / spacing)))
        return (np.arange(n) + 0.5) * (L / n)
    n = int(np.floor(L / spacing)) + 1
    if (n - 1) * spacing > L:
        n -= 1
    n = max(n, 1)
    return 0.5 * (L - (n - 1) * spacing) + spacing * np.arange(n)


def _stratified(L: float, spacing: float, rng) -> np.ndarray:
    n = int(L // spacing)
    if n < 1:
        return np.zeros(0)
    return (np.arange(n) + rng.uniform(0.0, 1.0, n)) * (L / n)


def placed_t(t: np.ndarray, q: np.ndarray, spacing: float, placement: str = "exact", closed: bool = False,
             rng=None) -> np.ndarray:
    """Curve parameters of the samples placed along the projected polyline ``q`` (N, 2, pixels) of
    the dense parameters ``t`` (N,), by the rule ``placement`` (:data:`PLACEMENTS`) with ``spacing``
    (px); ``closed`` (``"exact"`` only): the polyline is a closed loop. ``rng``: a numpy Generator,
    needed by ``"stratified"`` (n uniform draws). Raises ValueError for an unknown placement and for
    a polyline longer than :data:`MAX_CURVE_SAMPLES` spacings."""
    L = float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)))
    if not L / spacing <= MAX_CURVE_SAMPLES:
        raise ValueError(f"a curve's projection is {L:.3g} px long, more than {MAX_CURVE_SAMPLES:,} samples "
                         f"{spacing:g} px apart (does the part cross the camera's image plane?)")
    if placement == "fit":
        idx = spaced_index(q, spacing)
        return np.interp(idx, np.arange(len(t)), t)
    if placement not in PLACEMENTS:
        raise ValueError(f"placement must be one of {', '.join(PLACEMENTS)}, not {placement!r}")
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    if placement == "exact":
        pos = _exact_positions(float(s[-1]), spacing, closed)
    else:
        if rng is None:
            raise ValueError("placement 'stratified' needs an rng")
        pos = _stratified(s[-1], spacing, rng)
    return np.interp(pos, s, t) if len(pos) else np.array([])


def curve_points(curve, values, t, center=None) -> np.ndarray:
    """Points (N, 3) of ``curve`` at the parameters ``t`` for its ``values``; a view-dependent curve
    (an outline) is evaluated for the projection centre ``center``. NaN rows, without a warning,
    where t is outside the curve's domain at these values."""
    from lp.primitives.cad import curve_points_at
    from lp.primitives.curves import SurfaceCurve

    with np.errstate(all="ignore"):
        if getattr(curve, "view_dependent", False):
            if isinstance(curve, SurfaceCurve):
                return curve.points_np(values, t, center)
            return curve.points(values, t, center)
        return curve_points_at(curve, values, t)


def nearest_phase(points, t, center) -> float:
    """The shift of the uniform grid ``t`` (over one period of a closed curve, the last point closing
    the loop) that starts it at the curve's point nearest to ``center`` (the projection centre): a
    parabola through the squared distances of the nearest grid point and its two (cyclic) neighbours.
    ``points``: t (N,) -> points (N, 3). That point depends on the curve's shape and place, not on where
    its parametrisation starts: the t = 0 of a circle turns with the spin of a cylinder about its axis,
    which no image observes, so samples laid from t = 0 would sit elsewhere on the rim for every start."""
    P = points(t)
    d2 = np.sum((P - np.asarray(center, float).reshape(1, 3)) ** 2, axis=1)
    n = len(t) - 1
    i = int(np.argmin(d2[:n]))
    a, b, c = d2[(i - 1) % n], d2[i], d2[(i + 1) % n]
    den = a - 2.0 * b + c
    frac = 0.5 * (a - c) / den if den > 0 else 0.0
    dt = t[1] - t[0]
    return float((i + float(np.clip(frac, -0.5, 0.5))) * dt)


@dataclass
class CurveTests:
    """The samples of one curve in one view (:func:`sample_curve`) and their tests, one row each.

    ``t`` (N,), ``p`` (N, 3) world points (NaN where the curve is undefined), ``q`` (N, 2) pixels (NaN
    where not ``front``); ``front``: defined and in front of the camera; ``inside``: front and inside the
    image (``margin_px``); ``hlr``: inside and near a visible HLR piece (all inside samples when no
    polylines were given); ``free``: the ray test ran on it and found nothing between it and the
    projection centre (all tested samples when no ray caster was given); ``t_dense``: the dense grid's
    defined parameters when the curve gave no samples (else empty)."""

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    front: np.ndarray
    inside: np.ndarray
    hlr: np.ndarray
    free: np.ndarray
    t_dense: np.ndarray

    @property
    def visible(self) -> np.ndarray:
        """Inside, near a visible HLR piece and free: the samples that are seen."""
        return self.inside & self.hlr & self.free

    @classmethod
    def empty(cls, t_dense=None) -> "CurveTests":
        z = np.zeros(0, bool)
        return cls(np.array([]), np.zeros((0, 3)), np.zeros((0, 2)), z, z, z, z,
                   np.array([]) if t_dense is None else t_dense)


def _near_image(ts, t, q, camera: Camera) -> np.ndarray:
    """Mask of the samples ``ts`` in a segment of the dense polyline (``t`` increasing, ``q`` its
    pixels) whose bounding box comes within one image size of the image: the others are far outside
    it and are not evaluated (all True when the camera has no image size). A curve whose dense
    polyline stays within one image size of the image keeps every sample."""
    W, H = camera.intrinsics.width, camera.intrinsics.height
    if not (W and H) or len(t) < 2:
        return np.ones(len(ts), bool)
    E = float(max(W, H))
    lo, hi = np.minimum(q[:-1], q[1:]), np.maximum(q[:-1], q[1:])
    near = ((hi[:, 0] >= -0.5 - E) & (lo[:, 0] <= W - 0.5 + E) & (hi[:, 1] >= -0.5 - E) & (lo[:, 1] <= H - 0.5 + E))
    if near.all():
        return np.ones(len(ts), bool)
    near = near | np.r_[near[1:], False] | np.r_[False, near[:-1]]  # and their neighbours
    k = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, len(t) - 2)
    return near[k]


def sample_curve(points, t_range, camera: Camera, spacing_px: float, placement: str = "exact", *,
                 closed: bool = False, dense: int = DENSE_SAMPLES, phase: float | None = None,
                 drop_undefined: bool = False, polylines: list | None = None, aligned: bool = False,
                 rays=None, rays_on_inside: bool = False, tol_px: float = VISIBILITY_TOL_PX,
                 margin_px: float = 0.0, rng=None) -> CurveTests:
    """Sample a curve along its projection and test each sample's visibility.

    ``points``: t (N,) -> world points (N, 3), NaN rows where undefined (e.g. :func:`curve_points`).
    The curve is evaluated on ``dense`` parameters evenly over ``t_range`` (shifted by ``phase`` if
    given: then a closed curve's samples are wrapped back into ``t_range`` and sorted by t); the
    defined points in front of the camera are projected and the samples placed along that polyline
    by ``placement`` (:func:`placed_t`; ``closed`` counts only when every dense point is defined and in
    front; ``rng`` for ``"stratified"``). Samples where the curve is undefined are dropped with
    ``drop_undefined``, kept as not ``front`` otherwise. Then per sample: in front (z_cam > 0),
    inside the image ``margin_px`` from its border (:func:`in_image`), within ``tol_px`` (as
    tol_px × z / min(fx, fy) in 3D) of one of ``polylines`` (HLR's visible pieces, 3D; None: no such
    test; ``aligned``: only pieces along the curve's tangent, :func:`dist_to_polylines`), and not
    occluded by ``rays`` (a :class:`lp.primitives.cad.RayCaster`, faces within the same tolerance
    ignored; None: no such test) — the ray test runs on the inside samples near HLR's pieces, or on
    every inside sample with ``rays_on_inside`` (so that the two tests' disagreements can be counted).
    Returns :class:`CurveTests`.
    """
    C = camera.pose.C_world
    t = np.linspace(t_range[0], t_range[1], dense)
    if phase is not None:
        t = t + phase
    P = points(t)
    ok = np.all(np.isfinite(P), axis=1)
    if ok.sum() < 2:
        return CurveTests.empty()
    if not ok.all():
        t, P = t[ok], P[ok]
    front = camera.pose.to_cam(P)[:, 2] > 0
    if front.sum() < 2:
        return CurveTests.empty(t)
    if not front.all():
        t, P = t[front], P[front]
    q = camera.project(P)
    ts = placed_t(t, q, spacing_px, placement, closed and front.all() and ok.all(), rng)
    if len(ts) > len(t):
        ts = ts[_near_image(ts, t, q, camera)]
    if not len(ts):
        return CurveTests.empty(t)
    Ps = points(ts)
    good = np.all(np.isfinite(Ps), axis=1)
    if drop_undefined and not good.all():
        ts, Ps, good = ts[good], Ps[good], good[good]
        if not len(ts):
            return CurveTests.empty()
    if phase is not None and len(ts):  # back into the t-range, in t order
        lo, span = t_range[0], t_range[1] - t_range[0]
        ts = lo + np.mod(ts - lo, span)
        o = np.argsort(ts)
        ts, Ps, good = ts[o], Ps[o], good[o]
    zs = np.where(good, camera.pose.to_cam(np.where(good[:, None], Ps, 0.0))[:, 2], -1.0)
    good &= zs > 0
    qs = np.full((len(ts), 2), np.nan)
    qs[good] = camera.project(Ps[good])
    inside = good.copy()
    inside[good] &= in_image(qs[good], camera, margin_px)
    hlr = inside.copy()
    free = np.zeros(len(ts), bool)
    fmin = min(camera.intrinsics.fx, camera.intrinsics.fy)
    idx = np.flatnonzero(inside)
    if len(idx):
        tol3 = tol_px * zs[idx] / fmin
        if polylines is not None:
            tang = None
            if aligned:
                h = 1e-6 * max(1.0, abs(t_range[1] - t_range[0]))
                tang = points(ts[idx] + h) - points(ts[idx] - h)
            near = dist_to_polylines(Ps[idx], polylines, tang) <= tol3 if polylines else np.zeros(len(idx), bool)
            hlr[idx[~near]] = False
        else:
            near = np.ones(len(idx), bool)
        test = np.ones(len(idx), bool) if rays_on_inside else near
        free[idx[test]] = True
        if rays is not None and test.any():
            free[idx[test][rays.occluded(C, Ps[idx[test]], tol3[test])]] = False
    return CurveTests(ts, Ps, qs, good, inside, hlr, free, np.array([]))


# ================================================================================================
# visible_samples: placement "fit", HLR's own outline polylines
# ================================================================================================


@dataclass
class FeatureSamples:
    """The samples of one edge feature in one view: visible ones (t, q) and the other ones inside the
    image (t_hidden).

    ``n_hlr_only``: samples HLR called visible that the exact ray test found occluded;
    ``n_ray_only``: samples the ray test found free that HLR called hidden (both are rejected).
    """

    feature: object
    t: np.ndarray
    q: np.ndarray
    t_hidden: np.ndarray
    n_hlr_only: int = 0
    n_ray_only: int = 0


@dataclass
class OutlineSamples:
    """A visible outline (apparent contour) piece that HLR found on a curved primitive surface:
    points on it (p, world) and their pixels (q), spaced about ``spacing_px``; ``curve`` is the
    matching outline of :mod:`lp.primitives.outlines` (from the solid's ``outlines()``) when there is
    one, and ``t`` its parameters at the samples; ``residual``: the largest distance (mm) of HLR's
    polyline from the surface."""

    surface: object
    p: np.ndarray
    q: np.ndarray
    curve: object = None
    t: np.ndarray = None
    residual: float = float("nan")


@dataclass
class Visibility:
    """Result of :func:`visible_samples`: a :class:`FeatureSamples` per edge feature, the
    :class:`OutlineSamples`, and the :class:`lp.primitives.cad.HLRResult` they were tested against."""

    edges: list
    outlines: list
    hlr: object

    def outline_surfaces(self) -> list:
        """The primitive surfaces showing an outline in this view (each once)."""
        out = []
        for o in self.outlines:
            if o.surface not in out:
                out.append(o.surface)
        return out


def visible_samples(part_or_shape, features, camera: Camera, spacing_px: float = 5.0, values=None,
                    tol_px: float = VISIBILITY_TOL_PX, focus: float | None = None, check_rays: bool = True,
                    placement: str = "fit") -> Visibility:
    """Curve samples of the edge features that the camera sees, and the outlines it sees.

    Each feature's curve is sampled over its t-range (:func:`sample_curve`, ``placement`` default
    ``"fit"``: about ``spacing_px`` apart, at least that), keeping points in front of the camera and
    inside the image when its size is known; samples where the curve is undefined at ``values`` are
    dropped. A closed curve is sampled from its point nearest to the projection centre
    (:func:`nearest_phase`), so that its samples do not turn with a spin of the part that no image can
    observe. A sample is kept when

    1. OpenCascade's HLR (:func:`lp.primitives.cad.hlr`, the camera's perspective projector, focal
       length ``focus``, default fx) puts it on a visible part of a B-rep edge: within ``tol_px`` pixels
       of it, measured in 3D (tol_px × depth / min(fx, fy)), in any direction; and
    2. (``check_rays``, default) the exact ray test (:class:`lp.primitives.cad.RayCaster`) finds no
       face between the projection centre and the sample (faces within that same tolerance excepted).

    ``FeatureSamples.n_hlr_only`` / ``n_ray_only`` count the two tests' disagreements; both kinds are
    rejected. Visible outlines: :func:`outline_samples`. ``values``: the variables' values (default:
    those the features were identified with; a :class:`~lp.variables.Values` also contributes the
    primitives no edge feature uses, for their outlines); a part (:class:`lp.primitives.csg.Node`) is
    built with them, a shape is used as it is. The features' curves are assumed to lie on the shape.
    """
    from lp.primitives import cad, csg
    from lp.variables import Values

    owners = cad.owners_of(features, values)
    if isinstance(values, Values):  # primitives without edge features (a lone sphere) still have outlines
        seen = {id(v) for v, _ in owners}
        owners += [(v, np.asarray(x, float)) for v, x in values.items() if id(v) not in seen]
    if isinstance(part_or_shape, csg.Node):
        shape = cad.build_solid(part_or_shape, Values({v: x for v, x in owners}))
    else:
        shape = part_or_shape
    res = cad.hlr(shape, camera, focus)
    rays = cad.RayCaster(shape) if check_rays else None
    C = camera.pose.C_world
    out = []
    for f in features:
        vals = f.curve_values if values is None else [cad.value_for(values, v) for v in f.curve.vars]

        def points(t, curve=f.curve, vals=vals):
            return curve_points(curve, vals, t)

        phase = None
        if f.closed:  # start at a point the part's unobservable spin does not move
            phase = nearest_phase(points, np.linspace(f.t_range[0], f.t_range[1], DENSE_SAMPLES), C)
        r = sample_curve(points, f.t_range, camera, spacing_px, placement, closed=bool(f.closed), phase=phase,
                         drop_undefined=True, polylines=res.visible, rays=rays, rays_on_inside=True, tol_px=tol_px,
                         rng=None)
        vis = r.visible
        out.append(FeatureSamples(f, r.t[vis], r.q[vis], r.t[~vis & r.inside], int(np.sum(r.hlr & ~r.free)),
                                  int(np.sum(r.inside & ~r.hlr & r.free))))
    outlines = outline_samples(res, camera, owners, spacing_px, shape, rays, tol_px) if res.outline_visible else []
    return Visibility(out, outlines, res)


def outline_samples(res, camera: Camera, owners, spacing_px: float, shape, rays, tol_px) -> list:
    """The samples of the visible outlines (silhouettes) of the curved primitives of ``owners`` in
    ``camera``: each visible HLR outline polyline of ``res`` (:class:`lp.primitives.cad.HLRResult`)
    within 1e-4 × the shape's size of a curved primitive surface (:func:`lp.primitives.cad.curved_surface_of`)
    is sampled along its projection (:func:`spaced_index`, points on HLR's polyline), matched to the
    solid's outline curve (:func:`match_outline`; the samples then move onto that curve, at its
    parameters ``t``), and the samples outside the image (:func:`in_image`, none when the camera has
    no image size) and those occluded by ``rays`` (None: no ray test; ``tol_px`` as in
    :func:`visible_samples`) dropped. Returns a list of :class:`OutlineSamples`."""
    from lp.primitives import cad

    size = cad.Topology(shape).size()
    out = []
    for pl, best in zip(res.outline_visible, cad.curved_surface_of(res.outline_visible, owners, size)):
        if best is None or best[0] > 1e-4 * size:
            continue
        d, s, var, value = best
        q = camera.project(pl)
        idx = spaced_index(q, spacing_px)
        ar = np.arange(len(pl))
        p = np.stack([np.interp(idx, ar, pl[:, k]) for k in range(3)], axis=1) if len(idx) else np.zeros((0, 3))
        if not len(p):
            continue
        curve, tt = match_outline(var, value, s, p, camera)
        if curve is not None:
            # on the outline itself: a point on a chord of HLR's polyline lies a little inside a
            # curved outline (a sphere's circle), where the ray to it grazes its own surface and
            # meets it farther than tol_px before the point (most samples were lost so)
            exact = np.asarray(curve.points_np([value], tt, camera.pose.C_world), float)
            if exact.shape == p.shape and np.isfinite(exact).all():
                p = exact
        # only the samples inside the image go on (and to the ray test): a long focal length magnifies
        # the projected outline (f = 320000 px: ~10^6 samples, ~20 s of ray tests per view) while the
        # image keeps its size
        inside = in_image(camera.project(p), camera)
        if not inside.all():
            p, tt = p[inside], (tt[inside] if tt is not None else None)
        if rays is not None and len(p):
            z = camera.pose.to_cam(p)[:, 2]
            keep = ~rays.occluded(camera.pose.C_world, p, tol_px * z / min(camera.intrinsics.fx, camera.intrinsics.fy))
            p, tt = p[keep], (tt[keep] if tt is not None else None)
        if not len(p):
            continue
        out.append(OutlineSamples(s, p, camera.project(p), curve, tt, d))
    return out


def match_outline(var, value, surface, p, camera: Camera):
    """(curve, t): the outline curve of solid ``var`` (its ``outlines()``, at ``value``) on ``surface``
    whose projection passes nearest to the points ``p`` (N, 3) in pixels (largest pixel error), and
    its parameters at the points; (None, None) when the solid has no such outline."""
    try:
        curves = [c for c in var.outlines() if c.surfaces[0] == surface]
    except Exception:
        return None, None
    C = camera.pose.C_world
    best = (None, None, np.inf)
    for c in curves:
        try:
            d = (p - C) / np.linalg.norm(p - C, axis=1)[:, None]
            t = c.init_t([value], C, d)
            P = c.points_np([value], t, C)
            err = float(np.max(np.linalg.norm(camera.project(P) - camera.project(p), axis=1)))
        except Exception:
            continue
        if err < best[2]:
            best = (c, t, err)
    return best[0], best[1]


# ================================================================================================
# part_visibility: placement "exact", the solids' own outline curves
# ================================================================================================


@dataclass
class CurveSamples:
    """The samples of one curve (an edge feature or an outline of a primitive) in one view:
    ``t`` / ``q`` / ``p`` of the visible ones, ``t_hidden`` of the others (hidden, outside the
    image or behind the camera), the curve's ``values``, ``closed`` for a closed loop, ``source``
    the :class:`lp.primitives.cad.EdgeFeature` of an edge (None for an outline)."""

    label: str
    kind: str
    curve: object
    values: list
    t: np.ndarray
    q: np.ndarray
    p: np.ndarray
    t_hidden: np.ndarray
    closed: bool = False
    source: object = None


@dataclass
class PartVisibility:
    """What one camera sees of a part (:func:`part_visibility`): the samples of every edge and
    outline curve, and OpenCascade's HLR result they were tested against."""

    curves: list
    hlr: object

    @property
    def edges(self) -> list:
        return [c for c in self.curves if c.kind == "edge"]

    @property
    def outlines(self) -> list:
        return [c for c in self.curves if c.kind == "outline"]


def _merged_ranges(labels, features):
    """(label, feature, t_range, closed) per curve: features with the same label (one curve split into
    several B-rep edges, e.g. a circle in two arcs) whose t-ranges touch (also across 2π) are sampled
    as one range, so the spacing runs on across the joint."""
    groups = {}
    for lab, f in zip(labels, features):
        groups.setdefault(lab, []).append(f)
    out = []
    for lab, fs in groups.items():
        if len(fs) == 1:
            out.append((lab, fs[0], tuple(fs[0].t_range), bool(fs[0].closed)))
            continue
        ranges = sorted((tuple(map(float, f.t_range)), f) for f in fs if not f.closed)
        closed = [f for f in fs if f.closed]
        merged = []
        for (a, b), f in ranges:
            if merged and abs(a - merged[-1][1]) <= 1e-9 * max(1.0, abs(a)):
                merged[-1][1] = b
            else:
                merged.append([a, b, f])
        if len(merged) > 1 and abs(merged[0][0] + 2 * np.pi - merged[-1][1]) <= 1e-9 * max(1.0, abs(merged[0][0])) \
                and _is_angle(fs[0]):
            first = merged.pop(0)
            merged[-1][1] = first[1] + 2 * np.pi
        for a, b, f in merged:
            out.append((lab, f, (a, b), abs(b - a - 2 * np.pi) <= 1e-9 * max(1.0, abs(a)) and _is_angle(f)))
        out += [(lab, f, tuple(f.t_range), True) for f in closed]
    return out


def _is_angle(feature) -> bool:
    """Whether the feature's curve is periodic in t with period 2π (circles, conics, intersection loops)."""
    from lp.primitives.cad import is_periodic

    size = max(1.0, float(np.max(np.abs(feature.points(3)))))
    return is_periodic(feature.curve, feature.curve_values, size)


def _curve_samples(label, kind, curve, vals, t_range, camera, spacing_px, placement, polylines, rays, closed,
                   margin_px, source):
    def points(t):
        return curve_points(curve, vals, t, camera.pose.C_world)

    r = sample_curve(points, t_range, camera, spacing_px, placement, closed=closed, polylines=polylines,
                     aligned=True, rays=rays, margin_px=margin_px)
    vis = r.visible
    t_hidden = r.t[~vis] if len(r.t) else r.t_dense
    return CurveSamples(label, kind, curve, vals, r.t[vis], r.q[vis], r.p[vis], t_hidden, closed, source)


def part_visibility(shape, camera: Camera, spacing_px: float, features=(), labels=None, owners=(),
                    margin_px: float = 0.0, placement: str = "exact") -> PartVisibility:
    """Samples of the visible edges and outlines of a part in one camera.

    Hidden-line removal is OpenCascade's (:func:`lp.primitives.cad.hlr`, the camera's perspective
    projector) plus the exact ray test (:class:`lp.primitives.cad.RayCaster`) on ``shape``; each curve is
    sampled by :func:`sample_curve` (``placement``, default ``"exact"``: ``spacing_px`` apart along its
    projection) and a sample is visible when it is inside the image ``margin_px`` from its border,
    within :data:`VISIBILITY_TOL_PX` of a visible HLR piece running along the curve (within
    :data:`ALIGN_DEG` of its tangent), and free by the ray test. ``features``: the part's
    :class:`lp.primitives.cad.EdgeFeature` (their ``t_range``), sampled with the values of ``owners``;
    features sharing a label whose t-ranges touch are sampled as one curve; ``labels``: their labels
    (default :func:`edge_label`); ``owners``: (var, value) of every primitive, whose curved surfaces'
    outline curves (``var.outlines()``: contour generators seen from this camera, over their own
    t-ranges) are sampled against HLR's visible outlines. ``t_hidden`` of a curve that gave no
    samples (behind the camera, or of zero projected length) is its dense grid's parameters.
    Returns :class:`PartVisibility`.
    """
    from lp.primitives import cad

    features = list(features or [])
    labels = list(labels) if labels is not None else [edge_label(f.curve) for f in features]
    by_name = {v.name: np.asarray(x, float) for v, x in (owners or [])}
    res = cad.hlr(shape, camera)
    rays = cad.RayCaster(shape)
    out = []
    for lab, f, tr, closed in _merged_ranges(labels, features):
        vals = [by_name.get(v.name, x) for v, x in zip(f.curve.vars, f.curve_values)]
        out.append(_curve_samples(lab, "edge", f.curve, vals, tr, camera, spacing_px, placement, res.visible, rays,
                                  closed, margin_px, f))
    if res.outline_visible:
        C = camera.pose.C_world
        for var, value in owners or []:
            try:
                curves = var.outlines()
            except Exception:  # pragma: no cover - every solid has outlines()
                continue
            for c in curves:
                vals = [by_name.get(v.name, value) for v in c.vars]
                try:
                    tr = c.t_range(vals, C)
                except ValueError:
                    continue
                P0 = curve_points(c, vals, np.array([tr[0], tr[1]]), C)
                closed = abs(tr[1] - tr[0] - 2 * np.pi) < 1e-12 and np.allclose(P0[0], P0[1], atol=1e-9, rtol=0)
                out.append(_curve_samples(c.name, "outline", c, vals, tr, camera, spacing_px, placement,
                                          res.outline_visible, rays, closed, margin_px, None))
    return PartVisibility(out, res)
