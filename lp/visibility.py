"""Visibility of a part's edges and outlines in one camera: the samples of the visible parts
(:func:`part_visibility`, :class:`PartVisibility`, :class:`CurveSamples`), used by the simulator
(:mod:`lp.sim.part`) and by the renderer's edge images (:mod:`lp.sim.render`), and the image-frame
test :func:`in_image`. Moved from :mod:`lp.sim.part`, which re-exports these names.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lp.camera import Camera

__all__ = ["VISIBILITY_TOL_PX", "CurveSamples", "PartVisibility", "part_visibility", "feature_label", "in_image"]

#: HLR / ray-test tolerance of a visible sample (px), as lp.primitives.cad.visible_samples.
VISIBILITY_TOL_PX = 0.5


def feature_label(curve) -> str:
    """Label of an identified edge curve as scene files name it (``lp.scene.parts.edge_label``):
    ``owner:surface/owner:surface``, with ``(+)``/``(-)`` for a two-branch curve."""
    from lp.scene.parts import edge_label

    return edge_label(curve)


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


#: points per curve used to measure its projected length before placing the samples.
DENSE_SAMPLES = 400


def _spaced_positions(L: float, spacing: float, closed: bool) -> np.ndarray:
    """Arc-length positions of the samples on a projected curve of length L: open curves exactly
    ``spacing`` apart, centred; closed ones n = round(L/spacing) equal steps (the last step must
    close the loop)."""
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


def _curve_points_at(curve, values, t, center):
    from lp.primitives.cad import curve_points_at
    from lp.primitives.curves import SurfaceCurve

    with np.errstate(all="ignore"):
        if getattr(curve, "view_dependent", False):
            if isinstance(curve, SurfaceCurve):
                return curve.points_np(values, t, center)
            return curve.points(values, t, center)
        return curve_points_at(curve, values, t)


#: a visible HLR polyline piece only counts for a sample when its direction is within this angle of
#: the curve's tangent there (so a hidden edge's sample next to a visible corner is not taken).
ALIGN_DEG = 10.0


def _dist_to_aligned(p: np.ndarray, tangents: np.ndarray, polylines: list) -> np.ndarray:
    """Distance of points p (N, 3) to the segments of ``polylines`` that run within ALIGN_DEG of the
    points' tangent directions (inf if none)."""
    T = tangents / np.maximum(np.linalg.norm(tangents, axis=1), 1e-300)[:, None]
    cmin = np.cos(np.radians(ALIGN_DEG))
    best = np.full(len(p), np.inf)
    for pl in polylines:
        if len(pl) < 2:
            continue
        a, b = pl[:-1], pl[1:]
        ab = b - a
        L2 = np.einsum("ij,ij->i", ab, ab)
        ok = L2 > 0
        a, ab, L2 = a[ok], ab[ok], L2[ok]
        if not len(a):
            continue
        w = p[:, None, :] - a[None, :, :]
        s = np.clip(np.einsum("nkj,kj->nk", w, ab) / L2, 0.0, 1.0)
        d = np.linalg.norm(w - s[..., None] * ab[None], axis=-1)
        cosang = np.abs(T @ (ab / np.sqrt(L2)[:, None]).T)
        d = np.where(cosang >= cmin, d, np.inf)
        best = np.minimum(best, d.min(axis=1))
    return best


def _sample_curve(curve, values, t_range, camera: Camera, spacing_px, polylines, rays, closed, margin_px=0.0):
    """(t_visible, q, p, t_other) of a curve sampled ``spacing_px`` apart along its projection over
    ``t_range``: a sample is visible when it is in front of the camera and inside the image, within
    VISIBILITY_TOL_PX (measured in 3D at its depth) of a piece of OpenCascade's visible HLR polylines
    running along the curve (within ALIGN_DEG of its tangent), and the exact ray test finds nothing
    between it and the projection centre."""
    C = camera.pose.C_world
    t = np.linspace(t_range[0], t_range[1], DENSE_SAMPLES)
    P = _curve_points_at(curve, values, t, C)
    ok = np.all(np.isfinite(P), axis=1)
    if ok.sum() < 2:
        return np.array([]), np.zeros((0, 2)), np.zeros((0, 3)), np.array([])
    t, P = t[ok], P[ok]
    z = camera.pose.to_cam(P)[:, 2]
    front = z > 0
    if front.sum() < 2:
        return np.array([]), np.zeros((0, 2)), np.zeros((0, 3)), t
    t, P = t[front], P[front]
    q = camera.project(P)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    pos = _spaced_positions(float(s[-1]), spacing_px, closed and front.all() and ok.all())
    if not len(pos):
        return np.array([]), np.zeros((0, 2)), np.zeros((0, 3)), t
    ts = np.interp(pos, s, t)
    Ps = _curve_points_at(curve, values, ts, C)
    good = np.all(np.isfinite(Ps), axis=1)
    zs = np.where(good, camera.pose.to_cam(np.where(good[:, None], Ps, 0.0))[:, 2], -1.0)
    good &= zs > 0
    qs = np.full((len(ts), 2), np.nan)
    qs[good] = camera.project(Ps[good])
    vis = good.copy()
    vis[good] &= in_image(qs[good], camera, margin_px)
    fmin = min(camera.intrinsics.fx, camera.intrinsics.fy)
    if vis.any():
        idx = np.flatnonzero(vis)
        tol3 = VISIBILITY_TOL_PX * zs[idx] / fmin
        h = 1e-6 * max(1.0, abs(t_range[1] - t_range[0]))
        tang = _curve_points_at(curve, values, ts[idx] + h, C) - _curve_points_at(curve, values, ts[idx] - h, C)
        near = _dist_to_aligned(Ps[idx], tang, polylines) <= tol3 if polylines else np.zeros(len(idx), bool)
        vis[idx[~near]] = False
        idx = idx[near]
        if len(idx):
            vis[idx[rays.occluded(C, Ps[idx], tol3[near])]] = False
    return ts[vis], qs[vis], Ps[vis], ts[~vis]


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


def part_visibility(shape, camera: Camera, spacing_px: float, features=(), labels=None, owners=(),
                    margin_px: float = 0.0) -> PartVisibility:
    """Samples of the visible edges and outlines of a part in one camera.

    Hidden-line removal is OpenCascade's (:func:`lp.primitives.cad.hlr`, the perspective projector of
    the camera) plus the exact ray test (:class:`lp.primitives.cad.RayCaster`) on ``shape``, as in
    :func:`lp.primitives.cad.visible_samples`; the samples are placed here, ``spacing_px`` apart along
    each projected curve (:func:`_spaced_positions`, exact for open curves). ``features``: the
    part's :class:`lp.primitives.cad.EdgeFeature`s (their ``t_range``), sampled with the values of
    ``owners``; ``labels``: their labels (default :func:`feature_label`); ``owners``: (var, value) of
    every primitive, whose curved surfaces' outline curves (``var.outlines()``: contour generators
    seen from this camera, over their own t-ranges) are sampled against HLR's visible outlines.
    """
    from lp.primitives import cad

    features = list(features or [])
    labels = list(labels) if labels is not None else [feature_label(f.curve) for f in features]
    by_name = {v.name: np.asarray(x, float) for v, x in (owners or [])}
    res = cad.hlr(shape, camera)
    rays = cad.RayCaster(shape)
    out = []
    for lab, f, tr, closed in _merged_ranges(labels, features):
        vals = [by_name.get(v.name, x) for v, x in zip(f.curve.vars, f.curve_values)]
        t, q, p, th = _sample_curve(f.curve, vals, tr, camera, spacing_px, res.visible, rays, closed, margin_px)
        out.append(CurveSamples(lab, "edge", f.curve, vals, t, q, p, th, closed, f))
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
                P0 = _curve_points_at(c, vals, np.array([tr[0], tr[1]]), C)
                closed = abs(tr[1] - tr[0] - 2 * np.pi) < 1e-12 and np.allclose(P0[0], P0[1], atol=1e-9, rtol=0)
                t, q, p, th = _sample_curve(c, vals, tr, camera, spacing_px, res.outline_visible, rays, closed,
                                            margin_px)
                out.append(CurveSamples(c.name, "outline", c, vals, t, q, p, th, closed, None))
    return PartVisibility(out, res)



def in_image(q, camera, margin=0.0):
    """Boolean mask of the image points ``q`` (N x 2, pixels) inside ``camera``'s image, at least
    ``margin`` pixels from its border (pixel centres at integers, the border at -0.5 and W - 0.5);
    all True when the camera has no image size."""
    W, H = camera.intrinsics.width, camera.intrinsics.height
    if not (W and H):
        return np.ones(len(q), bool)
    return ((q[:, 0] >= -0.5 + margin) & (q[:, 0] <= W - 0.5 - margin)
            & (q[:, 1] >= -0.5 + margin) & (q[:, 1] <= H - 0.5 - margin))
