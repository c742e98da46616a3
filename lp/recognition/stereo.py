"""3D boundaries from a calibrated stereo pair (seed 001 §2.1–2.2; docs/recognition.md, "3D boundaries
from stereo").

:func:`stereo_boundaries` turns two images of a calibrated, posed pair into the 3D B-rep of the
scene (:class:`lp.recognition.data.Boundaries3D`):

1. **edges** of each image: :func:`lp.image.features.subpixel_edges` (Canny on derivative-of-Gaussian
   gradients, subpixel vertex of |∇I| across the edge);
2. **boundaries**: the Canny pixels linked into chains by an 8-connected tracer that prefers
   4-neighbours (so a staircase is walked pixel by pixel) and stops at junctions; chains shorter than
   :attr:`StereoOptions.min_boundary_px` are dropped; each chain is resampled at 1 px of arc length
   from its subpixel points;
3. **segmentation** (§2.1, Fig. 1b): a boundary is cut at **corner points** (peaks of the turning
   angle over ± :attr:`StereoOptions.corner_window_px`, and shallow corners between two lines), then
   each piece that is not a line within :attr:`StereoOptions.straight_tol_px` is cut at **inflection
   points** (sign changes of the curvature) and **transition points** (straight ↔ curved), curvature
   being the derivative of the Gaussian-smoothed tangent angle along arc length; a short curved run
   between straight ones is a rounded corner and is cut out. Kinds: ``straight``, or ``convex`` /
   ``concave`` with respect to the brighter side of the boundary (taken as the region it bounds);
4. **segment-based stereo** (§2.2): the epipolar line (essential matrix of the two lp cameras, in
   undistorted normalised coordinates, so distortion is handled exactly) of every left point is
   intersected with the right segments (linear interpolation between consecutive points); a
   candidate must lie in front of both cameras and in the depth range, show the same contrast
   polarity across the epipolar line in both images, run in a similar image direction in both, and
   be well conditioned (both segments at least :attr:`StereoOptions.min_epipolar_angle_deg` from the
   epipolar direction). Candidates make segment pairs of a compatible kind (straight ↔ straight,
   curved ↔ curved) whose arc positions run monotonically; pairs are taken by decreasing support,
   each left point and each right position used once. Points are the midpoints of the two rays
   (:meth:`lp.camera.Camera.ray`); 3D outliers of each segment (off its 3D line, or off the running
   median depth) are dropped;
5. **ill-conditioned points** (segments within a few degrees of the epipolar direction, e.g. every
   edge parallel to the baseline, which lies in an epipolar plane): inside a matched segment, gaps
   up to :attr:`StereoOptions.max_fill_px` are filled (straight: the 3D line fitted to the matched
   points; curved: the depth interpolated between the well-conditioned ends); a straight segment
   with no usable match is reconstructed from its **end anchors** (the corner pixel with a matched
   straight neighbour, back-projected onto the neighbour's 3D line; the data points are the points
   of the 3D line between the two anchors closest to the left rays); a curved one is put on the
   plane of its matched neighbours' points (ray–plane intersections).

The output segments are the left segments that received 3D points, joints are those of the left
image's boundaries, viewpoints the two projection centres.

:func:`read_points_csv` / :func:`write_points_csv` read and write 3D edge points as CSV.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d, median_filter
from scipy.spatial import cKDTree

from lp.camera import Camera
from lp.errors import InputError
from lp.image.features import as_gray, subpixel_edges
from lp.recognition.data import Boundaries3D, join_ends
from lp.rotations import skew
from lp.scene.reading import read_csv_table

__all__ = ["StereoOptions", "StereoError", "Boundary2D", "Segment2D", "stereo_boundaries", "image_boundaries",
           "segment_boundary", "read_points_csv", "write_points_csv", "straight_3d", "CSV_COLUMNS"]

#: the columns of a points CSV file (``segment`` optional)
CSV_COLUMNS = ("x", "y", "z")


class StereoError(InputError):
    """A stereo pair that cannot be used: no edges, a camera without intrinsics or image size, an image
    of the wrong size for its camera, identical projection centres. One line: ``stereo: WHAT: problem``."""

    def __init__(self, what: str, problem: str):
        super().__init__("stereo", what, problem)


@dataclass
class StereoOptions:
    """Parameters of :func:`stereo_boundaries` (pixels refer to the images, mm to the world).

    - ``edge_sigma``: σ (px) of the derivative-of-Gaussian gradient filter of the edge detector;
    - ``edge_low``, ``edge_high``: Canny's hysteresis thresholds on |∇I| (gray levels / px); None: 4 and
      8 × the noise σ of a gradient component estimated from the image (at least 1 and 2);
    - ``min_boundary_px``: boundaries (edge chains) shorter than this arc length are dropped;
    - ``min_segment_px``: a segment shorter than this is merged into its neighbour (corner pieces
      shorter than it are dropped);
    - ``corner_window_px``, ``corner_deg``: a corner point is a local maximum of the turning angle
      between the chords ``q(s) − q(s − w)`` and ``q(s + w) − q(s)`` (w = window) above ``corner_deg``;
    - ``shallow_corner_deg``: a piece that is two lines (within ``straight_tol_px``, each at least
      3 × ``min_segment_px`` long, so that a curve is not cut into a polygon) meeting at the
      point farthest from its chord at least this angle apart is cut there (corners below
      ``corner_deg``);
    - ``curvature_sigma_px``: σ (px of arc length) of the smoothing of the tangent angle before it is
      differentiated;
    - ``straight_kappa``: |curvature| (1/px) below which a point is straight (transition points);
    - ``straight_tol_px``: a piece whose points all lie within this distance of their fitted line is
      one straight segment;
    - ``epipolar_tol_px``: a segment reconstructed without a match of its own (end anchors, plane of
      its neighbours) is kept when at least half its points project within this distance (px) of a
      right-image boundary point;
    - ``min_epipolar_angle_deg``: a point is matched only where both segments make at least this angle
      with the epipolar direction (below, the depth is ill-conditioned and the point is filled in);
    - ``max_orientation_deg``: largest angle between the image directions of a left and a right segment
      at a matched point (shape consistency);
    - ``depth_range``: (near, far) mm along the left camera's axis of an accepted point, None: any
      depth in front of both cameras;
    - ``max_fill_px``: longest stretch (px) of ill-conditioned points filled by interpolation inside
      a matched segment;
    - ``outlier_px``: a matched point farther than this many px of disparity (converted to mm at the
      segment's depth, Z² / (f B) per px) from its segment's 3D line (straight) or running median depth
      (curved) is dropped;
    - ``min_support``: a left/right segment pair needs at least this many well-conditioned matched
      points;
    - ``min_matched_fraction``: a left segment is kept (before filling) only when at least this
      fraction of its points are matched, otherwise it is left to the end anchors (straight) or
      dropped;
    - ``joint_gap_px``: boundary ends closer than this (px) are joined in the left image;
    - ``point_sigma_px``: a priori σ (px) of an edge point across the edge, for
      :attr:`lp.recognition.data.Boundaries3D.sigma`.

    Raises ValueError for a non-positive size, angle or count, a ``min_matched_fraction`` outside
    [0, 1], or a ``depth_range`` that is not ``0 <= near < far``.
    """

    edge_sigma: float = 1.0
    edge_low: float | None = None
    edge_high: float | None = None
    min_boundary_px: float = 15.0
    min_segment_px: float = 8.0
    corner_window_px: int = 5
    corner_deg: float = 30.0
    shallow_corner_deg: float = 5.0
    curvature_sigma_px: float = 2.0
    straight_kappa: float = 0.015
    straight_tol_px: float = 0.75
    epipolar_tol_px: float = 2.0
    min_epipolar_angle_deg: float = 15.0
    depth_range: tuple | None = None
    max_orientation_deg: float = 30.0
    max_fill_px: float = 40.0
    outlier_px: float = 0.5
    min_support: int = 8
    min_matched_fraction: float = 0.5
    joint_gap_px: float = 4.0
    point_sigma_px: float = 0.1

    def __post_init__(self):
        for name in ("edge_sigma", "min_boundary_px", "min_segment_px", "corner_window_px", "corner_deg",
                     "shallow_corner_deg", "curvature_sigma_px", "straight_kappa", "straight_tol_px",
                     "epipolar_tol_px", "min_epipolar_angle_deg", "max_orientation_deg", "max_fill_px",
                     "outlier_px", "min_support", "joint_gap_px", "point_sigma_px"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"StereoOptions.{name} must be a positive number, not {v!r}")
        if not 0 <= self.min_matched_fraction <= 1:
            raise ValueError("StereoOptions.min_matched_fraction must be in [0, 1]")
        for name in ("edge_low", "edge_high"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"StereoOptions.{name} must be a positive number or None, not {v!r}")
        if self.edge_low is not None and self.edge_high is not None and self.edge_low > self.edge_high:
            raise ValueError("StereoOptions.edge_low must not exceed edge_high")
        if int(self.corner_window_px) != self.corner_window_px:
            raise ValueError(f"StereoOptions.corner_window_px must be a whole number, not {self.corner_window_px!r}")
        if self.depth_range is not None and not (len(self.depth_range) == 2
                                                 and 0 <= self.depth_range[0] < self.depth_range[1]):
            raise ValueError("StereoOptions.depth_range must be (near, far) with 0 <= near < far, "
                             f"not {self.depth_range}")


@dataclass
class Segment2D:
    """A boundary segment of one image: ``q`` (n, 2) px in order, ``normal`` (n, 2) unit gradient
    directions (dark → bright), ``kind`` (``straight`` / ``convex`` / ``concave``), ``boundary`` the
    index of its :class:`Boundary2D`."""

    q: np.ndarray
    normal: np.ndarray
    kind: str
    boundary: int


@dataclass
class Boundary2D:
    """The B-rep of one image: ``segments`` (list of :class:`Segment2D`) and ``joints``
    ``(i, end_i, j, end_j)`` between them (consecutive segments of a boundary, a closed boundary's last
    and first, and boundary ends within ``joint_gap_px``)."""

    segments: list
    joints: list


# ================================================================================================
# Boundaries of one image
# ================================================================================================

_N4 = ((0, 1), (1, 0), (0, -1), (-1, 0))
_N8D = ((1, 1), (1, -1), (-1, 1), (-1, -1))


def _trace(edge_map: np.ndarray) -> list:
    """Chains of (v, u) pixels of a binary edge map: start at an end pixel (one neighbour) when there is
    one, walk to an unvisited neighbour (4-neighbours first), stop when there is none."""
    H, W = edge_map.shape
    on = edge_map.copy()
    pad = np.zeros((H + 2, W + 2), np.uint8)
    pad[1:-1, 1:-1] = on
    nb = sum(np.roll(np.roll(pad, dv, 0), du, 1) for dv in (-1, 0, 1) for du in (-1, 0, 1)
             if (dv, du) != (0, 0))[1:-1, 1:-1]
    vs, us = np.nonzero(on)
    order = np.argsort(nb[vs, us], kind="stable")  # end pixels (1 neighbour) first
    visited = np.zeros_like(on, bool)
    chains = []
    for k in order:
        v0, u0 = int(vs[k]), int(us[k])
        if visited[v0, u0]:
            continue
        chain = [(v0, u0)]
        visited[v0, u0] = True
        for direction in (0, 1):  # walk forward, then from the start the other way
            v, u = chain[-1] if direction == 0 else chain[0]
            ext = []
            while True:
                nxt = None
                for dv, du in _N4 + _N8D:
                    a, b = v + dv, u + du
                    if 0 <= a < H and 0 <= b < W and on[a, b] and not visited[a, b]:
                        nxt = (a, b)
                        break
                if nxt is None:
                    break
                visited[nxt] = True
                ext.append(nxt)
                v, u = nxt
            chain = chain + ext if direction == 0 else ext[::-1] + chain
        chains.append(np.array(chain))
    return chains


def _resample(q: np.ndarray, step: float = 1.0):
    """Points at equal arc length ``step`` along the polyline ``q``, and for each the index of the
    nearest input point."""
    d = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(d)])
    n = max(int(np.floor(s[-1] / step)) + 1, 2)
    t = np.linspace(0.0, s[-1], n)
    out = np.stack([np.interp(t, s, q[:, 0]), np.interp(t, s, q[:, 1])], 1)
    near = np.clip(np.searchsorted(s, t), 0, len(q) - 1)
    return out, near


def _line_fit(q: np.ndarray):
    """(centroid, unit direction, max distance) of the total-least-squares line through ``q`` (n, d)."""
    c = q.mean(axis=0)
    _, _, vt = np.linalg.svd(q - c, full_matrices=False)
    d = vt[0]
    r = q - c - np.outer((q - c) @ d, d)
    return c, d, float(np.max(np.linalg.norm(r, axis=1))) if len(q) else 0.0


def _turning(q: np.ndarray, w: int) -> np.ndarray:
    """Signed turning angle (rad) at each point between the chords to ± w points (0 near the ends)."""
    n = len(q)
    out = np.zeros(n)
    if n < 2 * w + 1:
        return out
    a = q[w:n - w] - q[:n - 2 * w]
    b = q[2 * w:] - q[w:n - w]
    out[w:n - w] = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1))
    return out


def _runs(labels: np.ndarray) -> list:
    """[(start, stop, label)] of the constant runs of ``labels``."""
    cut = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], cut])
    stops = np.concatenate([cut, [len(labels)]])
    return [(int(a), int(b), int(labels[a])) for a, b in zip(starts, stops)]


def segment_boundary(q: np.ndarray, bright_left: bool, options: StereoOptions | None = None) -> list:
    """Cut a boundary (``q`` (n, 2) px at 1 px spacing, in order) into straight, convex and concave
    segments (§2.1): ``[(start, stop, kind)]`` index ranges (``stop`` exclusive; consecutive ranges
    share no point). ``bright_left``: the brighter side of the boundary is on the left of its
    direction of travel (image axes: u right, v down); curving toward it is convex."""
    o = options or StereoOptions()
    n = len(q)
    w = int(o.corner_window_px)
    turn = np.abs(_turning(q, w))
    thr = np.radians(o.corner_deg)
    corners = []
    for i in range(w, n - w):
        if turn[i] > thr and turn[i] == turn[max(0, i - w):i + w + 1].max():
            if not corners or i - corners[-1] > w:
                corners.append(i)
    bounds = [0] + corners + [n]
    out = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a < max(o.min_segment_px, 2):
            continue
        out += _split_piece(q, a, b, bright_left, o)
    return out


def _shallow_corner(p, o):
    """Index of a shallow corner of ``p``: the point farthest from the chord when both sides are lines
    within ``straight_tol_px``, at least 3 × ``min_segment_px`` long and ``shallow_corner_deg`` apart; None
    otherwise."""
    n = len(p)
    ch = p[-1] - p[0]
    L = float(np.linalg.norm(ch))
    if L == 0 or n < 2 * o.min_segment_px:
        return None
    dist = np.abs(ch[0] * (p[:, 1] - p[0, 1]) - ch[1] * (p[:, 0] - p[0, 0])) / L
    k = int(np.argmax(dist))
    if k < 3 * o.min_segment_px or n - k < 3 * o.min_segment_px:
        return None
    f1, f2 = _line_fit(p[:k + 1]), _line_fit(p[k:])
    if max(f1[2], f2[2]) > o.straight_tol_px:
        return None
    if abs(float(f1[1][0] * f2[1][1] - f1[1][1] * f2[1][0])) < np.sin(np.radians(o.shallow_corner_deg)):
        return None
    return k


def _split_piece(q, a, b, bright_left, o) -> list:
    """Segments of the corner-free piece ``q[a:b]``."""
    p = q[a:b]
    if _line_fit(p)[2] <= o.straight_tol_px:
        return [(a, b, "straight")]
    # a shallow corner (below corner_deg): the farthest point from the chord splits the piece into two
    # straight parts meeting at an angle of at least shallow_corner_deg
    k = _shallow_corner(p, o)
    if k is not None:
        return _split_piece(q, a, a + k, bright_left, o) + _split_piece(q, a + k, b, bright_left, o)
    ps = gaussian_filter1d(p, o.curvature_sigma_px, axis=0, mode="nearest")
    t = np.gradient(ps, axis=0)
    theta = np.unwrap(np.arctan2(t[:, 1], t[:, 0]))
    kappa = gaussian_filter1d(np.gradient(theta), o.curvature_sigma_px, mode="nearest")
    # image axes (v down): a positive d(theta) turns clockwise on screen, i.e. toward the right side
    toward_bright = -kappa if bright_left else kappa
    lab = np.where(np.abs(kappa) < o.straight_kappa, 0, np.where(toward_bright > 0, 1, -1))
    runs = _runs(lab)
    # merge runs shorter than min_segment_px into a neighbour (the shortest first)
    while len(runs) > 1:
        lens = [r[1] - r[0] for r in runs]
        k = int(np.argmin(lens))
        if lens[k] >= o.min_segment_px:
            break
        j = k - 1 if k == len(runs) - 1 or (k > 0 and lens[k - 1] >= lens[k + 1]) else k + 1
        lo, hi = min(runs[k][0], runs[j][0]), max(runs[k][1], runs[j][1])
        runs[min(k, j)] = (lo, hi, runs[j][2])
        del runs[max(k, j)]
        merged = [runs[0]]
        for r in runs[1:]:
            if r[2] == merged[-1][2]:
                merged[-1] = (merged[-1][0], r[1], r[2])
            else:
                merged.append(r)
        runs = merged
    out = []
    for k, (s, e, lb) in enumerate(runs):
        # a short curved run between straight runs (or a straight run and the piece's end) is a
        # rounded corner, not a segment: it is cut out
        nb = [runs[j][2] for j in (k - 1, k + 1) if 0 <= j < len(runs)]
        if lb != 0 and e - s < 2 * o.min_segment_px and nb and all(x == 0 for x in nb):
            continue
        if lb == 0 and _line_fit(p[s:e])[2] > 2 * o.straight_tol_px:
            lb = 1 if np.mean(toward_bright[s:e]) > 0 else -1
        out.append((a + s, a + e, {0: "straight", 1: "convex", -1: "concave"}[lb]))
    return out


def image_boundaries(image, options: StereoOptions | None = None, what: str = "image") -> Boundary2D:
    """The 2D B-rep of one image (steps 1–3 of the module docstring). Raises :class:`StereoError` when
    the image holds no edge."""
    o = options or StereoOptions()
    gray = as_gray(image)
    E = subpixel_edges(gray, sigma=o.edge_sigma, low=o.edge_low, high=o.edge_high)
    if len(E) == 0:
        raise StereoError(what, "no edges found (a blank or featureless image?)")
    H, W = gray.shape
    index = -np.ones((H, W), np.int64)
    index[E.pixel[:, 1], E.pixel[:, 0]] = np.arange(len(E))
    segments, joints = [], []
    chain_ends = []  # (first segment, last segment) per kept boundary
    for chain in _trace(index >= 0):
        ids = index[chain[:, 0], chain[:, 1]]
        qr = E.q[ids]
        if len(qr) < 2 or np.sum(np.linalg.norm(np.diff(qr, axis=0), axis=1)) < o.min_boundary_px:
            continue
        q, near = _resample(qr)
        nrm = E.normal[ids][near]
        t = np.gradient(q, axis=0)
        # left normal of the travel direction in image axes (v down) is (t_v, -t_u)
        bright_left = float(np.sum(nrm[:, 0] * t[:, 1] - nrm[:, 1] * t[:, 0])) > 0
        pieces = segment_boundary(q, bright_left, o)
        if not pieces:
            continue
        b = len(chain_ends)
        first = len(segments)
        for k, (s, e, kind) in enumerate(pieces):
            segments.append(Segment2D(q[s:e], nrm[s:e], kind, b))
            if k > 0 and s - pieces[k - 1][1] <= 3 * o.min_segment_px:  # adjacent, or a corner cut out
                joints.append((len(segments) - 2, 1, len(segments) - 1, 0))
        chain_ends.append((first, len(segments) - 1))
    if not segments:
        raise StereoError(what, f"no edge chain of at least {o.min_boundary_px:g} px")
    # joints between boundary ends near each other (junctions, closed boundaries, gaps of Canny)
    taken = {(i, e) for i, e, _, _ in joints} | {(j, e) for _, _, j, e in joints}
    ends = [np.concatenate([s.q, np.zeros((len(s.q), 1))], 1) for s in segments]
    for i, ei, j, ej in join_ends(ends, o.joint_gap_px):
        if (i, ei) in taken or (j, ej) in taken or (i == j):
            continue
        joints.append((i, ei, j, ej))
        taken |= {(i, ei), (j, ej)}
    return Boundary2D(segments, sorted(joints))


# ================================================================================================
# Stereo
# ================================================================================================


def _check_inputs(left_image, right_image, left_camera, right_camera):
    for what, cam in (("left camera", left_camera), ("right camera", right_camera)):
        if not isinstance(cam, Camera):
            raise StereoError(what, f"not an lp.camera.Camera but {type(cam).__name__}")
        I = cam.intrinsics
        if I is None or not (I.width and I.height):
            raise StereoError(what, "has no image size (give the intrinsics width and height)")
        if not all(np.isfinite(I.vector())) or not (I.fx > 0 and I.fy > 0):
            raise StereoError(what, "has no usable intrinsics (focal lengths must be positive and finite)")
    for what, img, cam in (("left image", left_image, left_camera), ("right image", right_image, right_camera)):
        a = np.asarray(img)
        if a.ndim not in (2, 3) or a.size == 0:
            raise StereoError(what, f"not a gray or BGR image (shape {a.shape})")
        if a.shape[:2] != (cam.intrinsics.height, cam.intrinsics.width):
            raise StereoError(what, f"is {a.shape[1]}x{a.shape[0]} px but its camera '{cam.name}' is "
                                    f"{cam.intrinsics.width}x{cam.intrinsics.height}")
    b = float(np.linalg.norm(right_camera.pose.C_world - left_camera.pose.C_world))
    if not b > 1e-9 * (1.0 + float(np.linalg.norm(left_camera.pose.C_world))):
        raise StereoError("cameras", "the two projection centres coincide (no baseline, no depth)")


def _midpoints(C1, d1, C2, d2):
    """Midpoints of the closest approach of rays C1 + s d1 and C2 + t d2 (d (N, 3)), with s, t, gap."""
    w = C1 - C2
    a = np.sum(d1 * d1, 1)
    b = np.sum(d1 * d2, 1)
    c = np.sum(d2 * d2, 1)
    d = d1 @ w
    e = d2 @ w
    den = a * c - b * b
    den = np.where(np.abs(den) < 1e-15, np.nan, den)
    s = (b * e - c * d) / den
    t = (a * e - b * d) / den
    P1 = C1 + s[:, None] * d1
    P2 = C2 + t[:, None] * d2
    return 0.5 * (P1 + P2), s, t, np.linalg.norm(P1 - P2, axis=1)


def _unit_rows(v):
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


class _Side:
    """Per-image arrays of all segment points: pixels, undistorted normalised homogeneous coordinates,
    unit tangents and normals, segment index."""

    def __init__(self, b2d: Boundary2D, cam: Camera):
        self.b = b2d
        self.cam = cam
        self.q = np.concatenate([s.q for s in b2d.segments])
        self.normal = np.concatenate([s.normal for s in b2d.segments])
        self.seg = np.concatenate([np.full(len(s.q), i) for i, s in enumerate(b2d.segments)])
        self.tangent = np.concatenate([_unit_rows(np.gradient(s.q, axis=0)) for s in b2d.segments])
        x, y = cam.intrinsics.normalized_from_pixels(self.q)
        self.xh = np.stack([x, y, np.ones_like(x)], 1)
        self.start = np.concatenate([[0], np.cumsum([len(s.q) for s in b2d.segments])])


def _epipolar_dirs(cam: Camera, P, b):
    """Unit image directions in which points P (N, 3) move when shifted along the baseline unit b."""
    d = cam.project(P + b) - cam.project(P)
    return _unit_rows(d)


def _compatible(k1: str, k2: str) -> bool:
    return (k1 == "straight") == (k2 == "straight")


def _match_candidates(L: _Side, R: _Side, i0: int, i1: int, E: np.ndarray, o: StereoOptions, b, depth_ok):
    """Candidate matches of left points i0:i1 (one left segment): list of (left index, right segment,
    right arc position, 3D point)."""
    f = 0.5 * (L.cam.intrinsics.fx + L.cam.intrinsics.fy)
    lines = L.xh[i0:i1] @ E.T  # right epipolar lines, (n, 3)
    lines /= np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
    dist = (lines @ R.xh.T) * f  # (n, M) signed distance (px) of right points to the lines
    same = R.seg[:-1] == R.seg[1:]
    # a sign change between neighbours; a point on the line counts once (with the next), a left point at
    # the epipole (line of zero length: NaN distances) crosses nothing
    pos = dist > 0
    cross = (pos[:, :-1] != pos[:, 1:]) & np.isfinite(dist[:, :-1]) & np.isfinite(dist[:, 1:]) & same[None, :]
    li, k = np.nonzero(cross)
    if len(li) == 0:
        return []
    t = dist[li, k] / (dist[li, k] - dist[li, k + 1])
    qr = R.q[k] + t[:, None] * (R.q[k + 1] - R.q[k])
    gi = i0 + li
    C1, d1 = L.cam.ray(L.q[gi])
    C2, d2 = R.cam.ray(qr)
    P, s_, t_, gap = _midpoints(C1, d1, C2, d2)
    ok = np.isfinite(P).all(1) & (s_ > 0) & (t_ > 0)
    if not ok.any():
        return []
    li, k, t, gi, qr, P = li[ok], k[ok], t[ok], gi[ok], qr[ok], P[ok]
    zL = L.cam.pose.to_cam(P)[:, 2]
    keep = depth_ok(zL)
    dl = _epipolar_dirs(L.cam, P, b)
    dr = _epipolar_dirs(R.cam, P, b)
    nl = L.normal[gi]
    nr = R.normal[k]
    tl = L.tangent[gi]
    tr = R.tangent[k]
    keep &= np.sign(np.sum(nl * dl, 1)) == np.sign(np.sum(nr * dr, 1))
    smin = np.sin(np.radians(o.min_epipolar_angle_deg))
    keep &= (np.abs(tl[:, 0] * dl[:, 1] - tl[:, 1] * dl[:, 0]) >= smin)
    keep &= (np.abs(tr[:, 0] * dr[:, 1] - tr[:, 1] * dr[:, 0]) >= smin)
    keep &= np.abs(tl[:, 0] * tr[:, 1] - tl[:, 1] * tr[:, 0]) <= np.sin(np.radians(o.max_orientation_deg))
    rs = R.seg[k]
    pos = k - R.start[rs] + t
    return [(int(gi[j]), int(rs[j]), float(pos[j]), P[j]) for j in np.flatnonzero(keep)]


def _pairs(cands: list, L: _Side, R: _Side, iseg: int, o: StereoOptions) -> list:
    """The segment pairs of one left segment: ``[(support, iseg, right segment, {left index: (arc
    position, 3D point)})]`` for right segments of a compatible kind with at least ``min_support``
    points, the arc position along the right segment running monotonically along the left one (where
    an epipolar line crosses the right segment twice, the crossing nearest the monotone run is kept)."""
    kind = L.b.segments[iseg].kind
    by_r = {}
    for gi, rs, pos, P in cands:
        if _compatible(kind, R.b.segments[rs].kind):
            by_r.setdefault(rs, {}).setdefault(gi, []).append((pos, P))
    out = []
    for rs, d in by_r.items():
        if len(d) < o.min_support:
            continue
        uniq = np.array([i for i in sorted(d) if len(d[i]) == 1])
        if len(uniq) < o.min_support:
            continue
        up = np.array([d[i][0][0] for i in uniq])
        dp = np.diff(up)
        sgn = 1.0 if np.sum(dp > 0) >= np.sum(dp < 0) else -1.0
        good = np.concatenate([[True], sgn * dp >= -0.5])
        ui, up = uniq[good].astype(float), up[good]
        if len(ui) < o.min_support:
            continue
        m = {}
        for i in sorted(d):
            expect = float(np.interp(i, ui, up))
            errs = [abs(c[0] - expect) for c in d[i]]
            j = int(np.argmin(errs))
            if errs[j] <= 3.0:
                m[int(i)] = d[i][j]
        if len(m) >= o.min_support:
            out.append((len(m), iseg, rs, m))
    return out


def _assign(pairs: list, o: StereoOptions) -> dict:
    """Uniqueness: pairs are taken by decreasing support; a pair's points whose right arc position
    (rounded to 1 px) is already used by a stronger pair, or whose left point is already matched, are
    dropped. Returns {left segment: {left index: 3D point}}."""
    used_r, used_l, out = set(), set(), {}
    for support, iseg, rs, m in sorted(pairs, key=lambda p: (-p[0], p[1], p[2])):
        keep = {i: P for i, (pos, P) in m.items()
                if i not in used_l and (rs, int(round(pos))) not in used_r}
        if len(keep) < o.min_support:
            continue
        for i, (pos, _) in m.items():
            if i in keep:
                used_r.add((rs, int(round(pos))))
        used_l |= set(keep)
        out.setdefault(iseg, {}).update(keep)
    return out


def _clean(L: _Side, iseg: int, m: dict, tol: float, o: StereoOptions) -> dict:
    """Drop 3D outliers of one left segment's matches: for a straight segment, points farther than
    ``tol`` (mm) from a line fitted to them (refitted to the inliers twice); for a curved one, points
    whose depth along the ray differs by more than ``tol`` from the running median of 9 neighbours."""
    idx = np.array(sorted(m))
    P = np.array([m[i] for i in idx])
    if L.b.segments[iseg].kind == "straight":
        inl = np.ones(len(P), bool)
        for it in range(3):
            if np.count_nonzero(inl) < 2:
                break
            c, u, _ = _line_fit(P[inl])
            r = np.linalg.norm(P - c - np.outer((P - c) @ u, u), axis=1)
            # first trim from the median, so that a large group of outliers cannot hold the fit
            inl = r <= max(tol, 3.0 * float(np.median(r))) if it == 0 else r <= tol
    else:
        z = np.linalg.norm(P - L.cam.pose.C_world, axis=1)
        inl = np.abs(z - median_filter(z, size=9, mode="nearest")) <= tol
    return {int(i): P[k] for k, i in enumerate(idx) if inl[k]}


def _closest_on_line(C, d, A, u):
    """Points of the line A + λ u closest to rays C + s d (d (N, 3)); also λ."""
    w = A - C
    b = d @ u
    den = 1.0 - b * b
    den = np.where(den < 1e-12, np.nan, den)
    lam = ((d @ w) * b - w @ u) / den
    return A + lam[:, None] * u, lam


def _fill(L: _Side, iseg: int, matched: dict, o: StereoOptions) -> dict:
    """Fill the ill-conditioned gaps (≤ max_fill_px) between matched points of one left segment."""
    seg = L.b.segments[iseg]
    i0 = L.start[iseg]
    idx = np.array(sorted(matched)) - i0
    if len(idx) < 2:
        return matched
    P = np.array([matched[i0 + i] for i in idx])
    C, d = L.cam.ray(seg.q)
    out = dict(matched)
    if seg.kind == "straight":
        c, u, _ = _line_fit(P)
    depth = np.sum((P - C) * d[idx], 1)
    lo, hi = int(idx[0]), int(idx[-1])
    for i in range(lo, hi + 1):
        if i0 + i in out:
            continue
        k = np.searchsorted(idx, i)
        a, bb = idx[k - 1], idx[k]
        if bb - a > o.max_fill_px:
            continue
        if seg.kind == "straight":
            p, _ = _closest_on_line(C, d[i:i + 1], c, u)
            if np.isfinite(p).all():
                out[i0 + i] = p[0]
        else:
            z = np.interp(i, [a, bb], [depth[k - 1], depth[k]])
            out[i0 + i] = C + z * d[i]
    return out


def _anchors(L: _Side, iseg: int, points: dict, o: StereoOptions):
    """3D anchors of the two ends of the unmatched straight left segment ``iseg`` (None where an end
    has no matched straight neighbour)."""
    segs = L.b.segments
    s = segs[iseg]
    cS, uS, _ = _line_fit(s.q)
    res = []
    for end in (0, 1):
        qe = s.q[0] if end == 0 else s.q[-1]
        best = None
        for j, t in enumerate(segs):
            if j == iseg or t.kind != "straight" or j not in points or len(points[j]) < o.min_support:
                continue
            dj = min(np.linalg.norm(t.q[0] - qe), np.linalg.norm(t.q[-1] - qe))
            if dj > 2 * o.joint_gap_px or (best is not None and dj >= best[0]):
                continue
            best = (dj, j)
        if best is None:
            res.append(None)
            continue
        t = segs[best[1]]
        cT, uT, _ = _line_fit(t.q)
        # corner pixel: intersection of the two image lines
        M = np.stack([uS, -uT], 1)
        if abs(np.linalg.det(M)) < np.sin(np.radians(20.0)):
            corner = qe
        else:
            lam = np.linalg.solve(M, cT - cS)
            corner = cS + lam[0] * uS
            if np.linalg.norm(corner - qe) > 3 * o.joint_gap_px:
                corner = qe
        P = np.array(list(points[best[1]].values()))
        c3, u3, _ = _line_fit(P)
        C, d = L.cam.ray(corner)
        p, _ = _closest_on_line(C, d[None, :], c3, u3)
        res.append(p[0] if np.isfinite(p).all() else None)
    return res


def _planar(L: _Side, R: _Side, iseg: int, points: dict, o: StereoOptions):
    """3D points of the unmatched left segment ``iseg`` on the plane of the 3D points of its matched
    neighbours (an end within 2 × ``joint_gap_px`` of one of its ends): a planar boundary such as a
    circle's rim continued across its ill-conditioned part. None when there are no such neighbours,
    their points are nearly collinear (second singular value below 10 % of the first) or not planar
    (RMS off the plane above ``outlier_px`` at their depth), a ray meets the plane at less than 10°,
    or fewer than half the points project within ``epipolar_tol_px`` of a right-image boundary."""
    s = L.b.segments[iseg]
    nb = set()
    for j in points:
        t = L.b.segments[j]
        gap = min(np.linalg.norm(a - b) for a in (s.q[0], s.q[-1]) for b in (t.q[0], t.q[-1]))
        if gap <= 2 * o.joint_gap_px:
            nb.add(j)
    if not nb:
        return None
    P = np.concatenate([np.array(list(points[j].values())) for j in sorted(nb)])
    if len(P) < 3:
        return None
    c = P.mean(axis=0)
    _, sv, vt = np.linalg.svd(P - c, full_matrices=False)
    if sv[1] < 0.1 * sv[0]:
        return None
    n = vt[2]
    Z = float(np.median(L.cam.pose.to_cam(P)[:, 2]))
    f = 0.5 * (L.cam.intrinsics.fx + L.cam.intrinsics.fy)
    tol = o.outlier_px * Z * Z / (f * np.linalg.norm(R.cam.pose.C_world - L.cam.pose.C_world))
    if sv[2] / np.sqrt(len(P)) > tol:
        return None
    s = L.b.segments[iseg]
    C, d = L.cam.ray(s.q)
    dn = d @ n
    if np.any(np.abs(dn) < np.sin(np.radians(10.0))):
        return None
    lam = ((c - C) @ n) / dn
    if np.any(lam <= 0):
        return None
    X = C + lam[:, None] * d
    if _right_support(R, X, o.epipolar_tol_px) < 0.5:
        return None
    i0 = L.start[iseg]
    return {i0 + k: X[k] for k in range(len(X))}


def _right_support(R: _Side, P, tol: float) -> float:
    """The fraction of points P (N, 3) that project within ``tol`` px of a right-image boundary point."""
    d, _ = cKDTree(R.q).query(R.cam.project(P))
    return float(np.mean(d <= tol))


def stereo_boundaries(left_image, right_image, left_camera, right_camera,
                      options: StereoOptions | None = None, pool=None) -> Boundaries3D:
    """The 3D B-rep of a calibrated stereo pair (module docstring).

    ``left_image``, ``right_image``: numpy arrays (uint8 gray or BGR) of the sizes of their cameras;
    ``left_camera``, ``right_camera``: posed :class:`lp.camera.Camera` (distortion allowed).
    Returns a :class:`lp.recognition.data.Boundaries3D`: one segment per left-image segment that got
    3D points (in its order), its kind from the left image, joints from the left image's boundaries,
    ``viewpoints`` the two projection centres, ``sigma`` = √2 · ``point_sigma_px`` · Z² / (f B) at the
    median depth Z of the points (f the mean focal length, B the baseline; the normal-case depth σ),
    ``source`` ``"stereo"``. Raises :class:`StereoError` for no edges, a camera without intrinsics or
    image size, an image of the wrong size, coincident projection centres.

    ``pool``: None, or an executor (``concurrent.futures``) on which the right image's boundaries are
    found while the caller does the left image's (the same result).
    """
    o = options or StereoOptions()
    _check_inputs(left_image, right_image, left_camera, right_camera)
    right_job = None if pool is None else pool.submit(image_boundaries, right_image, o, "right image")
    L = _Side(image_boundaries(left_image, o, "left image"), left_camera)
    R = _Side(image_boundaries(right_image, o, "right image") if right_job is None else right_job.result(),
              right_camera)
    RL, CL = left_camera.pose.R_cam_world, left_camera.pose.C_world
    RR, CR = right_camera.pose.R_cam_world, right_camera.pose.C_world
    Rrel = RR @ RL.T
    t = RR @ (CL - CR)
    E = skew(t) @ Rrel
    baseline = CR - CL
    b = baseline / np.linalg.norm(baseline)

    def depth_ok(z):
        ok = z > 0
        if o.depth_range is not None:
            ok &= (z >= o.depth_range[0]) & (z <= o.depth_range[1])
        return ok

    f = 0.5 * (left_camera.intrinsics.fx + left_camera.intrinsics.fy)
    pairs = []
    for iseg in range(len(L.b.segments)):
        i0, i1 = L.start[iseg], L.start[iseg + 1]
        cands = _match_candidates(L, R, i0, i1, E, o, b, depth_ok)
        if cands:
            pairs += _pairs(cands, L, R, iseg, o)
    points = {}
    for iseg, m in _assign(pairs, o).items():
        P = np.array(list(m.values()))
        Z = float(np.median(left_camera.pose.to_cam(P)[:, 2]))
        tol = o.outlier_px * Z * Z / (f * np.linalg.norm(baseline))
        m = _clean(L, iseg, m, tol, o)
        if len(m) >= max(o.min_support, o.min_matched_fraction * len(L.b.segments[iseg].q)):
            points[iseg] = _fill(L, iseg, m, o)
    # unmatched straight segments from their end anchors
    for iseg, s in enumerate(L.b.segments):
        if iseg in points or s.kind != "straight":
            continue
        A, B = _anchors(L, iseg, points, o)
        if A is None or B is None or np.linalg.norm(B - A) < 1e-6:
            continue
        u = (B - A) / np.linalg.norm(B - A)
        C, d = left_camera.ray(s.q)
        p, lam = _closest_on_line(C, d, A, u)
        ln = float(np.linalg.norm(B - A))
        ok = np.isfinite(p).all(1) & (lam >= -0.05 * ln) & (lam <= 1.05 * ln)
        ok &= depth_ok(left_camera.pose.to_cam(np.where(np.isfinite(p), p, 0.0))[:, 2])  # in front, in range
        if np.count_nonzero(ok) >= 2 and _right_support(R, p[ok], o.epipolar_tol_px) >= 0.5:
            points[iseg] = {L.start[iseg] + i: p[i] for i in np.flatnonzero(ok)}
    # unmatched curved segments between matched neighbours: onto the plane of the neighbours' points
    for iseg, s in enumerate(L.b.segments):
        if iseg in points or s.kind == "straight":
            continue
        p = _planar(L, R, iseg, points, o)
        if p is not None:
            points[iseg] = p
    keep = sorted(points)
    new = {old: k for k, old in enumerate(keep)}
    segs = [np.array([points[i][j] for j in sorted(points[i])]) for i in keep]
    kinds = [L.b.segments[i].kind for i in keep]
    joints = [(new[i], ei, new[j], ej) for i, ei, j, ej in L.b.joints if i in new and j in new]
    joints = sorted((a, ea, c, ec) if a < c else (c, ec, a, ea) for a, ea, c, ec in joints)
    sigma = None
    if segs:
        allp = np.concatenate(segs)
        Z = float(np.median(left_camera.pose.to_cam(allp)[:, 2]))
        f = 0.5 * (left_camera.intrinsics.fx + left_camera.intrinsics.fy)
        sigma = float(np.sqrt(2.0) * o.point_sigma_px * Z * Z / (f * np.linalg.norm(baseline)))
    return Boundaries3D(segs, kinds, joints, np.stack([CL, CR]), sigma, "stereo")


# ================================================================================================
# CSV
# ================================================================================================


def straight_3d(p: np.ndarray, rel_tol: float = 0.02) -> bool:
    """The 3D straightness test of :func:`read_points_csv`: at least 3 points whose RMS distance to
    their fitted line is at most ``rel_tol`` × the segment's length (its extent along the line). A
    quarter circle has an RMS of about 6 % of its length; stereo points of a straight edge (σ 0.5 mm
    over 40 mm and more) about 1 %."""
    p = np.asarray(p, float)
    if len(p) < 3:
        return False
    c, u, _ = _line_fit(p)
    s = (p - c) @ u
    length = float(s.max() - s.min())
    r = p - c - np.outer(s, u)
    rms = float(np.sqrt(np.mean(np.sum(r * r, axis=1))))
    return length > 0 and rms <= rel_tol * length


def read_points_csv(path, join_gap: float | None = None) -> Boundaries3D:
    """3D edge points from CSV: a header line naming the columns ``x,y,z`` (mm, world) and optionally
    ``segment`` (any order; blank lines and lines starting with ``#`` are skipped), one point a row.

    - with ``segment`` (an integer label per row): the rows of a label, in file order, are one segment;
      segments come in the order their labels first appear;
    - without it: consecutive rows form a segment until the distance to the next row exceeds
      ``join_gap`` (default: 3 × the median distance between consecutive rows).

    Kinds are ``straight`` where :func:`straight_3d` holds, else ``curve``; joints are
    :func:`lp.recognition.data.join_ends` of the segments with ``max_gap = join_gap`` (default as above,
    the median taken within segments). ``viewpoints`` are unknown ((0, 3)), ``sigma`` None, ``source``
    the path. Raises :class:`lp.errors.InputError` naming the file and line for: a missing, unreadable
    or empty file; a missing header or column, an unknown column; a wrong number of fields; a
    non-numeric or non-finite value; a segment label that is not an integer; a segment of fewer than 2
    points; a ``join_gap`` that is not a positive number.
    """
    path = Path(path)
    if join_gap is not None and not (np.isfinite(join_gap) and join_gap > 0):
        raise InputError(path, None, f"join_gap must be a positive number of mm, not {join_gap}")
    data, lines = read_csv_table(path, CSV_COLUMNS, optional=("segment",))
    p = np.stack([np.asarray(data[c], float) for c in CSV_COLUMNS], 1)
    lines = np.asarray(lines)
    groups = []  # (row indices)
    if "segment" in data:
        labels = {}
        for r, (lab, ln) in enumerate(zip(data["segment"], lines)):
            if lab != int(lab):
                raise InputError(path, f"line {ln}, column 'segment'", f"{lab:g} is not an integer label")
            labels.setdefault(int(lab), []).append(r)
        groups = list(labels.values())
        spacing = [np.linalg.norm(np.diff(p[g], axis=0), axis=1) for g in groups if len(g) > 1]
    else:
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        spacing = [steps]
        gap = join_gap if join_gap is not None else (3.0 * float(np.median(steps)) if len(steps) else 1.0)
        cut = np.flatnonzero(steps > gap) + 1
        groups = [list(g) for g in np.split(np.arange(len(p)), cut)]
    for g in groups:
        if len(g) < 2:
            where = f"line {lines[g[0]]}"
            what = (f"segment {int(data['segment'][g[0]])} has a single point" if "segment" in data
                    else "a single point between gaps larger than join_gap")
            raise InputError(path, where, f"{what}; a segment needs at least 2 points")
    if join_gap is None:
        sp = np.concatenate(spacing) if spacing else np.zeros(0)
        join_gap = 3.0 * float(np.median(sp)) if len(sp) and np.median(sp) > 0 else 1.0
    segs = [p[g] for g in groups]
    for g, s in zip(groups, segs):
        if np.all(np.linalg.norm(s - s[0], axis=1) == 0):
            raise InputError(path, f"line {lines[g[0]]}", "the segment's points all coincide")
    kinds = ["straight" if straight_3d(s) else "curve" for s in segs]
    return Boundaries3D(segs, kinds, join_ends(segs, join_gap), np.zeros((0, 3)), None, str(path))


def write_points_csv(path, boundaries: Boundaries3D) -> Path:
    """Write the data points of ``boundaries`` as ``x,y,z,segment`` (segment 1-based, ``repr`` floats so
    that :func:`read_points_csv` reads the same numbers back); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        f.write("x,y,z,segment\n")
        for i, s in enumerate(boundaries.segments):
            for x, y, z in s:
                f.write(f"{float(x)!r},{float(y)!r},{float(z)!r},{i + 1}\n")
    return path
