"""Image features with OpenCV: gradients, subpixel edge points, line segments, ellipses, image noise.

Pixel convention (docs/conventions.md): the centre of the top-left pixel is (0, 0), u to the right,
v down. Every coordinate returned here follows it (OpenCV's line detectors are checked against it in
tests/test_features.py).

- :class:`GradientFilter` / :func:`gradient`: derivative-of-Gaussian filters (separable, correlation
  form, normalised so that a unit ramp has gradient 1); also the second derivatives for ridges.
  The filters are explicit so that a response's sensitivity to every pixel is known: that is what
  :mod:`lp.image.association` uses to give each edge point an a priori σ from the image noise.
- :func:`subpixel_edges`: Canny on those gradients, then, at every edge pixel, a quadratic fit of
  |∇I| at the pixel and its two neighbours across the edge (along the image axis closest to the
  gradient, Devernay's choice, or along the gradient with bilinear interpolation).
- :func:`line_segments`: OpenCV's FastLineDetector (opencv-contrib) or LSD.
- :func:`ellipses`: Canny edge pixels linked by 8-connectivity, ``cv2.fitEllipse`` on each chain's
  subpixel points; starting values for circles and spheres.
- :func:`estimate_noise`: the gray-level noise σ from the image itself (Immerkær's Laplacian-difference
  mask, median form: robust to edges).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "GradientFilter", "gradient", "hessian", "EdgePoints", "subpixel_edges", "LineSegments", "line_segments",
    "available_line_detectors", "Ellipse", "ellipses", "estimate_noise", "bilinear", "as_gray", "parabola_peak",
]


# ================================================================================================
# Images and filters
# ================================================================================================


def as_gray(image) -> np.ndarray:
    """A 2-D float64 gray image from uint8/uint16/float, gray or BGR(A)."""
    img = np.asarray(image)
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
        elif img.shape[2] == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        else:
            img = img[:, :, 0]
    if img.ndim != 2:
        raise ValueError(f"an image must be 2-D (gray) or 3-D (color), not of shape {np.shape(image)}")
    return img.astype(np.float64)


@dataclass(frozen=True)
class GradientFilter:
    """Separable derivative-of-Gaussian filters of scale ``sigma`` (px).

    In correlation form (``out(x) = Σ_i k[i] I(x + i − r)``): ``smooth`` sums to 1; ``deriv[i] ∝ i G(i)``
    with Σ i·deriv[i] = 1, so ``gx = I ⋆ (deriv along u, smooth along v)`` is the slope of a ramp;
    ``deriv2`` is the second derivative (Σ i²/2·deriv2[i] = 1, Σ deriv2 = 0). ``sigma = 0`` gives
    the Sobel filters (central difference across, [1 2 1]/4 along).
    """

    sigma: float = 1.0

    @property
    def radius(self) -> int:
        """Half-width r (px) of the kernels: ⌈3σ⌉, at least 1 (1 for the Sobel filters)."""
        return 1 if self.sigma <= 0 else max(1, int(np.ceil(3.0 * self.sigma)))

    def kernels(self):
        """(smooth, deriv, deriv2) 1-D kernels of length 2·radius + 1."""
        r = self.radius
        i = np.arange(-r, r + 1, dtype=float)
        if self.sigma <= 0:
            return np.array([0.25, 0.5, 0.25]), np.array([-0.5, 0.0, 0.5]), np.array([1.0, -2.0, 1.0])
        g = np.exp(-0.5 * (i / self.sigma) ** 2)
        g /= g.sum()
        d = i * g
        d /= np.sum(i * d)
        d2 = (i * i / self.sigma**2 - 1.0) * g
        d2 -= g * d2.sum() / g.sum()  # zero sum: a constant has no curvature
        d2 /= np.sum(0.5 * i * i * d2)
        return g, d, d2

    def noise_gain(self) -> float:
        """σ of a first-derivative response per unit σ of white pixel noise (‖kernel‖₂)."""
        g, d, _ = self.kernels()
        return float(np.sqrt(np.sum(d * d) * np.sum(g * g)))


def gradient(image, sigma: float = 1.0):
    """(gu, gv): the derivatives of the image along u (columns) and v (rows), float64, replicated
    border (:class:`GradientFilter` of scale ``sigma``)."""
    img = as_gray(image)
    g, d, _ = GradientFilter(sigma).kernels()
    gu = cv2.sepFilter2D(img, cv2.CV_64F, d, g, borderType=cv2.BORDER_REPLICATE)
    gv = cv2.sepFilter2D(img, cv2.CV_64F, g, d, borderType=cv2.BORDER_REPLICATE)
    return gu, gv


def hessian(image, sigma: float = 1.0):
    """(huu, huv, hvv): second derivatives (same filters), for ridge (line) responses."""
    img = as_gray(image)
    g, d, d2 = GradientFilter(sigma).kernels()
    huu = cv2.sepFilter2D(img, cv2.CV_64F, d2, g, borderType=cv2.BORDER_REPLICATE)
    hvv = cv2.sepFilter2D(img, cv2.CV_64F, g, d2, borderType=cv2.BORDER_REPLICATE)
    huv = cv2.sepFilter2D(img, cv2.CV_64F, d, d, borderType=cv2.BORDER_REPLICATE)
    return huu, huv, hvv


def bilinear(img: np.ndarray, u, v) -> np.ndarray:
    """Exact bilinear interpolation of a 2-D float array at (u, v) (pixel centres at integers),
    border values replicated. Unlike ``cv2.remap`` the weights are not quantised to 1/32 px."""
    H, W = img.shape
    u = np.clip(np.asarray(u, float), 0.0, W - 1.0)
    v = np.clip(np.asarray(v, float), 0.0, H - 1.0)
    u0 = np.minimum(np.floor(u).astype(np.int64), W - 2 if W > 1 else 0)
    v0 = np.minimum(np.floor(v).astype(np.int64), H - 2 if H > 1 else 0)
    a, b = u - u0, v - v0
    u1, v1 = np.minimum(u0 + 1, W - 1), np.minimum(v0 + 1, H - 1)
    return ((1 - a) * (1 - b) * img[v0, u0] + a * (1 - b) * img[v0, u1]
            + (1 - a) * b * img[v1, u0] + a * b * img[v1, u1])


def parabola_peak(a, b, c):
    """Offset of the vertex of the parabola through (−1, a), (0, b), (1, c): 0.5 (a − c)/(a − 2b + c),
    and the denominator (negative at a maximum)."""
    a, b, c = (np.asarray(x, float) for x in (a, b, c))
    D = a - 2.0 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(D < 0, 0.5 * (a - c) / np.where(D < 0, D, -1.0), 0.0)
    return np.clip(off, -0.5, 0.5), D


def estimate_noise(image, exclude_saturated: bool = True) -> float:
    """σ of additive white noise in gray levels, from the image itself.

    Immerkær's mask N = [[1, −2, 1], [−2, 4, −2], [1, −2, 1]] cancels every locally linear (and most
    smooth) signal; on white noise of σ its response has σ·‖N‖ = 6σ. The median of |I ⋆ N| / 0.6745
    makes it robust to the edges and texture of the image (a minority of the pixels). Quantisation
    to integers adds about 1/√12 gray. ``exclude_saturated``: pixels whose 3 × 3 neighbourhood touches
    the image's extreme gray levels (clipped noise, e.g. a black background) are left out when other
    pixels remain.
    """
    img = as_gray(image)
    if min(img.shape) < 3:
        raise ValueError("the image is too small to estimate its noise")
    N = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], float)
    r = np.abs(cv2.filter2D(img, cv2.CV_64F, N, borderType=cv2.BORDER_REPLICATE))[1:-1, 1:-1]
    if exclude_saturated:
        lo, hi = float(img.min()), float(img.max())
        sat = ((img <= lo) | (img >= hi)).astype(np.uint8)
        near = cv2.dilate(sat, np.ones((3, 3), np.uint8))[1:-1, 1:-1] > 0
        if np.count_nonzero(~near) >= 100:
            r = r[~near]
    if np.all(r == np.round(r)):  # integer responses: dither so that the median is not an integer step
        r = np.abs(r + np.random.default_rng(0).uniform(-0.5, 0.5, r.shape))
    return float(np.median(r) / 0.6745 / 6.0)


# ================================================================================================
# Subpixel edges
# ================================================================================================


@dataclass
class EdgePoints:
    """Subpixel edge points: ``q`` (N, 2) px, ``normal`` (N, 2) unit gradient directions (dark → bright),
    ``strength`` (N,) |∇I| at the edge pixel, ``pixel`` (N, 2) int (u, v) of the Canny pixel, ``offset``
    (N,) the subpixel shift found (px, along the fitting direction)."""

    q: np.ndarray
    normal: np.ndarray
    strength: np.ndarray
    pixel: np.ndarray
    offset: np.ndarray

    def __len__(self):
        return len(self.q)


def _canny_map(gu, gv, low, high):
    mag = np.hypot(gu, gv)
    scale = 30000.0 / max(float(mag.max()), 1e-12)
    du = np.clip(np.rint(gu * scale), -32767, 32767).astype(np.int16)
    dv = np.clip(np.rint(gv * scale), -32767, 32767).astype(np.int16)
    return cv2.Canny(du, dv, float(low * scale), float(high * scale), L2gradient=True) > 0, mag


def subpixel_edges(image, sigma: float = 1.0, low: float | None = None, high: float | None = None,
                   along: str = "axis", border: int = 2) -> EdgePoints:
    """Canny edge pixels refined to subpixel positions.

    Gradients by :func:`gradient` (scale ``sigma``); Canny's hysteresis thresholds ``low``/``high`` are
    in gray levels per pixel of |∇I| (default: 4 and 8 times the noise σ of a gradient component, from
    :func:`estimate_noise`, at least 1 and 2). At each edge pixel p a parabola is fitted to |∇I| at
    p − e, p, p + e and the point moved to its vertex, e being

    - ``along="axis"`` (default): the unit image axis closest to the gradient (Devernay 1995; |∇I| at
      pixel centres, no interpolation). The point moves along that axis: it stays on the edge;
    - ``along="normal"``: the unit gradient direction, |∇I| bilinearly interpolated.

    Pixels within ``border`` of the image border are dropped.
    """
    if along not in ("axis", "normal"):
        raise ValueError("along must be 'axis' or 'normal'")
    img = as_gray(image)
    gu, gv = gradient(img, sigma)
    if low is None or high is None:
        ng = estimate_noise(img) * GradientFilter(sigma).noise_gain()
        low = max(4.0 * ng, 1.0) if low is None else low
        high = max(8.0 * ng, 2.0) if high is None else high
    edges, mag = _canny_map(gu, gv, low, high)
    H, W = img.shape
    b = max(int(border), 1)
    edges[:b, :] = edges[-b:, :] = False
    edges[:, :b] = edges[:, -b:] = False
    v, u = np.nonzero(edges)
    m0 = mag[v, u]
    n = np.stack([gu[v, u], gv[v, u]], 1) / np.maximum(m0, 1e-300)[:, None]
    if along == "axis":
        horiz = np.abs(n[:, 0]) >= np.abs(n[:, 1])
        du, dv = horiz.astype(int), (~horiz).astype(int)
        a, c = mag[v - dv, u - du], mag[v + dv, u + du]
        off, _ = parabola_peak(a, m0, c)
        q = np.stack([u + off * du, v + off * dv], 1).astype(float)
    else:
        a = bilinear(mag, u - n[:, 0], v - n[:, 1])
        c = bilinear(mag, u + n[:, 0], v + n[:, 1])
        off, _ = parabola_peak(a, m0, c)
        q = np.stack([u, v], 1) + off[:, None] * n
    return EdgePoints(q, n, m0, np.stack([u, v], 1), off)


# ================================================================================================
# Line segments
# ================================================================================================


@dataclass
class LineSegments:
    """Line segments: ``p0``, ``p1`` (N, 2) end points in px; ``width`` (N,) (LSD) or NaN."""

    p0: np.ndarray
    p1: np.ndarray
    width: np.ndarray
    method: str

    def __len__(self):
        return len(self.p0)

    @property
    def length(self) -> np.ndarray:
        """Lengths (N,) in px."""
        return np.linalg.norm(self.p1 - self.p0, axis=1)

    def direction(self) -> np.ndarray:
        """Unit directions (N, 2)."""
        d = self.p1 - self.p0
        return d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]


#: shift from each detector's own coordinates to lp's (pixel centre at the integer), measured on
#: antialiased synthetic edges in tests/test_features.py.
LINE_DETECTOR_OFFSET = {"fld": 0.0, "lsd": 0.0}


def available_line_detectors() -> list:
    """Which of 'fld' (cv2.ximgproc.createFastLineDetector) and 'lsd' (cv2.createLineSegmentDetector)
    this OpenCV build has."""
    out = []
    if hasattr(cv2, "ximgproc") and hasattr(cv2.ximgproc, "createFastLineDetector"):
        out.append("fld")
    if hasattr(cv2, "createLineSegmentDetector"):
        try:
            cv2.createLineSegmentDetector()
            out.append("lsd")
        except cv2.error:  # builds without the LSD implementation
            pass
    return out


def line_segments(image, method: str = "auto", min_length: float = 10.0) -> LineSegments:
    """Straight segments of an 8-bit image: ``method`` "fld" (FastLineDetector, opencv-contrib),
    "lsd" (LineSegmentDetector) or "auto" (the first available of these). Segments shorter than
    ``min_length`` px are dropped."""
    avail = available_line_detectors()
    if method == "auto":
        if not avail:
            raise RuntimeError("this OpenCV build has neither FastLineDetector nor LSD")
        method = avail[0]
    if method not in ("fld", "lsd"):
        raise ValueError(f"unknown line detector {method!r}; use 'fld', 'lsd' or 'auto'")
    if method not in avail:
        raise RuntimeError(f"this OpenCV build has no {method.upper()} line detector")
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(np.rint(as_gray(img)), 0, 255).astype(np.uint8)
    elif img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    width = None
    if method == "fld":
        det = cv2.ximgproc.createFastLineDetector(int(min_length), 1.414, 50.0, 50.0, 3, True)
        lines = det.detect(img)
    else:
        det = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
        lines, width, _, _ = det.detect(img)
    if lines is None or len(lines) == 0:
        z = np.zeros((0, 2))
        return LineSegments(z, z.copy(), np.zeros(0), method)
    L = np.asarray(lines, float).reshape(-1, 4) + LINE_DETECTOR_OFFSET[method]
    w = np.full(len(L), np.nan) if width is None else np.asarray(width, float).reshape(-1)
    seg = LineSegments(L[:, :2], L[:, 2:], w, method)
    keep = seg.length >= min_length
    return LineSegments(seg.p0[keep], seg.p1[keep], seg.width[keep], method)


# ================================================================================================
# Ellipses
# ================================================================================================


@dataclass
class Ellipse:
    """An ellipse fitted to a chain of edge points: ``center`` (u, v), ``axes`` (semi-major,
    semi-minor) px, ``angle_deg`` of the major axis from +u towards +v, ``n`` points, ``rms`` their
    distance to the ellipse (px), ``points`` (n, 2)."""

    center: np.ndarray
    axes: tuple
    angle_deg: float
    n: int
    rms: float
    points: np.ndarray

    def sample(self, m: int = 100) -> np.ndarray:
        """m points on the ellipse (m, 2)."""
        t = np.linspace(0, 2 * np.pi, m, endpoint=False)
        a, b = self.axes
        c, s = np.cos(np.radians(self.angle_deg)), np.sin(np.radians(self.angle_deg))
        x, y = a * np.cos(t), b * np.sin(t)
        return self.center + np.stack([c * x - s * y, s * x + c * y], 1)

    def distance(self, q) -> np.ndarray:
        """Approximate (first-order, Sampson) distance of points to the ellipse (px)."""
        q = np.atleast_2d(np.asarray(q, float)) - self.center
        c, s = np.cos(np.radians(self.angle_deg)), np.sin(np.radians(self.angle_deg))
        x = c * q[:, 0] + s * q[:, 1]
        y = -s * q[:, 0] + c * q[:, 1]
        a, b = self.axes
        F = (x / a) ** 2 + (y / b) ** 2 - 1.0
        g = 2.0 * np.hypot(x / a**2, y / b**2)
        return np.abs(F) / np.maximum(g, 1e-300)


def ellipses(image=None, edges: EdgePoints | None = None, sigma: float = 1.0, min_points: int = 30,
             max_rms: float = 0.5, min_axis: float = 5.0) -> list:
    """Ellipses in an image: edge points (:func:`subpixel_edges`, or ``edges`` given) linked into
    chains by 8-connectivity of their pixels; ``cv2.fitEllipse`` on each chain of at least
    ``min_points``; kept when the rms distance is below ``max_rms`` px and the minor semi-axis above
    ``min_axis``. Sorted by number of points, largest first."""
    if edges is None:
        if image is None:
            raise ValueError("ellipses() needs an image or edge points")
        edges = subpixel_edges(image, sigma)
    if not len(edges):
        return []
    px = edges.pixel
    W, H = int(px[:, 0].max()) + 2, int(px[:, 1].max()) + 2
    mask = np.zeros((H, W), np.uint8)
    mask[px[:, 1], px[:, 0]] = 1
    n_lab, lab = cv2.connectedComponents(mask, connectivity=8)
    ids = lab[px[:, 1], px[:, 0]]
    out = []
    for k in range(1, n_lab):
        sel = ids == k
        if sel.sum() < max(min_points, 5):
            continue
        pts = edges.q[sel]
        (cu, cv_), (d1, d2), ang = cv2.fitEllipse(pts.astype(np.float32))
        a, b = 0.5 * d1, 0.5 * d2
        if a < b:
            a, b, ang = b, a, ang + 90.0
        if not (b >= min_axis and np.isfinite(a)):
            continue
        e = Ellipse(np.array([cu, cv_], float), (float(a), float(b)), float(ang % 180.0), int(sel.sum()), 0.0, pts)
        rms = float(np.sqrt(np.mean(e.distance(pts) ** 2)))
        if rms <= max_rms:
            e.rms = rms
            out.append(e)
    out.sort(key=lambda e: -e.n)
    return out
