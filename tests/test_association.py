"""Model-guided association (lp.image.association): the 1-D edge search along projected normals, its
a priori σ, the rejection of ambiguous and crowded samples, and the association of a rendered part."""
import cv2
import numpy as np
import pytest

import lp.image.association as A
from lp.sim.render import render
from lp.sim.curves import stereo_cameras
from lp.primitives.csg import Box, Cylinder, Sphere

from test_features import edge_image
from stats import bias_threshold, std_ratio_band


def _profiles(theta, c, blur, noise, sigma, edge_model="step", trials=150, seed=0):
    """Monte Carlo of the search at 11 points 1.3 px off a straight edge (or a 1 px line)."""
    rng = np.random.default_rng(seed)
    if edge_model == "step":
        clean, n, ctr = edge_image(theta, c, blur=blur)
    else:
        from test_features import _supersampled

        n = np.array([np.cos(theta), np.sin(theta)])
        ctr = np.array([48.0, 48.0])
        clean = 60 + 100 * _supersampled(96, 96, 8, lambda U, V: np.abs((U - 48) * n[0] + (V - 48) * n[1] - c) < 0.5)
        clean = cv2.GaussianBlur(clean, (0, 0), blur)
    t = np.array([-n[1], n[0]])
    q0 = ctr + np.arange(-30, 31, 6)[:, None] * t + 1.3 * n
    N = np.broadcast_to(n, q0.shape)
    opt = A.AssociationOptions(range_px=5, sigma=sigma, edge_model=edge_model)
    d, s = [], []
    for _ in range(trials):
        img = np.rint(clean + rng.normal(0, noise, clean.shape))
        ev = A.ImageEvidence(img, sigma, edge_model)
        st, q, off, strength, sg = A.search(ev, q0, N, options=opt)
        assert np.all(st == A.FOUND)
        d.append((q - ctr) @ n - c)
        s.append(sg)
    return np.array(d), np.array(s)


@pytest.mark.parametrize("blur,noise,sigma", [(1.0, 3.0, 1.0), (2.0, 5.0, 1.0), (0.5, 2.0, 0.0), (1.0, 3.0, 2.0)])
def test_search_is_unbiased_and_its_sigma_is_the_scatter(blur, noise, sigma):
    """The a priori σ propagated from the measured image noise equals the Monte Carlo scatter of the
    found points within 12 % (measured: within 4 %); the bias is below 0.02 px."""
    d, s = _profiles(0.7, 0.31, blur, noise, sigma)
    emp = d.std(axis=0).mean()
    pred = s.mean()
    # scatter: χ² band of 11 points × 149 degrees of freedom (false-failure probability 5e-6; ±7.7 %)
    # widened by a 4 % allowance for the linearised propagation (the 12 % of before)
    lo, hi = std_ratio_band(d.shape[1] * (d.shape[0] - 1) + 1, 5e-6)
    assert 0.96 * lo < emp / pred < 1.04 * hi, (emp, pred, lo, hi)
    # bias: the t threshold of the 1650 offsets (false-failure probability 5e-6), floored at 0.02 px
    assert abs(d.mean()) < max(0.02, bias_threshold(d.size, 5e-6) * d.std() / np.sqrt(d.size)), d.mean()


def test_ridge_search_on_a_line_drawing():
    d, s = _profiles(2.1, -0.2, 1.0, 3.0, 1.0, edge_model="ridge")
    # bias: t threshold (false-failure probability 5e-6), floored at 0.05 px
    assert abs(d.mean()) < max(0.05, bias_threshold(d.size, 5e-6) * d.std() / np.sqrt(d.size)), d.mean()
    # scatter: χ² band (false-failure probability 5e-6) widened by a 7 % allowance (the 15 % of before)
    lo, hi = std_ratio_band(d.shape[1] * (d.shape[0] - 1) + 1, 5e-6)
    assert 0.93 * lo < d.std(axis=0).mean() / s.mean() < 1.07 * hi


def test_two_comparable_edges_in_the_range_are_ambiguous():
    """A stripe 8 px wide: both of its edges are within ±5 px of a point between them."""
    W = H = 64
    v, u = np.mgrid[0:H, 0:W].astype(float)
    cover = np.clip(np.minimum(u + 0.5, 36.2) - np.maximum(u - 0.5, 28.2), 0, 1)  # antialiased stripe
    img = 60.0 + 90.0 * cover
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    ev = A.ImageEvidence(img, 1.0, "step", noise_gray=1.0)
    q0 = np.array([[32.2, y] for y in range(20, 44, 6)])
    n = np.tile([1.0, 0.0], (len(q0), 1))
    st, *_ = A.search(ev, q0, n, options=A.AssociationOptions(range_px=5))
    assert np.all(st == A.AMBIGUOUS)
    # a window that stops half-way to the neighbour picks the nearer edge only
    st, q, *_ = A.search(ev, q0 + [2.5, 0], n, lo=np.full(len(q0), -1.0), options=A.AssociationOptions(range_px=5))
    assert np.all(st == A.FOUND) and np.allclose(q[:, 0], 36.2, atol=0.05)


def test_a_point_found_before_keeps_tracking_its_edge():
    """Two parallel edges 6 px apart, the second of half the contrast (not ambiguous): the search takes
    the stronger, unless told where the point was found before (``near``), then the nearer one (which
    the stronger makes ambiguous unless accepted earlier, as lp.image.measure's frozen rounds do); the σ
    follows the weaker contrast (about twice as large)."""
    W = H = 64
    v, u = np.mgrid[0:H, 0:W].astype(float)
    step = lambda x0: np.clip(u + 0.5 - x0, 0, 1)  # antialiased step up at u = x0
    img = cv2.GaussianBlur(60.0 + 80.0 * step(30.3) + 40.0 * step(36.3), (0, 0), 1.0)
    ev = A.ImageEvidence(img, 1.0, "step", noise_gray=1.0)
    q0 = np.array([[33.0, y] for y in range(20, 44, 6)])
    n = np.tile([1.0, 0.0], (len(q0), 1))
    opt = A.AssociationOptions(range_px=5, ambiguity_ratio=0.7)
    st, q, _, _, s1 = A.search(ev, q0, n, options=opt)
    assert np.all(st == A.FOUND) and np.allclose(q[:, 0], 30.3, atol=0.05)
    st, *_ = A.search(ev, q0, n, options=opt, near=np.full(len(q0), 3.1))
    assert np.all(st == A.AMBIGUOUS)
    st, q, _, _, s2 = A.search(ev, q0, n, options=opt, near=np.full(len(q0), 3.1), accept=np.ones(len(q0), bool))
    assert np.all(st == A.FOUND) and np.allclose(q[:, 0], 36.3, atol=0.05)
    assert np.all(s2 > 1.6 * s1)
    # NaN: no earlier position, the strongest again
    st, q, *_ = A.search(ev, q0, n, options=opt, near=np.full(len(q0), np.nan))
    assert np.allclose(q[:, 0], 30.3, atol=0.05)


@pytest.fixture(scope="module")
def rendered_cylinder():
    from lp.primitives import cad

    cams = stereo_cameras([0, 0, 150], 1500, 30, 1000, 480, 400)
    part = Cylinder("cyl", 150, 300)
    variables, values = part.variables()
    feats = A.extend_features(cad.identify_edges(part, values).features)
    img = render(part, cams[0], "shaded", values=values, blur_px=1.0, noise_gray=2.0, background=40.0, seed=4).image
    return cams[0], part, values, feats, img


def test_association_of_a_rendered_cylinder(rendered_cylinder):
    """At the true values: both rims and both outlines are found; points near the rims' junctions with
    the outlines are rejected as crowded; rim points lie within 0.15 px of the model on average;
    outline points are pulled inwards by the shading (the √d rise of a Lambert surface at grazing
    light), which lp.image.measure corrects by synthesis."""
    cam, part, values, feats, img = rendered_cylinder
    a = A.associate(img, cam, part, values, feats, A.AssociationOptions(range_px=6))
    kinds = {tr.kind for tr in a.tracks}
    assert kinds == {"edge", "outline"} and len(a.tracks) == 4
    c = a.counts()
    assert c["crowded"] >= 4 and c["found"] > 0.9 * sum(c.values())
    assert a.noise_gray == pytest.approx(2.0, rel=0.08)
    for tr in a.tracks:
        f = tr.found
        assert f.sum() >= 10
        assert np.all(tr.sigma_px[f] > 0) and np.median(tr.sigma_px[f]) < 0.2
        # the crowded samples are the ones closest to another feature: at the ends of the outlines
        if tr.kind == "edge":
            assert abs(np.mean(tr.offset[f])) < 0.15, tr.label
    obs, where = a.observations(_view(cam))
    assert len(obs) == 4 and sum(o.n for o in obs) == a.n_found
    assert np.allclose(obs[0].t0[:, 0], where[0][0].t[where[0][1]])


def _view(cam):
    from lp.observations import View
    from lp.variables import IntrinsicsVar, PoseVar

    return View(cam.name, IntrinsicsVar(cam.name), PoseVar(cam.name), cam.intrinsics.width, cam.intrinsics.height)


def test_anchored_samples_stay_on_their_curve_parameters(rendered_cylinder):
    cam, part, values, feats, img = rendered_cylinder
    opt = A.AssociationOptions(range_px=4)
    a1 = A.associate(img, cam, part, values, feats, opt)
    a2 = A.associate(img, cam, part, values, feats, opt, anchors=a1.anchors())
    for t1, t2 in zip(a1.tracks, a2.tracks):
        assert t1.key == t2.key and np.allclose(t1.t, t2.t)
        assert np.allclose(t1.q[t1.found & t2.found], t2.q[t1.found & t2.found])


def test_frozen_association_keeps_its_decisions_and_edges(rendered_cylinder):
    """With anchors, statuses and positions of an earlier round (lp.image.measure's frozen rounds) and the
    model moved by 0.3 px, the same samples are found or rejected as before (a found point is kept
    down to 0.75 × the threshold, 45° off the normal, and with ±1 px of its edge in its window), and
    every found point stays on the image edge it was found on: within 0.25 px across it (measured
    0.15), the median within 0.05 px (measured 0.01 on the rims, 0.04 on the shaded outlines)."""
    cam, part, values, feats, img = rendered_cylinder
    opt = A.AssociationOptions(range_px=4)
    a1 = A.associate(img, cam, part, values, feats, opt)
    moved = values.copy()
    v = next(iter(moved))
    moved[v] = moved[v].copy()
    moved[v][v.additive[v.tangent_names.index("X0")]] += 0.3 * 1500 / 1000  # 0.3 px at 1.5 m, f 1000 px
    a2 = A.associate(img, cam, part, moved, feats, opt, anchors=a1.anchors(), statuses=a1.statuses(),
                     positions=a1.positions())
    for t1, t2 in zip(a1.tracks, a2.tracks):
        assert t1.key == t2.key and np.allclose(t1.t, t2.t)
        assert np.array_equal(t1.status, t2.status), t1.label
        f = t1.found
        across = np.einsum("nk,nk->n", t2.q[f] - t1.q[f], t1.normal[f])
        # the locator's dependence on where the 1 px samples fall (lp.image.measure averages it in its frozen rounds)
        assert np.all(np.abs(across) < 0.25) and np.median(np.abs(across)) < 0.05, (t1.label, across)


def test_a_sphere_alone_shows_its_outline():
    """visible() adds the outlines of solids no edge feature names (a sphere has no edge)."""
    cam = stereo_cameras([0, 0, 0], 1500, 30, 1000, 400, 300)[0]
    part = Sphere("ball", 150)
    _, values = part.variables()
    vis = A.visible(part, [], cam, 6.0, values)
    assert len(vis.outlines) == 1 and vis.outlines[0].curve is not None
    assert len(vis.outlines[0].q) > 50


def test_extend_features_extends_open_edges_only():
    from lp.primitives import cad

    part = Box("b", 300, 200, 100) | Cylinder("c", 60, 200).translate((0, 0, 0))
    _, values = part.variables()
    feats = cad.identify_edges(part, values).features
    ext = A.extend_features(feats, 0.1)
    for f, e in zip(feats, ext):
        if f.closed:
            assert e.t_range == f.t_range
        else:
            span = f.t_range[1] - f.t_range[0]
            assert e.t_range[0] < f.t_range[0] and e.t_range[1] > f.t_range[1]
            assert e.t_range[1] - e.t_range[0] <= 1.2 * span + 1e-9
