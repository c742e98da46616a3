"""The photometry fitted to the photograph (lp.image.photometry) and the bias correction it drives.

The images are lp.sim.render shadings with a photometry other than the renderer's defaults (albedo 0.6,
ambient 0.1, background 70 gray: the outline is darker than the background, where the defaults make
it brighter) and a blur the measurement is not told. FittedShading must find the gain, offset and
blur from the image alone, and lp.image.measure with it must end within 3σ of the truth where the
uncorrected locator is tens of σ off.
"""
from __future__ import annotations

import numpy as np
import pytest

from lp.image.measure import MeasureOptions, measure, perturb_part_values
from lp.image.photometry import FittedShading, fit_shading, lambert_layers
from lp.sim.render import render
from lp.primitives.csg import Cylinder, Sphere

from lp.sim.cases import ring_cameras, z_scores
from stats import assert_sigma0, assert_z_within

ALBEDO, AMBIENT, BACKGROUND = 0.6, 0.1, 70.0
OFFSET, GAIN = 255 * ALBEDO * AMBIENT, 255 * ALBEDO * (1 - AMBIENT)


SCENES = {
    "sphere": (lambda: Sphere("s", 800.0), ([0, 0, 0], 5000, [20, 60], 25)),
    "cylinder": (lambda: Cylinder("c", 600.0, 800.0), ([0, 0, 400], 5500, [20, 60], 30)),
}


def scene(name):
    make, cam_args = SCENES[name]
    return make(), ring_cameras(*cam_args, 800.0, 512, 512)


def images(part, cams, truth, blur, noise, clutter=0, seed=7):
    return [render(part, c, "shaded", values=truth, blur_px=blur, noise_gray=noise, clutter=clutter,
                   background=BACKGROUND, albedo=ALBEDO, ambient=AMBIENT, seed=[seed, i]).image
            for i, c in enumerate(cams)]


@pytest.mark.parametrize("blur", [0.6, 1.3, 2.0])
def test_noise_free_fit_recovers_gain_offset_and_blur(blur):
    part, cams = scene("sphere")
    _, truth = part.variables()
    img = images(part, cams[:1], truth, blur, 0.0)[0]
    cover, S = lambert_layers(part, cams[0], truth)
    fit = fit_shading(img, cover, S)
    # uint8 rounding is the only error left
    assert abs(fit.offset - OFFSET) < 0.4, fit
    assert abs(fit.gain / GAIN - 1) < 0.005, fit
    assert abs(fit.blur_px - blur) < 0.02, fit
    assert fit.rms < 0.5, fit


def test_fit_with_noise_is_unbiased_within_its_scatter():
    """Five noisy images (σ 3 gray): the blur estimates scatter about the truth (a background estimate
    that used the raw pixels where the part does not reach would bias it 0.15 px low, since more blur
    frees more pixels of zero residual)."""
    part, cams = scene("sphere")
    _, truth = part.variables()
    cover, S = lambert_layers(part, cams[0], truth)
    fits = [fit_shading(images(part, cams[:1], truth, 1.3, 3.0, seed=s)[0], cover, S) for s in range(5)]
    b = np.array([f.blur_px for f in fits])
    # measured: blur 1.2946 ± 0.0022 per fit, gain within 0.1 % (SD 0.04 %), offset SD 0.035, rms −0.8 %
    # ± 0.4 %: each tolerance is ≥ 10 SDs of its spread (false-failure probability < 1e-20)
    assert abs(b.mean() - 1.3) < 0.05, b
    assert np.all(np.abs([f.gain / GAIN - 1 for f in fits]) < 0.01)
    assert np.all(np.abs([f.offset - OFFSET for f in fits]) < 0.6)
    assert np.all(np.abs([f.rms / 3.0 - 1 for f in fits]) < 0.05)


@pytest.mark.parametrize("name,blur,noise,clutter", [("sphere", 1.3, 3.0, 0), ("cylinder", 1.6, 4.0, 6)])
def test_measure_with_fitted_shading_is_within_3_sigma(name, blur, noise, clutter):
    part, cams = scene(name)
    _, truth = part.variables()
    imgs = images(part, cams, truth, blur, noise, clutter)
    start = perturb_part_values(part, truth, np.random.default_rng(3), angle_deg=3.0, fraction=0.03)
    raw = measure(part, cams, imgs, start, MeasureOptions(held_at="design", max_rounds=8))
    z_raw = z_scores(raw, truth)
    # the bias the correction exists for: systematic (the outline points sit 0.2-0.3 px inside), far
    # beyond the unit spread of an honest z; not a draw's luck
    assert max(abs(v) for v in z_raw.values()) > 8, z_raw
    syn = FittedShading(part, {c.name: im for c, im in zip(cams, imgs)})
    res = measure(part, cams, imgs, start, MeasureOptions(synthesize=syn, held_at="design", max_rounds=8))
    z = z_scores(res, truth)
    # false-failure probability 4e-6 for an honest estimator (Šidák over the free parameters)
    assert_z_within(z, 4e-6, name)
    # false-failure probability 4e-6: χ²(dof) band, widened by −10 % / +10 % for the σ propagated from
    # the measured image noise, +25 % more with clutter (as tests/test_measure.py)
    assert_sigma0(res.solution.sigma0, res.solution.dof, 4e-6, (0.10, 0.10 if clutter == 0 else 0.35), name)
    for fit in syn.fits.values():
        assert abs(fit.blur_px - blur) < 0.1 and abs(fit.gain / GAIN - 1) < 0.02, fit


def test_unknown_camera_is_named():
    part, cams = scene("sphere")
    syn = FittedShading(part, {"left": np.zeros((512, 512))})
    with pytest.raises(KeyError, match="no photograph for camera 'cam0'"):
        syn(cams[0], part.variables()[1])
