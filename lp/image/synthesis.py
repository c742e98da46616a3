"""Correction of the edge locator's photometric bias by analysis by synthesis.

An image of the model at its current values is synthesised (:attr:`lp.image.measure.MeasureOptions.synthesize`,
e.g. :class:`lp.image.photometry.FittedShading`), searched at the same samples as the photograph, and the
offsets found there, where the true edge is the model's, are subtracted from those found in the
photograph (:func:`correct_by_synthesis`). :func:`background_under` extends the photograph's background
under the part for the composite. The measurements behind it: docs/photometry.md.
"""
from __future__ import annotations

import numpy as np

from lp.image.association import BACKGROUND, FOUND, AssociationOptions, ImageEvidence, search

__all__ = ["correct_by_synthesis", "background_under", "BACKGROUND_WIDTHS", "rendered_synthesizer"]


def background_under(image, alpha, sigma_px: float = 3.0, free: float = 0.02):
    """The background of an image extended under a foreground of coverage ``alpha`` (0..1):
    normalised convolution (Gaussian of ``sigma_px``) of the pixels with alpha below ``free``."""
    import cv2

    m = (np.asarray(alpha, float) < free).astype(float)
    num = cv2.GaussianBlur(np.asarray(image, float) * m, (0, 0), sigma_px, borderType=cv2.BORDER_REPLICATE)
    den = cv2.GaussianBlur(m, (0, 0), sigma_px, borderType=cv2.BORDER_REPLICATE)
    out = np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0)
    return np.where(m > 0, image, out)


#: The widths (px) of the normalised convolutions that extend the background under the part: the
#: correction uses the middle one; the other two are the alternatives of the background test.
BACKGROUND_WIDTHS = (1.5, 3.0, 6.0)


def _noisy_offsets(synthetic, observed: ImageEvidence, opt: AssociationOptions, tracks, copies: int):
    """{track key: (mean offset, copies found) per found sample} of the samples searched in ``copies``
    copies of the synthetic image with white noise of the photograph's σ added (antithetic pairs, the
    same draws every call: a fixed-point iteration must not see new noise each round)."""
    rng = np.random.default_rng(20261212)
    sums = {tr.key: np.zeros(int(tr.found.sum())) for tr in tracks}
    counts = {tr.key: np.zeros(int(tr.found.sum())) for tr in tracks}
    noise = None
    for k in range(copies):
        if k % 2 == 0:
            noise = rng.normal(0.0, observed.noise_gray, size=np.shape(synthetic))
        ev = ImageEvidence(synthetic + (noise if k % 2 == 0 else -noise), opt.sigma, opt.edge_model,
                           noise_gray=observed.noise_gray)
        for tr in tracks:
            ok = tr.found
            if not ok.any():
                continue
            st, _, off, _, _ = search(ev, tr.q_model[ok], tr.normal[ok], options=opt)
            f = st == FOUND
            sums[tr.key][f] += off[f]
            counts[tr.key][f] += 1
    return {key: (np.where(counts[key] > 0, sums[key] / np.maximum(counts[key], 1), np.nan), counts[key])
            for key in sums}


def correct_by_synthesis(assoc, synthetic, observed: ImageEvidence, opt: AssociationOptions, fallback=None,
                         background_tolerance: float | None = None, noisy_copies: int = 0):
    """Correct the found points of ``assoc`` (one view's :class:`lp.image.association.ViewAssociation`,
    modified in place) by the offsets found at the same samples in an image synthesised from the
    model, and return ``{(track key, t): offset}`` of the offsets subtracted (px, along the normal).

    ``synthetic``: an image (gray, float), or ``(part_image, alpha)``: the part alone on black and its
    blurred coverage (0..1), composited over the photograph's background extended under the part
    (``part_image + (1 − alpha) · background``, :func:`background_under` 3 px wide), so that the
    synthetic edges have the photograph's own background next to them. ``observed``: the
    photograph's :class:`lp.image.association.ImageEvidence` (its gray image and noise σ); ``opt``:
    the association options the photograph was searched with.

    Per found sample of every track: the offset searched in the synthetic image is subtracted from
    ``q`` and ``offset``, and ``sigma_px`` becomes the σ propagated from the photograph's noise σ
    through the synthetic (noise-free) response there, so that a point's weight does not depend on
    the noise that moved it. Where the synthetic image shows no edge the sample takes the synthetic
    search's status (it is no longer found), unless ``fallback`` (``{(track key, t): offset}`` of an
    earlier round, as returned) has an offset for it, which is then used.

    ``background_tolerance`` (with a ``(part_image, alpha)`` synthesis; None: no test): the samples
    are searched again in composites with the background extended 1.5 and 6 px wide
    (:data:`BACKGROUND_WIDTHS`); a point whose offset changes by more than ``background_tolerance`` ×
    its σ is given the status "background" (:data:`lp.image.association.BACKGROUND`), except for the
    points in ``fallback`` (accepted in an earlier round).

    ``noisy_copies`` (0: the noise-free synthesis only): the offset subtracted is the mean of those
    found in that many copies of the synthetic image with the photograph's noise σ added (antithetic
    pairs, the same draws in every call), where at least half of them found the edge; the noise-free
    offset elsewhere. Why each of these: docs/photometry.md."""
    fallback = fallback or {}
    applied = {}
    alternatives = []
    if isinstance(synthetic, tuple):
        part_img, alpha = (np.asarray(x, float) for x in synthetic)
        lo, mid, hi = BACKGROUND_WIDTHS
        synthetic = part_img + (1.0 - alpha) * background_under(observed.gray, alpha, mid)
        if background_tolerance is not None:
            alternatives = [ImageEvidence(part_img + (1.0 - alpha) * background_under(observed.gray, alpha, w),
                                          opt.sigma, opt.edge_model, noise_gray=observed.noise_gray) for w in (lo, hi)]
    ev = ImageEvidence(synthetic, opt.sigma, opt.edge_model, noise_gray=observed.noise_gray)
    noisy = _noisy_offsets(synthetic, observed, opt, assoc.tracks, noisy_copies) if noisy_copies > 0 else {}
    for tr in assoc.tracks:
        ok = tr.found
        if not ok.any():
            continue
        st, q, off, _, sig_syn = search(ev, tr.q_model[ok], tr.normal[ok], options=opt)
        # the point's σ from the noise-free synthetic response (see the docstring)
        tr.sigma_px[np.flatnonzero(ok)[st == FOUND]] = sig_syn[st == FOUND]
        if tr.key in noisy:  # the noisy copies' mean offset, where most of them found the edge
            mean, n = noisy[tr.key]
            use = (st == FOUND) & (n >= 0.5 * noisy_copies)
            off = np.where(use, mean, off)
        idx = np.flatnonzero(ok)
        spread = np.zeros(len(idx))
        for alt in alternatives:
            st_a, _, off_a, _, _ = search(alt, tr.q_model[ok], tr.normal[ok], options=opt)
            both = (st == FOUND) & (st_a == FOUND)
            spread = np.maximum(spread, np.where(both, np.abs(off_a - off), 0.0))
        for m, i in enumerate(idx):
            key = (tr.key, float(tr.t[i]))
            if st[m] != FOUND and key in fallback:
                st[m], off[m] = FOUND, fallback[key]
            elif (st[m] == FOUND and alternatives and key not in fallback
                  and spread[m] > background_tolerance * tr.sigma_px[i]):
                st[m] = BACKGROUND
            if st[m] == FOUND:
                applied[key] = float(off[m])
        good = st == FOUND
        tr.q[idx[good]] -= off[good, None] * tr.normal[idx[good]]
        tr.offset[idx[good]] -= off[good]
        tr.status[idx[~good]] = st[~good]
    return applied


def rendered_synthesizer(part, blur_px: float):
    """A synthesizer for :class:`lp.image.measure.MeasureOptions` ``synthesize`` from a *known*
    photometry: ``synth(camera, values) -> (image, alpha)`` renders the part shaded (lp.sim.render,
    its default light and albedo, background 0) at ``values`` and blurs its coverage by ``blur_px``
    (px, Gaussian σ; 0: none). The image is float gray levels, alpha the coverage in [0, 1]."""
    import cv2

    from lp.sim.render import render

    def synth(camera, values):
        r = render(part, camera, "shaded", values=values, blur_px=blur_px, background=0.0)
        alpha = r.coverage
        if blur_px > 0:
            alpha = cv2.GaussianBlur(alpha, (0, 0), blur_px, borderType=cv2.BORDER_REPLICATE)
        return r.image.astype(float), alpha

    return synth
