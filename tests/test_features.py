"""Image features (lp.image.features): subpixel edges, line segments, ellipses, noise, filters.

Synthetic images are antialiased by 8 × 8 supersampling (pixel (u, v) covers [u − ½, u + ½] ×
[v − ½, v + ½], docs/conventions.md), then blurred and given Gaussian noise.
"""
import cv2
import numpy as np
import pytest

import lp.image.features as F
def _supersampled(W, H, s, inside):
    """Area-averaged image of an indicator function inside(U, V) on the pixel grid of lp."""
    uu = (np.arange(W * s) + 0.5) / s - 0.5
    vv = (np.arange(H * s) + 0.5) / s - 0.5
    U, V = np.meshgrid(uu, vv)
    return inside(U, V).astype(float).reshape(H, s, W, s).mean(axis=(1, 3))


def edge_image(theta, c, W=96, H=96, blur=1.0, lo=60.0, hi=160.0, s=8):
    """A straight step edge: bright where n·(q − centre) > c, n = (cos θ, sin θ)."""
    n = np.array([np.cos(theta), np.sin(theta)])
    cu, cv_ = W / 2, H / 2
    img = lo + (hi - lo) * _supersampled(W, H, s, lambda U, V: (U - cu) * n[0] + (V - cv_) * n[1] > c)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur, borderType=cv2.BORDER_REPLICATE)
    return img, n, np.array([cu, cv_])


@pytest.mark.parametrize("along", ["axis", "normal"])
@pytest.mark.parametrize("blur", [0.7, 1.0, 2.0])
def test_subpixel_edges_are_unbiased_on_blurred_straight_edges(along, blur):
    """Mean signed distance to the true edge, per image, at random orientations and subpixel offsets:
    below 0.1 px (measured: ≤ 0.035 px); single points scatter up to 0.3 px (pixel-periodic)."""
    rng = np.random.default_rng(int(blur * 10) + (along == "normal"))
    worst = 0.0
    for _ in range(12):
        theta, c = rng.uniform(0, 2 * np.pi), rng.uniform(-0.5, 0.5)
        img, n, ctr = edge_image(theta, c, blur=blur)
        e = F.subpixel_edges(np.rint(img + rng.normal(0, 0.5, img.shape)), sigma=1.0, along=along)
        inner = np.linalg.norm(e.q - ctr, axis=1) < 30
        assert inner.sum() > 40
        d = (e.q[inner] - ctr) @ n - c
        worst = max(worst, abs(float(np.mean(d))))
        assert np.percentile(np.abs(d), 90) < 0.35  # per point: a periodic error for oblique edges, ≤ 0.3 px
        # the normals point from dark to bright
        assert np.all(e.normal[inner] @ n > 0.9)
    assert worst < 0.1, worst


def test_gradient_filters_are_calibrated():
    """A unit ramp has gradient 1 along its direction; the second derivative of a parabola is 2·a."""
    v, u = np.mgrid[0:40, 0:50].astype(float)
    for sigma in (0.0, 1.0, 2.0):
        gu, gv = F.gradient(0.7 * u - 0.3 * v, sigma)
        assert np.allclose(gu[10:-10, 10:-10], 0.7) and np.allclose(gv[10:-10, 10:-10], -0.3)
    huu, huv, hvv = F.hessian(0.25 * (u - 25) ** 2 + 0.5 * (u - 25) * (v - 20), 1.5)
    assert np.allclose(huu[10:-10, 10:-10], 0.5, atol=1e-9)
    assert np.allclose(huv[10:-10, 10:-10], 0.5, atol=1e-9)
    assert np.allclose(hvv[10:-10, 10:-10], 0.0, atol=1e-9)


def test_noise_estimate():
    """Immerkær's estimate on an image with edges and texture, within 5 % of the noise added
    (quantisation included), also with a clipped black background."""
    rng = np.random.default_rng(3)
    img, _, _ = edge_image(0.4, 0.2, W=200, H=150, blur=1.2)
    img = img + 20 * np.sin(np.arange(200) / 9.0)[None, :]
    for sigma in (1.0, 3.0, 6.0):
        noisy = np.clip(np.rint(img + rng.normal(0, sigma, img.shape)), 0, 255)
        # over 40 other seeds the estimate's relative SD is 1.0 % (mean bias < 0.2 %): 5 % is 5 SDs,
        # false-failure probability 6e-7 each
        assert F.estimate_noise(noisy) == pytest.approx(np.hypot(sigma, 1 / np.sqrt(12)), rel=0.05)
    dark = np.clip(np.rint(np.where(img > 100, img, 0.0) + rng.normal(0, 3.0, img.shape)), 0, 255)
    # relative SD 1.3 %, mean bias +0.5 % over 40 seeds: 8 % is 5.6 SDs (false-failure probability 2e-8)
    assert F.estimate_noise(dark) == pytest.approx(3.0, rel=0.08)


def _rectangle_image(W=200, H=160, blur=1.0):
    """A bright, turned rectangle on a dark ground; returns the image and its 4 corner points."""
    c, s = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, -s], [s, c]])
    half = np.array([55.0, 35.0])
    ctr = np.array([W / 2 + 0.3, H / 2 - 0.2])

    def inside(U, V):
        x = (U - ctr[0]) * c + (V - ctr[1]) * s
        y = -(U - ctr[0]) * s + (V - ctr[1]) * c
        return (np.abs(x) < half[0]) & (np.abs(y) < half[1])

    img = 50 + 150 * _supersampled(W, H, 8, inside)
    img = cv2.GaussianBlur(img, (0, 0), blur)
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half @ R.T + ctr
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), corners


@pytest.mark.parametrize("method", F.available_line_detectors())
def test_line_segments_lie_on_the_rectangle(method):
    """Every long segment lies within 0.5 px of one of the rectangle's sides (its end points), and
    each side is found (measured: within 0.3 px)."""
    img, corners = _rectangle_image()
    seg = F.line_segments(img, method, min_length=20)
    assert len(seg) >= 4
    sides = [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    hit = set()
    for p0, p1 in zip(seg.p0, seg.p1):
        d = []
        for a, b in sides:
            t = (b - a) / np.linalg.norm(b - a)
            n = np.array([-t[1], t[0]])
            d.append(max(abs((p0 - a) @ n), abs((p1 - a) @ n)))
        k = int(np.argmin(d))
        assert d[k] < 0.5, (method, d[k])
        hit.add(k)
    assert hit == {0, 1, 2, 3}


def test_ellipse_fit_recovers_an_antialiased_ellipse():
    """Centre within 0.05 px, semi-axes within 0.1 px, orientation within 0.5°."""
    W, H = 220, 180
    cu, cv_, a, b, ang = 104.37, 88.81, 70.0, 42.0, 25.0
    ca, sa = np.cos(np.radians(ang)), np.sin(np.radians(ang))

    def inside(U, V):
        x = (U - cu) * ca + (V - cv_) * sa
        y = -(U - cu) * sa + (V - cv_) * ca
        return (x / a) ** 2 + (y / b) ** 2 < 1

    img = cv2.GaussianBlur(40 + 160 * _supersampled(W, H, 8, inside), (0, 0), 1.0)
    img = np.rint(img + np.random.default_rng(1).normal(0, 1.0, img.shape))
    found = F.ellipses(img, min_points=50)
    assert found
    e = found[0]
    assert np.allclose(e.center, [cu, cv_], atol=0.05), e.center
    assert abs(e.axes[0] - a) < 0.1 and abs(e.axes[1] - b) < 0.1, e.axes
    assert abs(((e.angle_deg - ang + 90) % 180) - 90) < 0.5
    assert e.rms < 0.1
    assert np.all(e.distance(e.sample(50)) < 1e-6)
