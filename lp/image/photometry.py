"""A photometric model of the part fitted to the photograph, for the edge locator's bias correction.

Why: the moving-edge search (:mod:`lp.image.association`) puts an edge point at the gradient maximum of the
image across the projected edge. For a step between two flat gray levels that maximum is the edge
(to the locator's 0.03 px). A curved surface lit from near the camera is not flat near its outline:
with a Lambert surface the brightness grows like √d with the distance d from the outline (|n·l| ∝ cos
of the angle between the normal and the line of sight, which is 0 on the outline), so the blurred
profile's steepest point moves 0.2-0.6 px into the part. :mod:`lp.image.measure` corrects that by analysis
by synthesis: it synthesises an image of the model at its current values, searches it at the same
samples and subtracts the offsets found there (where the true edge is the model's).

The synthetic image needs the photograph's photometry. :class:`FittedShading` estimates it from the
photograph itself instead of assuming it: for the model at its current values it rasterises, per
image pixel, the part's coverage ``c`` (0..1, area of the pixel the part covers) and its summed
Lambert factor ``S`` (the mean over the pixel's sub-samples of |n·l| on the part, 0 off it; l towards
the projection centre, :func:`lp.sim.render.rasterize`), and models the photograph as

    I = G_σb * (a c + b S) + (1 − G_σb * c) · B,

a Lambert surface of unknown offset ``a`` (ambient light times albedo) and gain ``b`` (direct light
times albedo) in front of the photograph's own background ``B`` (extended under the part by
normalised convolution of the pixels the blurred part does not reach), blurred by a Gaussian of
unknown σ_b (the optics). Fitting:

1. ``a``, ``b`` by linear least squares on the pixels well inside the part (coverage 1 after eroding
   the silhouette by 2 px + 2σ_b, where the blur of the silhouette does not reach), with one round of
   rejection of pixels beyond 3 robust σ (specular spots, occluders);
2. σ_b by a bounded scalar minimisation of the misfit in a band of ±4 px around the silhouette's
   boundary (where blur shows), with ``a`` and ``b`` refitted at the new σ_b; twice. The misfit is
   Tukey's biweight (c = 4 interior residual σ) of the band's residuals rather than their squares:
   background clutter next to the outline is not in the model (why, and the figures: docs/photometry.md).

What it assumes: a matte surface lit from near the camera with a uniform albedo, and a Gaussian blur
— not the values of albedo, light, exposure or blur, which it estimates. It needs the model within
about a pixel of the part in the image (lp.image.measure calls it at the finest search range only). The
fitted values are kept per camera in :attr:`FittedShading.fits` for the report.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ShadingFit", "FittedShading", "lambert_layers", "fit_shading", "tukey_loss", "BLUR_XATOL",
]


@dataclass(frozen=True)
class ShadingFit:
    """The fitted photometry of one image: gray = ``offset`` + ``gain`` · |n·l| on the part, blurred by
    ``blur_px``; ``rms`` the residual gray level of the interior fit, ``n_interior`` and ``n_band`` the
    pixels used for the gain/offset and for the blur."""

    offset: float
    gain: float
    blur_px: float
    rms: float
    n_interior: int
    n_band: int


def lambert_layers(part, camera, values=None, supersample: int = 4, tolerance_px: float = 0.05):
    """``(coverage, S)`` of a CSG part (or cadquery shape) in ``camera``: per image pixel the covered
    fraction and the mean over its sub-samples of the Lambert factor |n·l| on the part (0 off it)."""
    from lp.sim.render import as_shape, downsample, mesh_shape, mesh_tolerance, rasterize

    shape = as_shape(part, values)
    mesh = mesh_shape(shape, mesh_tolerance(shape, camera, tolerance_px))
    mask, shade, _ = rasterize(mesh, camera, int(supersample))
    np.minimum(shade, 1.0, out=shade)
    shade[~mask] = 0.0
    return downsample(mask, int(supersample)), downsample(shade, int(supersample))


def _blur(x, sigma):
    import cv2

    if sigma <= 1e-3:
        return np.asarray(x, float)
    return cv2.GaussianBlur(np.asarray(x, float), (0, 0), float(sigma), borderType=cv2.BORDER_REPLICATE)


def _erode(mask, px: float):
    import cv2

    r = int(np.ceil(px))
    if r <= 0:
        return mask
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.erode(mask.astype(np.uint8), k).astype(bool)


def _inside(mask):
    """Per pixel of ``mask``, its Euclidean distance (px) to the nearest pixel outside it."""
    import cv2

    return cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def _gain_offset(observed, cover, S, sigma, interior_base, depth=None):
    """Linear LS of observed ≈ a·G*c + b·G*S on the interior pixels (one rejection round): those more
    than 2 px + 2σ inside ``interior_base`` (``depth``: its :func:`_inside` distances, computed here
    if not given). Returns ``(a, b, rms, n_kept)``; raises ValueError when fewer than 3 pixels are
    inside. Why a distance and not an erosion: docs/photometry.md (step 2)."""
    depth = _inside(interior_base) if depth is None else depth
    inner = depth > 2.0 + 2.0 * sigma
    if inner.sum() < 20:
        inner = _erode(interior_base, 1.0)
    if inner.sum() < 3:
        raise ValueError("the part covers too few pixels to fit its shading (need some well inside it)")
    c, s, y = _blur(cover, sigma)[inner], _blur(S, sigma)[inner], np.asarray(observed, float)[inner]
    A = np.column_stack([c, s])
    keep = np.ones(len(y), bool)
    for _ in range(2):
        coef, *_ = np.linalg.lstsq(A[keep], y[keep], rcond=None)
        r = y - A @ coef
        scale = 1.4826 * np.median(np.abs(r[keep] - np.median(r[keep]))) + 1e-9
        keep = np.abs(r) < 3.0 * scale
    rms = float(np.sqrt(np.mean(r[keep] ** 2)))
    return float(coef[0]), float(coef[1]), rms, int(keep.sum())


def tukey_loss(r, c: float | None) -> float:
    """Σ of Tukey's biweight ρ(r) = c²/6 (1 − (1 − (r/c)²)³) for |r| < c, c²/6 beyond (r: residuals in
    units of their σ); ``c=None``: least squares, Σ r²/2."""
    r = np.asarray(r, float)
    if c is None:
        return float(0.5 * np.sum(r * r))
    u = np.minimum((r / c) ** 2, 1.0)
    return float(np.sum(c * c / 6.0 * (1.0 - (1.0 - u) ** 3)))


#: Tolerance (px) of the blur's bounded scalar minimisation in :func:`fit_shading`.
BLUR_XATOL = 1e-6


def fit_shading(observed, cover, S, blur_bounds=(0.0, 4.0), band_px: float = 4.0, tukey_c: float = 4.0):
    """Fit ``(a, b, σ_b)`` of the module's model to the gray image ``observed`` given the model's
    ``cover`` and ``S`` layers (:func:`lambert_layers`); returns a :class:`ShadingFit`. The background
    under the part is the photograph's own, from the pixels the blurred part does not reach. The blur's
    misfit is Tukey's biweight (``tukey_c``, in units of the interior's residual σ; None: least squares)
    of the band's residuals, so that background structure next to the outline does not pull σ_b."""
    from scipy.optimize import minimize_scalar

    observed = np.asarray(observed, float)
    full = cover > 0.999
    edge = (cover > 0.001) & (cover < 0.999)
    band = _dilate(edge, band_px) if edge.any() else np.zeros_like(full)
    if band.sum() < 10:
        raise ValueError("the part's silhouette is too short to fit the blur")

    def model(a, b, sig):
        cb = _blur(cover, sig)
        return _blur(a * cover + b * S, sig) + (1.0 - cb) * _smooth_background(observed, cb)

    sig = 1.0
    depth = _inside(full)
    a, b, rms, n_in = _gain_offset(observed, cover, S, sig, full, depth)
    for _ in range(2):
        scale = max(rms, 0.5)  # the interior's residual σ: the image noise where the model holds
        # converged far below what the correction is sensitive to (xatol 1e-3 px left σ_b wherever
        # the search happened to stop); the background's free pixels do not jump with σ_b
        # (_smooth_background), so that round-off cannot stop the search on a step of the misfit
        res = minimize_scalar(lambda s_: tukey_loss((observed[band] - model(a, b, s_)[band]) / scale, tukey_c),
                              bounds=blur_bounds, method="bounded", options={"xatol": BLUR_XATOL})
        sig = float(res.x)
        a, b, rms, n_in = _gain_offset(observed, cover, S, sig, full, depth)
    return ShadingFit(a, b, sig, rms, n_in, int(band.sum()))


def _smooth_background(image, alpha, sigma_px: float = 3.0, free: float = 0.02):
    """The background smoothed everywhere (normalised convolution, Gaussian of ``sigma_px``, of the
    pixels with ``alpha`` below ``free``), also where the raw pixels are free. A pixel's weight falls
    linearly from 1 at ``alpha`` 0 to 0 at ``free`` rather than dropping there (why: docs/photometry.md,
    step 3)."""
    import cv2

    m = np.clip(1.0 - np.asarray(alpha, float) / free, 0.0, 1.0)
    num = cv2.GaussianBlur(np.asarray(image, float) * m, (0, 0), sigma_px, borderType=cv2.BORDER_REPLICATE)
    den = cv2.GaussianBlur(m, (0, 0), sigma_px, borderType=cv2.BORDER_REPLICATE)
    return np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0)


def _dilate(edge, px):
    """The pixels within ``px`` of an ``edge`` pixel (a dilation)."""
    import cv2

    r = int(np.ceil(px))
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(edge.astype(np.uint8), k).astype(bool)


class FittedShading:
    """A synthesiser for :class:`lp.image.measure.MeasureOptions` ``synthesize``: ``f(camera, values)`` returns
    ``(part_image, alpha)`` — the part alone with the photometry fitted to that camera's photograph
    (see the module docstring) and its blurred coverage, which lp.image.measure composites over the
    photograph's background.

    ``part``: the CSG part; ``images``: ``{camera name: gray image}`` (the photographs, by the names of
    the cameras passed to :func:`lp.image.measure.measure`); ``supersample``: rasteriser sub-samples per
    pixel side; ``blur_bounds``: the search interval of σ_b (px).
    """

    def __init__(self, part, images: dict, supersample: int = 4, blur_bounds=(0.0, 4.0)):
        self.part = part
        self.images = {k: np.asarray(v, float) for k, v in images.items()}
        self.supersample = int(supersample)
        self.blur_bounds = tuple(float(x) for x in blur_bounds)
        self.fits: dict = {}

    def __call__(self, camera, values):
        if camera.name not in self.images:
            raise KeyError(f"FittedShading has no photograph for camera '{camera.name}' "
                           f"(it has: {', '.join(self.images)})")
        cover, S = lambert_layers(self.part, camera, values, self.supersample)
        fit = fit_shading(self.images[camera.name], cover, S, self.blur_bounds)
        self.fits[camera.name] = fit
        part_img = _blur(fit.offset * cover + fit.gain * S, fit.blur_px)
        return part_img, _blur(cover, fit.blur_px)
